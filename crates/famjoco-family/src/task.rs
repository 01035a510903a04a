//! The tasks famjoco implements, named here (not in the simulation crate) so that pure
//! code can validate a family without linking MuJoCo.

use serde::{Deserialize, Serialize};

/// The tasks famjoco implements. Listed here (not in `tasks`) so that pure code can
/// validate a family without linking MuJoCo.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TaskKind {
    Pendulum,
    HalfCheetah,
    Swimmer,
    /// The classic, discrete cart-pole (push left / push right).
    Cartpole,
    /// The cart-pole with a continuous force in [−1, 1] × the magnifier.
    CartpoleContinuous,
    /// Scores produced elsewhere (another simulator or library): the family only
    /// describes the points for aggregation; any score metric name is accepted.
    External,
}

impl TaskKind {
    /// Metrics an episode of this task reports (each usable as a family's score).
    pub fn metrics(self) -> &'static [&'static str] {
        match self {
            TaskKind::Pendulum => &["return", "swing_up_steps"],
            TaskKind::HalfCheetah => &["return", "forward_velocity"],
            TaskKind::Swimmer => &["return", "goal_steps", "distance"],
            TaskKind::Cartpole | TaskKind::CartpoleContinuous => &["return", "balanced_fraction"],
            TaskKind::External => &[],
        }
    }
    /// Whether the task's actions are discrete choices (the classic cart-pole's push
    /// left / push right) rather than continuous torques or forces.
    pub fn has_discrete_actions(self) -> bool {
        matches!(self, TaskKind::Cartpole)
    }
    pub fn name(self) -> &'static str {
        match self {
            TaskKind::Pendulum => "pendulum",
            TaskKind::HalfCheetah => "half_cheetah",
            TaskKind::Swimmer => "swimmer",
            TaskKind::Cartpole => "cartpole",
            TaskKind::CartpoleContinuous => "cartpole_continuous",
            TaskKind::External => "external",
        }
    }
}
