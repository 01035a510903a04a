//! What a job observes of its training: progress for the run (the pipe's
//! [`Line::Progress`]), the learning curve for the record, the recording's scalars
//! (episode returns, the algorithm's statistics at its own rate, steps/s every 1 000
//! steps), and when to save a checkpoint — with the job's own part of every checkpoint.

use super::super::protocol::Line;
use crate::agents::checkpoint::{Boundary, Checkpoint, CheckpointError};
use crate::agents::{AgentError, Observer};
use crate::recording::Recording;
use crate::results::{CheckpointEvery, JobSpec};
use crate::Error;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// When the next `progress` line is due: about every 1 % of the job, at least every
/// 2 000 steps.
pub struct ProgressLines {
    every: u64,
    next: u64,
}

impl ProgressLines {
    pub fn new(steps: u64) -> ProgressLines {
        ProgressLines { every: (steps / 100).clamp(1, 2000), next: 0 }
    }
}

/// When and where a job saves its checkpoints, and what they cost.
pub struct Checkpointing {
    pub path: PathBuf,
    every: CheckpointEvery,
    /// The next checkpoint is due at this env-step (`Steps`) …
    next_step: u64,
    /// … or at this instant (`Seconds`).
    next_at: Instant,
    /// Set by SIGTERM / SIGUSR1 / SIGINT: checkpoint at the next boundary, then stop.
    stop: Arc<AtomicBool>,
    /// Carried over from the job's earlier segments, plus this one's.
    pub saved: u64,
    pub seconds: f64,
    pub train_seconds_before: f64,
    pub resumed_at: Vec<u64>,
    started: Instant,
    fingerprint: String,
}

impl Checkpointing {
    pub fn new(path: PathBuf, spec: &JobSpec, stop: Arc<AtomicBool>) -> Checkpointing {
        Checkpointing {
            path,
            every: spec.checkpoint_every,
            next_step: 0,
            next_at: Instant::now(),
            stop,
            saved: 0,
            seconds: 0.0,
            train_seconds_before: 0.0,
            resumed_at: vec![],
            started: Instant::now(),
            fingerprint: fingerprint(spec),
        }
    }

    pub fn schedule(&mut self, step: u64) {
        match self.every {
            CheckpointEvery::Steps(n) => self.next_step = step.saturating_add(n),
            CheckpointEvery::Seconds(s) => self.next_at = Instant::now() + Duration::from_secs(s),
            CheckpointEvery::Off => {}
        }
    }

    /// Training time of the whole job so far (every segment).
    pub fn train_seconds(&self) -> f64 {
        self.train_seconds_before + self.started.elapsed().as_secs_f64()
    }
}

/// What identifies the job a checkpoint belongs to: its key and every setting that
/// determines its result.
fn fingerprint(spec: &JobSpec) -> String {
    let settings = serde_json::to_string(&spec.settings).expect("settings serialize");
    format!("{} {}", spec.key(), crate::results::record::fnv_hex(settings.as_bytes()))
}

/// The job's checkpoint, if there is one of this job. A checkpoint of other settings
/// (the directory was reused with `--retry-failed` after a change) is set aside under
/// `checkpoint.ckpt.stale`; a damaged one is an error naming the file.
pub fn load_checkpoint(path: &Path, stale: &Path, spec: &JobSpec) -> Result<Option<Checkpoint>, Error> {
    if !path.exists() {
        return Ok(None);
    }
    let ck = Checkpoint::read(path).map_err(|e| Error::Checkpoint {
        path: path.display().to_string(),
        msg: format!("{e}; delete it to restart this job from env-step 0"),
    })?;
    let fp: String = ck.get("job/fingerprint").unwrap_or_default();
    if fp != fingerprint(spec) {
        eprintln!("famjoco job: {} was saved by a job with other settings ({fp}); set aside as {}", path.display(), stale.display());
        std::fs::rename(path, stale).map_err(|e| Error::io(path, e))?;
        return Ok(None);
    }
    Ok(Some(ck))
}

pub struct JobObserver<'a> {
    pub progress: ProgressLines,
    /// (env-steps done, return) of every training episode so far.
    pub curve: Vec<(u64, f64)>,
    /// Whether a run reads the `progress` lines (not under a batch system).
    pub reports: bool,
    pub rec: &'a Recording,
    pub clock: (Instant, u64),
    pub ckpt: Checkpointing,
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
        self.put_job_state(&mut ck);
        let c = &mut self.ckpt;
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
            Line::Progress(done).send_stdout();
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

impl JobObserver<'_> {
    /// The job's own part of a checkpoint: its identity, counts and times of the earlier
    /// segments, the progress schedule, the learning curve, the recording's unsent samples.
    fn put_job_state(&self, ck: &mut Checkpoint) {
        let c = &self.ckpt;
        ck.put("job/fingerprint", &c.fingerprint);
        ck.put("job/checkpoints", &(c.saved + 1));
        ck.put("job/resumed_at", &c.resumed_at);
        ck.put("job/progress_next", &self.progress.next);
        // Steps as f64 are exact far beyond any budget (2^53).
        ck.put_f64s("job/curve", &self.curve.iter().flat_map(|&(t, r)| [t as f64, r]).collect::<Vec<_>>());
        let series = self.rec.unsent_scalars();
        ck.put("job/recording", &series.iter().map(|(k, tl, t, _)| (k, tl, t)).collect::<Vec<_>>());
        ck.put_f64s("job/recording/values", &series.iter().flat_map(|s| s.3.iter().copied()).collect::<Vec<_>>());
    }

    /// Put back [`JobObserver::put_job_state`]'s parts of a resumed job's checkpoint.
    pub fn restore_job_state(&mut self, ck: &Checkpoint) -> Result<(), Error> {
        let path = self.ckpt.path.clone();
        let bad = |e: CheckpointError| Error::Checkpoint { path: path.display().to_string(), msg: e.to_string() };
        let c = &mut self.ckpt;
        let secs = ck.f64s("job/seconds").map_err(bad)?;
        (c.train_seconds_before, c.seconds) = (secs[0], secs[1]);
        c.saved = ck.get("job/checkpoints").map_err(bad)?;
        c.resumed_at = ck.get("job/resumed_at").map_err(bad)?;
        c.resumed_at.push(ck.step);
        self.progress.next = ck.get("job/progress_next").map_err(bad)?;
        self.curve = ck.f64s("job/curve").map_err(bad)?.chunks_exact(2).map(|p| (p[0] as u64, p[1])).collect();
        let heads: Vec<(String, String, Vec<i64>)> = ck.get("job/recording").map_err(bad)?;
        let values = ck.f64s("job/recording/values").map_err(bad)?;
        let mut at = 0;
        let mut series = Vec::new();
        for (k, tl, t) in heads {
            let n = t.len();
            let v = values
                .get(at..at + n)
                .ok_or_else(|| Error::Checkpoint { path: path.display().to_string(), msg: "recording samples cut short".into() })?;
            series.push((k, tl, t, v.to_vec()));
            at += n;
        }
        self.rec.restore_scalars(series);
        Ok(())
    }
}
