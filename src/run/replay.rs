//! `famjoco replay`: re-run a job's saved policy on its point MDP into a recording,
//! without retraining.

use super::job::{eval_seed, evaluate_recorded_actor};
use crate::agents::policy::Policy;
use crate::agents::AgentError;
use crate::evaluate::{summarize, Actor, ByFn};
use crate::external::policy::ExternalActor;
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
    let base = compile_base(&family)?;
    let pm = compile_point(&family, &base, &p)?;
    let r = read::read(&l, &key)?;
    let stream = r.as_ref().map_or(seed, |r| r.settings.seed_scheme.stream(seed, p.id));
    let mut env = pm.env(&family, eval_seed(stream))?;
    let (r, mut acting) = load_job(&l, &key, &env)?;
    let mut rec = Recording::open(Mode::Save, out, &format!("{} {key} replay", family.name))?;
    rec.context(&family, &p, Some(method.as_str()), Some(seed));
    rec.episode_layout();
    let k = episodes.unwrap_or(r.settings.eval_episodes);
    let eps = match &mut acting {
        Acting::Own(policy) => evaluate_recorded_actor(
            &mut env,
            k,
            &mut ByFn(|o: &[f32], a: &mut [f32]| policy.act(o, a)),
            &mut rec,
            &pm.model,
            r.settings.steps,
        ),
        Acting::External(actor) => evaluate_recorded_actor(&mut env, k, actor as &mut dyn Actor, &mut rec, &pm.model, r.settings.steps),
    };
    if let Acting::External(mut actor) = acting {
        let error = actor.error.take();
        actor.close();
        if let Some(e) = error {
            return Err(Error::Usage(format!("{key}: {e}")));
        }
    }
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

/// A policy famjoco saved, or what an external method's command left.
enum Acting {
    Own(Policy),
    External(ExternalActor),
}

/// Job `key`'s record and its policy, checked: famjoco's own (see
/// [`read::job_policy`]), or an external method's, whose digest must be the record's.
fn load_job(l: &Layout, key: &str, env: &crate::tasks::Env) -> Result<(JobRecord, Acting), Error> {
    if let Some(r) = read::read(l, key)?.filter(|r| r.settings.external.is_some()) {
        let ext = r.settings.external.as_ref().expect("filtered");
        let fill = crate::external::spawn::Fill::of(l, key, r.seed, r.settings.steps, r.point);
        let (path, actor) = crate::external::job::open_policy(l, key, ext, &fill, env).map_err(|e| Error::Usage(format!("{key}: {e}")))?;
        let got = crate::external::digest(&path).map_err(|e| Error::io(&path, e))?;
        if r.policy_digest.as_ref().is_some_and(|want| *want != got) {
            actor.close();
            return Err(Error::Usage(format!(
                "{}: not the policy job {key} was evaluated with (digest {got}, the record's {}): the command's output changed since",
                path.display(),
                r.policy_digest.as_deref().unwrap_or_default()
            )));
        }
        return Ok((r, Acting::External(actor)));
    }
    let (r, path) = read::job_policy(l, key)?;
    let policy = Policy::load(&path).map_err(AgentError::from)?;
    policy.fits(env.obs_dim(), env.action_space()).map_err(|e| Error::Usage(format!("{}: {e}", path.display())))?;
    Ok((r, Acting::Own(policy)))
}
