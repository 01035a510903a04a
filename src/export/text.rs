//! Plain-text tables for the terminal.

use crate::aggregate::profile::Profile;
use crate::evaluate::Evaluation;
use crate::family::{Anchor, Family, Mode, Normalization, Point};
use crate::oracle::OracleScore;
use crate::results::{JobRecord, JobStatus};
use crate::run::Outcome;
use crate::tasks::EpisodeStats;
use std::io::{Result, Write};

/// `famjoco families`: one row per shipped family.
pub fn families(out: &mut impl Write, families: &[Family]) -> Result<()> {
    writeln!(out, "{:<14} {:<13} {:>6}  features", "family", "task", "points")?;
    for f in families {
        let feats: Vec<&str> = f.features.iter().map(|x| x.name.as_str()).collect();
        writeln!(out, "{:<14} {:<13} {:>6}  {}", f.name, f.task.name(), f.points.len(), feats.join(", "))?;
    }
    Ok(())
}

/// `famjoco points`: id, context, derived features, importance, the oracle's score, special names.
pub fn points(out: &mut impl Write, f: &Family, oracle: Option<&[OracleScore]>) -> Result<()> {
    write!(out, "{:>5}", "id")?;
    for x in &f.features {
        write!(out, " {:>14}", format!("{} ({})", x.name, x.unit))?;
    }
    for d in &f.derived {
        write!(out, " {:>18}", format!("{} ({})", d.name, d.unit))?;
    }
    write!(out, " {:>11}", "importance")?;
    if oracle.is_some() {
        write!(out, " {:>22}", "oracle score")?;
    }
    writeln!(out, "  special")?;
    for p in &f.points {
        write!(out, "{:>5}", p.id)?;
        for v in &p.context {
            write!(out, " {v:>14}")?;
        }
        for v in f.derived_values(&p.context) {
            write!(out, " {:>18}", format!("{v:.4}"))?;
        }
        write!(out, " {:>11.6}", p.importance)?;
        if let Some(o) = oracle {
            write!(out, " {:>22}", o[p.id].label())?;
        }
        writeln!(out, "  {}", super::csv::special_names(f, p.id))?;
    }
    if let Some(o) = oracle {
        writeln!(out, "{}", oracle_summary(f, o))?;
    }
    Ok(())
}

/// "oracle: 180 of 180 points solved in every episode; scores 0.08 … 0.61 (lower is better)".
pub fn oracle_summary(f: &Family, o: &[OracleScore]) -> String {
    let solved = o.iter().filter(|s| s.solved == s.episodes).count();
    let unsolvable = o.iter().filter(|s| s.unsolvable.is_some()).count();
    let (lo, hi) = o.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), s| (a.min(s.score), b.max(s.score)));
    let mut line = format!(
        "oracle ({} episodes per point, seed 0): {solved} of {} points solved in every episode; scores {lo:.3} … {hi:.3} ({})",
        o.first().map(|s| s.episodes).unwrap_or(0),
        o.len(),
        f.score.direction.word()
    );
    if unsolvable > 0 {
        line.push_str(&format!("; {unsolvable} points are provably unsolvable (marked; `--csv` has an `unsolvable` column)"));
    }
    line
}

/// `famjoco show`: features, special points, the score, and the registered `methods`
/// that can act in the family's task.
pub fn show(out: &mut impl Write, f: &Family, methods: &[&str]) -> Result<()> {
    writeln!(out, "family {} ({}): {}", f.name, f.source, f.description)?;
    writeln!(
        out,
        "task {} on model {}, {} control steps per episode, frame skip {}; {} points",
        f.task.name(),
        f.model,
        f.episode_steps,
        f.frame_skip,
        f.points.len()
    )?;
    writeln!(out, "reward per step: {}", f.task.reward())?;
    if matches!(f.task, crate::family::TaskKind::Cartpole | crate::family::TaskKind::CartpoleContinuous) {
        let how = match f.kinematics_integrator {
            crate::family::KinematicsIntegrator::Euler => "explicit: positions move with the velocities from before the step (Gym's default)",
            crate::family::KinematicsIntegrator::SemiImplicitEuler => "velocities first, positions from the new ones (as Gymnasium's CartPole with kinematics_integrator = \"semi-implicit euler\")",
        };
        writeln!(out, "kinematics integrator: {} ({how})", f.kinematics_integrator.name())?;
    }
    if !methods.is_empty() {
        writeln!(out, "methods for this task: {}", methods.join(", "))?;
    }
    show_features(out, f)?;
    writeln!(out, "special points:")?;
    for (k, s) in f.special.iter() {
        let declared = if k == "random" { String::new() } else { format!("; declared {}", f.describe(&s.declared)) };
        writeln!(out, "  {k}: point {} ({}){declared}", s.id, f.describe(&f.points[s.id].context))?;
        writeln!(out, "    source: {}", s.source)?;
    }
    show_score(out, f)
}

