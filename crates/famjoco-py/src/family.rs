//! A family as Python sees it: loaded and validated exactly as the CLI loads it (the
//! same messages, raised as `FamilyError`), its description as JSON, and each point's
//! compiled-and-verified model.

use crate::{FamilyError, SimulationError};
use famjoco_sim::point_model::{compile_base, compile_point, PointModel};
use pyo3::prelude::*;
use std::sync::Arc;

#[pyclass(module = "famjoco._famjoco", frozen)]
pub struct Family {
    pub(crate) f: Arc<famjoco_family::Family>,
}

/// The shipped families' names.
#[pyfunction]
pub fn shipped() -> Vec<&'static str> {
    famjoco_family::SHIPPED_FAMILIES.iter().map(|(n, _)| *n).collect()
}

impl Family {
    /// A family already loaded and validated (a results directory's recorded one).
    pub(crate) fn of(f: famjoco_family::Family) -> Family {
        Family { f: Arc::new(f) }
    }

    /// Point `point` (an id, or `nominal` / `generic` / `simplified` / `random`), its
    /// model compiled and checked against its context as the CLI checks it.
    pub(crate) fn compile(&self, point: &str) -> PyResult<(usize, PointModel)> {
        let p = self.f.point(point).map_err(|e| FamilyError::new_err(e.to_string()))?;
        let base = compile_base(&self.f).map_err(|e| SimulationError::new_err(e.to_string()))?;
        let pm = compile_point(&self.f, &base, p).map_err(|e| SimulationError::new_err(e.to_string()))?;
        Ok((p.id, pm))
    }
}

#[pymethods]
impl Family {
    /// A shipped family by `name`, or the family file at `file`.
    #[new]
    #[pyo3(signature = (name=None, file=None))]
    fn new(name: Option<&str>, file: Option<std::path::PathBuf>) -> PyResult<Family> {
        let f = famjoco_family::Family::load(name, file.as_deref()).map_err(|e| FamilyError::new_err(e.to_string()))?;
        Ok(Family { f: Arc::new(f) })
    }

    /// Everything the family file defines, validated (features, points with their
    /// contexts and importance, special points, the score and its anchors), as JSON.
    fn json(&self) -> PyResult<String> {
        serde_json::to_string(&*self.f).map_err(|e| FamilyError::new_err(e.to_string()))
    }

    /// The id of `point` (an id or a special point's name).
    fn point_id(&self, point: &str) -> PyResult<usize> {
        Ok(self.f.point(point).map_err(|e| FamilyError::new_err(e.to_string()))?.id)
    }

    /// The rewritten MJCF of `point`, after its compiled model was checked to carry
    /// the point's context (what `famjoco mjcf` prints).
    fn mjcf(&self, point: &str) -> PyResult<String> {
        Ok(self.compile(point)?.1.xml)
    }

    #[getter]
    fn name(&self) -> &str {
        &self.f.name
    }

    /// The family file's TOML text, as read.
    #[getter]
    fn text(&self) -> &str {
        &self.f.text
    }
}
