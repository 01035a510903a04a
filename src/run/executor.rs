//! Executors run the planned jobs, each job in its own `famjoco job SPEC` process; the
//! run hands them the jobs whose specs are saved and gets back how each ended. The
//! results directory, records, locks and resume are the same whatever the executor:
//! [`super::Local`] runs worker processes on this machine, [`super::Slurm`] submits a
//! job array.

use super::Progress;
use crate::results::{JobRecord, JobSpec, ResultsDir};
use crate::Error;

/// How a job ended.
#[derive(Debug)]
pub enum Ended {
    /// It wrote its record.
    Record(Box<JobRecord>),
    /// Its process failed (it could not start, exited with an error, or wrote no
    /// usable record): the run records a `failed` job with this reason.
    Failed(String),
    /// It was killed before it finished: no record, a rerun redoes it (from its last
    /// checkpoint, if it saved one).
    Killed,
    /// It saved a checkpoint at env-step `step` and stopped, as a signal asked: a rerun
    /// continues it from there.
    Checkpointed { step: u64 },
    /// A stop asked of the run came before it started: a rerun starts it.
    NotStarted,
    /// It is with a batch system — submitted by this run (`now`) or earlier — and its
    /// record comes later; `why` says where, in words.
    Queued { now: bool, why: String },
}

/// Runs jobs. `jobs` are the specs of the jobs still to do (saved in their job
/// directories), `progress` is told about env-steps and each job's end.
pub trait Executor {
    /// Where the jobs run, for the run's opening line (`on 2 worker(s)`).
    fn describe(&self, jobs: usize) -> String;
    /// Whether the run may start while job processes of this results directory are
    /// alive (a batch system's tasks: the executor knows which jobs they are).
    fn tolerates_live_jobs(&self) -> bool {
        false
    }
    fn execute(&self, dir: &ResultsDir, jobs: Vec<JobSpec>, progress: &Progress<'_>) -> Result<Vec<(JobSpec, Ended)>, Error>;
}
