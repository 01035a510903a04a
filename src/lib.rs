//! famjoco: evaluate deep-RL methods over families of MuJoCo MDPs.
//!
//! - [`family`]: family files (features, points, importance, score) — pure data.
//! - [`mjcf`]: MJCF templating per context — pure XML.
//! - [`mujoco`]: the MuJoCo FFI (all `unsafe` lives there).
//! - [`point_model`]: one verified compiled model per point MDP.
//! - [`tasks`]: observation, action, reward and task metrics per task.
//! - [`evaluate`]: episodes and scores.

pub mod cli;
pub mod evaluate;
pub mod family;
pub mod mjcf;
pub mod mujoco;
pub mod point_model;
pub mod tasks;

/// Errors the command line reports. User-input errors exit with status 2.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error(transparent)]
    Family(#[from] family::FamilyError),
    #[error(transparent)]
    Point(#[from] point_model::PointError),
    #[error(transparent)]
    Task(#[from] tasks::TaskError),
    #[error("{0}")]
    Usage(String),
}

impl Error {
    pub fn exit_code(&self) -> i32 {
        2
    }
}
