//! The special points (methodology §1): nominal, generic (the importance-weighted mean)
//! and simplified, each resolved to its nearest member in the standardized space.

use crate::schema::SpecialSpecPoint;
use crate::standardize::Standardizer;
use crate::{Feature, Point};
use serde::Serialize;

#[derive(Debug, Clone, Serialize)]
pub struct SpecialPoint {
    /// The member point that stands for it.
    pub id: usize,
    /// The declared (or computed, for `mean`) context; may not be a member.
    pub declared: Vec<f64>,
    /// Where the definition comes from (the family file's `special.source`, or the
    /// rule for `mean`).
    pub source: String,
}

#[derive(Debug, Clone, Default, Serialize)]
pub struct Special {
    pub nominal: Option<SpecialPoint>,
    pub generic: Option<SpecialPoint>,
    pub simplified: Option<SpecialPoint>,
}

impl Special {
    pub fn iter(&self) -> impl Iterator<Item = (&'static str, &SpecialPoint)> {
        [("nominal", &self.nominal), ("generic", &self.generic), ("simplified", &self.simplified)]
            .into_iter()
            .filter_map(|(k, v)| v.as_ref().map(|v| (k, v)))
    }
}

pub(crate) fn resolve_special(
    key: &str,
    spec: &SpecialSpecPoint,
    source: Option<&String>,
    features: &[Feature],
    points: &[Point],
) -> Result<SpecialPoint, String> {
    let declared: Vec<f64> = match spec {
        SpecialSpecPoint::Keyword(k) if k == "mean" => {
            (0..features.len()).map(|j| points.iter().map(|p| p.importance * p.context[j]).sum()).collect()
        }
        SpecialSpecPoint::Keyword(k) => return Err(format!("special.{key} = \"{k}\": expected \"mean\" or a table of feature values")),
        SpecialSpecPoint::Context(map) => {
            for name in map.keys() {
                if !features.iter().any(|f| &f.name == name) {
                    return Err(format!("special.{key}.{name}: unknown feature `{name}`"));
                }
            }
            features
                .iter()
                .map(|f| map.get(&f.name).copied().ok_or_else(|| format!("special.{key}: missing feature `{}`", f.name)))
                .collect::<Result<_, _>>()?
        }
    };
    if let Some((f, v)) = features.iter().zip(&declared).find(|(_, v)| !v.is_finite()) {
        return Err(format!("special.{key}.{} = {v}: must be a finite number", f.name));
    }
    // Nearest member in the family's standardized space (fitted on the members only);
    // ties, within a relative tolerance, go to the lowest id.
    for (k, f) in features.iter().enumerate() {
        if f.log_scale && declared[k] <= 0.0 {
            return Err(format!("special.{key}.{}: log-scaled feature needs a positive value", f.name));
        }
    }
    let rows: Vec<Vec<f64>> = points.iter().map(|p| p.context.clone()).collect();
    let st = Standardizer::fit(features, &rows);
    let target = st.apply(&declared);
    let mut best = (f64::INFINITY, 0usize);
    for (i, r) in rows.iter().enumerate() {
        let d2: f64 = st.apply(r).iter().zip(&target).map(|(a, b)| (a - b).powi(2)).sum();
        if d2 < best.0 - 1e-9 * (1.0 + best.0.min(d2)) {
            best = (d2, i);
        }
    }
    let source = match (source, spec) {
        (Some(s), _) => s.clone(),
        (None, SpecialSpecPoint::Keyword(_)) => {
            "the importance-weighted parametric mean of the family's points (methodology §1)".to_string()
        }
        (None, SpecialSpecPoint::Context(_)) => "declared in the family file (no source given)".to_string(),
    };
    Ok(SpecialPoint { id: points[best.1].id, declared, source })
}
