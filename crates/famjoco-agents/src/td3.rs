//! Twin Delayed DDPG (Fujimoto et al. 2018), top to bottom: hyper-parameters,
//! networks, the update, the training loop. Follows CleanRL's `td3_continuous_action.py`
//! and Stable-Baselines3's `TD3`: twin Q networks, target policy smoothing (clipped
//! Gaussian noise on the target action), delayed actor and target updates, Gaussian
//! exploration noise.
//!
//! Actions live in [−1, 1] inside the agent and are mapped affinely onto the
//! actuators' control range when stepping the environment.

use super::buffer::{Batch, OffPolicy, Replay};
use super::checkpoint::{Checkpoint, CheckpointError};
use super::nets::{self, finite, polyak_flat, Act, Adam, FlatParams, LinearInit, Mlp, TwinQ};
use super::param::{self, ParamError};
use super::policy::{Output, Policy, UnitBox};
use super::registry::{Actions, Algorithm};
use super::training::{Driver, Loop, Resumable};
use super::{AgentError, Trained};
use famjoco_sim::rng::SeededRng;
use famjoco_sim::tasks::Env;
use rand::Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};
use tch::nn;
use tch::{Device, Kind, Tensor};

/// TD3 hyper-parameters. Defaults are CleanRL's / SB3's for MuJoCo.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    /// Hidden layer sizes of the actor and of each Q network.
    pub hidden: Vec<i64>,
    /// Adam learning rate of actor and critics.
    pub lr: f64,
    pub buffer_size: usize,
    /// Uniform-random actions for this many steps before the first update.
    pub learning_starts: u64,
    pub batch_size: usize,
    pub tau: f64,
    pub gamma: f64,
    /// Actor and target updates happen every `policy_delay` critic updates.
    pub policy_delay: u64,
    /// Standard deviation of the exploration noise (fraction of the half-range).
    pub exploration_noise: f64,
    /// Target policy smoothing: noise standard deviation and its clip.
    pub target_noise: f64,
    pub noise_clip: f64,
    /// Loss scalars are reported every this many updates.
    pub log_every: u64,
    /// Network initialization: `torch` (PyTorch's `nn.Linear`, what SB3 and CleanRL
    /// start from; the default) or `tch` (tch's default); see `nets::LinearInit`.
    pub init: LinearInit,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            hidden: vec![256, 256],
            lr: 3e-4,
            buffer_size: 1_000_000,
            learning_starts: 25_000,
            batch_size: 256,
            tau: 0.005,
            gamma: 0.99,
            policy_delay: 2,
            exploration_noise: 0.1,
            target_noise: 0.2,
            noise_clip: 0.5,
            log_every: 1000,
            init: LinearInit::Torch,
        }
    }
}

/// Twin Delayed DDPG, as the registry lists it.
pub struct Td3;

impl Algorithm for Td3 {
    const NAME: &'static str = "td3";
    const ABOUT: &'static str = "Twin Delayed DDPG (CleanRL's and Stable-Baselines3's TD3 for MuJoCo)";
    const ACTIONS: Actions = Actions::Continuous;
    type Config = Config;
    fn train(c: &Config, env: &mut Env, driver: &mut Driver<'_>) -> Result<Trained, AgentError> {
        train(c, env, driver)
    }
}

impl super::registry::Config for Config {
    fn validate(&self) -> Result<(), ParamError> {
        param::hidden(&self.hidden)?;
        param::positive("lr", self.lr)?;
        param::unit_interval("tau", self.tau)?;
        param::unit_interval("gamma", self.gamma)?;
        param::count("batch_size", self.batch_size, 1, param::MAX_BATCH)?;
        param::count("buffer_size", self.buffer_size, 1, param::MAX_BUFFER)?;
        param::count("policy_delay", self.policy_delay, 1, param::MAX_COUNT)?;
        param::count("log_every", self.log_every, 1, u64::MAX)?;
        param::non_negative("exploration_noise", self.exploration_noise)?;
        param::non_negative("target_noise", self.target_noise)?;
        param::non_negative("noise_clip", self.noise_clip)
    }
}

// ---------------------------------------------------------------- networks

/// Deterministic actor μ(s) ∈ [−1, 1] (tanh output).
struct Actor {
    vs: nn::VarStore,
    net: Mlp,
}

impl Actor {
    fn new(device: Device, od: i64, ad: i64, c: &Config) -> Actor {
        let vs = nn::VarStore::new(device);
        let mut sizes = vec![od];
        sizes.extend(&c.hidden);
        sizes.push(ad);
        let net = Mlp::new(&(vs.root() / "mu"), &sizes, Act::Relu, false, c.init.mlp());
        Actor { vs, net }
    }
    fn mu(&self, obs: &Tensor) -> Tensor {
        self.net.forward(obs).tanh()
    }
}

