//! A policy a famjoco job saved (`policy.safetensors`), read without libtorch by the
//! same code the CLI reads and writes it with (`famjoco_sim::policy`), and the job it
//! belongs to: its record, its point, its evaluation seed and episodes, so that its
//! evaluation can be run again from Python and compared with the record.

use crate::family::Family;
use crate::PolicyError;
use famjoco_results::{read, Layout};
use famjoco_sim::policy::{Output, Policy};
use numpy::{PyArray1, PyReadonlyArray1};
use pyo3::prelude::*;
use std::path::{Path, PathBuf};

/// A saved policy: deterministic, acting on raw observations in the task's units.
#[pyclass(module = "famjoco._famjoco", frozen)]
pub struct SavedPolicy {
    pub(crate) policy: Policy,
    path: PathBuf,
}

#[pymethods]
impl SavedPolicy {
    /// The policy file at `path` (what a job writes as `jobs/KEY/policy.safetensors`).
    #[new]
    fn new(path: PathBuf) -> PyResult<SavedPolicy> {
        let policy = Policy::load(&path).map_err(|e| PolicyError::new_err(e.to_string()))?;
        Ok(SavedPolicy { policy, path })
    }

    /// The action for observation `obs` (float32, `obs_dim` values): the task's action
    /// values, or a discrete policy's chosen index as its one value.
    fn __call__<'py>(&self, py: Python<'py>, obs: PyReadonlyArray1<'py, f32>) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let obs = obs.as_slice()?;
        if obs.len() != self.policy.obs_dim() {
            let (got, want) = (obs.len(), self.policy.obs_dim());
            return Err(PolicyError::new_err(format!("an observation of {got} values; the policy takes {want}")));
        }
        let mut action = vec![0f32; self.action_len()];
        self.policy.act(obs, &mut action);
        Ok(PyArray1::from_slice(py, &action))
    }

    #[getter]
    fn obs_dim(&self) -> usize {
        self.policy.obs_dim()
    }

    /// The network's outputs: action values, or a discrete policy's logits.
    #[getter]
    fn out_dim(&self) -> usize {
        self.policy.out_dim()
    }

    /// How outputs become actions: `tanh_scaled` (SAC, TD3), `clipped` (PPO, TRPO's
    /// Gaussian mean, ARS), `argmax` (a discrete choice).
    #[getter]
    fn output(&self) -> &'static str {
        match self.policy.output {
            Output::TanhScaled => "tanh_scaled",
            Output::Clipped => "clipped",
            Output::Argmax => "argmax",
        }
    }

    #[getter]
    fn normalizes_observations(&self) -> bool {
        self.policy.obs_norm.is_some()
    }

    #[getter]
    pub(crate) fn path(&self) -> &Path {
        &self.path
    }

    fn __repr__(&self) -> String {
        let sizes: Vec<String> =
            std::iter::once(self.policy.obs_dim()).chain(self.policy.layers.iter().map(|l| l.w.nrows())).map(|n| n.to_string()).collect();
        format!("SavedPolicy({}, layers {}, output {})", self.path.display(), sizes.join("→"), self.output())
    }
}

impl SavedPolicy {
    fn action_len(&self) -> usize {
        match self.policy.output {
            Output::Argmax => 1,
            _ => self.policy.out_dim(),
        }
    }
}

/// Job (`point`, `method`, `seed`) of the results directory `results`: the family the
/// run recorded, the job's point id, its record (JSON, as on disk), its saved policy
/// (checked to be the file the job saved), the seed of its evaluation episodes and
/// their number.
#[pyfunction]
pub fn job(results: PathBuf, point: &str, method: &str, seed: u64) -> PyResult<(Family, usize, String, SavedPolicy, u64, usize)> {
    let fail = |e: famjoco_results::ResultsError| PolicyError::new_err(e.to_string());
    let layout = Layout::new(&results);
    let family = famjoco_results::dir::recorded_family(&layout).map_err(fail)?;
    let id = family.point(point).map_err(|e| crate::FamilyError::new_err(e.to_string()))?.id;
    let key = famjoco_results::job_key(id, method.trim(), seed);
    let (record, path) = read::job_policy(&layout, &key).map_err(fail)?;
    let policy = Policy::load(&path).map_err(|e| PolicyError::new_err(e.to_string()))?;
    let eval_seed = famjoco_results::spec::eval_seed(record.settings.seed_scheme.stream(seed, id));
    let episodes = record.settings.eval_episodes;
    let record_file = layout.record(&key);
    let text = std::fs::read_to_string(&record_file).map_err(|e| PolicyError::new_err(format!("{}: {e}", record_file.display())))?;
    Ok((Family::of(family), id, text, SavedPolicy { policy, path }, eval_seed, episodes))
}
