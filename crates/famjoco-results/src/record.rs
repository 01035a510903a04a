//! What a job leaves: its [`JobRecord`], written by the job process atomically as its
//! very last act (a record exists exactly when the job finished), and how it ended
//! ([`JobStatus`]).

use crate::spec::{Device, JobSpec, Settings};
use crate::Method;
use famjoco_family::Family;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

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
    pub method: Method,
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
    /// The learning curve: `[env-steps done, return]` at the end of every training
    /// episode (raw rewards; the exploring policy), across every resumed segment.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub train_curve: Vec<(u64, f64)>,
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
    pub device: Device,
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
    /// Mid-training checkpoints saved, and the seconds spent saving them (part of
    /// `train_seconds`).
    #[serde(default)]
    pub checkpoints: u64,
    #[serde(default)]
    pub checkpoint_seconds: f64,
    /// The env-steps at which training resumed from a checkpoint (empty: one go).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub resumed_at: Vec<u64>,
    pub famjoco_version: String,
    /// Unix time the job finished.
    pub finished_at: u64,
    /// An external method's training command: how it was called and how it ended.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub command: Option<crate::external::CommandRun>,
    /// Where and with what the job ran (records written before famjoco kept it have none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub provenance: Option<crate::Provenance>,
}

impl JobRecord {
    /// A record of a job on `point` with nothing measured yet (status `ok`).
    pub fn blank(family: &Family, spec: &JobSpec) -> JobRecord {
        let p = &family.points[spec.point];
        JobRecord {
            point: spec.point,
            method: spec.method.clone(),
            seed: spec.seed,
            status: JobStatus::Ok,
            reason: None,
            score_raw: None,
            score: None,
            failure: None,
            mean_return: None,
            metrics: BTreeMap::new(),
            eval_returns: vec![],
            train_curve: vec![],
            family: family.name.clone(),
            context: p.context.clone(),
            context_named: family.features.iter().map(|f| f.name.clone()).zip(p.context.iter().copied()).collect(),
            settings: spec.settings.clone(),
            train_steps: 0,
            train_episodes: 0,
            updates: 0,
            train_seconds: 0.0,
            eval_seconds: 0.0,
            wall_seconds: 0.0,
            steps_per_second: 0.0,
            warnings_train: 0,
            warnings_eval: 0,
            device: spec.device,
            threads: spec.threads,
            policy: None,
            policy_digest: None,
            state: None,
            recording: None,
            checkpoints: 0,
            checkpoint_seconds: 0.0,
            resumed_at: vec![],
            famjoco_version: env!("CARGO_PKG_VERSION").into(),
            finished_at: 0,
            provenance: None,
            command: None,
        }
    }

    /// A record of a job whose process failed (an engine error, a crash): the run's
    /// results say what happened, and `--retry-failed` redoes it.
    pub fn failed(family: &Family, spec: &JobSpec, reason: String) -> JobRecord {
        let mut r = JobRecord::blank(family, spec);
        r.status = JobStatus::Failed;
        r.reason = Some(reason);
        r.finished_at = now();
        r
    }

    /// The job's key (`p0007-sac-s0`).
    pub fn key(&self) -> String {
        crate::job_key(self.point, self.method.as_str(), self.seed)
    }

    /// One line for the run's log: the score, or the status and why.
    pub fn describe(&self) -> String {
        match self.status {
            JobStatus::Ok => format!(
                "ok, score {:.4} (return {:.1}) in {:.0} s, {:.0} env-steps/s",
                self.score.unwrap_or(f64::NAN),
                self.mean_return.unwrap_or(f64::NAN),
                self.wall_seconds,
                self.steps_per_second
            ),
            s => format!("{s}: {}", self.reason.clone().unwrap_or_default()),
        }
    }
}

/// Unix time now, in seconds.
pub fn now() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0)
}

/// Today's UTC date, YYYY-MM-DD.
pub fn today() -> String {
    let secs = now();
    let days = (secs / 86_400) as i64;
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + (m <= 2) as i64;
    format!("{y:04}-{m:02}-{d:02}")
}

/// FNV-1a, 64 bits, of a file's bytes, as 16 hex digits: a cheap identity check for a
/// saved policy (not a security hash; it detects a swapped or damaged file).
pub fn file_digest(path: &Path) -> std::io::Result<String> {
    Ok(fnv_hex(&std::fs::read(path)?))
}

/// FNV-1a, 64 bits, of `bytes`, as 16 hex digits.
pub fn fnv_hex(bytes: &[u8]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    format!("{h:016x}")
}

#[cfg(test)]
mod tests {
    use super::*;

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

    #[test]
    fn today_is_a_date() {
        let d = today();
        assert_eq!(d.len(), 10);
        assert!(d.starts_with("20") && d.as_bytes()[4] == b'-' && d.as_bytes()[7] == b'-', "{d}");
    }

    #[test]
    fn fnv_is_the_published_function() {
        // FNV-1a 64 test vectors.
        assert_eq!(fnv_hex(b""), "cbf29ce484222325");
        assert_eq!(fnv_hex(b"a"), "af63dc4c8601ec8c");
    }
}
