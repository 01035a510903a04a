//! famjoco: evaluate deep-RL methods over families of MuJoCo MDPs.
//!
//! This crate is the command line and the run orchestration; the work lives in the
//! workspace's crates, re-exported here under their short names:
//! - [`family`] (`famjoco-family`): family files and, in [`mjcf`], the MJCF templating;
//! - [`aggregate`] (`famjoco-aggregate`): statistics over score tables, no torch or MuJoCo;
//! - [`mujoco`], [`point_model`], [`tasks`], [`evaluate`] (`famjoco-sim`): simulation;
//! - [`agents`] (`famjoco-agents`): the deep-RL methods on libtorch;
//! - [`atomic`] (`famjoco-atomic`): the atomic writes every writer uses.

pub use famjoco_agents as agents;
pub use famjoco_aggregate as aggregate;
pub use famjoco_atomic as atomic;
pub use famjoco_family as family;
pub use famjoco_family::mjcf;
pub use famjoco_sim::{evaluate, mujoco, point_model, tasks};

pub mod cli;
pub mod recording;
pub mod run;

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
