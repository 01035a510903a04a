//! The one error type of the command line, and its one classification into exit
//! statuses: 2 for the user's input (a family, point, model, table, selection, method,
//! hyper-parameter, flag, or a file of theirs that cannot be used), 1 for everything
//! else (I/O — a full disk, a read-only directory — an engine error, failed or
//! unfinished jobs), 75 for a job that saved a checkpoint and stopped. Each crate's
//! error says itself whether it is the user's (`is_usage`); sources are kept as
//! `#[source]` chains, printed by `main` as `error: outer: inner: …`.

use crate::agents::AgentError;
use crate::aggregate::charts::ChartError;
use crate::aggregate::nightly::HistoryError;
use crate::aggregate::select::SelectionError;
use crate::aggregate::TableError;
use crate::family::FamilyError;
use crate::point_model::PointError;
use crate::recording::RecordingError;
use crate::results::{RecordError, ResultsError};
use crate::tasks::TaskError;
use std::path::Path;

/// The exit status of a job that saved a checkpoint and stopped before finishing
/// (EX_TEMPFAIL: run it again to continue).
pub const CHECKPOINTED_EXIT: u8 = 75;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error(transparent)]
    Family(#[from] FamilyError),
    #[error(transparent)]
    Point(#[from] PointError),
    #[error(transparent)]
    Task(#[from] TaskError),
    #[error(transparent)]
    Table(#[from] TableError),
    #[error(transparent)]
    Selection(#[from] SelectionError),
    #[error(transparent)]
    Chart(#[from] ChartError),
    #[error(transparent)]
    Agent(#[from] AgentError),
    #[error(transparent)]
    Recording(#[from] RecordingError),
    #[error(transparent)]
    Results(#[from] ResultsError),
    #[error(transparent)]
    History(#[from] HistoryError),
    #[error(transparent)]
    Slurm(#[from] SlurmError),
    /// A job's checkpoint that cannot be used (damaged, or not this job's layout): the
    /// user's way out is to delete it.
    #[error("checkpoint {path}: {msg}")]
    Checkpoint { path: String, msg: String },
    /// A flag, file or setting the user gave that cannot be used (exit status 2).
    #[error("{0}")]
    Usage(String),
    /// Reading or writing a file famjoco owns.
    #[error("{path}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    /// Writing the command's output (stdout).
    #[error("cannot write the output")]
    Output(#[from] std::io::Error),
    /// Some jobs of a run did not finish or failed; everything else is saved.
    #[error("{0}")]
    Incomplete(String),
    /// A nightly benchmark flagged a regression (the night is recorded).
    #[error("{0}")]
    Regression(String),
    /// A job saved a checkpoint and stopped as a signal asked: not finished, not failed.
    #[error("stopped after a checkpoint at env-step {step}")]
    Checkpointed { step: u64 },
}

impl From<RecordError> for Error {
    fn from(e: RecordError) -> Error {
        Error::Results(ResultsError::Record(e))
    }
}

/// The report directory's errors, as the CLI reports the same failures elsewhere.
impl From<crate::aggregate::report_dir::ReportError> for Error {
    fn from(e: crate::aggregate::report_dir::ReportError) -> Error {
        use crate::aggregate::report_dir::ReportError as R;
        match e {
            R::Table(t) => Error::Table(t),
            R::Chart(c) => Error::Chart(c),
            R::Io { file, source } => Error::Io { path: file, source },
        }
    }
}

impl Error {
    pub fn io(path: &Path, source: std::io::Error) -> Error {
        Error::Io { path: path.display().to_string(), source }
    }

    /// Whether the error is in the user's input.
    pub fn is_usage(&self) -> bool {
        match self {
            Error::Family(e) => e.is_usage(),
            Error::Point(e) => e.is_usage(),
            Error::Task(e) => e.is_usage(),
            Error::Table(e) => e.is_usage(),
            Error::Selection(e) => e.is_usage(),
            Error::Agent(e) => e.is_usage(),
            Error::Recording(e) => e.is_usage(),
            Error::Results(e) => e.is_usage(),
            Error::History(e) => e.is_usage(),
            Error::Slurm(e) => e.is_usage(),
            Error::Usage(_) | Error::Checkpoint { .. } => true,
            Error::Chart(_)
            | Error::Io { .. }
            | Error::Output(_)
            | Error::Incomplete(_)
            | Error::Regression(_)
            | Error::Checkpointed { .. } => false,
        }
    }

    /// The process exit status for this error.
    pub fn exit_code(&self) -> u8 {
        if let Error::Checkpointed { .. } = self {
            return CHECKPOINTED_EXIT;
        }
        if self.is_usage() {
            2
        } else {
            1
        }
    }

    /// A write to a closed stdout (`famjoco points … | head -1`): not an error.
    pub fn is_broken_pipe(&self) -> bool {
        matches!(self, Error::Output(io) if io.kind() == std::io::ErrorKind::BrokenPipe)
    }
}

/// What can go wrong with Slurm: the user's request (exit status 2) — no Slurm client,
/// a partition it does not have, options `sbatch` rejects, a damaged array list — or
/// Slurm itself (exit status 1): a tool that cannot run or fails.
#[derive(Debug, thiserror::Error)]
pub enum SlurmError {
    #[error("--executor slurm: no `{0}` on PATH (install Slurm's client, e.g. Debian's slurm-client, or run where it is)")]
    NoTool(&'static str),
    #[error("--slurm-partition {asked}: no such partition (sinfo lists: {known})")]
    NoPartition { asked: String, known: String },
    #[error("sbatch rejected {script}: {why}")]
    Rejected { script: String, why: String },
    #[error("{path}: line {line}: {msg}")]
    Arrays { path: String, line: usize, msg: String },
    #[error("{tool}: {msg}")]
    Tool { tool: &'static str, msg: String },
}

impl SlurmError {
    pub fn is_usage(&self) -> bool {
        !matches!(self, SlurmError::Tool { .. })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_users_input_exits_2_and_everything_else_1() {
        assert_eq!(Error::Usage("x".into()).exit_code(), 2);
        assert_eq!(Error::Agent(AgentError::UnknownMethod { name: "a2c".into(), known: "sac".into() }).exit_code(), 2);
        assert_eq!(Error::Agent(AgentError::Diverged("nan".into())).exit_code(), 1);
        assert_eq!(Error::Recording(RecordingError::NotBuilt("f.rrd".into())).exit_code(), 2);
        assert_eq!(Error::io(Path::new("f"), std::io::Error::other("disk")).exit_code(), 1);
        assert_eq!(Error::Incomplete("1 job failed".into()).exit_code(), 1);
        assert_eq!(Error::Checkpointed { step: 5 }.exit_code(), 75);
        // I/O is never the user's input, whichever crate meets it.
        let full = || std::io::Error::from(std::io::ErrorKind::StorageFull);
        assert_eq!(Error::History(HistoryError::Io { path: "h".into(), source: full() }).exit_code(), 1);
        assert_eq!(Error::History(HistoryError::Bad { file: "h".into(), msg: "line 1".into() }).exit_code(), 2);
        assert_eq!(Error::Results(ResultsError::io(Path::new("r"), full())).exit_code(), 1);
        assert_eq!(Error::from(RecordError::Io { path: "r".into(), source: full() }).exit_code(), 1);
        assert_eq!(Error::from(RecordError::Foreign { path: "r".into() }).exit_code(), 2);
    }

    /// A writer whose reader went away.
    struct Closed;
    impl std::io::Write for Closed {
        fn write(&mut self, _: &[u8]) -> std::io::Result<usize> {
            Err(std::io::ErrorKind::BrokenPipe.into())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn only_a_closed_stdout_is_a_broken_pipe() {
        assert!(Error::Output(std::io::ErrorKind::BrokenPipe.into()).is_broken_pipe());
        let json = serde_json::to_writer(Closed, &1).unwrap_err();
        assert!(Error::Output(json.into()).is_broken_pipe());
        assert!(!Error::io(Path::new("f"), std::io::ErrorKind::BrokenPipe.into()).is_broken_pipe());
    }
}
