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
use crate::rng::RngState;
use crate::rng::SeededRng;
use famjoco_family::{KinematicsIntegrator, TaskKind};
use rand::SeedableRng;
use serde::{Deserialize, Serialize};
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
    /// `Some(n)`: the task's actions are n discrete choices, spread evenly over the
    /// actuator's control range (two: its lower and upper end). `None`: continuous.
    fn discrete_actions(&self) -> Option<usize> {
        None
    }
    /// Names of the reward terms, in the order `reward` fills them.
    fn term_names(&self) -> &'static [&'static str];
    /// Randomize the start state (the data was just reset to the model's initial state).
    fn reset(&mut self, d: &mut Data, rng: &mut SeededRng);
    fn observe(&self, d: &Data, obs: &mut [f32]);
    /// Called with the state before the physics steps of one control step.
    fn before_step(&mut self, d: &Data);
    /// Called before each physics step (with `after_physics`: a state limit the
    /// simulator does not have, such as the classic pendulum's velocity clip).
    fn before_physics(&mut self, _d: &Data) {}
    /// Called after each physics step; may correct the state.
    fn after_physics(&mut self, _d: &mut Data) {}
    /// Reward terms of the control step just taken (`action` already clipped);
    /// returns whether the episode terminated (a true end, not a time limit).
    fn reward(&mut self, d: &Data, action: &[f64], step: usize, terms: &mut [f64]) -> bool;
    /// The episode's task metrics after `steps` control steps of an `episode_steps`
    /// limit, in the order of [`TaskKind::metrics`] after `return` (the names live there
    /// only, where family files are checked against them).
    fn metrics(&self, steps: usize, episode_steps: usize) -> Vec<f64>;
    /// What the task carries from step to step within an episode (the position before
    /// the step, counters, …), for checkpoints; [`TaskLogic::set_episode_state`] puts it back.
    fn episode_state(&self) -> Vec<f64>;
    fn set_episode_state(&mut self, s: &[f64]);
}

/// What an agent chooses in a control step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ActionSpace {
    /// `dim` numbers, each within its actuator's control range.
    Continuous { dim: usize },
    /// One of `n` choices, passed to [`Env::step`] as a one-element slice holding the
    /// index (0 … n−1).
    Discrete { n: usize },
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

/// Everything an [`Env`] carries between control steps, saved in checkpoints: restored
/// into an environment of the same point model, the episode continues bit for bit.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EnvState {
    /// MuJoCo's state ([`Data::snapshot`]); stored beside the rest (a large blob).
    #[serde(skip)]
    pub mujoco: Vec<u8>,
    rng: RngState,
    t: usize,
    terminated: bool,
    warnings: [u32; NWARNING],
    last_warn: [u32; NWARNING],
    warnings_total: u64,
    /// Bit patterns of the episode's return, summed reward terms and task state (floats
    /// written as text would not come back exactly).
    ret: u64,
    terms: Vec<u64>,
    task: Vec<u64>,
}

/// A task on one compiled point model.
pub struct Env {
    data: Data,
    logic: Box<dyn TaskLogic>,
    kind: TaskKind,
    frame_skip: usize,
    episode_steps: usize,
    integrator: KinematicsIntegrator,
    rng: SeededRng,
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
    /// The engine error that made it unusable (guarded calls only).
    broken: Option<String>,
}

impl Env {
    pub fn new(kind: TaskKind, model: Arc<Model>, frame_skip: usize, episode_steps: usize, seed: u64) -> Result<Env, TaskError> {
        Env::with_integrator(kind, model, frame_skip, episode_steps, KinematicsIntegrator::default(), seed)
    }

