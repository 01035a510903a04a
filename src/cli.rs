//! The `famjoco` command line.

use crate::aggregate::profile::{dominance_pairs, grid, histogram, profile, Histogram, Profile};
use crate::aggregate::select::{select, SelMethod, SelectionFile};
use crate::aggregate::sensitivity::{analyse, default_budgets, Params, SensRow};
use crate::aggregate::{self, charts, report, ScoreTable};
use crate::atomic::write as write_atomic;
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
    /// Choose points for a budget before training (SPEC §3) and write the selection.
    Select {
        #[command(flatten)]
        family: FamilyArg,
        /// Number of models that may be trained (N).
        #[arg(long)]
        budget: usize,
        /// Seeds per point (n); K = floor(N / n) points are chosen.
        #[arg(long, default_value_t = 1)]
        seeds_per_point: usize,
        #[arg(long, value_parser = sel_method())]
        method: SelMethod,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// k-means restarts (M3).
        #[arg(long, default_value_t = 10, value_parser = at_least_one)]
        restarts: usize,
        #[arg(long, value_name = "FILE")]
        out: PathBuf,
    },
    /// Overall performance per method and the point-MDP-vs-family headline (SPEC §2, §6).
    Aggregate {
        #[command(flatten)]
        table: TableArgs,
        #[arg(long, value_enum, default_value = "md")]
        format: Format,
        /// Bootstrap repetitions.
        #[arg(long, default_value_t = 2000, value_parser = at_least_one)]
        reps: usize,
        /// Interval level, strictly between 0 and 1.
        #[arg(long, default_value_t = 0.95, value_parser = level)]
        level: f64,
    },
    /// How well M1/M2/M3 selections estimate E_R across budgets (SPEC §4).
    Sensitivity {
        #[command(flatten)]
        table: TableArgs,
        /// Budgets K (points); default 5, 10, 20, 50, 100, 200, … and |U|.
        #[arg(long, value_delimiter = ',')]
        budgets: Option<Vec<usize>>,
        /// Repetitions per budget and method.
        #[arg(long, default_value_t = 100, value_parser = at_least_one)]
        reps: usize,
        /// k-means restarts (M3).
        #[arg(long, default_value_t = 3, value_parser = at_least_one)]
        restarts: usize,
        #[arg(long, value_enum, default_value = "md")]
        format: Format,
        /// Also draw the chart to FILE.svg and FILE.png.
        #[arg(long, value_name = "FILE")]
        chart: Option<PathBuf>,
    },
    /// Weighted performance profiles, dominance pairs and score histograms (SPEC §5).
    Profile {
        #[command(flatten)]
        table: TableArgs,
        /// Bootstrap repetitions for the bands.
        #[arg(long, default_value_t = 500, value_parser = at_least_one)]
        reps: usize,
        /// Write profile.{svg,png} and histogram.{svg,png} here.
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
    },
    /// Train and evaluate methods on the points of a family (one model per point MDP,
    /// method and seed), resumably, and print the scores.
    Run(RunCmd),
    /// Re-run a job's saved policy on its point MDP and record the rollout (no retraining).
    Replay {
        /// A `famjoco run` results directory.
        results: PathBuf,
        /// Point id, or nominal / generic / simplified.
        #[arg(long)]
        point: String,
        #[arg(long)]
        method: String,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Episodes to run; the last one is recorded in 3D.
        #[arg(long, default_value_t = 1)]
        episodes: usize,
        #[arg(long, value_name = "FILE.rrd")]
        out: PathBuf,
    },
    /// One recording of the per-point scores over two context features, per method.
    FamilyView {
        /// A `famjoco run` results directory.
        results: PathBuf,
        /// Feature on the horizontal axis.
        #[arg(long)]
        x: String,
        /// Feature on the vertical axis.
        #[arg(long)]
        y: String,
        #[arg(long, value_name = "FILE.rrd")]
        out: PathBuf,
    },
    /// (internal) One job of `famjoco run`, in its own process.
    #[command(hide = true)]
    Job { spec: PathBuf },
    /// Write a Markdown report with all tables and charts (SVG and PNG) to DIR.
    Report {
        #[command(flatten)]
        table: TableArgs,
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// Bootstrap repetitions.
        #[arg(long, default_value_t = 2000, value_parser = at_least_one)]
        reps: usize,
        /// Repetitions of the sensitivity analysis in the report.
        #[arg(long, default_value_t = 50, value_parser = at_least_one)]
        sensitivity_reps: usize,
    },
}

