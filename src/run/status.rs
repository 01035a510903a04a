//! `famjoco status OUT`: what a results directory holds — jobs done, failed, queued or
//! running on Slurm, not started or unfinished — read from its specs and records and,
//! for Slurm runs, from `squeue` (and `sacct` where accounting exists).

use super::record::{JobRecord, JobSpec};
use super::results_dir::{job_is_live, run_is_live};
use super::slurm::{self, ArrayRecord};
use super::Outcome;
use crate::aggregate::results::Layout;
use crate::aggregate::select::SelectionFile;
use crate::family::Family;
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
    /// Record files that do not parse.
    pub damaged: Vec<String>,
    pub arrays: Vec<ArrayRecord>,
    /// Slurm's state of every queued task of this directory, by job key.
    pub queued: BTreeMap<String, String>,
    /// Jobs without a record whose process is alive now (it holds the job's lock), local
    /// or on a Slurm node.
    pub live: BTreeSet<String>,
    /// Whether a `famjoco run` holds the directory now.
    pub run_live: bool,
}

impl Status {
    pub fn read(results: &Path) -> Result<Status, Error> {
        let layout = Layout::new(results);
        let family = super::replay::results_family(&layout)?;
        let mut specs = Vec::new();
        for e in std::fs::read_dir(layout.jobs_dir()).map_err(|e| Error::io(&layout.jobs_dir(), e))?.flatten() {
            let p = e.path().join("spec.json");
            if let Ok(text) = std::fs::read_to_string(&p) {
                let s: JobSpec = serde_json::from_str(&text).map_err(|x| Error::Usage(format!("{}: {x}", p.display())))?;
                specs.push(s);
            }
        }
        specs.sort_by_key(|s| (s.point, s.method, s.seed));
        let (mut records, mut damaged) = (Vec::new(), Vec::new());
        for p in layout.record_files().map_err(|e| Error::io(&layout.records_dir(), e))? {
            match std::fs::read_to_string(&p).ok().and_then(|t| serde_json::from_str::<JobRecord>(&t).ok()) {
                Some(r) => records.push(r),
                None => damaged.push(p.display().to_string()),
            }
        }
        records.sort_by_key(|r| (r.point, r.method, r.seed));
        let arrays = slurm::arrays(&layout)?;
        let queued = if arrays.is_empty() { BTreeMap::new() } else { slurm::queued(&arrays)? };
        let has_record = |k: &str| records.iter().any(|r: &JobRecord| r.key() == k);
        let live = specs.iter().map(|s| s.key()).filter(|k| !has_record(k) && job_is_live(&layout, k)).collect();
        let run_live = run_is_live(&layout);
        Ok(Status { layout, family, specs, records, damaged, arrays, queued, live, run_live })
    }

    fn has_record(&self, key: &str) -> bool {
        self.records.iter().any(|r| r.key() == key)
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
        let mut methods: Vec<crate::agents::Method> = self.specs.iter().map(|s| s.method).collect();
        methods.sort();
        methods.dedup();
        let sel = self.layout.selection_file();
        let weights = if sel.exists() {
            Some(SelectionFile::load(&sel, &self.family)?.chosen().into_iter().map(|c| (c.id, c.weight)).collect())
        } else {
            None
        };
        let failed = self
            .records
            .iter()
            .filter(|r| r.status.needs_attention())
            .map(|r| format!("{}: {}", r.key(), r.reason.clone().unwrap_or_default()))
            .collect();
        let unfinished = self
            .specs
            .iter()
            .map(|s| s.key())
            .filter(|k| !self.has_record(k) && !self.queued.contains_key(k) && !self.live.contains(k))
            .collect();
        Ok(Outcome { records: self.records.clone(), points, methods, weights, failed, unfinished, queued: Vec::new(), submitted: 0 })
    }
}

