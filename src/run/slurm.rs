//! `--executor slurm`: the run's pending jobs as one Slurm job array.
//!
//! The run plans and saves every job's spec exactly as for the local executor; this
//! executor writes `OUT/slurm/array-<n>.jobs` (one spec path per line: array task i runs
//! line i + 1) and `OUT/slurm/array-<n>.sbatch` (readable, resubmittable by hand), and
//! submits the script with `sbatch --parsable` as `--array=0-(N-1)%K`. Each array task
//! runs `famjoco job SPEC` and writes its record exactly as a local worker's job does
//! (a job that fails records its failure itself: no run is waiting for it). The run
//! then returns: `famjoco status OUT [--wait]` follows the array.
//!
//! No duplicates: every submitted array is listed in `OUT/slurm/arrays.jsonl`
//! (Slurm's id, the keys of its tasks); a job is submitted again only when it has no
//! record and none of its tasks is pending or running in `squeue`.
//!
//! The results directory must be on a filesystem the cluster's nodes share.

use super::{Ended, Executor, Progress};
use crate::error::SlurmError;
use crate::results::{JobSpec, Layout, ResultsDir};
use crate::{on_path, Error};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

/// Seconds before a task's time limit at which Slurm signals it, unless asked otherwise.
pub const DEFAULT_SIGNAL_LEAD: u64 = 120;

/// What `--slurm-*` asked for.
#[derive(Debug, Clone)]
pub struct SlurmOptions {
    pub partition: Option<String>,
    /// `--time` of each array task, HH:MM:SS (or any form sbatch accepts).
    pub time: Option<String>,
    pub cpus_per_task: usize,
    pub mem: Option<String>,
    /// At most this many array tasks at once (`%K`).
    pub max_running: Option<usize>,
    /// More `#SBATCH` arguments, verbatim.
    pub extra: Vec<String>,
    /// Seconds before a task's time limit at which Slurm signals it (`--signal`): the
    /// job saves a checkpoint, the task requeues itself and resumes from it.
    pub signal_lead: u64,
}

impl Default for SlurmOptions {
    /// One CPU per task, no partition, time or memory asked, no cap on running tasks,
    /// the time-limit signal [`DEFAULT_SIGNAL_LEAD`] seconds ahead.
    fn default() -> SlurmOptions {
        SlurmOptions {
            partition: None,
            time: None,
            cpus_per_task: 1,
            mem: None,
            max_running: None,
            extra: Vec::new(),
            signal_lead: DEFAULT_SIGNAL_LEAD,
        }
    }
}

/// A task's state as `squeue` reports it (`%T`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SlurmState {
    Pending,
    Running,
    Completing,
    Requeued,
    Suspended,
    /// Any other state, in Slurm's word.
    Other(String),
}

impl SlurmState {
    pub fn parse(word: &str) -> SlurmState {
        match word {
            "PENDING" => SlurmState::Pending,
            "RUNNING" => SlurmState::Running,
            "COMPLETING" => SlurmState::Completing,
            "REQUEUED" | "REQUEUE_HOLD" | "REQUEUE_FED" => SlurmState::Requeued,
            "SUSPENDED" => SlurmState::Suspended,
            w => SlurmState::Other(w.to_string()),
        }
    }
    /// Whether the task's job process runs now (or is finishing).
    pub fn is_running(&self) -> bool {
        matches!(self, SlurmState::Running | SlurmState::Completing)
    }
}

impl std::fmt::Display for SlurmState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            SlurmState::Pending => "PENDING",
            SlurmState::Running => "RUNNING",
            SlurmState::Completing => "COMPLETING",
            SlurmState::Requeued => "REQUEUED",
            SlurmState::Suspended => "SUSPENDED",
            SlurmState::Other(w) => w,
        })
    }
}

/// One submitted array, as `arrays.jsonl` lists it.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ArrayRecord {
    /// Slurm's job id of the array.
    pub id: String,
    /// Its number under `OUT/slurm/` (`array-<n>.sbatch`).
    pub n: usize,
    /// The job key of each task, by task index.
    pub keys: Vec<String>,
    pub submitted_at: u64,
}

/// The arrays famjoco submitted for a results directory.
pub fn arrays(layout: &Layout) -> Result<Vec<ArrayRecord>, Error> {
    let path = layout.slurm_dir().join("arrays.jsonl");
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(Error::io(&path, e)),
    };
    text.lines()
        .filter(|l| !l.trim().is_empty())
        .enumerate()
        .map(|(i, l)| {
            serde_json::from_str(l)
                .map_err(|e| SlurmError::Arrays { path: path.display().to_string(), line: i + 1, msg: e.to_string() }.into())
        })
        .collect()
}

