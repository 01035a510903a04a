//! The on-policy actor-critic PPO and TRPO share (Stable-Baselines3's `MlpPolicy`): a
//! tanh-MLP policy head — for continuous actions a Gaussian with a state-independent
//! log standard deviation around the MLP's mean, for discrete actions a categorical
//! over the MLP's logits (SB3's `CategoricalDistribution`) — a separate tanh-MLP
//! value, GAE advantages over a rollout, and the saved policy with its frozen
//! observation normalization.

use super::nets::{self, gaussian_entropy, gaussian_log_prob, Act, Mlp, MlpInit};
use super::policy::{Output, Policy};
use super::rollout::{gae, Collector, Rollout, Sampler};
use famjoco_sim::tasks::ActionSpace;
use tch::nn;
use tch::{Device, Kind, Tensor};

/// The action distribution over the policy MLP's output.
pub enum Head {
    /// N(output, exp(log_std)²) per action dimension.
    Gaussian { log_std: Tensor },
    /// Categorical over `n` logits; the action is the chosen index.
    Categorical { n: i64 },
}

/// A policy (MLP + head) and a separate value MLP.
pub struct ActorCritic {
    pub vs: nn::VarStore,
    pub pi: Mlp,
    pub head: Head,
    pub vf: Mlp,
}

impl ActorCritic {
    pub fn new(device: Device, od: i64, space: ActionSpace, hidden: &[i64], log_std_init: f64) -> ActorCritic {
        let vs = nn::VarStore::new(device);
        let mut pi_sizes = vec![od];
        pi_sizes.extend(hidden);
        let mut vf_sizes = pi_sizes.clone();
        let out = match space {
            ActionSpace::Continuous { dim } => dim as i64,
            ActionSpace::Discrete { n } => n as i64,
        };
        pi_sizes.push(out);
        vf_sizes.push(1);
        // SB3's orthogonal initialization: gain 0.01 on the policy output, 1 on the value.
        let pi = Mlp::new(&(vs.root() / "pi"), &pi_sizes, Act::Tanh, false, MlpInit::Orthogonal { out_gain: 0.01 });
        let vf = Mlp::new(&(vs.root() / "vf"), &vf_sizes, Act::Tanh, false, MlpInit::Orthogonal { out_gain: 1.0 });
        let head = match space {
            ActionSpace::Continuous { .. } => Head::Gaussian { log_std: vs.root().var("log_std", &[out], nn::Init::Const(log_std_init)) },
            ActionSpace::Discrete { n } => Head::Categorical { n: n as i64 },
        };
        ActorCritic { vs, pi, head, vf }
    }

    /// The policy network on the host, for rollouts and the saved policy.
    pub fn host_policy(&self, low: &[f64], high: &[f64]) -> Policy {
        match self.head {
            Head::Gaussian { .. } => Policy::from_export(self.pi.export(), Act::Tanh, Output::Clipped, low, high),
            Head::Categorical { n } => {
                let (lo, hi) = super::policy::index_bounds(n as usize);
                Policy::from_export(self.pi.export(), Act::Tanh, Output::Argmax, &lo, &hi)
            }
        }
    }

    /// The policy's parameters: the network, then the log std of a Gaussian head.
    pub fn policy_params(&self) -> Vec<Tensor> {
        let mut p = self.pi.params();
        if let Head::Gaussian { log_std } = &self.head {
            p.push(log_std.shallow_clone());
        }
        p
    }

    /// The collector's sampler for the current policy.
    pub fn sampler(&self) -> Sampler {
        match &self.head {
            Head::Gaussian { log_std } => Sampler::Gaussian { std: nets::to_vec(&log_std.exp()) },
            Head::Categorical { .. } => Sampler::Categorical,
        }
    }

    /// Log-probability `[n, 1]` of actions under the distribution of `out` (the
    /// policy MLP's output for the same states).
    pub fn log_prob(&self, out: &Tensor, act: &Tensor) -> Tensor {
        match &self.head {
            Head::Gaussian { log_std } => gaussian_log_prob(out, log_std, act),
            Head::Categorical { .. } => out.log_softmax(-1, Kind::Float).gather(-1, &act.to_kind(Kind::Int64), false),
        }
    }

    /// Mean entropy of the distributions (SB3: a Gaussian's summed over dimensions).
    pub fn entropy(&self, out: &Tensor) -> Tensor {
        match &self.head {
            Head::Gaussian { log_std } => gaussian_entropy(log_std),
            Head::Categorical { .. } => {
                let logp = out.log_softmax(-1, Kind::Float);
                -(logp.exp() * &logp).sum_dim_intlist(-1, false, Kind::Float).mean(Kind::Float)
            }
        }
    }