/// The counts, and per Slurm array its tasks' states.
pub fn print(out: &mut impl Write, st: &Status) -> std::io::Result<()> {
    let ok = st.records.iter().filter(|r| !r.status.needs_attention()).count();
    let failed = st.records.len() - ok;
    // Running: a live job process (it holds its job's lock), or a task Slurm says runs.
    let slurm_running = |k: &String| st.queued.get(k).is_some_and(|s| s.as_str() == "RUNNING" || s.as_str() == "COMPLETING");
    let running = st.specs.iter().map(|s| s.key()).filter(|k| !st.has_record(k) && (st.live.contains(k) || slurm_running(k))).count();
    let pending = st.queued.keys().filter(|k| !st.has_record(k) && !st.live.contains(*k) && !slurm_running(k)).count();
    // Every job is counted once. Neither running nor queued, without a record: with a
    // checkpoint its next start continues from it, else it was never started.
    let idle = |k: &String| !st.has_record(k) && !st.live.contains(k) && !st.queued.contains_key(k);
    let checkpointed = st.specs.iter().map(|s| s.key()).filter(|k| idle(k) && st.layout.job_checkpoint(k).is_file()).count();
    let not_started = st.specs.iter().map(|s| s.key()).filter(|k| idle(k) && !st.layout.job_checkpoint(k).is_file()).count();
    writeln!(
        out,
        "{}: family {} — {} jobs: {ok} done, {failed} failed or unstable, {running} running, {pending} pending on Slurm, {checkpointed} checkpointed (unfinished, resume from their checkpoint), {not_started} not started and not queued (a rerun of the same `famjoco run` starts them){}{}",
        st.layout.root().display(),
        st.family.name,
        st.specs.len(),
        if st.run_live { "; a `famjoco run` holds the directory now" } else { "" },
        if st.damaged.is_empty() { String::new() } else { format!("; {} damaged record(s): {}", st.damaged.len(), st.damaged.join(", ")) }
    )?;
    // Each running job's progress as its last checkpoint saved it.
    for k in st.specs.iter().map(|s| s.key()).filter(|k| st.live.contains(k)) {
        let at = std::fs::metadata(st.layout.job_checkpoint(&k)).and_then(|m| m.modified()).ok();
        let saved = at.map(|t| format!(", last checkpoint {} s ago", t.elapsed().map(|d| d.as_secs()).unwrap_or(0)));
        writeln!(out, "running: {k}{}", saved.unwrap_or_default())?;
    }
    for a in &st.arrays {
        let mut states: BTreeMap<&str, usize> = BTreeMap::new();
        for k in &a.keys {
            let s = match st.queued.get(k) {
                Some(s) => s.as_str(),
                None if st.has_record(k) => "finished",
                None => "gone without a record",
            };
            *states.entry(s).or_default() += 1;
        }
        let parts: Vec<String> = states.iter().map(|(s, n)| format!("{n} {s}")).collect();
        writeln!(out, "slurm array {} (slurm/array-{}.sbatch): {} tasks — {}", a.id, a.n, a.keys.len(), parts.join(", "))?;
    }
    if !st.arrays.is_empty() && crate::on_path("sacct") {
        let ids: Vec<&str> = st.arrays.iter().map(|a| a.id.as_str()).collect();
        match std::process::Command::new("sacct").args(["-n", "-X", "-P", "-o", "JobID,State", "-j", &ids.join(",")]).output() {
            Ok(o) if o.status.success() => {
                let mut states: BTreeMap<String, usize> = BTreeMap::new();
                for l in String::from_utf8_lossy(&o.stdout).lines() {
                    if let Some((_, s)) = l.split_once('|') {
                        *states.entry(s.split_whitespace().next().unwrap_or(s).to_string()).or_default() += 1;
                    }
                }
                let parts: Vec<String> = states.iter().map(|(s, n)| format!("{n} {s}")).collect();
                writeln!(out, "sacct: {}", parts.join(", "))?;
            }
            Ok(o) => writeln!(out, "sacct: {}", String::from_utf8_lossy(&o.stderr).trim())?,
            Err(_) => {}
        }
    }
    Ok(())
}
