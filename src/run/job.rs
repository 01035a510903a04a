//! One job in its own process (`famjoco job SPEC`, started by `famjoco run`): train one
//! method with one seed on one point MDP, evaluate the final policy, save the policy and
//! the full network state, and write the record last.
//!
//! A process per job isolates what cannot be recovered in-process: a MuJoCo engine
//! error exits the process (C cannot unwind), and a job killed with SIGKILL loses only
//! its own partial training.

use super::record::{now, CheckpointEvery, JobRecord, JobSpec, JobStatus};
use super::results_dir::{hold_job_lock, hold_jobs_lock, write_record};
use crate::agents::checkpoint::{Boundary, Checkpoint};
use crate::agents::{self, AgentError, Hyper, Method, Observer, TrainSpec, Trained};
use crate::aggregate::results::Layout;
use crate::evaluate::{run_episodes, summarize};
use crate::family::{Family, Point};
use crate::point_model::{compile_base, compile_point, PointModel};
use crate::recording::Recording;
use crate::tasks::Env;
use crate::Error;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Reports progress to the parent run on stdout (`progress STEPS` lines), about every
/// 1 % of the job and at least every 2 000 steps.
struct Progress {
    every: u64,
    next: u64,
}

/// What a job observes of its training: progress for the run, the learning curve for
/// the record, the recording's scalars (episode returns, the algorithm's losses at its
/// own rate, steps/s every 1 000 steps), and when to checkpoint.
struct JobObserver<'a> {
    progress: Progress,
    /// (env-steps done, return) of every training episode so far.
    curve: Vec<(u64, f64)>,
    /// Whether a run reads the `progress` lines (not under a batch system).
    reports: bool,
    rec: &'a Recording,
    clock: (Instant, u64),
    ckpt: Checkpointing,
}

/// When and where a job saves its checkpoints, and what they cost.
struct Checkpointing {
    path: PathBuf,
    every: CheckpointEvery,
    /// The next checkpoint is due at this env-step (`Steps`) …
    next_step: u64,
    /// … or at this instant (`Seconds`).
    next_at: Instant,
    /// Set by SIGTERM / SIGUSR1 / SIGINT: checkpoint at the next boundary, then stop.
    stop: Arc<AtomicBool>,
    /// Carried over from the job's earlier segments, plus this one's.
    saved: u64,
    seconds: f64,
    train_seconds_before: f64,
    resumed_at: Vec<u64>,
    started: Instant,
    fingerprint: String,
}

impl Checkpointing {
    fn schedule(&mut self, step: u64) {
        match self.every {
            CheckpointEvery::Steps(n) => self.next_step = step + n,
            CheckpointEvery::Seconds(s) => self.next_at = Instant::now() + Duration::from_secs(s),
            CheckpointEvery::Off => {}
        }
    }
    /// Training time of the whole job so far (every segment).
    fn train_seconds(&self) -> f64 {
        self.train_seconds_before + self.started.elapsed().as_secs_f64()
    }
}

