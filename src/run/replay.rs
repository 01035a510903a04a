//! `famjoco replay`: re-run a job's saved policy on its point MDP into a recording,
//! without retraining.

use super::job::{eval_seed, evaluate_recorded};
use crate::agents::policy::Policy;
use crate::agents::AgentError;
use crate::evaluate::summarize;
use crate::point_model::{compile_base, compile_point};
use crate::recording::{Mode, Recording};
use crate::results::{job_key, read, JobRecord, Layout, Method};
use crate::Error;
use std::path::Path;

/// What a replay did.
pub struct Replayed {
    pub key: String,
    pub returns: Vec<f64>,
    pub score: f64,
    pub recorded_score: Option<f64>,
}

/// The method `name` of a results directory: a registered one, or one whose jobs the
/// directory holds.
fn method_of(l: &Layout, name: &str) -> Result<Method, Error> {
    if let Ok(m) = crate::methods::resolve(name) {
        return Ok(m);
    }
    let mut here: Vec<String> = read::specs(l)?.into_iter().map(|s| s.method.to_string()).collect();
    here.sort();
    here.dedup();
    if let Some(m) = here.iter().find(|m| m.as_str() == name.trim()) {
        return Ok(Method::new(m).expect("a recorded method name"));
    }
    let mut known = crate::methods::known();
    let others: Vec<&String> = here.iter().filter(|m| crate::methods::resolve(m).is_err()).collect();
    if !others.is_empty() {
        known += &format!("; in {}: {}", l.root().display(), others.iter().map(|s| s.as_str()).collect::<Vec<_>>().join(", "));
    }
    Err(Error::Agent(AgentError::UnknownMethod { name: name.to_string(), known }))
}

/// Re-run job (`point`, `method`, `seed`)'s saved policy for `episodes` evaluation
/// episodes (default: the job's own number, so the recorded last episode is the one the
/// job recorded) and record the last one, with its return and score.
pub fn replay(results: &Path, point: &str, method: &str, seed: u64, episodes: Option<usize>, out: &Path) -> Result<Replayed, Error> {
    let l = Layout::new(results);
    let family = crate::results::dir::recorded_family(&l)?;
    let method = method_of(&l, method)?;
    let p = family.point(point)?.clone();
    let key = job_key(p.id, method.as_str(), seed);
    let (r, policy) = load_job(&l, &key)?;
    let base = compile_base(&family)?;
    let pm = compile_point(&family, &base, &p)?;
    let mut env = pm.env(&family, eval_seed(r.settings.seed_scheme.stream(seed, p.id)))?;
    policy.fits(env.obs_dim(), env.action_space()).map_err(|e| Error::Usage(format!("{}: {e}", l.job_policy(&key).display())))?;
    let mut rec = Recording::open(Mode::Save, out, &format!("{} {key} replay", family.name))?;
    rec.context(&family, &p, Some(method.as_str()), Some(seed));
    rec.episode_layout();
    let eps = evaluate_recorded(&mut env, episodes.unwrap_or(r.settings.eval_episodes), &policy, &mut rec, &pm.model, r.settings.steps);
    let ev = summarize(&family, &eps);
    // Where the job's own recording has them: at the end of training.
    rec.scalar("env_step", r.settings.steps, "eval/return", ev.mean_return);
    rec.scalar("env_step", r.settings.steps, "eval/score", ev.score);
    rec.outcome(&format!(
        "**replay** of {key}'s saved policy, {} episodes from its evaluation seed: mean return {:.4}, score {:.4}, {} (the job recorded {})",
        eps.len(),
        ev.mean_return,
        ev.score,
        crate::recording::verdict(&family, ev.score),
        r.score.map_or("no score".into(), |s| format!("{s:.4}"))
    ));
    rec.finish()?;
    Ok(Replayed { key, returns: eps.iter().map(|e| e.ret).collect(), score: ev.score, recorded_score: r.score })
}

/// Job `key`'s record and saved policy, checked (see [`read::job_policy`]).
fn load_job(l: &Layout, key: &str) -> Result<(JobRecord, Policy), Error> {
    if let Ok(Some(r)) = read::read(l, key) {
        if let Some(ext) = &r.settings.external {
            return Err(Error::Usage(format!(
                "{key} is an external method's job (its {} policy is not one famjoco saved): its evaluation's last episode is in {}",
                ext.policy.name(),
                l.relative(&l.job_recording(key))
            )));
        }
    }
    let (r, path) = read::job_policy(l, key)?;
    Ok((r, Policy::load(&path).map_err(AgentError::from)?))
}
