//! Augmented Random Search (Mania, Guy & Recht 2018), version V2-t, top to bottom:
//! hyper-parameters, the linear policy, the update, the training loop. Follows the
//! authors' `code/ars.py` (modestyachts/ARS): a linear policy M·x̃ on observations
//! normalized by running statistics of every state visited (the `MeanStdFilter`,
//! frozen within an iteration, merged after it), `n_directions` Gaussian directions
//! δ per iteration each evaluated at M ± ν·δ for one episode, the `deltas_used` best
//! directions by max(r₊, r₋) kept, and M ← M + α / (b·σ_R) · Σ (r₊ − r₋)·δ with σ_R
//! the standard deviation of the kept rewards. No gradients, no torch. With
//! `normalize_states = false` it is V1-t: the same on the raw observation.
//!
//! A discrete task's policy scores each action (M has one row per action) and takes
//! the best; a continuous task's action is M·x̃, clipped to the control range by the
//! environment. The budget counts environment steps: an iteration that would run past
//! it is cut off and not applied.

use super::checkpoint::{Checkpoint, CheckpointError};
use super::normalize::RunningMeanStd;
use super::param::{self, ParamError};
use super::policy::{argmax, Layer, Output, Policy};
use super::registry::{Actions, Algorithm};
use super::training::{check_obs, Driver, Loop, Resumable};
use super::{AgentError, Trained};
use famjoco_sim::evaluate::{episode, Actor};
use famjoco_sim::tasks::{ActionSpace, Env, StepOut};
use nalgebra::{DMatrix, DVector};
use rand::Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};
use tch::Tensor;

/// ARS hyper-parameters. Defaults are the authors' `ars.py` defaults (its
/// HalfCheetah-v1 setting, their README's first example).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    /// Directions sampled per iteration (N).
    pub n_directions: usize,
    /// Best directions used in the update (b ≤ N).
    pub deltas_used: usize,
    /// Step size α.
    pub step_size: f64,
    /// Exploration noise ν (standard deviation of the perturbation).
    pub delta_std: f64,
    /// Subtracted from every reward during training rollouts (the authors use 0 for
    /// HalfCheetah and Swimmer, 1 for Hopper and Walker).
    pub shift: f64,
    /// The policy acts on states normalized by the running filter (V2, the authors'
    /// default); `false` is V1, a plain linear policy M·x on the raw observation —
    /// SB3-contrib's `LinearPolicy` (no bias, no squashing) without `VecNormalize`.
    #[serde(skip_serializing_if = "is_true")]
    pub normalize_states: bool,
}

/// Serialized only when off, so records from before the switch keep their settings.
fn is_true(b: &bool) -> bool {
    *b
}

impl Default for Config {
    fn default() -> Self {
        Config { n_directions: 8, deltas_used: 8, step_size: 0.02, delta_std: 0.03, shift: 0.0, normalize_states: true }
    }
}

/// Augmented Random Search, as the registry lists it.
pub struct Ars;

impl Algorithm for Ars {
    const NAME: &'static str = "ars";
    const ABOUT: &'static str = "Augmented Random Search V2-t (V1-t with normalize_states = false), a linear policy (the authors' ars.py defaults)";
    const ACTIONS: Actions = Actions::Both;
    type Config = Config;
    fn train(c: &Config, env: &mut Env, driver: &mut Driver<'_>) -> Result<Trained, AgentError> {
        train(c, env, driver)
    }
}

impl super::registry::Config for Config {
    fn validate(&self) -> Result<(), ParamError> {
        param::count("n_directions", self.n_directions, 1, param::MAX_COUNT)?;
        param::count("deltas_used", self.deltas_used, 1, param::MAX_COUNT)?;
        if self.deltas_used > self.n_directions {
            return Err(ParamError::Exceeds {
                small: "deltas_used",
                small_value: self.deltas_used as u64,
                large: "n_directions",
                large_value: self.n_directions as u64,
            });
        }
        param::positive("step_size", self.step_size)?;
        param::positive("delta_std", self.delta_std)
    }
}

// ---------------------------------------------------------------- policy

/// M·normalize(x): `rows` outputs (actions, or one score per discrete action).
struct Linear {
    rows: usize,
    cols: usize,
}

impl Linear {
    fn out(&self, m: &[f64], x: &[f64], y: &mut [f64]) {
        for (r, yr) in y.iter_mut().enumerate() {
            *yr = m[r * self.cols..(r + 1) * self.cols].iter().zip(x).map(|(a, b)| a * b).sum();
        }
    }
}

