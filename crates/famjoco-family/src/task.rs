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

/// How the cart-pole integrates its equations per control step (Gym's
/// `kinematics_integrator`): `semi-implicit euler` (velocities first, positions from the
/// new velocities: Gymnasium's `CartPole-v1` as famjoco steps it, MuJoCo's Euler) or
/// `euler` (explicit: positions from the old velocities, Gym's default, the thesis-era
/// CartPole).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum KinematicsIntegrator {
    #[default]
    #[serde(rename = "semi-implicit euler")]
    SemiImplicitEuler,
    #[serde(rename = "euler")]
    Euler,
}

impl KinematicsIntegrator {
    pub fn name(self) -> &'static str {
        match self {
            KinematicsIntegrator::SemiImplicitEuler => "semi-implicit euler",
            KinematicsIntegrator::Euler => "euler",
        }
    }
    pub fn is_default(&self) -> bool {
        *self == KinematicsIntegrator::SemiImplicitEuler
    }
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
    /// The task's reward per control step, as `famjoco show` states it.
    pub fn reward(self) -> &'static str {
        match self {
            TaskKind::Pendulum => {
                "-(theta^2 + 0.1 (8 theta_dot / max_speed)^2 + 0.001 (2 u / torque_limit)^2): the classic Pendulum's \
                 reward with the speed and the torque in units of the point's limits, so every point keeps the classic \
                 balance (full torque costs 0.004, the top speed 6.4, the worst angle pi^2) and the classic point \
                 (2 N m, 8 rad/s) is the classic reward exactly"
            }
            TaskKind::HalfCheetah => "forward velocity of the root (dx / control dt) - 0.1 |a|^2 (Gymnasium HalfCheetah)",
            TaskKind::Swimmer => "forward velocity of the front segment (dx / control dt) - 1e-4 |a|^2 (Gymnasium Swimmer)",
            TaskKind::Cartpole | TaskKind::CartpoleContinuous => "+1 per step until the pole falls or the cart leaves the track",
            TaskKind::External => "scored elsewhere (an external family has no task)",
        }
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