#[derive(Args)]
struct RunCmd {
    #[command(flatten)]
    family: FamilyArg,
    /// Comma-separated methods: sac, td3, ppo, trpo.
    #[arg(long, value_delimiter = ',', default_value = "sac")]
    methods: Vec<String>,
    /// `all`, or point ids and special names (nominal, generic, simplified), comma-separated.
    #[arg(long, default_value = "all", conflicts_with = "selection")]
    points: String,
    /// Run the points of a selection written by `famjoco select` (its weights are used
    /// for the estimate).
    #[arg(long, value_name = "FILE")]
    selection: Option<PathBuf>,
    /// Seeds per (point, method): 0, 1, …, N−1.
    #[arg(long, default_value_t = 1)]
    seeds: u64,
    /// Training budget per job, in environment steps.
    #[arg(long, default_value_t = 1_000_000)]
    steps: u64,
    /// Deterministic evaluation episodes of the final policy.
    #[arg(long, default_value_t = 10)]
    eval_episodes: usize,
    /// Jobs in parallel (default: one per core).
    #[arg(long)]
    workers: Option<usize>,
    /// Torch threads per job.
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Results directory (default: results/FAMILY).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// cpu, cuda or cuda:N.
    #[arg(long, default_value = "cpu")]
    device: String,
    /// Hyper-parameter file: TOML tables [sac], [td3], [ppo], [trpo].
    #[arg(long, value_name = "FILE")]
    hyper: Option<PathBuf>,
    /// Override one hyper-parameter: METHOD.KEY=VALUE (TOML value), repeatable.
    #[arg(long = "set", value_name = "METHOD.KEY=VALUE")]
    sets: Vec<String>,
    /// Redo jobs whose record says `failed` or `diverged`.
    #[arg(long)]
    retry_failed: bool,
    /// Per-job rerun recording: save (jobs/KEY/recording.rrd), spawn (a live viewer), off.
    #[arg(long, default_value = "save")]
    rerun: String,
}

/// Where scores come from: a results dir or a CSV table, and its family.
#[derive(Args, Clone)]
struct TableArgs {
    /// A `famjoco run` results directory, or a CSV score table
    /// (columns: point, method, seed, score[, importance][, one column per feature]).
    results: PathBuf,
    /// The shipped family the scores belong to (a results dir records its own).
    #[arg(long)]
    family: Option<String>,
    /// A family file the scores belong to.
    #[arg(long, value_name = "PATH")]
    family_file: Option<PathBuf>,
    /// Estimate from a selection (written by `famjoco select`) instead of the full family.
    #[arg(long, value_name = "FILE")]
    selection: Option<PathBuf>,
    /// Only these methods, in this order (comma-separated).
    #[arg(long, value_delimiter = ',')]
    methods: Option<Vec<String>>,
    /// Seed of the bootstrap.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

struct Loaded {
    table: ScoreTable,
    estimate: String,
}

impl TableArgs {
    fn load(&self) -> Result<Loaded, Error> {
        let recorded = self.results.join("family.toml");
        let family = if self.family.is_some() || self.family_file.is_some() {
            Family::load(self.family.as_deref(), self.family_file.as_deref())?
        } else if self.results.is_dir() && recorded.exists() {
            Family::from_file(&recorded)?
        } else {
            return Err(Error::Usage(format!(
                "{}: name the family of these scores with --family NAME or --family-file PATH",
                self.results.display()
            )));
        };
        let mut table = aggregate::load(family, &self.results)?;
        if let Some(m) = &self.methods {
            table.restrict(m)?;
        }
        let mut estimate = "full family".to_string();
        if let Some(path) = &self.selection {
            let sel = SelectionFile::load(path, &table.family)?;
            let mut p = vec![0.0; table.family.points.len()];
            for c in sel.chosen() {
                p[c.id] += c.weight;
            }
            table.importance = p;
            estimate = format!(
                "selection {} of {} points (budget {}, {} seeds per point; {})",
                sel.method.name().to_uppercase(),
                sel.points.len(),
                sel.budget,
                sel.seeds_per_point,
                path.display()
            );
        }
        Ok(Loaded { table, estimate })
    }
}

/// `--method` of `select`: one of the selection methods, by name.
fn sel_method() -> impl clap::builder::TypedValueParser<Value = SelMethod> {
    use clap::builder::TypedValueParser;
    clap::builder::PossibleValuesParser::new(SelMethod::ALL.map(SelMethod::name)).map(|s| SelMethod::from_name(&s).expect("a possible value"))
}

/// A count option that must be at least 1 (checked when the arguments are parsed).
fn at_least_one(s: &str) -> Result<usize, String> {
    match s.trim().parse::<usize>() {
        Ok(n) if n >= 1 => Ok(n),
        Ok(_) => Err("must be at least 1".into()),
        Err(_) => Err(format!("`{s}` is not a whole number")),
    }
}

/// An interval level: a finite number strictly between 0 and 1 (0.95 = 95 %).
fn level(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(l) if l.is_finite() && l > 0.0 && l < 1.0 => Ok(l),
        Ok(l) => Err(format!("{l} is not an interval level: give a number strictly between 0 and 1, e.g. 0.95")),
        Err(_) => Err(format!("`{s}` is not a number")),
    }
}