/// The filter's normalization (x − μ) / (σ + 1e-8), as the authors' `MeanStdFilter`;
/// without a filter (V1), the observation itself.
fn normalize(stats: Option<&RunningMeanStd>, x: &[f32], out: &mut [f64]) {
    for (k, o) in out.iter_mut().enumerate() {
        *o = match stats {
            Some(s) => (x[k] as f64 - s.mean[k]) / (s.var[k].sqrt() + 1e-8),
            None => x[k] as f64,
        };
    }
}

/// One training episode of the perturbed weights `m` (frozen `stats`): visited states
/// go to `seen`, every step spends one env-step of `budget`, and rewards are summed
/// with `shift` subtracted per step.
struct Perturbed<'a> {
    pol: &'a Linear,
    m: &'a [f64],
    stats: Option<&'a RunningMeanStd>,
    space: ActionSpace,
    seen: &'a mut Vec<Vec<f32>>,
    shift: f64,
    budget: &'a mut u64,
    total: u64,
    ret: f64,
    x: Vec<f64>,
    y: Vec<f64>,
    bad_obs: Option<u64>,
}

impl Actor for Perturbed<'_> {
    fn act(&mut self, obs: &[f32], act: &mut [f32]) -> bool {
        if *self.budget == 0 || self.bad_obs.is_some() {
            return false;
        }
        if self.stats.is_some() {
            self.seen.push(obs.to_vec());
        }
        normalize(self.stats, obs, &mut self.x);
        self.pol.out(self.m, &self.x, &mut self.y);
        match self.space {
            ActionSpace::Discrete { .. } => act[0] = argmax(&self.y.iter().map(|&v| v as f32).collect::<Vec<_>>()) as f32,
            ActionSpace::Continuous { .. } => act.iter_mut().zip(&self.y).for_each(|(a, v)| *a = *v as f32),
        }
        true
    }
    fn stepped(&mut self, _env: &Env, obs: &[f32], out: &StepOut) {
        *self.budget -= 1;
        self.ret += out.reward - self.shift;
        if check_obs(obs, 0).is_err() {
            self.bad_obs = Some(self.total - *self.budget);
        }
    }
}

// ---------------------------------------------------------------- update

/// The V2-t step: keep the `b` directions with the largest max(r₊, r₋) (the
/// authors' percentile rule, ties kept), scale by the kept rewards' standard
/// deviation, and move along Σ (r₊ − r₋)·δ / b. Returns the update (same layout as δ).
pub fn ars_step(rewards: &[(f64, f64)], deltas: &[Vec<f64>], b: usize, step_size: f64) -> Vec<f64> {
    let n = rewards.len();
    let max_r: Vec<f64> = rewards.iter().map(|(p, m)| p.max(*m)).collect();
    // np.percentile(max_r, 100·(1 − b/N)) with linear interpolation.
    let mut sorted = max_r.clone();
    sorted.sort_by(f64::total_cmp);
    let q = (1.0 - b as f64 / n as f64) * (n - 1) as f64;
    let (lo, frac) = (q.floor() as usize, q - q.floor());
    let threshold = if lo + 1 < n { sorted[lo] + frac * (sorted[lo + 1] - sorted[lo]) } else { sorted[lo] };
    let kept: Vec<usize> = (0..n).filter(|&i| max_r[i] >= threshold).collect();
    let all: Vec<f64> = kept.iter().flat_map(|&i| [rewards[i].0, rewards[i].1]).collect();
    let mean = all.iter().sum::<f64>() / all.len() as f64;
    let sd = (all.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / all.len() as f64).sqrt();
    let mut g = vec![0.0; deltas[0].len()];
    for &i in &kept {
        let w = (rewards[i].0 - rewards[i].1) / if sd > 0.0 { sd } else { 1.0 };
        for (gk, dk) in g.iter_mut().zip(&deltas[i]) {
            *gk += w * dk;
        }
    }
    g.iter().map(|x| step_size * x / kept.len() as f64).collect()
}

// ---------------------------------------------------------------- training loop

/// Everything ARS carries from one iteration to the next.
struct State {
    /// The policy's weights, row-major (one row per action or discrete choice).
    m: Vec<f64>,
    /// The running statistics of every visited state.
    stats: RunningMeanStd,
    lp: Loop,
}

