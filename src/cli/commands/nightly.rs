//! The nightly benchmark subcommands: `nightly`, `nightly-report`.

use super::Out;
use crate::cli::{ExecutorKind, NightlyCmd};
use crate::Error;
use std::io::Write;
use std::path::Path;

pub fn nightly(out: &mut Out, n: &NightlyCmd) -> Result<(), Error> {
    if n.check {
        let s = crate::nightly::load_suite(&n.suite)?;
        for e in &s.entries {
            let methods: Vec<&str> = e.methods.iter().map(|m| m.as_str()).collect();
            writeln!(
                out,
                "{}: {} on {} ({} × {} seeds × {} env-steps)",
                e.name,
                methods.join(","),
                e.family.name,
                e.selection.display(),
                e.seeds,
                e.steps
            )?;
        }
        writeln!(out, "suite `{}` ({}): {} entries, all checked; {}", s.name, n.suite.display(), s.entries.len(), s.description)?;
        return Ok(());
    }
    let a = crate::nightly::NightArgs {
        suite: n.suite.clone(),
        history: n
            .history
            .clone()
            .ok_or_else(|| Error::Usage("--history DIR: where the night is recorded (needed unless --check)".into()))?,
        night: n.night.clone().unwrap_or_else(crate::results::record::today),
        label: n.label.clone(),
        workers: n.workers.unwrap_or_else(|| std::thread::available_parallelism().map(|x| x.get()).unwrap_or(1)),
        rerun: n.rerun,
        numerics: n.numerics,
        slurm: (n.executor == ExecutorKind::Slurm).then(|| crate::run::SlurmOptions { extra: n.slurm_args.clone(), ..Default::default() }),
    };
    let night = crate::nightly::nightly(&a)?;
    for r in &night.records {
        for (m, v) in &r.methods {
            writeln!(
                out,
                "{} {}: {:.3} [{:.3}, {:.3}], {:.0} env-steps/s, {} jobs{}",
                r.entry,
                m,
                v.estimate,
                v.ci_low,
                v.ci_high,
                v.steps_per_second,
                v.jobs,
                if v.failed > 0 { format!(", {} failed", v.failed) } else { String::new() }
            )?;
        }
    }
    writeln!(out, "history: {} (night {}: {} entries recorded)", a.history.display(), a.night, night.records.len())?;
    writeln!(out, "report: {}", night.report.join("README.md").display())?;
    if !night.flags.is_empty() {
        let lines: Vec<String> = night.flags.iter().map(|f| format!("{} {} {:?}: {}", f.entry, f.method, f.kind, f.detail)).collect();
        return Err(Error::Regression(format!("{} regression(s) flagged on night {}:\n  {}", lines.len(), a.night, lines.join("\n  "))));
    }
    if !night.incomplete.is_empty() {
        return Err(Error::Incomplete(format!("the night is incomplete (recorded as such):\n  {}", night.incomplete.join("\n  "))));
    }
    writeln!(out, "no regression")?;
    Ok(())
}

pub fn nightly_report(out: &mut Out, history: &Path, dir: &Path, k: Option<usize>) -> Result<(), Error> {
    use crate::aggregate::nightly::{analyze, write_report, History};
    let h = History::load(history)?;
    if h.records.is_empty() {
        return Err(Error::Usage(format!(
            "{}: no nights recorded (run `famjoco nightly SUITE --history {}` first)",
            History::path(history).display(),
            history.display()
        )));
    }
    let series = analyze(&h.records, k);
    let files = write_report(&series, dir, 30)?;
    let flags = series.iter().flat_map(|s| s.steps.iter()).filter(|s| s.score_flag.is_some() || s.throughput_flag.is_some()).count();
    writeln!(out, "{} series over {} records, {flags} flagged night(s); wrote {} files", series.len(), h.records.len(), files.len())?;
    writeln!(out, "report: {}", dir.join("README.md").display())?;
    Ok(())
}
