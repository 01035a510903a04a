//! The layout of a `famjoco run` results directory, owned here because the aggregation
//! is the first reader of results: `famjoco run` writes by it, `replay` and
//! `family-view` read by it, and [`crate::ScoreTable::from_results`] reads its records.
//!
//! A results directory `OUT` holds:
//! - `.famjoco-results`: the marker that makes it famjoco's;
//! - `family.toml` (+ its model file): the family, so the directory is self-contained;
//! - `records/p0007-sac-s0.json`: one record per finished job, written atomically by
//!   the job as its last act (a record exists exactly when the job finished);
//! - `jobs/p0007-sac-s0/`: the job's spec, saved policy, full network state, log;
//! - `selection.toml` when the run used `--selection`;
//! - `.lock` (held by a live run) and `.jobs.lock` (held shared by every live job).

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// How a job ended. Only `ok` records carry a score.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JobStatus {
    /// Trained and evaluated: the score is the method's.
    Ok,
    /// The method's numbers became NaN or inf (a result about the method).
    Diverged,
    /// The job process failed (an engine error, a crash): nothing about the method.
    Failed,
    /// MuJoCo reset the simulation during the evaluation (bad qpos/qvel/qacc): the
    /// context's physics is unstable and any score would describe states the policy
    /// never reached, so there is none.
    Unstable,
}

impl JobStatus {
    pub fn as_str(self) -> &'static str {
        match self {
            JobStatus::Ok => "ok",
            JobStatus::Diverged => "diverged",
            JobStatus::Failed => "failed",
            JobStatus::Unstable => "unstable",
        }
    }
    /// Statuses that make a run incomplete (exit status 1) until the user acts.
    pub fn needs_attention(self) -> bool {
        matches!(self, JobStatus::Failed | JobStatus::Unstable)
    }
}

impl std::fmt::Display for JobStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The file name stem of a job: `p0007-sac-s0`.
pub fn job_key(point: usize, method: &str, seed: u64) -> String {
    format!("p{point:04}-{method}-s{seed}")
}

/// The paths of a results directory (no I/O).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Layout {
    root: PathBuf,
}

impl Layout {
    /// The file that marks a directory as famjoco's.
    pub const MARKER: &'static str = ".famjoco-results";
    /// Held exclusively by the run that owns the directory.
    pub const RUN_LOCK: &'static str = ".lock";
    /// Held shared by every live job process of the directory.
    pub const JOBS_LOCK: &'static str = ".jobs.lock";
    /// Names famjoco writes at the top of a results directory (a model copy may not take one).
    pub const RESERVED: &'static [&'static str] =
        &["family.toml", "selection.toml", "records", "jobs", Self::MARKER, Self::RUN_LOCK, Self::JOBS_LOCK, "run.rrd", "slurm"];

    pub fn new(root: impl Into<PathBuf>) -> Layout {
        Layout { root: root.into() }
    }
    pub fn root(&self) -> &Path {
        &self.root
    }
    pub fn marker(&self) -> PathBuf {
        self.root.join(Self::MARKER)
    }
    pub fn run_lock(&self) -> PathBuf {
        self.root.join(Self::RUN_LOCK)
    }
    pub fn jobs_lock(&self) -> PathBuf {
        self.root.join(Self::JOBS_LOCK)
    }
    pub fn family_file(&self) -> PathBuf {
        self.root.join("family.toml")
    }
    pub fn selection_file(&self) -> PathBuf {
        self.root.join("selection.toml")
    }
    pub fn records_dir(&self) -> PathBuf {
        self.root.join("records")
    }
    pub fn jobs_dir(&self) -> PathBuf {
        self.root.join("jobs")
    }
    pub fn record(&self, key: &str) -> PathBuf {
        self.records_dir().join(format!("{key}.json"))
    }
    pub fn job_dir(&self, key: &str) -> PathBuf {
        self.jobs_dir().join(key)
    }
    pub fn job_spec(&self, key: &str) -> PathBuf {
        self.job_dir(key).join("spec.json")
    }
    pub fn job_policy(&self, key: &str) -> PathBuf {
        self.job_dir(key).join("policy.safetensors")
    }
    pub fn job_state(&self, key: &str) -> PathBuf {
        self.job_dir(key).join("state.safetensors")
    }
    /// A job's mid-training checkpoint (removed once its record exists).
    pub fn job_checkpoint(&self, key: &str) -> PathBuf {
        self.job_dir(key).join("checkpoint.ckpt")
    }
    /// Held exclusively by the job's process while it lives (local or on a Slurm node):
    /// how `famjoco status` tells a running job, and what keeps a second process from
    /// training the same job.
    pub fn job_lock(&self, key: &str) -> PathBuf {
        self.job_dir(key).join("job.lock")
    }
    /// The run's recording: every job's curves and the family view in one file.
    pub fn run_recording(&self) -> PathBuf {
        self.root.join("run.rrd")
    }
    pub fn job_recording(&self, key: &str) -> PathBuf {
        self.job_dir(key).join("recording.rrd")
    }
    pub fn job_log(&self, key: &str) -> PathBuf {
        self.job_dir(key).join("job.log")
    }
    /// `path` relative to the root (as records store artifacts).
    pub fn relative(&self, path: &Path) -> String {
        path.strip_prefix(&self.root).unwrap_or(path).display().to_string()
    }
    /// Whether `root` is a results directory famjoco made: its marker, or (directories
    /// made before the marker existed) a family copy, a records directory and the run
    /// lock together.
    pub fn is_results_dir(&self) -> bool {
        self.marker().is_file() || (self.family_file().is_file() && self.records_dir().is_dir() && self.run_lock().is_file())
    }
    /// The record files (`*.json`, not hidden), sorted.
    pub fn record_files(&self) -> std::io::Result<Vec<PathBuf>> {
        let mut paths: Vec<PathBuf> = std::fs::read_dir(self.records_dir())?
            .filter_map(|e| e.ok())
            .filter(|e| !e.file_name().to_string_lossy().starts_with('.'))
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|x| x == "json"))
            .collect();
        paths.sort();
        Ok(paths)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_follow_the_job_key() {
        let l = Layout::new("/r");
        assert_eq!(job_key(7, "sac", 0), "p0007-sac-s0");
        assert_eq!(l.record("p0007-sac-s0"), Path::new("/r/records/p0007-sac-s0.json"));
        assert_eq!(l.job_spec("p0007-sac-s0"), Path::new("/r/jobs/p0007-sac-s0/spec.json"));
        assert_eq!(l.relative(Path::new("/r/jobs/k/policy.safetensors")), "jobs/k/policy.safetensors");
        assert!(Layout::RESERVED.contains(&"family.toml"));
    }

    #[test]
    fn statuses_round_trip_and_only_failed_and_unstable_need_attention() {
        for s in [JobStatus::Ok, JobStatus::Diverged, JobStatus::Failed, JobStatus::Unstable] {
            let j = serde_json::to_string(&s).unwrap();
            assert_eq!(j, format!("\"{s}\""));
            assert_eq!(serde_json::from_str::<JobStatus>(&j).unwrap(), s);
        }
        assert!(JobStatus::Failed.needs_attention() && JobStatus::Unstable.needs_attention());
        assert!(!JobStatus::Ok.needs_attention() && !JobStatus::Diverged.needs_attention());
    }
}
