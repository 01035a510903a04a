//! A job's end: its artifacts saved (the policy, with its digest in the record, and
//! the full network state), its final policy evaluated deterministically from the
//! evaluation seed, and the evaluation put into the record — the last episode
//! recorded frame by frame.

use super::Loaded;
use crate::agents::policy::Policy;
use crate::agents::Trained;
use crate::evaluate::{episode, run_episodes, summarize, Actor};
use crate::recording::Recording;
use crate::results::{JobRecord, JobStatus};
use crate::tasks::{Env, EpisodeStats, StepOut};
use crate::Error;
use std::time::Instant;

pub use crate::results::spec::eval_seed;

/// Save the policy (with its digest in the record) and the full network state.
pub fn save_artifacts(j: &Loaded, t: &Trained, rec: &mut JobRecord) -> Result<(), Error> {
    let key = j.spec.key();
    rec.train_steps = t.env_steps;
    rec.train_episodes = t.episodes;
    rec.updates = t.updates;
    rec.steps_per_second = t.env_steps as f64 / rec.train_seconds.max(1e-9);
    let policy_path = j.layout.job_policy(&key);
    let state_path = j.layout.job_state(&key);
    t.policy.save(&policy_path).map_err(crate::agents::AgentError::from)?;
    crate::atomic::write_with(&state_path, |tmp| {
        tch::Tensor::write_safetensors(&t.state, tmp).map_err(|e| std::io::Error::other(e.to_string()))
    })
    .map_err(|e| Error::io(&state_path, e))?;
    rec.policy = Some(j.layout.relative(&policy_path));
    rec.policy_digest = Some(crate::results::record::file_digest(&policy_path).map_err(|e| Error::io(&policy_path, e))?);
    rec.state = Some(j.layout.relative(&state_path));
    Ok(())
}

/// Evaluate the final policy from the evaluation seed and put the score (or why there
/// is none) into the record.
pub fn evaluate(j: &Loaded, t: &Trained, recording: &mut Recording, rec: &mut JobRecord) -> Result<(), Error> {
    let t1 = Instant::now();
    let mut eval_env = j.model.env(&j.family, eval_seed(j.spec.stream_seed()))?;
    let steps = j.spec.settings.steps;
    let eps = evaluate_recorded(&mut eval_env, j.spec.settings.eval_episodes, &t.policy, recording, &j.model.model, steps);
    rec.eval_seconds = t1.elapsed().as_secs_f64();
    score_into(j, &eps, recording, rec);
    Ok(())
}

/// The evaluation's episodes into the record: returns, metrics, the score (or, for an
/// engine reset or a non-finite score, the status that has none), and the recording's
/// outcome.
pub fn score_into(j: &Loaded, eps: &[EpisodeStats], recording: &mut Recording, rec: &mut JobRecord) {
    let steps = j.spec.settings.steps;
    let ev = summarize(&j.family, eps);
    rec.warnings_eval = ev.warnings;
    rec.eval_returns = eps.iter().map(|e| e.ret).collect();
    rec.metrics = ev.metrics.iter().cloned().collect();
    recording.scalar("env_step", steps, "eval/return", ev.mean_return);
    recording.scalar("env_step", steps, "eval/score", ev.score);
    recording.scalar("env_step", steps, "eval/score_raw", ev.score_raw);
    let f = &j.family;
    recording.outcome(&format!(
        "**final evaluation** ({} episodes): score {:.4}, {} (`{}` = {:.4}), mean return {:.1}",
        eps.len(),
        ev.score,
        crate::recording::verdict(f, ev.score),
        f.score.metric,
        ev.score_raw,
        ev.mean_return
    ));
    let resets = crate::evaluate::engine_resets(eps);
    if resets > 0 {
        rec.status = JobStatus::Unstable;
        rec.reason = Some(format!(
            "MuJoCo reset the simulation {resets} time(s) in the evaluation (bad qpos/qvel/qacc): this context's physics is unstable, so no score is recorded"
        ));
    } else if ev.score_raw.is_finite() && ev.mean_return.is_finite() {
        rec.score_raw = Some(ev.score_raw);
        rec.score = Some(ev.score);
        rec.failure = Some(ev.failure);
        rec.mean_return = Some(ev.mean_return);
    } else {
        rec.status = JobStatus::Diverged;
        rec.reason = Some(format!("the evaluation gave score {} and return {}", ev.score_raw, ev.mean_return));
    }
}

