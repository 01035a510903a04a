//! The `famjoco` command line.

use crate::evaluate::{run_episodes, summarize};
use crate::family::{Family, Normalization, Target, SHIPPED_FAMILIES};
use crate::point_model::{compile_base, compile_point};
use crate::tasks::Env;
use crate::Error;
use anyhow::Result;
use clap::{Args, Parser, Subcommand, ValueEnum};
use rand::{Rng, SeedableRng};
use std::io::Write;
use std::path::PathBuf;

#[derive(Parser)]
#[command(name = "famjoco", version, about = "Evaluate deep-RL methods over families of MuJoCo MDPs")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

/// A shipped family by name, or a family file.
#[derive(Args, Clone)]
struct FamilyArg {
    /// Shipped family name (see `famjoco families`).
    family: Option<String>,
    /// A family TOML file of your own (instead of a shipped name).
    #[arg(long, value_name = "PATH")]
    family_file: Option<PathBuf>,
}

impl FamilyArg {
    fn load(&self) -> Result<Family, Error> {
        if self.family.is_none() && self.family_file.is_none() {
            return Err(Error::Usage("name a family (see `famjoco families`) or give --family-file PATH".into()));
        }
        Ok(Family::load(self.family.as_deref(), self.family_file.as_deref())?)
    }
}

#[derive(Subcommand)]
enum Cmd {
    /// List the shipped families with their point counts.
    Families,
    /// Features, special points and score definition of a family.
    Show {
        #[command(flatten)]
        family: FamilyArg,
        #[arg(long)]
        json: bool,
    },
    /// One row per point MDP: id, context, importance.
    Points {
        #[command(flatten)]
        family: FamilyArg,
        #[arg(long)]
        csv: bool,
    },
    /// Print the rewritten MJCF of one point (loadable by any MuJoCo).
    Mjcf {
        #[command(flatten)]
        family: FamilyArg,
        /// Point id, or nominal / generic / simplified.
        #[arg(long)]
        point: String,
    },
    /// Compile every point of a family and verify the compiled models carry their contexts.
    Check {
        #[command(flatten)]
        family: FamilyArg,
    },
    /// Roll out a fixed policy on one point and report returns and task scores.
    Rollout {
        #[command(flatten)]
        family: FamilyArg,
        #[arg(long)]
        point: String,
        #[arg(long, value_enum, default_value = "random")]
        policy: FixedPolicy,
        #[arg(long, default_value_t = 5)]
        episodes: usize,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        #[arg(long)]
        json: bool,
    },
}

#[derive(Clone, Copy, ValueEnum)]
enum FixedPolicy {
    Zero,
    Random,
}

pub fn run() -> Result<()> {
    let cli = Cli::parse();
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    match cli.cmd {
        Cmd::Families => {
            writeln!(out, "{:<14} {:<13} {:>6}  features", "family", "task", "points")?;
            for (name, _) in SHIPPED_FAMILIES {
                let f = Family::shipped(name)?;
                let feats: Vec<String> = f.features.iter().map(|x| x.name.clone()).collect();
                writeln!(out, "{:<14} {:<13} {:>6}  {}", f.name, f.task.name(), f.points.len(), feats.join(", "))?;
            }
        }
        Cmd::Show { family, json } => {
            let f = family.load()?;
            if json {
                serde_json::to_writer_pretty(&mut out, &show_json(&f))?;
                writeln!(out)?;
            } else {
                show_text(&mut out, &f)?;
            }
        }
        Cmd::Points { family, csv } => {
            let f = family.load()?;
            let special = |id: usize| -> String {
                f.special.iter().filter(|(_, s)| s.id == id).map(|(k, _)| k).collect::<Vec<_>>().join("+")
            };
            if csv {
                let mut w = csv::Writer::from_writer(&mut out);
                let mut head = vec!["id".to_string()];
                head.extend(f.features.iter().map(|x| x.name.clone()));
                head.extend(["importance".to_string(), "special".to_string()]);
                w.write_record(&head)?;
                for p in &f.points {
                    let mut row = vec![p.id.to_string()];
                    row.extend(p.context.iter().map(|v| v.to_string()));
                    row.push(p.importance.to_string());
                    row.push(special(p.id));
                    w.write_record(&row)?;
                }
                w.flush()?;
            } else {
                write!(out, "{:>5}", "id")?;
                for x in &f.features {
                    write!(out, " {:>14}", format!("{} ({})", x.name, x.unit))?;
                }
                writeln!(out, " {:>11}  special", "importance")?;
                for p in &f.points {
                    write!(out, "{:>5}", p.id)?;
                    for v in &p.context {
                        write!(out, " {:>14}", v)?;
                    }
                    writeln!(out, " {:>11.6}  {}", p.importance, special(p.id))?;
                }
            }
        }
        Cmd::Mjcf { family, point } => {
            let f = family.load()?;
            let p = f.point(&point)?.clone();
            let base = compile_base(&f)?;
            let pm = compile_point(&f, &base, &p)?;
            out.write_all(pm.xml.as_bytes())?;
            if !pm.xml.ends_with('\n') {
                writeln!(out)?;
            }
        }
        Cmd::Check { family } => {
            let f = family.load()?;
            let base = compile_base(&f)?;
            let bar = progress(f.points.len() as u64, "compile + verify");
            for p in &f.points {
                compile_point(&f, &base, p)?;
                bar.inc(1);
            }
            bar.finish_and_clear();
            writeln!(out, "{}: all {} points compile and carry their contexts", f.name, f.points.len())?;
        }
        Cmd::Rollout { family, point, policy, episodes, seed, json } => {
            if episodes == 0 {
                return Err(Error::Usage("--episodes must be at least 1".into()).into());
            }
            let f = family.load()?;
            let p = f.point(&point)?.clone();
            let base = compile_base(&f)?;
            let pm = compile_point(&f, &base, &p)?;
            let mut env = Env::new(f.task, pm.model, f.frame_skip, f.episode_steps, seed)?;
            let (low, high) = (env.action_bounds().0.to_vec(), env.action_bounds().1.to_vec());
            let mut rng = rand::rngs::StdRng::seed_from_u64(seed ^ 0x9e37_79b9_7f4a_7c15);
            let eps = run_episodes(&mut env, episodes, |_, a| match policy {
                FixedPolicy::Zero => a.iter_mut().for_each(|x| *x = 0.0),
                FixedPolicy::Random => {
                    for (k, x) in a.iter_mut().enumerate() {
                        *x = rng.gen_range(low[k]..high[k]) as f32;
                    }
                }
            });
            let ev = summarize(&f, &eps);
            if json {
                let v = serde_json::json!({
                    "family": f.name, "point": p.id, "context": context_map(&f, &p.context),
                    "policy": match policy { FixedPolicy::Zero => "zero", FixedPolicy::Random => "random" },
                    "seed": seed, "episodes": eps, "summary": ev,
                });
                serde_json::to_writer_pretty(&mut out, &v)?;
                writeln!(out)?;
            } else {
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
                    "mean return {:.3}; score {} = {:.4} (normalized {:.4}, {} is better{}); physics warnings {}",
                    ev.mean_return,
                    f.score.metric,
                    ev.score_raw,
                    ev.score,
                    match f.score.direction {
                        crate::family::Direction::Higher => "higher",
                        crate::family::Direction::Lower => "lower",
                    },
                    if ev.failure { ", a failure" } else { "" },
                    ev.warnings
                )?;
            }
        }
    }
    Ok(())
}