#[derive(Clone, Copy, ValueEnum)]
enum Format {
    Md,
    Csv,
    Json,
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
        Cmd::Run(r) => {
            let family = r.family.load()?;
            let args = crate::run::RunArgs {
                out: r.out.clone().unwrap_or_else(|| PathBuf::from("results").join(&family.name)),
                family,
                methods: r.methods.clone(),
                points: match &r.selection {
                    Some(p) => crate::run::Points::Selection(p.clone()),
                    None => crate::run::Points::Ids(r.points.clone()),
                },
                seeds: r.seeds,
                steps: r.steps,
                eval_episodes: r.eval_episodes,
                workers: r.workers.unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)),
                threads: r.threads,
                device: r.device.clone(),
                hyper_file: r.hyper.clone(),
                sets: r.sets.clone(),
                retry_failed: r.retry_failed,
                rerun: r.rerun.clone(),
            };
            let summary = crate::run::run(&args)?;
            crate::run::print_table(&args.family, &summary, &mut out)?;
            writeln!(out, "results: {}", args.out.display())?;
        }
        Cmd::Job { spec } => crate::run::job::run_job(&spec)?,
        Cmd::Replay { results, point, method, seed, episodes, out: file } => {
            let r = crate::run::replay::replay(&results, &point, &method, seed, episodes, &file)?;
            let rets: Vec<String> = r.returns.iter().map(|x| format!("{x:.1}")).collect();
            writeln!(out, "{}: returns [{}], score {:.4} (recorded at the end of training: {})", r.key, rets.join(", "), r.score, r.recorded_score.map(|s| format!("{s:.4}")).unwrap_or_else(|| "none".into()))?;
            writeln!(out, "recording: {} (open with `rerun {}`, viewer {})", file.display(), file.display(), crate::recording::RERUN_VERSION)?;
        }
        Cmd::FamilyView { results, x, y, out: file } => {
            let by = crate::run::replay::family_view(&results, &x, &y, &file)?;
            for (m, pts) in &by {
                writeln!(out, "{m}: {} points", pts.len())?;
            }
            writeln!(out, "recording: {} (open with `rerun {}`, viewer {})", file.display(), file.display(), crate::recording::RERUN_VERSION)?;
        }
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
            }
        }
        Cmd::Select { family, budget, seeds_per_point, method, seed, restarts, out: path } => {
            let f = family.load()?;
            if seeds_per_point == 0 {
                return Err(Error::Usage("--seeds-per-point must be at least 1".into()).into());
            }
            let k = budget / seeds_per_point;
            if k == 0 {
                return Err(Error::Usage(format!("--budget {budget} with --seeds-per-point {seeds_per_point} leaves no point to train (K = 0)")).into());
            }
            let p: Vec<f64> = f.points.iter().map(|x| x.importance).collect();
            let chosen = select(method, &f, &p, k, seed, restarts);
            let file = SelectionFile::new(&f, method, budget, seeds_per_point, seed, &chosen);
            let text = format!(
                "# famjoco selection: {} of family `{}`, budget {budget}, {seeds_per_point} seed(s) per point, seed {seed}.\n# Estimate E_R as the sum of weight x score over these points.\n{}",
                method.name().to_uppercase(),
                f.name,
                toml::to_string(&file)?
            );
            write_atomic(&path, text.as_bytes())?;
            writeln!(out, "{}: {} of {} points (K = {k}) written to {}", f.name, file.points.len(), f.points.len(), path.display())?;
        }
        Cmd::Aggregate { table, format, reps, level } => {
            let l = table.load()?;
            let h = report::headline(&l.table, &l.estimate, reps, level, table.seed)?;
            match format {
                Format::Md => write!(out, "{}", report::markdown(&h))?,
                Format::Csv => write!(out, "{}", report::csv(&h))?,
                Format::Json => {
                    serde_json::to_writer_pretty(&mut out, &h)?;
                    writeln!(out)?;
                }
            }
        }
        Cmd::Sensitivity { table, budgets, reps, restarts, format, chart } => {
            let l = table.load()?;
            let (rows, n_scored) = sensitivity(&l.table, budgets, reps, restarts, table.seed)?;
            match format {
                Format::Md => write!(out, "{}", sensitivity_markdown(&rows, &l.table.importance))?,
                Format::Csv => write!(out, "{}", sensitivity_csv(&rows)?)?,
                Format::Json => {
                    serde_json::to_writer_pretty(&mut out, &rows)?;
                    writeln!(out)?;
                }
            }
            if let Some(stem) = chart {
                let files = charts::sensitivity_chart(&stem, &l.table.family.name, n_scored, l.table.family.score.direction, &l.table.methods, &rows)?;
                writeln!(out, "chart: {}", files.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", "))?;
            }
        }
        Cmd::Profile { table, reps, out: dir } => {
            let l = table.load()?;
            let (profiles, hists, means, pw) = profiles_and_histograms(&l.table, reps, table.seed)?;
            let f = &l.table.family;
            writeln!(out, "weighted performance profile of `{}` ({}):", f.score.metric, f.score.direction.word())?;
            write!(out, "{:>10}", "tau")?;
            for p in &profiles {
                write!(out, " {:>22}", p.method)?;
            }
            writeln!(out)?;
            let step = (profiles[0].taus.len() / 10).max(1);
            for t in (0..profiles[0].taus.len()).step_by(step) {
                write!(out, "{:>10.4}", profiles[0].taus[t])?;
                for p in &profiles {
                    write!(out, " {:>8.3} [{:.3}, {:.3}]", p.mass[t], p.band_low[t], p.band_high[t])?;
                }
                writeln!(out)?;
            }
            let pairs = dominance_pairs(&l.table.methods, &pw, &means, f.score.direction);
            if pairs.is_empty() {
                writeln!(out, "no method stochastically dominates another")?;
            }
            for (a, b) in pairs {
                writeln!(out, "{a} stochastically dominates {b}")?;
            }
            if let Some(dir) = dir {
                let mut files = charts::profile_chart(&dir.join("profile"), &f.name, &f.score.metric, f.score.direction, &profiles)?;
                files.extend(charts::histogram_chart(&dir.join("histogram"), &f.name, &f.score.metric, f.score.direction, f.score.failure, &l.table.methods, &hists)?);
                writeln!(out, "charts: {}", files.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", "))?;
            }
        }
        Cmd::Report { table, out: dir, reps, sensitivity_reps } => {
            let l = table.load()?;
            let f = &l.table.family;
            let h = report::headline(&l.table, &l.estimate, reps, 0.95, table.seed)?;
            let (profiles, hists, _, _) = profiles_and_histograms(&l.table, 500, table.seed)?;
            charts::profile_chart(&dir.join("profile"), &f.name, &f.score.metric, f.score.direction, &profiles)?;
            charts::histogram_chart(&dir.join("histogram"), &f.name, &f.score.metric, f.score.direction, f.score.failure, &l.table.methods, &hists)?;
            // Sensitivity needs full-family scores; skip it for a selection.
            let sens = if table.selection.is_none() {
                let (rows, n_scored) = sensitivity(&l.table, None, sensitivity_reps, 3, table.seed)?;
                charts::sensitivity_chart(&dir.join("sensitivity"), &f.name, n_scored, f.score.direction, &l.table.methods, &rows)?;
                write_atomic(&dir.join("sensitivity.csv"), sensitivity_csv(&rows)?.as_bytes())?;
                Some(rows)
            } else {
                None
            };
            let md = report_markdown(&l.table, &h, sens.as_deref(), sensitivity_reps);
            write_atomic(&dir.join("headline.json"), serde_json::to_string_pretty(&h)?.as_bytes())?;
            write_atomic(&dir.join("headline.csv"), report::csv(&h).as_bytes())?;
            write_atomic(&dir.join("report.md"), md.as_bytes())?;
            writeln!(out, "report written to {}", dir.join("report.md").display())?;
        }
    }
    Ok(())
}