/// Target policy smoothing: μ'(s') plus noise clipped to ±`noise_clip`, clipped back
/// into the action box [−1, 1]. `noise` is the unclipped Gaussian sample.
pub fn smoothed_target_action(mu_next: &Tensor, noise: &Tensor, noise_clip: f64) -> Tensor {
    (mu_next + noise.clamp(-noise_clip, noise_clip)).clamp(-1.0, 1.0)
}

/// The clipped double-Q target r + γ·(1 − term)·min(Q₁′, Q₂′), `[B, 1]`: a terminated
/// transition's target is its reward alone.
pub fn clipped_double_q_target(rew: &Tensor, term: &Tensor, t1: &Tensor, t2: &Tensor, gamma: f64) -> Tensor {
    rew + (1.0 - term) * gamma * t1.minimum(t2)
}

// ---------------------------------------------------------------- update

struct Agent<'a> {
    c: &'a Config,
    actor: Actor,
    actor_target: Actor,
    actor_opt: Adam,
    actor_target_flat: FlatParams,
    critic: TwinQ,
    critic_target: TwinQ,
    critic_opt: Adam,
    critic_target_flat: FlatParams,
    last_actor_loss: f64,
}

impl<'a> Agent<'a> {
    fn new(c: &'a Config, device: Device, od: i64, ad: i64) -> Result<Agent<'a>, AgentError> {
        let actor = Actor::new(device, od, ad, c);
        let mut actor_target = Actor::new(device, od, ad, c);
        actor_target.vs.copy(&actor.vs)?;
        nets::set_trainable(&actor_target.vs, false);
        let critic = TwinQ::new(device, od, ad, &c.hidden, c.init.mlp());
        let mut critic_target = TwinQ::new(device, od, ad, &c.hidden, c.init.mlp());
        critic_target.vs.copy(&critic.vs)?;
        nets::set_trainable(&critic_target.vs, false);
        // Same parameter order in source and target buffers: polyak averaging is one lerp.
        let actor_opt = Adam::new(FlatParams::new(actor.net.params()), c.lr);
        let actor_target_flat = FlatParams::new(actor_target.net.params());
        let critic_opt = Adam::new(FlatParams::new(critic.params()), c.lr);
        let critic_target_flat = FlatParams::new(critic_target.params());
        Ok(Agent {
            c,
            actor,
            actor_target,
            actor_opt,
            actor_target_flat,
            critic,
            critic_target,
            critic_opt,
            critic_target_flat,
            last_actor_loss: f64::NAN,
        })
    }

    /// One critic update, and every `policy_delay`-th update the actor and the targets.
    fn update(&mut self, b: &Batch, n_update: u64, step: u64, rng: &mut SeededRng) -> Result<(f64, f64), AgentError> {
        let c = self.c;
        let noise = nets::standard_normal(rng, &b.act.size(), b.act.device()) * c.target_noise;
        let y = tch::no_grad(|| {
            let a2 = smoothed_target_action(&self.actor_target.mu(&b.next), &noise, c.noise_clip);
            let (t1, t2) = self.critic_target.q(&b.next, &a2);
            clipped_double_q_target(&b.rew, &b.term, &t1, &t2, c.gamma)
        });
        let (q1, q2) = self.critic.q(&b.obs, &b.act);
        let critic_loss = q1.mse_loss(&y, tch::Reduction::Mean) + q2.mse_loss(&y, tch::Reduction::Mean);
        self.critic_opt.minimize(&critic_loss, false, None);
        let critic_v = finite("critic loss", step, &critic_loss)?;

        if n_update.is_multiple_of(c.policy_delay) {
            // Only the actor's gradients are computed through Q1.
            let actor_loss = -self.critic.q1(&b.obs, &self.actor.mu(&b.obs)).mean(Kind::Float);
            self.actor_opt.minimize(&actor_loss, false, None);
            self.last_actor_loss = finite("actor loss", step, &actor_loss)?;
            polyak_flat(&self.critic_target_flat, &self.critic_opt.p, c.tau);
            polyak_flat(&self.actor_target_flat, &self.actor_opt.p, c.tau);
        }
        Ok((critic_v, self.last_actor_loss))
    }

    fn mu(&self, obs: &[f32], out: &mut [f32]) {
        let a = tch::no_grad(|| self.actor.mu(&nets::rows(obs, obs.len(), self.actor.vs.device())));
        out.copy_from_slice(&nets::to_vec(&a));
    }

}

// ---------------------------------------------------------------- training loop

impl Resumable for Agent<'_> {
    /// Networks, targets and optimizers, for a checkpoint.
    fn save(&self, ck: &mut Checkpoint) {
        ck.put_store("actor", &self.actor.vs);
        ck.put_store("actor_target", &self.actor_target.vs);
        ck.put_store("critic", &self.critic.vs);
        ck.put_store("critic_target", &self.critic_target.vs);
        ck.put_adam("actor_opt", &self.actor_opt);
        ck.put_adam("critic_opt", &self.critic_opt);
        ck.put_f64s("last_actor_loss", &[self.last_actor_loss]);
    }

