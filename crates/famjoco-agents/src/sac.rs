//! Soft Actor-Critic (Haarnoja et al. 2018, with the automatic temperature of the
//! "SAC and applications" version), written top to bottom: hyper-parameters, networks,
//! the update, the training loop. Follows Stable-Baselines3's `SAC` (and CleanRL's
//! `sac_continuous_action.py`): twin Q networks with polyak-averaged targets, a
//! tanh-squashed Gaussian actor, the temperature tuned towards an entropy of −|A|.
//!
//! Actions live in [−1, 1] inside the agent (replay, critics) and are mapped affinely
//! onto the actuators' control range when stepping the environment.

use super::buffer::{Batch, OffPolicy, Replay};
use super::checkpoint::{Checkpoint, CheckpointError};
use super::nets::{self, finite, linear_params, polyak_flat, Act, Adam, FlatParams, LinearInit, Mlp, TwinQ};
use super::param::{self, ParamError};
use super::policy::{Output, Policy, UnitBox};
use super::registry::{Actions, Algorithm};
use super::training::{Driver, Loop, Resumable};
use super::{AgentError, Trained};
use famjoco_sim::rng::SeededRng;
use famjoco_sim::tasks::Env;

use serde::{Deserialize, Serialize};
use tch::nn::{self, Module};
use tch::{Device, Kind, Tensor};

/// SAC hyper-parameters. Defaults are Stable-Baselines3's `SAC` for MuJoCo (with
/// CleanRL's 5 000 learning starts).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    /// Hidden layer sizes of the actor and of each Q network.
    pub hidden: Vec<i64>,
    /// Adam learning rate of actor, critics and temperature.
    pub lr: f64,
    /// Replay capacity (transitions).
    pub buffer_size: usize,
    /// Uniform-random actions for this many steps before the first update.
    pub learning_starts: u64,
    pub batch_size: usize,
    /// Polyak coefficient of the target critics.
    pub tau: f64,
    pub gamma: f64,
    /// Environment steps between update phases, and updates per phase.
    pub train_freq: u64,
    pub gradient_steps: u64,
    /// Fixed temperature α; when absent, α is learned (initial value `alpha_init`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub alpha: Option<f64>,
    pub alpha_init: f64,
    /// Entropy target of the learned temperature; when absent, −|A|.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub target_entropy: Option<f64>,
    /// Clamp of the actor's log standard deviation (SB3: [−20, 2]).
    pub log_std_min: f64,
    pub log_std_max: f64,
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
            learning_starts: 5_000,
            batch_size: 256,
            tau: 0.005,
            gamma: 0.99,
            train_freq: 1,
            gradient_steps: 1,
            alpha: None,
            alpha_init: 1.0,
            target_entropy: None,
            log_std_min: -20.0,
            log_std_max: 2.0,
            log_every: 1000,
            init: LinearInit::Torch,
        }
    }
}

/// Soft Actor-Critic, as the registry lists it.
pub struct Sac;

impl Algorithm for Sac {
    const NAME: &'static str = "sac";
    const ABOUT: &'static str = "Soft Actor-Critic with automatic temperature (Stable-Baselines3's SAC for MuJoCo)";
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
        param::count("train_freq", self.train_freq, 1, param::MAX_COUNT)?;
        param::count("gradient_steps", self.gradient_steps, 0, param::MAX_COUNT)?;
        param::finite("log_std_min", self.log_std_min)?;
        param::finite("log_std_max", self.log_std_max)?;
        param::below(("log_std_min", self.log_std_min), ("log_std_max", self.log_std_max))?;
        param::count("log_every", self.log_every, 1, u64::MAX)?;
        if let Some(a) = self.alpha {
            param::non_negative("alpha", a)?;
        }
        param::positive("alpha_init", self.alpha_init)
    }
}

// ---------------------------------------------------------------- networks

/// Gaussian actor: a ReLU trunk, then mean and log-std heads.
struct Actor {
    trunk: Mlp,
    mean: nn::Linear,
    log_std: nn::Linear,
    log_std_min: f64,
    log_std_max: f64,
}

