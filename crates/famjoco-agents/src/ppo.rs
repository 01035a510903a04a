//! Proximal Policy Optimization (Schulman et al. 2017), top to bottom:
//! hyper-parameters, networks, the update, the training loop. Follows
//! Stable-Baselines3's `PPO` with `VecNormalize` (and CleanRL's
//! `ppo_continuous_action.py`): separate tanh MLPs for the Gaussian policy mean and
//! the value, a state-independent log standard deviation, GAE, the clipped surrogate,
//! observation and reward normalization with running statistics.
//!
//! Rollouts run the policy mean on the host (see [`Collector`]); the update runs on
//! libtorch in minibatches.

use super::actor_critic::{advantages, finish, standardize, ActorCritic};
use super::nets::{finite, Adam, FlatParams};
use super::normalize::{ObsNorm, RewardNorm};
use super::param::{self, ParamError};
use super::registry::{Actions, Algorithm};
use super::rollout::{Collector, OnPolicy};
use super::training::{Driver, Loop};
use super::{AgentError, Trained};
use famjoco_sim::rng::SeededRng;
use famjoco_sim::tasks::Env;
use rand::seq::SliceRandom;
use serde::{Deserialize, Serialize};
use tch::{Kind, Tensor};

/// PPO hyper-parameters. Defaults are Stable-Baselines3's `PPO` for MuJoCo.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    /// Hidden layer sizes of the policy and of the value network.
    pub hidden: Vec<i64>,
    pub lr: f64,
    /// Environment steps per rollout and environment.
    pub n_steps: usize,
    /// Environments stepped in lockstep per rollout (SB3's `n_envs`; a rollout is
    /// `n_steps · n_envs` steps, counted against the budget).
    #[serde(skip_serializing_if = "crate::param::is_one")]
    pub n_envs: usize,
    /// Minibatch size and passes over each rollout.
    pub batch_size: usize,
    pub n_epochs: usize,
    pub gamma: f64,
    pub gae_lambda: f64,
    /// Clip of the probability ratio.
    pub clip_range: f64,
    /// Weight of the entropy bonus (SB3 and CleanRL use 0 on MuJoCo).
    pub ent_coef: f64,
    pub vf_coef: f64,
    /// Gradient-norm clip of each update.
    pub max_grad_norm: f64,
    pub normalize_advantage: bool,
    /// Running-statistics normalization of observations and rewards, and their clips.
    pub norm_obs: bool,
    pub norm_reward: bool,
    pub clip_obs: f64,
    pub clip_reward: f64,
    /// Initial log standard deviation of the policy.
    pub log_std_init: f64,
    /// Stop an update's epochs early when the approximate KL exceeds 1.5 × this.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub target_kl: Option<f64>,
    /// Anneal the learning rate linearly from `lr` to 0 over the training budget, set
    /// before each rollout's update (CleanRL's `anneal_lr`, on by default there). Off
    /// by default: SB3's PPO keeps it constant. (Left out of saved settings when off, so
    /// earlier results directories resume.)
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub anneal_lr: bool,
    /// SB3's `lin_` learning rate: `lr · (1 − done / steps)`, with `done` counted after
    /// each rollout (SB3 updates its progress before `train()`), so the last update's
    /// rate is 0. Not together with `anneal_lr` (CleanRL's, counted before).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub linear_lr: bool,
    /// SB3's `lin_` clip range: `clip_range · (1 − done / steps)`, timed as `linear_lr`.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub linear_clip_range: bool,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            hidden: vec![64, 64],
            lr: 3e-4,
            n_steps: 2048,
            n_envs: 1,
            batch_size: 64,
            n_epochs: 10,
            gamma: 0.99,
            gae_lambda: 0.95,
            clip_range: 0.2,
            ent_coef: 0.0,
            vf_coef: 0.5,
            max_grad_norm: 0.5,
            normalize_advantage: true,
            norm_obs: true,
            norm_reward: true,
            clip_obs: 10.0,
            clip_reward: 10.0,
            log_std_init: 0.0,
            target_kl: None,
            anneal_lr: false,
            linear_lr: false,
            linear_clip_range: false,
        }
    }
}

/// Proximal Policy Optimization, as the registry lists it.
pub struct Ppo;

impl Algorithm for Ppo {
    const NAME: &'static str = "ppo";
    const ABOUT: &'static str = "Proximal Policy Optimization (Stable-Baselines3's PPO for MuJoCo, with VecNormalize)";
    const ACTIONS: Actions = Actions::Both;
    type Config = Config;
    fn train(c: &Config, env: &mut Env, driver: &mut Driver<'_>) -> Result<Trained, AgentError> {
        train(c, env, driver)
    }
}

