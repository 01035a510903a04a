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

use crate::stats::percentile;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The history file inside a history directory.
pub const HISTORY_FILE: &str = "history.jsonl";

#[derive(Debug, thiserror::Error)]
pub enum HistoryError {
    #[error("{file}: {msg}")]
    Bad { file: String, msg: String },
}

fn bad(file: &Path, msg: impl Into<String>) -> HistoryError {
    HistoryError::Bad { file: file.display().to_string(), msg: msg.into() }
}

/// Where and with what a night ran.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    pub famjoco: String,
    /// The git commit famjoco was built from (`-dirty` with local changes), if any.
    pub commit: Option<String>,
    pub mujoco: String,
    pub libtorch: Option<String>,
    pub cpu: String,
    pub cores: usize,
    pub host: String,
}

impl Provenance {
    /// Throughput is compared only between nights with the same key.
    pub fn machine(&self) -> String {
        format!("{} × {} on {}", self.cpu, self.cores, self.host)
    }
}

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

/// A history directory's records, in night order.
pub struct History {
    pub dir: PathBuf,
    pub records: Vec<NightRecord>,
}

impl History {
    pub fn path(dir: &Path) -> PathBuf {
        dir.join(HISTORY_FILE)
    }

    /// Read `dir`'s history (empty if it has none yet).
    pub fn load(dir: &Path) -> Result<History, HistoryError> {
        let path = History::path(dir);
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => String::new(),
            Err(e) => return Err(bad(&path, e.to_string())),
        };
        let mut records = Vec::new();
        for (i, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
            let r: NightRecord = serde_json::from_str(line).map_err(|e| bad(&path, format!("line {}: not a night record: {e}", i + 1)))?;
            records.push(r);
        }
        let mut h = History { dir: dir.to_path_buf(), records };
        h.sort();
        Ok(h)
    }

    fn sort(&mut self) {
        self.records.sort_by(|a, b| (&a.night, &a.label, &a.entry).cmp(&(&b.night, &b.label, &b.entry)));
    }

    /// Add `r`, replacing the record of the same night, label and entry, and write
    /// the file atomically.
    pub fn upsert(&mut self, r: NightRecord) -> Result<(), HistoryError> {
        self.records.retain(|x| !(x.night == r.night && x.label == r.label && x.entry == r.entry));
        self.records.push(r);
        self.sort();
        let path = History::path(&self.dir);
        std::fs::create_dir_all(&self.dir).map_err(|e| bad(&self.dir, e.to_string()))?;
        let mut text = String::new();
        for r in &self.records {
            text += &serde_json::to_string(r).map_err(|e| bad(&path, e.to_string()))?;
            text.push('\n');
        }
        famjoco_atomic::write(&path, text.as_bytes()).map_err(|e| bad(&path, e.to_string()))
    }
}

/// What is flagged.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Kind {
    Score,
    Throughput,
}

/// A flagged regression.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Flag {
    pub night: String,
    pub label: Option<String>,
    pub entry: String,
    pub method: String,
    pub kind: Kind,
    pub value: f64,
    pub baseline: f64,
    /// What the rule saw, in words.
    pub detail: String,
}

/// One night of one (entry, method) series, with its baselines and flags.
#[derive(Debug, Clone, Serialize)]
pub struct Step {
    pub night: String,
    pub label: Option<String>,
    pub estimate: f64,
    pub ci_low: f64,
    pub ci_high: f64,
    pub steps_per_second: f64,
    pub machine: String,
    pub complete: bool,
    /// The median of the last K good nights before this one (none for the first).
    pub score_baseline: Option<f64>,
    pub throughput_baseline: Option<f64>,
    pub score_flag: Option<Flag>,
    pub throughput_flag: Option<Flag>,
}

/// Every (entry, method) series of a history, night by night.
#[derive(Debug, Clone, Serialize)]
pub struct Series {
    pub entry: String,
    pub method: String,
    pub family: String,
    pub rule: Rule,
    pub steps: Vec<Step>,
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    percentile(v, 0.5)
}

