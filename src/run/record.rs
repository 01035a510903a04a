//! What one job of `famjoco run` leaves: its spec (written by the run before the job
//! starts) and its record (written by the job, atomically, as its very last act: a
//! record exists exactly when the job finished). The record is a superset of
//! [`crate::aggregate::ScoreRecord`], which the aggregation reads.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The settings that determine a job's result; a resumed run must ask for the same.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Settings {
    pub steps: u64,
    pub eval_episodes: usize,
    /// The method's hyper-parameters, every field.
    pub hyper: serde_json::Value,
}

/// Everything a job process needs.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct JobSpec {
    /// The results directory's copy of the family file.
    pub family_file: PathBuf,
    pub point: usize,
    pub method: String,
    pub seed: u64,
    pub settings: Settings,
    pub device: String,
    pub threads: usize,
    /// Recording mode (`save`, `spawn`, `off`).
    pub rerun: String,
    /// Where the record goes, and the job's directory for its artifacts.
    pub record: PathBuf,
    pub dir: PathBuf,
}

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

/// A finished job.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct JobRecord {
    pub point: usize,
    pub method: String,
    pub seed: u64,
    pub status: JobStatus,
    /// Why a job diverged or failed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// The family's score metric of the final evaluation (mean over episodes), and
    /// its normalized value.
    pub score_raw: Option<f64>,
    pub score: Option<f64>,
    pub failure: Option<bool>,
    pub mean_return: Option<f64>,
    /// Task metrics of the evaluation, averaged over its episodes.
    #[serde(default)]
    pub metrics: BTreeMap<String, f64>,
    #[serde(default)]
    pub eval_returns: Vec<f64>,
    pub family: String,
    pub context: Vec<f64>,
    /// Feature name → value.
    pub context_named: BTreeMap<String, f64>,
    pub settings: Settings,
    pub train_steps: u64,
    pub train_episodes: usize,
    pub updates: u64,
    pub train_seconds: f64,
    pub eval_seconds: f64,
    pub wall_seconds: f64,
    /// Training env-steps per second (including updates).
    pub steps_per_second: f64,
    /// MuJoCo warnings during training and during the evaluation.
    pub warnings_train: u64,
    pub warnings_eval: u64,
    pub device: String,
    pub threads: usize,
    /// Saved artifacts, relative to the results directory.
    #[serde(default)]
    pub policy: Option<String>,
    /// FNV-1a 64 digest (hex) of the saved policy file: `replay` refuses a policy file
    /// that is not the one this job wrote.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub policy_digest: Option<String>,
    #[serde(default)]
    pub state: Option<String>,
    #[serde(default)]
    pub recording: Option<String>,
    pub famjoco_version: String,
    /// Unix time the job finished.
    pub finished_at: u64,
}

impl JobRecord {
    /// A record of a job on `point` with nothing measured yet (status `ok`).
    pub fn blank(family: &crate::family::Family, point: usize, method: &str, seed: u64, settings: Settings, device: &str, threads: usize) -> JobRecord {
        let p = &family.points[point];
        JobRecord {
            point,
            method: method.to_string(),
            seed,
            status: JobStatus::Ok,
            reason: None,
            score_raw: None,
            score: None,
            failure: None,
            mean_return: None,
            metrics: BTreeMap::new(),
            eval_returns: vec![],
            family: family.name.clone(),
            context: p.context.clone(),
            context_named: family.features.iter().map(|f| f.name.clone()).zip(p.context.iter().copied()).collect(),
            settings,
            train_steps: 0,
            train_episodes: 0,
            updates: 0,
            train_seconds: 0.0,
            eval_seconds: 0.0,
            wall_seconds: 0.0,
            steps_per_second: 0.0,
            warnings_train: 0,
            warnings_eval: 0,
            device: device.to_string(),
            threads,
            policy: None,
            policy_digest: None,
            state: None,
            recording: None,
            famjoco_version: env!("CARGO_PKG_VERSION").into(),
            finished_at: 0,
        }
    }
}

/// The file name stem of a job: `p0007-sac-s0`.
pub fn job_key(point: usize, method: &str, seed: u64) -> String {
    format!("p{point:04}-{method}-s{seed}")
}

pub fn record_path(out: &Path, key: &str) -> PathBuf {
    out.join("records").join(format!("{key}.json"))
}

pub fn job_dir(out: &Path, key: &str) -> PathBuf {
    out.join("jobs").join(key)
}

pub fn now() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0)
}

/// FNV-1a, 64 bits, of a file's bytes, as 16 hex digits: a cheap identity check for a
/// saved policy (not a security hash; it detects a swapped or damaged file).
pub fn file_digest(path: &Path) -> std::io::Result<String> {
    let bytes = std::fs::read(path)?;
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    Ok(format!("{h:016x}"))
}
