//! The CLI's evaluation protocol from Python: the episodes of `famjoco rollout` (the
//! same environment seed, the same fixed policies and their streams), for a fixed
//! policy by name or any callable `obs -> action`.

use crate::family::Family;
use crate::policy::SavedPolicy;
use crate::{PolicyError, SimulationError};
use famjoco_sim::evaluate::{episode, summarize, Actor, RandomPolicy};
use famjoco_sim::oracle::Oracle;
use famjoco_sim::tasks::Env;
use numpy::{PyArray1, PyArrayMethods};
use pyo3::prelude::*;

/// What acts: one of the CLI's fixed policies, or a Python callable.
enum Acting<'py> {
    Zero,
    Random(Box<RandomPolicy>),
    Oracle(Box<Oracle>),
    /// A policy a famjoco job saved, acting in Rust exactly as in the job's evaluation.
    Saved(famjoco_sim::policy::Policy),
    Callable(Bound<'py, PyAny>),
}

/// The episode loop's actor; a callable's exception (or a bad action) stops the episode
/// and is kept to be raised.
struct PyActor<'py> {
    acting: Acting<'py>,
    error: Option<PyErr>,
}

/// `policy(obs)` as action values: a number (a discrete index, or a one-dimensional
/// action) or anything `numpy.asarray` makes numbers of, flattened.
fn call_policy(f: &Bound<'_, PyAny>, obs: &[f32], action: &mut [f32]) -> PyResult<()> {
    let py = f.py();
    let out = f.call1((PyArray1::from_slice(py, obs),))?;
    // A Python number directly; anything else (arrays, lists, NumPy scalars) through
    // NumPy: `float()` of a one-element array is deprecated in NumPy ≥ 1.25.
    let number = out.is_instance_of::<pyo3::types::PyFloat>() || out.is_instance_of::<pyo3::types::PyInt>();
    let values: Vec<f32> = if number {
        vec![out.extract::<f64>()? as f32]
    } else {
        let arr = py.import("numpy")?.call_method1("asarray", (out, "float32"))?.call_method0("ravel")?;
        arr.downcast::<PyArray1<f32>>()?.readonly().as_slice()?.to_vec()
    };
    if values.len() != action.len() {
        return Err(PolicyError::new_err(format!("the policy returned {} action values; the task takes {}", values.len(), action.len())));
    }
    if let Some(x) = values.iter().find(|x| !x.is_finite()) {
        return Err(PolicyError::new_err(format!("the policy returned a non-finite action value ({x})")));
    }
    action.copy_from_slice(&values);
    Ok(())
}

impl Actor for PyActor<'_> {
    fn start(&mut self, _env: &Env) {
        // The oracle's clock starts with each episode, as in `famjoco rollout`.
        if let Acting::Oracle(o) = &mut self.acting {
            o.reset();
        }
    }
    fn act(&mut self, obs: &[f32], action: &mut [f32]) -> bool {
        match &mut self.acting {
            Acting::Zero => action.iter_mut().for_each(|x| *x = 0.0),
            Acting::Random(r) => r.act(action),
            Acting::Oracle(o) => o.act(obs, action),
            Acting::Saved(p) => p.act(obs, action),
            Acting::Callable(f) => {
                if let Err(e) = call_policy(f, obs, action) {
                    self.error = Some(e);
                    return false;
                }
            }
        }
        true
    }
}

/// `episodes` episodes of `policy` on `point` of `family` from environment seed
/// `seed`: `"zero"`, `"random"` and `"oracle"` are `famjoco rollout`'s policies (the
/// same streams), a `SavedPolicy` acts as in its job's evaluation, anything else is
/// called as `policy(obs) -> action`. Returns the
/// per-episode statistics and their summary (score, metrics, engine resets) as JSON,
/// as `famjoco rollout --json` prints them.
#[pyfunction]
#[pyo3(signature = (family, point, policy, episodes=10, seed=0))]
pub fn evaluate(family: &Family, point: &str, policy: Bound<'_, PyAny>, episodes: usize, seed: u64) -> PyResult<String> {
    if episodes == 0 {
        return Err(pyo3::exceptions::PyValueError::new_err("episodes must be at least 1"));
    }
    let (id, pm) = family.compile(point)?;
    let f = &family.f;
    let mut env = pm.env(f, seed).map_err(|e| SimulationError::new_err(e.to_string()))?;
    if let Ok(saved) = policy.downcast::<SavedPolicy>() {
        let p = saved.get().policy.clone();
        p.fits(env.obs_dim(), env.action_space()).map_err(|e| PolicyError::new_err(format!("{}: {e}", saved.get().path().display())))?;
        return run(family, id, &mut env, PyActor { acting: Acting::Saved(p), error: None }, "saved", episodes, seed);
    }
    let (name, acting) = match policy.extract::<String>().ok().as_deref() {
        Some("zero") => ("zero".to_string(), Acting::Zero),
        Some("random") => ("random".to_string(), Acting::Random(Box::new(RandomPolicy::new(&env, seed)))),
        Some("oracle") => {
            let o = Oracle::new(&env).map_err(|e| SimulationError::new_err(e.to_string()))?;
            ("oracle".to_string(), Acting::Oracle(Box::new(o)))
        }
        Some(other) => return Err(PolicyError::new_err(format!("unknown policy `{other}` (zero, random, oracle, or a callable)"))),
        None => ("callable".to_string(), Acting::Callable(policy)),
    };
    run(family, id, &mut env, PyActor { acting, error: None }, &name, episodes, seed)
}

/// The episodes and their summary, as JSON.
fn run(family: &Family, id: usize, env: &mut Env, mut actor: PyActor<'_>, name: &str, episodes: usize, seed: u64) -> PyResult<String> {
    let f = &family.f;
    let mut eps = Vec::with_capacity(episodes);
    for _ in 0..episodes {
        match episode(env, &mut actor) {
            Some(ep) => eps.push(ep),
            None => return Err(actor.error.take().expect("an actor stops only on an error")),
        }
    }
    let ev = summarize(f, &eps);
    let context: serde_json::Map<String, serde_json::Value> =
        f.features.iter().zip(&f.points[id].context).map(|(ft, v)| (ft.name.clone(), serde_json::json!(v))).collect();
    let (version, source) = (famjoco_sim::mujoco::version(), "Debian libmujoco-dev (linked at build time)");
    let v = serde_json::json!({
        "family": f.name, "point": id, "context": context, "policy": name, "seed": seed,
        "episodes": eps, "summary": ev, "mujoco": { "version": version, "source": source },
    });
    Ok(v.to_string())
}
