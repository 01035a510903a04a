//! `famjoco report`: a directory with `report.md`, the charts (SVG and PNG), the
//! headline as JSON and CSV, each point's contribution to E_R, and the sensitivity table. Every file is written atomically.

use crate::aggregate::{charts, contribution, profile, report, sensitivity, ScoreTable};
use crate::atomic::write as write_atomic;
use crate::Error;
use std::path::Path;

/// What goes into a report.
pub struct ReportSpec<'a> {
    pub estimate: &'a str,
    /// Bootstrap repetitions of the headline.
    pub reps: usize,
    /// Repetitions of the sensitivity analysis; `None` leaves it out (a selection's
    /// scores are not the full family's, so there is no ground truth).
    pub sensitivity_reps: Option<usize>,
    pub seed: u64,
    /// Where the scores were measured (a results directory's records' provenance
    /// groups); empty for a score table from elsewhere.
    pub provenance: Vec<crate::results::provenance::Group>,
}

/// Write the report of `t` into `dir`; returns the path of `report.md`.
pub fn write(dir: &Path, t: &ScoreTable, spec: &ReportSpec) -> Result<std::path::PathBuf, Error> {
    let f = &t.family;
    let s = &f.score;
    let h = report::headline(t, spec.estimate, spec.reps, 0.95, spec.seed)?;
    let pr = profile::of_table(t, 500, spec.seed)?;
    charts::profile_chart(&dir.join("profile"), &f.name, &s.metric, s.direction, &pr.profiles)?;
    charts::histogram_chart(&dir.join("histogram"), &f.name, &s.metric, s.direction, s.failure, &t.methods, &pr.histograms)?;
    let sens = match spec.sensitivity_reps {
        Some(reps) => {
            let (rows, n_scored) = sensitivity::of_table(t, None, reps, 3, spec.seed)?;
            charts::sensitivity_chart(&dir.join("sensitivity"), &f.name, n_scored, s.direction, &t.methods, &rows)?;
            let p = dir.join("sensitivity.csv");
            write_atomic(&p, super::csv::sensitivity(&rows).as_bytes()).map_err(|e| Error::io(&p, e))?;
            Some(rows)
        }
        None => None,
    };
    let contributions = contribution::of_table(t)?;
    let mut md = super::markdown::report(t, &h, sens.as_deref(), spec.sensitivity_reps.unwrap_or(0));
    md += &format!(
        "\n## Where E_R comes from\n\nEach point's contribution cᵢ = pᵢ · sᵢ (importance × its mean score over seeds); a method's contributions sum to its E_R. Every point's is in `contributions.csv`.\n\n{}",
        contribution::markdown(&contributions, 5, s.direction == crate::family::Direction::Higher)
    );
    md += &super::markdown::provenance(&spec.provenance);
    let files = [
        ("headline.json", serde_json::to_string_pretty(&h).expect("a headline serializes")),
        ("headline.csv", report::csv(&h)),
        ("contributions.csv", contribution::csv(&contributions)),
        ("report.md", md),
    ];
    for (name, text) in files {
        let p = dir.join(name);
        write_atomic(&p, text.as_bytes()).map_err(|e| Error::io(&p, e))?;
    }
    Ok(dir.join("report.md"))
}
