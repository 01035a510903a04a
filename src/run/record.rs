//! What one job of `famjoco run` leaves: its spec (written by the run before the job
//! starts) and its record (written by the job, atomically, as its very last act: a
//! record exists exactly when the job finished). The record is a superset of
//! [`crate::aggregate::ScoreRecord`], which the aggregation reads.

use crate::agents::{Device, Method};
pub use crate::aggregate::results::{job_key, JobStatus};
use crate::recording::Mode;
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
    /// Which random streams a job's seed index selects (absent = shared, so earlier
    /// records read back and resume).
    #[serde(default, skip_serializing_if = "SeedScheme::is_shared")]
    pub seed_scheme: SeedScheme,
}

/// How seed index s becomes a job's random streams (training, environment resets,
/// evaluation).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SeedScheme {
    /// Every point's seed s uses the same streams (common random numbers: differences
    /// between methods at a point are not seed luck, but results at different points
    /// are correlated through their shared streams).
    #[default]
    Shared,
    /// Seed s at point i uses streams of its own, mixed from (s, i): points are
    /// independent samples.
    PerPoint,
}

impl SeedScheme {
    fn is_shared(&self) -> bool {
        *self == SeedScheme::Shared
    }
    pub fn name(self) -> &'static str {
        match self {
            SeedScheme::Shared => "shared",
            SeedScheme::PerPoint => "per-point",
        }
    }

    /// The stream seed of seed index `seed` at `point`.
    pub fn stream(self, seed: u64, point: usize) -> u64 {
        match self {
            SeedScheme::Shared => seed,
            // SplitMix64's finalizer of (seed, point): distinct points, distinct streams.
            SeedScheme::PerPoint => {
                let mut z = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ (point as u64).wrapping_add(0x632b_e59b_d9b4_e019);
                z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
                z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
                z ^ (z >> 31)
            }
        }
    }
}

/// How often a job saves a mid-training checkpoint (it also saves one when it receives
/// SIGTERM or SIGUSR1, then stops). Not a setting: it does not change the result.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CheckpointEvery {
    /// Every N env-steps (at the method's next boundary).
    Steps(u64),
    /// Every N seconds of the job's wall time.
    Seconds(u64),
    /// Only when a signal asks for one.
    Off,
}

impl Default for CheckpointEvery {
    /// A few minutes of work: a job killed outright loses at most that.
    fn default() -> Self {
        CheckpointEvery::Seconds(300)
    }
}

impl CheckpointEvery {
    /// `50000` (env-steps), `90s`, `5m`, `1h`, or `off`.
    pub fn parse(s: &str) -> Result<CheckpointEvery, String> {
        let s = s.trim();
        if s == "off" {
            return Ok(CheckpointEvery::Off);
        }
        let (num, unit) = s.split_at(s.find(|c: char| !c.is_ascii_digit()).unwrap_or(s.len()));
        let n: u64 = num.parse().map_err(|_| format!("`{s}`: expected env-steps (50000), a time (90s, 5m, 1h) or off"))?;
        if n == 0 {
            return Err(format!("`{s}`: must be at least 1 (or off)"));
        }
        match unit {
            "" => Ok(CheckpointEvery::Steps(n)),
            "s" => Ok(CheckpointEvery::Seconds(n)),
            "m" => Ok(CheckpointEvery::Seconds(60 * n)),
            "h" => Ok(CheckpointEvery::Seconds(3600 * n)),
            u => Err(format!("`{s}`: unknown unit `{u}` (s, m, h; none for env-steps)")),
        }
    }
}

impl std::fmt::Display for CheckpointEvery {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CheckpointEvery::Steps(n) => write!(f, "every {n} env-steps"),
            CheckpointEvery::Seconds(n) => write!(f, "every {n} s"),
            CheckpointEvery::Off => f.write_str("on signals only"),
        }
    }
}