impl super::registry::Config for Config {
    fn validate(&self) -> Result<(), ParamError> {
        param::hidden(&self.hidden)?;
        param::finite("log_std_init", self.log_std_init)?;
        param::count("n_steps", self.n_steps, 2, param::MAX_ROLLOUT)?;
        param::count("n_envs", self.n_envs, 1, param::MAX_ENVS)?;
        if self.anneal_lr && self.linear_lr {
            return Err(ParamError::Conflict { a: "anneal_lr", b: "linear_lr" });
        }
        param::count("batch_size", self.batch_size, 2, param::MAX_BATCH)?;
        param::count("n_epochs", self.n_epochs, 1, param::MAX_COUNT)?;
        param::positive("lr", self.lr)?;
        param::positive("clip_range", self.clip_range)?;
        param::positive("max_grad_norm", self.max_grad_norm)?;
        param::unit_interval("gamma", self.gamma)?;
        param::unit_interval("gae_lambda", self.gae_lambda)
    }
}

// ---------------------------------------------------------------- networks
// The actor-critic is shared with TRPO: see [`super::actor_critic`].

/// The clipped surrogate loss −E[min(r·A, clip(r, 1 − ε, 1 + ε)·A)].
pub fn clipped_surrogate(ratio: &Tensor, adv: &Tensor, clip: f64) -> Tensor {
    let unclipped = adv * ratio;
    let clipped = adv * ratio.clamp(1.0 - clip, 1.0 + clip);
    -unclipped.minimum(&clipped).mean(Kind::Float)
}

// ---------------------------------------------------------------- update

/// Scalars of one PPO update (averaged over its minibatches).
#[derive(Default)]
struct Stats {
    pg: f64,
    vf: f64,
    entropy: f64,
    approx_kl: f64,
    clip_fraction: f64,
    n: f64,
}

#[allow(clippy::too_many_arguments)]
fn update(
    c: &Config,
    ac: &ActorCritic,
    opt: &mut Adam,
    obs: &Tensor,
    act: &Tensor,
    old_logp: &Tensor,
    adv: &Tensor,
    ret: &Tensor,
    rng: &mut SeededRng,
    step: u64,
) -> Result<Stats, AgentError> {
    let n = obs.size()[0] as usize;
    let mut idx: Vec<i64> = (0..n as i64).collect();
    let mut st = Stats::default();
    let bs = c.batch_size;
    'epochs: for _ in 0..c.n_epochs {
        // Shuffle the rollout once per epoch; minibatches are then contiguous views.
        idx.shuffle(rng);
        let perm = Tensor::from_slice(&idx).to_device(obs.device());
        let (obs_p, act_p, lp_p, adv_p, ret_p) = (
            obs.index_select(0, &perm),
            act.index_select(0, &perm),
            old_logp.index_select(0, &perm),
            adv.index_select(0, &perm),
            ret.index_select(0, &perm),
        );
        for start in (0..n).step_by(bs) {
            let len = bs.min(n - start) as i64;
            let s0 = start as i64;
            let (o, a, lp_old) = (obs_p.narrow(0, s0, len), act_p.narrow(0, s0, len), lp_p.narrow(0, s0, len));
            let mut ad = adv_p.narrow(0, s0, len);
            if c.normalize_advantage {
                ad = standardize(&ad);
            }
            let out = ac.pi.forward(&o);
            let logp = ac.log_prob(&out, &a);
            let log_ratio = &logp - &lp_old;
            let ratio = log_ratio.exp();
            let pg_loss = clipped_surrogate(&ratio, &ad, c.clip_range);
            let v_loss = ac.vf.forward(&o).mse_loss(&ret_p.narrow(0, s0, len), tch::Reduction::Mean);
            let entropy = ac.entropy(&out);
            let loss = &pg_loss - &entropy * c.ent_coef + &v_loss * c.vf_coef;
            opt.minimize(&loss, false, Some(c.max_grad_norm));

            st.pg += finite("policy loss", step, &pg_loss)?;
            st.vf += finite("value loss", step, &v_loss)?;
            st.entropy += entropy.double_value(&[]);
            let kl = tch::no_grad(|| ((&ratio - 1.0) - &log_ratio).mean(Kind::Float)).double_value(&[]);
            st.approx_kl += kl;
            st.clip_fraction +=
                tch::no_grad(|| (&ratio - 1.0).abs().gt(c.clip_range).to_kind(Kind::Float).mean(Kind::Float)).double_value(&[]);
            st.n += 1.0;
            if let Some(t) = c.target_kl {
                if kl > 1.5 * t {
                    break 'epochs;
                }
            }
        }
    }
    Ok(st)
}

