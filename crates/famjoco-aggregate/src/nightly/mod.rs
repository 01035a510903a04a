//! Nightly benchmark history: one record per night per suite entry, the baselines a
//! night is compared with, the regressions flagged, and the report.
//!
//! The history is a directory holding `history.jsonl`, one JSON record per line
//! (night, entry) — JSON lines because a team keeps it in git or on shared storage:
//! appends are one line, diffs are per night, any tool reads it, and a few thousand
//! records are read whole in milliseconds (no query needs an index). Every write
//! rewrites the file atomically (temporary file, then rename) with the night's record
//! replacing any earlier one of the same (night, entry): re-running a night never
//! duplicates it.
//!
//! Regression rules (per entry and method, against the median of the last K *good*
//! nights before — complete, and not themselves flagged for that kind):
//! - **score**: the baseline lies above the night's bootstrap interval (over seeds,
//!   within points) *and* the drop is at least the entry's minimum effect;
//! - **throughput**: env-steps/s below `threshold` × the baseline, where only nights
//!   on the same machine (CPU model, cores, host) count.

mod analysis;
mod history;
mod report;

pub use analysis::{analyze, flags_of, Flag, Kind, Series, Step};
pub use history::{History, HISTORY_FILE};
pub use report::write_report;

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// A history that cannot be read or written: a damaged file is the user's to repair
/// (exit status 2); failing to read or write one (a full disk, a read-only directory)
/// is not (exit status 1).
#[derive(Debug, thiserror::Error)]
pub enum HistoryError {
    #[error("{file}: {msg}")]
    Bad { file: String, msg: String },
    #[error("{path}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    /// A trend chart that could not be drawn or written.
    #[error(transparent)]
    Chart(#[from] crate::charts::ChartError),
}

impl HistoryError {
    pub fn is_usage(&self) -> bool {
        matches!(self, HistoryError::Bad { .. })
    }
}

fn io(path: &Path, source: std::io::Error) -> HistoryError {
    HistoryError::Io { path: path.display().to_string(), source }
}

/// Where and with what a night ran (the results' provenance: build, libraries, CPU,
/// numeric modes).
pub use famjoco_results::Provenance;

/// The entry's regression rule, stored with every record so a report needs only the
/// history.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Rule {
    /// The smallest drop of the normalized estimate that counts (on top of leaving the
    /// bootstrap interval).
    pub min_effect: f64,
    /// A throughput below this fraction of the baseline is a regression.
    pub throughput_threshold: f64,
    /// K: the baseline is the median of the last K good nights.
    pub baseline_nights: usize,
}

/// One method's result on one night.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MethodNight {
    /// The importance-weighted estimate of the normalized score (E_R over the entry's
    /// selection) and its stratified-bootstrap 95 % interval over seeds.
    pub estimate: f64,
    pub ci_low: f64,
    pub ci_high: f64,
    /// The estimate from each seed alone (seed s's score at every point).
    pub seed_estimates: Vec<f64>,
    /// Training throughput: env-steps over training seconds, summed over its jobs.
    pub steps_per_second: f64,
    pub jobs: usize,
    /// Jobs that failed or diverged (the estimate is then over the others).
    pub failed: usize,
}

