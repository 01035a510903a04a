//! Overall performance and its companions (methodology §2).
//!
//! All weighted statistics treat the importance p as a probability distribution over
//! point MDPs. Direction matters only where "worst" or "better" is asked.

use famjoco_family::{Direction, Score};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::Serialize;

/// E_R = Σ p_i s_i.
pub fn overall(p: &[f64], s: &[f64]) -> f64 {
    p.iter().zip(s).map(|(a, b)| a * b).sum()
}

/// Mean of the values lying in the cumulative-mass interval [a, b] after sorting
/// ascending (items straddling a boundary count with the overlapping part of their
/// weight). Weights need not be normalized; zero-weight items never count.
pub fn trimmed_mean(values: &[f64], weights: &[f64], a: f64, b: f64) -> f64 {
    let total: f64 = weights.iter().sum();
    let mut idx: Vec<usize> = (0..values.len()).filter(|&i| weights[i] > 0.0).collect();
    idx.sort_by(|&i, &j| values[i].total_cmp(&values[j]).then(i.cmp(&j)));
    let (mut cum, mut acc, mut mass) = (0.0f64, 0.0f64, 0.0f64);
    for i in idx {
        let w = weights[i] / total;
        let lo = cum.max(a);
        let hi = (cum + w).min(b);
        if hi > lo {
            acc += (hi - lo) * values[i];
            mass += hi - lo;
        }
        cum += w;
    }
    acc / mass
}

/// Weighted median: the value where the cumulative mass reaches 1/2; when the mass
/// is exactly 1/2 at a value, the midpoint between it and the next value (so equal
/// weights give the ordinary median).
pub fn weighted_median(values: &[f64], weights: &[f64]) -> f64 {
    let total: f64 = weights.iter().sum();
    let mut idx: Vec<usize> = (0..values.len()).filter(|&i| weights[i] > 0.0).collect();
    idx.sort_by(|&i, &j| values[i].total_cmp(&values[j]));
    let mut cum = 0.0;
    for (k, &i) in idx.iter().enumerate() {
        cum += weights[i] / total;
        if (cum - 0.5).abs() <= 1e-12 && k + 1 < idx.len() {
            return 0.5 * (values[i] + values[idx[k + 1]]);
        }
        if cum > 0.5 {
            return values[i];
        }
    }
    values[*idx.last().expect("at least one weighted value")]
}

/// Interquartile mean over (point, seed) scores, each run weighted p_i / n_i.
pub fn iqm(p: &[f64], seeds: &[Vec<f64>]) -> f64 {
    let (v, w) = runs(p, seeds);
    trimmed_mean(&v, &w, 0.25, 0.75)
}

/// Mean score over the worst 10 % of probability mass (by point means).
pub fn worst_decile(p: &[f64], s: &[f64], direction: Direction) -> f64 {
    match direction {
        Direction::Higher => trimmed_mean(s, p, 0.0, 0.1),
        Direction::Lower => trimmed_mean(s, p, 0.9, 1.0),
    }
}

/// Probability mass of points whose score is a failure.
pub fn failure_mass(p: &[f64], s: &[f64], score: &Score) -> f64 {
    // `+ 0.0`: the sum of no terms is -0.0 in Rust, printed "-0.000".
    p.iter().zip(s).filter(|(_, x)| score.is_failure(**x)).map(|(w, _)| w).sum::<f64>() + 0.0
}

fn runs(p: &[f64], seeds: &[Vec<f64>]) -> (Vec<f64>, Vec<f64>) {
    let mut v = Vec::new();
    let mut w = Vec::new();
    for (pi, s) in p.iter().zip(seeds) {
        for x in s {
            v.push(*x);
            w.push(pi / s.len() as f64);
        }
    }
    (v, w)
}

/// Percentile of sorted data with linear interpolation (q in [0, 1]).
pub fn percentile(sorted: &[f64], q: f64) -> f64 {
    let h = q * (sorted.len() - 1) as f64;
    let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
    sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
}

/// One stratified bootstrap replicate of the per-point means: each point's seeds
/// resampled with replacement (points with no seeds give 0; they must have p = 0).
pub fn resample_means(seeds: &[Vec<f64>], rng: &mut StdRng, out: &mut [f64]) {
    for (o, s) in out.iter_mut().zip(seeds) {
        *o = match s.len() {
            0 => 0.0,
            1 => s[0],
            n => (0..n).map(|_| s[rng.gen_range(0..n)]).sum::<f64>() / n as f64,
        };
    }
}

/// Stratified-bootstrap percentile interval of E_R over seeds within each point.
pub fn bootstrap_ci(p: &[f64], seeds: &[Vec<f64>], reps: usize, level: f64, seed: u64) -> (f64, f64) {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut means = vec![0.0; seeds.len()];
    let mut est: Vec<f64> = (0..reps)
        .map(|_| {
            resample_means(seeds, &mut rng, &mut means);
            overall(p, &means)
        })
        .collect();
    est.sort_by(f64::total_cmp);
    let alpha = 1.0 - level;
    (percentile(&est, alpha / 2.0), percentile(&est, 1.0 - alpha / 2.0))
}

/// The methodology §2 summary of one method.
#[derive(Debug, Clone, Serialize)]
pub struct MethodSummary {
    pub method: String,
    pub overall: f64,
    pub ci_low: f64,
    pub ci_high: f64,
    pub weighted_median: f64,
    pub iqm: f64,
    pub failure_mass: f64,
    pub worst_decile: f64,
    pub points: usize,
    pub runs: usize,
}

