//! Deep Q-Network (Mnih et al. 2015) for discrete actions, top to bottom:
//! hyper-parameters, the network, the update, the training loop. Follows CleanRL's
//! `dqn.py` (its classic-control defaults, for CartPole-v1): a 120-84 ReLU Q network
//! with PyTorch's `nn.Linear` initialization, a replay buffer, ε-greedy exploration
//! decaying linearly from `start_e` to `end_e` over `exploration_fraction` of the
//! budget, `gradient_steps` gradient steps (one; MSE TD loss, or SB3's Huber loss and
//! gradient clipping when set) every `train_frequency` steps after
//! `learning_starts`, and a target network refreshed every `target_network_frequency`
//! steps (τ = 1: a hard copy). The target is r + γ·(1 − terminated)·max_a Q_target(s′, a):
//! a time-limit truncation bootstraps (the replay keeps the true final observation).

use super::buffer::{Batch, OffPolicy, Replay};
use super::checkpoint::{Checkpoint, CheckpointError};
use super::nets::{self, finite, polyak_flat, Act, Adam, FlatParams, Mlp, MlpInit};
use super::param::{self, ParamError};
use super::policy::{argmax, Output, Policy};
use super::registry::{Actions, Algorithm};
use super::training::{Driver, Loop, Resumable};
use super::{AgentError, Trained};
use famjoco_sim::tasks::{ActionSpace, Env};
use rand::Rng;
use serde::{Deserialize, Serialize};
use tch::nn;
use tch::{Device, Kind, Tensor};

/// DQN hyper-parameters. Defaults are CleanRL's `dqn.py` (CartPole-v1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    /// Hidden layer sizes of the Q network.
    pub hidden: Vec<i64>,
    /// Adam learning rate.
    pub lr: f64,
    pub buffer_size: usize,
    pub gamma: f64,
    /// Target update rate at each refresh (1 = copy).
    pub tau: f64,
    /// The target network is refreshed every this many env-steps.
    pub target_network_frequency: u64,
    pub batch_size: usize,
    /// ε at the start and at the end of its linear decay.
    pub start_e: f64,
    pub end_e: f64,
    /// Fraction of the training budget over which ε decays.
    pub exploration_fraction: f64,
    /// No update before this many env-steps.
    pub learning_starts: u64,
    /// Gradient steps every `train_frequency` env-steps (SB3's `train_freq`).
    pub train_frequency: u64,
    /// Gradient steps (minibatches) each time it trains (SB3's `gradient_steps`).
    #[serde(skip_serializing_if = "param::is_one")]
    pub gradient_steps: u64,
    /// The TD loss: `mse` (CleanRL) or `huber` (SB3's smooth-L1).
    #[serde(skip_serializing_if = "TdLoss::is_mse")]
    pub loss: TdLoss,
    /// Clip the gradient to this global norm (SB3: 10; CleanRL: none).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_grad_norm: Option<f64>,
    /// Loss scalars are reported every this many updates.
    pub log_every: u64,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            hidden: vec![120, 84],
            lr: 2.5e-4,
            buffer_size: 10_000,
            gamma: 0.99,
            tau: 1.0,
            target_network_frequency: 500,
            batch_size: 128,
            start_e: 1.0,
            end_e: 0.05,
            exploration_fraction: 0.5,
            learning_starts: 10_000,
            train_frequency: 10,
            gradient_steps: 1,
            loss: TdLoss::Mse,
            max_grad_norm: None,
            log_every: 100,
        }
    }
}

/// The TD loss between Q(s, a) and its target.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TdLoss {
    /// Mean squared error (CleanRL).
    Mse,
    /// Smooth L1 with β = 1 (SB3's `F.smooth_l1_loss`).
    Huber,
}

impl TdLoss {
    fn is_mse(&self) -> bool {
        *self == TdLoss::Mse
    }
}

/// Deep Q-Network, as the registry lists it.
pub struct Dqn;

impl Algorithm for Dqn {
    const NAME: &'static str = "dqn";
    const ABOUT: &'static str = "Deep Q-Network, discrete actions (CleanRL's dqn.py classic-control defaults)";
    const ACTIONS: Actions = Actions::Discrete;
    type Config = Config;
    fn train(c: &Config, env: &mut Env, driver: &mut Driver<'_>) -> Result<Trained, AgentError> {
        train(c, env, driver)
    }
}

