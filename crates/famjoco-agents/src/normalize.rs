//! Running observation and reward normalization (as Stable-Baselines3's
//! `VecNormalize`): PPO and TRPO train on normalized observations and rewards; the
//! observation statistics are frozen into the saved policy.

use serde::{Deserialize, Serialize};

/// Running mean and variance (parallel-merge form; the tiny initial count avoids a
/// division by zero and matches SB3).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunningMeanStd {
    pub mean: Vec<f64>,
    pub var: Vec<f64>,
    pub count: f64,
}

impl RunningMeanStd {
    pub fn new(dim: usize) -> Self {
        RunningMeanStd { mean: vec![0.0; dim], var: vec![1.0; dim], count: 1e-4 }
    }

    /// Merge one sample.
    pub fn update(&mut self, x: &[f64]) {
        let (n_a, n_b) = (self.count, 1.0);
        let n = n_a + n_b;
        for ((m, v), &xi) in self.mean.iter_mut().zip(self.var.iter_mut()).zip(x) {
            let delta = xi - *m;
            *m += delta * n_b / n;
            // M2 = var_a·n_a + var_b·n_b + δ²·n_a·n_b/n, with var_b = 0.
            *v = (*v * n_a + delta * delta * n_a * n_b / n) / n;
        }
        self.count = n;
    }
}

const EPS: f64 = 1e-8;

/// Observation normalizer: (x − μ) / √(σ² + ε), clipped to ±`clip`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ObsNorm {
    pub rms: RunningMeanStd,
    pub clip: f64,
}

impl ObsNorm {
    pub fn new(dim: usize, clip: f64) -> Self {
        ObsNorm { rms: RunningMeanStd::new(dim), clip }
    }

    /// Update the statistics with `x`, then normalize it into `out`.
    pub fn update_normalize(&mut self, x: &[f32], out: &mut [f32]) {
        let xs: Vec<f64> = x.iter().map(|&v| v as f64).collect();
        self.rms.update(&xs);
        self.normalize(x, out);
    }

    /// Normalize with the current statistics (no update).
    pub fn normalize(&self, x: &[f32], out: &mut [f32]) {
        for (k, (o, &v)) in out.iter_mut().zip(x).enumerate() {
            let z = (v as f64 - self.rms.mean[k]) / (self.rms.var[k] + EPS).sqrt();
            *o = z.clamp(-self.clip, self.clip) as f32;
        }
    }

    /// The statistics as float32 mean and variance, for the saved policy.
    pub fn frozen(&self) -> (Vec<f32>, Vec<f32>) {
        (self.rms.mean.iter().map(|&v| v as f32).collect(), self.rms.var.iter().map(|&v| v as f32).collect())
    }
}

/// Reward normalizer: divides by the running standard deviation of the discounted
/// return, clipped to ±`clip`; the return restarts at every episode end.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RewardNorm {
    pub rms: RunningMeanStd,
    pub gamma: f64,
    pub clip: f64,
}

impl RewardNorm {
    pub fn new(gamma: f64, clip: f64) -> Self {
        RewardNorm { rms: RunningMeanStd::new(1), gamma, clip }
    }

    /// Scale reward `r` of one environment whose running discounted return is `ret`
    /// (one per environment, as `VecNormalize` keeps them; the statistics are shared).
    pub fn normalize(&mut self, ret: &mut f64, r: f64, episode_end: bool) -> f64 {
        *ret = *ret * self.gamma + r;
        self.rms.update(&[*ret]);
        let out = (r / (self.rms.var[0] + EPS).sqrt()).clamp(-self.clip, self.clip);
        if episode_end {
            *ret = 0.0;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn running_stats_match_the_sample_moments() {
        let xs = [1.0, 2.0, 4.0, 7.0, -3.0];
        let mut r = RunningMeanStd::new(1);
        for &x in &xs {
            r.update(&[x]);
        }
        let m = xs.iter().sum::<f64>() / 5.0;
        let v = xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / 5.0;
        // The 1e-4 prior count (mean 0, var 1) shifts the moments by ~1e-4 relative.
        assert!((r.mean[0] - m).abs() < 1e-3, "{} vs {m}", r.mean[0]);
        assert!((r.var[0] - v).abs() < 1e-3, "{} vs {v}", r.var[0]);
    }

    #[test]
    fn observations_are_standardized_and_clipped() {
        let mut n = ObsNorm::new(1, 2.0);
        let mut o = [0f32];
        for x in [0.0f32, 2.0, 0.0, 2.0] {
            n.update_normalize(&[x], &mut o);
        }
        n.normalize(&[2.0], &mut o);
        assert!((o[0] - 1.0).abs() < 1e-3, "{}", o[0]);
        n.normalize(&[100.0], &mut o);
        assert_eq!(o[0], 2.0);
    }

    #[test]
    fn a_constant_reward_is_divided_by_the_std_of_the_discounted_return() {
        // Reward 1 every step, γ = 0.9, no episode end: the return runs 1, 1.9, 2.71, …
        // The scale is the standard deviation of those returns (not of the rewards, 0,
        // and not their mean): check it against the sample moments.
        let mut n = RewardNorm::new(0.9, 10.0);
        let mut returns = Vec::new();
        let mut g = 0.0;
        let (mut last, mut ret) = (0.0, 0.0);
        for _ in 0..50 {
            g = 0.9 * g + 1.0;
            returns.push(g);
            last = n.normalize(&mut ret, 1.0, false);
        }
        let m = returns.iter().sum::<f64>() / 50.0;
        let sd = (returns.iter().map(|x| (x - m).powi(2)).sum::<f64>() / 50.0).sqrt();
        assert!((last - 1.0 / sd).abs() < 1e-3, "{last} vs 1/sd = {}", 1.0 / sd);
    }

    #[test]
    fn reward_return_restarts_at_episode_end() {
        let (mut n, mut ret) = (RewardNorm::new(0.5, 10.0), 0.0);
        n.normalize(&mut ret, 1.0, false);
        n.normalize(&mut ret, 1.0, true);
        assert_eq!(ret, 0.0);
        n.normalize(&mut ret, 1.0, false);
        assert_eq!(ret, 1.0);
    }
}
