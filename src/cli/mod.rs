//! The `famjoco` command line: the arguments of every subcommand, and one function per
//! subcommand ([`commands`]) that loads its inputs, calls the crate that does the work
//! and hands the result to an [`crate::export`] writer.

pub mod args;
pub mod commands;

use crate::aggregate::select::SelMethod;
use crate::results::Device;
use crate::run::args::{Override, Points, DEFAULT_EVAL_EPISODES, DEFAULT_METHOD, DEFAULT_STEPS};
use crate::Error;
use args::{
    budget, checkpoint_every, episodes, level, nights, numerics, poll, recording_mode, reps, restarts, seed_scheme, seeds, seeds_usize,
    sel_method, steps, threads, workers, FamilyArg, TableArgs,
};
use clap::{Args, Parser, Subcommand, ValueEnum};
use std::path::PathBuf;

/// `--methods`' help: the registered methods.
fn methods_help() -> String {
    format!("Comma-separated methods: {}", crate::methods::help_list())
}

/// `--hyper`'s help: one table per registered method.
fn hyper_help() -> String {
    let tables: Vec<String> = crate::agents::ALGORITHMS.iter().map(|e| format!("[{}]", e.name)).collect();
    format!("Hyper-parameter file: TOML tables {}", tables.join(", "))
}

#[derive(Parser)]
#[command(name = "famjoco", version, about = "Evaluate deep-RL methods over families of MuJoCo MDPs")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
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
    /// Measure a normalization anchor on famjoco's own model at one point (the random
    /// policy: `--anchor low`; a method trained with its defaults: `--anchor high`);
    /// with --write, record it with its provenance in the --family-file.
    Calibrate(CalibrateCmd),
    /// One row per point MDP: id, context, importance.
    Points {
        #[command(flatten)]
        family: FamilyArg,
        #[arg(long)]
        csv: bool,
        /// Skip the oracle column (the model-based controller's score on every point,
        /// 3 episodes each: a few seconds on the larger families).
        #[arg(long)]
        no_oracle: bool,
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
    Rollout(RolloutCmd),
    /// Choose points for a budget before training (methodology §3) and write the selection.
    Select(SelectCmd),
    /// Overall performance per method and the point-MDP-vs-family headline (methodology §2, §6).
    Aggregate {
        #[command(flatten)]
        table: TableArgs,
        #[arg(long, value_enum, default_value = "md")]
        format: Format,
        /// Bootstrap repetitions.
        #[arg(long, default_value_t = 2000, value_parser = reps)]
        reps: usize,
        /// Interval level, strictly between 0 and 1.
        #[arg(long, default_value_t = 0.95, value_parser = level)]
        level: f64,
    },
    /// How well M1/M2/M3 selections estimate E_R across budgets (methodology §4).
    Sensitivity(SensitivityCmd),
    /// Weighted performance profiles, dominance pairs and score histograms (methodology §5).
    Profile {
        #[command(flatten)]
        table: TableArgs,
        /// Bootstrap repetitions for the bands.
        #[arg(long, default_value_t = 500, value_parser = reps)]
        reps: usize,
        /// Write profile.{svg,png} and histogram.{svg,png} here.
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
    },
    /// Train and evaluate methods on the points of a family (one model per point MDP,
    /// method and seed), resumably, and print the scores.
    Run(Box<RunCmd>),
    /// Done / running / pending / failed counts of a results directory and, for Slurm
    /// runs, the arrays' states; --wait blocks until nothing is queued or running, then
    /// prints the score table.
    Status {
        /// The results directory.
        results: PathBuf,
        #[arg(long)]
        wait: bool,
        /// Seconds between checks with --wait.
        #[arg(long, default_value_t = 5, value_parser = poll)]
        poll: usize,
    },
    /// Run a nightly benchmark suite, append the night to a history, write the report;
    /// exit 1 on a flagged regression.
    Nightly(NightlyCmd),
    /// The trends of a nightly history: Markdown with charts, and a JSON summary.
    NightlyReport {
        /// The history directory.
        history: PathBuf,
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// K: compare each night with the median of the last K good nights (default:
        /// each entry's own).
        #[arg(long, value_parser = nights)]
        baseline_nights: Option<usize>,
    },
    /// Re-run a job's saved policy on its point MDP and record the rollout (no retraining).
    Replay {
        /// A `famjoco run` results directory.
        results: PathBuf,
        /// Point id, or nominal / generic / simplified.
        #[arg(long)]
        point: String,
        /// The job's method.
        #[arg(long)]
        method: String,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Evaluation episodes to run from the job's evaluation seed; the last one is
        /// recorded in 3D. Default: the job's own number, so the recorded episode is the
        /// one the job recorded.
        #[arg(long, value_parser = episodes)]
        episodes: Option<usize>,
        #[arg(long, value_name = "FILE.rrd")]
        out: PathBuf,
    },
    /// One recording of the per-point scores over two context features, per method.
    FamilyView {
        /// A `famjoco run` results directory.
        results: PathBuf,
        /// Feature on the horizontal axis (default: of the two features that vary most
        /// among the results' points, the earlier).
        #[arg(long)]
        x: Option<String>,
        /// Feature on the vertical axis (default: the other of those two).
        #[arg(long)]
        y: Option<String>,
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
        #[arg(long, default_value_t = 2000, value_parser = reps)]
        reps: usize,
        /// Repetitions of the sensitivity analysis in the report.
        #[arg(long, default_value_t = 50, value_parser = reps)]
        sensitivity_reps: usize,
    },
}

