//! Performance profiles (methodology §5).
//!
//! F_R(τ) = Σ_i p_i · 1[s_i > τ] for higher-better scores, Σ_i p_i · 1[s_i ≤ τ] for
//! lower-better ones: in both cases the probability mass doing at least that well, so
//! a higher curve is better. A dominates B when F_A ≥ F_B at every τ and > at some τ;
//! both are step functions that only change at the scores, so comparing them at every
//! score value of either method is exact.

use super::stats::{percentile, resample_means};
use famjoco_family::Direction;
use rand::rngs::StdRng;
use rand::SeedableRng;
use serde::Serialize;

/// Profiles and histograms of every method over the scored points that carry
/// importance (methodology §5), with the per-point means and importance they used.
pub struct Profiles {
    pub profiles: Vec<Profile>,
    pub histograms: Vec<Histogram>,
    /// `means[m][j]`: method m's mean score on the j-th point used.
    pub means: Vec<Vec<f64>>,
    pub p: Vec<f64>,
}

/// [`Profiles`] of a table: 201 thresholds over the scores' range (padded 2 %), bands
/// at 95 % from `reps` bootstrap resamples of seeds, 20-bin histograms.
pub fn of_table(t: &crate::ScoreTable, reps: usize, seed: u64) -> Result<Profiles, crate::TableError> {
    let c = t.complete()?.weighted();
    let all = c.means.iter().flatten().copied();
    let (lo, hi) = all.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| (a.min(x), b.max(x)));
    let pad = ((hi - lo) * 0.02).max(1e-6);
    let taus = grid(lo - pad, hi + pad, 201);
    let d = t.family.score.direction;
    let profiles = (0..t.methods.len())
        .map(|m| profile(&t.methods[m], &c.p, &c.seeds[m], &c.means[m], d, &taus, reps, 0.95, seed.wrapping_add(m as u64)))
        .collect();
    let histograms = c.means.iter().map(|s| histogram(&c.p, s, lo, hi, 20)).collect();
    Ok(Profiles { profiles, histograms, means: c.means, p: c.p })
}

pub fn mass_at(p: &[f64], s: &[f64], direction: Direction, tau: f64) -> f64 {
    p.iter()
        .zip(s)
        .filter(|(_, x)| match direction {
            Direction::Higher => **x > tau,
            Direction::Lower => **x <= tau,
        })
        .map(|(w, _)| w)
        .sum()
}

/// An evenly spaced τ grid over [lo, hi] with `n` points.
pub fn grid(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    if n < 2 || hi <= lo {
        return vec![lo];
    }
    (0..n).map(|i| lo + (hi - lo) * i as f64 / (n - 1) as f64).collect()
}

#[derive(Debug, Clone, Serialize)]
pub struct Profile {
    pub method: String,
    pub taus: Vec<f64>,
    pub mass: Vec<f64>,
    /// Bootstrap band over seeds (stratified within points), per τ.
    pub band_low: Vec<f64>,
    pub band_high: Vec<f64>,
}

#[allow(clippy::too_many_arguments)]
pub fn profile(
    method: &str,
    p: &[f64],
    seeds: &[Vec<f64>],
    means: &[f64],
    direction: Direction,
    taus: &[f64],
    reps: usize,
    level: f64,
    seed: u64,
) -> Profile {
    let mass: Vec<f64> = taus.iter().map(|t| mass_at(p, means, direction, *t)).collect();
    let mut rng = StdRng::seed_from_u64(seed);
    let mut boot = vec![Vec::with_capacity(reps); taus.len()];
    let mut m = vec![0.0; seeds.len()];
    for _ in 0..reps {
        resample_means(seeds, &mut rng, &mut m);
        for (b, t) in boot.iter_mut().zip(taus) {
            b.push(mass_at(p, &m, direction, *t));
        }
    }
    let a = (1.0 - level) / 2.0;
    let (mut band_low, mut band_high) = (Vec::new(), Vec::new());
    for b in boot.iter_mut() {
        b.sort_by(f64::total_cmp);
        band_low.push(if b.is_empty() { f64::NAN } else { percentile(b, a) });
        band_high.push(if b.is_empty() { f64::NAN } else { percentile(b, 1.0 - a) });
    }
    Profile { method: method.to_string(), taus: taus.to_vec(), mass, band_low, band_high }
}

