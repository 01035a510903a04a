//! `famjoco._famjoco`, the extension module under the Python package `famjoco`: the
//! families ([`family`]), one point MDP's environment ([`env`]) and many
//! ([`vec_env`]), the CLI's evaluation protocol ([`evaluate`]), a job's saved policy
//! ([`policy`]), selection and
//! aggregation ([`scores`]). The Python side (`python/famjoco/`) wraps them as
//! Gymnasium environments and plain Python objects; structured values cross as JSON
//! (the same serialization the CLI prints with `--json`), arrays as NumPy `float32`.

mod env;
mod evaluate;
mod family;
mod policy;
mod scores;
mod vec_env;

use pyo3::create_exception;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;

create_exception!(_famjoco, FamilyError, PyValueError, "A family, family file or point famjoco refuses (the CLI's message).");
create_exception!(_famjoco, PolicyError, PyValueError, "A policy whose action has the wrong shape, or is not finite.");
create_exception!(_famjoco, SimulationError, PyRuntimeError, "MuJoCo refused a point's model, or the task cannot run on it.");

/// The MuJoCo this module runs (version and where it comes from), as every evaluation
/// result records it.
#[pyfunction]
fn mujoco() -> (String, &'static str) {
    (famjoco_sim::mujoco::version(), "Debian libmujoco-dev (linked at build time)")
}

#[pymodule]
fn _famjoco(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("FamilyError", py.get_type::<FamilyError>())?;
    m.add("PolicyError", py.get_type::<PolicyError>())?;
    m.add("SimulationError", py.get_type::<SimulationError>())?;
    m.add_class::<family::Family>()?;
    m.add_class::<env::Env>()?;
    m.add_class::<vec_env::VecEnv>()?;
    m.add_class::<policy::SavedPolicy>()?;
    m.add_function(wrap_pyfunction!(policy::job, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate::evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(scores::select, m)?)?;
    m.add_function(wrap_pyfunction!(scores::aggregate, m)?)?;
    m.add_function(wrap_pyfunction!(scores::write_report, m)?)?;
    m.add_function(wrap_pyfunction!(mujoco, m)?)?;
    m.add_function(wrap_pyfunction!(family::shipped, m)?)?;
    Ok(())
}