    /// [`Env::new`] with the cart-pole's integrator (the family's
    /// `kinematics_integrator`; the other tasks have MuJoCo's only).
    pub fn with_integrator(
        kind: TaskKind,
        model: Arc<Model>,
        frame_skip: usize,
        episode_steps: usize,
        integrator: KinematicsIntegrator,
        seed: u64,
    ) -> Result<Env, TaskError> {
        let explicit = integrator == KinematicsIntegrator::Euler;
        let cartpole = |discrete: bool| -> Result<Box<dyn TaskLogic>, TaskError> {
            let c = cartpole::Cartpole::new(&model, discrete)?;
            Ok(Box::new(if explicit { c.explicit_euler(&model)? } else { c }))
        };
        if explicit && !matches!(kind, TaskKind::Cartpole | TaskKind::CartpoleContinuous) {
            return Err(TaskError { task: kind.name(), msg: "only the cart-pole tasks have an explicit-Euler integrator".into() });
        }
        let logic: Box<dyn TaskLogic> = match kind {
            TaskKind::Pendulum => Box::new(pendulum::Pendulum::new(&model)?),
            TaskKind::HalfCheetah => Box::new(half_cheetah::HalfCheetah::new(&model, frame_skip)?),
            TaskKind::Swimmer => Box::new(swimmer::Swimmer::new(&model, frame_skip)?),
            TaskKind::Cartpole => cartpole(true)?,
            TaskKind::CartpoleContinuous => cartpole(false)?,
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
            integrator,
            rng: SeededRng::seed_from_u64(seed),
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
            broken: None,
        };
        // The first reset under the guard: a model whose engine fails at once (a stack
        // too small for it, say) is an error here, not the end of the process.
        let mut obs = vec![0.0; env.obs_dim()];
        env.try_reset(&mut obs)?;
        Ok(env)
    }

    pub fn kind(&self) -> TaskKind {
        self.kind
    }