// ---------------------------------------------------------------- training loop

/// A linear schedule `x · (1 − done / steps)`: CleanRL's annealed rate with `done`
/// counted before the rollout, SB3's `lin_` schedules with it counted after.
pub fn annealed_lr(lr: f64, done: u64, steps: u64) -> f64 {
    lr * (1.0 - done as f64 / steps.max(1) as f64)
}

/// The settings of the update after `done` of `steps` env-steps: SB3's `lin_` learning
/// rate and clip range where asked for (its progress is counted after the rollout).
fn scheduled(c: &Config, done: u64, steps: u64) -> Config {
    let mut now = c.clone();
    if c.linear_lr {
        now.lr = annealed_lr(c.lr, done, steps);
    }
    if c.linear_clip_range {
        now.clip_range = annealed_lr(c.clip_range, done, steps);
    }
    now
}

fn train(c: &Config, env: &mut Env, d: &mut Driver<'_>) -> Result<Trained, AgentError> {
    let (spec, od) = (d.spec, env.obs_dim());
    let (low, high): (Vec<f64>, Vec<f64>) = {
        let (l, h) = env.action_bounds();
        (l.to_vec(), h.to_vec())
    };
    let dev = spec.device;
    let ac = ActorCritic::new(dev, od as i64, env.action_space(), &c.hidden, c.log_std_init);
    // One optimizer over policy and value (SB3), with SB3's ε = 1e-5.
    let mut params = ac.policy_params();
    params.extend(ac.vf.params());
    let opt = Adam::new(FlatParams::new(params), c.lr).eps(1e-5);
    let (on, rn) = (c.norm_obs.then(|| ObsNorm::new(od, c.clip_obs)), c.norm_reward.then(|| RewardNorm::new(c.gamma, c.clip_reward)));
    let col = Collector::new(env, c.n_envs, spec.seed, on, rn)?;
    let mut s = OnPolicy { ac, opt, col, lp: Loop::new(spec.seed ^ 0x990, 0) };
    let mut done = d.start(&mut s, env)?;
    while done < spec.steps {
        d.boundary(done, &s, env)?;
        if c.anneal_lr {
            s.opt.lr = annealed_lr(c.lr, done, spec.steps);
        }
        // The last rollout is cut to what is left of the budget (one step at least:
        // `standardize` leaves a one-sample batch as it is, as SB3 does).
        let n = (c.n_steps * c.n_envs).min((spec.steps - done) as usize);
        let host = s.ac.host_policy(&low, &high);
        let r = s.col.collect(env, &host, &s.ac.sampler(), n, done, &mut s.lp.rng, d.observer())?;
        done += n as u64;
        let now = scheduled(c, done, spec.steps);
        if c.linear_lr {
            s.opt.lr = now.lr;
        }

        let (obs, act) = (r.obs_tensor(dev), r.act_tensor(dev));
        let old_logp = tch::no_grad(|| s.ac.log_prob(&s.ac.pi.forward(&obs), &act));
        let (adv, ret) = advantages(&s.ac, &r, &obs, c.gamma, c.gae_lambda);
        let st = update(&now, &s.ac, &mut s.opt, &obs, &act, &old_logp, &adv, &ret, &mut s.lp.rng, done)?;
        s.lp.updates += st.n as u64;
        let k = st.n.max(1.0);
        let mut scalars = vec![
            ("loss/policy", st.pg / k),
            ("loss/value", st.vf / k),
            ("entropy", st.entropy / k),
            ("approx_kl", st.approx_kl / k),
            ("clip_fraction", st.clip_fraction / k),
        ];
        scalars.extend(s.ac.mean_std().map(|v| ("std", v)));
        if c.anneal_lr || c.linear_lr {
            scalars.push(("lr", s.opt.lr));
        }
        if c.linear_clip_range {
            scalars.push(("clip_range", now.clip_range));
        }
        d.observer().scalars(done, &scalars);
    }
    let (policy, state) = finish(&s.ac, &s.col, &low, &high);
    Ok(Trained { policy, state, episodes: s.col.episodes, env_steps: done, updates: s.lp.updates })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use crate::nets;

    #[test]
    fn the_annealed_learning_rate_falls_linearly_to_zero_over_the_budget() {
        // CleanRL: frac = 1 − (iteration − 1) / num_iterations, before each rollout.
        let (lr, steps, n) = (3e-4, 8192u64, 2048u64);
        let got: Vec<f64> = (0..4).map(|i| annealed_lr(lr, i * n, steps)).collect();
        let want = [3e-4, 2.25e-4, 1.5e-4, 0.75e-4];
        for (g, w) in got.iter().zip(want) {
            assert!((g - w).abs() < 1e-12, "{got:?}");
        }
        // Off by default (SB3), and then not in the saved settings.
        let c = Config::default();
        assert!(!c.anneal_lr);
        assert!(serde_json::to_value(&c).unwrap().get("anneal_lr").is_none());
    }

    #[test]
    fn sb3s_linear_schedules_count_progress_after_the_rollout() {
        // SB3: progress_remaining = 1 − num_timesteps / total, updated after each
        // rollout: with 4 rollouts of 2048 the updates use 0.75, 0.5, 0.25, 0.
        let c = Config { linear_lr: true, linear_clip_range: true, lr: 1e-3, clip_range: 0.2, ..Config::default() };
        let got: Vec<(f64, f64)> = (1..=4).map(|i| scheduled(&c, i * 2048, 8192)).map(|k| (k.lr, k.clip_range)).collect();
        let want = [(0.75e-3, 0.15), (0.5e-3, 0.1), (0.25e-3, 0.05), (0.0, 0.0)];
        for (g, w) in got.iter().zip(want) {
            assert!((g.0 - w.0).abs() < 1e-15 && (g.1 - w.1).abs() < 1e-15, "{got:?}");
        }
        // Off: constant.
        let k = scheduled(&Config::default(), 4096, 8192);
        assert_eq!((k.lr, k.clip_range), (3e-4, 0.2));
        // CleanRL's and SB3's learning-rate schedules are two: not both.
        use crate::registry::Config as _;
        let both = Config { anneal_lr: true, linear_lr: true, ..Config::default() };
        assert_eq!(both.validate().unwrap_err().to_string(), "anneal_lr and linear_lr are two learning-rate schedules: set at most one");
    }

    #[test]
    fn one_ppo_update_raises_the_log_probability_of_positive_advantage_actions() {
        tch::manual_seed(2);
        let space = famjoco_sim::tasks::ActionSpace::Continuous { dim: 2 };
        let ac = ActorCritic::new(tch::Device::Cpu, 3, space, &[16], 0.0);
        let mut params = ac.policy_params();
        params.extend(ac.vf.params());
        let mut opt = Adam::new(FlatParams::new(params), 3e-4).eps(1e-5);
        let dev = tch::Device::Cpu;
        let obs = Tensor::randn([64, 3], (Kind::Float, dev));
        let act = tch::no_grad(|| ac.pi.forward(&obs) + Tensor::randn([64, 2], (Kind::Float, dev)));
        // The first half of the actions were good, the second half bad.
        let adv = Tensor::cat(&[Tensor::ones([32, 1], (Kind::Float, dev)), -Tensor::ones([32, 1], (Kind::Float, dev))], 0);
        let ret = Tensor::zeros([64, 1], (Kind::Float, dev));
        let before = tch::no_grad(|| ac.log_prob(&ac.pi.forward(&obs), &act));
        let c = Config { n_epochs: 1, batch_size: 64, normalize_advantage: false, ..Config::default() };
        update(&c, &ac, &mut opt, &obs, &act, &before, &adv, &ret, &mut SeededRng::seed_from_u64(0), 1).unwrap();
        let after = tch::no_grad(|| ac.log_prob(&ac.pi.forward(&obs), &act));
        let d = nets::to_vec(&(after - before));
        let (good, bad) = (d[..32].iter().sum::<f32>() / 32.0, d[32..].iter().sum::<f32>() / 32.0);
        assert!(good > 0.0 && bad < 0.0, "mean change of log π: good actions {good}, bad actions {bad}");
    }

    #[test]
    fn clipped_surrogate_by_hand() {
        let ratio = Tensor::from_slice(&[0.5f32, 1.1, 1.5, 0.7]);
        let adv = Tensor::from_slice(&[1.0f32, 2.0, 1.0, -1.0]);
        // min(r·A, clip(r)·A): min(0.5, 0.8) = 0.5; min(2.2, 2.2) = 2.2;
        // min(1.5, 1.2) = 1.2; min(−0.7, −0.8) = −0.8.
        let want = -(0.5 + 2.2 + 1.2 - 0.8) / 4.0;
        assert!((clipped_surrogate(&ratio, &adv, 0.2).double_value(&[]) - want).abs() < 1e-6);
    }
}