/// Everything a job process needs.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct JobSpec {
    /// The results directory's copy of the family file.
    pub family_file: PathBuf,
    pub point: usize,
    pub method: Method,
    pub seed: u64,
    pub settings: Settings,
    pub device: Device,
    pub threads: usize,
    /// Recording mode.
    pub rerun: Mode,
    /// Where the record goes, and the job's directory for its artifacts.
    pub record: PathBuf,
    pub dir: PathBuf,
    #[serde(default)]
    pub checkpoint_every: CheckpointEvery,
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
}

impl JobRecord {
    /// A record of a job on `point` with nothing measured yet (status `ok`).
    pub fn blank(family: &crate::family::Family, spec: &JobSpec) -> JobRecord {
        let p = &family.points[spec.point];
        JobRecord {
            point: spec.point,
            method: spec.method,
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
        }
    }

    /// A record of a job whose process failed (an engine error, a crash): the run's
    /// results say what happened, and `--retry-failed` redoes it.
    pub fn failed(family: &crate::family::Family, spec: &JobSpec, reason: String) -> JobRecord {
        let mut r = JobRecord::blank(family, spec);
        r.status = JobStatus::Failed;
        r.reason = Some(reason);
        r.finished_at = now();
        r
    }

    /// The job's key (`p0007-sac-s0`).
    pub fn key(&self) -> String {
        job_key(self.point, self.method.name(), self.seed)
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

impl JobSpec {
    /// The job's key (`p0007-sac-s0`).
    pub fn key(&self) -> String {
        job_key(self.point, self.method.name(), self.seed)
    }
    /// The seed of the job's random streams (see [`SeedScheme`]).
    pub fn stream_seed(&self) -> u64 {
        self.settings.seed_scheme.stream(self.seed, self.point)
    }
}

pub fn now() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0)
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
    fn checkpoint_intervals_parse_steps_times_and_off() {
        assert_eq!(CheckpointEvery::parse("50000"), Ok(CheckpointEvery::Steps(50000)));
        assert_eq!(CheckpointEvery::parse("90s"), Ok(CheckpointEvery::Seconds(90)));
        assert_eq!(CheckpointEvery::parse("5m"), Ok(CheckpointEvery::Seconds(300)));
        assert_eq!(CheckpointEvery::parse("2h"), Ok(CheckpointEvery::Seconds(7200)));
        assert_eq!(CheckpointEvery::parse("off"), Ok(CheckpointEvery::Off));
        assert_eq!(CheckpointEvery::parse("5d").unwrap_err(), "`5d`: unknown unit `d` (s, m, h; none for env-steps)");
        assert_eq!(CheckpointEvery::parse("0").unwrap_err(), "`0`: must be at least 1 (or off)");
        assert!(CheckpointEvery::parse("soon").is_err());
        // Specs written before checkpoints read back with the default.
        assert_eq!(CheckpointEvery::default(), CheckpointEvery::Seconds(300));
    }

    #[test]
    fn seed_schemes_share_or_separate_the_streams() {
        assert_eq!(SeedScheme::Shared.stream(3, 0), 3);
        assert_eq!(SeedScheme::Shared.stream(3, 17), 3);
        let mut seen = std::collections::BTreeSet::new();
        for seed in 0..50 {
            for point in 0..200 {
                assert!(seen.insert(SeedScheme::PerPoint.stream(seed, point)), "collision at seed {seed}, point {point}");
            }
        }
        // Shared is the default and is left out of saved settings (older records resume).
        let s = Settings { steps: 1, eval_episodes: 1, hyper: serde_json::json!({}), seed_scheme: SeedScheme::default() };
        assert!(serde_json::to_value(&s).unwrap().get("seed_scheme").is_none());
        let back: Settings = serde_json::from_str(r#"{"steps":1,"eval_episodes":1,"hyper":{},"seed_scheme":"per-point"}"#).unwrap();
        assert_eq!(back.seed_scheme, SeedScheme::PerPoint);
    }
}