impl Observer for JobObserver<'_> {
    fn boundary(&mut self, step: u64) -> Boundary {
        let c = &self.ckpt;
        if c.stop.load(Ordering::SeqCst) {
            return Boundary::SaveAndStop;
        }
        let due = match c.every {
            CheckpointEvery::Steps(_) => step >= c.next_step,
            CheckpointEvery::Seconds(_) => Instant::now() >= c.next_at,
            CheckpointEvery::Off => false,
        };
        if due {
            Boundary::Save
        } else {
            Boundary::Continue
        }
    }

    fn checkpoint(&mut self, mut ck: Checkpoint) -> Result<(), AgentError> {
        let t = Instant::now();
        let step = ck.step;
        let c = &mut self.ckpt;
        ck.put("job/fingerprint", &c.fingerprint);
        ck.put("job/checkpoints", &(c.saved + 1));
        ck.put("job/resumed_at", &c.resumed_at);
        ck.put("job/progress_next", &self.progress.next);
        // Steps as f64 are exact far beyond any budget (2^53).
        ck.put_f64s("job/curve", &self.curve.iter().flat_map(|&(t, r)| [t as f64, r]).collect::<Vec<_>>());
        let series = self.rec.unsent_scalars();
        ck.put("job/recording", &series.iter().map(|(k, tl, t, _)| (k, tl, t)).collect::<Vec<_>>());
        ck.put_f64s("job/recording/values", &series.iter().flat_map(|s| s.3.iter().copied()).collect::<Vec<_>>());
        // This checkpoint's own write counts as checkpointing time of the resumed job.
        let seconds = c.seconds + t.elapsed().as_secs_f64();
        ck.put_f64s("job/seconds", &[c.train_seconds(), seconds]);
        ck.write(&c.path).map_err(|e| AgentError::Resume(format!("writing {}: {e}", c.path.display())))?;
        c.saved += 1;
        c.seconds += t.elapsed().as_secs_f64();
        c.schedule(step);
        Ok(())
    }

    fn steps(&mut self, done: u64) {
        let p = &mut self.progress;
        // Progress lines are for the run that reads this process's stdout.
        if done >= p.next && self.reports {
            let mut o = std::io::stdout().lock();
            let _ = writeln!(o, "progress {done}");
            let _ = o.flush();
            p.next = done + p.every;
        }
        if self.rec.is_on() && done.is_multiple_of(1000) {
            let dt = self.clock.0.elapsed().as_secs_f64();
            self.rec.scalar("env_step", done, "train/steps_per_second", (done - self.clock.1) as f64 / dt.max(1e-9));
            self.clock = (Instant::now(), done);
        }
    }
    fn episode(&mut self, step: u64, ret: f64, _len: usize) {
        self.curve.push((step, ret));
        self.rec.scalar("env_step", step, "train/episode_return", ret);
    }
    fn scalars(&mut self, step: u64, values: &[(&'static str, f64)]) {
        for (k, v) in values {
            self.rec.scalar("env_step", step, &format!("train/{k}"), *v);
        }
    }
}

/// Run `k` deterministic evaluation episodes; the last one is recorded frame by frame
/// (see [`record_episode`]), its start pose also at `trained` on `env_step` (the end of
/// training).
pub fn evaluate_recorded(
    env: &mut Env,
    k: usize,
    policy: &crate::agents::policy::Policy,
    rec: &mut Recording,
    model: &crate::mujoco::Model,
    trained: u64,
) -> Vec<crate::tasks::EpisodeStats> {
    let mut eps = run_episodes(env, k.saturating_sub(1), |o, a| policy.act(o, a));
    eps.push(record_episode(env, rec, model, Some(trained), |o, a| policy.act(o, a)));
    eps
}

/// One episode from a reset, recorded: frame 0 is the state after the reset (with its
/// forward kinematics), frame t the state after t control steps, each frame's reward on
/// `eval_frame`; with `trained`, the start pose also at that `env_step`.
pub fn record_episode(
    env: &mut Env,
    rec: &mut Recording,
    model: &crate::mujoco::Model,
    trained: Option<u64>,
    mut act: impl FnMut(&[f32], &mut [f32]),
) -> crate::tasks::EpisodeStats {
    rec.model(model);
    let mut obs = vec![0f32; env.obs_dim()];
    let mut a = vec![0f32; env.act_dim()];
    env.reset(&mut obs);
    rec.frame(0, env.data());
    if let Some(t) = trained {
        rec.pose("env_step", t, env.data());
    }
    let mut t = 0u64;
    loop {
        act(&obs, &mut a);
        let s = env.step(&a, &mut obs);
        t += 1;
        rec.frame(t, env.data());
        rec.scalar("eval_frame", t, "eval/reward", s.reward);
        if s.terminated || s.truncated {
            break;
        }
    }
    env.episode()
}

pub fn hyper_from(method: Method, v: &serde_json::Value) -> Result<Hyper, serde_json::Error> {
    Ok(match method {
        Method::Sac => Hyper::Sac(serde_json::from_value(v.clone())?),
        Method::Td3 => Hyper::Td3(serde_json::from_value(v.clone())?),
        Method::Ppo => Hyper::Ppo(serde_json::from_value(v.clone())?),
        Method::Trpo => Hyper::Trpo(serde_json::from_value(v.clone())?),
        Method::Dqn => Hyper::Dqn(serde_json::from_value(v.clone())?),
        Method::Ars => Hyper::Ars(serde_json::from_value(v.clone())?),
    })
}

/// The evaluation seed is distinct from every training seed's stream.
pub fn eval_seed(seed: u64) -> u64 {
    seed ^ 0x00e7_a100_0000_0000
}

/// The environment variable through which a run tells its job processes its pid.
pub const RUN_PID_ENV: &str = "FAMJOCO_RUN_PID";

/// Whether a run started this job process (it reads its progress lines and records
/// its failure), not a batch system.
fn under_a_run() -> bool {
    std::env::var_os(RUN_PID_ENV).is_some()
}

/// Tie this job process's life to the run that started it, so no job outlives its run
/// and writes into a directory a resumed run already owns:
/// - the kernel sends SIGKILL when the run's spawning thread dies (`PR_SET_PDEATHSIG`;
///   the run's worker threads wait on their job, so that is when the run dies), and a
///   run that died before the signal was armed is caught by comparing the parent pid;
/// - belt and braces, EOF on stdin (the run holds the pipe open) ends the process with
///   SIGKILL too: no destructors run, so libtorch is never torn down under the training
///   thread, and the message to a possibly closed stderr cannot panic.
///
/// A job started by a batch system (no run pid in the environment: a Slurm array task)
/// has no run to follow; it dies with its parent (the batch step) only.
fn die_with_the_run() {
    let _ = rustix::process::set_parent_process_death_signal(Some(rustix::process::Signal::KILL));
    let Some(run) = std::env::var(RUN_PID_ENV).ok().and_then(|v| v.parse::<i32>().ok()) else { return };
    if rustix::process::getppid().map(|p| p.as_raw_nonzero().get()) != Some(run) {
        kill_self("the run that started this job is gone before it began");
    }
    std::thread::spawn(|| {
        let mut sink = [0u8; 64];
        let mut stdin = std::io::stdin();
        while let Ok(n) = stdin.read(&mut sink) {
            if n == 0 {
                break;
            }
        }
        kill_self("the run that started this job went away");
    });
}

fn kill_self(why: &str) -> ! {
    let _ = writeln!(std::io::stderr(), "error: {why}; stopping");
    let _ = rustix::process::kill_process(rustix::process::getpid(), rustix::process::Signal::KILL);
    std::process::abort() // not reached: SIGKILL cannot be caught
}

/// The job's spec, and what it names: the family, the point and its compiled model.
struct Loaded {
    spec: JobSpec,
    hyper: Hyper,
    family: Family,
    point: Point,
    model: PointModel,
    layout: Layout,
}

fn load(spec_path: &Path) -> Result<Loaded, Error> {
    let text = std::fs::read_to_string(spec_path).map_err(|e| Error::io(spec_path, e))?;
    let spec: JobSpec = serde_json::from_str(&text).map_err(|e| Error::Usage(format!("{}: {e}", spec_path.display())))?;
    let hyper = hyper_from(spec.method, &spec.settings.hyper)
        .map_err(|e| Error::Usage(format!("{}: hyper-parameters: {e}", spec_path.display())))?;
    let family = Family::from_file(&spec.family_file)?;
    let point = family
        .points
        .get(spec.point)
        .ok_or_else(|| Error::Usage(format!("{}: point {} is not in family `{}`", spec_path.display(), spec.point, family.name)))?
        .clone();
    let base = compile_base(&family)?;
    let model = compile_point(&family, &base, &point)?;
    // The spec's record lies in `OUT/records/`.
    let layout = Layout::new(spec.record.parent().and_then(|p| p.parent()).unwrap_or(Path::new(".")));
    Ok(Loaded { spec, hyper, family, point, model, layout })
}

pub fn run_job(spec_path: &Path) -> Result<(), Error> {
    die_with_the_run();
    // First: a stop that arrives while the job loads must not kill it.
    // SIGTERM (a batch system's stop or time limit), SIGUSR1 (Slurm's `--signal`) and
    // SIGINT (Ctrl-C) ask the job to checkpoint at its next boundary and stop.
    use signal_hook::consts::{SIGINT, SIGTERM, SIGUSR1};
    let stop = super::stop_flag(&[SIGTERM, SIGUSR1, SIGINT], false)?;
    let j = load(spec_path)?;
    // Before anything is written: a second process of a live job is refused, and records
    // nothing (the job is not failed; its first process goes on).
    let _job_lock = hold_job_lock(&j.layout, &j.spec.key())?;
    if under_a_run() {
        return train_and_record(&j, stop);
    }
    // Started by a batch system: no run reads this process's exit status, so a failure
    // is recorded here, as a local run records it for its workers.
    let result = train_and_record(&j, stop);
    // A job stopped at a checkpoint is unfinished, not failed.
    if let Some(e) = result.as_ref().err().filter(|e| !matches!(e, Error::Checkpointed { .. })) {
        let r = JobRecord::failed(&j.family, &j.spec, format!("{e}"));
        let _ = super::results_dir::write_record(&j.spec.record, &r);
    }
    result
}

/// What identifies the job a checkpoint belongs to: its key and every setting that
/// determines its result.
fn fingerprint(spec: &JobSpec) -> String {
    let settings = serde_json::to_string(&spec.settings).expect("settings serialize");
    format!("{} {}", spec.key(), super::record::fnv_hex(settings.as_bytes()))
}

/// The job's checkpoint, if there is one of this job. A checkpoint of other settings
/// (the directory was reused with `--retry-failed` after a change) is set aside under
/// `checkpoint.ckpt.stale`; a damaged one is an error naming the file.
fn load_checkpoint(path: &Path, spec: &JobSpec) -> Result<Option<Checkpoint>, Error> {
    if !path.exists() {
        return Ok(None);
    }
    let ck = Checkpoint::read(path)
        .map_err(|e| Error::Usage(format!("checkpoint {}: {e}; delete it to restart this job from env-step 0", path.display())))?;
    let fp: String = ck.get("job/fingerprint").unwrap_or_default();
    if fp != fingerprint(spec) {
        let stale = path.with_extension("ckpt.stale");
        eprintln!("famjoco job: {} was saved by a job with other settings ({fp}); set aside as {}", path.display(), stale.display());
        std::fs::rename(path, &stale).map_err(|e| Error::io(path, e))?;
        return Ok(None);
    }
    Ok(Some(ck))
}

/// The exit status of a job that saved a checkpoint and stopped before finishing
/// (EX_TEMPFAIL: run it again to continue).
pub const CHECKPOINTED_EXIT: u8 = 75;

fn train_and_record(j: &Loaded, stop: Arc<AtomicBool>) -> Result<(), Error> {
    let _jobs_lock = hold_jobs_lock(&j.layout)?;
    let spec = &j.spec;
    tch::set_num_threads(spec.threads as i32);
    tch::set_num_interop_threads(1);
    let device = spec.device.tch()?;
    let mut env = j.model.env(&j.family, spec.stream_seed())?;
    let key = spec.key();
    let ckpt_path = j.layout.job_checkpoint(&key);
    let resume = load_checkpoint(&ckpt_path, spec)?;
    let mut recording = Recording::open(spec.rerun, &j.layout.job_recording(&key), &format!("{} {key}", j.family.name))?;
    recording.context(&j.family, &j.point, Some(spec.method.name()), Some(spec.seed));
    recording.job_layout();

    let t0 = Instant::now();
    let mut ckpt = Checkpointing {
        path: ckpt_path.clone(),
        every: spec.checkpoint_every,
        next_step: 0,
        next_at: Instant::now(),
        stop,
        saved: 0,
        seconds: 0.0,
        train_seconds_before: 0.0,
        resumed_at: vec![],
        started: t0,
        fingerprint: fingerprint(spec),
    };
    let mut progress = Progress { every: (spec.settings.steps / 100).clamp(1, 2000), next: 0 };
    let mut start = 0;
    let mut curve = Vec::new();
    if let Some(ck) = &resume {
        start = ck.step;
        curve = restore_job_state(ck, &mut ckpt, &mut progress, &recording)?;
        eprintln!("famjoco job {key}: resuming from {} at env-step {start}", ckpt_path.display());
    }
    ckpt.schedule(start);
    let mut observer = JobObserver { progress, curve, reports: under_a_run(), rec: &recording, clock: (Instant::now(), start), ckpt };
    if observer.reports && start > 0 {
        println!("progress {start}");
    }
    let train_spec = TrainSpec { steps: spec.settings.steps, seed: spec.stream_seed(), device };
    let trained = agents::resume(&j.hyper, &mut env, train_spec, resume, &mut observer);
    let JobObserver { ckpt, curve, .. } = observer;
    if let Err(AgentError::Checkpointed { step }) = trained {
        recording.abandon();
        println!("checkpointed {step}");
        eprintln!(
            "famjoco job {key}: checkpointed at env-step {step} of {} ({}); run it again to continue",
            spec.settings.steps,
            ckpt_path.display()
        );
        return Err(Error::Checkpointed { step });
    }
    let mut rec = JobRecord::blank(&j.family, spec);
    rec.train_seconds = ckpt.train_seconds();
    rec.checkpoints = ckpt.saved;
    rec.checkpoint_seconds = ckpt.seconds;
    rec.resumed_at = ckpt.resumed_at.clone();
    rec.train_curve = curve;
    rec.warnings_train = env.warnings_total();
    match trained {
        Ok(t) => {
            save_artifacts(j, &t, &mut rec)?;
            evaluate(j, &t, &mut recording, &mut rec)?;
        }
        Err(AgentError::Diverged(reason)) => {
            rec.status = JobStatus::Diverged;
            rec.reason = Some(reason);
        }
        Err(e) => return Err(e.into()),
    }
    if let Some(p) = recording.finish()? {
        rec.recording = Some(j.layout.relative(&p));
    }
    rec.wall_seconds = t0.elapsed().as_secs_f64() + ckpt.train_seconds_before;
    rec.finished_at = now();
    write_record(&spec.record, &rec)?;
    // The record exists: the checkpoint has done its work.
    match std::fs::remove_file(&ckpt_path) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(Error::io(&ckpt_path, e)),
        _ => Ok(()),
    }
}

