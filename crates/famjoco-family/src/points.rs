//! A family's points: the grid (row-major, the first feature most significant) and each
//! point's importance (uniform, per point, or per-feature marginals that multiply).

use crate::schema::{ImportanceSpec, PointsSpec};
use crate::Feature;

/// Row-major Cartesian product: first feature most significant.
pub(crate) fn grid(features: &[Feature]) -> Vec<Vec<f64>> {
    let mut out = vec![Vec::new()];
    for f in features {
        out = out
            .into_iter()
            .flat_map(|prefix| {
                f.values.iter().map(move |v| {
                    let mut c = prefix.clone();
                    c.push(*v);
                    c
                })
            })
            .collect();
    }
    out
}

pub(crate) fn importance(
    spec: &ImportanceSpec,
    features: &[Feature],
    contexts: &[Vec<f64>],
    points: &PointsSpec,
) -> Result<Vec<f64>, String> {
    let n = contexts.len();
    match spec {
        ImportanceSpec::Uniform => Ok(vec![1.0 / n as f64; n]),
        ImportanceSpec::Points { weights } => {
            if weights.len() != n {
                return Err(format!("importance.weights has {} entries, the family has {n} points", weights.len()));
            }
            if let Some((i, w)) = weights.iter().enumerate().find(|(_, w)| !(w.is_finite() && **w >= 0.0)) {
                return Err(format!("importance.weights[{i}] = {w}: must be a finite number >= 0"));
            }
            let sum: f64 = weights.iter().sum();
            if (sum - 1.0).abs() > 1e-6 {
                return Err(format!("importance.weights sum to {sum}, must sum to 1"));
            }
            Ok(weights.clone())
        }
        ImportanceSpec::Marginals { weights } => {
            if !matches!(points, PointsSpec::Grid) {
                return Err("importance.kind = \"marginals\" needs a grid family".into());
            }
            for name in weights.keys() {
                if !features.iter().any(|f| &f.name == name) {
                    return Err(format!("importance.weights.{name}: unknown feature `{name}`"));
                }
            }
            let mut p = vec![1.0; n];
            for (k, f) in features.iter().enumerate() {
                let Some(w) = weights.get(&f.name) else { continue };
                if w.len() != f.values.len() {
                    return Err(format!(
                        "importance.weights.{} has {} entries, the feature has {} values",
                        f.name,
                        w.len(),
                        f.values.len()
                    ));
                }
                if let Some(x) = w.iter().find(|x| !(x.is_finite() && **x >= 0.0)) {
                    return Err(format!("importance.weights.{} contains {x}: must be finite and >= 0", f.name));
                }
                for (pi, c) in p.iter_mut().zip(contexts) {
                    let j = f.values.iter().position(|v| *v == c[k]).expect("grid value");
                    *pi *= w[j];
                }
            }
            let sum: f64 = p.iter().sum();
            if sum <= 0.0 {
                return Err("importance.weights give every point zero importance".into());
            }
            Ok(p.into_iter().map(|x| x / sum).collect())
        }
    }
}
