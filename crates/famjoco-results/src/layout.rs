//! Where everything of a results directory lies (paths only, no I/O but listing).
//!
//! A results directory `OUT` holds:
//! - `.famjoco-results`: the marker that makes it famjoco's;
//! - `family.toml` (+ its model file): the family, so the directory is self-contained;
//! - `records/p0007-sac-s0.json`: one record per finished job, written atomically by
//!   the job as its last act (a record exists exactly when the job finished);
//! - `jobs/p0007-sac-s0/`: the job's spec, saved policy, full network state, recording,
//!   log, its lock while it runs and its checkpoint while it is unfinished (an external
//!   method's job: its command's spec, output directory and logs instead of the state);
//! - `selection.toml` when the run used `--selection`;
//! - `run.rrd`, the run's recording; `slurm/`, the arrays a Slurm run submitted;
//! - `.lock` (held by a live run) and `.jobs.lock` (held shared by every live job).

use std::path::{Path, PathBuf};

/// The file name stem of a job: `p0007-sac-s0`.
pub fn job_key(point: usize, method: &str, seed: u64) -> String {
    format!("p{point:04}-{method}-s{seed}")
}

/// The (point, method, seed) a job key names, if it is one exactly as [`job_key`]
/// writes it (`p0007-sac-s0`; not `p7-sac-s0` or `p0007-sac-s0 (copy)`).
pub fn parse_key(key: &str) -> Option<(usize, &str, u64)> {
    let (point, rest) = key.strip_prefix('p')?.split_once('-')?;
    let (method, seed) = rest.rsplit_once("-s")?;
    let digits = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
    if !digits(point) || !digits(seed) || crate::Method::new(method).is_err() {
        return None;
    }
    let (point, seed) = (point.parse().ok()?, seed.parse().ok()?);
    (job_key(point, method, seed) == key).then_some((point, method, seed))
}

/// The paths of a results directory.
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
    /// The arrays a Slurm run submitted, their scripts and task logs.
    pub fn slurm_dir(&self) -> PathBuf {
        self.root.join("slurm")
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
    /// A checkpoint of other settings found where the job's own belongs (the directory
    /// was reused with `--retry-failed` after a change): the job sets it aside here
    /// rather than delete someone's work; `run` and `status` list these.
    pub fn job_stale_checkpoint(&self, key: &str) -> PathBuf {
        self.job_dir(key).join("checkpoint.ckpt.stale")
    }
    /// The set-aside checkpoints of the directory's jobs, sorted.
    pub fn stale_checkpoints(&self) -> Vec<PathBuf> {
        self.job_keys().unwrap_or_default().iter().map(|k| self.job_stale_checkpoint(k)).filter(|p| p.is_file()).collect()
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
    /// An external method's job: the spec its command reads (`command-spec.json`), the
    /// point's compiled and verified model it names (`point.xml`), the directory the
    /// command writes into (`out/`, its policy and its own checkpoints), its stdout and
    /// stderr logs, and the history of its calls kept between them.
    pub fn job_command_spec(&self, key: &str) -> PathBuf {
        self.job_dir(key).join("command-spec.json")
    }
    pub fn job_point_model(&self, key: &str) -> PathBuf {
        self.job_dir(key).join("point.xml")
    }
    pub fn job_command_out(&self, key: &str) -> PathBuf {
        self.job_dir(key).join("out")
    }
    pub fn job_command_stdout(&self, key: &str) -> PathBuf {
        self.job_dir(key).join("command.stdout.log")
    }
    pub fn job_command_stderr(&self, key: &str) -> PathBuf {
        self.job_dir(key).join("command.stderr.log")
    }
    pub fn job_command_history(&self, key: &str) -> PathBuf {
        self.job_dir(key).join("command-history.json")
    }
    /// Whether an unfinished job has something to resume from: its checkpoint, or (an
    /// external method's) the history of its command's calls.
    pub fn job_resumable(&self, key: &str) -> bool {
        self.job_checkpoint(key).is_file() || self.job_command_history(key).is_file()
    }
    /// The TorchScript policy an external command leaves.
    pub fn job_torchscript_policy(&self, key: &str) -> PathBuf {
        self.job_command_out(key).join("policy.pt")
    }
    /// `path` relative to the root (as records store artifacts).
    pub fn relative(&self, path: &Path) -> String {
        path.strip_prefix(&self.root).unwrap_or(path).display().to_string()
    }
    /// The layout of the results directory a spec's record belongs to (`OUT/records/KEY.json`).
    pub fn of_record(record: &Path) -> Layout {
        Layout::new(record.parent().and_then(|p| p.parent()).unwrap_or(Path::new(".")))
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
    /// The job directories' keys (`jobs/*`, directories only), sorted.
    pub fn job_keys(&self) -> std::io::Result<Vec<String>> {
        let mut keys: Vec<String> = std::fs::read_dir(self.jobs_dir())?
            .filter_map(|e| e.ok())
            .filter(|e| e.file_type().is_ok_and(|t| t.is_dir()))
            .filter_map(|e| e.file_name().to_str().map(str::to_string))
            .collect();
        keys.sort();
        Ok(keys)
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
        assert_eq!(Layout::of_record(&l.record("p0007-sac-s0")), l);
        assert!(Layout::RESERVED.contains(&"family.toml"));
    }

    #[test]
    fn keys_parse_back() {
        assert_eq!(parse_key("p0007-sac-s0"), Some((7, "sac", 0)));
        assert_eq!(parse_key("p12345-sb3-ppo-s12"), Some((12345, "sb3-ppo", 12)));
        for bad in ["p0000-ppo-s0 (copy)", "p7-sac-s0", "x0007-sac-s0", "p0007-sac-s", "p0007-SAC-s0"] {
            assert_eq!(parse_key(bad), None, "{bad}");
        }
    }
}