    /// Another environment of the same point model, task, frame skip and episode
    /// length, with its own generator (several environments per job: `n_envs`).
    pub fn fork(&self, seed: u64) -> Result<Env, TaskError> {
        Env::with_integrator(self.kind, self.data.model().clone(), self.frame_skip, self.episode_steps, self.integrator, seed)
    }
    pub fn obs_dim(&self) -> usize {
        self.logic.obs_dim()
    }
    /// Length of the action slice [`Env::step`] takes (1 for a discrete task).
    pub fn act_dim(&self) -> usize {
        self.low.len()
    }
    pub fn action_space(&self) -> ActionSpace {
        match self.logic.discrete_actions() {
            Some(n) => ActionSpace::Discrete { n },
            None => ActionSpace::Continuous { dim: self.low.len() },
        }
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
    pub fn integrator(&self) -> KinematicsIntegrator {
        self.integrator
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
        self.reset_with(obs, |d| {
            d.forward();
            Ok(())
        })
        .expect("unguarded physics cannot fail");
    }

    /// [`Env::reset`] and [`Env::step`] under MuJoCo's engine-error guard: an engine
    /// error is returned (and the environment refuses every later call) instead of
    /// ending the process — for hosts that must survive it (the Python package).
    pub fn try_reset(&mut self, obs: &mut [f32]) -> Result<(), TaskError> {
        self.check_usable()?;
        let r = self.reset_with(obs, |d| d.try_physics(true));
        self.poison_on(r)
    }

    pub fn try_step(&mut self, action: &[f32], obs: &mut [f32]) -> Result<StepOut, TaskError> {
        self.check_usable()?;
        let r = self.step_with(action, obs, |d| d.try_physics(false));
        self.poison_on(r)
    }

    fn check_usable(&self) -> Result<(), TaskError> {
        match &self.broken {
            Some(msg) => Err(TaskError {
                task: self.kind.name(),
                msg: format!("this environment is unusable after a MuJoCo engine error ({msg}): make a new one"),
            }),
            None => Ok(()),
        }
    }

    fn poison_on<T>(&mut self, r: Result<T, crate::mujoco::MjError>) -> Result<T, TaskError> {
        r.map_err(|e| {
            self.broken = Some(e.to_string());
            TaskError { task: self.kind.name(), msg: format!("{e} (the environment is unusable now)") }
        })
    }

    fn reset_with(
        &mut self,
        obs: &mut [f32],
        forward: impl FnOnce(&mut Data) -> Result<(), crate::mujoco::MjError>,
    ) -> Result<(), crate::mujoco::MjError> {
        self.data.reset();
        self.logic.reset(&mut self.data, &mut self.rng);
        // Positions, orientations and contacts of the start state (mj_resetData zeroes
        // them; the first mj_step would compute them only after its first use).
        forward(&mut self.data)?;
        self.t = 0;
        self.ret = 0.0;
        self.terms.iter_mut().for_each(|x| *x = 0.0);
        self.terminated = false;
        self.warnings = [0; NWARNING];
        self.last_warn = [0; NWARNING];
        self.logic.observe(&self.data, obs);
        Ok(())
    }

    /// One control step: clip the action into the control range (a discrete choice:
    /// its control value), run `frame_skip` physics steps, score them, and write the
    /// next observation.
    pub fn step(&mut self, action: &[f32], obs: &mut [f32]) -> StepOut {
        self.step_with(action, obs, |d| {
            d.step();
            Ok(())
        })
        .expect("unguarded physics cannot fail")
    }

    #[inline]
    fn step_with(
        &mut self,
        action: &[f32],
        obs: &mut [f32],
        mut physics: impl FnMut(&mut Data) -> Result<(), crate::mujoco::MjError>,
    ) -> Result<StepOut, crate::mujoco::MjError> {
        debug_assert_eq!(action.len(), self.action.len());
        match self.logic.discrete_actions() {
            Some(n) => {
                // An index outside 0..n is clamped like a continuous action is clipped.
                let i = if action[0].is_finite() { (action[0].round() as i64).clamp(0, n as i64 - 1) } else { 0 };
                let frac = if n > 1 { i as f64 / (n - 1) as f64 } else { 0.5 };
                self.action[0] = self.low[0] + frac * (self.high[0] - self.low[0]);
            }
            None => {
                for (k, a) in action.iter().enumerate() {
                    let a = if a.is_finite() { *a as f64 } else { 0.0 };
                    self.action[k] = a.clamp(self.low[k], self.high[k]);
                }
            }
        }
        self.data.ctrl_mut().copy_from_slice(&self.action);
        self.logic.before_step(&self.data);
        for _ in 0..self.frame_skip {
            self.logic.before_physics(&self.data);
            physics(&mut self.data)?;
            self.logic.after_physics(&mut self.data);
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
        Ok(StepOut { reward, terminated, truncated: !terminated && self.t >= self.episode_steps })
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

    /// The environment's state between two control steps (see [`EnvState`]).
    pub fn save_state(&self) -> EnvState {
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect();
        EnvState {
            mujoco: self.data.snapshot(),
            rng: RngState::of(&self.rng),
            t: self.t,
            terminated: self.terminated,
            warnings: self.warnings,
            last_warn: self.last_warn,
            warnings_total: self.warnings_total,
            ret: self.ret.to_bits(),
            terms: bits(&self.terms),
            task: bits(&self.logic.episode_state()),
        }
    }

    /// Continue from a saved state of an environment of the same point model.
    pub fn restore_state(&mut self, s: &EnvState) -> Result<(), TaskError> {
        let err = |msg: String| TaskError { task: self.kind.name(), msg: format!("saved state: {msg}") };
        if s.terms.len() != self.terms.len() {
            return Err(err(format!("{} reward terms, the task has {}", s.terms.len(), self.terms.len())));
        }
        self.data.restore(&s.mujoco).map_err(|e| err(e.to_string()))?;
        self.rng = s.rng.rng().ok_or_else(|| err("the generator's position is not a number".into()))?;
        self.t = s.t;
        self.terminated = s.terminated;
        self.warnings = s.warnings;
        self.last_warn = s.last_warn;
        self.warnings_total = s.warnings_total;
        self.ret = f64::from_bits(s.ret);
        for (t, b) in self.terms.iter_mut().zip(&s.terms) {
            *t = f64::from_bits(*b);
        }
        self.logic.set_episode_state(&s.task.iter().map(|b| f64::from_bits(*b)).collect::<Vec<_>>());
        Ok(())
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

    /// The classic Pendulum's update (Gymnasium `Pendulum-v1.step`), state (θ, θ̇).
    fn classic_pendulum(th: f64, thd: f64, u: f64) -> (f64, f64) {
        let (g, m, l, dt) = (10.0, 1.0, 1.0, 0.05);
        let u = u.clamp(-2.0, 2.0);
        let thd = (thd + (3.0 * g / (2.0 * l) * th.sin() + 3.0 / (m * l * l) * u) * dt).clamp(-8.0, 8.0);
        (th + thd * dt, thd)
    }

    #[test]
    fn nominal_pendulum_is_the_classic_update_step_for_step() {
        // Gymnasium's Pendulum-v1 update from MuJoCo's state at every step of an episode
        // whose fixed torque sequence swings the pole through the velocity clip and over
        // the top. The one-step difference is the thin cylinder's extra inertia m r²/4
        // (7.5e-5 of the rod's): below 1e-5 rad and 1e-4 rad/s.
        let mut e = env("pendulum", "nominal", 0);
        let mut obs = [0f32; 3];
        e.reset(&mut obs);
        let (mut clipped, mut err_q, mut err_v) = (0, 0.0f64, 0.0f64);
        for k in 0..200 {
            let u = if (k / 15) % 2 == 0 { 2.0 } else { -2.0 } * if k < 120 { 1.0 } else { 1.7 };
            let (th, thd) = classic_pendulum(e.data.qpos()[0], e.data.qvel()[0], u);
            e.step(&[u as f32], &mut obs);
            clipped += (thd.abs() == 8.0) as usize;
            assert_eq!(e.data.qvel()[0].abs() == 8.0, thd.abs() == 8.0, "the clip binds at the same steps (step {k})");
            err_q = err_q.max((e.data.qpos()[0] - th).abs());
            err_v = err_v.max((e.data.qvel()[0] - thd).abs());
        }
        assert!(clipped > 5, "the sequence must reach the velocity clip ({clipped} steps)");
        assert!(err_q < 1e-5 && err_v < 1e-4, "MuJoCo vs the classic update: {err_q:e} rad, {err_v:e} rad/s");
        assert_eq!(e.action_bounds(), (&[-2.0][..], &[2.0][..]));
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
    fn pendulum_reward_keeps_the_classic_balance_at_every_point() {
        // Nominal: Gymnasium's `-(angle_normalize(th)**2 + .1 * thdot**2 + .001 * u**2)`
        // to the last bit, on every step of an episode.
        let mut e = env("pendulum", "nominal", 3);
        let mut obs = [0f32; 3];
        e.reset(&mut obs);
        for k in 0..200 {
            let u = [1.7f32, -2.0, 0.3][k % 3];
            let (th, thd, uf) = (pendulum::wrap(e.data.qpos()[0]), e.data.qvel()[0], f64::from(u));
            let classic = -(th * th + 0.1 * (thd * thd) + 0.001 * (uf * uf));
            assert_eq!(e.step(&[u], &mut obs).reward, classic, "step {k}");
        }
        // Every point: full torque costs the classic 0.004 (against the angle's π²) and
        // the velocity clip the classic 6.4, whatever the point's limits in N·m, rad/s.
        let f = Family::shipped("pendulum").unwrap();
        let base = compile_base(&f).unwrap();
        for p in &f.points {
            let mut e = compile_point(&f, &base, p).unwrap().env(&f, 0).unwrap();
            e.reset(&mut obs);
            let m = e.data.model().clone();
            let (u_max, speed) = (e.action_bounds().1[0], m.numeric(m.id(crate::mujoco::Obj::Numeric, "max_speed").unwrap())[0]);
            e.data.qvel_mut()[0] = speed;
            e.step(&[u_max as f32], &mut obs);
            let [_, velocity, control] = e.step_terms[..] else { panic!("three terms") };
            assert!((control + 0.004).abs() < 1e-9, "point {}: full torque {u_max} N·m costs {}", p.id, -control);
            assert!((velocity + 6.4).abs() < 1e-9, "point {}: the clip {speed} rad/s costs {}", p.id, -velocity);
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
                assert!(obs[2].abs() as f64 > cartpole::THETA_LIMIT || obs[0].abs() as f64 > cartpole::X_LIMIT);
                break;
            }
            assert!(n < 500, "an unforced pole must fall");
        }
        let ep = e.episode();
        assert!(ep.terminated);
        assert_eq!(ep.ret, n as f64);
        assert_eq!(ep.metric("balanced_fraction"), Some((n - 1) as f64 / 500.0));
    }

    /// Gym's `CartPole.step` (its code, transcribed): the classic equations, then
    /// `kinematics_integrator = "euler"` (explicit) or the semi-implicit variant.
    fn gym_cartpole_step(s: [f64; 4], force: f64, euler: bool) -> [f64; 4] {
        let (gravity, masscart, masspole, length, tau) = (9.8, 1.0, 0.1, 0.5, 0.02);
        let (total_mass, polemass_length) = (masspole + masscart, masspole * length);
        let [mut x, mut x_dot, mut theta, mut theta_dot] = s;
        let (sintheta, costheta) = theta.sin_cos();
        let temp = (force + polemass_length * theta_dot * theta_dot * sintheta) / total_mass;
        let thetaacc = (gravity * sintheta - costheta * temp) / (length * (4.0 / 3.0 - masspole * costheta * costheta / total_mass));
        let xacc = temp - polemass_length * thetaacc * costheta / total_mass;
        if euler {
            x += tau * x_dot;
            x_dot += tau * xacc;
            theta += tau * theta_dot;
            theta_dot += tau * thetaacc;
        } else {
            x_dot += tau * xacc;
            x += tau * x_dot;
            theta_dot += tau * thetaacc;
            theta += tau * theta_dot;
        }
        [x, x_dot, theta, theta_dot]
    }

    /// The classic cart-pole under `integrator`, against Gym's step from the same state
    /// each step and against the oracle's model of it; returns the largest error.
    fn classic_step_for_step(integrator: KinematicsIntegrator) -> f64 {
        let euler = integrator == KinematicsIntegrator::Euler;
        let p = crate::oracle::CartpoleParams { cart: 1.0, pole: 0.1, half_length: 0.5, g: 9.8, force: 10.0, dt: 0.02, explicit: euler };
        let f = Family::shipped("cartpole").unwrap();
        let m = Arc::new(compile_base(&f).unwrap());
        let mut e = Env::with_integrator(TaskKind::Cartpole, m, f.frame_skip, f.episode_steps, integrator, 7).unwrap();
        assert_eq!(e.action_space(), ActionSpace::Discrete { n: 2 });
        let mut obs = [0f32; 4];
        e.reset(&mut obs);
        let (mut max_err, mut n): (f64, usize) = (0.0, 0);
        for k in 0..500 {
            let d = e.data();
            let s = [d.qpos()[0], d.qvel()[0], d.qpos()[1], d.qvel()[1]];
            // Push towards the fall, wrongly every seventh step: long episodes that visit
            // varied states.
            let a = ((s[2] + 0.5 * s[3] > 0.0) != (k % 7 == 0)) as u8 as f32;
            let force = if a == 1.0 { 10.0 } else { -10.0 };
            let want = gym_cartpole_step(s, force, euler);
            let oracle = p.step(s, force);
            assert!(want.iter().zip(&oracle).all(|(w, o)| (w - o).abs() < 1e-12), "the oracle's model is Gym's: {want:?} vs {oracle:?}");
            let out = e.step(&[a], &mut obs);
            let d = e.data();
            let got = [d.qpos()[0], d.qvel()[0], d.qpos()[1], d.qvel()[1]];
            max_err = got.iter().zip(&want).map(|(g, w)| (g - w).abs()).fold(max_err, f64::max);
            assert_eq!(obs, got.map(|v| v as f32), "observation order x, x_dot, theta, theta_dot");
            n += 1;
            if out.terminated || out.truncated {
                break;
            }
        }
        assert!(n > 20, "{n} steps");
        max_err
    }

    #[test]
    fn nominal_cartpole_is_the_classic_discrete_task_step_for_step() {
        // Gym's CartPole equations from the same state each step: MuJoCo agrees to 1e-4
        // in every state component (the thin cylinder pole's inertia differs from the
        // classic rod's by 7.5e-5), under either integrator. The base model is the
        // classic (the family's nominal member has 50 N: the classic 10 N is not among
        // the thesis's force values).
        for integrator in [KinematicsIntegrator::SemiImplicitEuler, KinematicsIntegrator::Euler] {
            let err = classic_step_for_step(integrator);
            assert!(err < 1e-4, "{}: MuJoCo vs Gym's equations: max one-step error {err:e}", integrator.name());
        }
        // The two integrators are two tasks: from the same start and actions they part.
        let run = |i: KinematicsIntegrator| {
            let f = Family::shipped("cartpole").unwrap();
            let mut e = Env::with_integrator(TaskKind::Cartpole, Arc::new(compile_base(&f).unwrap()), 1, 500, i, 7).unwrap();
            let mut obs = [0f32; 4];
            e.reset(&mut obs);
            (0..10).for_each(|k| {
                e.step(&[(k % 2) as f32], &mut obs);
            });
            obs
        };
        assert_ne!(run(KinematicsIntegrator::Euler), run(KinematicsIntegrator::SemiImplicitEuler));
        // Only the cart-pole tasks have the choice.
        let f = Family::shipped("pendulum").unwrap();
        let err = Env::with_integrator(TaskKind::Pendulum, Arc::new(compile_base(&f).unwrap()), 1, 200, KinematicsIntegrator::Euler, 0)
            .err()
            .unwrap();
        assert_eq!(err.to_string(), "task `pendulum` cannot run on this model: only the cart-pole tasks have an explicit-Euler integrator");
    }

    #[test]
    fn a_guarded_engine_error_is_returned_and_the_environment_refuses_more() {
        // The half-cheetah with a MuJoCo stack too small for its contacts: it loads and
        // resets (no contacts), then overflows when the feet touch the ground. (MuJoCo
        // logs the error to MUJOCO_LOG.TXT in the crate's directory: .gitignore'd.)
        let f = Family::shipped("half_cheetah").unwrap();
        let xml = f.model_xml.replace(r#"nstack="6000""#, r#"nstack="400""#);
        assert_ne!(xml, f.model_xml);
        let m = Arc::new(crate::mujoco::load_xml(&xml).unwrap());
        let mut e = Env::new(TaskKind::HalfCheetah, m, f.frame_skip, f.episode_steps, 0).unwrap();
        let (mut obs, act) = (vec![0f32; e.obs_dim()], vec![1f32; e.act_dim()]);
        let err = (0..100).find_map(|_| e.try_step(&act, &mut obs).err()).expect("the stack overflows");
        assert_eq!(
            err.to_string(),
            "task `half_cheetah` cannot run on this model: MuJoCo engine error: Stack overflow (the environment is unusable now)"
        );
        let again = e.try_reset(&mut obs).unwrap_err().to_string();
        assert!(again.contains("unusable after a MuJoCo engine error (MuJoCo engine error: Stack overflow): make a new one"), "{again}");
    }

    #[test]
    fn a_restored_environment_continues_bit_for_bit_across_episodes() {
        use rand::Rng;
        for (name, _) in famjoco_family::SHIPPED_FAMILIES {
            let f = Family::shipped(name).unwrap();
            if f.task == TaskKind::External {
                continue;
            }
            // Different seeds: everything that matters must come from the saved state.
            let (mut a, mut b) = (env(name, "nominal", 1), env(name, "nominal", 2));
            let mut obs = vec![0f32; a.obs_dim()];
            a.reset(&mut obs);
            let mut rng = SeededRng::seed_from_u64(3);
            let mut act = vec![0f32; a.act_dim()];
            let draw = |act: &mut [f32], rng: &mut SeededRng| act.iter_mut().for_each(|x| *x = rng.gen_range(-1.0..1.0));
            for _ in 0..(a.episode_steps() / 2 + 3) {
                draw(&mut act, &mut rng);
                let s = a.step(&act, &mut obs);
                if s.truncated || s.terminated {
                    a.reset(&mut obs);
                }
            }
            let json = serde_json::to_string(&a.save_state()).unwrap();
            let mut saved: EnvState = serde_json::from_str(&json).unwrap();
            saved.mujoco = a.save_state().mujoco;
            b.restore_state(&saved).unwrap();
            let mut obs_b = obs.clone();
            let run = |e: &mut Env, obs: &mut Vec<f32>, rng: &mut SeededRng| {
                let mut act = vec![0f32; e.act_dim()];
                let mut out = Vec::new();
                for _ in 0..(2 * e.episode_steps()) {
                    act.iter_mut().for_each(|x| *x = rng.gen_range(-1.0..1.0));
                    let s = e.step(&act, obs);
                    out.extend(obs.iter().map(|x| x.to_bits() as u64));
                    out.push(s.reward.to_bits());
                    if s.terminated || s.truncated {
                        let ep = e.episode();
                        out.extend(ep.metrics.iter().map(|(_, v)| v.to_bits()));
                        out.push(ep.steps as u64);
                        e.reset(obs);
                        out.extend(obs.iter().map(|x| x.to_bits() as u64));
                    }
                }
                out.push(e.warnings_total());
                out
            };
            let mut rng_b = rng.clone();
            assert_eq!(run(&mut a, &mut obs, &mut rng), run(&mut b, &mut obs_b, &mut rng_b), "{name}");
        }
    }

    #[test]
    fn a_state_of_another_task_is_refused() {
        let saved = env("cartpole", "nominal", 0).save_state();
        let e = env("half_cheetah", "nominal", 0).restore_state(&saved).unwrap_err().to_string();
        assert!(e.starts_with("task `half_cheetah` cannot run on this model: saved state: 1 reward terms, the task has 2"), "{e}");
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
