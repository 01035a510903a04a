//! Pendulum swing-up, with the conventions of the classic Pendulum benchmark.
//!
//! - Observation: [cos θ, sin θ, θ̇], θ = 0 upright.
//! - Action: hinge torque in [−u_max, u_max] N·m (the model's ctrlrange; 2 classic).
//! - Dynamics: the model's semi-implicit Euler step, then θ̇ clipped to ±max_speed
//!   (the model's custom numeric `max_speed`; 8 rad/s classic) and θ re-integrated from
//!   the clipped velocity, so one control step of 0.05 s is exactly the classic update
//!   θ̇' = clip(θ̇ + θ̈·dt), θ' = θ + θ̇'·dt.
//! - Reward: −(θ² + 0.1·(8·θ̇/max_speed)² + 0.001·(2·u/u_max)²) on the state at the
//!   start of the step, θ wrapped to [−π, π]; terms `angle`, `velocity`, `control`.
//!   The classic reward −(θ² + 0.1·θ̇² + 0.001·u²) with the action and the speed
//!   measured in units of the point's limits, so every point keeps the classic balance
//!   between its terms (full torque costs 0.004, the top speed 6.4, the worst angle
//!   π²) and the nominal point (u_max = 2, max_speed = 8: both factors exactly 1) is
//!   the classic Pendulum bit for bit. In N·m, a derived limit of 600 N·m would make
//!   one full-torque step cost 360 against the angle's 9.9, and the reward would ask
//!   for sitting still, not for the swing-up.
//! - Start: θ ~ U(−π, π), θ̇ ~ U(−1, 1). No termination; truncation at the family's
//!   episode length (200 control steps of 0.05 s).
//! - Metric `swing_up_steps`: the first control step from which the pole stays up
//!   (|θ| ≤ 0.2 rad) to the end of the episode, provided it stays up at least
//!   `HOLD_STEPS`; otherwise the episode length (never swung up). Families derive
//!   u_max and max_speed per point so that every point is solvable (see `oracle`).

use super::{expect_actuators, joint, TaskError, TaskLogic};
use crate::mujoco::{Data, Model};
use crate::rng::SeededRng;
use rand::Rng;
use std::f64::consts::PI;

/// Upright band (rad).
pub const UPRIGHT: f64 = 0.2;
/// The pole must stay up for at least this many control steps (1 s).
pub const HOLD_STEPS: usize = 20;
/// The classic torque limit (N·m) and velocity clip (rad/s): the reward's units.
pub const CLASSIC_TORQUE: f64 = 2.0;
pub const CLASSIC_SPEED: f64 = 8.0;

pub struct Pendulum {
    q: usize,
    v: usize,
    max_speed: f64,
    /// CLASSIC_TORQUE / u_max and CLASSIC_SPEED / max_speed: 1 at the classic point.
    torque_unit: f64,
    speed_unit: f64,
    dt: f64,
    /// θ before the physics step under way (the clip re-integrates from it).
    q_before: f64,
    theta: f64,
    theta_dot: f64,
    /// Control steps taken so far at the last step that ended outside the band.
    last_down: usize,
}

pub fn wrap(theta: f64) -> f64 {
    (theta + PI).rem_euclid(2.0 * PI) - PI
}

impl Pendulum {
    pub fn new(model: &Model) -> Result<Self, TaskError> {
        expect_actuators(model, "pendulum", 1)?;
        let (q, v) = joint(model, "pendulum", "hinge")?;
        let max_speed = model
            .id(crate::mujoco::Obj::Numeric, "max_speed")
            .and_then(|id| model.numeric(id).first().copied())
            .ok_or_else(|| TaskError { task: "pendulum", msg: "the model has no <custom><numeric name=\"max_speed\"> (rad/s)".into() })?;
        if !(max_speed > 0.0 && max_speed.is_finite()) {
            return Err(TaskError { task: "pendulum", msg: format!("numeric `max_speed` = {max_speed}: must be > 0") });
        }
        let range = model.actuator_ctrlrange();
        let u_max = range[0].abs().max(range[1].abs());
        if !(u_max > 0.0 && u_max.is_finite()) {
            return Err(TaskError { task: "pendulum", msg: format!("actuator `torque` limit {u_max}: must be > 0") });
        }
        Ok(Pendulum {
            q,
            v,
            max_speed,
            torque_unit: CLASSIC_TORQUE / u_max,
            speed_unit: CLASSIC_SPEED / max_speed,
            dt: model.timestep(),
            q_before: 0.0,
            theta: 0.0,
            theta_dot: 0.0,
            last_down: 0,
        })
    }
}

impl TaskLogic for Pendulum {
    fn obs_dim(&self) -> usize {
        3
    }
    fn term_names(&self) -> &'static [&'static str] {
        &["angle", "velocity", "control"]
    }
    fn reset(&mut self, d: &mut Data, rng: &mut SeededRng) {
        d.qpos_mut()[self.q] = rng.gen_range(-PI..PI);
        d.qvel_mut()[self.v] = rng.gen_range(-1.0..1.0);
        self.last_down = 0;
    }
    fn observe(&self, d: &Data, obs: &mut [f32]) {
        let th = d.qpos()[self.q];
        obs[0] = th.cos() as f32;
        obs[1] = th.sin() as f32;
        obs[2] = d.qvel()[self.v] as f32;
    }
    fn before_physics(&mut self, d: &Data) {
        self.q_before = d.qpos()[self.q];
    }
    fn after_physics(&mut self, d: &mut Data) {
        let w = d.qvel()[self.v];
        if w.abs() > self.max_speed {
            let w = w.clamp(-self.max_speed, self.max_speed);
            d.qvel_mut()[self.v] = w;
            d.qpos_mut()[self.q] = self.q_before + w * self.dt;
        }
    }
    fn before_step(&mut self, d: &Data) {
        self.theta = wrap(d.qpos()[self.q]);
        self.theta_dot = d.qvel()[self.v];
    }
    fn reward(&mut self, d: &Data, action: &[f64], step: usize, terms: &mut [f64]) -> bool {
        // Gymnasium's order of operations (`th**2 + .1 * thdot**2 + .001 * u**2`), so the
        // nominal point's reward is the classic one to the last bit.
        let (w, u) = (self.speed_unit * self.theta_dot, self.torque_unit * action[0]);
        terms[0] = -(self.theta * self.theta);
        terms[1] = -(0.1 * (w * w));
        terms[2] = -(0.001 * (u * u));
        if wrap(d.qpos()[self.q]).abs() > UPRIGHT {
            self.last_down = step + 1;
        }
        false
    }
    fn metrics(&self, steps: usize, episode_steps: usize) -> Vec<f64> {
        let up_for = steps - self.last_down;
        let swing_up = if steps == episode_steps && up_for >= HOLD_STEPS { self.last_down } else { episode_steps };
        vec![swing_up as f64]
    }
    fn episode_state(&self) -> Vec<f64> {
        vec![self.q_before, self.theta, self.theta_dot, self.last_down as f64]
    }
    fn set_episode_state(&mut self, s: &[f64]) {
        (self.q_before, self.theta, self.theta_dot, self.last_down) = (s[0], s[1], s[2], s[3] as usize);
    }
}
