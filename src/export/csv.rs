//! CSV exports.

use crate::aggregate::sensitivity::SensRow;
use crate::family::Family;

/// Write CSV rows into a string (writing into memory cannot fail).
fn to_string(rows: impl IntoIterator<Item = Vec<String>>) -> String {
    let mut w = ::csv::Writer::from_writer(Vec::new());
    for r in rows {
        w.write_record(&r).expect("CSV into memory");
    }
    String::from_utf8(w.into_inner().expect("CSV into memory")).expect("CSV of strings is UTF-8")
}

/// The sensitivity rows, every weighting.
pub fn sensitivity(rows: &[SensRow]) -> String {
    let head = ["weighting", "selection", "budget", "method", "truth", "mean", "std", "abs_error", "reps"].map(String::from).to_vec();
    let body = rows.iter().map(|r| {
        vec![
            r.weighting.name().to_string(),
            r.selection.name().to_string(),
            r.budget.to_string(),
            r.method.clone(),
            r.truth.to_string(),
            r.mean.to_string(),
            r.std.to_string(),
            r.abs_error.to_string(),
            r.reps.to_string(),
        ]
    });
    to_string(std::iter::once(head).chain(body))
}

/// One row per point: id, context by feature, derived features, importance, the
/// oracle's score and episodes solved (when computed), special names.
pub fn points(f: &Family, oracle: Option<&[crate::oracle::OracleScore]>) -> String {
    let mut head = vec!["id".to_string()];
    head.extend(f.features.iter().map(|x| x.name.clone()));
    head.extend(f.derived.iter().map(|x| x.name.clone()));
    head.push("importance".to_string());
    if oracle.is_some() {
        head.extend(["oracle_score".to_string(), "oracle_solved".to_string(), "unsolvable".to_string()]);
    }
    head.push("special".to_string());
    let body = f.points.iter().map(|p| {
        let mut row = vec![p.id.to_string()];
        row.extend(p.context.iter().map(|v| v.to_string()));
        row.extend(f.derived_values(&p.context).iter().map(|v| v.to_string()));
        row.push(p.importance.to_string());
        if let Some(o) = oracle {
            let o = &o[p.id];
            row.extend([o.score.to_string(), format!("{}/{}", o.solved, o.episodes), o.unsolvable.is_some().to_string()]);
        }
        row.push(special_names(f, p.id));
        row
    });
    to_string(std::iter::once(head).chain(body))
}

/// The special names a point carries (`nominal+generic`).
pub fn special_names(f: &Family, id: usize) -> String {
    f.special.iter().filter(|(_, s)| s.id == id).map(|(k, _)| k.to_string()).collect::<Vec<_>>().join("+")
}
