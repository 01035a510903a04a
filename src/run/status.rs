//! `famjoco status OUT`: what a results directory holds — jobs done, failed, queued or
//! running on Slurm, checkpointed, not started, damaged — read from its specs and
//! records (by the one reader, `famjoco_results::read`) and, for Slurm runs, from
//! `squeue` (and `sacct` where accounting exists).

use super::slurm::{self, ArrayRecord, SlurmState};
use super::Outcome;
use crate::aggregate::select::SelectionFile;
use crate::family::Family;
use crate::results::lock::{job_is_live, run_is_live};
use crate::results::{read, JobRecord, JobSpec, Layout, RecordError};
use crate::Error;
use std::collections::{BTreeMap, BTreeSet};
use std::io::Write;
use std::path::Path;

pub struct Status {
    pub layout: Layout,
    pub family: Family,
    /// Every planned job's spec (saved by a run before the job starts).
    pub specs: Vec<JobSpec>,
    pub records: Vec<JobRecord>,
    /// Record files that cannot be used (damaged, misplaced, foreign): listed, and
    /// their jobs counted neither done nor to start.
    pub damaged: Vec<RecordError>,
    pub arrays: Vec<ArrayRecord>,
    /// Slurm's state of every queued task of this directory, by job key.
    pub queued: BTreeMap<String, SlurmState>,
    /// Jobs without a record whose process is alive now (it holds the job's lock), local
    /// or on a Slurm node.
    pub live: BTreeSet<String>,
    /// Whether a `famjoco run` holds the directory now.
    pub run_live: bool,
}

impl Status {
    pub fn read(results: &Path) -> Result<Status, Error> {
        let layout = Layout::new(results);
        let family = crate::results::dir::recorded_family(&layout)?;
        let specs = read::specs(&layout)?;
        let scan = read::scan(&layout)?;
        let arrays = slurm::arrays(&layout)?;
        let queued = if arrays.is_empty() { BTreeMap::new() } else { slurm::queued(&arrays)? };
        let has_record = |k: &str| scan.records.iter().any(|r| r.key() == k);
        let live = specs.iter().map(|s| s.key()).filter(|k| !has_record(k) && job_is_live(&layout, k)).collect();
        let run_live = run_is_live(&layout);
        Ok(Status { layout, family, specs, records: scan.records, damaged: scan.problems, arrays, queued, live, run_live })
    }

    fn has_record(&self, key: &str) -> bool {
        self.records.iter().any(|r| r.key() == key)
    }

    /// Whether job `key`'s record file is damaged (its own file, not a stray copy).
    fn is_damaged(&self, key: &str) -> bool {
        let own = self.layout.record(key).display().to_string();
        self.damaged.iter().any(|e| e.is_damaged() && e.path() == own)
    }

    /// Whether some job is still queued or running: `status --wait` waits for none.
    pub fn busy(&self) -> bool {
        !self.queued.is_empty() || !self.live.is_empty()
    }

    /// The run's outcome as a local run reports it: the records, the planned points and
    /// methods, the selection's weights, and what failed or has no record.
    pub fn outcome(&self) -> Result<Outcome, Error> {
        let mut points: Vec<usize> = self.specs.iter().map(|s| s.point).collect();
        points.sort();
        points.dedup();
        let mut methods: Vec<crate::results::Method> = self.specs.iter().map(|s| s.method.clone()).collect();
        methods.sort_by_key(|m| (crate::methods::rank(m), m.clone()));
        methods.dedup();
        let sel = self.layout.selection_file();
        let weights = if sel.exists() {
            Some(SelectionFile::load(&sel, &self.family)?.chosen().into_iter().map(|c| (c.id, c.weight)).collect())
        } else {
            None
        };
        let mut o = Outcome { records: self.records.clone(), points, methods, weights, ..Outcome::default() };
        for r in self.records.iter().filter(|r| r.status.needs_attention()) {
            o.failed.push(super::Failed { key: r.key(), reason: r.reason.clone().unwrap_or_default(), earlier: false });
        }
        for k in self.specs.iter().map(|s| s.key()).filter(|k| self.idle(k)) {
            o.unfinished.push(super::Unfinished { key: k, at: None });
        }
        Ok(o)
    }

    /// Neither done, running, queued nor damaged: with a checkpoint its next start
    /// continues from it, else it was never started.
    fn idle(&self, k: &str) -> bool {
        !self.has_record(k) && !self.live.contains(k) && !self.queued.contains_key(k) && !self.is_damaged(k)
    }
}