/// The state of every task of `arrays` that Slurm still holds (pending, running,
/// requeued, …), by job key. Finished tasks have left the queue: their records say how
/// they ended.
pub fn queued(arrays: &[ArrayRecord]) -> Result<BTreeMap<String, SlurmState>, Error> {
    let mut out = BTreeMap::new();
    if arrays.is_empty() {
        return Ok(out);
    }
    let o = Command::new("squeue")
        .args(["-h", "-r", "-o", "%i %T"])
        .output()
        .map_err(|e| SlurmError::Tool { tool: "squeue", msg: format!("cannot run it (is Slurm's client installed?): {e}") })?;
    if !o.status.success() {
        return Err(SlurmError::Tool { tool: "squeue", msg: format!("failed: {}", String::from_utf8_lossy(&o.stderr).trim()) }.into());
    }
    for line in String::from_utf8_lossy(&o.stdout).lines() {
        let mut it = line.split_whitespace();
        let (Some(id), Some(state)) = (it.next(), it.next()) else { continue };
        let Some((array, task)) = id.split_once('_') else { continue };
        let Ok(task) = task.parse::<usize>() else { continue };
        if let Some(a) = arrays.iter().find(|a| a.id == array) {
            if let Some(k) = a.keys.get(task) {
                out.insert(k.clone(), SlurmState::parse(state));
            }
        }
    }
    Ok(out)
}

/// Jobs on a Slurm cluster.
pub struct Slurm {
    pub options: SlurmOptions,
    /// The family's name, for the array's job name.
    pub family: String,
}

impl Slurm {
    /// Refuse before anything is written: no `sbatch`, or a partition Slurm does not have.
    pub fn check(&self) -> Result<(), Error> {
        for tool in ["sbatch", "squeue", "sinfo"] {
            if !on_path(tool) {
                return Err(SlurmError::NoTool(tool).into());
            }
        }
        if let Some(p) = &self.options.partition {
            let o = Command::new("sinfo")
                .args(["-h", "-o", "%R"])
                .output()
                .map_err(|e| SlurmError::Tool { tool: "sinfo", msg: format!("cannot run it: {e}") })?;
            let known: Vec<String> = String::from_utf8_lossy(&o.stdout).lines().map(|l| l.trim().to_string()).collect();
            if !known.iter().any(|k| k == p) {
                return Err(SlurmError::NoPartition { asked: p.clone(), known: known.join(", ") }.into());
            }
        }
        Ok(())
    }

    /// The batch script of array `n` over `count` tasks.
    fn script(&self, layout: &Layout, n: usize, count: usize, exe: &Path) -> String {
        let dir = layout.slurm_dir();
        let o = &self.options;
        let mut s = String::from("#!/bin/bash\n");
        s += &format!(
            "# famjoco run — {} jobs of family `{}` in {} as one Slurm array ({}).\n",
            count,
            self.family,
            layout.root().display(),
            crate::version_string()
        );
        s += "# Task i runs the job on line i + 1 of the .jobs file next to this script and\n";
        s += "# writes its record into the results directory; resubmit by hand with `sbatch` this file.\n";
        s += &format!("#SBATCH --job-name=famjoco-{}\n", self.family);
        let limit = o.max_running.map(|k| format!("%{k}")).unwrap_or_default();
        s += &format!("#SBATCH --array=0-{}{limit}\n", count - 1);
        s += &format!("#SBATCH --output={}/array-{n}-%a.out\n", dir.display());
        s += &format!("#SBATCH --cpus-per-task={}\n", o.cpus_per_task.max(1));
        if let Some(t) = &o.time {
            s += &format!("#SBATCH --time={t}\n");
        }
        if let Some(p) = &o.partition {
            s += &format!("#SBATCH --partition={p}\n");
        }
        if let Some(m) = &o.mem {
            s += &format!("#SBATCH --mem={m}\n");
        }
        // A task killed by a node failure or preemption is requeued and resumes from its
        // last periodic checkpoint; the output of every attempt is kept.
        s += "#SBATCH --requeue\n#SBATCH --open-mode=append\n";
        // Before the time limit, USR1 to this script: the job checkpoints, the task requeues.
        s += &format!("#SBATCH --signal=B:USR1@{}\n", o.signal_lead);
        for a in &o.extra {
            s += &format!("#SBATCH {a}\n");
        }
        s += "set -uo pipefail\n";
        s += &format!("spec=$(sed -n \"$((SLURM_ARRAY_TASK_ID + 1))p\" '{}/array-{n}.jobs')\n", dir.display());
        s += &format!("'{}' job \"$spec\" &\n", exe.display());
        s += "job=$!\n";
        s += "# Pass a stop on to the job (it saves a checkpoint and exits with status 75). Only\n";
        s += "# the time-limit signal (USR1) requeues the task: a TERM (scancel) leaves it stopped.\n";
        s += "requeue=0\n";
        s += "trap 'requeue=1; kill -USR1 $job 2>/dev/null' USR1\n";
        s += "trap 'kill -TERM $job 2>/dev/null' TERM\n";
        s += "while true; do wait $job; rc=$?; kill -0 $job 2>/dev/null || break; done\n";
        s += "if [ $rc -eq 75 ] && [ $requeue -eq 1 ]; then\n";
        s += "  echo \"famjoco: checkpointed; requeueing ${SLURM_ARRAY_JOB_ID}_${SLURM_ARRAY_TASK_ID}\"\n";
        s += "  scontrol requeue \"${SLURM_ARRAY_JOB_ID}_${SLURM_ARRAY_TASK_ID}\"\n";
        s += "fi\n";
        s += "exit $rc\n";
        s
    }
}

