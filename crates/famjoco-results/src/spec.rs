//! What a job is asked: its [`JobSpec`], written by the run into the job's directory
//! before the job starts (`jobs/KEY/spec.json`), and the [`Settings`] that determine
//! its result (a resumed run must ask for the same).

use crate::Method;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::path::PathBuf;

/// The settings that determine a job's result; a resumed run must ask for the same.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Settings {
    pub steps: u64,
    pub eval_episodes: usize,
    /// The method's hyper-parameters, every field, as the method's registry entry writes
    /// them (its `Config` as JSON; which method is the job's `method`).
    pub hyper: serde_json::Value,
    /// Which random streams a job's seed index selects (absent = shared, so earlier
    /// records read back and resume).
    #[serde(default, skip_serializing_if = "SeedScheme::is_shared")]
    pub seed_scheme: SeedScheme,
    /// An external method's declaration (absent: a built-in method).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub external: Option<crate::external::ExternalMethod>,
}

impl Settings {
    /// The counts within [`crate::limits`] (a spec is checked again when a job reads it:
    /// a hand-edited one is refused, not run).
    pub fn check(&self) -> Result<(), String> {
        crate::limits::STEPS.check(self.steps)?;
        crate::limits::EVAL_EPISODES.check(self.eval_episodes as u64)?;
        Ok(())
    }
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
    pub const ALL: [SeedScheme; 2] = [SeedScheme::Shared, SeedScheme::PerPoint];

    fn is_shared(&self) -> bool {
        *self == SeedScheme::Shared
    }
    pub fn name(self) -> &'static str {
        match self {
            SeedScheme::Shared => "shared",
            SeedScheme::PerPoint => "per-point",
        }
    }
    pub fn from_name(name: &str) -> Option<SeedScheme> {
        SeedScheme::ALL.into_iter().find(|s| s.name() == name)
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
    /// The longest time interval: ten years (a clock never reaches the next checkpoint
    /// beyond it, and `Instant` arithmetic stays in range).
    pub const MAX_SECONDS: u64 = 10 * 365 * 24 * 3600;

    /// `50000` (env-steps), `90s`, `5m`, `1h`, or `off`.
    pub fn parse(s: &str) -> Result<CheckpointEvery, String> {
        let s = s.trim();
        if s == "off" {
            return Ok(CheckpointEvery::Off);
        }
        let (num, unit) = s.split_at(s.find(|c: char| !c.is_ascii_digit()).unwrap_or(s.len()));
        let expected = || format!("`{s}`: expected env-steps (50000), a time (90s, 5m, 1h) or off");
        let n: u64 = num.parse().map_err(|_| expected())?;
        if n == 0 {
            return Err(format!("`{s}`: must be at least 1 (or off)"));
        }
        let seconds = |k: u64| match n.checked_mul(k).filter(|&t| t <= Self::MAX_SECONDS) {
            Some(t) => Ok(CheckpointEvery::Seconds(t)),
            None => Err(format!("`{s}`: more than ten years (at most {} s); use `off` for signals only", Self::MAX_SECONDS)),
        };
        match unit {
            "" => Ok(CheckpointEvery::Steps(n)),
            "s" => seconds(1),
            "m" => seconds(60),
            "h" => seconds(3600),
            u => Err(format!("`{s}`: unknown unit `{u}` (s, m, h; none for env-steps)")),
        }
    }
}

impl fmt::Display for CheckpointEvery {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CheckpointEvery::Steps(n) => write!(f, "every {n} env-steps"),
            CheckpointEvery::Seconds(n) => write!(f, "every {n} s"),
            CheckpointEvery::Off => f.write_str("on signals only"),
        }
    }
}

/// Where a job's networks live: `cpu`, `cuda` (device 0) or `cuda:N`. Parsing checks
/// the spelling; whether this build and machine have the device is the agents' check.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub enum Device {
    Cpu,
    Cuda(usize),
}

impl std::str::FromStr for Device {
    type Err = String;
    fn from_str(s: &str) -> Result<Device, String> {
        match s {
            "cpu" => Ok(Device::Cpu),
            "cuda" => Ok(Device::Cuda(0)),
            _ => s
                .strip_prefix("cuda:")
                .and_then(|n| n.parse().ok())
                .map(Device::Cuda)
                .ok_or_else(|| "expected cpu, cuda or cuda:N".to_string()),
        }
    }
}