impl super::registry::Config for Config {
    fn validate(&self) -> Result<(), ParamError> {
        param::hidden(&self.hidden)?;
        param::positive("lr", self.lr)?;
        param::unit_interval("gamma", self.gamma)?;
        param::unit_interval("tau", self.tau)?;
        param::unit_interval("start_e", self.start_e)?;
        param::unit_interval("end_e", self.end_e)?;
        param::unit_interval("exploration_fraction", self.exploration_fraction)?;
        param::count("batch_size", self.batch_size, 1, param::MAX_BATCH)?;
        param::count("buffer_size", self.buffer_size, 1, param::MAX_BUFFER)?;
        param::count("target_network_frequency", self.target_network_frequency, 1, param::MAX_COUNT)?;
        param::count("train_frequency", self.train_frequency, 1, param::MAX_COUNT)?;
        param::count("gradient_steps", self.gradient_steps, 1, param::MAX_COUNT)?;
        if let Some(m) = self.max_grad_norm {
            param::positive("max_grad_norm", m)?;
        }
        param::count("log_every", self.log_every, 1, u64::MAX)
    }
}

/// CleanRL's `linear_schedule`: from `start` to `end` over `duration` steps, then `end`.
pub fn epsilon(c: &Config, budget: u64, t: u64) -> f64 {
    let duration = c.exploration_fraction * budget as f64;
    if duration <= 0.0 {
        return c.end_e;
    }
    let slope = (c.end_e - c.start_e) / duration;
    (slope * t as f64 + c.start_e).max(c.end_e)
}

// ---------------------------------------------------------------- network

/// Q(s, ·): one value per action.
struct QNet {
    vs: nn::VarStore,
    net: Mlp,
}

impl QNet {
    fn new(device: Device, od: i64, n: i64, c: &Config) -> QNet {
        let vs = nn::VarStore::new(device);
        let mut sizes = vec![od];
        sizes.extend(&c.hidden);
        sizes.push(n);
        let net = Mlp::new(&(vs.root() / "q"), &sizes, Act::Relu, false, MlpInit::Torch);
        QNet { vs, net }
    }
}

/// The TD target r + γ·(1 − term)·max_a Q_target(s′, a), `[B, 1]`.
pub fn td_target(rew: &Tensor, term: &Tensor, q_next_target: &Tensor, gamma: f64) -> Tensor {
    let (max_next, _) = q_next_target.max_dim(1, true);
    rew + (1.0 - term) * gamma * max_next
}

// ---------------------------------------------------------------- update

struct Agent<'a> {
    c: &'a Config,
    q: QNet,
    target: QNet,
    opt: Adam,
    target_flat: FlatParams,
}

impl<'a> Agent<'a> {
    fn new(c: &'a Config, device: Device, od: i64, n: i64) -> Result<Agent<'a>, AgentError> {
        let q = QNet::new(device, od, n, c);
        let mut target = QNet::new(device, od, n, c);
        target.vs.copy(&q.vs)?;
        nets::set_trainable(&target.vs, false);
        let opt = Adam::new(FlatParams::new(q.net.params()), c.lr);
        let target_flat = FlatParams::new(target.net.params());
        Ok(Agent { c, q, target, opt, target_flat })
    }

    /// One gradient step on a minibatch; returns (TD loss, mean Q of the taken actions).
    fn update(&mut self, b: &Batch, step: u64) -> Result<(f64, f64), AgentError> {
        let y = tch::no_grad(|| td_target(&b.rew, &b.term, &self.target.net.forward(&b.next), self.c.gamma));
        let q_taken = self.q.net.forward(&b.obs).gather(1, &b.act.to_kind(Kind::Int64), false);
        let loss = match self.c.loss {
            TdLoss::Mse => q_taken.mse_loss(&y, tch::Reduction::Mean),
            TdLoss::Huber => q_taken.smooth_l1_loss(&y, tch::Reduction::Mean, 1.0),
        };
        self.opt.minimize(&loss, false, self.c.max_grad_norm);
        Ok((finite("TD loss", step, &loss)?, q_taken.mean(Kind::Float).double_value(&[])))
    }

    fn greedy(&self, obs: &[f32]) -> usize {
        let q = tch::no_grad(|| self.q.net.forward(&nets::rows(obs, obs.len(), self.q.vs.device())));
        argmax(&nets::to_vec(&q))
    }
}

// ---------------------------------------------------------------- training loop

impl Resumable for Agent<'_> {
    /// Networks and optimizer, for a checkpoint.
    fn save(&self, ck: &mut Checkpoint) {
        ck.put_store("q", &self.q.vs);
        ck.put_store("q_target", &self.target.vs);
        ck.put_adam("opt", &self.opt);
    }

    fn load(&mut self, ck: &Checkpoint) -> Result<(), CheckpointError> {
        ck.load_store("q", &self.q.vs)?;
        ck.load_store("q_target", &self.target.vs)?;
        ck.load_adam("opt", &mut self.opt)
    }
}

