//! [`Local`]: job processes on this machine, a few at a time.

use super::protocol::{Line, RUN_PID_ENV};
use super::{Ended, Executor, Progress};
use crate::error::CHECKPOINTED_EXIT;
use crate::results::{JobSpec, Layout, ResultsDir};
use crate::Error;
use std::collections::VecDeque;
use std::io::{BufRead, BufReader, Read};
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;

/// Job processes on this machine, `workers` at a time.
pub struct Local {
    pub workers: usize,
}

impl Executor for Local {
    fn describe(&self, jobs: usize) -> String {
        format!("on {} worker(s)", self.workers.min(jobs))
    }

    /// SIGINT and SIGTERM stop the run: no new job starts (those left are `NotStarted`),
    /// the running ones checkpoint and stop; a second signal quits at once.
    fn execute(&self, dir: &ResultsDir, jobs: Vec<JobSpec>, progress: &Progress<'_>) -> Result<Vec<(JobSpec, Ended)>, Error> {
        if jobs.is_empty() {
            return Ok(Vec::new());
        }
        let exe = std::env::current_exe().map_err(|e| Error::Io { path: "the famjoco executable".into(), source: e })?;
        let stop = super::stop_flag(&[signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM], true)?;
        let n = jobs.len();
        let queue = Mutex::new(VecDeque::from(jobs));
        let results = Mutex::new(Vec::new());
        let live: Mutex<Vec<u32>> = Mutex::new(Vec::new());
        let workers_done = AtomicBool::new(false);
        std::thread::scope(|s| {
            let workers: Vec<_> = (0..self.workers.min(n))
                .map(|_| {
                    s.spawn(|| loop {
                        if stop.load(Ordering::SeqCst) {
                            break; // no new job after a stop was asked for
                        }
                        let Some(spec) = queue.lock().unwrap().pop_front() else { break };
                        let ended = run_process(&exe, dir.layout(), &spec, progress, &live);
                        progress.ended(&spec, &ended);
                        results.lock().unwrap().push((spec, ended));
                    })
                })
                .collect();
            let watch = s.spawn(|| pass_on_stop(&stop, &workers_done, &live, progress));
            for w in workers {
                let _ = w.join();
            }
            workers_done.store(true, Ordering::SeqCst);
            // A stop the watch had no time to see (it came as the last worker ended) is
            // still said: the run is cut short either way.
            if !watch.join().unwrap_or(true) && stop.load(Ordering::SeqCst) {
                progress.say("famjoco run: stopping: no further job starts");
            }
        });
        let mut out = results.into_inner().unwrap();
        out.extend(queue.into_inner().unwrap().into_iter().map(|spec| (spec, Ended::NotStarted)));
        Ok(out)
    }
}

/// A stop asked of the run (SIGTERM, or Ctrl-C, which the jobs get too) is passed on to
/// the running jobs: each checkpoints and stops. It keeps watching until the workers are
/// done: a job a worker spawned just as the stop came (it had checked the flag before)
/// is told too, rather than left to train to its end.
/// Whether it said so.
fn pass_on_stop(stop: &AtomicBool, workers_done: &AtomicBool, live: &Mutex<Vec<u32>>, progress: &Progress<'_>) -> bool {
    let (mut said, mut told) = (false, Vec::<u32>::new());
    while !workers_done.load(Ordering::SeqCst) {
        if stop.load(Ordering::SeqCst) {
            if !std::mem::replace(&mut said, true) {
                progress.say("famjoco run: stopping: the running jobs save checkpoints (again to quit now)");
            }
            let new: Vec<u32> = live.lock().unwrap().iter().copied().filter(|p| !told.contains(p)).collect();
            for pid in new {
                if let Some(p) = rustix::process::Pid::from_raw(pid as i32) {
                    let _ = rustix::process::kill_process(p, rustix::process::Signal::TERM);
                }
                told.push(pid);
            }
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    said
}

/// One job process: progress from its stdout ([`Line`]s), its stderr kept in the job's
/// log, its record read back when it exits.
fn run_process(exe: &Path, layout: &Layout, spec: &JobSpec, progress: &Progress<'_>, live: &Mutex<Vec<u32>>) -> Ended {
    let key = spec.key();
    let _ = std::fs::remove_file(&spec.record); // only reached for unfinished or retried jobs
    let spawned = Command::new(exe)
        .arg("job")
        .arg(layout.job_spec(&key))
        .env(RUN_PID_ENV, std::process::id().to_string())
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn();
    let mut child = match spawned {
        Ok(c) => c,
        Err(e) => return Ended::Failed(format!("cannot start the job process: {e}")),
    };
    let _stdin = child.stdin.take(); // held open: closing it tells the job we are gone
    live.lock().unwrap().push(child.id());
    let mut err = child.stderr.take().expect("piped stderr");
    let stderr_reader = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = err.read_to_string(&mut s);
        s
    });
    let (mut reported, mut checkpointed) = (0u64, None);
    for line in BufReader::new(child.stdout.take().expect("piped stdout")).lines().map_while(Result::ok) {
        match Line::parse(&line) {
            Some(Line::Progress(v)) if v > reported => {
                progress.steps(v - reported);
                reported = v;
            }
            Some(Line::Checkpointed(v)) => checkpointed = Some(v),
            _ => {}
        }
    }
    let status = child.wait();
    live.lock().unwrap().retain(|&p| p != child.id());
    let stderr = stderr_reader.join().unwrap_or_default();
    let _ = crate::atomic::write(&layout.job_log(&key), stderr.as_bytes()); // best effort: the record says what happened
    progress.steps(spec.settings.steps.saturating_sub(reported));
    match status {
        Ok(st) if st.success() => match crate::results::read::read(layout, &key) {
            Ok(Some(r)) => Ended::Record(Box::new(r)),
            Ok(None) => Ended::Failed("the job exited without writing its record".into()),
            Err(e) => Ended::Failed(e.to_string()),
        },
        Ok(st) => match (st.code(), checkpointed) {
            (Some(code), Some(step)) if code == CHECKPOINTED_EXIT as i32 => Ended::Checkpointed { step },
            (Some(code), _) => {
                let last = stderr.lines().rev().find(|l| !l.trim().is_empty()).unwrap_or("no message").trim();
                Ended::Failed(format!("exit status {code}: {last}"))
            }
            (None, _) => Ended::Killed, // killed by a signal: unfinished, not failed
        },
        Err(e) => Ended::Failed(format!("cannot wait for the job process: {e}")),
    }
}