#[derive(Args)]
pub struct CalibrateCmd {
    #[command(flatten)]
    family: FamilyArg,
    #[arg(long, value_enum)]
    anchor: crate::calibrate::Which,
    /// Point id, or nominal / generic / simplified.
    #[arg(long, default_value = "nominal")]
    point: String,
    /// Episodes per seed (random policy), or evaluation episodes per trained seed.
    #[arg(long, default_value_t = 50, value_parser = episodes)]
    episodes: usize,
    /// Seeds 0, 1, …, N−1.
    #[arg(long, default_value_t = 2, value_parser = seeds)]
    seeds: u64,
    /// The reference method of `--anchor high`.
    #[arg(long, default_value = "ppo")]
    method: String,
    /// Training env-steps per seed of `--anchor high`.
    #[arg(long, default_value_t = 1_000_000, value_parser = steps)]
    steps: u64,
    /// Results directory of the `--anchor high` training (resumable; default
    /// results/calibrate/FAMILY-METHOD-STEPS).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Write the anchor into the --family-file (the normalization and its provenance).
    #[arg(long)]
    write: bool,
}

#[derive(Args)]
pub struct RolloutCmd {
    #[command(flatten)]
    family: FamilyArg,
    #[arg(long)]
    point: String,
    #[arg(long, value_enum, default_value = "random")]
    policy: FixedPolicy,
    #[arg(long, default_value_t = 5, value_parser = episodes)]
    episodes: usize,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[arg(long)]
    json: bool,
    /// Also record the last episode to this .rrd file (open with `rerun FILE`).
    #[arg(long, value_name = "FILE")]
    record: Option<PathBuf>,
}

#[derive(Args)]
pub struct SelectCmd {
    #[command(flatten)]
    family: FamilyArg,
    /// Number of models that may be trained (N).
    #[arg(long)]
    budget: usize,
    /// Seeds per point (n); K = floor(N / n) points are chosen.
    #[arg(long, default_value_t = 1, value_parser = seeds_usize)]
    seeds_per_point: usize,
    #[arg(long, value_parser = sel_method())]
    method: SelMethod,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// k-means restarts (M3).
    #[arg(long, default_value_t = 10, value_parser = restarts)]
    restarts: usize,
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
}

#[derive(Args)]
pub struct SensitivityCmd {
    #[command(flatten)]
    table: TableArgs,
    /// Budgets K (points); default 5, 10, 20, 50, 100, 200, … and |U|.
    #[arg(long, value_delimiter = ',', value_parser = budget)]
    budgets: Option<Vec<usize>>,
    /// Repetitions per budget and method.
    #[arg(long, default_value_t = 100, value_parser = reps)]
    reps: usize,
    /// k-means restarts (M3).
    #[arg(long, default_value_t = 3, value_parser = restarts)]
    restarts: usize,
    #[arg(long, value_enum, default_value = "md")]
    format: Format,
    /// Also draw the chart to FILE.svg and FILE.png.
    #[arg(long, value_name = "FILE")]
    chart: Option<PathBuf>,
}