/// One night of one suite entry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NightRecord {
    /// The night's name (a date, `YYYY-MM-DD`, unless given), and an optional label.
    pub night: String,
    pub label: Option<String>,
    pub entry: String,
    pub family: String,
    /// When the record was written (UTC, RFC 3339).
    pub recorded_at: String,
    pub provenance: Provenance,
    /// A hash of everything that defines the entry's jobs (family file, selection,
    /// methods, seeds, steps, evaluation, overrides): nights compare only within one.
    pub settings_hash: String,
    pub rule: Rule,
    /// Every job finished `ok`.
    pub complete: bool,
    pub wall_seconds: f64,
    pub methods: BTreeMap<String, MethodNight>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};

    fn prov(cpu: &str) -> Provenance {
        Provenance {
            famjoco: "0.1.0".into(),
            commit: Some("abc".into()),
            mujoco: "2.2.2".into(),
            libtorch: Some("2.13.0".into()),
            cpu: cpu.into(),
            cores: 2,
            host: "ci".into(),
            mujoco_source: None,
            cpu_features: vec![],
            numerics: None,
        }
    }

    /// A night whose methods draw `seeds` seed estimates around `mean` (sd `sd`), the
    /// interval from a bootstrap over those seeds (as famjoco computes it over points ×
    /// seeds), and throughput `sps`.
    fn night(day: usize, entry: &str, methods: &[(&str, f64, f64)], rng: &mut StdRng, cpu: &str) -> NightRecord {
        let mut m = BTreeMap::new();
        for &(name, mean, sps) in methods {
            let seeds: Vec<f64> = (0..5).map(|_| mean + 0.03 * normal(rng)).collect();
            let per_point: Vec<Vec<f64>> = vec![seeds.clone()];
            let (lo, hi) = crate::stats::bootstrap_ci(&[1.0], &per_point, 2000, 0.95, day as u64);
            let est = seeds.iter().sum::<f64>() / seeds.len() as f64;
            let sps = sps * (1.0 + 0.02 * normal(rng));
            m.insert(
                name.to_string(),
                MethodNight { estimate: est, ci_low: lo, ci_high: hi, seed_estimates: seeds, steps_per_second: sps, jobs: 5, failed: 0 },
            );
        }
        NightRecord {
            night: format!("2026-{:02}-{:02}", 1 + day / 28, 1 + day % 28),
            label: None,
            entry: entry.into(),
            family: "pendulum5".into(),
            recorded_at: "2026-12-15T00:00:00Z".into(),
            provenance: prov(cpu),
            settings_hash: "h".into(),
            rule: Rule { min_effect: 0.05, throughput_threshold: 0.9, baseline_nights: 7 },
            complete: true,
            wall_seconds: 60.0,
            methods: m,
        }
    }

    fn normal(rng: &mut StdRng) -> f64 {
        // Box–Muller.
        let (u, v): (f64, f64) = (rng.gen_range(1e-12..1.0), rng.gen_range(0.0..1.0));
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }

    #[test]
    fn a_planted_score_drop_and_a_planted_throughput_drop_are_flagged_where_they_are() {
        let mut rng = StdRng::seed_from_u64(1);
        let mut h = Vec::new();
        for d in 0..20 {
            let sac = if d == 12 { 0.60 } else { 0.80 };
            let ppo_sps = if d == 16 { 0.7 * 8000.0 } else { 8000.0 };
            h.push(night(d, "pendulum", &[("sac", sac, 110.0), ("ppo", 0.5, ppo_sps)], &mut rng, "cpu"));
            h.push(night(d, "cartpole", &[("ppo", 0.9, 7000.0)], &mut rng, "cpu"));
        }
        let s = analyze(&h, None);
        let flags: Vec<Flag> =
            s.iter().flat_map(|x| x.steps.iter()).flat_map(|st| st.score_flag.iter().chain(st.throughput_flag.iter()).cloned()).collect();
        assert_eq!(flags.len(), 2, "{flags:#?}");
        let score = flags.iter().find(|f| f.kind == Kind::Score).unwrap();
        assert_eq!((score.entry.as_str(), score.method.as_str(), score.night.as_str()), ("pendulum", "sac", h[24].night.as_str()));
        let tp = flags.iter().find(|f| f.kind == Kind::Throughput).unwrap();
        assert_eq!((tp.entry.as_str(), tp.method.as_str(), tp.night.as_str()), ("pendulum", "ppo", h[32].night.as_str()));
        assert!(tp.detail.contains("ratio 0.7"), "{}", tp.detail);
        // The flagged night does not enter the next baselines.
        let sac = s.iter().find(|x| x.entry == "pendulum" && x.method == "sac").unwrap();
        assert!((sac.steps[13].score_baseline.unwrap() - 0.8).abs() < 0.03);
        assert_eq!(flags_of(&s, &h[24].night, None).len(), 1);
    }

    #[test]
    fn fifty_nights_of_noise_raise_at_most_one_alarm() {
        let mut rng = StdRng::seed_from_u64(7);
        let h: Vec<NightRecord> =
            (0..50).map(|d| night(d, "swimmer", &[("ppo", 0.7, 6000.0), ("trpo", 0.6, 5000.0)], &mut rng, "cpu")).collect();
        let s = analyze(&h, None);
        let n: usize =
            s.iter().flat_map(|x| x.steps.iter()).map(|st| st.score_flag.is_some() as usize + st.throughput_flag.is_some() as usize).sum();
        assert!(n <= 1, "{n} false alarms");
    }

    #[test]
    fn throughput_is_compared_on_the_same_machine_only() {
        let mut rng = StdRng::seed_from_u64(3);
        let mut h: Vec<NightRecord> = (0..8).map(|d| night(d, "e", &[("sac", 0.8, 110.0)], &mut rng, "fast cpu")).collect();
        // A slower machine joins: half the speed, not a regression of famjoco.
        h.extend((8..12).map(|d| night(d, "e", &[("sac", 0.8, 55.0)], &mut rng, "slow cpu")));
        let s = analyze(&h, None);
        assert!(s[0].steps.iter().all(|st| st.throughput_flag.is_none()));
        assert!(s[0].steps[8].throughput_baseline.is_none(), "the first night on a machine has no baseline");
    }

    #[test]
    fn a_rerun_night_replaces_its_record_and_the_file_survives_reading_back() {
        let dir = tempfile::tempdir().unwrap();
        let mut rng = StdRng::seed_from_u64(3);
        let mut h = History::load(dir.path()).unwrap();
        assert!(h.records.is_empty());
        let a = night(0, "e", &[("sac", 0.8, 110.0)], &mut rng, "cpu");
        h.upsert(a.clone()).unwrap();
        let mut b = a.clone();
        b.wall_seconds = 99.0;
        h.upsert(b.clone()).unwrap();
        h.upsert(night(1, "e", &[("sac", 0.8, 110.0)], &mut rng, "cpu")).unwrap();
        let back = History::load(dir.path()).unwrap();
        assert_eq!(back.records.len(), 2);
        // The rerun's record replaced the first (floats read back to the last digit or so).
        assert_eq!(back.records[0].wall_seconds, 99.0);
        assert!((back.records[0].methods["sac"].steps_per_second - b.methods["sac"].steps_per_second).abs() < 1e-9);
        std::fs::write(History::path(dir.path()), "{not json\n").unwrap();
        let e = History::load(dir.path()).err().unwrap().to_string();
        assert!(e.contains("history.jsonl: line 1: not a night record"), "{e}");
    }
}
