//! The analysis of a history: per (entry, method), night by night, the baseline each
//! night is compared with and the regressions flagged (rules in the module docs).

use super::{MethodNight, NightRecord, Rule};
use crate::stats::percentile;
use serde::Serialize;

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

/// The median of the last `k` values, if any.
fn last_k(v: &[f64], k: usize) -> Option<f64> {
    let mut tail = v[v.len().saturating_sub(k)..].to_vec();
    (!tail.is_empty()).then(|| median(&mut tail))
}

/// The (entry, method) pairs of a history, in order of first appearance.
fn series_keys(records: &[NightRecord]) -> Vec<(String, String)> {
    let mut keys: Vec<(String, String)> = Vec::new();
    for r in records {
        for m in r.methods.keys() {
            let key = (r.entry.clone(), m.clone());
            if !keys.contains(&key) {
                keys.push(key);
            }
        }
    }
    keys
}

/// Analyze a history: per (entry, method), in night order, each night against the
/// median of the last K good nights before it (`k` overrides the entries' own K).
/// Nights of another settings hash than the latest night's start a new series: a
/// changed entry is not compared with what it was.
pub fn analyze(records: &[NightRecord], k: Option<usize>) -> Vec<Series> {
    let mut out = Vec::new();
    for (entry, method) in series_keys(records) {
        let rows: Vec<&NightRecord> = records.iter().filter(|r| r.entry == entry && r.methods.contains_key(&method)).collect();
        let Some(&last) = rows.last() else { continue };
        let rows: Vec<&NightRecord> = rows.into_iter().filter(|r| r.settings_hash == last.settings_hash).collect();
        let kk = k.unwrap_or(last.rule.baseline_nights).max(1);
        let mut steps: Vec<Step> = Vec::new();
        for r in rows {
            let step = night_step(r, &method, &steps, kk);
            steps.push(step);
        }
        out.push(Series { entry, method, family: last.family.clone(), rule: last.rule, steps });
    }
    out
}

/// Night `r` of `method`, against the good nights before it (`before`).
fn night_step(r: &NightRecord, method: &str, before: &[Step], k: usize) -> Step {
    let m = &r.methods[method];
    let machine = r.provenance.machine();
    let good_score: Vec<f64> = before.iter().filter(|s| s.complete && s.score_flag.is_none()).map(|s| s.estimate).collect();
    let good_sps: Vec<f64> =
        before.iter().filter(|s| s.complete && s.throughput_flag.is_none() && s.machine == machine).map(|s| s.steps_per_second).collect();
    let (sb, tb) = (last_k(&good_score, k), last_k(&good_sps, k));
    let flag = |kind: Kind, value: f64, baseline: f64, detail: String| Flag {
        night: r.night.clone(),
        label: r.label.clone(),
        entry: r.entry.clone(),
        method: method.to_string(),
        kind,
        value,
        baseline,
        detail,
    };
    let score_flag =
        sb.and_then(|b| score_rule(m, &r.rule, b, good_score.len().min(k))).map(|d| flag(Kind::Score, m.estimate, sb.unwrap_or(0.0), d));
    let throughput_flag = tb
        .and_then(|b| throughput_rule(m, &r.rule, b, &machine, good_sps.len().min(k)))
        .map(|d| flag(Kind::Throughput, m.steps_per_second, tb.unwrap_or(0.0), d));
    Step {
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
    }
}

/// A score regression against baseline `b` (the median of `n` good nights), in words.
fn score_rule(m: &MethodNight, rule: &Rule, b: f64, n: usize) -> Option<String> {
    let drop = b - m.estimate;
    (b > m.ci_high && drop >= rule.min_effect).then(|| {
        format!(
            "estimate {:.3} [{:.3}, {:.3}] vs baseline {b:.3} (median of {n} good nights): drop {drop:.3} ≥ minimum effect {}, baseline outside the interval",
            m.estimate, m.ci_low, m.ci_high, rule.min_effect
        )
    })
}

/// A throughput regression against baseline `b` (the median of `n` good nights on `machine`), in words.
fn throughput_rule(m: &MethodNight, rule: &Rule, b: f64, machine: &str, n: usize) -> Option<String> {
    let ratio = m.steps_per_second / b;
    (ratio < rule.throughput_threshold).then(|| {
        format!(
            "{:.0} env-steps/s vs baseline {b:.0} on {machine} (median of {n} good nights): ratio {ratio:.3} < {}",
            m.steps_per_second, rule.throughput_threshold
        )
    })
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