impl Actor {
    fn new(p: &nn::Path, od: i64, ad: i64, c: &Config) -> Actor {
        let mut sizes = vec![od];
        sizes.extend(&c.hidden);
        let h = *c.hidden.last().unwrap();
        Actor {
            trunk: Mlp::new(&(p / "trunk"), &sizes, Act::Relu, true, c.init.mlp()),
            mean: c.init.linear(p / "mean", h, ad),
            log_std: c.init.linear(p / "log_std", h, ad),
            log_std_min: c.log_std_min,
            log_std_max: c.log_std_max,
        }
    }

    /// (mean, log std) of the pre-squash Gaussian.
    fn dist(&self, obs: &Tensor) -> (Tensor, Tensor) {
        let h = self.trunk.forward(obs);
        (self.mean.forward(&h), self.log_std.forward(&h).clamp(self.log_std_min, self.log_std_max))
    }

    /// A reparameterized sample in [−1, 1] and its log-probability (the noise from the
    /// host generator).
    fn sample(&self, obs: &Tensor, rng: &mut SeededRng) -> (Tensor, Tensor) {
        let (mean, log_std) = self.dist(obs);
        let eps = nets::standard_normal(rng, &mean.size(), mean.device());
        squashed_gaussian(&mean, &log_std, &eps)
    }

    fn params(&self) -> Vec<Tensor> {
        let mut p = self.trunk.params();
        p.extend(linear_params(&self.mean));
        p.extend(linear_params(&self.log_std));
        p
    }

    /// The deterministic policy (tanh of the mean) for evaluation and saving.
    fn export(&self, low: &[f64], high: &[f64]) -> Policy {
        let mut ex = self.trunk.export();
        let (out, inp) = self.mean.ws.size2().unwrap();
        ex.push((nets::to_vec(&self.mean.ws), nets::to_vec(self.mean.bs.as_ref().unwrap()), out as usize, inp as usize));
        Policy::from_export(ex, Act::Relu, Output::TanhScaled, low, high)
    }
}

/// a = tanh(u), u = mean + std·eps, and log π(a) = log N(u; mean, std) − Σ log(1 − tanh²u),
/// the change of variables of the squashing. log(1 − tanh²u) is computed in the stable
/// form 2(log 2 − u − softplus(−2u)) instead of SB3's log(1 − a² + 1e-6).
pub fn squashed_gaussian(mean: &Tensor, log_std: &Tensor, eps: &Tensor) -> (Tensor, Tensor) {
    let u = mean + log_std.exp() * eps;
    let log_normal = (eps.square() * -0.5) - log_std - 0.5 * (2.0 * std::f64::consts::PI).ln();
    let log_det = (std::f64::consts::LN_2 - &u - (&u * -2.0).softplus()) * 2.0;
    let logp = (log_normal - log_det).sum_dim_intlist(-1, true, Kind::Float);
    (u.tanh(), logp)
}

/// The soft Bellman target r + γ·(1 − term)·(min(Q₁′, Q₂′) − α·log π(a′|s′)), `[B, 1]`:
/// a terminated transition's target is its reward alone.
pub fn soft_target(rew: &Tensor, term: &Tensor, t1: &Tensor, t2: &Tensor, logp_next: &Tensor, alpha: &Tensor, gamma: f64) -> Tensor {
    rew + (1.0 - term) * gamma * (t1.minimum(t2) - alpha * logp_next)
}

/// The temperature loss −log α·(log π + H̄) averaged over the batch (SB3's form): its
/// gradient raises α when the policy's entropy −log π is below the target H̄.
pub fn temperature_loss(log_alpha: &Tensor, logp: &Tensor, target_entropy: f64) -> Tensor {
    -(log_alpha * (logp.detach() + target_entropy)).mean(Kind::Float)
}

// ---------------------------------------------------------------- update

struct Agent<'a> {
    c: &'a Config,
    actor_vs: nn::VarStore,
    actor: Actor,
    actor_opt: Adam,
    critic: TwinQ,
    target: TwinQ,
    critic_opt: Adam,
    target_flat: FlatParams,
    log_alpha: Tensor,
    alpha_opt: Option<Adam>,
    _alpha_vs: nn::VarStore,
    target_entropy: f64,
}

/// Scalars of one update.
struct Losses {
    critic: f64,
    actor: f64,
    alpha: f64,
    entropy: f64,
}