/// The sensitivity rows, and the number of scored points they were computed over.
fn sensitivity(t: &ScoreTable, budgets: Option<Vec<usize>>, reps: usize, restarts: usize, seed: u64) -> Result<(Vec<SensRow>, usize), Error> {
    // Only scored points take part: a point of p = 0 without scores is in no
    // re-weighting and no selection (SPEC §3), and p > 0 without scores is an error.
    let c = t.complete()?;
    let n = c.ids.len();
    let budgets = budgets.unwrap_or_else(|| default_budgets(n));
    if let Some(b) = budgets.iter().find(|&&b| b == 0) {
        return Err(Error::Usage(format!("--budgets: {b} is not a budget (K >= 1)")));
    }
    let zf = t.family.standardized();
    let z: Vec<Vec<f64>> = c.ids.iter().map(|&i| zf[i].clone()).collect();
    Ok((analyse(&t.methods, &c.means, &c.p, &z, &t.family.score, &Params { budgets, reps, seed, restarts }), n))
}

/// SPEC §3: M2's ratio estimator is biased when p is not uniform; say so where it is.
fn m2_note(p: &[f64]) -> String {
    let pos: Vec<f64> = p.iter().copied().filter(|&x| x > 0.0).collect();
    let uniform = pos.iter().all(|&x| (x - pos[0]).abs() <= 1e-12 * pos[0]);
    if uniform {
        String::new()
    } else {
        "Note: the importance is not uniform, so M2's ratio estimator (Σ p_i s_i / Σ p_i over the drawn points) is biased; M2U estimates from the same draws without bias.\n\n".into()
    }
}

