//! One function per subcommand: load, call, render.

use super::args::TableArgs;
use super::{CalibrateCmd, FixedPolicy, Format, NightlyCmd, RolloutCmd, RunCmd, SelectCmd, SensitivityCmd};
use crate::agents::Method;
use crate::aggregate::profile::dominance_pairs;
use crate::aggregate::select::{select as choose, SelectionFile};
use crate::aggregate::{charts, profile as profiles, report as headline, sensitivity as sens};
use crate::evaluate::{run_episodes, summarize, RandomPolicy};
use crate::export::{self, json, text};
use crate::family::{Family, SHIPPED_FAMILIES};
use crate::oracle::{score_point, Oracle, OracleScore, ORACLE_EPISODES};
use crate::point_model::{compile_base, compile_point, PointModel};
use crate::recording::Recording;
use crate::run::job::record_episode;
use crate::Error;
use std::io::Write;
use std::path::{Path, PathBuf};

type Out<'a> = std::io::StdoutLock<'a>;

fn compile(f: &Family, point: &str) -> Result<PointModel, Error> {
    let p = f.point(point)?;
    Ok(compile_point(f, &compile_base(f)?, p)?)
}

fn file_list(files: &[PathBuf]) -> String {
    files.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ")
}

pub fn families(out: &mut Out) -> Result<(), Error> {
    let all = SHIPPED_FAMILIES.iter().map(|(name, _)| Family::shipped(name)).collect::<Result<Vec<_>, _>>()?;
    Ok(text::families(out, &all)?)
}

pub fn show(out: &mut Out, f: &Family, as_json: bool) -> Result<(), Error> {
    if as_json {
        json::write(out, &json::show(f))
    } else {
        Ok(text::show(out, f)?)
    }
}

pub fn points(out: &mut Out, f: &Family, as_csv: bool, with_oracle: bool) -> Result<(), Error> {
    let oracle = if with_oracle && f.task != crate::family::TaskKind::External { Some(oracle_scores(f)?) } else { None };
    if as_csv {
        Ok(out.write_all(export::csv::points(f, oracle.as_deref()).as_bytes())?)
    } else {
        Ok(text::points(out, f, oracle.as_deref())?)
    }
}

