//! Selection, aggregation and the report from Python, as `famjoco select`, `famjoco
//! aggregate` and `famjoco report` compute them (the same crate, the same seeds): a
//! selection file's text, the headline (overall performance with its interval,
//! per-point means, failure mass, ranks) of a table of raw scores, and the report
//! directory.

use crate::family::Family;
use crate::FamilyError;
use famjoco_aggregate::report_dir::{self, ReportSpec};
use famjoco_aggregate::select::{select as choose, SelMethod, SelectionFile};
use famjoco_aggregate::{report, ScoreTable};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// `famjoco select FAMILY --budget B --method M --seed S --seeds-per-point N
/// --restarts R`: the selection file's text, its points (JSON) and any warning `famjoco select` prints.
#[pyfunction]
#[pyo3(signature = (family, budget, method="m3", seed=0, seeds_per_point=1, restarts=10))]
pub fn select(
    family: &Family,
    budget: usize,
    method: &str,
    seed: u64,
    seeds_per_point: usize,
    restarts: usize,
) -> PyResult<(String, String, Option<String>)> {
    let f = &family.f;
    let m = SelMethod::from_name(method)
        .ok_or_else(|| PyValueError::new_err(format!("unknown selection method `{method}` (m1, m2, m3, m2u)")))?;
    let k = budget / seeds_per_point.max(1);
    if k == 0 || restarts == 0 {
        return Err(PyValueError::new_err(format!(
            "budget {budget} with {seeds_per_point} seeds per point leaves no point to train (K = 0)"
        )));
    }
    let p: Vec<f64> = f.points.iter().map(|x| x.importance).collect();
    let warning = (m == SelMethod::M3).then(|| famjoco_aggregate::select::m3_dimension_warning(f, k)).flatten();
    let chosen = choose(m, f, &p, k, seed, restarts);
    let file = SelectionFile::new(f, m, budget, seeds_per_point, seed, &chosen);
    let points = serde_json::to_string(&file.points).map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok((file.to_text(), points, warning))
}

/// The score table of raw scores `(method, [seed][point])` in the caller's method order
/// (the bootstrap's seed follows it, as a table's row order does; NaN: not run), over
/// the whole family or a selection file's points and weights; and the estimate's
/// description.
fn table(family: &Family, scores: &[(String, Vec<Vec<f64>>)], selection: Option<&std::path::Path>) -> PyResult<(ScoreTable, String)> {
    let f = &family.f;
    let mut t = ScoreTable::new((**f).clone(), "Python scores");
    for (m, rows) in scores {
        for (s, row) in rows.iter().enumerate() {
            if row.len() != f.points.len() {
                return Err(PyValueError::new_err(format!(
                    "scores[{m:?}][{s}] has {} points; family `{}` has {}",
                    row.len(),
                    f.name,
                    f.points.len()
                )));
            }
            for (i, v) in row.iter().enumerate().filter(|(_, v)| !v.is_nan()) {
                t.push_raw(m, i, *v);
            }
        }
    }
    let mut estimate = "full family".to_string();
    if let Some(path) = selection {
        let sel = SelectionFile::load(path, f).map_err(|e| FamilyError::new_err(e.to_string()))?;
        estimate = t.use_selection(&sel, path);
    }
    Ok((t, estimate))
}

/// What `famjoco aggregate … --format json` prints for the same table: the headline.
#[pyfunction]
#[pyo3(signature = (family, scores, selection=None, reps=2000, level=0.95, seed=0))]
pub fn aggregate(
    family: &Family,
    scores: Vec<(String, Vec<Vec<f64>>)>,
    selection: Option<std::path::PathBuf>,
    reps: usize,
    level: f64,
    seed: u64,
) -> PyResult<String> {
    let (t, estimate) = table(family, &scores, selection.as_deref())?;
    let h = report::headline(&t, &estimate, reps, level, seed).map_err(|e| PyValueError::new_err(e.to_string()))?;
    serde_json::to_string(&h).map_err(|e| PyValueError::new_err(e.to_string()))
}

/// The report directory `famjoco report` writes for the same table (`report.md`, the
/// charts, the headline, contributions, and the sensitivity table over the whole family
/// — not over a selection, which has no ground truth). Returns `report.md`'s path.
#[pyfunction]
#[pyo3(signature = (family, scores, out, selection=None, reps=2000, sensitivity_reps=50, seed=0))]
pub fn write_report(
    family: &Family,
    scores: Vec<(String, Vec<Vec<f64>>)>,
    out: std::path::PathBuf,
    selection: Option<std::path::PathBuf>,
    reps: usize,
    sensitivity_reps: usize,
    seed: u64,
) -> PyResult<std::path::PathBuf> {
    let (t, estimate) = table(family, &scores, selection.as_deref())?;
    let spec = ReportSpec {
        estimate: &estimate,
        reps,
        sensitivity_reps: selection.is_none().then_some(sensitivity_reps),
        seed,
        provenance: Vec::new(),
    };
    report_dir::write(&out, &t, &spec).map_err(|e| match e.is_usage() {
        true => PyValueError::new_err(e.to_string()),
        false => pyo3::exceptions::PyOSError::new_err(e.to_string()),
    })
}
