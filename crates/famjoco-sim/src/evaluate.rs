//! Running episodes with a policy and turning them into the family's score.

use crate::tasks::{ActionSpace, Env, EpisodeStats, StepOut};
use famjoco_family::Family;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::Serialize;

/// The uniform random policy (the low normalization anchor): every action uniform over
/// its control range, or a uniform choice on a discrete task. Its own stream, seeded
/// apart from the environment's.
pub struct RandomPolicy {
    space: ActionSpace,
    low: Vec<f64>,
    high: Vec<f64>,
    rng: StdRng,
}

impl RandomPolicy {
    pub fn new(env: &Env, seed: u64) -> RandomPolicy {
        let (low, high) = env.action_bounds();
        RandomPolicy {
            space: env.action_space(),
            low: low.to_vec(),
            high: high.to_vec(),
            rng: StdRng::seed_from_u64(seed ^ 0x9e37_79b9_7f4a_7c15),
        }
    }
    pub fn act(&mut self, action: &mut [f32]) {
        match self.space {
            ActionSpace::Discrete { n } => action[0] = self.rng.gen_range(0..n) as f32,
            ActionSpace::Continuous { .. } => {
                for (k, x) in action.iter_mut().enumerate() {
                    *x = self.rng.gen_range(self.low[k]..self.high[k]) as f32;
                }
            }
        }
    }
}

/// What acts in an episode of [`episode`], and what watches it.
pub trait Actor {
    /// An episode started (the environment was just reset).
    fn start(&mut self, _env: &Env) {}
    /// Fill `action` for `obs`; `false` ends the episode here, before the step (a
    /// training budget that ran out).
    fn act(&mut self, obs: &[f32], action: &mut [f32]) -> bool;
    /// The step just taken, and the observation after it.
    fn stepped(&mut self, _env: &Env, _obs: &[f32], _out: &StepOut) {}
}

/// A closure `policy(obs, action)` as an [`Actor`] that never stops early.
pub struct ByFn<F>(pub F);

impl<F: FnMut(&[f32], &mut [f32])> Actor for ByFn<F> {
    fn act(&mut self, obs: &[f32], action: &mut [f32]) -> bool {
        (self.0)(obs, action);
        true
    }
}

/// The one episode loop: reset `env`, then step it with `actor`'s actions until the
/// episode terminates or is truncated. `None` when the actor ended it early.
pub fn episode(env: &mut Env, actor: &mut dyn Actor) -> Option<EpisodeStats> {
    let mut obs = vec![0.0f32; env.obs_dim()];
    let mut act = vec![0.0f32; env.act_dim()];
    env.reset(&mut obs);
    actor.start(env);
    loop {
        if !actor.act(&obs, &mut act) {
            return None;
        }
        let s = env.step(&act, &mut obs);
        actor.stepped(env, &obs, &s);
        if s.terminated || s.truncated {
            return Some(env.episode());
        }
    }
}

/// Run `episodes` full episodes; `policy(obs, action)` fills the action.
pub fn run_episodes(env: &mut Env, episodes: usize, policy: impl FnMut(&[f32], &mut [f32])) -> Vec<EpisodeStats> {
    let mut actor = ByFn(policy);
    (0..episodes).map(|_| episode(env, &mut actor).expect("a closure actor never stops early")).collect()
}

/// How often MuJoCo reset the simulation in these episodes because its state or
/// acceleration became non-finite or huge (`bad_qpos`, `bad_qvel`, `bad_qacc`): after
/// such a reset the state is the model's initial one, which on the pendulum is upright,
/// so a score computed over it could be "perfect" while describing nothing.
pub fn engine_resets(eps: &[EpisodeStats]) -> u64 {
    eps.iter()
        .flat_map(|e| &e.warnings)
        .filter(|(k, _)| matches!(k.as_str(), "bad_qpos" | "bad_qvel" | "bad_qacc"))
        .map(|(_, n)| *n as u64)
        .sum()
}

/// Means over episodes, and the family's score.
#[derive(Debug, Clone, Serialize)]
pub struct Evaluation {
    pub episodes: usize,
    pub mean_return: f64,
    /// The family's score metric, averaged over episodes.
    pub score_raw: f64,
    /// `score_raw` after the family's normalization.
    pub score: f64,
    pub failure: bool,
    pub metrics: Vec<(String, f64)>,
    pub terms: Vec<(String, f64)>,
    pub warnings: u64,
    /// Simulation resets by MuJoCo ([`engine_resets`]): when > 0 the score is invalid.
    pub engine_resets: u64,
}

fn mean_by_name(rows: impl Iterator<Item = Vec<(String, f64)>>, n: usize) -> Vec<(String, f64)> {
    let mut acc: Vec<(String, f64)> = Vec::new();
    for row in rows {
        if acc.is_empty() {
            acc = row.iter().map(|(k, _)| (k.clone(), 0.0)).collect();
        }
        for ((_, s), (_, v)) in acc.iter_mut().zip(&row) {
            *s += v / n as f64;
        }
    }
    acc
}

pub fn summarize(family: &Family, eps: &[EpisodeStats]) -> Evaluation {
    let n = eps.len().max(1);
    let metrics = mean_by_name(eps.iter().map(|e| e.metrics.clone()), n);
    let terms = mean_by_name(eps.iter().map(|e| e.terms.clone()), n);
    let score_raw = metrics.iter().find(|(k, _)| *k == family.score.metric).map(|(_, v)| *v).unwrap_or(f64::NAN);
    let score = family.score.normalization.apply(score_raw);
    Evaluation {
        episodes: eps.len(),
        mean_return: eps.iter().map(|e| e.ret).sum::<f64>() / n as f64,
        score_raw,
        score,
        failure: family.score.is_failure(score),
        metrics,
        terms,
        warnings: eps.iter().map(|e| e.warning_total() as u64).sum(),
        engine_resets: engine_resets(eps),
    }
}