#[derive(Args)]
pub struct RunCmd {
    #[command(flatten)]
    family: FamilyArg,
    #[arg(long, value_delimiter = ',', default_value = DEFAULT_METHOD, help = methods_help())]
    methods: Vec<String>,
    /// `all`, or point ids and special names (nominal, generic, simplified, random: the thesis's random MDP, drawn once per family), comma-separated.
    #[arg(long, default_value = "all", conflicts_with = "selection")]
    points: Points,
    /// Run the points of a selection written by `famjoco select` (its weights are used
    /// for the estimate).
    #[arg(long, value_name = "FILE")]
    selection: Option<PathBuf>,
    /// Seeds per (point, method): 0, 1, …, N−1.
    #[arg(long, default_value_t = 1, value_parser = seeds)]
    seeds: u64,
    /// Training budget per job, in environment steps.
    #[arg(long, default_value_t = DEFAULT_STEPS, value_parser = steps)]
    steps: u64,
    /// Deterministic evaluation episodes of the final policy.
    #[arg(long, default_value_t = DEFAULT_EVAL_EPISODES, value_parser = episodes)]
    eval_episodes: usize,
    /// Jobs in parallel (default: one per core).
    #[arg(long, value_parser = workers)]
    workers: Option<usize>,
    /// Torch threads per job.
    #[arg(long, default_value_t = 1, value_parser = threads)]
    threads: usize,
    /// Results directory (default: results/FAMILY).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// cpu, cuda or cuda:N.
    #[arg(long, default_value = "cpu")]
    device: Device,
    /// Hyper-parameter preset under --hyper and --set: famjoco (each method's own
    /// defaults), sb3 (the libraries' bare defaults), zoo (RL Baselines3 Zoo's tuned
    /// settings for the family's classic task). Entries and sources: docs/src/presets.md.
    #[arg(long, value_name = "NAME", default_value = crate::agents::preset::DEFAULT)]
    preset: String,
    #[arg(long, value_name = "FILE", help = hyper_help())]
    hyper: Option<PathBuf>,
    /// A methods file declaring external methods (a training command per [name] table;
    /// docs/src/external.md), named in --methods beside the built-ins.
    #[arg(long, value_name = "FILE")]
    method_file: Option<PathBuf>,
    /// Override one hyper-parameter: METHOD.KEY=VALUE (TOML value), repeatable.
    #[arg(long = "set", value_name = "METHOD.KEY=VALUE")]
    sets: Vec<Override>,
    /// Redo jobs whose record says `failed` or `diverged`.
    #[arg(long)]
    retry_failed: bool,
    /// Per-job rerun recording: save (jobs/KEY/recording.rrd), spawn (a live viewer), off.
    #[arg(long, default_value = "save", value_parser = recording_mode())]
    rerun: crate::recording::Mode,
    /// Where the jobs run: `local` worker processes, or a `slurm` job array (the run
    /// submits and returns; `famjoco status OUT --wait` follows it).
    #[arg(long, value_enum, default_value = "local")]
    executor: ExecutorKind,
    /// Slurm partition of the array (checked against `sinfo`).
    #[arg(long, value_name = "P")]
    slurm_partition: Option<String>,
    /// Time limit of each array task (HH:MM:SS).
    #[arg(long, value_name = "HH:MM:SS")]
    slurm_time: Option<String>,
    /// CPUs per array task (default: --threads).
    #[arg(long, value_name = "N", value_parser = threads)]
    slurm_cpus_per_task: Option<usize>,
    /// Memory per array task (sbatch's --mem, e.g. 4G).
    #[arg(long, value_name = "M")]
    slurm_mem: Option<String>,
    /// At most K array tasks at once (--array=…%K).
    #[arg(long, value_name = "K", value_parser = workers)]
    slurm_max_running: Option<usize>,
    /// Another #SBATCH argument, verbatim (repeatable), e.g. --slurm-arg=--account=rl.
    #[arg(long = "slurm-arg", value_name = "ARG", allow_hyphen_values = true)]
    slurm_args: Vec<String>,
    /// Seconds before a task's time limit at which Slurm signals it (`--signal=B:USR1@S`):
    /// the job saves a checkpoint and the task requeues itself, to resume from it.
    #[arg(long, value_name = "S", default_value_t = crate::run::slurm::DEFAULT_SIGNAL_LEAD)]
    slurm_signal_lead: u64,
    /// Random streams of seed s: `shared` by every point (common random numbers; the
    /// default) or `per-point` (mixed from seed and point: independent points).
    #[arg(long, default_value = "shared", value_parser = seed_scheme())]
    seed_scheme: crate::results::SeedScheme,
    /// Each job saves its whole training state every N env-steps (`50000`), every
    /// interval of wall time (`90s`, `5m`, `1h`), or `off`; and always on SIGTERM or
    /// SIGUSR1, then stops. A restarted job resumes from its checkpoint.
    #[arg(long, value_name = "N|TIME|off", default_value = "5m", value_parser = checkpoint_every())]
    checkpoint_every: crate::results::CheckpointEvery,
    /// Numeric code paths: `reproducible` pins libtorch's MKL, ATen and oneDNN to their
    /// AVX2 paths, so a seed trains the same on any x86-64-v3 CPU; `native` lets them pick
    /// the CPU's fastest (results then depend on the machine). Recorded in every record.
    #[arg(long, default_value = "reproducible", value_parser = numerics())]
    numerics: crate::results::Numerics,
}

