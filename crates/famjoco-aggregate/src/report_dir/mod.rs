//! The report directory (`famjoco report`, `famjoco.report` from Python): `report.md`,
//! the charts (SVG and PNG), the headline as JSON and CSV, each point's contribution to
//! E_R, and the sensitivity table. Every file is written atomically. Here, not in the
//! CLI, so that the Python package (no libtorch) writes the same directory.

pub mod csv;
pub mod markdown;

use crate::charts::ChartError;
use crate::{charts, contribution, profile, report, sensitivity, ScoreTable, TableError};
use famjoco_atomic::write as write_atomic;
use std::path::Path;

/// What can stop a report: its scores, a chart, a file.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error(transparent)]
    Table(#[from] TableError),
    #[error(transparent)]
    Chart(#[from] ChartError),
    #[error("{file}: {source}")]
    Io { file: String, source: std::io::Error },
}

impl ReportError {
    /// Whether the error is in the user's input (exit status 2): the scores only.
    pub fn is_usage(&self) -> bool {
        matches!(self, ReportError::Table(e) if e.is_usage())
    }
}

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
    pub provenance: Vec<famjoco_results::provenance::Group>,
}

/// Write the report of `t` into `dir`; returns the path of `report.md`.
pub fn write(dir: &Path, t: &ScoreTable, spec: &ReportSpec) -> Result<std::path::PathBuf, ReportError> {
    let io = |p: &Path, e: std::io::Error| ReportError::Io { file: p.display().to_string(), source: e };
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
            write_atomic(&p, csv::sensitivity(&rows).as_bytes()).map_err(|e| io(&p, e))?;
            Some(rows)
        }
        None => None,
    };
    let contributions = contribution::of_table(t)?;
    let mut md = markdown::report(t, &h, sens.as_deref(), spec.sensitivity_reps.unwrap_or(0));
    md += &format!(
        "\n## Where E_R comes from\n\nEach point's contribution cᵢ = pᵢ · sᵢ (importance × its mean score over seeds); a method's contributions sum to its E_R. Every point's is in `contributions.csv`.\n\n{}",
        contribution::markdown(&contributions, 5, s.direction == famjoco_family::Direction::Higher)
    );
    md += &markdown::provenance(&spec.provenance);
    let files = [
        ("headline.json", serde_json::to_string_pretty(&h).expect("a headline serializes")),
        ("headline.csv", report::csv(&h)),
        ("contributions.csv", contribution::csv(&contributions)),
        ("report.md", md),
    ];
    for (name, text) in files {
        let p = dir.join(name);
        write_atomic(&p, text.as_bytes()).map_err(|e| io(&p, e))?;
    }
    Ok(dir.join("report.md"))
}
