//! The run's progress: a bar over all env-steps to do with the jobs finished so far,
//! one line per finished job (also when stderr is not a terminal, for nightly logs),
//! and a listener told about every job that ends (the run's recording).

use super::Ended;
use crate::results::JobSpec;
use indicatif::ProgressBar;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

/// Told about every job that ends (on the executor's threads), e.g. to update the
/// run's recording.
pub type Listener<'a> = Box<dyn Fn(&JobSpec, &Ended) + Send + Sync + 'a>;

/// The run's progress bar over all env-steps to do, with the jobs finished so far.
pub struct Progress<'a> {
    bar: ProgressBar,
    total: usize,
    finished: AtomicU64,
    started: Instant,
    listener: Option<Listener<'a>>,
}

impl<'a> Progress<'a> {
    /// `todo` jobs of `steps` env-steps each; `already` of `total` jobs were finished.
    pub fn new(todo: usize, steps: u64, total: usize, already: usize) -> Progress<'a> {
        let bar = ProgressBar::new(todo as u64 * steps);
        bar.set_style(
            indicatif::ProgressStyle::with_template("{msg} [{bar:30}] {human_pos}/{human_len} env-steps ({per_sec}, ETA {eta})")
                .expect("static template")
                .progress_chars("=> "),
        );
        bar.set_message(format!("jobs {already}/{total}"));
        Progress { bar, total, finished: AtomicU64::new(already as u64), started: Instant::now(), listener: None }
    }

    /// Call `f` for every job that ends.
    pub fn with_listener(mut self, f: Listener<'a>) -> Progress<'a> {
        self.listener = Some(f);
        self
    }

    pub fn steps(&self, n: u64) {
        self.bar.inc(n);
    }

    /// Print `line` above the bar.
    pub fn say(&self, line: &str) {
        self.bar.suspend(|| eprintln!("{line}"));
    }

    /// A job ended: count it, print one line above the bar, tell the listener.
    pub fn ended(&self, spec: &JobSpec, ended: &Ended) {
        let key = spec.key();
        if let Some(f) = &self.listener {
            f(spec, ended);
        }
        let k = self.finished.fetch_add(1, Ordering::SeqCst) + 1;
        self.bar.set_message(format!("jobs {k}/{}", self.total));
        let line = match ended {
            Ended::Record(r) => r.describe(),
            Ended::Failed(why) => format!("failed: {why}"),
            Ended::Killed => "killed before it finished (no record; a rerun resumes it from its last checkpoint)".into(),
            Ended::Checkpointed { step } => format!("checkpointed at env-step {step} and stopped (a rerun continues it)"),
            Ended::NotStarted => "not started: the run was asked to stop (a rerun starts it)".into(),
            Ended::Queued { why, .. } => why.clone(),
        };
        let t = self.started.elapsed().as_secs_f64();
        self.say(&format!("[{k}/{}] {key}: {line} ({t:.0} s into the run)", self.total));
    }

    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}
