//! The subcommands that look at a family: `families`, `show`, `points`, `mjcf`,
//! `check`, `rollout`, `calibrate`.

use super::{compile, Out};
use crate::cli::{CalibrateCmd, FixedPolicy, RolloutCmd};
use crate::evaluate::{run_episodes, summarize, RandomPolicy};
use crate::export::{self, json, text};
use crate::family::{Family, SHIPPED_FAMILIES};
use crate::oracle::{score_point, Oracle, OracleScore, ORACLE_EPISODES};
use crate::point_model::{compile_base, compile_point};
use crate::recording::Recording;
use crate::run::job::record_episode;
use crate::Error;
use std::io::Write;
use std::path::PathBuf;

pub fn families(out: &mut Out) -> Result<(), Error> {
    let all = SHIPPED_FAMILIES.iter().map(|(name, _)| Family::shipped(name)).collect::<Result<Vec<_>, _>>()?;
    Ok(text::families(out, &all)?)
}

pub fn show(out: &mut Out, f: &Family, as_json: bool) -> Result<(), Error> {
    if as_json {
        json::write(out, &json::show(f, &crate::methods::for_task(f.task)))
    } else {
        Ok(text::show(out, f, &crate::methods::for_task(f.task))?)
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
    for w in crate::calibrate::stale_anchors(f) {
        eprintln!("famjoco check: warning: {w}");
    }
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
            "**{policy} policy**, last of {} episodes: return {:.4}, score {:.4}, {}",
            eps.len(),
            eps[eps.len() - 1].ret,
            ev.score,
            crate::recording::verdict(&f, ev.score)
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
    let method = crate::methods::resolve(&c.method)?;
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
        command.push_str(&format!(" --method {method} --steps {}", c.steps));
    }
    let default_out = PathBuf::from("results").join("calibrate").join(format!("{}-{method}-{}", f.name, c.steps));
    let r = Request {
        family: &f,
        // Only with --write is the family file rewritten; without it the anchor is printed.
        write: if c.write { c.family.file() } else { None },
        which: c.anchor,
        point: &c.point,
        episodes: c.episodes,
        seeds: c.seeds,
        method,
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
