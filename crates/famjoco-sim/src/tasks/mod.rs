//! Tasks: what an agent observes, does and is rewarded for on a compiled point model.
//!
//! [`Env`] holds what every task shares (frame skip, episode length, termination vs
//! truncation, reward terms summed per episode, MuJoCo warnings counted per episode);
//! each task file implements [`TaskLogic`] for its observation, start state, reward
//! terms and task metrics.

pub mod cartpole;
pub mod half_cheetah;
pub mod pendulum;
pub mod swimmer;

use crate::mujoco::{Data, Model, NWARNING, WARNING_NAMES};
use famjoco_family::TaskKind;
use rand::rngs::StdRng;
use rand::SeedableRng;
use serde::Serialize;
use std::sync::Arc;

#[derive(Debug, thiserror::Error)]
#[error("task `{task}` cannot run on this model: {msg}")]
pub struct TaskError {
    pub task: &'static str,
    pub msg: String,
}

impl TaskError {
    /// Whether the error is in the user's input (exit status 2): always, the model comes from the family.
    pub fn is_usage(&self) -> bool {
        true
    }
}

/// The per-task part of an environment.
pub trait TaskLogic: Send {
    fn obs_dim(&self) -> usize;
    /// Names of the reward terms, in the order `reward` fills them.
    fn term_names(&self) -> &'static [&'static str];
    /// Randomize the start state (the data was just reset to the model's initial state).
    fn reset(&mut self, d: &mut Data, rng: &mut StdRng);
    fn observe(&self, d: &Data, obs: &mut [f32]);
    /// Called with the state before the physics steps of one control step.
    fn before_step(&mut self, d: &Data);
    /// Reward terms of the control step just taken (`action` already clipped);
    /// returns whether the episode terminated (a true end, not a time limit).
    fn reward(&mut self, d: &Data, action: &[f64], step: usize, terms: &mut [f64]) -> bool;
    /// The episode's task metrics after `steps` control steps of an `episode_steps`
    /// limit, in the order of [`TaskKind::metrics`] after `return` (the names live there
    /// only, where family files are checked against them).
    fn metrics(&self, steps: usize, episode_steps: usize) -> Vec<f64>;
}

/// Outcome of one control step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOut {
    pub reward: f64,
    /// The task ended (e.g. the pole fell): do not bootstrap.
    pub terminated: bool,
    /// The time limit ended the episode: bootstrap from the next state.
    pub truncated: bool,
}

/// Summary of one finished (or current) episode.
#[derive(Debug, Clone, Serialize)]
pub struct EpisodeStats {
    pub steps: usize,
    #[serde(rename = "return")]
    pub ret: f64,
    pub terminated: bool,
    /// Reward terms summed over the episode.
    pub terms: Vec<(String, f64)>,
    /// Task metrics, `return` first.
    pub metrics: Vec<(String, f64)>,
    /// MuJoCo warnings raised during the episode, by kind (only non-zero kinds).
    pub warnings: Vec<(String, u32)>,
}

impl EpisodeStats {
    pub fn metric(&self, name: &str) -> Option<f64> {
        self.metrics.iter().find(|(n, _)| n == name).map(|(_, v)| *v)
    }
    pub fn warning_total(&self) -> u32 {
        self.warnings.iter().map(|(_, n)| n).sum()
    }
}

/// A task on one compiled point model.
pub struct Env {
    data: Data,
    logic: Box<dyn TaskLogic>,
    kind: TaskKind,
    frame_skip: usize,
    episode_steps: usize,
    rng: StdRng,
    low: Vec<f64>,
    high: Vec<f64>,
    action: Vec<f64>,
    // Episode state.
    t: usize,
    ret: f64,
    terms: Vec<f64>,
    step_terms: Vec<f64>,
    terminated: bool,
    warnings: [u32; NWARNING],
    last_warn: [u32; NWARNING],
    /// Warnings over the environment's lifetime (all episodes).
    warnings_total: u64,
}