    /// A detached copy of what the distribution of `out` depends on.
    pub fn snapshot(&self, out: &Tensor) -> (Tensor, Option<Tensor>) {
        let ls = match &self.head {
            Head::Gaussian { log_std } => Some(log_std.detach().copy()),
            Head::Categorical { .. } => None,
        };
        (out.detach().copy(), ls)
    }

    /// KL(old ‖ new) averaged as SB3-contrib's TRPO does (`kl_divergence(old, new).mean()`):
    /// over samples and, for a Gaussian, action dimensions; over samples for a categorical.
    pub fn mean_kl(&self, old: &(Tensor, Option<Tensor>), out: &Tensor) -> Tensor {
        match (&self.head, &old.1) {
            (Head::Gaussian { log_std }, Some(old_log_std)) => gaussian_kl(&old.0, old_log_std, out, log_std),
            _ => categorical_kl(&old.0, out),
        }
    }

    /// The number of dimensions the mean KL averages over: a Gaussian head's action
    /// dimensions, one for a categorical distribution.
    pub fn kl_dims(&self) -> i64 {
        match &self.head {
            Head::Gaussian { log_std } => log_std.numel() as i64,
            Head::Categorical { .. } => 1,
        }
    }

    /// The mean standard deviation of a Gaussian head (logged as `std`); None for a categorical.
    pub fn mean_std(&self) -> Option<f64> {
        match &self.head {
            Head::Gaussian { log_std } => Some(log_std.exp().mean(Kind::Float).double_value(&[])),
            Head::Categorical { .. } => None,
        }
    }
}

/// KL(N(m0, e^{2 s0}) ‖ N(m1, e^{2 s1})) per dimension, averaged over samples and dimensions.
pub fn gaussian_kl(m0: &Tensor, s0: &Tensor, m1: &Tensor, s1: &Tensor) -> Tensor {
    let var_ratio = (s0 * 2.0).exp() / (s1 * 2.0).exp();
    let diff = (m0 - m1).square() / (s1 * 2.0).exp();
    ((s1 - s0) + (var_ratio + diff) * 0.5 - 0.5).mean(Kind::Float)
}

/// KL(softmax(l0) ‖ softmax(l1)) per sample, averaged over samples.
pub fn categorical_kl(l0: &Tensor, l1: &Tensor) -> Tensor {
    let (lp0, lp1) = (l0.log_softmax(-1, Kind::Float), l1.log_softmax(-1, Kind::Float));
    (lp0.exp() * (&lp0 - lp1)).sum_dim_intlist(-1, false, Kind::Float).mean(Kind::Float)
}

/// Standardize advantages (per minibatch, as SB3 does).
pub fn standardize(adv: &Tensor) -> Tensor {
    if adv.size()[0] < 2 {
        return adv.shallow_clone();
    }
    (adv - adv.mean(Kind::Float)) / (adv.std(true) + 1e-8)
}

/// The values of a rollout's states and bootstrap states, then GAE: (advantages,
/// returns) as `[n, 1]` tensors.
pub fn advantages(ac: &ActorCritic, r: &Rollout, obs: &Tensor, gamma: f64, lambda: f64) -> (Tensor, Tensor) {
    let dev = obs.device();
    let (values, boot) = tch::no_grad(|| (ac.vf.forward(obs), ac.vf.forward(&r.boot_tensor(dev))));
    let values = nets::to_vec(&values);
    let next = r.next_values(&values, &nets::to_vec(&boot));
    let (adv, ret) = gae(&r.rew, &values, &next, &r.cuts(), gamma as f32, lambda as f32);
    (nets::rows(&adv, 1, dev), nets::rows(&ret, 1, dev))
}

/// The trained deterministic policy (with the frozen observation normalization) and
/// every tensor worth saving.
pub fn finish(ac: &ActorCritic, col: &Collector, low: &[f64], high: &[f64]) -> (Policy, Vec<(String, Tensor)>) {
    let mut policy = ac.host_policy(low, high);
    let mut state = nets::state("actor_critic", &ac.vs);
    if let Some(n) = &col.obs_norm {
        let (m, v) = n.frozen();
        policy.obs_norm = Some((m, v, n.clip as f32));
        state.push(("obs_norm/mean".into(), Tensor::from_slice(&n.rms.mean)));
        state.push(("obs_norm/var".into(), Tensor::from_slice(&n.rms.var)));
        state.push(("obs_norm/count".into(), Tensor::from_slice(&[n.rms.count])));
    }
    if let Some(n) = &col.rew_norm {
        state.push(("reward_norm/var".into(), Tensor::from_slice(&n.rms.var)));
        state.push(("reward_norm/count".into(), Tensor::from_slice(&[n.rms.count])));
    }
    (policy, state)
}