/// Analyze a history: per (entry, method), in night order, each night against the
/// median of the last K good nights before it (`k` overrides the entries' own K).
/// Nights of another settings hash than the latest night's start a new series: a
/// changed entry is not compared with what it was.
pub fn analyze(records: &[NightRecord], k: Option<usize>) -> Vec<Series> {
    let mut keys: Vec<(String, String)> = Vec::new();
    for r in records {
        for m in r.methods.keys() {
            let key = (r.entry.clone(), m.clone());
            if !keys.contains(&key) {
                keys.push(key);
            }
        }
    }
    let mut out = Vec::new();
    for (entry, method) in keys {
        let rows: Vec<&NightRecord> = records.iter().filter(|r| r.entry == entry && r.methods.contains_key(&method)).collect();
        let Some(&last) = rows.last() else { continue };
        let hash = last.settings_hash.clone();
        let rows: Vec<&NightRecord> = rows.into_iter().filter(|r| r.settings_hash == hash).collect();
        let rule = last.rule;
        let kk = k.unwrap_or(rule.baseline_nights).max(1);
        let mut steps: Vec<Step> = Vec::new();
        for r in rows {
            let m = &r.methods[&method];
            let machine = r.provenance.machine();
            let good_score: Vec<f64> = steps.iter().filter(|s| s.complete && s.score_flag.is_none()).map(|s| s.estimate).collect();
            let good_sps: Vec<f64> = steps
                .iter()
                .filter(|s| s.complete && s.throughput_flag.is_none() && s.machine == machine)
                .map(|s| s.steps_per_second)
                .collect();
            let last_k = |v: &[f64]| -> Option<f64> {
                let mut tail = v[v.len().saturating_sub(kk)..].to_vec();
                (!tail.is_empty()).then(|| median(&mut tail))
            };
            let (sb, tb) = (last_k(&good_score), last_k(&good_sps));
            let flag = |kind: Kind, value: f64, baseline: f64, detail: String| Flag {
                night: r.night.clone(),
                label: r.label.clone(),
                entry: entry.clone(),
                method: method.clone(),
                kind,
                value,
                baseline,
                detail,
            };
            let score_flag = sb.and_then(|b| {
                let drop = b - m.estimate;
                (b > m.ci_high && drop >= r.rule.min_effect).then(|| {
                    flag(
                        Kind::Score,
                        m.estimate,
                        b,
                        format!(
                            "estimate {:.3} [{:.3}, {:.3}] vs baseline {b:.3} (median of {} good nights): drop {drop:.3} ≥ minimum effect {}, baseline outside the interval",
                            m.estimate,
                            m.ci_low,
                            m.ci_high,
                            good_score.len().min(kk),
                            r.rule.min_effect
                        ),
                    )
                })
            });
            let throughput_flag = tb.and_then(|b| {
                let ratio = m.steps_per_second / b;
                (ratio < r.rule.throughput_threshold).then(|| {
                    flag(
                        Kind::Throughput,
                        m.steps_per_second,
                        b,
                        format!(
                            "{:.0} env-steps/s vs baseline {b:.0} on {machine} (median of {} good nights): ratio {ratio:.3} < {}",
                            m.steps_per_second,
                            good_sps.len().min(kk),
                            r.rule.throughput_threshold
                        ),
                    )
                })
            });
            steps.push(Step {
                night: r.night.clone(),
                label: r.label.clone(),
                estimate: m.estimate,
                ci_low: m.ci_low,
                ci_high: m.ci_high,
                steps_per_second: m.steps_per_second,
                machine,
                complete: r.complete,
                score_baseline: sb,
                throughput_baseline: tb,
                score_flag,
                throughput_flag,
            });
        }
        out.push(Series { entry, method, family: last.family.clone(), rule, steps });
    }
    out
}

/// The flags of one night (its name and label) across every series.
pub fn flags_of(series: &[Series], night: &str, label: Option<&str>) -> Vec<Flag> {
    series
        .iter()
        .flat_map(|s| s.steps.iter())
        .filter(|st| st.night == night && st.label.as_deref() == label)
        .flat_map(|st| st.score_flag.iter().chain(st.throughput_flag.iter()).cloned())
        .collect()
}