fn show_features(out: &mut impl Write, f: &Family) -> Result<()> {
    writeln!(out, "features:")?;
    for x in &f.features {
        let vals: Vec<String> = x.values.iter().map(|v| v.to_string()).collect();
        writeln!(
            out,
            "  {} [{}]{}{}: {} — {}{}",
            x.name,
            x.unit,
            if matches!(x.mode, Mode::Scale) { " (scale of the base value)" } else { "" },
            if x.log_scale { " (log scale for clustering)" } else { "" },
            vals.join(", "),
            x.target.describe(),
            if x.description.is_empty() { String::new() } else { format!("; {}", x.description) }
        )?;
    }
    if !f.derived.is_empty() {
        writeln!(out, "derived features (set per point from its context):")?;
        for d in &f.derived {
            let about = if d.description.is_empty() { String::new() } else { format!("; {}", d.description) };
            writeln!(out, "  {} [{}] = {} — {}{about}", d.name, d.unit, d.formula, d.target.describe())?;
        }
    }
    Ok(())
}

fn show_score(out: &mut impl Write, f: &Family) -> Result<()> {
    let norm = match f.score.normalization {
        Normalization::None => "none".to_string(),
        Normalization::Linear { low, high } => format!("(raw - {low}) / ({high} - {low})"),
        Normalization::Ratio { baseline } => format!("raw / {baseline}"),
    };
    writeln!(
        out,
        "score: {} ({}), normalized {}; failure when normalized score is at least as bad as {}",
        f.score.metric,
        f.score.direction.word(),
        norm,
        f.score.failure
    )?;
    if !f.score.description.is_empty() {
        writeln!(out, "  {}", f.score.description)?;
    }
    let Some(a) = &f.score.anchors else {
        return writeln!(out, "  anchors: no provenance recorded (`famjoco calibrate {}` measures them)", f.name);
    };
    let scope = match a.scope {
        crate::family::AnchorScope::Family => "family",
    };
    writeln!(out, "  anchors (per {scope}):")?;
    if let Some(d) = &a.definition {
        writeln!(out, "    {d}")?;
    }
    for (name, x) in [("low", &a.low), ("high", &a.high)] {
        if let Some(x) = x {
            writeln!(out, "    {name} = {}", anchor_line(x))?;
        }
    }
    for w in crate::calibrate::stale_anchors(f) {
        writeln!(out, "  warning: {w}")?;
    }
    Ok(())
}

/// "-286.1 ± 4.2: random policy, point 62, 2 seeds × 50 episodes; famjoco 0.2.0, 2026-12-15; `famjoco calibrate …`".
pub fn anchor_line(a: &Anchor) -> String {
    let trained = a.steps.map(|s| format!(" trained {s} env-steps per seed,")).unwrap_or_default();
    let numerics = a.numerics.as_ref().map(|n| format!(", numerics {n}")).unwrap_or_default();
    let numerics = numerics + &a.training.as_ref().map(|t| format!(", training {t}")).unwrap_or_default();
    format!(
        "{} ± {} (95 %): {} policy,{trained} point {}, {} seed(s) × {} episodes; famjoco {}, {}{numerics}; reproduce: `{}`",
        a.value,
        a.ci95,
        a.policy,
        a.point,
        a.seeds.len(),
        a.episodes,
        a.famjoco,
        a.date,
        a.command
    )
}

/// `famjoco rollout`: every episode, then the mean and the score.
pub fn rollout(out: &mut impl Write, f: &Family, p: &Point, eps: &[EpisodeStats], ev: &Evaluation) -> Result<()> {
    writeln!(out, "{} point {} ({})", f.name, p.id, f.describe(&p.context))?;
    for (i, e) in eps.iter().enumerate() {
        let terms: Vec<String> = e.terms.iter().map(|(k, v)| format!("{k}={v:.3}")).collect();
        let metrics: Vec<String> = e.metrics.iter().skip(1).map(|(k, v)| format!("{k}={v:.3}")).collect();
        writeln!(
            out,
            "episode {i}: return {:.3} over {} steps{}  [{}]  {}{}",
            e.ret,
            e.steps,
            if e.terminated { " (terminated)" } else { "" },
            terms.join(" "),
            metrics.join(" "),
            if e.warning_total() > 0 { format!("  warnings {:?}", e.warnings) } else { String::new() }
        )?;
    }
    writeln!(
        out,
        "mean return {:.3}; score {} = {:.4} (normalized {:.4}, {}{}); physics warnings {}",
        ev.mean_return,
        f.score.metric,
        ev.score_raw,
        ev.score,
        f.score.direction.word(),
        if ev.failure { ", a failure" } else { "" },
        ev.warnings
    )?;
    if ev.engine_resets > 0 {
        writeln!(
            out,
            "INVALID: MuJoCo reset the simulation {} time(s) (bad qpos/qvel/qacc): this context's physics is unstable and the score above describes nothing (a job on it is recorded as `unstable`)",
            ev.engine_resets
        )?;
    }
    Ok(())
}

