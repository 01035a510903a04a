//! CSV exports.

use crate::aggregate::report_dir::csv::to_string;
use crate::family::Family;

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