impl<'a> Agent<'a> {
    fn new(c: &'a Config, device: Device, od: i64, ad: i64) -> Result<Agent<'a>, AgentError> {
        let actor_vs = nn::VarStore::new(device);
        let actor = Actor::new(&actor_vs.root(), od, ad, c);
        let actor_opt = Adam::new(FlatParams::new(actor.params()), c.lr);
        let critic = TwinQ::new(device, od, ad, &c.hidden, c.init.mlp());
        let mut target = TwinQ::new(device, od, ad, &c.hidden, c.init.mlp());
        target.vs.copy(&critic.vs)?;
        nets::set_trainable(&target.vs, false);
        // Same parameter order in both flat buffers, so polyak averaging is one lerp.
        let critic_opt = Adam::new(FlatParams::new(critic.params()), c.lr);
        let target_flat = FlatParams::new(target.params());
        let alpha_vs = nn::VarStore::new(device);
        let init = c.alpha.unwrap_or(c.alpha_init).max(1e-12).ln();
        let log_alpha = alpha_vs.root().var("log_alpha", &[1], nn::Init::Const(init));
        let alpha_opt = match c.alpha {
            None => Some(Adam::new(FlatParams::new(vec![log_alpha.shallow_clone()]), c.lr)),
            Some(_) => None,
        };
        Ok(Agent {
            c,
            actor_vs,
            actor,
            actor_opt,
            critic,
            target,
            critic_opt,
            target_flat,
            log_alpha,
            alpha_opt,
            _alpha_vs: alpha_vs,
            target_entropy: c.target_entropy.unwrap_or(-(ad as f64)),
        })
    }

    /// One gradient step on a minibatch (the order of SB3's `SAC.train`).
    fn update(&mut self, b: &Batch, step: u64, rng: &mut SeededRng) -> Result<Losses, AgentError> {
        let c = self.c;
        // The actor's sample on the current states serves the temperature and actor losses.
        let (a_pi, logp_pi) = self.actor.sample(&b.obs, rng);
        let alpha = self.log_alpha.detach().exp();
        let mut alpha_loss_v = 0.0;
        if let Some(opt) = &mut self.alpha_opt {
            let alpha_loss = temperature_loss(&self.log_alpha, &logp_pi, self.target_entropy);
            opt.minimize(&alpha_loss, false, None);
            alpha_loss_v = finite("temperature loss", step, &alpha_loss)?;
        }

        // Soft Bellman target; bootstrap unless the episode terminated.
        let y = tch::no_grad(|| {
            let (a2, logp2) = self.actor.sample(&b.next, rng);
            let (t1, t2) = self.target.q(&b.next, &a2);
            soft_target(&b.rew, &b.term, &t1, &t2, &logp2, &alpha, c.gamma)
        });
        let (q1, q2) = self.critic.q(&b.obs, &b.act);
        let critic_loss = (q1.mse_loss(&y, tch::Reduction::Mean) + q2.mse_loss(&y, tch::Reduction::Mean)) * 0.5;
        self.critic_opt.minimize(&critic_loss, false, None);
        let critic_v = finite("critic loss", step, &critic_loss)?;

        // Actor: maximize min Q − α log π through the reparameterized sample. Only the
        // actor's gradients are computed; the critics' weights get none from this loss.
        let (p1, p2) = self.critic.q(&b.obs, &a_pi);
        let actor_loss = (&alpha * &logp_pi - p1.minimum(&p2)).mean(Kind::Float);
        self.actor_opt.minimize(&actor_loss, false, None);
        let actor_v = finite("actor loss", step, &actor_loss)?;

        polyak_flat(&self.target_flat, &self.critic_opt.p, c.tau);
        Ok(Losses { critic: critic_v, actor: actor_v, alpha: alpha_loss_v, entropy: -logp_pi.mean(Kind::Float).double_value(&[]) })
    }

    fn act(&self, obs: &[f32], out: &mut [f32], rng: &mut SeededRng) {
        let a = tch::no_grad(|| self.actor.sample(&nets::rows(obs, obs.len(), self.actor_vs.device()), rng).0);
        out.copy_from_slice(&nets::to_vec(&a));
    }

}

// ---------------------------------------------------------------- training loop

impl Resumable for Agent<'_> {
    /// Networks, targets, temperature and optimizers, for a checkpoint.
    fn save(&self, ck: &mut Checkpoint) {
        ck.put_store("actor", &self.actor_vs);
        ck.put_store("critic", &self.critic.vs);
        ck.put_store("critic_target", &self.target.vs);
        ck.put_tensor("log_alpha", &self.log_alpha);
        ck.put_adam("actor_opt", &self.actor_opt);
        ck.put_adam("critic_opt", &self.critic_opt);
        if let Some(o) = &self.alpha_opt {
            ck.put_adam("alpha_opt", o);
        }
    }