/// `famjoco profile`: about ten thresholds of every method's profile with its band.
pub fn profiles(out: &mut impl Write, f: &Family, profiles: &[Profile]) -> Result<()> {
    writeln!(out, "weighted performance profile of `{}` ({}):", f.score.metric, f.score.direction.word())?;
    write!(out, "{:>10}", "tau")?;
    for p in profiles {
        write!(out, " {:>22}", p.method)?;
    }
    writeln!(out)?;
    let step = (profiles[0].taus.len() / 10).max(1);
    for t in (0..profiles[0].taus.len()).step_by(step) {
        write!(out, "{:>10.4}", profiles[0].taus[t])?;
        for p in profiles {
            write!(out, " {:>8.3} [{:.3}, {:.3}]", p.mass[t], p.band_low[t], p.band_high[t])?;
        }
        writeln!(out)?;
    }
    Ok(())
}

/// One cell of the run table: the mean normalized score and return over the `ok`
/// seeds (with the count of the others), or the status when no seed is `ok`.
fn run_cell(rs: &[&JobRecord]) -> (String, Option<f64>) {
    let ok: Vec<&JobRecord> = rs.iter().copied().filter(|r| r.status == JobStatus::Ok).collect();
    if ok.is_empty() {
        return (rs.first().map_or("-".into(), |r| r.status.to_string()), None);
    }
    let sc = ok.iter().map(|r| r.score.unwrap_or(f64::NAN)).sum::<f64>() / ok.len() as f64;
    let ret = ok.iter().map(|r| r.mean_return.unwrap_or(f64::NAN)).sum::<f64>() / ok.len() as f64;
    let bad = rs.len() - ok.len();
    (format!("{sc:.3} (R {ret:.0}){}", if bad > 0 { format!(" +{bad}!") } else { String::new() }), Some(sc))
}

/// `famjoco run`: scores per point (rows) and method (columns), then the
/// importance-weighted mean per method (the selection's weights for a selection).
pub fn run_table(out: &mut impl Write, f: &Family, o: &Outcome) -> Result<()> {
    let feats: Vec<&str> = f.features.iter().map(|x| x.name.as_str()).collect();
    writeln!(out, "\n{} — score: {} ({}; normalized)", f.name, f.score.metric, f.score.direction.word())?;
    write!(out, "{:>6}  {:<28}", "point", feats.join(", "))?;
    for m in &o.methods {
        write!(out, " {:>24}", m.as_str())?;
    }
    writeln!(out)?;
    let mut per_method: Vec<Vec<(usize, f64)>> = vec![Vec::new(); o.methods.len()];
    for &p in &o.points {
        let ctx: Vec<String> = f.points[p].context.iter().map(|v| format!("{v}")).collect();
        write!(out, "{:>6}  {:<28}", p, ctx.join(", "))?;
        for (mi, m) in o.methods.iter().enumerate() {
            let rs: Vec<&JobRecord> = o.records.iter().filter(|r| r.point == p && r.method == *m).collect();
            let (cell, score) = run_cell(&rs);
            if let Some(sc) = score {
                per_method[mi].push((p, sc));
            }
            write!(out, " {cell:>24}")?;
        }
        writeln!(out)?;
    }
    let label = match &o.weights {
        Some(_) => "selection estimate of E_R",
        None if o.points.len() == f.points.len() => "E_R (importance-weighted)",
        None => "importance-weighted mean over these points",
    };
    write!(out, "{:>6}  {:<28}", "", label)?;
    let w = |p: usize| match &o.weights {
        Some(ws) => ws.iter().filter(|(id, _)| *id == p).map(|(_, w)| w).sum::<f64>(),
        None => f.points[p].importance,
    };
    let mut partial = false;
    for pm in &per_method {
        let tw: f64 = pm.iter().map(|(p, _)| w(*p)).sum();
        // A method without a score anywhere (a stopped run) has no mean; one scored on
        // only some points says on how many, so a partial mean is never read as E_R.
        let cell = match tw > 0.0 {
            false => "-".to_string(),
            true if pm.len() < o.points.len() => {
                partial = true;
                format!("{:.3} ({}/{} points)", pm.iter().map(|(p, x)| w(*p) * x).sum::<f64>() / tw, pm.len(), o.points.len())
            }
            true => format!("{:.3}", pm.iter().map(|(p, x)| w(*p) * x).sum::<f64>() / tw),
        };
        write!(out, " {cell:>24}")?;
    }
    writeln!(out)?;
    writeln!(out, "(cells: mean normalized score over ok seeds, R = mean evaluation return; +n! = n seeds diverged or failed)")?;
    if partial {
        writeln!(out, "(k/n points: the mean is over the k points with a score so far, not over the run's n)")?;
    }
    Ok(())
}