/// The job's own part of a checkpoint: counts and times of the earlier segments, the
/// progress line schedule, the recording's unsent samples; returns the learning curve
/// so far.
fn restore_job_state(ck: &Checkpoint, c: &mut Checkpointing, progress: &mut Progress, rec: &Recording) -> Result<Vec<(u64, f64)>, Error> {
    let bad = |e: crate::agents::checkpoint::CheckpointError| Error::Usage(format!("checkpoint {}: {e}", c.path.display()));
    let secs = ck.f64s("job/seconds").map_err(bad)?;
    (c.train_seconds_before, c.seconds) = (secs[0], secs[1]);
    c.saved = ck.get("job/checkpoints").map_err(bad)?;
    c.resumed_at = ck.get("job/resumed_at").map_err(bad)?;
    c.resumed_at.push(ck.step);
    progress.next = ck.get("job/progress_next").map_err(bad)?;
    let curve = ck.f64s("job/curve").map_err(bad)?.chunks_exact(2).map(|p| (p[0] as u64, p[1])).collect();
    let heads: Vec<(String, String, Vec<i64>)> = ck.get("job/recording").map_err(bad)?;
    let values = ck.f64s("job/recording/values").map_err(bad)?;
    let mut at = 0;
    let mut series = Vec::new();
    for (k, tl, t) in heads {
        let n = t.len();
        let v =
            values.get(at..at + n).ok_or_else(|| Error::Usage(format!("checkpoint {}: recording samples cut short", c.path.display())))?;
        series.push((k, tl, t, v.to_vec()));
        at += n;
    }
    rec.restore_scalars(series);
    Ok(curve)
}