impl Env {
    pub fn new(kind: TaskKind, model: Arc<Model>, frame_skip: usize, episode_steps: usize, seed: u64) -> Result<Env, TaskError> {
        let logic: Box<dyn TaskLogic> = match kind {
            TaskKind::Pendulum => Box::new(pendulum::Pendulum::new(&model)?),
            TaskKind::HalfCheetah => Box::new(half_cheetah::HalfCheetah::new(&model, frame_skip)?),
            TaskKind::Swimmer => Box::new(swimmer::Swimmer::new(&model, frame_skip)?),
            TaskKind::Cartpole => Box::new(cartpole::Cartpole::new(&model)?),
            TaskKind::External => return Err(TaskError { task: "external", msg: "an external family has no task to run".into() }),
        };
        let nu = model.nu();
        let cr = model.actuator_ctrlrange().to_vec();
        let (low, high): (Vec<f64>, Vec<f64>) = (0..nu).map(|a| (cr[2 * a], cr[2 * a + 1])).unzip();
        // A missing range reads as [0, 0]; NaN bounds are no range either.
        if low.iter().zip(&high).any(|(l, h)| l.partial_cmp(h) != Some(std::cmp::Ordering::Less)) {
            return Err(TaskError { task: kind.name(), msg: "every actuator needs a ctrlrange".into() });
        }
        let nterms = logic.term_names().len();
        let data = Data::new(model).map_err(|e| TaskError { task: kind.name(), msg: e.to_string() })?;
        let mut env = Env {
            data,
            logic,
            kind,
            frame_skip,
            episode_steps,
            rng: StdRng::seed_from_u64(seed),
            low,
            high,
            action: vec![0.0; nu],
            t: 0,
            ret: 0.0,
            terms: vec![0.0; nterms],
            step_terms: vec![0.0; nterms],
            terminated: false,
            warnings: [0; NWARNING],
            last_warn: [0; NWARNING],
            warnings_total: 0,
        };
        let mut obs = vec![0.0; env.obs_dim()];
        env.reset(&mut obs);
        Ok(env)
    }