pub fn summarize(
    method: &str,
    p: &[f64],
    seeds: &[Vec<f64>],
    means: &[f64],
    score: &Score,
    reps: usize,
    level: f64,
    seed: u64,
) -> MethodSummary {
    let (ci_low, ci_high) = bootstrap_ci(p, seeds, reps, level, seed);
    MethodSummary {
        method: method.to_string(),
        overall: overall(p, means),
        ci_low,
        ci_high,
        weighted_median: weighted_median(means, p),
        iqm: iqm(p, seeds),
        failure_mass: failure_mass(p, means, score),
        worst_decile: worst_decile(p, means, score.direction),
        points: seeds.iter().filter(|s| !s.is_empty()).count(),
        runs: seeds.iter().map(|s| s.len()).sum(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use famjoco_family::Normalization;

    fn score(direction: Direction, failure: f64) -> Score {
        Score { metric: "x".into(), direction, normalization: Normalization::None, failure, description: String::new(), anchors: None }
    }

    #[test]
    fn overall_is_the_weighted_sum() {
        assert_eq!(overall(&[0.5, 0.25, 0.25], &[1.0, 2.0, 4.0]), 2.0);
        // Zero-importance points do not count, whatever their score.
        assert_eq!(overall(&[0.5, 0.0, 0.5], &[1.0, 1e9, 3.0]), 2.0);
    }

    #[test]
    fn weighted_median_known_answers() {
        assert_eq!(weighted_median(&[1.0, 2.0, 3.0, 4.0], &[1.0; 4]), 2.5);
        assert_eq!(weighted_median(&[3.0, 1.0, 2.0], &[1.0; 3]), 2.0);
        assert_eq!(weighted_median(&[1.0, 2.0, 3.0], &[0.1, 0.2, 0.7]), 3.0);
        // Ties and zero weights.
        assert_eq!(weighted_median(&[2.0, 2.0, 5.0, 100.0], &[0.3, 0.3, 0.4, 0.0]), 2.0);
        assert_eq!(weighted_median(&[7.0], &[1.0]), 7.0);
    }

    #[test]
    fn iqm_equals_rliable_for_equal_weights() {
        // 8 runs: the middle 4 are 3, 4, 5, 6.
        let seeds = vec![vec![1.0, 2.0], vec![3.0, 4.0], vec![5.0, 6.0], vec![7.0, 100.0]];
        assert_eq!(iqm(&[0.25; 4], &seeds), 4.5);
        // Fractional boundary: 3 equal runs, the middle half is 1/4 of each outer + all of the middle.
        let v = trimmed_mean(&[0.0, 1.0, 2.0], &[1.0; 3], 0.25, 0.75);
        assert!((v - (1.0 / 12.0 * 0.0 + 1.0 / 3.0 * 1.0 + 1.0 / 12.0 * 2.0) / 0.5).abs() < 1e-12);
    }

    #[test]
    fn worst_decile_and_failure_mass_respect_direction() {
        let p = [0.05, 0.05, 0.9];
        let s = [0.0, 1.0, 0.5];
        assert!((worst_decile(&p, &s, Direction::Higher) - (0.05 * 0.0 + 0.05 * 0.5) / 0.1).abs() < 1e-12);
        assert!((worst_decile(&p, &s, Direction::Lower) - (0.05 * 1.0 + 0.05 * 0.5) / 0.1).abs() < 1e-12);
        assert!((failure_mass(&p, &s, &score(Direction::Higher, 0.5)) - 0.95).abs() < 1e-12);
        assert_eq!(failure_mass(&p, &s, &score(Direction::Lower, 1.0)), 0.05);
    }

    #[test]
    fn bootstrap_of_constant_seeds_is_degenerate() {
        let seeds = vec![vec![2.0, 2.0, 2.0], vec![4.0]];
        assert_eq!(bootstrap_ci(&[0.5, 0.5], &seeds, 200, 0.95, 1), (3.0, 3.0));
    }

    #[test]
    fn bootstrap_covers_the_true_mean_at_about_the_nominal_rate() {
        // 20 points, 10 seeds each, s ~ N(mu_i, 1). Percentile-bootstrap intervals
        // under-cover slightly with few seeds (variance shrunk by (n-1)/n: expected
        // coverage ~ 0.94 here); 400 trials give a standard error of ~0.012.
        use rand_distr::{Distribution, Normal};
        let mut rng = StdRng::seed_from_u64(42);
        let n_points = 20;
        let p: Vec<f64> = (0..n_points).map(|i| (1 + i % 3) as f64).collect();
        let total: f64 = p.iter().sum();
        let p: Vec<f64> = p.iter().map(|x| x / total).collect();
        let mu: Vec<f64> = (0..n_points).map(|i| i as f64 * 0.1).collect();
        let truth = overall(&p, &mu);
        let trials = 400;
        let mut covered = 0;
        for t in 0..trials {
            let seeds: Vec<Vec<f64>> =
                mu.iter().map(|m| (0..10).map(|_| Normal::new(*m, 1.0).unwrap().sample(&mut rng)).collect()).collect();
            let (lo, hi) = bootstrap_ci(&p, &seeds, 1000, 0.95, t as u64);
            covered += (lo <= truth && truth <= hi) as usize;
        }
        let rate = covered as f64 / trials as f64;
        assert!((0.90..=0.98).contains(&rate), "coverage {rate}");
    }
}