/// Run `k` deterministic evaluation episodes; the last one is recorded frame by frame
/// (see [`record_episode`]), its start pose also at `trained` on `env_step` (the end of
/// training).
pub fn evaluate_recorded(
    env: &mut Env,
    k: usize,
    policy: &Policy,
    rec: &mut Recording,
    model: &crate::mujoco::Model,
    trained: u64,
) -> Vec<EpisodeStats> {
    let mut eps = run_episodes(env, k.saturating_sub(1), |o, a| policy.act(o, a));
    eps.push(record_episode(env, rec, model, Some(trained), |o, a| policy.act(o, a)));
    eps
}

/// [`evaluate_recorded`] with any [`Actor`] (it hears of every episode's start: a
/// policy process keeping state across steps).
pub fn evaluate_recorded_actor(
    env: &mut Env,
    k: usize,
    actor: &mut dyn Actor,
    rec: &mut Recording,
    model: &crate::mujoco::Model,
    trained: u64,
) -> Vec<EpisodeStats> {
    let mut eps: Vec<EpisodeStats> = (1..k).map(|_| episode(env, actor).expect("an evaluation actor never stops early")).collect();
    rec.model(model);
    let mut recorded = RecordedActor { inner: actor, rec, trained: Some(trained), t: 0 };
    eps.push(episode(env, &mut recorded).expect("a recorded episode never stops early"));
    eps
}

/// Another actor, every frame recorded.
struct RecordedActor<'a> {
    inner: &'a mut dyn Actor,
    rec: &'a Recording,
    trained: Option<u64>,
    t: u64,
}

impl Actor for RecordedActor<'_> {
    fn start(&mut self, env: &Env) {
        self.inner.start(env);
        self.rec.frame(0, env.data());
        if let Some(t) = self.trained {
            self.rec.pose("env_step", t, env.data());
        }
    }
    fn act(&mut self, obs: &[f32], action: &mut [f32]) -> bool {
        self.inner.act(obs, action)
    }
    fn stepped(&mut self, env: &Env, obs: &[f32], out: &StepOut) {
        self.inner.stepped(env, obs, out);
        self.t += 1;
        self.rec.frame(self.t, env.data());
        self.rec.scalar("eval_frame", self.t, "eval/reward", out.reward);
    }
}

/// An episode's actor that records every frame.
struct Recorded<'a, F> {
    act: F,
    rec: &'a Recording,
    trained: Option<u64>,
    t: u64,
}

impl<F: FnMut(&[f32], &mut [f32])> Actor for Recorded<'_, F> {
    fn start(&mut self, env: &Env) {
        self.rec.frame(0, env.data());
        if let Some(t) = self.trained {
            self.rec.pose("env_step", t, env.data());
        }
    }
    fn act(&mut self, obs: &[f32], action: &mut [f32]) -> bool {
        (self.act)(obs, action);
        true
    }
    fn stepped(&mut self, env: &Env, _obs: &[f32], out: &StepOut) {
        self.t += 1;
        self.rec.frame(self.t, env.data());
        self.rec.scalar("eval_frame", self.t, "eval/reward", out.reward);
    }
}

/// One episode from a reset, recorded: frame 0 is the state after the reset (with its
/// forward kinematics), frame t the state after t control steps, each frame's reward on
/// `eval_frame`; with `trained`, the start pose also at that `env_step`.
pub fn record_episode(
    env: &mut Env,
    rec: &mut Recording,
    model: &crate::mujoco::Model,
    trained: Option<u64>,
    act: impl FnMut(&[f32], &mut [f32]),
) -> EpisodeStats {
    rec.model(model);
    let mut actor = Recorded { act, rec, trained, t: 0 };
    episode(env, &mut actor).expect("a recorded episode never stops early")
}