impl TryFrom<String> for Device {
    type Error = String;
    fn try_from(s: String) -> Result<Device, String> {
        s.parse()
    }
}

impl From<Device> for String {
    fn from(d: Device) -> String {
        d.to_string()
    }
}

impl fmt::Display for Device {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Device::Cpu => f.write_str("cpu"),
            Device::Cuda(n) => write!(f, "cuda:{n}"),
        }
    }
}

/// Where a job's rerun recording goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RecordingMode {
    /// An `.rrd` file (`jobs/KEY/recording.rrd`).
    Save,
    /// A live viewer (started if none is running).
    Spawn,
    Off,
}

impl RecordingMode {
    pub const ALL: [RecordingMode; 3] = [RecordingMode::Save, RecordingMode::Spawn, RecordingMode::Off];

    pub fn parse(s: &str) -> Option<RecordingMode> {
        RecordingMode::ALL.into_iter().find(|m| m.name() == s)
    }
    pub fn name(self) -> &'static str {
        match self {
            RecordingMode::Save => "save",
            RecordingMode::Spawn => "spawn",
            RecordingMode::Off => "off",
        }
    }
}

impl fmt::Display for RecordingMode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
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
    pub rerun: RecordingMode,
    /// Where the record goes, and the job's directory for its artifacts.
    pub record: PathBuf,
    pub dir: PathBuf,
    #[serde(default)]
    pub checkpoint_every: CheckpointEvery,
    /// How the job's numeric libraries choose their code paths (absent: reproducible).
    #[serde(default)]
    pub numerics: crate::Numerics,
}

/// The environment seed of a job's final evaluation, from the seed of its streams
/// ([`JobSpec::stream_seed`]): distinct from every training seed's stream.
pub fn eval_seed(stream_seed: u64) -> u64 {
    stream_seed ^ 0x00e7_a100_0000_0000
}

impl JobSpec {
    /// The job's key (`p0007-sac-s0`).
    pub fn key(&self) -> String {
        crate::job_key(self.point, self.method.as_str(), self.seed)
    }
    /// The seed of the job's random streams (see [`SeedScheme`]).
    pub fn stream_seed(&self) -> u64 {
        self.settings.seed_scheme.stream(self.seed, self.point)
    }
    /// The layout of the results directory the job belongs to.
    pub fn layout(&self) -> crate::Layout {
        crate::Layout::of_record(&self.record)
    }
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
    fn a_checkpoint_interval_beyond_ten_years_is_refused_not_an_overflow() {
        for s in ["18446744073709551615s", "18446744073709551615h", "400000000s", "99999999999999999999s"] {
            let e = CheckpointEvery::parse(s).unwrap_err();
            assert!(e.contains("more than ten years") || e.contains("expected env-steps"), "{s}: {e}");
        }
        assert_eq!(CheckpointEvery::parse("87600h"), Ok(CheckpointEvery::Seconds(CheckpointEvery::MAX_SECONDS)));
        assert_eq!(CheckpointEvery::parse("18446744073709551615"), Ok(CheckpointEvery::Steps(u64::MAX)));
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
        let s = Settings { steps: 1, eval_episodes: 1, hyper: serde_json::json!({}), seed_scheme: SeedScheme::default(), external: None };
        assert!(serde_json::to_value(&s).unwrap().get("seed_scheme").is_none());
        let back: Settings = serde_json::from_str(r#"{"steps":1,"eval_episodes":1,"hyper":{},"seed_scheme":"per-point"}"#).unwrap();
        assert_eq!(back.seed_scheme, SeedScheme::PerPoint);
        assert_eq!(SeedScheme::from_name("per-point"), Some(SeedScheme::PerPoint));
    }

    #[test]
    fn devices_and_recording_modes_parse_their_spellings() {
        assert_eq!("cuda:2".parse::<Device>(), Ok(Device::Cuda(2)));
        assert_eq!("cuda".parse::<Device>(), Ok(Device::Cuda(0)));
        assert!("gpu".parse::<Device>().is_err());
        assert_eq!(RecordingMode::parse("spawn"), Some(RecordingMode::Spawn));
        assert_eq!(serde_json::to_string(&RecordingMode::Off).unwrap(), "\"off\"");
    }
}