/// Where a run's (or a night's) jobs run.
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ExecutorKind {
    /// Worker processes on this machine (`--workers`).
    Local,
    /// A Slurm job array (`--slurm-*`; a night submits one per entry and waits for
    /// each); see `famjoco status`.
    Slurm,
}

#[derive(Args)]
pub struct NightlyCmd {
    /// The suite file (e.g. suites/nightly.toml).
    pub suite: PathBuf,
    /// The history directory (history.jsonl, nights/, report/); created if missing.
    /// Needed unless --check.
    #[arg(long, value_name = "DIR", required_unless_present = "check")]
    pub history: Option<PathBuf>,
    #[arg(long, value_enum, default_value = "local")]
    pub executor: ExecutorKind,
    /// With --executor slurm: another #SBATCH argument, verbatim (repeatable).
    #[arg(long = "slurm-arg", value_name = "ARG", allow_hyphen_values = true)]
    pub slurm_args: Vec<String>,
    /// Jobs in parallel (default: one per core).
    #[arg(long, value_parser = workers)]
    pub workers: Option<usize>,
    /// A label for the night (e.g. a branch or a change under test).
    #[arg(long)]
    pub label: Option<String>,
    /// The night's name (default: today's UTC date, YYYY-MM-DD); the same night rerun
    /// resumes its jobs and replaces its records.
    #[arg(long)]
    pub night: Option<String>,
    /// Only check the suite (families, methods, selections, overrides, every selected
    /// point's model) and exit; nothing is written.
    #[arg(long)]
    pub check: bool,
    /// Per-job rerun recordings of the night's jobs (off by default: a nightly job
    /// wants numbers, not files).
    #[arg(long, default_value = "off", value_parser = recording_mode())]
    pub rerun: crate::recording::Mode,
    /// Numeric code paths of the night's jobs (see `famjoco run --help`).
    #[arg(long, default_value = "reproducible", value_parser = numerics())]
    pub numerics: crate::results::Numerics,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum Format {
    Md,
    Csv,
    Json,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum FixedPolicy {
    /// Zero action (on a discrete task: choice 0).
    Zero,
    /// Uniform over the action space (on a discrete task: a uniform choice).
    Random,
    /// The task's model-based controller (the proof that the point is solvable).
    Oracle,
}

/// Parse `args` (the program name first) as a command line, without running it: the
/// check every command shown in the documentation passes.
pub fn parses<I: IntoIterator<Item = T>, T: Into<std::ffi::OsString> + Clone>(args: I) -> Result<(), clap::Error> {
    Cli::try_parse_from(args).map(|_| ())
}

/// The command line's definition (for its help texts).
pub fn command() -> clap::Command {
    <Cli as clap::CommandFactory>::command()
}

/// Parse the command line and run the subcommand.
pub fn run() -> Result<(), Error> {
    let cli = Cli::parse();
    let stdout = std::io::stdout();
    let out = &mut stdout.lock();
    match cli.cmd {
        Cmd::Families => commands::families(out),
        Cmd::Show { family, json } => commands::show(out, &family.load()?, json),
        Cmd::Points { family, csv, no_oracle } => commands::points(out, &family.load()?, csv, !no_oracle),
        Cmd::Mjcf { family, point } => commands::mjcf(out, &family.load()?, &point),
        Cmd::Check { family } => commands::check(out, &family.load()?),
        Cmd::Rollout(r) => commands::rollout(out, &r),
        Cmd::Calibrate(c) => commands::calibrate(out, &c),
        Cmd::Select(s) => commands::select(out, &s),
        Cmd::Aggregate { table, format, reps, level } => commands::aggregate(out, &table, format, reps, level),
        Cmd::Sensitivity(s) => commands::sensitivity(out, &s),
        Cmd::Profile { table, reps, out: dir } => commands::profile(out, &table, reps, dir.as_deref()),
        Cmd::Report { table, out: dir, reps, sensitivity_reps } => commands::report(out, &table, &dir, reps, sensitivity_reps),
        Cmd::Run(r) => commands::run(out, *r),
        Cmd::Job { spec } => crate::run::job::run_job(&spec),
        Cmd::Replay { results, point, method, seed, episodes, out: file } => {
            commands::replay(out, &results, &point, &method, seed, episodes, &file)
        }
        Cmd::FamilyView { results, x, y, out: file } => commands::family_view(out, &results, x.as_deref(), y.as_deref(), &file),
        Cmd::Nightly(n) => commands::nightly(out, &n),
        Cmd::Status { results, wait, poll } => commands::status(out, &results, wait, poll),
        Cmd::NightlyReport { history, out: dir, baseline_nights } => commands::nightly_report(out, &history, &dir, baseline_nights),
    }
}
