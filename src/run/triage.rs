//! Before a run starts its jobs: which are finished (their records) and which to run
//! (their specs, saved), by the results directory's one record policy.

use super::plan::Plan;
use super::slurm;
use crate::results::{read, JobRecord, JobSpec, JobStatus, ResultsDir, Settings};
use crate::Error;

/// Split the plan's jobs into the finished (their records) and those to run (their
/// specs, saved). Any record file that cannot be used stops the run before anything
/// runs (see `famjoco_results::read`) — except a damaged record of a planned job with
/// `--retry-failed`, which redoes the job. A record with other settings than asked
/// stops the run too: it may be the only trace of a long job.
pub fn triage(plan: &Plan, dir: &ResultsDir, retry_failed: bool) -> Result<(Vec<JobRecord>, Vec<JobSpec>), Error> {
    let layout = dir.layout();
    let specs: Vec<JobSpec> = plan.jobs(dir).collect();
    let planned = |path: &str| specs.iter().any(|s| s.record.display().to_string() == path);
    let scan = read::scan(layout)?;
    if let Some(e) = scan.problems.into_iter().find(|e| !(retry_failed && e.is_damaged() && planned(e.path()))) {
        return Err(e.into());
    }
    let mut records = Vec::new();
    let mut todo = Vec::new();
    for spec in specs {
        let key = spec.key();
        if let Some(r) = scan.records.iter().find(|r| r.key() == key) {
            let recorded = as_today(&r.settings, spec.method.as_str());
            if recorded != spec.settings {
                return Err(Error::Usage(format!(
                    "{}: this job finished with other settings than this run asks for ({}): resume with the same flags, or choose another --out",
                    spec.record.display(),
                    settings_diff(&recorded, &spec.settings)
                )));
            }
            if !(retry_failed && r.status != JobStatus::Ok) {
                // A job that died between writing its record and removing its
                // checkpoint leaves one behind: the record wins.
                let ck = layout.job_checkpoint(&key);
                if ck.is_file() {
                    std::fs::remove_file(&ck).map_err(|e| Error::io(&ck, e))?;
                }
                records.push(r.clone());
                continue;
            }
        }
        dir.write_spec(&spec)?;
        todo.push(spec);
    }
    Ok((records, todo))
}

/// A local run must not redo jobs a Slurm array of this directory still holds (pending
/// tasks hold no lock yet): both would write the same record.
pub fn refuse_jobs_queued_on_slurm(dir: &ResultsDir, todo: &[JobSpec]) -> Result<(), Error> {
    let arrays = slurm::arrays(dir.layout())?;
    if arrays.is_empty() || !crate::on_path("squeue") {
        return Ok(());
    }
    let held = slurm::queued(&arrays)?;
    let clash: Vec<String> = todo.iter().map(|s| s.key()).filter(|k| held.contains_key(k)).collect();
    if clash.is_empty() {
        return Ok(());
    }
    let ids: Vec<&str> = arrays.iter().map(|a| a.id.as_str()).collect();
    let root = dir.layout().root().display();
    Err(Error::Usage(format!(
        "{root}: {} of these jobs are queued on Slurm ({}{}; arrays {}): wait for them (`famjoco status {root} --wait`), resume with --executor slurm, or scancel them first",
        clash.len(),
        clash.iter().take(5).cloned().collect::<Vec<_>>().join(", "),
        if clash.len() > 5 { ", …" } else { "" },
        ids.join(", "),
    )))
}

/// A record's settings with its hyper-parameters read through the method's typed
/// configuration, as today's famjoco writes them: a hyper-parameter added since the
/// record was written, with the old behaviour as its default, is filled in, so adding
/// one does not turn every earlier record into "other settings". Hyper-parameters
/// today's method cannot read (a removed one) are kept as recorded, and then differ.
fn as_today(s: &Settings, method: &str) -> Settings {
    match crate::agents::Hyper::from_json(method, &s.hyper, "the record") {
        Ok(h) => Settings { hyper: h.to_json(), ..s.clone() },
        Err(_) => s.clone(),
    }
}

/// What differs between a recorded job's settings and the asked ones, key by key:
/// `steps 1024 → 2048; hyper.lr 0.0003 → 0.001`.
fn settings_diff(old: &Settings, new: &Settings) -> String {
    let mut d = Vec::new();
    if old.steps != new.steps {
        d.push(format!("steps {} → {}", old.steps, new.steps));
    }
    if old.eval_episodes != new.eval_episodes {
        d.push(format!("eval episodes {} → {}", old.eval_episodes, new.eval_episodes));
    }
    if old.seed_scheme != new.seed_scheme {
        d.push(format!("seed scheme {} → {}", old.seed_scheme.name(), new.seed_scheme.name()));
    }
    let none = serde_json::Value::String("(absent)".into());
    match (old.hyper.as_object(), new.hyper.as_object()) {
        (Some(o), Some(n)) => {
            let keys: std::collections::BTreeSet<&String> = o.keys().chain(n.keys()).collect();
            for k in keys {
                let (a, b) = (o.get(k).unwrap_or(&none), n.get(k).unwrap_or(&none));
                if a != b {
                    d.push(format!("hyper.{k} {a} → {b}"));
                }
            }
        }
        _ if old.hyper != new.hyper => d.push(format!("hyper {} → {}", old.hyper, new.hyper)),
        _ => {}
    }
    format!("recorded → asked: {}", d.join("; "))
}