/// The oracle's score on every point (seed 0, [`ORACLE_EPISODES`] episodes each).
fn oracle_scores(f: &Family) -> Result<Vec<OracleScore>, Error> {
    let base = compile_base(f)?;
    let bar = crate::progress(f.points.len() as u64, "oracle");
    let mut out = Vec::with_capacity(f.points.len());
    for p in &f.points {
        let pm = compile_point(f, &base, p)?;
        out.push(score_point(f, &pm, ORACLE_EPISODES, 0)?);
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok(out)
}

pub fn mjcf(out: &mut Out, f: &Family, point: &str) -> Result<(), Error> {
    let pm = compile(f, point)?;
    out.write_all(pm.xml.as_bytes())?;
    if !pm.xml.ends_with('\n') {
        writeln!(out)?;
    }
    Ok(())
}

pub fn check(out: &mut Out, f: &Family) -> Result<(), Error> {
    let base = compile_base(f)?;
    let bar = crate::progress(f.points.len() as u64, "compile + verify");
    for p in &f.points {
        compile_point(f, &base, p)?;
        bar.inc(1);
    }
    bar.finish_and_clear();
    writeln!(out, "{}: all {} points compile and carry their contexts", f.name, f.points.len())?;
    Ok(())
}

pub fn rollout(out: &mut Out, r: &RolloutCmd) -> Result<(), Error> {
    let f = r.family.load()?;
    let p = f.point(&r.point)?.clone();
    let pm = compile(&f, &r.point)?;
    let mut env = pm.env(&f, r.seed)?;
    let policy = match r.policy {
        FixedPolicy::Zero => "zero",
        FixedPolicy::Random => "random",
        FixedPolicy::Oracle => "oracle",
    };
    let mut random = RandomPolicy::new(&env, r.seed);
    let mut oracle = match r.policy {
        FixedPolicy::Oracle => Some(Oracle::new(&env)?),
        _ => None,
    };
    // Every episode starts from its own reset; the oracle's clock starts with it.
    let mut act = |start: bool, o: &[f32], a: &mut [f32]| match (&mut oracle, r.policy) {
        (Some(or), _) => {
            if start {
                or.reset();
            }
            or.act(o, a)
        }
        (None, FixedPolicy::Random) => random.act(a),
        (None, _) => a.iter_mut().for_each(|x| *x = 0.0),
    };
    let mut eps = Vec::new();
    let plain = if r.record.is_some() { r.episodes - 1 } else { r.episodes };
    for _ in 0..plain {
        let mut start = true;
        eps.extend(run_episodes(&mut env, 1, |o, a| {
            act(std::mem::take(&mut start), o, a);
        }));
    }
    if let Some(file) = &r.record {
        let mut rec = Recording::open(crate::recording::Mode::Save, file, &format!("{} point {} {policy} rollout", f.name, p.id))?;
        rec.context(&f, &p, Some(policy), Some(r.seed));
        rec.episode_layout();
        let mut start = true;
        eps.push(record_episode(&mut env, &mut rec, &pm.model, None, |o, a| act(std::mem::take(&mut start), o, a)));
        let ev = summarize(&f, &eps);
        rec.outcome(&format!(
            "**{policy} policy**, last of {} episodes: return {:.4}, score {:.4}",
            eps.len(),
            eps[eps.len() - 1].ret,
            ev.score
        ));
        rec.finish()?;
    }
    let ev = summarize(&f, &eps);
    if r.json {
        let v = serde_json::json!({
            "family": f.name, "point": p.id, "context": json::context(&f, &p.context),
            "policy": policy, "seed": r.seed, "episodes": eps, "summary": ev,
        });
        json::write(out, &v)
    } else {
        text::rollout(out, &f, &p, &eps, &ev)?;
        if let Some(file) = &r.record {
            writeln!(out, "recording: {} (open with `rerun {}`)", file.display(), file.display())?;
        }
        Ok(())
    }
}

pub fn calibrate(out: &mut Out, c: &CalibrateCmd) -> Result<(), Error> {
    use crate::calibrate::{measure, rewrite, Request, Which};
    let f = c.family.load()?;
    if c.write && c.family.file().is_none() {
        return Err(Error::Usage(format!(
            "--write needs --family-file PATH (the file to record the anchor in; the shipped one is families/{}.toml in a checkout)",
            f.name
        )));
    }
    let mut command = format!(
        "famjoco calibrate {} --anchor {} --point {} --episodes {} --seeds {}",
        c.family.as_args(),
        match c.anchor {
            Which::Low => "low",
            Which::High => "high",
        },
        c.point,
        c.episodes,
        c.seeds
    );
    if c.anchor == Which::High {
        command.push_str(&format!(" --method {} --steps {}", c.method, c.steps));
    }
    let default_out = PathBuf::from("results").join("calibrate").join(format!("{}-{}-{}", f.name, c.method, c.steps));
    let r = Request {
        family: &f,
        write: c.family.file(),
        which: c.anchor,
        point: &c.point,
        episodes: c.episodes,
        seeds: c.seeds,
        method: c.method,
        steps: c.steps,
        out: c.out.clone().unwrap_or(default_out),
        command,
    };
    let a = measure(&r)?;
    writeln!(out, "{}: {} anchor = {}", f.name, if c.anchor == Which::Low { "low" } else { "high" }, text::anchor_line(&a))?;
    if let Some(path) = r.write {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let new = rewrite(&f, &text, c.anchor, &a, path.parent())?;
        crate::atomic::write(path, new.as_bytes()).map_err(|e| Error::io(path, e))?;
        writeln!(out, "written to {} (score.normalization and score.anchors)", path.display())?;
    }
    Ok(())
}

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
    let chosen = choose(s.method, &f, &p, k, s.seed, s.restarts);
    let file = SelectionFile::new(&f, s.method, s.budget, s.seeds_per_point, s.seed, &chosen);
    crate::atomic::write(&s.out, file.to_text().as_bytes()).map_err(|e| Error::io(&s.out, e))?;
    writeln!(out, "{}: {} of {} points (K = {k}) written to {}", f.name, file.points.len(), f.points.len(), s.out.display())?;
    Ok(())
}

pub fn aggregate(out: &mut Out, table: &TableArgs, format: Format, reps: usize, level: f64) -> Result<(), Error> {
    let l = table.load()?;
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
        Format::Md => write!(out, "{}", export::markdown::sensitivity(&rows, &t.importance))?,
        Format::Csv => write!(out, "{}", export::csv::sensitivity(&rows))?,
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
    let spec = export::report::ReportSpec {
        estimate: &l.estimate,
        reps,
        sensitivity_reps: table.selection.is_none().then_some(sensitivity_reps),
        seed: table.seed,
    };
    let md = export::report::write(dir, &l.table, &spec)?;
    writeln!(out, "report written to {}", md.display())?;
    Ok(())
}