    pub fn kind(&self) -> TaskKind {
        self.kind
    }
    pub fn obs_dim(&self) -> usize {
        self.logic.obs_dim()
    }
    pub fn act_dim(&self) -> usize {
        self.low.len()
    }
    /// Action bounds (the actuators' control ranges).
    pub fn action_bounds(&self) -> (&[f64], &[f64]) {
        (&self.low, &self.high)
    }
    pub fn episode_steps(&self) -> usize {
        self.episode_steps
    }
    pub fn frame_skip(&self) -> usize {
        self.frame_skip
    }
    pub fn data(&self) -> &Data {
        &self.data
    }
    /// MuJoCo warnings raised since this environment was made (all episodes).
    pub fn warnings_total(&self) -> u64 {
        self.warnings_total
    }
    pub fn term_names(&self) -> &'static [&'static str] {
        self.logic.term_names()
    }

    /// Start a new episode; writes the first observation.
    pub fn reset(&mut self, obs: &mut [f32]) {
        self.data.reset();
        self.logic.reset(&mut self.data, &mut self.rng);
        // Positions, orientations and contacts of the start state (mj_resetData zeroes
        // them; the first mj_step would compute them only after its first use).
        self.data.forward();
        self.t = 0;
        self.ret = 0.0;
        self.terms.iter_mut().for_each(|x| *x = 0.0);
        self.terminated = false;
        self.warnings = [0; NWARNING];
        self.last_warn = [0; NWARNING];
        self.logic.observe(&self.data, obs);
    }

    /// One control step: clip the action into the control range, run `frame_skip`
    /// physics steps, score them, and write the next observation.
    pub fn step(&mut self, action: &[f32], obs: &mut [f32]) -> StepOut {
        debug_assert_eq!(action.len(), self.action.len());
        for (k, a) in action.iter().enumerate() {
            let a = if a.is_finite() { *a as f64 } else { 0.0 };
            self.action[k] = a.clamp(self.low[k], self.high[k]);
        }
        self.data.ctrl_mut().copy_from_slice(&self.action);
        self.logic.before_step(&self.data);
        for _ in 0..self.frame_skip {
            self.data.step();
        }
        self.count_warnings();
        self.step_terms.iter_mut().for_each(|x| *x = 0.0);
        let terminated = self.logic.reward(&self.data, &self.action, self.t, &mut self.step_terms);
        let reward: f64 = self.step_terms.iter().sum();
        for (s, x) in self.terms.iter_mut().zip(&self.step_terms) {
            *s += x;
        }
        self.t += 1;
        self.ret += reward;
        self.terminated = terminated;
        self.logic.observe(&self.data, obs);
        StepOut { reward, terminated, truncated: !terminated && self.t >= self.episode_steps }
    }

    /// MuJoCo resets its data (and restarts counts) on a bad qacc: count increments.
    fn count_warnings(&mut self) {
        let cur = self.data.warnings();
        for ((w, &now), &last) in self.warnings.iter_mut().zip(&cur).zip(&self.last_warn) {
            // MuJoCo's counters restart at a reset: a smaller count is a new count.
            let add = if now >= last { now - last } else { now };
            *w += add;
            self.warnings_total += add as u64;
        }
        self.last_warn = cur;
    }

    /// The current episode's statistics.
    pub fn episode(&self) -> EpisodeStats {
        let values: Vec<f64> = std::iter::once(self.ret).chain(self.logic.metrics(self.t, self.episode_steps)).collect();
        let names = self.kind.metrics();
        assert_eq!(values.len(), names.len(), "task `{}` reports one value per metric name", self.kind.name());
        let metrics: Vec<(String, f64)> = names.iter().zip(values).map(|(k, v)| (k.to_string(), v)).collect();
        EpisodeStats {
            steps: self.t,
            ret: self.ret,
            terminated: self.terminated,
            terms: self.term_names().iter().zip(&self.terms).map(|(n, v)| (n.to_string(), *v)).collect(),
            metrics,
            warnings: WARNING_NAMES.iter().zip(self.warnings).filter(|(_, n)| *n > 0).map(|(k, n)| (k.to_string(), n)).collect(),
        }
    }
}

/// Look up a joint and return its (qpos, qvel) addresses, or a task error.
pub(crate) fn joint(model: &Model, task: &'static str, name: &str) -> Result<(usize, usize), TaskError> {
    let j = model
        .id(crate::mujoco::Obj::Joint, name)
        .ok_or_else(|| TaskError { task, msg: format!("the model has no joint named `{name}`") })?;
    Ok(model.joint_addr(j))
}

