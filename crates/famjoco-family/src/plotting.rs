//! Which context features vary, and which to draw, over a set of points.

use crate::Family;

/// The two features to plot the points `ids` over: those taking the most distinct
/// values among them (ties: the earlier feature), so a run whose points differ only in
/// gravity is not drawn as one dot at the first two features' constant values. With
/// one feature, it twice.
pub fn varying_pair(family: &Family, ids: &[usize]) -> (usize, usize) {
    let distinct = |f: usize| distinct_values(family, ids, f);
    let mut order: Vec<usize> = (0..family.features.len()).collect();
    order.sort_by_key(|&f| (std::cmp::Reverse(distinct(f)), f));
    let x = order.first().copied().unwrap_or(0);
    let y = order.get(1).copied().unwrap_or(x);
    (x.min(y), x.max(y))
}

/// How many distinct values feature `f` takes among the points `ids` (1: it does not
/// vary there).
pub fn distinct_values(family: &Family, ids: &[usize], f: usize) -> usize {
    let mut v: Vec<f64> = ids.iter().map(|&id| family.points[id].context[f]).collect();
    v.sort_by(f64::total_cmp);
    v.dedup();
    v.len()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_plotted_features_are_those_that_vary_among_the_points() {
        let f = Family::shipped("cartpole").unwrap();
        // Points 0–2 of the cart-pole differ only in gravity (its last feature).
        let g = f.features.iter().position(|x| x.name == "gravity").unwrap();
        let (x, y) = varying_pair(&f, &[0, 1, 2]);
        assert!(x == g || y == g, "gravity ({g}) not plotted: ({x}, {y})");
        assert_ne!(x, y);
        // A single point: nothing varies, the first two features are kept.
        assert_eq!(varying_pair(&f, &[5]), (0, 1));
    }
}
