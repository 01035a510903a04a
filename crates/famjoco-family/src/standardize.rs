//! The family's standardized feature space (methodology §1): each feature z-scored over
//! the members (log first where declared). M3's clustering and the special points'
//! nearest members are measured in it.

use crate::Feature;

/// z-score each feature over the rows (log first where declared).
pub fn standardize(features: &[Feature], rows: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let st = Standardizer::fit(features, rows);
    rows.iter().map(|r| st.apply(r)).collect()
}

/// z-scoring fitted on the family's members (log first where declared), applicable to
/// any context: methodology §1 places a declared special point in the *family's* standardized
/// space, so the declared point must not shift the mean and spread it is measured in.
pub struct Standardizer {
    log: Vec<bool>,
    mean: Vec<f64>,
    sd: Vec<f64>,
}

impl Standardizer {
    pub fn fit(features: &[Feature], rows: &[Vec<f64>]) -> Standardizer {
        let d = features.len();
        let log: Vec<bool> = features.iter().map(|f| f.log_scale).collect();
        let tf = |k: usize, v: f64| if log[k] { v.ln() } else { v };
        let n = rows.len() as f64;
        let mut mean = vec![0.0; d];
        let mut sd = vec![0.0; d];
        for k in 0..d {
            mean[k] = rows.iter().map(|r| tf(k, r[k])).sum::<f64>() / n;
            sd[k] = (rows.iter().map(|r| (tf(k, r[k]) - mean[k]).powi(2)).sum::<f64>() / n).sqrt();
        }
        Standardizer { log, mean, sd }
    }

    /// Constant features become 0.
    pub fn apply(&self, r: &[f64]) -> Vec<f64> {
        (0..self.mean.len())
            .map(|k| {
                let v = if self.log[k] { r[k].ln() } else { r[k] };
                if self.sd[k] > 0.0 {
                    (v - self.mean[k]) / self.sd[k]
                } else {
                    0.0
                }
            })
            .collect()
    }
}
