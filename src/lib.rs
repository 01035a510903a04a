//! famjoco: evaluate deep-RL methods over families of MuJoCo MDPs.
//!
//! - [`family`]: family files (features, points, importance, score) — pure data.
//! - [`mjcf`]: MJCF templating per context — pure XML.
//! - [`mujoco`]: the MuJoCo FFI (all `unsafe` lives there).
//! - [`point_model`]: one verified compiled model per point MDP.
//! - [`tasks`]: observation, action, reward and task metrics per task.
//! - [`evaluate`]: episodes and scores.

pub mod agents;
pub mod aggregate;
pub mod atomic;
pub mod cli;
pub mod evaluate;
pub mod family;
pub mod mjcf;
pub mod mujoco;
pub mod point_model;
pub mod recording;
pub mod run;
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
    #[error(transparent)]
    Table(#[from] aggregate::TableError),
    #[error(transparent)]
    Selection(#[from] aggregate::select::SelectionError),
    #[error("{0}")]
    Usage(String),
}

/// Exit status for an error: 2 for bad input (a family, point, model or argument the
/// user gave), 1 for anything else.
pub fn exit_code(e: &anyhow::Error) -> i32 {
    if let Some(r) = e.chain().find_map(|c| c.downcast_ref::<run::RunError>()) {
        return if r.is_usage() { 2 } else { 1 };
    }
    let user = e.chain().any(|c| {
        c.is::<Error>()
            || c.downcast_ref::<agents::AgentError>().is_some_and(|a| matches!(a, agents::AgentError::UnknownMethod(_) | agents::AgentError::Config { .. }))
            || c.is::<aggregate::TableError>()
            || c.is::<aggregate::select::SelectionError>()
            || c.is::<family::FamilyError>() || c.is::<point_model::PointError>() || c.is::<tasks::TaskError>()
    });
    if user {
        2
    } else {
        1
    }
}

/// Whether an error is a write to a closed stdout (the reader went away).
pub fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<std::io::Error>().is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
            || c.downcast_ref::<csv::Error>().is_some_and(|c| matches!(c.kind(), csv::ErrorKind::Io(io) if io.kind() == std::io::ErrorKind::BrokenPipe))
            || c.downcast_ref::<serde_json::Error>().is_some_and(|j| j.io_error_kind() == Some(std::io::ErrorKind::BrokenPipe))
    })
}
