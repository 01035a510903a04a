//! Cart-pole balance, the classic CartPole (Barto, Sutton & Anderson 1983, as in
//! Gymnasium's `CartPole-v1`).
//!
//! - Observation: [x, ẋ, θ, θ̇], θ = 0 upright (the classic order).
//! - Action, `cartpole` (the classic, discrete): 0 = push left, 1 = push right, with
//!   the full force magnifier (the actuator's gear; the control is ∓1). `cartpole_continuous`:
//!   a ∈ [−1, 1], force = magnifier · a.
//! - Dynamics: one semi-implicit Euler step of 0.02 s per control step (the classic's
//!   `kinematics_integrator = "semi-implicit euler"`), or with the family's
//!   `kinematics_integrator = "euler"` Gym's default explicit Euler (positions advanced
//!   with the velocities from before the step: MuJoCo steps, then the positions are
//!   set to q + dt·q̇ of the state it started from); a uniform pole (the classic's 4/3).
//! - Reward: +1 per control step (term `alive`), the terminating step included.
//! - Start: x, ẋ, θ, θ̇ ~ U(−0.05, 0.05).
//! - Termination: |θ| > 12° or |x| > 2.4 m (the pole fell / the cart left the track).
//!   Truncation at the family's episode length (500 control steps).
//! - Metric `balanced_fraction`: control steps completed without falling divided by
//!   the episode length (1.0 = balanced for the whole episode).

use super::{expect_actuators, joint, TaskError, TaskLogic};
use crate::mujoco::{Data, Model};
use crate::rng::SeededRng;
use rand::Rng;

pub const THETA_LIMIT: f64 = 12.0 * std::f64::consts::PI / 180.0;
pub const X_LIMIT: f64 = 2.4;

pub struct Cartpole {
    x: (usize, usize),
    th: (usize, usize),
    discrete: bool,
    balanced: usize,
    /// Explicit Euler: the state before the physics step, and the step's length.
    explicit: Option<Explicit>,
}

struct Explicit {
    qpos: Vec<f64>,
    qvel: Vec<f64>,
    dt: f64,
}

impl Cartpole {
    pub fn new(model: &Model, discrete: bool) -> Result<Self, TaskError> {
        let task = if discrete { "cartpole" } else { "cartpole_continuous" };
        expect_actuators(model, task, 1)?;
        Ok(Cartpole { x: joint(model, task, "slider")?, th: joint(model, task, "hinge")?, discrete, balanced: 0, explicit: None })
    }

    /// Integrate explicitly (Gym's `kinematics_integrator = "euler"`). Needs positions
    /// and velocities of one size (slide and hinge joints only).
    pub fn explicit_euler(mut self, model: &Model) -> Result<Self, TaskError> {
        if model.nq() != model.nv() {
            let msg = format!("explicit Euler needs as many positions as velocities (the model has {} and {})", model.nq(), model.nv());
            return Err(TaskError { task: "cartpole", msg });
        }
        self.explicit = Some(Explicit { qpos: vec![0.0; model.nq()], qvel: vec![0.0; model.nv()], dt: model.timestep() });
        Ok(self)
    }
}

impl TaskLogic for Cartpole {
    fn obs_dim(&self) -> usize {
        4
    }
    fn discrete_actions(&self) -> Option<usize> {
        self.discrete.then_some(2)
    }
    fn term_names(&self) -> &'static [&'static str] {
        &["alive"]
    }
    fn reset(&mut self, d: &mut Data, rng: &mut SeededRng) {
        // The classic's draw order: x, ẋ, θ, θ̇.
        d.qpos_mut()[self.x.0] = rng.gen_range(-0.05..0.05);
        d.qvel_mut()[self.x.1] = rng.gen_range(-0.05..0.05);
        d.qpos_mut()[self.th.0] = rng.gen_range(-0.05..0.05);
        d.qvel_mut()[self.th.1] = rng.gen_range(-0.05..0.05);
        self.balanced = 0;
    }
    fn observe(&self, d: &Data, obs: &mut [f32]) {
        let (qp, qv) = (d.qpos(), d.qvel());
        obs[0] = qp[self.x.0] as f32;
        obs[1] = qv[self.x.1] as f32;
        obs[2] = qp[self.th.0] as f32;
        obs[3] = qv[self.th.1] as f32;
    }
    fn before_step(&mut self, _d: &Data) {}
    fn before_physics(&mut self, d: &Data) {
        if let Some(e) = &mut self.explicit {
            e.qpos.copy_from_slice(d.qpos());
            e.qvel.copy_from_slice(d.qvel());
        }
    }
    fn after_physics(&mut self, d: &mut Data) {
        // MuJoCo's Euler set q̇' = q̇ + dt·q̈ and q' = q + dt·q̇'; explicit Euler keeps
        // q̇' and moves q with the old q̇ (the accelerations are the same: they depend
        // on the state the step started from only).
        if let Some(e) = &self.explicit {
            for ((q, q0), v0) in d.qpos_mut().iter_mut().zip(&e.qpos).zip(&e.qvel) {
                *q = q0 + e.dt * v0;
            }
        }
    }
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
    fn episode_state(&self) -> Vec<f64> {
        vec![self.balanced as f64]
    }
    fn set_episode_state(&mut self, s: &[f64]) {
        self.balanced = s[0] as usize;
    }
}
