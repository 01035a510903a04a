//! Looking at results again without retraining: `famjoco replay` re-runs a job's saved
//! policy on its point MDP into a recording; `famjoco family-view` draws the per-point
//! scores over two context features, one layer per method.

use super::job::{eval_seed, evaluate_recorded};
use super::record::{job_key, JobRecord, JobStatus};
use crate::agents::policy::Policy;
use crate::agents::Method;
use crate::aggregate::results::Layout;
use crate::evaluate::summarize;
use crate::family::Family;
use crate::point_model::{compile_base, compile_point};
use crate::recording::{Mode, Recording};
use crate::Error;
use std::collections::BTreeMap;
use std::path::Path;

pub(crate) fn results_family(l: &Layout) -> Result<Family, Error> {
    let f = l.family_file();
    if !f.exists() {
        return Err(Error::Usage(format!("{}: not a famjoco run results directory (no family.toml)", l.root().display())));
    }
    Ok(Family::from_file(&f)?)
}

/// What a replay did.
pub struct Replayed {
    pub key: String,
    pub returns: Vec<f64>,
    pub score: f64,
    pub recorded_score: Option<f64>,
}

/// Re-run job (`point`, `method`, `seed`)'s saved policy for `episodes` evaluation
/// episodes (default: the job's own number, so the recorded last episode is the one the
/// job recorded) and record the last one, with its return and score.
pub fn replay(results: &Path, point: &str, method: Method, seed: u64, episodes: Option<usize>, out: &Path) -> Result<Replayed, Error> {
    let l = Layout::new(results);
    let family = results_family(&l)?;
    let p = family.point(point)?.clone();
    let key = job_key(p.id, method.name(), seed);
    let (r, policy) = load_job(&l, &key, (p.id, method, seed))?;
    let base = compile_base(&family)?;
    let pm = compile_point(&family, &base, &p)?;
    let mut env = pm.env(&family, eval_seed(r.settings.seed_scheme.stream(seed, p.id)))?;
    if policy.obs_dim() != env.obs_dim() || policy.act_dim() != env.act_dim() {
        return Err(Error::Usage(format!(
            "{}: the policy takes {} observations and gives {} actions, the task has {} and {}",
            l.job_policy(&key).display(),
            policy.obs_dim(),
            policy.act_dim(),
            env.obs_dim(),
            env.act_dim()
        )));
    }
    let mut rec = Recording::open(Mode::Save, out, &format!("{} {key} replay", family.name))?;
    rec.context(&family, &p, Some(method.name()), Some(seed));
    rec.episode_layout();
    let eps = evaluate_recorded(&mut env, episodes.unwrap_or(r.settings.eval_episodes), &policy, &mut rec, &pm.model, r.settings.steps);
    let ev = summarize(&family, &eps);
    // Where the job's own recording has them: at the end of training.
    rec.scalar("env_step", r.settings.steps, "eval/return", ev.mean_return);
    rec.scalar("env_step", r.settings.steps, "eval/score", ev.score);
    rec.outcome(&format!(
        "**replay** of {key}'s saved policy, {} episodes from its evaluation seed: mean return {:.4}, score {:.4} (the job recorded {})",
        eps.len(),
        ev.mean_return,
        ev.score,
        r.score.map_or("no score".into(), |s| format!("{s:.4}"))
    ));
    rec.finish()?;
    Ok(Replayed { key, returns: eps.iter().map(|e| e.ret).collect(), score: ev.score, recorded_score: r.score })
}

/// Job `key`'s record and saved policy, checked: the record is the job's, and the
/// policy file is the one the job saved (its digest is in the record).
fn load_job(l: &Layout, key: &str, job: (usize, Method, u64)) -> Result<(JobRecord, Policy), Error> {
    let rp = l.record(key);
    let text = std::fs::read_to_string(&rp).map_err(|_| {
        Error::Usage(format!(
            "{}: no such job in {} (was it run? `famjoco run` writes one record per finished job)",
            rp.display(),
            l.root().display()
        ))
    })?;
    let r: JobRecord = serde_json::from_str(&text).map_err(|e| Error::Usage(format!("{}: not a job record: {e}", rp.display())))?;
    let policy_path = l.job_policy(key);
    if r.policy.is_none() || !policy_path.exists() {
        return Err(Error::Usage(format!(
            "job {key} has no saved model ({} is missing; the job's status is `{}`)",
            policy_path.display(),
            r.status
        )));
    }
    // The policy must be the one this job saved: its digest is in the record.
    if (r.point, r.method, r.seed) != job {
        return Err(Error::Usage(format!("{}: holds job {} instead of {key}", rp.display(), r.key())));
    }
    if let Some(want) = &r.policy_digest {
        let got = super::record::file_digest(&policy_path).map_err(|e| Error::io(&policy_path, e))?;
        if &got != want {
            return Err(Error::Usage(format!(
                "{}: is not the policy job {key} saved (digest {got}, the record says {want}): was it copied from another job? restore it, or retrain the job",
                policy_path.display()
            )));
        }
    }
    let policy = Policy::load(&policy_path)?;
    Ok((r, policy))
}

/// Per method, the mean normalized score of each point over its `ok` seeds.
pub fn family_view(results: &Path, x: &str, y: &str, out: &Path) -> Result<BTreeMap<String, Vec<(usize, f64)>>, Error> {
    let l = Layout::new(results);
    let family = results_family(&l)?;
    let feat = |name: &str| {
        family.features.iter().position(|f| f.name == name).ok_or_else(|| {
            Error::Usage(format!(
                "unknown feature `{name}` (family `{}` has: {})",
                family.name,
                family.features.iter().map(|f| f.name.as_str()).collect::<Vec<_>>().join(", ")
            ))
        })
    };
    let (xi, yi) = (feat(x)?, feat(y)?);
    let mut sums: BTreeMap<String, BTreeMap<usize, (f64, usize)>> = BTreeMap::new();
    for path in l.record_files().map_err(|e| Error::io(&l.records_dir(), e))? {
        let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
        let r: JobRecord = serde_json::from_str(&text).map_err(|e| Error::Usage(format!("{}: not a job record: {e}", path.display())))?;
        if let (Some(s), JobStatus::Ok) = (r.score, r.status) {
            let c = sums.entry(r.method.to_string()).or_default().entry(r.point).or_insert((0.0, 0));
            c.0 += s;
            c.1 += 1;
        }
    }
    if sums.is_empty() {
        return Err(Error::Usage(format!("{}: no finished (status ok) records", results.display())));
    }
    let rec = Recording::open(Mode::Save, out, &format!("{} family view", family.name))?;
    let by_method: BTreeMap<String, Vec<(usize, f64)>> =
        sums.into_iter().map(|(m, pts)| (m, pts.into_iter().map(|(p, (s, n))| (p, s / n as f64)).collect())).collect();
    rec.family_views(&family, &by_method, xi, yi);
    rec.finish()?;
    Ok(by_method)
}