/// Save the policy (with its digest in the record) and the full network state.
fn save_artifacts(j: &Loaded, t: &Trained, rec: &mut JobRecord) -> Result<(), Error> {
    let key = j.spec.key();
    rec.train_steps = t.env_steps;
    rec.train_episodes = t.episodes;
    rec.updates = t.updates;
    rec.steps_per_second = t.env_steps as f64 / rec.train_seconds.max(1e-9);
    let policy_path = j.layout.job_policy(&key);
    let state_path = j.layout.job_state(&key);
    t.policy.save(&policy_path)?;
    crate::atomic::write_with(&state_path, |tmp| {
        tch::Tensor::write_safetensors(&t.state, tmp).map_err(|e| std::io::Error::other(e.to_string()))
    })
    .map_err(|e| Error::io(&state_path, e))?;
    rec.policy = Some(j.layout.relative(&policy_path));
    rec.policy_digest = Some(super::record::file_digest(&policy_path).map_err(|e| Error::io(&policy_path, e))?);
    rec.state = Some(j.layout.relative(&state_path));
    Ok(())
}

/// Evaluate the final policy from the evaluation seed and put the score (or why there
/// is none) into the record.
fn evaluate(j: &Loaded, t: &Trained, recording: &mut Recording, rec: &mut JobRecord) -> Result<(), Error> {
    let t1 = Instant::now();
    let mut eval_env = j.model.env(&j.family, eval_seed(j.spec.stream_seed()))?;
    let eps = evaluate_recorded(&mut eval_env, j.spec.settings.eval_episodes, &t.policy, recording, &j.model.model, j.spec.settings.steps);
    rec.eval_seconds = t1.elapsed().as_secs_f64();
    let ev = summarize(&j.family, &eps);
    rec.warnings_eval = ev.warnings;
    rec.eval_returns = eps.iter().map(|e| e.ret).collect();
    rec.metrics = ev.metrics.iter().cloned().collect();
    let steps = j.spec.settings.steps;
    recording.scalar("env_step", steps, "eval/return", ev.mean_return);
    recording.scalar("env_step", steps, "eval/score", ev.score);
    recording.scalar("env_step", steps, "eval/score_raw", ev.score_raw);
    let f = &j.family;
    recording.outcome(&format!(
        "**final evaluation** ({} episodes): score {:.4} (`{}` = {:.4}, {}), mean return {:.1}",
        eps.len(),
        ev.score,
        f.score.metric,
        ev.score_raw,
        f.score.direction.word(),
        ev.mean_return
    ));
    let resets = crate::evaluate::engine_resets(&eps);
    if resets > 0 {
        rec.status = JobStatus::Unstable;
        rec.reason = Some(format!(
            "MuJoCo reset the simulation {resets} time(s) in the evaluation (bad qpos/qvel/qacc): this context's physics is unstable, so no score is recorded"
        ));
    } else if ev.score_raw.is_finite() && ev.mean_return.is_finite() {
        rec.score_raw = Some(ev.score_raw);
        rec.score = Some(ev.score);
        rec.failure = Some(ev.failure);
        rec.mean_return = Some(ev.mean_return);
    } else {
        rec.status = JobStatus::Diverged;
        rec.reason = Some(format!("the evaluation gave score {} and return {}", ev.score_raw, ev.mean_return));
    }
    Ok(())
}
