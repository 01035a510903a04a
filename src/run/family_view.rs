//! `famjoco family-view`: the per-point scores of a results directory over two context
//! features, one layer per method, as a recording.

use crate::aggregate::ScoreTable;
use crate::recording::{Mode, Recording};
use crate::results::Layout;
use crate::Error;
use std::collections::BTreeMap;
use std::path::Path;

/// Per method, the mean normalized score of each point over its `ok` seeds (the score
/// table's own per-point means), drawn over features `x` and `y` into `out`.
pub fn family_view(results: &Path, x: &str, y: &str, out: &Path) -> Result<BTreeMap<String, Vec<(usize, f64)>>, Error> {
    let l = Layout::new(results);
    let family = crate::results::dir::recorded_family(&l)?;
    let feat = |name: &str| {
        family.features.iter().position(|f| f.name == name).ok_or_else(|| {
            Error::Usage(format!(
                "unknown feature `{name}` (family `{}` has: {})",
                family.name,
                family.features.iter().map(|f| f.name.as_str()).collect::<Vec<_>>().join(", ")
            ))
        })
    };
    let (xi, yi) = (feat(x)?, feat(y)?);
    let table = ScoreTable::from_results(family.clone(), results).map_err(|e| match e {
        crate::aggregate::TableError::Bad { msg, .. } if msg.starts_with("no finished") => {
            Error::Usage(format!("{}: no finished (status ok) records", results.display()))
        }
        e => e.into(),
    })?;
    let by_method: BTreeMap<String, Vec<(usize, f64)>> = table
        .methods
        .iter()
        .enumerate()
        .map(|(m, name)| (name.clone(), table.point_means(m).into_iter().enumerate().filter_map(|(p, s)| s.map(|s| (p, s))).collect()))
        .collect();
    let rec = Recording::open(Mode::Save, out, &format!("{} family view", family.name))?;
    rec.family_views(&family, &by_method, xi, yi);
    rec.finish()?;
    Ok(by_method)
}