impl Resumable for State {
    fn save(&self, ck: &mut Checkpoint) {
        ck.put_f64s("ars/weights", &self.m);
        ck.put_rms("ars/obs_filter", &self.stats);
        self.lp.save(ck);
    }
    fn load(&mut self, ck: &Checkpoint) -> Result<(), CheckpointError> {
        let saved = ck.f64s("ars/weights")?;
        if saved.len() != self.m.len() {
            let msg = format!("{} values saved, the policy has {}", saved.len(), self.m.len());
            return Err(CheckpointError::Mismatch { name: "ars/weights".into(), msg });
        }
        self.m = saved;
        ck.load_rms("ars/obs_filter", &mut self.stats)?;
        self.lp.load(ck)
    }
}

/// What one iteration measured: each direction's returns (r₊, r₋), the directions δ,
/// and every state visited (for the filter, merged after the update).
type Measured = (Vec<(f64, f64)>, Vec<Vec<f64>>, Vec<Vec<f32>>);

/// One iteration's episodes: each direction δ tried at M ± ν·δ. `None` when the budget
/// ran out before the last episode ended (the iteration is then not applied).
fn iteration(
    c: &Config,
    env: &mut Env,
    pol: &Linear,
    s: &mut State,
    budget: &mut u64,
    d: &mut Driver<'_>,
) -> Result<Option<Measured>, AgentError> {
    let total = d.spec.steps;
    let (mut rewards, mut deltas, mut seen) = (Vec::with_capacity(c.n_directions), Vec::with_capacity(c.n_directions), Vec::new());
    for _ in 0..c.n_directions {
        let delta: Vec<f64> = (0..s.m.len()).map(|_| s.lp.rng.sample(StandardNormal)).collect();
        let mut pair = [0.0; 2];
        for (j, sign) in [1.0, -1.0].into_iter().enumerate() {
            let w: Vec<f64> = s.m.iter().zip(&delta).map(|(m, dk)| m + sign * c.delta_std * dk).collect();
            let (x, y) = (vec![0f64; env.obs_dim()], vec![0f64; pol.rows]);
            let stats = c.normalize_states.then_some(&s.stats);
            let mut a = Perturbed { pol, m: &w, stats, space: env.action_space(), seen: &mut seen, shift: c.shift, budget, total, ret: 0.0, x, y, bad_obs: None };
            let ep = episode(env, &mut a);
            if let Some(step) = a.bad_obs {
                return Err(AgentError::Diverged(format!("the environment returned a non-finite observation at step {step}")));
            }
            let Some(ep) = ep else { return Ok(None) };
            pair[j] = a.ret;
            s.lp.episodes += 1;
            d.observer().episode(total - *budget, ep.ret, ep.steps);
        }
        rewards.push((pair[0], pair[1]));
        deltas.push(delta);
        d.observer().steps(total - *budget);
    }
    Ok(Some((rewards, deltas, seen)))
}

fn train(c: &Config, env: &mut Env, d: &mut Driver<'_>) -> Result<Trained, AgentError> {
    let (space, od) = (env.action_space(), env.obs_dim());
    let rows = match space {
        ActionSpace::Discrete { n } => n,
        ActionSpace::Continuous { dim } => dim,
    };
    let pol = Linear { rows, cols: od };
    let mut s = State { m: vec![0.0; rows * od], stats: RunningMeanStd::new(od), lp: Loop::new(d.spec.seed ^ 0xa55, 0) };
    let steps = d.spec.steps;
    let mut budget = steps - d.start(&mut s, env)?;
    loop {
        d.boundary(steps - budget, &s, env)?;
        let Some((rewards, deltas, seen)) = iteration(c, env, &pol, &mut s, &mut budget, d)? else { break };
        let step = ars_step(&rewards, &deltas, c.deltas_used, c.step_size);
        s.m.iter_mut().zip(&step).for_each(|(mk, sk)| *mk += sk);
        for v in &seen {
            s.stats.update(&v.iter().map(|&x| x as f64).collect::<Vec<_>>());
        }
        s.lp.updates += 1;
        let all: Vec<f64> = rewards.iter().flat_map(|(a, b)| [*a, *b]).collect();
        let mean = all.iter().sum::<f64>() / all.len() as f64;
        let norm = step.iter().map(|x| x * x).sum::<f64>().sqrt();
        d.observer().scalars(steps - budget, &[("rollout_return_mean", mean), ("update_norm", norm)]);
        if s.m.iter().any(|x| !x.is_finite()) {
            return Err(AgentError::Diverged(format!("ARS weights became non-finite at step {}", steps - budget)));
        }
    }
    Ok(finish(env, &s, c.normalize_states, rows, steps))
}

