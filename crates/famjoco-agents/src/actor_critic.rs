//! The on-policy actor-critic PPO and TRPO share (Stable-Baselines3's `MlpPolicy` for
//! continuous actions): a Gaussian policy with a tanh-MLP mean and a state-independent
//! log standard deviation, a separate tanh-MLP value, GAE advantages over a rollout,
//! and the saved policy with its frozen observation normalization.

use super::nets::{self, Act, Mlp, MlpInit};
use super::policy::{Output, Policy};
use super::rollout::{gae, Collector, Rollout};
use tch::nn;
use tch::{Device, Kind, Tensor};

/// Gaussian policy (tanh MLP mean, state-independent log std) and a separate value MLP.
pub struct ActorCritic {
    pub vs: nn::VarStore,
    pub pi: Mlp,
    pub log_std: Tensor,
    pub vf: Mlp,
}

impl ActorCritic {
    pub fn new(device: Device, od: i64, ad: i64, hidden: &[i64], log_std_init: f64) -> ActorCritic {
        let vs = nn::VarStore::new(device);
        let mut pi_sizes = vec![od];
        pi_sizes.extend(hidden);
        let mut vf_sizes = pi_sizes.clone();
        pi_sizes.push(ad);
        vf_sizes.push(1);
        // SB3's orthogonal initialization: gain 0.01 on the policy output, 1 on the value.
        let pi = Mlp::new(&(vs.root() / "pi"), &pi_sizes, Act::Tanh, false, MlpInit::Orthogonal { out_gain: 0.01 });
        let vf = Mlp::new(&(vs.root() / "vf"), &vf_sizes, Act::Tanh, false, MlpInit::Orthogonal { out_gain: 1.0 });
        let log_std = vs.root().var("log_std", &[ad], nn::Init::Const(log_std_init));
        ActorCritic { vs, pi, log_std, vf }
    }

    /// The policy mean network on the host, for rollouts and the saved policy.
    pub fn host_policy(&self, low: &[f64], high: &[f64]) -> Policy {
        Policy::from_export(self.pi.export(), Act::Tanh, Output::Clipped, low, high)
    }

    /// The policy's parameters: mean network, then log std.
    pub fn policy_params(&self) -> Vec<Tensor> {
        let mut p = self.pi.params();
        p.push(self.log_std.shallow_clone());
        p
    }

    pub fn std(&self) -> Vec<f32> {
        nets::to_vec(&self.log_std.exp())
    }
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
    let (adv, ret) = gae(&r.rew, &values, &next, &r.end, gamma as f32, lambda as f32);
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
