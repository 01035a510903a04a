//! The special points (methodology §1): nominal, generic (the importance-weighted mean)
//! and simplified, each resolved to its nearest member in the standardized space; and
//! the thesis's random MDP (§3.1), an arbitrary member drawn from the importance.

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
    /// Every family has one (see [`draw_random`]).
    pub random: Option<SpecialPoint>,
}

impl Special {
    pub fn iter(&self) -> impl Iterator<Item = (&'static str, &SpecialPoint)> {
        [("nominal", &self.nominal), ("generic", &self.generic), ("simplified", &self.simplified), ("random", &self.random)]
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

/// The thesis's random MDP (§3.1: "a somewhat arbitrary selection of an MDP from the
/// family"): one member drawn from the importance distribution by a generator seeded
/// with the family's name (FNV-1a, then SplitMix64), so every copy of a family draws
/// the same point, and the draw is no one's choice. `None` when no point has importance.
pub(crate) fn draw_random(name: &str, points: &[Point]) -> Option<SpecialPoint> {
    let total: f64 = points.iter().map(|p| p.importance).sum();
    if total.is_nan() || total <= 0.0 {
        return None;
    }
    let hash = name.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ b as u64).wrapping_mul(0x0100_0000_01b3));
    let mut z = hash.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    let u = ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64 * total;
    let mut acc = 0.0;
    let chosen = points.iter().find(|p| {
        acc += p.importance;
        p.importance > 0.0 && acc > u
    });
    // Rounding can leave u at the very top: the last point with importance.
    let p = chosen.or_else(|| points.iter().rev().find(|p| p.importance > 0.0))?;
    Some(SpecialPoint {
        id: p.id,
        declared: p.context.clone(),
        source: format!(
            "the thesis's random MDP (§3.1): drawn from the importance with a generator seeded by the family's name `{name}` (u = {:.4} of the mass)",
            u / total
        ),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn points(p: &[f64]) -> Vec<Point> {
        p.iter().enumerate().map(|(id, &importance)| Point { id, context: vec![id as f64], importance }).collect()
    }

    #[test]
    fn the_random_point_is_drawn_from_the_importance_and_fixed_by_the_name() {
        // Only a point with importance can be drawn; the same name draws the same point.
        assert_eq!(draw_random("any", &points(&[0.0, 0.0, 1.0, 0.0])).unwrap().id, 2);
        assert_eq!(draw_random("fam", &points(&[0.3, 0.7])).unwrap().id, draw_random("fam", &points(&[0.3, 0.7])).unwrap().id);
        assert!(draw_random("none", &points(&[0.0, 0.0])).is_none());
        // Over many family names, each point is drawn in proportion to its importance.
        let ps = points(&[0.1, 0.2, 0.7]);
        let mut n = [0usize; 3];
        for k in 0..3000 {
            n[draw_random(&format!("family{k}"), &ps).unwrap().id] += 1;
        }
        for (i, want) in [0.1, 0.2, 0.7].into_iter().enumerate() {
            let got = n[i] as f64 / 3000.0;
            assert!((got - want).abs() < 0.03, "point {i}: drawn {got}, importance {want} ({n:?})");
        }
    }
}