/// Write the report: `REPORT/README.md` (per entry and method: the trend charts and the
/// last nights as a table, flagged regressions marked), the charts under
/// `REPORT/charts/`, and `REPORT/summary.json` for dashboards.
pub fn write_report(series: &[Series], out: &Path, last_rows: usize) -> Result<Vec<PathBuf>, HistoryError> {
    let charts_dir = out.join("charts");
    let mut written = Vec::new();
    let mut md = String::from("# famjoco nightly benchmarks\n\n");
    let all_flags: Vec<&Flag> =
        series.iter().flat_map(|s| s.steps.iter()).flat_map(|st| st.score_flag.iter().chain(st.throughput_flag.iter())).collect();
    let latest = series.iter().filter_map(|s| s.steps.last()).map(|st| st.night.clone()).max().unwrap_or_default();
    let latest_flags: Vec<&&Flag> = all_flags.iter().filter(|f| f.night == latest).collect();
    md += &format!(
        "Latest night: **{latest}**. {} regression(s) flagged on it, {} over the whole history.\n\n",
        latest_flags.len(),
        all_flags.len()
    );
    if !latest_flags.is_empty() {
        md += "| entry | method | kind | value | baseline | rule |\n|---|---|---|---|---|---|\n";
        for f in &latest_flags {
            md += &format!("| {} | {} | {:?} | {:.3} | {:.3} | {} |\n", f.entry, f.method, f.kind, f.value, f.baseline, f.detail);
        }
        md.push('\n');
    }
    md += "Rules: a score regression is a drop of the importance-weighted normalized estimate by at least the entry's minimum effect with the baseline (median of the last K good nights) above the night's 95 % bootstrap interval over seeds; a throughput regression is env-steps/s below the threshold × the baseline, nights on the same machine only. Flagged nights are marked in red and do not enter later baselines.\n\n";
    for s in series {
        let stem = format!("{}-{}", s.entry, s.method);
        md += &format!(
            "## {} — {} ({})\n\nminimum effect {}, throughput threshold {}, K = {}\n\n",
            s.entry, s.method, s.family, s.rule.min_effect, s.rule.throughput_threshold, s.rule.baseline_nights
        );
        let names: Vec<String> = s.steps.iter().map(|st| st.night.clone()).collect();
        use crate::charts::TrendPoint;
        let score: Vec<TrendPoint> = s
            .steps
            .iter()
            .map(|st| TrendPoint {
                value: st.estimate,
                interval: Some((st.ci_low, st.ci_high)),
                baseline: st.score_baseline,
                flagged: st.score_flag.is_some(),
            })
            .collect();
        let sps: Vec<TrendPoint> = s
            .steps
            .iter()
            .map(|st| TrendPoint {
                value: st.steps_per_second,
                interval: None,
                baseline: st.throughput_baseline,
                flagged: st.throughput_flag.is_some(),
            })
            .collect();
        let charts = [
            ("score", "normalized estimate, 95 % interval", "normalized score", &score),
            ("throughput", "training throughput", "env-steps/s", &sps),
        ];
        for (suffix, title, y, points) in charts {
            let stem_path = charts_dir.join(format!("{stem}-{suffix}"));
            let title = format!("{} / {}: {title}", s.entry, s.method);
            let files = crate::charts::trend_chart(&stem_path, &title, y, &names, points)
                .map_err(|e| HistoryError::Bad { file: e.file, msg: e.msg })?;
            written.extend(files);
        }
        md += &format!("![score](charts/{stem}-score.svg) ![throughput](charts/{stem}-throughput.svg)\n\n");
        md += "| night | estimate [95 % interval] | baseline | env-steps/s | baseline | machine | |\n|---|---|---|---|---|---|---|\n";
        for st in s.steps.iter().rev().take(last_rows) {
            let mut marks = Vec::new();
            if st.score_flag.is_some() {
                marks.push("**score regression**");
            }
            if st.throughput_flag.is_some() {
                marks.push("**throughput regression**");
            }
            if !st.complete {
                marks.push("incomplete");
            }
            let opt = |v: Option<f64>, d: usize| v.map_or("—".to_string(), |x| format!("{x:.d$}"));
            md += &format!(
                "| {}{} | {:.3} [{:.3}, {:.3}] | {} | {:.0} | {} | {} | {} |\n",
                st.night,
                st.label.as_ref().map(|l| format!(" ({l})")).unwrap_or_default(),
                st.estimate,
                st.ci_low,
                st.ci_high,
                opt(st.score_baseline, 3),
                st.steps_per_second,
                opt(st.throughput_baseline, 0),
                st.machine,
                marks.join(", ")
            );
        }
        md.push('\n');
    }
    let readme = out.join("README.md");
    std::fs::create_dir_all(out).map_err(|e| bad(out, e.to_string()))?;
    famjoco_atomic::write(&readme, md.as_bytes()).map_err(|e| bad(&readme, e.to_string()))?;
    written.push(readme);
    let summary = serde_json::json!({
        "latest_night": latest,
        "regressions_latest": latest_flags,
        "regressions_all": all_flags,
        "series": series.iter().map(|s| serde_json::json!({
            "entry": s.entry, "method": s.method, "family": s.family, "rule": s.rule,
            "latest": s.steps.last(),
            "nights": s.steps.len(),
        })).collect::<Vec<_>>(),
    });
    let json = out.join("summary.json");
    let text = serde_json::to_string_pretty(&summary).map_err(|e| bad(&json, e.to_string()))?;
    famjoco_atomic::write(&json, text.as_bytes()).map_err(|e| bad(&json, e.to_string()))?;
    written.push(json);
    Ok(written)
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
