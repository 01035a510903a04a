//! `famjoco run`: train and evaluate every selected (point, method, seed) job of a
//! family into a results directory that survives being killed at any moment and
//! resumes where it stopped. The pipeline, one stage per module:
//!
//! [`RunArgs`] (typed arguments, [`args`]) → [`Plan`] (jobs and settings, checked) →
//! [`ResultsDir`] (lock, family copy, records, sweep; `famjoco_results`) → an
//! [`Executor`] ([`Local`] worker processes or a [`Slurm`] array; each job is
//! `famjoco job SPEC`, see [`job`] and the pipe's [`protocol`]) → [`Outcome`], which
//! the command line renders.
//!
//! A rerun of the same command skips jobs with a record and redoes the others.

pub mod args;
pub mod executor;
pub mod family_view;
pub mod hyper;
pub mod job;
pub mod local;
pub mod plan;
pub mod progress;
pub mod protocol;
pub mod replay;
pub mod slurm;
pub mod status;
mod triage;

pub use args::{Override, PointRef, Points, RunArgs};
pub use executor::{Ended, Executor};
pub use local::Local;
pub use plan::Plan;
pub use progress::Progress;
pub use slurm::{Slurm, SlurmOptions};

use crate::recording::RunView;
use crate::results::{JobRecord, JobSpec, Layout, Method, ResultsDir};
use crate::Error;

/// A job that failed or ran on unstable physics, and why.
#[derive(Debug, Clone)]
pub struct Failed {
    pub key: String,
    pub reason: String,
    /// Recorded by an earlier run (and not redone by this one).
    pub earlier: bool,
}

/// A job that did not finish: killed, stopped at a checkpoint (`at`), or not started
/// because the run was asked to stop.
#[derive(Debug, Clone)]
pub struct Unfinished {
    pub key: String,
    pub at: Option<u64>,
}

/// A job with a batch system, and what it said.
#[derive(Debug, Clone)]
pub struct Queued {
    pub key: String,
    pub why: String,
    /// Submitted by this run (else an earlier one).
    pub now: bool,
}

/// What a run ended with.
#[derive(Debug, Default)]
pub struct Outcome {
    /// Every finished job's record (earlier runs' and this one's), by (point, method, seed).
    pub records: Vec<JobRecord>,
    pub points: Vec<usize>,
    pub methods: Vec<Method>,
    /// A selection run's weights.
    pub weights: Option<Vec<(usize, f64)>>,
    pub failed: Vec<Failed>,
    pub unfinished: Vec<Unfinished>,
    pub queued: Vec<Queued>,
}

impl Outcome {
    /// What makes the run incomplete (exit status 1), if anything.
    pub fn problems(&self) -> Option<String> {
        if self.failed.is_empty() && self.unfinished.is_empty() {
            return None;
        }
        let mut msg = String::new();
        if !self.failed.is_empty() {
            let lines: Vec<String> = self
                .failed
                .iter()
                .map(|f| format!("{}: {}{}", f.key, f.reason, if f.earlier { " (an earlier run)" } else { "" }))
                .collect();
            msg += &format!(
                "{} job(s) failed or ran on unstable physics (records kept; `--retry-failed` redoes them):\n  {}\n",
                self.failed.len(),
                lines.join("\n  ")
            );
        }
        if !self.unfinished.is_empty() {
            let items: Vec<String> = self
                .unfinished
                .iter()
                .map(|u| match u.at {
                    Some(step) => format!("{} checkpointed at env-step {step}", u.key),
                    None => u.key.clone(),
                })
                .collect();
            msg += &format!(
                "{} job(s) did not finish ({}): rerun the same command to continue them (from their checkpoints)\n",
                self.unfinished.len(),
                items.join(", ")
            );
        }
        Some(msg.trim_end().to_string())
    }

    /// How many of the queued jobs this run submitted.
    pub fn submitted(&self) -> usize {
        self.queued.iter().filter(|q| q.now).count()
    }
}

/// A flag any of `signals` sets (instead of ending the process); with `second_quits`,
/// a second one ends it at once (status 130).
pub(crate) fn stop_flag(signals: &[i32], second_quits: bool) -> Result<std::sync::Arc<std::sync::atomic::AtomicBool>, Error> {
    let flag = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    for &sig in signals {
        let io = |e| Error::Io { path: format!("signal {sig}"), source: e };
        if second_quits {
            signal_hook::flag::register_conditional_shutdown(sig, 130, flag.clone()).map_err(io)?;
        }
        signal_hook::flag::register(sig, flag.clone()).map_err(io)?;
    }
    Ok(flag)
}