fn sensitivity_markdown(rows: &[SensRow], p: &[f64]) -> String {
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

fn sensitivity_csv(rows: &[SensRow]) -> Result<String, Error> {
    let mut w = csv::Writer::from_writer(Vec::new());
    let io = |e: csv::Error| Error::Usage(e.to_string());
    w.write_record(["weighting", "selection", "budget", "method", "truth", "mean", "std", "abs_error", "reps"]).map_err(io)?;
    for r in rows {
        w.write_record([
            r.weighting.name().to_string(),
            r.selection.name().to_string(),
            r.budget.to_string(),
            r.method.clone(),
            r.truth.to_string(),
            r.mean.to_string(),
            r.std.to_string(),
            r.abs_error.to_string(),
            r.reps.to_string(),
        ])
        .map_err(io)?;
    }
    Ok(String::from_utf8(w.into_inner().map_err(|e| Error::Usage(e.to_string()))?).expect("utf-8"))
}

/// Profiles and histograms of every method over the scored points that carry
/// importance (SPEC §5), with the per-point means and importance they used.
fn profiles_and_histograms(t: &ScoreTable, reps: usize, seed: u64) -> Result<(Vec<Profile>, Vec<Histogram>, Vec<Vec<f64>>, Vec<f64>), Error> {
    let c = t.complete()?.weighted();
    let all = c.means.iter().flatten().copied();
    let (lo, hi) = all.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| (a.min(x), b.max(x)));
    let pad = ((hi - lo) * 0.02).max(1e-6);
    let taus = grid(lo - pad, hi + pad, 201);
    let d = t.family.score.direction;
    let profiles = (0..t.methods.len())
        .map(|m| profile(&t.methods[m], &c.p, &c.seeds[m], &c.means[m], d, &taus, reps, 0.95, seed.wrapping_add(m as u64)))
        .collect();
    let hists = c.means.iter().map(|s| histogram(&c.p, s, lo, hi, 20)).collect();
    Ok((profiles, hists, c.means, c.p))
}

fn report_markdown(t: &ScoreTable, h: &report::Headline, sens: Option<&[SensRow]>, sens_reps: usize) -> String {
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
        for r in rows.iter().filter(|r| r.weighting == crate::aggregate::sensitivity::Weighting::Original) {
            s.push_str(&format!("| {} | {} | {} | {:.4} | {:.4} |\n", r.selection.name().to_uppercase(), r.budget, r.method, r.abs_error, r.std));
        }
    }
    s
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
        "score: {} ({}), normalized {}; failure when normalized score is at least as bad as {}",
        f.score.metric,
        f.score.direction.word(),
        norm,
        f.score.failure
    )?;
    if !f.score.description.is_empty() {
        writeln!(out, "  {}", f.score.description)?;
    }
    Ok(())
}