/// Does A stochastically dominate B?
pub fn dominates(p: &[f64], a: &[f64], b: &[f64], direction: Direction) -> bool {
    let mut strictly = false;
    for &t in a.iter().chain(b) {
        let (fa, fb) = (mass_at(p, a, direction, t), mass_at(p, b, direction, t));
        if fa < fb - 1e-12 {
            return false;
        }
        if fa > fb + 1e-12 {
            strictly = true;
        }
    }
    strictly
}

/// All (A, B) with A dominating B.
pub fn dominance_pairs(methods: &[String], p: &[f64], means: &[Vec<f64>], direction: Direction) -> Vec<(String, String)> {
    let mut out = Vec::new();
    for (i, a) in means.iter().enumerate() {
        for (j, b) in means.iter().enumerate() {
            if i != j && dominates(p, a, b, direction) {
                out.push((methods[i].clone(), methods[j].clone()));
            }
        }
    }
    out
}

#[derive(Debug, Clone, Serialize)]
pub struct Histogram {
    pub edges: Vec<f64>,
    /// Number of point MDPs per bin.
    pub count: Vec<usize>,
    /// Importance mass per bin.
    pub mass: Vec<f64>,
}

/// Score histogram over [lo, hi] with `bins` bins (the last bin is closed).
pub fn histogram(p: &[f64], s: &[f64], lo: f64, hi: f64, bins: usize) -> Histogram {
    let hi = if hi > lo { hi } else { lo + 1.0 };
    let edges = grid(lo, hi, bins + 1);
    let mut count = vec![0; bins];
    let mut mass = vec![0.0; bins];
    for (w, x) in p.iter().zip(s) {
        let b = (((x - lo) / (hi - lo) * bins as f64).floor() as isize).clamp(0, bins as isize - 1) as usize;
        count[b] += 1;
        mass[b] += w;
    }
    Histogram { edges, count, mass }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn profile_known_answers() {
        let p = [0.5, 0.25, 0.25];
        let s = [0.2, 0.5, 0.9];
        assert_eq!(mass_at(&p, &s, Direction::Higher, 0.0), 1.0);
        assert_eq!(mass_at(&p, &s, Direction::Higher, 0.2), 0.5);
        assert_eq!(mass_at(&p, &s, Direction::Higher, 0.9), 0.0);
        assert_eq!(mass_at(&p, &s, Direction::Lower, 0.2), 0.5);
        assert_eq!(mass_at(&p, &s, Direction::Lower, 0.6), 0.75);
    }

    #[test]
    fn dominance_needs_everywhere_at_least_and_somewhere_better() {
        let p = [0.5, 0.5];
        let a = [0.8, 0.6];
        let b = [0.7, 0.6];
        let c = [0.9, 0.1];
        assert!(dominates(&p, &a, &b, Direction::Higher));
        assert!(!dominates(&p, &b, &a, Direction::Higher));
        assert!(!dominates(&p, &a, &a, Direction::Higher), "ties are not dominance");
        assert!(!dominates(&p, &a, &c, Direction::Higher) && !dominates(&p, &c, &a, Direction::Higher), "crossing curves");
        // Lower-better: b (smaller) dominates a.
        assert!(dominates(&p, &b, &a, Direction::Lower));
        let m = vec!["a".to_string(), "b".to_string(), "c".to_string()];
        assert_eq!(
            dominance_pairs(&m, &p, &[a.to_vec(), b.to_vec(), c.to_vec()], Direction::Higher),
            vec![("a".to_string(), "b".to_string())]
        );
    }

    #[test]
    fn histogram_counts_and_mass() {
        let h = histogram(&[0.25; 4], &[0.0, 0.1, 0.6, 1.0], 0.0, 1.0, 2);
        assert_eq!(h.count, vec![2, 2]);
        assert_eq!(h.mass, vec![0.5, 0.5]);
        assert_eq!(h.edges, vec![0.0, 0.5, 1.0]);
    }
}
