//! `famjoco family-view`: the per-point scores of a results directory over two context
//! features, one layer per method, as a recording.

use crate::aggregate::ScoreTable;
use crate::recording::{Mode, Recording};
use crate::results::Layout;
use crate::Error;
use std::collections::BTreeMap;
use std::path::Path;

/// Per method, the mean normalized score of each point over its `ok` seeds (the score
/// table's own per-point means), drawn over features `x` and `y` (by default the two
/// that vary most among the points) into `out`.
pub fn family_view(results: &Path, x: Option<&str>, y: Option<&str>, out: &Path) -> Result<BTreeMap<String, Vec<(usize, f64)>>, Error> {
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
    let shown: Vec<usize> = by_method.values().flatten().map(|p| p.0).collect();
    let (vx, vy) = crate::family::plotting::varying_pair(&family, &shown);
    let xi = x.map(feat).transpose()?.unwrap_or(vx);
    let yi = y.map(feat).transpose()?.unwrap_or(if xi == vx { vy } else { vx });
    let rec = Recording::open(Mode::Save, out, &format!("{} family view", family.name))?;
    rec.family_views(&family, &by_method, xi, yi);
    rec.finish()?;
    Ok(by_method)
}
