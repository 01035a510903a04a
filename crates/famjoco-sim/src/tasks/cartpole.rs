//! Cart-pole balance with a continuous force, after the classic CartPole.
//!
//! - Observation: [x, θ, ẋ, θ̇], θ = 0 upright.
//! - Action: a in [−1, 1]; the cart is pushed with force_magnifier · a (the gear).
//! - Reward: +1 per control step (term `alive`), the terminating step included.
//! - Start: x, θ, ẋ, θ̇ ~ U(−0.05, 0.05).
//! - Termination: |θ| > 12° or |x| > 2.4 m (the pole fell / the cart left the track).
//!   Truncation at the family's episode length (500 control steps of 0.02 s).
//! - Metric `balanced_fraction`: control steps completed without falling divided by
//!   the episode length (1.0 = balanced for the whole episode).

use super::{expect_actuators, joint, TaskError, TaskLogic};
use crate::mujoco::{Data, Model};
use rand::rngs::StdRng;
use rand::Rng;

pub const THETA_LIMIT: f64 = 12.0 * std::f64::consts::PI / 180.0;
pub const X_LIMIT: f64 = 2.4;

pub struct Cartpole {
    x: (usize, usize),
    th: (usize, usize),
    balanced: usize,
}

impl Cartpole {
    pub fn new(model: &Model) -> Result<Self, TaskError> {
        expect_actuators(model, "cartpole", 1)?;
        Ok(Cartpole { x: joint(model, "cartpole", "slider")?, th: joint(model, "cartpole", "hinge")?, balanced: 0 })
    }
}

impl TaskLogic for Cartpole {
    fn obs_dim(&self) -> usize {
        4
    }
    fn term_names(&self) -> &'static [&'static str] {
        &["alive"]
    }
    fn reset(&mut self, d: &mut Data, rng: &mut StdRng) {
        d.qpos_mut()[self.x.0] = rng.gen_range(-0.05..0.05);
        d.qpos_mut()[self.th.0] = rng.gen_range(-0.05..0.05);
        d.qvel_mut()[self.x.1] = rng.gen_range(-0.05..0.05);
        d.qvel_mut()[self.th.1] = rng.gen_range(-0.05..0.05);
        self.balanced = 0;
    }
    fn observe(&self, d: &Data, obs: &mut [f32]) {
        let (qp, qv) = (d.qpos(), d.qvel());
        obs[0] = qp[self.x.0] as f32;
        obs[1] = qp[self.th.0] as f32;
        obs[2] = qv[self.x.1] as f32;
        obs[3] = qv[self.th.1] as f32;
    }
    fn before_step(&mut self, _d: &Data) {}
    fn reward(&mut self, d: &Data, _action: &[f64], _step: usize, terms: &mut [f64]) -> bool {
        terms[0] = 1.0;
        let (x, th) = (d.qpos()[self.x.0], d.qpos()[self.th.0]);
        let fell = !(x.abs() <= X_LIMIT && th.abs() <= THETA_LIMIT);
        if !fell {
            self.balanced += 1;
        }
        fell
    }
    fn metrics(&self, _steps: usize, episode_steps: usize) -> Vec<f64> {
        vec![self.balanced as f64 / episode_steps as f64]
    }
}