pub fn run(out: &mut Out, r: RunCmd) -> Result<(), Error> {
    let family = r.family.load()?;
    let args = crate::run::RunArgs {
        out: r.out.unwrap_or_else(|| PathBuf::from("results").join(&family.name)),
        family,
        methods: r.methods,
        points: match r.selection {
            Some(p) => crate::run::Points::Selection(p),
            None => crate::run::Points::Ids(r.points),
        },
        seeds: r.seeds,
        steps: r.steps,
        eval_episodes: r.eval_episodes,
        threads: r.threads,
        device: r.device,
        hyper_file: r.hyper,
        sets: r.sets,
        retry_failed: r.retry_failed,
        rerun: r.rerun,
        seed_scheme: r.seed_scheme,
        checkpoint_every: r.checkpoint_every,
    };
    let workers = r.workers.unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1));
    let outcome = if r.executor == super::RunExecutor::Slurm {
        let slurm = crate::run::Slurm {
            options: crate::run::SlurmOptions {
                partition: r.slurm_partition.clone(),
                time: r.slurm_time.clone(),
                cpus_per_task: r.slurm_cpus_per_task.unwrap_or(args.threads),
                mem: r.slurm_mem.clone(),
                max_running: r.slurm_max_running,
                extra: r.slurm_args.clone(),
                signal_lead: r.slurm_signal_lead,
            },
            family: args.family.name.clone(),
        };
        slurm.check()?;
        crate::run::run(&args, &slurm)?
    } else {
        crate::run::run(&args, &crate::run::Local { workers })?
    };
    if !outcome.queued.is_empty() {
        writeln!(
            out,
            "{} job(s) queued on Slurm ({} submitted now, {} already queued), {} finished; follow them with `famjoco status {} --wait`",
            outcome.queued.len(),
            outcome.submitted,
            outcome.queued.len() - outcome.submitted,
            outcome.records.len(),
            args.out.display()
        )?;
        if let Some(problems) = outcome.problems() {
            return Err(Error::Incomplete(problems));
        }
        return Ok(());
    }
    text::run_table(out, &args.family, &outcome)?;
    if let Some(problems) = outcome.problems() {
        return Err(Error::Incomplete(problems));
    }
    writeln!(out, "results: {}", args.out.display())?;
    Ok(())
}

pub fn replay(
    out: &mut Out,
    results: &Path,
    point: &str,
    method: Method,
    seed: u64,
    episodes: Option<usize>,
    file: &Path,
) -> Result<(), Error> {
    let r = crate::run::replay::replay(results, point, method, seed, episodes, file)?;
    let rets: Vec<String> = r.returns.iter().map(|x| format!("{x:.1}")).collect();
    let recorded = r.recorded_score.map(|s| format!("{s:.4}")).unwrap_or_else(|| "none".into());
    writeln!(out, "{}: returns [{}], score {:.4} (recorded at the end of training: {recorded})", r.key, rets.join(", "), r.score)?;
    writeln!(out, "recording: {} (open with `rerun {}`, viewer {})", file.display(), file.display(), crate::recording::RERUN_VERSION)?;
    Ok(())
}

pub fn family_view(out: &mut Out, results: &Path, x: &str, y: &str, file: &Path) -> Result<(), Error> {
    let by = crate::run::replay::family_view(results, x, y, file)?;
    for (m, pts) in &by {
        writeln!(out, "{m}: {} points", pts.len())?;
    }
    writeln!(out, "recording: {} (open with `rerun {}`, viewer {})", file.display(), file.display(), crate::recording::RERUN_VERSION)?;
    Ok(())
}

pub fn nightly(out: &mut Out, n: &NightlyCmd) -> Result<(), Error> {
    if n.check {
        let s = crate::nightly::load_suite(&n.suite)?;
        for e in &s.entries {
            let methods: Vec<&str> = e.methods.iter().map(|m| m.name()).collect();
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
        history: n.history.clone(),
        night: n.night.clone().unwrap_or_else(crate::calibrate::today),
        label: n.label.clone(),
        workers: n.workers.unwrap_or_else(|| std::thread::available_parallelism().map(|x| x.get()).unwrap_or(1)),
        rerun: n.rerun,
        slurm: (n.executor == super::ExecutorKind::Slurm).then(|| crate::run::SlurmOptions {
            cpus_per_task: 1,
            extra: n.slurm_args.clone(),
            signal_lead: 120,
            ..Default::default()
        }),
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
    writeln!(out, "history: {} (night {}: {} entries recorded)", n.history.display(), a.night, night.records.len())?;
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
    let h = History::load(history).map_err(|e| Error::Usage(e.to_string()))?;
    if h.records.is_empty() {
        return Err(Error::Usage(format!(
            "{}: no nights recorded (run `famjoco nightly SUITE --history {}` first)",
            History::path(history).display(),
            history.display()
        )));
    }
    let series = analyze(&h.records, k);
    let files = write_report(&series, dir, 30).map_err(|e| Error::Usage(e.to_string()))?;
    let flags = series.iter().flat_map(|s| s.steps.iter()).filter(|s| s.score_flag.is_some() || s.throughput_flag.is_some()).count();
    writeln!(out, "{} series over {} records, {flags} flagged night(s); wrote {} files", series.len(), h.records.len(), files.len())?;
    writeln!(out, "report: {}", dir.join("README.md").display())?;
    Ok(())
}

pub fn status(out: &mut Out, results: &Path, wait: bool, poll: usize) -> Result<(), Error> {
    loop {
        let st = crate::run::status::Status::read(results)?;
        if !wait || !st.busy() {
            crate::run::status::print(out, &st)?;
            if wait {
                let outcome = st.outcome()?;
                text::run_table(out, &st.family, &outcome)?;
                if let Some(problems) = outcome.problems() {
                    return Err(Error::Incomplete(problems));
                }
            }
            return Ok(());
        }
        std::thread::sleep(std::time::Duration::from_secs(poll as u64));
    }
}