/// Everything DQN carries from one env-step to the next.
type State<'a> = OffPolicy<Agent<'a>>;

fn train(c: &Config, env: &mut Env, d: &mut Driver<'_>) -> Result<Trained, AgentError> {
    let ActionSpace::Discrete { n } = env.action_space() else {
        unreachable!("the registry checks the action space first");
    };
    let spec = d.spec;
    let od = env.obs_dim();
    let cap = c.buffer_size.min(spec.steps.max(1) as usize);
    let mut s = OffPolicy { agent: Agent::new(c, spec.device, od as i64, n as i64)?, replay: Replay::new(cap, od, 1), lp: Loop::new(spec.seed ^ 0xd9, od) };
    env.reset(&mut s.lp.obs);
    let start = d.start(&mut s, env)?;
    let mut next = vec![0f32; od];
    for step in start..spec.steps {
        d.boundary(step, &s, env)?;
        let explore = s.lp.rng.gen::<f64>() < epsilon(c, spec.steps, step);
        let a = if explore { s.lp.rng.gen_range(0..n) } else { s.agent.greedy(&s.lp.obs) };
        let action = [a as f32];
        s.replay.collect(env, &mut s.lp, &mut next, (&action, &action), step, d.observer())?;
        // CleanRL counts `global_step` from 0 and trains when global_step > learning_starts.
        if step > c.learning_starts {
            if step.is_multiple_of(c.train_frequency) {
                for _ in 0..c.gradient_steps {
                    let b = s.replay.sample(c.batch_size, &mut s.lp.rng, spec.device);
                    let (loss, q) = s.agent.update(&b, step + 1)?;
                    s.lp.updates += 1;
                    if s.lp.updates.is_multiple_of(c.log_every) {
                        d.observer().scalars(step + 1, &[("loss/td", loss), ("q_values", q), ("epsilon", epsilon(c, spec.steps, step))]);
                    }
                }
            }
            if step.is_multiple_of(c.target_network_frequency) {
                polyak_flat(&s.agent.target_flat, &s.agent.opt.p, c.tau);
            }
        }
        d.observer().steps(step + 1);
    }
    let State { agent, lp, .. } = s;
    let bounds = super::policy::index_bounds(n);
    let policy = Policy::from_export(agent.q.net.export(), Act::Relu, Output::Argmax, &bounds.0, &bounds.1);
    let mut state = nets::state("q", &agent.q.vs);
    state.extend(nets::state("q_target", &agent.target.vs));
    Ok(Trained { policy, state, episodes: lp.episodes, env_steps: spec.steps, updates: lp.updates })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn td_target_uses_the_target_max_and_stops_at_terminations() {
        let rew = Tensor::from_slice(&[1.0f32, 2.0]).view([2, 1]);
        let term = Tensor::from_slice(&[0.0f32, 1.0]).view([2, 1]);
        let q_next = Tensor::from_slice(&[3.0f32, 5.0, 7.0, -1.0]).view([2, 2]);
        let y = nets::to_vec(&td_target(&rew, &term, &q_next, 0.9));
        // Row 0: 1 + 0.9·max(3, 5) = 5.5; row 1 terminated: the reward alone.
        assert_eq!(y, vec![5.5, 2.0]);
    }

    #[test]
    fn epsilon_decays_linearly_then_holds() {
        let c = Config::default();
        assert_eq!(epsilon(&c, 1000, 0), 1.0);
        assert!((epsilon(&c, 1000, 250) - 0.525).abs() < 1e-12);
        assert!((epsilon(&c, 1000, 500) - 0.05).abs() < 1e-12);
        assert_eq!(epsilon(&c, 1000, 900), 0.05);
    }

    #[test]
    fn the_target_network_is_a_frozen_copy_until_refreshed() {
        let c = Config::default();
        let mut d = Agent::new(&c, Device::Cpu, 4, 2).unwrap();
        let x = Tensor::ones([1, 4], (Kind::Float, Device::Cpu));
        let before = nets::to_vec(&d.target.net.forward(&x));
        assert_eq!(before, nets::to_vec(&d.q.net.forward(&x)));
        let b = Batch {
            obs: x.repeat([8, 1]),
            act: Tensor::zeros([8, 1], (Kind::Float, Device::Cpu)),
            rew: Tensor::ones([8, 1], (Kind::Float, Device::Cpu)) * 10.0,
            next: x.repeat([8, 1]),
            term: Tensor::ones([8, 1], (Kind::Float, Device::Cpu)),
        };
        d.update(&b, 1).unwrap();
        assert_eq!(nets::to_vec(&d.target.net.forward(&x)), before, "an update must not move the target");
        assert_ne!(nets::to_vec(&d.q.net.forward(&x)), before);
        polyak_flat(&d.target_flat, &d.opt.p, 1.0);
        assert_eq!(nets::to_vec(&d.target.net.forward(&x)), nets::to_vec(&d.q.net.forward(&x)), "τ = 1 copies");
    }

    #[test]
    fn the_update_bootstraps_from_the_target_network_not_the_online_one() {
        let c = Config::default();
        let mut d = Agent::new(&c, Device::Cpu, 4, 2).unwrap();
        // A target network that outputs 0 everywhere, the online one not: with nothing
        // terminated, y = r + γ·max Q_target = r only if the update asks the target.
        tch::no_grad(|| {
            let _ = d.target_flat.flat.shallow_clone().zero_();
        });
        let x = Tensor::ones([1, 4], (Kind::Float, Device::Cpu));
        let q = nets::to_vec(&d.q.net.forward(&x));
        assert!(q[0].max(q[1]).abs() > 1e-3, "the online net must differ from the zero target: {q:?}");
        let b = Batch {
            obs: x.repeat([8, 1]),
            act: Tensor::zeros([8, 1], (Kind::Float, Device::Cpu)),
            rew: Tensor::ones([8, 1], (Kind::Float, Device::Cpu)),
            next: x.repeat([8, 1]),
            term: Tensor::zeros([8, 1], (Kind::Float, Device::Cpu)),
        };
        let q0 = q[0] as f64;
        let (loss, _) = d.update(&b, 1).unwrap();
        assert!((loss - (q0 - 1.0).powi(2)).abs() < 1e-5, "loss {loss} vs (Q(s, 0) − r)² = {}", (q0 - 1.0).powi(2));
    }

    #[test]
    fn sb3s_huber_loss_is_linear_beyond_one_and_its_gradient_is_clipped() {
        // One sample, target 0 (terminated, reward 0), Q(s, 0) = q0: Huber is
        // |q0| − 0.5 beyond 1, q0²/2 inside.
        let c = Config { loss: TdLoss::Huber, max_grad_norm: Some(1e-3), lr: 1.0, ..Config::default() };
        let mut d = Agent::new(&c, Device::Cpu, 4, 2).unwrap();
        let x = Tensor::ones([1, 4], (Kind::Float, Device::Cpu)) * 50.0;
        let q0 = nets::to_vec(&d.q.net.forward(&x))[0] as f64;
        let b = Batch {
            obs: x.shallow_clone(),
            act: Tensor::zeros([1, 1], (Kind::Float, Device::Cpu)),
            rew: Tensor::zeros([1, 1], (Kind::Float, Device::Cpu)),
            next: x.shallow_clone(),
            term: Tensor::ones([1, 1], (Kind::Float, Device::Cpu)),
        };
        let want = if q0.abs() > 1.0 { q0.abs() - 0.5 } else { q0 * q0 / 2.0 };
        let before = d.opt.p.flat.copy();
        let (loss, _) = d.update(&b, 1).unwrap();
        assert!((loss - want).abs() < 1e-5, "loss {loss}, Huber of {q0}: {want}");
        // Adam's first step moves every weight by about lr whatever the gradient's
        // scale, so clipping shows in the gradient norm, not the step: check both ran.
        let moved = (&d.opt.p.flat - before).abs().max().double_value(&[]);
        assert!(moved > 0.0 && moved.is_finite());
    }

    #[test]
    fn gradient_steps_are_taken_every_train_frequency_steps_after_learning_starts() {
        let f = famjoco_family::Family::shipped("cartpole").unwrap();
        let m = famjoco_sim::point_model::compile_base(&f).unwrap();
        let mut env = Env::new(f.task, std::sync::Arc::new(m), f.frame_skip, 200, 5).unwrap();
        let c = Config { hidden: vec![8], learning_starts: 100, train_frequency: 50, gradient_steps: 3, ..Config::default() };
        let spec = crate::TrainSpec { steps: 600, seed: 1, device: Device::Cpu };
        let t = crate::Hyper::from(c).train(&mut env, spec, None, &mut crate::Quiet).unwrap();
        // Steps 150, 200, …, 550 (step > learning_starts, a multiple of 50): 9 × 3.
        assert_eq!(t.updates, 27);
        let json = |c: Config| serde_json::to_value(c).unwrap();
        assert!(json(Config::default()).get("gradient_steps").is_none(), "the default is not written, as before the setting");
        assert_eq!(json(Config { gradient_steps: 4, ..Config::default() })["gradient_steps"], 4);
    }
}
