//! The report of a history: `REPORT/README.md` (per entry and method: the trend charts
//! and the last nights as a table, flagged regressions marked), the charts under
//! `REPORT/charts/`, and `REPORT/summary.json` for dashboards.

use super::{io, Flag, HistoryError, Series};
use crate::charts::TrendPoint;
use std::path::{Path, PathBuf};

/// The rules in words, under the report's headline.
const RULES: &str = "Rules: a score regression is a drop of the importance-weighted normalized estimate by at least the entry's minimum effect with the baseline (median of the last K good nights) above the night's 95 % bootstrap interval over seeds; a throughput regression is env-steps/s below the threshold × the baseline, nights on the same machine only. Flagged nights are marked in red and do not enter later baselines.\n\n";

/// Write the report of `series` into `out`, with the last `last_rows` nights of each
/// series as a table; the files written.
pub fn write_report(series: &[Series], out: &Path, last_rows: usize) -> Result<Vec<PathBuf>, HistoryError> {
    let all_flags: Vec<&Flag> =
        series.iter().flat_map(|s| s.steps.iter()).flat_map(|st| st.score_flag.iter().chain(st.throughput_flag.iter())).collect();
    let latest = series.iter().filter_map(|s| s.steps.last()).map(|st| st.night.clone()).max().unwrap_or_default();
    let latest_flags: Vec<&Flag> = all_flags.iter().copied().filter(|f| f.night == latest).collect();
    let mut md = headline(&latest, &latest_flags, all_flags.len());
    let mut written = Vec::new();
    std::fs::create_dir_all(out).map_err(|e| io(out, e))?;
    for s in series {
        let (section, files) = series_section(s, &out.join("charts"), last_rows)?;
        md += &section;
        written.extend(files);
    }
    let readme = out.join("README.md");
    famjoco_atomic::write(&readme, md.as_bytes()).map_err(|e| io(&readme, e))?;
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
    let text = serde_json::to_string_pretty(&summary).expect("the summary serializes");
    famjoco_atomic::write(&json, text.as_bytes()).map_err(|e| io(&json, e))?;
    written.push(json);
    Ok(written)
}

/// The report's opening: the latest night and its regressions.
fn headline(latest: &str, latest_flags: &[&Flag], all: usize) -> String {
    let mut md = String::from("# famjoco nightly benchmarks\n\n");
    md += &format!("Latest night: **{latest}**. {} regression(s) flagged on it, {all} over the whole history.\n\n", latest_flags.len());
    if !latest_flags.is_empty() {
        md += "| entry | method | kind | value | baseline | rule |\n|---|---|---|---|---|---|\n";
        for f in latest_flags {
            md += &format!("| {} | {} | {:?} | {:.3} | {:.3} | {} |\n", f.entry, f.method, f.kind, f.value, f.baseline, f.detail);
        }
        md.push('\n');
    }
    md + RULES
}

/// One series' section: its rule, its two trend charts (written under `charts`), and
/// the last nights as a table.
fn series_section(s: &Series, charts: &Path, last_rows: usize) -> Result<(String, Vec<PathBuf>), HistoryError> {
    let stem = format!("{}-{}", s.entry, s.method);
    let mut md = format!(
        "## {} — {} ({})\n\nminimum effect {}, throughput threshold {}, K = {}\n\n",
        s.entry, s.method, s.family, s.rule.min_effect, s.rule.throughput_threshold, s.rule.baseline_nights
    );
    let names: Vec<String> = s.steps.iter().map(|st| st.night.clone()).collect();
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
    let mut files = Vec::new();
    for (suffix, title, y, points) in [
        ("score", "normalized estimate, 95 % interval", "normalized score", &score),
        ("throughput", "training throughput", "env-steps/s", &sps),
    ] {
        let title = format!("{} / {}: {title}", s.entry, s.method);
        files.extend(crate::charts::trend_chart(&charts.join(format!("{stem}-{suffix}")), &title, y, &names, points)?);
    }
    md += &format!("![score](charts/{stem}-score.svg) ![throughput](charts/{stem}-throughput.svg)\n\n");
    md += "| night | estimate [95 % interval] | baseline | env-steps/s | baseline | machine | |\n|---|---|---|---|---|---|---|\n";
    for st in s.steps.iter().rev().take(last_rows) {
        md += &night_row(st);
    }
    md.push('\n');
    Ok((md, files))
}

/// One night's table row.
fn night_row(st: &super::Step) -> String {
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
    format!(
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
    )
}