/// The policy: one linear layer on the frozen filter (none for V1). The saved
/// normalization is (x − μ)/√(σ² + 1e-8), within 1e-8 of the filter's (x − μ)/(σ + 1e-8).
fn finish(env: &Env, s: &State, normalized: bool, rows: usize, steps: u64) -> Trained {
    let od = env.obs_dim();
    let w = DMatrix::from_row_slice(rows, od, &s.m.iter().map(|&v| v as f32).collect::<Vec<_>>());
    let (low, high, output) = match env.action_space() {
        ActionSpace::Discrete { n } => {
            let (l, h) = super::policy::index_bounds(n);
            (l, h, Output::Argmax)
        }
        ActionSpace::Continuous { .. } => {
            let (l, h) = env.action_bounds();
            (l.to_vec(), h.to_vec(), Output::Clipped)
        }
    };
    let f32s = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
    let policy = Policy {
        layers: vec![Layer { w, b: DVector::zeros(rows) }],
        hidden: super::nets::Act::Tanh,
        output,
        low: f32s(&low),
        high: f32s(&high),
        obs_norm: normalized.then(|| (f32s(&s.stats.mean), f32s(&s.stats.var), f32::MAX)),
    };
    let state = vec![
        ("ars/weights".to_string(), Tensor::from_slice(&s.m).view([rows as i64, od as i64])),
        ("ars/obs_mean".to_string(), Tensor::from_slice(&s.stats.mean)),
        ("ars/obs_var".to_string(), Tensor::from_slice(&s.stats.var)),
        ("ars/obs_count".to_string(), Tensor::from_slice(&[s.stats.count])),
    ];
    Trained { policy, state, episodes: s.lp.episodes, env_steps: steps, updates: s.lp.updates }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_step_keeps_the_top_directions_and_scales_by_their_reward_spread() {
        // Three directions; b = 2 keeps the two with the largest max(r+, r-): 0 and 2.
        let rewards = [(3.0, 1.0), (0.5, 0.0), (1.0, 4.0)];
        let deltas = vec![vec![1.0, 0.0], vec![0.0, 1.0], vec![1.0, 1.0]];
        let g = ars_step(&rewards, &deltas, 2, 0.1);
        // Kept rewards 3, 1, 1, 4: mean 2.25, population sd √1.6875.
        let sd = 1.6875f64.sqrt();
        let want = [0.1 * ((3.0 - 1.0) + (1.0 - 4.0)) / sd / 2.0, 0.1 * (1.0 - 4.0) / sd / 2.0];
        for k in 0..2 {
            assert!((g[k] - want[k]).abs() < 1e-12, "{g:?} vs {want:?}");
        }
        // b = N keeps all.
        let g = ars_step(&rewards, &deltas, 3, 1.0);
        assert!(g.iter().all(|x| x.is_finite()));
    }

    /// The classic cart-pole's base model.
    fn cartpole() -> Env {
        let f = famjoco_family::Family::shipped("cartpole").unwrap();
        let m = famjoco_sim::point_model::compile_base(&f).unwrap();
        Env::new(f.task, std::sync::Arc::new(m), f.frame_skip, 200, 5).unwrap()
    }

    fn train_ars(c: Config) -> Trained {
        let spec = crate::TrainSpec { steps: 3000, seed: 1, device: tch::Device::Cpu };
        crate::Hyper::from(c).train(&mut cartpole(), spec, None, &mut crate::Quiet).unwrap()
    }

    #[test]
    fn without_state_normalization_the_policy_acts_on_the_raw_observation() {
        let v1 = train_ars(Config { normalize_states: false, ..Config::default() });
        assert!(v1.policy.obs_norm.is_none(), "V1 saves no normalization");
        // The filter never moved: its count is the prior's.
        let count: f64 = v1.state.iter().find(|(k, _)| k == "ars/obs_count").unwrap().1.double_value(&[0]);
        assert!(count < 1.0, "the filter saw {count} states");
        let v2 = train_ars(Config::default());
        assert!(v2.policy.obs_norm.is_some());
        assert!(v1.policy.layers[0].w != v2.policy.layers[0].w, "the switch changes what is learned");
        // Off is written into settings; on (the default) is not, as before the switch.
        let json = |c: Config| serde_json::to_value(c).unwrap();
        assert_eq!(json(Config { normalize_states: false, ..Config::default() })["normalize_states"], false);
        assert!(json(Config::default()).get("normalize_states").is_none());
    }
}
