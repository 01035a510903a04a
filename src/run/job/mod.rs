//! One job in its own process (`famjoco job SPEC`, started by `famjoco run` or by a
//! Slurm array task): train one method with one seed on one point MDP, evaluate the
//! final policy, save the policy and the full network state, and write the record last.
//!
//! A process per job isolates what cannot be recovered in-process: a MuJoCo engine
//! error exits the process (C cannot unwind), and a job killed with SIGKILL loses only
//! its own partial training. Its parts: [`supervise`] (its life tied to the run's),
//! [`observer`] (progress, the learning curve, recordings, checkpoints), [`evaluate`]
//! (artifacts, the final evaluation, the record).

mod evaluate;
mod observer;
mod supervise;

pub use evaluate::{eval_seed, evaluate_recorded, evaluate_recorded_actor, record_episode, score_into};

use super::protocol::{under_a_run, Line};
use crate::agents::{AgentError, Hyper, TrainSpec};
use crate::family::{Family, Point};
use crate::point_model::{compile_base, compile_point, PointModel};
use crate::recording::Recording;
use crate::results::lock::{hold_job_lock, hold_jobs_lock};
use crate::results::{write_record, JobRecord, JobSpec, JobStatus, Layout};
use crate::Error;
use observer::{Checkpointing, JobObserver, ProgressLines};
use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Instant;

/// The job's spec, and what it names: the family, the point and its compiled model.
pub struct Loaded {
    pub spec: JobSpec,
    /// A built-in method's hyper-parameters (none for an external method).
    pub hyper: Option<Hyper>,
    pub family: Family,
    pub point: Point,
    pub model: PointModel,
    pub layout: Layout,
}

fn load(spec_path: &Path) -> Result<Loaded, Error> {
    let spec = crate::results::read::spec(spec_path)?.ok_or_else(|| Error::Usage(format!("{}: no such job spec", spec_path.display())))?;
    let hyper = match spec.settings.external {
        Some(_) => None,
        None => Some(Hyper::from_json(spec.method.as_str(), &spec.settings.hyper, &spec_path.display().to_string())?),
    };
    let family = Family::from_file(&spec.family_file)?;
    let point = family
        .points
        .get(spec.point)
        .ok_or_else(|| Error::Usage(format!("{}: point {} is not in family `{}`", spec_path.display(), spec.point, family.name)))?
        .clone();
    let base = compile_base(&family)?;
    let model = compile_point(&family, &base, &point)?;
    let layout = spec.layout();
    Ok(Loaded { spec, hyper, family, point, model, layout })
}

pub fn run_job(spec_path: &Path) -> Result<(), Error> {
    // Before any numeric library runs (they read their modes when first used) and
    // before any other thread starts.
    let numerics = crate::results::read::spec(spec_path).ok().flatten().map(|s| s.numerics).unwrap_or_default();
    crate::numerics::apply(numerics);
    supervise::die_with_the_run();
    // First: a stop that arrives while the job loads must not kill it.
    // SIGTERM (a batch system's stop or time limit), SIGUSR1 (Slurm's `--signal`) and
    // SIGINT (Ctrl-C) ask the job to checkpoint at its next boundary and stop.
    use signal_hook::consts::{SIGINT, SIGTERM, SIGUSR1};
    let stop = super::stop_flag(&[SIGTERM, SIGUSR1, SIGINT], false)?;
    let j = load(spec_path)?;
    // Before anything is written: a second process of a live job is refused, and records
    // nothing (the job is not failed; its first process goes on).
    let _job_lock = hold_job_lock(&j.layout, &j.spec.key())?;
    let train = |j: &Loaded| match (&j.hyper, &j.spec.settings.external) {
        (Some(h), _) => train_and_record(j, h, stop),
        (None, Some(ext)) => crate::external::job::run(j, ext),
        (None, None) => unreachable!("a job is a built-in's or an external method's"),
    };
    if under_a_run() {
        return train(&j);
    }
    // Started by a batch system: no run reads this process's exit status, so a failure
    // is recorded here, as a local run records it for its workers.
    let result = train(&j);
    // A job stopped at a checkpoint is unfinished, not failed.
    if let Some(e) = result.as_ref().err().filter(|e| !matches!(e, Error::Checkpointed { .. })) {
        let mut r = JobRecord::failed(&j.family, &j.spec, format!("{e}"));
        r.provenance = Some(crate::numerics::provenance(Some(j.spec.numerics)));
        let _ = write_record(&j.spec.record, &r);
    }
    result
}