impl Executor for Slurm {
    fn describe(&self, jobs: usize) -> String {
        format!("as a Slurm array of up to {jobs} task(s)")
    }

    fn tolerates_live_jobs(&self) -> bool {
        true
    }

    fn execute(&self, dir: &ResultsDir, jobs: Vec<JobSpec>, _progress: &Progress<'_>) -> Result<Vec<(JobSpec, Ended)>, Error> {
        let layout = dir.layout();
        let known = arrays(layout)?;
        let held = queued(&known)?;
        let (todo, waiting): (Vec<JobSpec>, Vec<JobSpec>) = jobs.into_iter().partition(|s| !held.contains_key(&s.key()));
        let mut out: Vec<(JobSpec, Ended)> = waiting
            .into_iter()
            .map(|s| {
                let state = held[&s.key()].clone();
                (s, Ended::Queued { now: false, why: format!("already queued ({state})") })
            })
            .collect();
        if todo.is_empty() {
            return Ok(out);
        }
        let exe = std::env::current_exe().map_err(|e| Error::Io { path: "the famjoco executable".into(), source: e })?;
        let sd = layout.slurm_dir();
        std::fs::create_dir_all(&sd).map_err(|e| Error::io(&sd, e))?;
        let n = known.iter().map(|a| a.n).max().unwrap_or(0) + 1;
        let list = sd.join(format!("array-{n}.jobs"));
        let script = sd.join(format!("array-{n}.sbatch"));
        let lines: String = todo.iter().map(|s| format!("{}\n", layout.job_spec(&s.key()).display())).collect();
        crate::atomic::write(&list, lines.as_bytes()).map_err(|e| Error::io(&list, e))?;
        crate::atomic::write(&script, self.script(layout, n, todo.len(), &exe).as_bytes()).map_err(|e| Error::io(&script, e))?;
        let undo = || {
            let _ = std::fs::remove_file(&list);
            let _ = std::fs::remove_file(&script);
        };
        let o = match Command::new("sbatch").arg("--parsable").arg(&script).output() {
            Ok(o) => o,
            Err(e) => {
                undo();
                return Err(SlurmError::Tool { tool: "sbatch", msg: format!("cannot run it: {e}") }.into());
            }
        };
        if !o.status.success() {
            undo();
            let why = String::from_utf8_lossy(&o.stderr).trim().to_string();
            return Err(SlurmError::Rejected { script: script.display().to_string(), why }.into());
        }
        // `--parsable` prints `id` or `id;cluster`.
        let id = String::from_utf8_lossy(&o.stdout).trim().split(';').next().unwrap_or("").to_string();
        let rec =
            ArrayRecord { id: id.clone(), n, keys: todo.iter().map(|s| s.key()).collect(), submitted_at: crate::results::record::now() };
        let path = sd.join("arrays.jsonl");
        let mut text = std::fs::read_to_string(&path).unwrap_or_default();
        text += &format!("{}\n", serde_json::to_string(&rec).expect("serializes"));
        crate::atomic::write(&path, text.as_bytes()).map_err(|e| Error::io(&path, e))?;
        let why = format!("submitted as task of Slurm array {id} ({})", script.display());
        out.extend(todo.into_iter().map(|s| (s, Ended::Queued { now: true, why: why.clone() })));
        Ok(out)
    }
}