pub(crate) fn progress(n: u64, what: &str) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(n);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} ({per_sec}, ETA {eta})")
            .expect("static template")
            .progress_chars("=> "),
    );
    bar.set_message(what.to_string());
    bar
}

fn context_map(f: &Family, c: &[f64]) -> serde_json::Map<String, serde_json::Value> {
    f.features.iter().zip(c).map(|(x, v)| (x.name.clone(), serde_json::json!(v))).collect()
}

fn show_json(f: &Family) -> serde_json::Value {
    let special: serde_json::Map<String, serde_json::Value> = f
        .special
        .iter()
        .map(|(k, s)| {
            (
                k.to_string(),
                serde_json::json!({
                    "id": s.id,
                    "context": context_map(f, &f.points[s.id].context),
                    "declared": context_map(f, &s.declared),
                }),
            )
        })
        .collect();
    serde_json::json!({
        "name": f.name, "description": f.description, "source": f.source, "model": f.model,
        "task": f.task, "episode_steps": f.episode_steps, "frame_skip": f.frame_skip,
        "points": f.points.len(), "features": f.features, "special": special, "score": f.score,
        "importance_sum": f.points.iter().map(|p| p.importance).sum::<f64>(),
    })
}

fn show_text(out: &mut impl Write, f: &Family) -> std::io::Result<()> {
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
    writeln!(out, "features:")?;
    for x in &f.features {
        let target = match &x.target {
            Target::Gravity { signed: false } => "gravity magnitude along -z (<option gravity>)".to_string(),
            Target::Gravity { signed: true } => "gravity z, signed (<option gravity>)".to_string(),
            Target::BodyMass { body } => format!("mass of body `{body}` (its geoms' mass)"),
            Target::Friction { geoms: None } => "sliding friction of every geom".to_string(),
            Target::Friction { geoms: Some(g) } => format!("sliding friction of geoms {}", g.join(", ")),
            Target::GeomRadius { geom } => format!("radius of geom `{geom}`"),
            Target::GeomLength { geom, factor } if *factor == 1.0 => format!("length of geom `{geom}`"),
            Target::GeomLength { geom, factor } => format!("length of geom `{geom}` / {factor}"),
            Target::ActuatorGear { actuator } => format!("gear of actuator `{actuator}`"),
        };
        let vals: Vec<String> = x.values.iter().map(|v| v.to_string()).collect();
        writeln!(
            out,
            "  {} [{}]{}{}: {} — {}{}",
            x.name,
            x.unit,
            if matches!(x.mode, crate::family::Mode::Scale) { " (scale of the base value)" } else { "" },
            if x.log_scale { " (log scale for clustering)" } else { "" },
            vals.join(", "),
            target,
            if x.description.is_empty() { String::new() } else { format!("; {}", x.description) }
        )?;
    }
    writeln!(out, "special points:")?;
    for (k, s) in f.special.iter() {
        writeln!(out, "  {k}: point {} ({}); declared {}", s.id, f.describe(&f.points[s.id].context), f.describe(&s.declared))?;
    }
    let norm = match f.score.normalization {
        Normalization::None => "none".to_string(),
        Normalization::Linear { low, high } => format!("(raw - {low}) / ({high} - {low})"),
        Normalization::Ratio { baseline } => format!("raw / {baseline}"),
    };
    writeln!(
        out,
        "score: {} ({} is better), normalized {}; failure when normalized score is at least as bad as {}",
        f.score.metric,
        match f.score.direction {
            crate::family::Direction::Higher => "higher",
            crate::family::Direction::Lower => "lower",
        },
        norm,
        f.score.failure
    )?;
    if !f.score.description.is_empty() {
        writeln!(out, "  {}", f.score.description)?;
    }
    Ok(())
}