    fn load(&mut self, ck: &Checkpoint) -> Result<(), CheckpointError> {
        ck.load_store("actor", &self.actor_vs)?;
        ck.load_store("critic", &self.critic.vs)?;
        ck.load_store("critic_target", &self.target.vs)?;
        ck.load_tensor("log_alpha", &self.log_alpha)?;
        ck.load_adam("actor_opt", &mut self.actor_opt)?;
        ck.load_adam("critic_opt", &mut self.critic_opt)?;
        if let Some(o) = &mut self.alpha_opt {
            ck.load_adam("alpha_opt", o)?;
        }
        Ok(())
    }
}

/// Everything SAC carries from one env-step to the next.
type State<'a> = OffPolicy<Agent<'a>>;

fn train(c: &Config, env: &mut Env, d: &mut Driver<'_>) -> Result<Trained, AgentError> {
    let spec = d.spec;
    let (od, ad, bounds) = (env.obs_dim(), env.act_dim(), UnitBox::of(env));
    let cap = c.buffer_size.min(spec.steps.max(1) as usize);
    let mut s = OffPolicy { agent: Agent::new(c, spec.device, od as i64, ad as i64)?, replay: Replay::new(cap, od, ad), lp: Loop::new(spec.seed ^ 0x5ac, od) };
    env.reset(&mut s.lp.obs);
    let start = d.start(&mut s, env)?;
    let mut next = vec![0f32; od];
    let (mut unit, mut action) = (vec![0f32; ad], vec![0f32; ad]);
    for step in start..spec.steps {
        d.boundary(step, &s, env)?;
        if step < c.learning_starts {
            UnitBox::random(&mut s.lp.rng, &mut unit);
        } else {
            s.agent.act(&s.lp.obs, &mut unit, &mut s.lp.rng);
        }
        bounds.to_env(&unit, &mut action);
        s.replay.collect(env, &mut s.lp, &mut next, (&action, &unit), step, d.observer())?;
        if step + 1 > c.learning_starts && (step + 1) % c.train_freq == 0 {
            for _ in 0..c.gradient_steps {
                let b = s.replay.sample(c.batch_size, &mut s.lp.rng, spec.device);
                let l = s.agent.update(&b, step + 1, &mut s.lp.rng)?;
                s.lp.updates += 1;
                if s.lp.updates.is_multiple_of(c.log_every) {
                    let alpha = s.agent.log_alpha.exp().double_value(&[0]);
                    let values = [("loss/critic", l.critic), ("loss/actor", l.actor), ("loss/alpha", l.alpha), ("alpha", alpha), ("entropy", l.entropy)];
                    d.observer().scalars(step + 1, &values);
                }
            }
        }
        d.observer().steps(step + 1);
    }
    let State { agent, lp, .. } = s;
    let mut state = nets::state("actor", &agent.actor_vs);
    state.extend(nets::state("critic", &agent.critic.vs));
    state.extend(nets::state("critic_target", &agent.target.vs));
    state.push(("log_alpha".into(), agent.log_alpha.detach()));
    Ok(Trained { policy: agent.actor.export(&bounds.low, &bounds.high), state, episodes: lp.episodes, env_steps: spec.steps, updates: lp.updates })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn soft_target_subtracts_the_entropy_term_and_stops_at_terminations() {
        let rew = Tensor::from_slice(&[1.0f32, 2.0]).view([2, 1]);
        let term = Tensor::from_slice(&[0.0f32, 1.0]).view([2, 1]);
        let t1 = Tensor::from_slice(&[3.0f32, 9.0]).view([2, 1]);
        let t2 = Tensor::from_slice(&[5.0f32, 9.0]).view([2, 1]);
        let logp = Tensor::from_slice(&[-2.0f32, -2.0]).view([2, 1]);
        let alpha = Tensor::from_slice(&[0.5f32]);
        // Row 0: 1 + 0.9·(min(3, 5) − 0.5·(−2)) = 1 + 0.9·4 = 4.6; row 1 terminated: 2.
        let y = nets::to_vec(&soft_target(&rew, &term, &t1, &t2, &logp, &alpha, 0.9));
        assert!((y[0] - 4.6).abs() < 1e-6 && y[1] == 2.0, "{y:?}");
    }

    #[test]
    fn the_temperature_rises_when_entropy_is_below_target_and_falls_above() {
        for (logp, rises) in [(3.0f32, true), (-5.0, false)] {
            // Target entropy −1 (one action dimension): entropy −log π = −3 is below it,
            // 5 above it.
            let log_alpha = Tensor::from_slice(&[0.0f32]).set_requires_grad(true);
            let loss = temperature_loss(&log_alpha, &Tensor::from_slice(&[logp]).view([1, 1]), -1.0);
            let g = Tensor::run_backward(&[loss], &[&log_alpha], false, false).pop().unwrap().double_value(&[0]);
            // Gradient descent moves log α against the gradient.
            assert_eq!(-g > 0.0, rises, "log π = {logp}: gradient {g}");
        }
    }

    /// The density of a = tanh(u), u ~ N(μ, σ²), by integrating the Gaussian over the
    /// preimage of [a − h, a + h] (Simpson's rule) and dividing by 2h — no change of
    /// variables involved.
    fn numerical_density(a: f64, mu: f64, sigma: f64) -> f64 {
        let h = 1e-4;
        let (lo, hi) = ((a - h).atanh(), (a + h).atanh());
        let pdf = |u: f64| (-(u - mu).powi(2) / (2.0 * sigma * sigma)).exp() / (sigma * (2.0 * std::f64::consts::PI).sqrt());
        let n = 200;
        let dx = (hi - lo) / n as f64;
        let mut s = pdf(lo) + pdf(hi);
        for i in 1..n {
            s += pdf(lo + i as f64 * dx) * if i % 2 == 1 { 4.0 } else { 2.0 };
        }
        s * dx / 3.0 / (2.0 * h)
    }

    #[test]
    fn squashed_log_prob_matches_the_numerical_density() {
        for &(mu, log_std, eps) in &[(0.0f64, 0.0f64, 0.3f64), (0.5, -1.0, -1.2), (-1.5, 0.5, 0.8), (2.0, -2.0, 1.5)] {
            let (a, logp) = squashed_gaussian(
                &Tensor::from_slice(&[mu as f32]).view([1, 1]),
                &Tensor::from_slice(&[log_std as f32]).view([1, 1]),
                &Tensor::from_slice(&[eps as f32]).view([1, 1]),
            );
            let a = a.double_value(&[0, 0]);
            let want = numerical_density(a, mu, log_std.exp()).ln();
            let got = logp.double_value(&[0, 0]);
            assert!((got - want).abs() < 2e-3, "mu {mu} log_std {log_std}: {got} vs numerical {want}");
        }
    }

    #[test]
    fn log_prob_sums_over_action_dimensions() {
        let m = Tensor::from_slice(&[0.1f32, -0.2]).view([1, 2]);
        let s = Tensor::from_slice(&[-0.5f32, 0.3]).view([1, 2]);
        let e = Tensor::from_slice(&[0.7f32, -0.4]).view([1, 2]);
        let (_, both) = squashed_gaussian(&m, &s, &e);
        let (_, a) = squashed_gaussian(&m.narrow(1, 0, 1), &s.narrow(1, 0, 1), &e.narrow(1, 0, 1));
        let (_, b) = squashed_gaussian(&m.narrow(1, 1, 1), &s.narrow(1, 1, 1), &e.narrow(1, 1, 1));
        assert!((both.double_value(&[0, 0]) - a.double_value(&[0, 0]) - b.double_value(&[0, 0])).abs() < 1e-5);
    }
}
