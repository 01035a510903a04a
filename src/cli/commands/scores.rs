//! The subcommands over score tables (methodology §1–§6; no MuJoCo or torch in the work):
//! `select`, `aggregate`, `sensitivity`, `profile`, `report`.

use super::{file_list, Out};
use crate::aggregate::profile::dominance_pairs;
use crate::aggregate::select::{select as choose, SelectionFile};
use crate::aggregate::{charts, profile as profiles, report as headline, report_dir, sensitivity as sens};
use crate::cli::args::TableArgs;
use crate::cli::{Format, SelectCmd, SensitivityCmd};
use crate::export::{json, text};
use crate::Error;
use std::io::Write;
use std::path::Path;

pub fn select(out: &mut Out, s: &SelectCmd) -> Result<(), Error> {
    let f = s.family.load()?;
    let k = s.budget / s.seeds_per_point;
    if k == 0 {
        return Err(Error::Usage(format!(
            "--budget {} with --seeds-per-point {} leaves no point to train (K = 0)",
            s.budget, s.seeds_per_point
        )));
    }
    let p: Vec<f64> = f.points.iter().map(|x| x.importance).collect();
    if s.method == crate::aggregate::select::SelMethod::M3 {
        if let Some(w) = crate::aggregate::select::m3_dimension_warning(&f, k) {
            eprintln!("famjoco select: warning: {w}");
        }
    }
    let chosen = choose(s.method, &f, &p, k, s.seed, s.restarts);
    let file = SelectionFile::new(&f, s.method, s.budget, s.seeds_per_point, s.seed, &chosen);
    crate::atomic::write(&s.out, file.to_text().as_bytes()).map_err(|e| Error::io(&s.out, e))?;
    writeln!(out, "{}: {} of {} points (K = {k}) written to {}", f.name, file.points.len(), f.points.len(), s.out.display())?;
    Ok(())
}

/// Warn (on stderr) when a results directory's records come from different builds,
/// machines or numeric modes; the provenance groups, for a report to print.
fn warn_mixed(cmd: &str, table: &TableArgs) -> Result<Vec<crate::results::provenance::Group>, Error> {
    let groups = table.records_provenance()?;
    if let Some(w) = crate::results::provenance::mixed_warning(&groups) {
        eprintln!("famjoco {cmd}: warning: {w}");
    }
    Ok(groups)
}

pub fn aggregate(out: &mut Out, table: &TableArgs, format: Format, reps: usize, level: f64) -> Result<(), Error> {
    let l = table.load()?;
    warn_mixed("aggregate", table)?;
    let h = headline::headline(&l.table, &l.estimate, reps, level, table.seed)?;
    match format {
        Format::Md => write!(out, "{}", headline::markdown(&h))?,
        Format::Csv => write!(out, "{}", headline::csv(&h))?,
        Format::Json => json::write(out, &h)?,
    }
    Ok(())
}

pub fn sensitivity(out: &mut Out, s: &SensitivityCmd) -> Result<(), Error> {
    let l = s.table.load()?;
    let t = &l.table;
    let (rows, n_scored) = sens::of_table(t, s.budgets.clone(), s.reps, s.restarts, s.table.seed)?;
    match s.format {
        Format::Md => write!(out, "{}", report_dir::markdown::sensitivity(&rows, &t.importance))?,
        Format::Csv => write!(out, "{}", report_dir::csv::sensitivity(&rows))?,
        Format::Json => json::write(out, &rows)?,
    }
    if let Some(stem) = &s.chart {
        let files = charts::sensitivity_chart(stem, &t.family.name, n_scored, t.family.score.direction, &t.methods, &rows)?;
        writeln!(out, "chart: {}", file_list(&files))?;
    }
    Ok(())
}

pub fn profile(out: &mut Out, table: &TableArgs, reps: usize, dir: Option<&Path>) -> Result<(), Error> {
    let l = table.load()?;
    warn_mixed("profile", table)?;
    let (t, f) = (&l.table, &l.table.family);
    let pr = profiles::of_table(t, reps, table.seed)?;
    text::profiles(out, f, &pr.profiles)?;
    let pairs = dominance_pairs(&t.methods, &pr.p, &pr.means, f.score.direction);
    if pairs.is_empty() {
        writeln!(out, "no method stochastically dominates another")?;
    }
    for (a, b) in pairs {
        writeln!(out, "{a} stochastically dominates {b}")?;
    }
    if let Some(dir) = dir {
        let s = &f.score;
        let mut files = charts::profile_chart(&dir.join("profile"), &f.name, &s.metric, s.direction, &pr.profiles)?;
        files.extend(charts::histogram_chart(
            &dir.join("histogram"),
            &f.name,
            &s.metric,
            s.direction,
            s.failure,
            &t.methods,
            &pr.histograms,
        )?);
        writeln!(out, "charts: {}", file_list(&files))?;
    }
    Ok(())
}

pub fn report(out: &mut Out, table: &TableArgs, dir: &Path, reps: usize, sensitivity_reps: usize) -> Result<(), Error> {
    let l = table.load()?;
    // Sensitivity needs full-family scores; a selection has no ground truth.
    let groups = warn_mixed("report", table)?;
    let spec = report_dir::ReportSpec {
        estimate: &l.estimate,
        reps,
        sensitivity_reps: table.selection.is_none().then_some(sensitivity_reps),
        seed: table.seed,
        provenance: groups,
    };
    let md = report_dir::write(dir, &l.table, &spec)?;
    writeln!(out, "report written to {}", md.display())?;
    Ok(())
}