/// The counts, and per Slurm array its tasks' states.
pub fn print(out: &mut impl Write, st: &Status) -> std::io::Result<()> {
    let ok = st.records.iter().filter(|r| !r.status.needs_attention()).count();
    let failed = st.records.len() - ok;
    // Running: a live job process (it holds its job's lock), or a task Slurm says runs.
    let slurm_running = |k: &String| st.queued.get(k).is_some_and(SlurmState::is_running);
    let keys: Vec<String> = st.specs.iter().map(|s| s.key()).collect();
    let running = keys.iter().filter(|k| !st.has_record(k) && (st.live.contains(*k) || slurm_running(k))).count();
    let pending = st.queued.keys().filter(|k| !st.has_record(k) && !st.live.contains(*k) && !slurm_running(k)).count();
    let checkpointed = keys.iter().filter(|k| st.idle(k) && st.layout.job_resumable(k)).count();
    let not_started = keys.iter().filter(|k| st.idle(k) && !st.layout.job_resumable(k)).count();
    let damaged = if st.damaged.is_empty() {
        String::new()
    } else {
        let list: Vec<String> = st.damaged.iter().map(|e| e.to_string()).collect();
        format!(
            "; {} damaged record file(s), counted neither done nor to start (a run stops on them):\n  {}",
            st.damaged.len(),
            list.join("\n  ")
        )
    };
    writeln!(
        out,
        "{}: family {} — {} jobs: {ok} done, {failed} failed or unstable, {running} running, {pending} pending on Slurm, {checkpointed} checkpointed (unfinished, resume from their checkpoint), {not_started} not started and not queued (a rerun of the same `famjoco run` starts them){}{damaged}",
        st.layout.root().display(),
        st.family.name,
        st.specs.len(),
        if st.run_live { "; a `famjoco run` holds the directory now" } else { "" },
    )?;
    if let Some(w) = crate::results::provenance::mixed_warning(&crate::results::provenance::groups(&st.records)) {
        writeln!(out, "warning: {w}")?;
    }
    stale_note(out, &st.layout)?;
    // Each running job's progress as its last checkpoint saved it.
    for k in keys.iter().filter(|k| st.live.contains(*k)) {
        let at = std::fs::metadata(st.layout.job_checkpoint(k)).and_then(|m| m.modified()).ok();
        let saved = at.map(|t| format!(", last checkpoint {} s ago", t.elapsed().map(|d| d.as_secs()).unwrap_or(0)));
        writeln!(out, "running: {k}{}", saved.unwrap_or_default())?;
    }
    for a in &st.arrays {
        print_array(out, st, a)?;
    }
    if !st.arrays.is_empty() && crate::on_path("sacct") {
        print_sacct(out, &st.arrays)?;
    }
    Ok(())
}

/// The checkpoints jobs set aside (saved with other settings): each is someone's
/// unfinished training, kept until the user deletes it.
pub fn stale_note(out: &mut impl Write, layout: &Layout) -> std::io::Result<()> {
    let stale = layout.stale_checkpoints();
    if !stale.is_empty() {
        let list: Vec<String> = stale.iter().map(|p| p.display().to_string()).collect();
        writeln!(
            out,
            "note: {} checkpoint(s) saved with other settings were set aside (their jobs restarted from env-step 0); delete them when they are not needed:\n  {}",
            stale.len(),
            list.join("\n  ")
        )?;
    }
    Ok(())
}

fn print_array(out: &mut impl Write, st: &Status, a: &ArrayRecord) -> std::io::Result<()> {
    let mut states: BTreeMap<String, usize> = BTreeMap::new();
    for k in &a.keys {
        let s = match st.queued.get(k) {
            Some(s) => s.to_string(),
            None if st.has_record(k) => "finished".into(),
            None => "gone without a record".into(),
        };
        *states.entry(s).or_default() += 1;
    }
    let parts: Vec<String> = states.iter().map(|(s, n)| format!("{n} {s}")).collect();
    writeln!(out, "slurm array {} (slurm/array-{}.sbatch): {} tasks — {}", a.id, a.n, a.keys.len(), parts.join(", "))
}

fn print_sacct(out: &mut impl Write, arrays: &[ArrayRecord]) -> std::io::Result<()> {
    let ids: Vec<&str> = arrays.iter().map(|a| a.id.as_str()).collect();
    match std::process::Command::new("sacct").args(["-n", "-X", "-P", "-o", "JobID,State", "-j", &ids.join(",")]).output() {
        Ok(o) if o.status.success() => {
            let mut states: BTreeMap<String, usize> = BTreeMap::new();
            for l in String::from_utf8_lossy(&o.stdout).lines() {
                if let Some((_, s)) = l.split_once('|') {
                    *states.entry(s.split_whitespace().next().unwrap_or(s).to_string()).or_default() += 1;
                }
            }
            let parts: Vec<String> = states.iter().map(|(s, n)| format!("{n} {s}")).collect();
            writeln!(out, "sacct: {}", parts.join(", "))
        }
        Ok(o) => writeln!(out, "sacct: {}", String::from_utf8_lossy(&o.stderr).trim()),
        Err(_) => Ok(()),
    }
}