pub(crate) fn expect_actuators(model: &Model, task: &'static str, n: usize) -> Result<(), TaskError> {
    if model.nu() != n {
        return Err(TaskError { task, msg: format!("expected {n} actuators, the model has {}", model.nu()) });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::point_model::{compile_base, compile_point};
    use famjoco_family::Family;

    fn env(family: &str, point: &str, seed: u64) -> Env {
        let f = Family::shipped(family).unwrap();
        let base = compile_base(&f).unwrap();
        let pm = compile_point(&f, &base, f.point(point).unwrap()).unwrap();
        pm.env(&f, seed).unwrap()
    }

    #[test]
    fn pendulum_matches_the_classic_dynamics() {
        // Classic Pendulum: theta_ddot = 3 g / (2 l) sin(theta) + 3 u / (m l^2).
        let mut e = env("pendulum", "nominal", 0);
        let mut obs = [0f32; 3];
        e.reset(&mut obs);
        e.data.qpos_mut()[0] = 0.5;
        e.data.qvel_mut()[0] = 0.0;
        e.step(&[0.0], &mut obs);
        let want = 0.05 * 1.5 * 10.0 * 0.5f64.sin();
        let got = obs[2] as f64;
        assert!((got / want - 1.0).abs() < 0.03, "theta_dot {got} vs classic {want}");
        // Full torque from rest at the bottom: 3 u / (m l^2) = 6 rad/s^2.
        e.data.qpos_mut()[0] = std::f64::consts::PI;
        e.data.qvel_mut()[0] = 0.0;
        e.step(&[2.0], &mut obs);
        assert!((obs[2] as f64 / 0.3 - 1.0).abs() < 0.03, "{}", obs[2]);
    }

    #[test]
    fn every_task_reports_one_value_per_metric_name_of_its_kind() {
        for (name, _) in famjoco_family::SHIPPED_FAMILIES {
            let f = Family::shipped(name).unwrap();
            let mut e = env(name, "nominal", 0);
            let (mut obs, act) = (vec![0f32; e.obs_dim()], vec![0f32; e.act_dim()]);
            e.reset(&mut obs);
            for _ in 0..5 {
                e.step(&act, &mut obs);
            }
            let got: Vec<String> = e
                .episode()
                .metrics
                .into_iter()
                .map(|(k, v)| {
                    assert!(v.is_finite(), "{name}: {k} = {v}");
                    k
                })
                .collect();
            assert_eq!(got, f.task.metrics(), "{name}");
        }
    }

    #[test]
    fn pendulum_reward_terms_and_swing_up_metric() {
        let mut e = env("pendulum", "nominal", 0);
        let mut obs = [0f32; 3];
        e.reset(&mut obs);
        let (th, thd) = (e.data.qpos()[0], e.data.qvel()[0]);
        let s = e.step(&[1.0], &mut obs);
        let want = -(pendulum::wrap(th).powi(2) + 0.1 * thd * thd + 0.001);
        assert!((s.reward - want).abs() < 1e-12);
        assert!(!s.terminated && !s.truncated);
        // Hold the pole upright from the 150th step (index 149) on: 149 steps ended down.
        for k in 1..200 {
            if k >= 149 {
                e.data.qpos_mut()[0] = 0.0;
                e.data.qvel_mut()[0] = 0.0;
            }
            let s = e.step(&[0.0], &mut obs);
            assert_eq!(s.truncated, k == 199);
        }
        assert_eq!(e.episode().metric("swing_up_steps"), Some(149.0));
    }

    #[test]
    fn cartpole_terminates_when_the_pole_falls() {
        let mut e = env("cartpole", "nominal", 3);
        let mut obs = [0f32; 4];
        e.reset(&mut obs);
        let mut n = 0;
        loop {
            n += 1;
            let s = e.step(&[0.0], &mut obs);
            if s.terminated {
                assert!(!s.truncated);
                assert!(obs[1].abs() as f64 > cartpole::THETA_LIMIT || obs[0].abs() as f64 > cartpole::X_LIMIT);
                break;
            }
            assert!(n < 500, "an unforced pole must fall");
        }
        let ep = e.episode();
        assert!(ep.terminated);
        assert_eq!(ep.ret, n as f64);
        assert_eq!(ep.metric("balanced_fraction"), Some((n - 1) as f64 / 500.0));
    }

    #[test]
    fn resets_are_seeded() {
        let start = |seed| {
            let mut e = env("half_cheetah", "nominal", seed);
            let mut obs = [0f32; 17];
            e.reset(&mut obs);
            obs
        };
        assert_eq!(start(5), start(5));
        assert_ne!(start(5), start(6));
    }

    #[test]
    fn half_cheetah_forward_term_is_velocity() {
        let mut e = env("half_cheetah", "nominal", 0);
        let mut obs = [0f32; 17];
        e.reset(&mut obs);
        let x0 = e.data.qpos()[0];
        let s = e.step(&[0.5; 6], &mut obs);
        let v = (e.data.qpos()[0] - x0) / 0.05;
        assert!((s.reward - (v - 0.1 * 6.0 * 0.25)).abs() < 1e-9);
        assert_eq!(e.episode().terms.len(), 2);
    }
}