    fn load(&mut self, ck: &Checkpoint) -> Result<(), CheckpointError> {
        ck.load_store("actor", &self.actor.vs)?;
        ck.load_store("actor_target", &self.actor_target.vs)?;
        ck.load_store("critic", &self.critic.vs)?;
        ck.load_store("critic_target", &self.critic_target.vs)?;
        ck.load_adam("actor_opt", &mut self.actor_opt)?;
        ck.load_adam("critic_opt", &mut self.critic_opt)?;
        self.last_actor_loss = ck.f64s("last_actor_loss")?[0];
        Ok(())
    }
}

/// Everything TD3 carries from one env-step to the next.
type State<'a> = OffPolicy<Agent<'a>>;

fn train(c: &Config, env: &mut Env, d: &mut Driver<'_>) -> Result<Trained, AgentError> {
    let spec = d.spec;
    let (od, ad, bounds) = (env.obs_dim(), env.act_dim(), UnitBox::of(env));
    let cap = c.buffer_size.min(spec.steps.max(1) as usize);
    let mut s = OffPolicy { agent: Agent::new(c, spec.device, od as i64, ad as i64)?, replay: Replay::new(cap, od, ad), lp: Loop::new(spec.seed ^ 0x7d3, od) };
    env.reset(&mut s.lp.obs);
    let start = d.start(&mut s, env)?;
    let mut next = vec![0f32; od];
    let (mut unit, mut action) = (vec![0f32; ad], vec![0f32; ad]);
    for step in start..spec.steps {
        d.boundary(step, &s, env)?;
        if step < c.learning_starts {
            UnitBox::random(&mut s.lp.rng, &mut unit);
        } else {
            s.agent.mu(&s.lp.obs, &mut unit);
            for u in unit.iter_mut() {
                let n: f32 = s.lp.rng.sample(StandardNormal);
                *u = (*u + n * c.exploration_noise as f32).clamp(-1.0, 1.0);
            }
        }
        bounds.to_env(&unit, &mut action);
        s.replay.collect(env, &mut s.lp, &mut next, (&action, &unit), step, d.observer())?;
        if step + 1 > c.learning_starts {
            let b = s.replay.sample(c.batch_size, &mut s.lp.rng, spec.device);
            s.lp.updates += 1;
            let (cl, al) = s.agent.update(&b, s.lp.updates, step + 1, &mut s.lp.rng)?;
            if s.lp.updates.is_multiple_of(c.log_every) {
                d.observer().scalars(step + 1, &[("loss/critic", cl), ("loss/actor", al)]);
            }
        }
        d.observer().steps(step + 1);
    }
    let State { agent: td3, lp, .. } = s;
    let policy = Policy::from_export(td3.actor.net.export(), Act::Relu, Output::TanhScaled, &bounds.low, &bounds.high);
    let mut state = nets::state("actor", &td3.actor.vs);
    state.extend(nets::state("actor_target", &td3.actor_target.vs));
    state.extend(nets::state("critic", &td3.critic.vs));
    state.extend(nets::state("critic_target", &td3.critic_target.vs));
    Ok(Trained { policy, state, episodes: lp.episodes, env_steps: spec.steps, updates: lp.updates })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clipped_double_q_target_takes_the_smaller_critic_and_stops_at_terminations() {
        let rew = Tensor::from_slice(&[1.0f32, 2.0]).view([2, 1]);
        let term = Tensor::from_slice(&[0.0f32, 1.0]).view([2, 1]);
        let t1 = Tensor::from_slice(&[3.0f32, 9.0]).view([2, 1]);
        let t2 = Tensor::from_slice(&[5.0f32, 9.0]).view([2, 1]);
        // Row 0: 1 + 0.5·min(3, 5) = 2.5; row 1 terminated: 2.
        assert_eq!(nets::to_vec(&clipped_double_q_target(&rew, &term, &t1, &t2, 0.5)), vec![2.5, 2.0]);
    }

    #[test]
    fn target_smoothing_clips_the_noise_then_the_action() {
        let mu = Tensor::from_slice(&[0.0f32, 0.9, -0.95, 0.2]).view([1, 4]);
        let noise = Tensor::from_slice(&[0.7f32, 0.3, -0.2, -0.1]).view([1, 4]);
        let a = nets::to_vec(&smoothed_target_action(&mu, &noise, 0.5));
        // 0 + clip(0.7) = 0.5; 0.9 + 0.3 = 1.2 → 1; −0.95 − 0.2 → −1; 0.2 − 0.1 = 0.1.
        let want = [0.5f32, 1.0, -1.0, 0.1];
        for k in 0..4 {
            assert!((a[k] - want[k]).abs() < 1e-6, "{a:?}");
        }
    }
}
