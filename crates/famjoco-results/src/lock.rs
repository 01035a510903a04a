//! The locks that keep processes of one results directory apart (advisory `flock`s,
//! released by the kernel when their process dies, however it dies):
//! - the run lock (`OUT/.lock`), exclusive: one `famjoco run` per directory;
//! - the jobs lock (`OUT/.jobs.lock`), shared by every live job process: a run refuses
//!   to start while an earlier run's jobs are alive;
//! - a job's lock (`OUT/jobs/KEY/job.lock`), exclusive: one process per job, and how
//!   `famjoco status` tells that a job is running (locally or on a Slurm node).

use crate::{Layout, ResultsError};
use std::fs::File;
use std::path::Path;

fn open(path: &Path) -> Result<File, ResultsError> {
    std::fs::OpenOptions::new().create(true).truncate(false).write(true).open(path).map_err(|e| ResultsError::io(path, e))
}

/// Hold the run lock of `layout` (released when the file drops).
pub fn hold_run_lock(layout: &Layout) -> Result<File, ResultsError> {
    let f = open(&layout.run_lock())?;
    match f.try_lock() {
        Ok(()) => Ok(f),
        Err(std::fs::TryLockError::WouldBlock) => Err(ResultsError::RunHeld(layout.root().display().to_string())),
        Err(std::fs::TryLockError::Error(e)) => Err(ResultsError::io(&layout.run_lock(), e)),
    }
}

/// Hold a shared lock on the directory's jobs lock for the life of a job process: a
/// later run refuses to start while any job of the directory is alive.
pub fn hold_jobs_lock(layout: &Layout) -> Result<File, ResultsError> {
    let p = layout.jobs_lock();
    let f = open(&p)?;
    f.lock_shared().map_err(|e| ResultsError::io(&p, e))?;
    Ok(f)
}

/// Hold the job's own lock exclusively for the life of its process; a second process of
/// the same job (an orphan, a duplicate submission) is refused before it touches the
/// job's files.
pub fn hold_job_lock(layout: &Layout, key: &str) -> Result<File, ResultsError> {
    let p = layout.job_lock(key);
    let f = open(&p)?;
    match f.try_lock() {
        Ok(()) => Ok(f),
        Err(std::fs::TryLockError::WouldBlock) => Err(ResultsError::JobHeld { key: key.to_string(), lock: p.display().to_string() }),
        Err(std::fs::TryLockError::Error(e)) => Err(ResultsError::io(&p, e)),
    }
}

/// Refuse to go on while job processes of an earlier run are alive (they hold the jobs
/// lock shared): a resume must not race an orphan for the same record.
pub fn no_live_jobs(layout: &Layout) -> Result<(), ResultsError> {
    let p = layout.jobs_lock();
    match open(&p)?.try_lock() {
        Ok(()) => Ok(()), // released when the file drops, before any job starts
        Err(_) => Err(ResultsError::LiveJobs { dir: layout.root().display().to_string(), lock: p.display().to_string() }),
    }
}

/// Whether a live process holds the job's lock (opened read-only: asking writes nothing).
pub fn job_is_live(layout: &Layout, key: &str) -> bool {
    held_elsewhere(&layout.job_lock(key))
}

/// Whether a `famjoco run` holds the directory's run lock now.
pub fn run_is_live(layout: &Layout) -> bool {
    held_elsewhere(&layout.run_lock())
}

/// Whether another process holds the lock file `path` exclusively (a missing file is
/// not held).
fn held_elsewhere(path: &Path) -> bool {
    match File::open(path) {
        Ok(f) => matches!(f.try_lock_shared(), Err(std::fs::TryLockError::WouldBlock)),
        Err(_) => false,
    }
}
