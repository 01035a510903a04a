//! Markdown exports: the sensitivity table and the report's text.

use crate::report::{self, Headline};
use crate::sensitivity::{SensRow, Weighting};
use crate::ScoreTable;

/// methodology §3: M2's ratio estimator is biased when p is not uniform; say so where it is.
fn m2_note(p: &[f64]) -> String {
    let pos: Vec<f64> = p.iter().copied().filter(|&x| x > 0.0).collect();
    let uniform = pos.iter().all(|&x| (x - pos[0]).abs() <= 1e-12 * pos[0]);
    if uniform {
        String::new()
    } else {
        "Note: the importance is not uniform, so M2's ratio estimator (Σ p_i s_i / Σ p_i over the drawn points) is biased; M2U estimates from the same draws without bias.\n\n".into()
    }
}

/// Every sensitivity row (all weightings).
pub fn sensitivity(rows: &[SensRow], p: &[f64]) -> String {
    let mut s = m2_note(p);
    s.push_str("| weighting | selection | K | method | E_R | mean | std | abs error |\n|---|---|---|---|---|---|---|---|\n");
    for r in rows {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {:.4} | {:.4} | {:.4} | {:.4} |\n",
            r.weighting.name(),
            r.selection.name().to_uppercase(),
            r.budget,
            r.method,
            r.truth,
            r.mean,
            r.std,
            r.abs_error
        ));
    }
    s
}

/// The report's `report.md`: the family, the headline, the charts, and (full-family
/// scores only) the budgeted approximation at the original importance.
pub fn report(t: &ScoreTable, h: &Headline, sens: Option<&[SensRow]>, sens_reps: usize) -> String {
    let f = &t.family;
    let mut s = format!("# famjoco report — family `{}`\n\n{}\n\n", f.name, f.description);
    s.push_str(&format!(
        "{} point MDPs ({}), task `{}`. Score: `{}`, {}, normalized as the family declares; a normalized score at least as bad as {} is a failure. Scores are averaged over each point's seeds; intervals are 95 % stratified-bootstrap percentile intervals over seeds.\n\n",
        f.points.len(),
        f.features.iter().map(|x| format!("{} [{}]", x.name, x.unit)).collect::<Vec<_>>().join(" × "),
        f.task.name(),
        f.score.metric,
        f.score.direction.word(),
        f.score.failure
    ));
    s.push_str("## Overall performance and the point-MDP view\n\n");
    s.push_str(&report::markdown(h));
    s.push_str("\n## Performance profiles\n\nThe importance mass of point MDPs on which each method does at least as well as τ (higher curve = better), with bootstrap bands over seeds.\n\n![performance profile](profile.svg)\n\n([PNG](profile.png))\n\n");
    s.push_str("## Scores over the family\n\nThe importance mass of the point MDPs at each score (the number on a bar counts its points; the red line is the failure threshold).\n\n![histogram](histogram.svg)\n\n([PNG](histogram.png))\n\n");
    if let Some(rows) = sens {
        s.push_str(&format!(
            "## Budgeted approximation\n\nEstimates of E_R from K point MDPs chosen by M1 (random with replacement), M2 (without replacement, ratio estimator), M2U (M2's draws, Des Raj's unbiased estimator) and M3 (k-means), {sens_reps} repetitions per budget, original importance: mean ± std against the ground truth, and the mean absolute error.\n\n![sensitivity](sensitivity.svg)\n\n([PNG](sensitivity.png); all weightings in `sensitivity.csv`)\n\n{}",
            m2_note(&t.importance)
        ));
        s.push_str("| selection | K | method | mean abs error | std |\n|---|---|---|---|---|\n");
        for r in rows.iter().filter(|r| r.weighting == Weighting::Original) {
            s.push_str(&format!(
                "| {} | {} | {} | {:.4} | {:.4} |\n",
                r.selection.name().to_uppercase(),
                r.budget,
                r.method,
                r.abs_error,
                r.std
            ));
        }
    }
    s
}

/// Where a report's scores were measured: one row per provenance group, and the
/// warning when there is more than one.
pub fn provenance(groups: &[famjoco_results::provenance::Group]) -> String {
    if groups.is_empty() {
        return String::new();
    }
    let mut md =
        String::from("\n## Where these numbers come from\n\n| records | build, libraries and numeric mode | machines |\n|---|---|---|\n");
    for g in groups {
        md += &format!("| {} | {} | {} |\n", g.records, g.key, g.machines.iter().cloned().collect::<Vec<_>>().join("; "));
    }
    if let Some(w) = famjoco_results::provenance::mixed_warning(groups) {
        md += &format!("\n**Warning:** {}\n", w.replace("\n  ", " — "));
    }
    md
}
