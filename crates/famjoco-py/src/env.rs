//! One point MDP's environment: famjoco's own task on the point's compiled-and-verified
//! model, stepped in Rust. The Python class `famjoco.FamjocoEnv` is the Gymnasium face
//! of this one.

use crate::family::Family;
use crate::{PolicyError, SimulationError};
use famjoco_sim::evaluate::summarize;
use famjoco_sim::mujoco::{Model, Obj};
use famjoco_sim::tasks::{ActionSpace, Env as TaskEnv};
use numpy::{PyArray1, PyReadonlyArray1};
use pyo3::prelude::*;
use std::sync::Arc;

/// MuJoCo's data is not shared between threads: the object stays on the thread that
/// made it (as a Gymnasium environment is used).
#[pyclass(module = "famjoco._famjoco", unsendable)]
pub struct Env {
    family: Arc<famjoco_family::Family>,
    point: usize,
    env: TaskEnv,
    obs: Vec<f32>,
}

/// An action of `env`'s space, checked: its length, and every value finite.
pub(crate) fn check_action(env: &TaskEnv, action: &[f32]) -> PyResult<()> {
    check_action_of(env.kind(), env.action_space(), action)
}

/// An action of task `kind`'s action space `space`, checked.
pub(crate) fn check_action_of(kind: famjoco_family::TaskKind, space: ActionSpace, action: &[f32]) -> PyResult<()> {
    let (dim, want) = match space {
        ActionSpace::Discrete { n } => (1, format!("one index in 0..{n}")),
        ActionSpace::Continuous { dim } => (dim, format!("{dim} values")),
    };
    if action.len() != dim {
        return Err(PolicyError::new_err(format!("an action of {} values; task `{}` takes {want}", action.len(), kind.name())));
    }
    if let Some(x) = action.iter().find(|x| !x.is_finite()) {
        return Err(PolicyError::new_err(format!("a non-finite action value ({x})")));
    }
    Ok(())
}

/// The physical parameters of a compiled model that a family's features set, read
/// back from MuJoCo's own model fields (not from the family file), as JSON: gravity,
/// each body's mass, each geom's friction (sliding, torsional, rolling) and size, each
/// actuator's gear and control range — by name.
pub(crate) fn physics_json(m: &Model) -> String {
    let rows = |obj: Obj, n: usize, v: &[f64], w: usize| -> serde_json::Map<String, serde_json::Value> {
        (0..n).map(|i| (m.name(obj, i), serde_json::json!(v[w * i..w * (i + 1)]))).collect()
    };
    let (nb, ng, nu) = (m.nbody(), m.ngeom(), m.nu());
    let mass: serde_json::Map<String, serde_json::Value> =
        (0..nb).map(|b| (m.name(Obj::Body, b), serde_json::json!(m.body_mass()[b]))).collect();
    let gear: serde_json::Map<String, serde_json::Value> =
        (0..nu).map(|a| (m.name(Obj::Actuator, a), serde_json::json!(m.actuator_gear()[6 * a]))).collect();
    serde_json::json!({
        "gravity": m.gravity(),
        "body_mass": mass,
        "geom_friction": rows(Obj::Geom, ng, m.geom_friction(), 3),
        "geom_size": rows(Obj::Geom, ng, m.geom_size(), 3),
        "actuator_gear": gear,
        "actuator_ctrlrange": rows(Obj::Actuator, nu, m.actuator_ctrlrange(), 2),
    })
    .to_string()
}

#[pymethods]
impl Env {
    /// The compiled model's physical parameters, as MuJoCo holds them (JSON).
    fn physics_json(&self) -> String {
        physics_json(self.env.data().model())
    }

    /// Point `point` of `family`, its generator seeded with `seed`.
    #[new]
    fn new(family: &Family, point: &str, seed: u64) -> PyResult<Env> {
        let (id, pm) = family.compile(point)?;
        let env = pm.env(&family.f, seed).map_err(|e| SimulationError::new_err(e.to_string()))?;
        let obs = vec![0.0; env.obs_dim()];
        Ok(Env { family: family.f.clone(), point: id, env, obs })
    }

    /// Start an episode (re-seeding the generator first when `seed` is given) and
    /// return its first observation.
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<u64>) -> PyResult<Bound<'py, PyArray1<f32>>> {
        if let Some(s) = seed {
            self.env = self.env.fork(s).map_err(|e| SimulationError::new_err(e.to_string()))?;
        }
        self.env.try_reset(&mut self.obs).map_err(|e| SimulationError::new_err(e.to_string()))?;
        Ok(PyArray1::from_slice(py, &self.obs))
    }

    /// One control step: (observation, reward, terminated, truncated).
    fn step<'py>(&mut self, py: Python<'py>, action: PyReadonlyArray1<'py, f32>) -> PyResult<(Bound<'py, PyArray1<f32>>, f64, bool, bool)> {
        let a = action.as_slice()?;
        check_action(&self.env, a)?;
        let s = self.env.try_step(a, &mut self.obs).map_err(|e| SimulationError::new_err(e.to_string()))?;
        Ok((PyArray1::from_slice(py, &self.obs), s.reward, s.terminated, s.truncated))
    }

    /// The current (or just finished) episode: its return, length, metrics and reward
    /// terms, and its score as the family computes it, as JSON.
    fn episode_json(&self) -> String {
        let ep = self.env.episode();
        let ev = summarize(&self.family, std::slice::from_ref(&ep));
        serde_json::json!({ "episode": ep, "summary": ev }).to_string()
    }

    /// Seconds for `n` steps with a fixed action, all in Rust (no Python per step): the
    /// baseline the Python step's overhead is measured against.
    fn time_rust_steps(&mut self, action: PyReadonlyArray1<'_, f32>, n: usize) -> PyResult<f64> {
        let a = action.as_slice()?.to_vec();
        check_action(&self.env, &a)?;
        let t = std::time::Instant::now();
        for _ in 0..n {
            let s = self.env.step(&a, &mut self.obs);
            if s.terminated || s.truncated {
                self.env.reset(&mut self.obs);
            }
        }
        Ok(t.elapsed().as_secs_f64())
    }

    #[getter]
    fn point(&self) -> usize {
        self.point
    }
    #[getter]
    fn obs_dim(&self) -> usize {
        self.env.obs_dim()
    }
    #[getter]
    fn act_dim(&self) -> usize {
        self.env.act_dim()
    }
    /// The number of choices of a discrete task, `None` for a continuous one.
    #[getter]
    fn discrete(&self) -> Option<usize> {
        match self.env.action_space() {
            ActionSpace::Discrete { n } => Some(n),
            ActionSpace::Continuous { .. } => None,
        }
    }
    /// The control range of each action dimension.
    #[getter]
    fn action_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        let (l, h) = self.env.action_bounds();
        (l.to_vec(), h.to_vec())
    }
    #[getter]
    fn episode_steps(&self) -> usize {
        self.env.episode_steps()
    }
    /// Control steps per second of simulated time (MuJoCo's timestep × frame skip).
    #[getter]
    fn control_dt(&self) -> f64 {
        self.env.data().model().timestep() * self.env.frame_skip() as f64
    }
}
