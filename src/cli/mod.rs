//! The `famjoco` command line: the arguments of every subcommand, and one function per
//! subcommand ([`commands`]) that loads its inputs, calls the crate that does the work
//! and hands the result to an [`crate::export`] writer.

pub mod args;
pub mod commands;

use crate::agents::{Device, Method};
use crate::aggregate::select::SelMethod;
use crate::Error;
use args::{at_least_one, at_least_one_u64, checkpoint_every, level, recording_mode, seed_scheme, sel_method, FamilyArg, TableArgs};
use clap::{Args, Parser, Subcommand, ValueEnum};
use std::path::PathBuf;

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
    /// Choose points for a budget before training (SPEC §3) and write the selection.
    Select(SelectCmd),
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
    Sensitivity(SensitivityCmd),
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
        #[arg(long, default_value_t = 5, value_parser = at_least_one)]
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
        #[arg(long, value_parser = at_least_one)]
        baseline_nights: Option<usize>,
    },
    /// Re-run a job's saved policy on its point MDP and record the rollout (no retraining).
    Replay {
        /// A `famjoco run` results directory.
        results: PathBuf,
        /// Point id, or nominal / generic / simplified.
        #[arg(long)]
        point: String,
        #[arg(long)]
        method: Method,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Evaluation episodes to run from the job's evaluation seed; the last one is
        /// recorded in 3D. Default: the job's own number, so the recorded episode is the
        /// one the job recorded.
        #[arg(long, value_parser = at_least_one)]
        episodes: Option<usize>,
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
pub struct CalibrateCmd {
    #[command(flatten)]
    family: FamilyArg,
    #[arg(long, value_enum)]
    anchor: crate::calibrate::Which,
    /// Point id, or nominal / generic / simplified.
    #[arg(long, default_value = "nominal")]
    point: String,
    /// Episodes per seed (random policy), or evaluation episodes per trained seed.
    #[arg(long, default_value_t = 50, value_parser = at_least_one)]
    episodes: usize,
    /// Seeds 0, 1, …, N−1.
    #[arg(long, default_value_t = 2, value_parser = at_least_one_u64)]
    seeds: u64,
    /// The reference method of `--anchor high`.
    #[arg(long, default_value = "ppo")]
    method: Method,
    /// Training env-steps per seed of `--anchor high`.
    #[arg(long, default_value_t = 1_000_000, value_parser = at_least_one_u64)]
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
    #[arg(long, default_value_t = 5, value_parser = at_least_one)]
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
    #[arg(long, default_value_t = 1, value_parser = at_least_one)]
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
}

#[derive(Args)]
pub struct SensitivityCmd {
    #[command(flatten)]
    table: TableArgs,
    /// Budgets K (points); default 5, 10, 20, 50, 100, 200, … and |U|.
    #[arg(long, value_delimiter = ',', value_parser = at_least_one)]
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
}

#[derive(Args)]
pub struct RunCmd {
    #[command(flatten)]
    family: FamilyArg,
    /// Comma-separated methods: sac, td3, ppo, trpo, dqn, ars.
    #[arg(long, value_delimiter = ',', default_value = "sac")]
    methods: Vec<Method>,
    /// `all`, or point ids and special names (nominal, generic, simplified), comma-separated.
    #[arg(long, default_value = "all", conflicts_with = "selection")]
    points: String,
    /// Run the points of a selection written by `famjoco select` (its weights are used
    /// for the estimate).
    #[arg(long, value_name = "FILE")]
    selection: Option<PathBuf>,
    /// Seeds per (point, method): 0, 1, …, N−1.
    #[arg(long, default_value_t = 1, value_parser = at_least_one_u64)]
    seeds: u64,
    /// Training budget per job, in environment steps.
    #[arg(long, default_value_t = 1_000_000, value_parser = at_least_one_u64)]
    steps: u64,
    /// Deterministic evaluation episodes of the final policy.
    #[arg(long, default_value_t = 10, value_parser = at_least_one)]
    eval_episodes: usize,
    /// Jobs in parallel (default: one per core).
    #[arg(long, value_parser = at_least_one)]
    workers: Option<usize>,
    /// Torch threads per job.
    #[arg(long, default_value_t = 1, value_parser = at_least_one)]
    threads: usize,
    /// Results directory (default: results/FAMILY).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// cpu, cuda or cuda:N.
    #[arg(long, default_value = "cpu")]
    device: Device,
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
    #[arg(long, default_value = "save", value_parser = recording_mode())]
    rerun: crate::recording::Mode,
    /// Where the jobs run: `local` worker processes, or a `slurm` job array (the run
    /// submits and returns; `famjoco status OUT --wait` follows it).
    #[arg(long, value_enum, default_value = "local")]
    executor: RunExecutor,
    /// Slurm partition of the array (checked against `sinfo`).
    #[arg(long, value_name = "P")]
    slurm_partition: Option<String>,
    /// Time limit of each array task (HH:MM:SS).
    #[arg(long, value_name = "HH:MM:SS")]
    slurm_time: Option<String>,
    /// CPUs per array task (default: --threads).
    #[arg(long, value_name = "N", value_parser = at_least_one)]
    slurm_cpus_per_task: Option<usize>,
    /// Memory per array task (sbatch's --mem, e.g. 4G).
    #[arg(long, value_name = "M")]
    slurm_mem: Option<String>,
    /// At most K array tasks at once (--array=…%K).
    #[arg(long, value_name = "K", value_parser = at_least_one)]
    slurm_max_running: Option<usize>,
    /// Another #SBATCH argument, verbatim (repeatable), e.g. --slurm-arg=--account=rl.
    #[arg(long = "slurm-arg", value_name = "ARG", allow_hyphen_values = true)]
    slurm_args: Vec<String>,
    /// Seconds before a task's time limit at which Slurm signals it (`--signal=B:USR1@S`):
    /// the job saves a checkpoint and the task requeues itself, to resume from it.
    #[arg(long, value_name = "S", default_value_t = 120)]
    slurm_signal_lead: u64,
    /// Random streams of seed s: `shared` by every point (common random numbers; the
    /// default) or `per-point` (mixed from seed and point: independent points).
    #[arg(long, default_value = "shared", value_parser = seed_scheme())]
    seed_scheme: crate::run::record::SeedScheme,
    /// Each job saves its whole training state every N env-steps (`50000`), every
    /// interval of wall time (`90s`, `5m`, `1h`), or `off`; and always on SIGTERM or
    /// SIGUSR1, then stops. A restarted job resumes from its checkpoint.
    #[arg(long, value_name = "N|TIME|off", default_value = "5m", value_parser = checkpoint_every())]
    checkpoint_every: crate::run::record::CheckpointEvery,
}

/// Where a night's jobs run.
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ExecutorKind {
    /// Worker processes on this machine.
    Local,
    /// A Slurm job array per entry (default Slurm options, plus --slurm-arg); the night
    /// waits for each.
    Slurm,
}

/// Where a run's jobs run.
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum RunExecutor {
    /// Worker processes on this machine (`--workers`).
    Local,
    /// One Slurm job array (`--slurm-*`); see `famjoco status`.
    Slurm,
}

#[derive(Args)]
pub struct NightlyCmd {
    /// The suite file (e.g. benchmarks/nightly.toml).
    pub suite: PathBuf,
    /// The history directory (history.jsonl, nights/, report/); created if missing.
    #[arg(long, value_name = "DIR")]
    pub history: PathBuf,
    #[arg(long, value_enum, default_value = "local")]
    pub executor: ExecutorKind,
    /// With --executor slurm: another #SBATCH argument, verbatim (repeatable).
    #[arg(long = "slurm-arg", value_name = "ARG", allow_hyphen_values = true)]
    pub slurm_args: Vec<String>,
    /// Jobs in parallel (default: one per core).
    #[arg(long, value_parser = at_least_one)]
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
            commands::replay(out, &results, &point, method, seed, episodes, &file)
        }
        Cmd::FamilyView { results, x, y, out: file } => commands::family_view(out, &results, &x, &y, &file),
        Cmd::Nightly(n) => commands::nightly(out, &n),
        Cmd::Status { results, wait, poll } => commands::status(out, &results, wait, poll),
        Cmd::NightlyReport { history, out: dir, baseline_nights } => commands::nightly_report(out, &history, &dir, baseline_nights),
    }
}