/// Train (resuming from the job's checkpoint), save, evaluate, and write the record.
fn train_and_record(j: &Loaded, hyper: &Hyper, stop: Arc<AtomicBool>) -> Result<(), Error> {
    let _jobs_lock = hold_jobs_lock(&j.layout)?;
    let spec = &j.spec;
    tch::set_num_threads(spec.threads as i32);
    tch::set_num_interop_threads(1);
    let device = crate::agents::device::tch(spec.device)?;
    let mut env = j.model.env(&j.family, spec.stream_seed())?;
    let key = spec.key();
    let ckpt_path = j.layout.job_checkpoint(&key);
    let resume = observer::load_checkpoint(&ckpt_path, &j.layout.job_stale_checkpoint(&key), spec)?;
    let mut recording = Recording::open(spec.rerun, &j.layout.job_recording(&key), &format!("{} {key}", j.family.name))?;
    recording.context(&j.family, &j.point, Some(spec.method.as_str()), Some(spec.seed));
    recording.job_layout(spec.settings.steps, false);
    if let Some(w) = crate::numerics::warning(&crate::numerics::record(spec.numerics)) {
        eprintln!("famjoco job {key}: warning: {w}");
    }
    let t0 = Instant::now();
    let ckpt = Checkpointing::new(ckpt_path.clone(), spec, stop);
    let mut observer = JobObserver {
        progress: ProgressLines::new(spec.settings.steps),
        curve: Vec::new(),
        reports: under_a_run(),
        rec: &recording,
        clock: (Instant::now(), 0),
        ckpt,
    };
    let start = resume.as_ref().map_or(0, |ck| ck.step);
    if let Some(ck) = &resume {
        observer.restore_job_state(ck)?;
        eprintln!("famjoco job {key}: resuming from {} at env-step {start}", ckpt_path.display());
    }
    observer.ckpt.schedule(start);
    observer.clock = (Instant::now(), start);
    if observer.reports && start > 0 {
        Line::Progress(start).send_stdout();
    }
    let train_spec = TrainSpec { steps: spec.settings.steps, seed: spec.stream_seed(), device };
    let trained = hyper.train(&mut env, train_spec, resume, &mut observer);
    let JobObserver { ckpt, curve, .. } = observer;
    if let Err(AgentError::Checkpointed { step }) = trained {
        recording.abandon();
        Line::Checkpointed(step).send_stdout();
        eprintln!(
            "famjoco job {key}: checkpointed at env-step {step} of {} ({}); run it again to continue",
            spec.settings.steps,
            ckpt_path.display()
        );
        return Err(Error::Checkpointed { step });
    }
    let mut rec = JobRecord::blank(&j.family, spec);
    rec.provenance = Some(crate::numerics::provenance(Some(spec.numerics)));
    (rec.train_seconds, rec.checkpoints, rec.checkpoint_seconds) = (ckpt.train_seconds(), ckpt.saved, ckpt.seconds);
    (rec.resumed_at, rec.train_curve, rec.warnings_train) = (ckpt.resumed_at.clone(), curve, env.warnings_total());
    match trained {
        Ok(t) => {
            evaluate::save_artifacts(j, &t, &mut rec)?;
            evaluate::evaluate(j, &t, &mut recording, &mut rec)?;
        }
        Err(AgentError::Diverged(reason)) => (rec.status, rec.reason) = (JobStatus::Diverged, Some(reason)),
        Err(e) => return Err(e.into()),
    }
    finish(j, recording, rec, t0.elapsed().as_secs_f64() + ckpt.train_seconds_before, &ckpt_path)
}

/// The recording, the record (the job's last act), and the checkpoint's removal.
fn finish(j: &Loaded, recording: Recording, mut rec: JobRecord, wall: f64, ckpt_path: &Path) -> Result<(), Error> {
    recording.job_layout(j.spec.settings.steps, true);
    if let Some(p) = recording.finish()? {
        rec.recording = Some(j.layout.relative(&p));
    }
    rec.wall_seconds = wall;
    rec.finished_at = crate::results::record::now();
    write_record(&j.spec.record, &rec)?;
    // The record exists: the checkpoint has done its work.
    match std::fs::remove_file(ckpt_path) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(Error::io(ckpt_path, e)),
        _ => Ok(()),
    }
}