/// Run `a` on `executor`.
pub fn run(a: &RunArgs, executor: &dyn Executor) -> Result<Outcome, Error> {
    let plan = Plan::new(a)?;
    let dir = ResultsDir::open(&a.out, &plan.family, plan.selection.as_ref().map(|s| s.text.as_str()), executor.tolerates_live_jobs())?;
    let (records, todo) = triage::triage(&plan, &dir, a.retry_failed)?;
    if !executor.tolerates_live_jobs() {
        triage::refuse_jobs_queued_on_slurm(&dir, &todo)?;
    }
    // Jobs that failed in an earlier run (and are not redone now) still make the run
    // incomplete: the exit status says so every time, not only the first.
    let failed = records
        .iter()
        .filter(|r| r.status.needs_attention())
        .map(|r| Failed { key: r.key(), reason: r.reason.clone().unwrap_or_default(), earlier: true })
        .collect();
    if !todo.is_empty() {
        announce(&plan, records.len(), todo.len(), executor, a);
    }
    let mut outcome = Outcome { records, points: plan.points.clone(), methods: plan.methods.clone(), failed, ..Outcome::default() };
    let ended = execute(&plan, &dir, &outcome.records, todo, executor)?;
    for (spec, end) in ended {
        collect(&plan, &mut outcome, spec, end);
    }
    outcome.records.sort_by_key(|r| (r.point, crate::methods::rank(&r.method), r.seed));
    outcome.weights = plan.selection.map(|s| s.weights);
    Ok(outcome)
}

/// The run's opening line.
fn announce(plan: &Plan, finished: usize, todo: usize, executor: &dyn Executor, a: &RunArgs) {
    eprintln!(
        "famjoco run: {} — {} jobs ({} points × {} methods × {} seeds), {finished} already finished, {todo} to run {} × {} torch thread(s), {} env-steps each → {}",
        plan.family.name,
        plan.total(),
        plan.points.len(),
        plan.methods.len(),
        plan.seeds,
        executor.describe(todo),
        plan.threads,
        plan.steps(),
        a.out.display()
    );
}

/// Run the jobs with the run's progress and recording (a view of the records, rewritten
/// as jobs end: failing to write it does not fail the run).
fn execute(
    plan: &Plan,
    dir: &ResultsDir,
    done: &[JobRecord],
    todo: Vec<JobSpec>,
    executor: &dyn Executor,
) -> Result<Vec<(JobSpec, Ended)>, Error> {
    let view = (plan.rerun != crate::recording::Mode::Off).then(|| {
        let mut v = RunView::new(&dir.layout().run_recording(), &plan.family);
        for r in done {
            add_to_view(&mut v, dir.layout(), r);
        }
        std::sync::Mutex::new(v)
    });
    let mut progress = Progress::new(todo.len(), plan.steps(), plan.total(), done.len());
    if let Some(v) = &view {
        progress = progress.with_listener(Box::new(|_, ended| {
            if let Ended::Record(r) = ended {
                let mut v = v.lock().unwrap_or_else(|e| e.into_inner());
                add_to_view(&mut v, dir.layout(), r);
                if let Err(e) = v.maybe_write() {
                    eprintln!("famjoco run: warning: {e}");
                }
            }
        }));
    }
    let ended = executor.execute(dir, todo, &progress);
    progress.finish();
    drop(progress);
    if let Some(v) = view {
        if let Err(e) = v.into_inner().unwrap_or_else(|e| e.into_inner()).write() {
            eprintln!("famjoco run: warning: {e}");
        }
    }
    ended
}

/// Put how one job ended into the outcome (a failed process gets its `failed` record).
fn collect(plan: &Plan, o: &mut Outcome, spec: JobSpec, end: Ended) {
    let key = spec.key();
    let record = match end {
        Ended::Record(r) => *r,
        Ended::Failed(reason) => {
            let mut r = JobRecord::failed(&plan.family, &spec, reason);
            r.provenance = Some(crate::numerics::provenance(None));
            let _ = crate::results::write_record(&spec.record, &r);
            r
        }
        Ended::Killed | Ended::NotStarted => return o.unfinished.push(Unfinished { key, at: None }),
        Ended::Checkpointed { step } => return o.unfinished.push(Unfinished { key, at: Some(step) }),
        Ended::Queued { now, why } => return o.queued.push(Queued { key, why, now }),
    };
    if record.status.needs_attention() {
        o.failed.push(Failed { key, reason: record.reason.clone().unwrap_or_default(), earlier: false });
    }
    o.records.push(record);
}

/// Add a finished job to the run's recording.
fn add_to_view(v: &mut RunView, layout: &Layout, r: &JobRecord) {
    let recording = r.recording.as_ref().map(|p| layout.root().join(p));
    v.add(&r.key(), r.method.as_str(), r.point, r.seed, r.score, recording.as_deref().filter(|p| p.is_file()));
}
