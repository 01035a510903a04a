//! Sensitivity analysis (methodology §4): for a budget sweep and each selection method,
//! repeat the selection R times with different seeds and compare the estimates with
//! the ground truth E_R, under the original importance and three re-weightings.
//!
//! Re-weightings (each renormalized to sum to 1):
//! - `failures_low`: a *failure point* (one where at least half of the methods fail by
//!   the family's threshold) gets `FAILURE_FACTOR_LOW` × its importance;
//! - `failures_high`: failure points get `FAILURE_FACTOR_HIGH` × their importance;
//! - `uniform_random`: p_i ~ U(0, 1), one seeded draw for the whole analysis.
//!
//! M3's clustering does not depend on p, so one k-means per (budget, repetition) is
//! shared by every weighting and every method; the work runs on all cores.

use super::select::{m1, m2, m2u, Chosen, Clustering, SelMethod};
use super::stats::overall;
use famjoco_family::Score;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::Serialize;

pub const FAILURE_FACTOR_LOW: f64 = 0.1;
/// Selection methods compared (SelMethod::ALL).
const NS: usize = SelMethod::ALL.len();
pub const FAILURE_FACTOR_HIGH: f64 = 10.0;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Weighting {
    Original,
    FailuresLow,
    FailuresHigh,
    UniformRandom,
}

impl Weighting {
    pub const ALL: [Weighting; 4] = [Weighting::Original, Weighting::FailuresLow, Weighting::FailuresHigh, Weighting::UniformRandom];
    pub fn name(self) -> &'static str {
        match self {
            Weighting::Original => "original",
            Weighting::FailuresLow => "failures_low",
            Weighting::FailuresHigh => "failures_high",
            Weighting::UniformRandom => "uniform_random",
        }
    }
}

/// Points where at least half of the methods fail.
pub fn failure_points(means: &[Vec<f64>], score: &Score) -> Vec<bool> {
    let n = means[0].len();
    (0..n).map(|i| 2 * means.iter().filter(|s| score.is_failure(s[i])).count() >= means.len()).collect()
}

pub fn reweight(w: Weighting, p: &[f64], failing: &[bool], seed: u64) -> Vec<f64> {
    let raw: Vec<f64> = match w {
        Weighting::Original => p.to_vec(),
        Weighting::FailuresLow => p.iter().zip(failing).map(|(x, f)| if *f { x * FAILURE_FACTOR_LOW } else { *x }).collect(),
        Weighting::FailuresHigh => p.iter().zip(failing).map(|(x, f)| if *f { x * FAILURE_FACTOR_HIGH } else { *x }).collect(),
        Weighting::UniformRandom => {
            let mut rng = StdRng::seed_from_u64(seed ^ 0x0005_eed0_fa11);
            p.iter().map(|_| rng.gen::<f64>()).collect()
        }
    };
    let total: f64 = raw.iter().sum();
    raw.into_iter().map(|x| x / total).collect()
}

/// One line of the analysis.
#[derive(Debug, Clone, Serialize)]
pub struct SensRow {
    pub weighting: Weighting,
    pub selection: SelMethod,
    /// Number of points K.
    pub budget: usize,
    /// The RL method whose E_R is estimated.
    pub method: String,
    pub truth: f64,
    pub mean: f64,
    pub std: f64,
    /// Mean absolute error |estimate − E_R| over repetitions.
    pub abs_error: f64,
    pub reps: usize,
}

pub struct Params {
    pub budgets: Vec<usize>,
    pub reps: usize,
    pub seed: u64,
    pub restarts: usize,
}

/// Default sweep: 5, 10, 20, 50, 100, 200, … below |U|, then |U|.
pub fn default_budgets(n: usize) -> Vec<usize> {
    let mut b: Vec<usize> = [5, 10, 20, 50, 100, 200, 500, 1000, 2000].into_iter().filter(|&k| k < n).collect();
    b.push(n);
    b
}

fn rep_seed(seed: u64, k: usize, r: usize) -> u64 {
    seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ ((k as u64) << 32) ^ r as u64
}

/// The sensitivity rows of a score table, over its scored points only, and their
/// number: a point of p = 0 without scores is in no re-weighting and no selection
/// (methodology §3), and p > 0 without scores is an error. `budgets` defaults to
/// [`default_budgets`].
pub fn of_table(
    t: &crate::ScoreTable,
    budgets: Option<Vec<usize>>,
    reps: usize,
    restarts: usize,
    seed: u64,
) -> Result<(Vec<SensRow>, usize), crate::TableError> {
    let c = t.complete()?;
    let n = c.ids.len();
    let budgets = budgets.unwrap_or_else(|| default_budgets(n));
    let zf = t.family.standardized();
    let z: Vec<Vec<f64>> = c.ids.iter().map(|&i| zf[i].clone()).collect();
    Ok((analyse(&t.methods, &c.means, &c.p, &z, &t.family.score, &Params { budgets, reps, seed, restarts }), n))
}

/// Run the analysis. `means[m][i]` is method m's score on point i; `z` the
/// standardized features for M3.
pub fn analyse(methods: &[String], means: &[Vec<f64>], p: &[f64], z: &[Vec<f64>], score: &Score, params: &Params) -> Vec<SensRow> {
    let failing = failure_points(means, score);
    let weights: Vec<Vec<f64>> = Weighting::ALL.iter().map(|w| reweight(*w, p, &failing, params.seed)).collect();
    let truths: Vec<Vec<f64>> = weights.iter().map(|pw| means.iter().map(|s| overall(pw, s)).collect()).collect();
    let nw = Weighting::ALL.len();
    let nm = methods.len();
    let n = p.len();

    // acc[(w, sel, m)] = (Σ dev, Σ dev², Σ |dev|), dev = estimate − E_R, for one budget.
    let run_chunk = |k: usize, reps: std::ops::Range<usize>| -> Vec<[f64; 3]> {
        let mut acc = vec![[0.0; 3]; nw * NS * nm];
        for r in reps {
            let s = rep_seed(params.seed, k, r);
            let clustering = if k < n { super::select::cluster(z, k, s, params.restarts) } else { Clustering::identity(z) };
            for (wi, pw) in weights.iter().enumerate() {
                // In SelMethod::ALL order; M2u uses M2's draws (same seed).
                let sels: [Vec<Chosen>; NS] = [
                    m1(pw, k, &mut StdRng::seed_from_u64(s ^ 1 ^ ((wi as u64) << 8))),
                    m2(pw, k, &mut StdRng::seed_from_u64(s ^ 2 ^ ((wi as u64) << 8))),
                    clustering.weights(z, pw, s),
                    m2u(pw, k, &mut StdRng::seed_from_u64(s ^ 2 ^ ((wi as u64) << 8))),
                ];
                for (si, sel) in sels.iter().enumerate() {
                    for (mi, sm) in means.iter().enumerate() {
                        // Accumulate deviations from the truth: no cancellation when
                        // the estimate is (nearly) exact.
                        let dev = super::select::estimate(sel, sm) - truths[wi][mi];
                        let a = &mut acc[(wi * NS + si) * nm + mi];
                        a[0] += dev;
                        a[1] += dev * dev;
                        a[2] += dev.abs();
                    }
                }
            }
        }
        acc
    };

    let results = over_cores(params, n, nw * NS * nm, run_chunk);
    summarize_rows(methods, &truths, &results, params)
}

/// Run `chunk(K, repetitions)` for every (budget, chunk of repetitions) on all cores,
/// the most expensive (largest K) first, and sum the `width` accumulators per budget.
/// The tasks are independent, so the sums do not depend on the scheduling.
fn over_cores(
    params: &Params,
    n: usize,
    width: usize,
    chunk: impl Fn(usize, std::ops::Range<usize>) -> Vec<[f64; 3]> + Sync,
) -> Vec<Vec<[f64; 3]>> {
    const CHUNK: usize = 10;
    let mut tasks: Vec<(usize, std::ops::Range<usize>)> = Vec::new();
    for b in 0..params.budgets.len() {
        for r0 in (0..params.reps).step_by(CHUNK) {
            tasks.push((b, r0..(r0 + CHUNK).min(params.reps)));
        }
    }
    tasks.sort_by_key(|(b, _)| std::cmp::Reverse(params.budgets[*b].min(n)));
    let threads = std::thread::available_parallelism().map(|x| x.get()).unwrap_or(1).min(tasks.len()).max(1);
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results = std::sync::Mutex::new(vec![vec![[0.0; 3]; width]; params.budgets.len()]);
    std::thread::scope(|sc| {
        for _ in 0..threads {
            sc.spawn(|| loop {
                let j = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                let Some((b, reps)) = tasks.get(j) else { break };
                let acc = chunk(params.budgets[*b], reps.clone());
                let mut all = results.lock().unwrap();
                for (t, a) in all[*b].iter_mut().zip(acc) {
                    for q in 0..3 {
                        t[q] += a[q];
                    }
                }
            });
        }
    });
    results.into_inner().unwrap()
}

/// One row per (budget, weighting, selection, method) from the summed deviations.
fn summarize_rows(methods: &[String], truths: &[Vec<f64>], results: &[Vec<[f64; 3]>], params: &Params) -> Vec<SensRow> {
    let nm = methods.len();
    let mut rows = Vec::new();
    let r = params.reps as f64;
    for (bi, &k) in params.budgets.iter().enumerate() {
        for (wi, w) in Weighting::ALL.iter().enumerate() {
            for (si, sel) in SelMethod::ALL.iter().enumerate() {
                for (mi, m) in methods.iter().enumerate() {
                    let [sum, sq, abs] = results[bi][(wi * NS + si) * nm + mi];
                    let dev = sum / r;
                    let mean = truths[wi][mi] + dev;
                    let var = if params.reps > 1 { ((sq - r * dev * dev) / (r - 1.0)).max(0.0) } else { 0.0 };
                    rows.push(SensRow {
                        weighting: *w,
                        selection: *sel,
                        budget: k,
                        method: m.clone(),
                        truth: truths[wi][mi],
                        mean,
                        std: var.sqrt(),
                        abs_error: abs / r,
                        reps: params.reps,
                    });
                }
            }
        }
    }
    rows
}

#[cfg(test)]
mod tests {
    use super::*;
    use famjoco_family::{Direction, Normalization};

    #[test]
    fn full_budget_has_zero_error_and_reweightings_renormalize() {
        let score = Score {
            metric: "x".into(),
            direction: Direction::Higher,
            normalization: Normalization::None,
            failure: 0.2,
            description: String::new(),
            anchors: None,
        };
        let n = 12;
        let p = vec![1.0 / n as f64; n];
        let z: Vec<Vec<f64>> = (0..n).map(|i| vec![i as f64, (i % 3) as f64]).collect();
        let means = vec![(0..n).map(|i| i as f64 / 10.0).collect::<Vec<_>>(), (0..n).map(|i| 1.0 - i as f64 / 20.0).collect()];
        let methods = vec!["a".to_string(), "b".to_string()];
        let rows = analyse(&methods, &means, &p, &z, &score, &Params { budgets: vec![3, n], reps: 20, seed: 1, restarts: 2 });
        assert_eq!(rows.len(), 2 * 4 * NS * 2);
        for row in rows.iter().filter(|r| r.budget == n) {
            assert!(row.abs_error < 1e-12 && row.std < 1e-9, "{row:?}");
        }
        // Failure points (a fails on 0, 1, 2; b never): with 2 methods, "at least half" = a alone.
        let failing = failure_points(&means, &score);
        assert_eq!(failing.iter().filter(|f| **f).count(), 3);
        for w in Weighting::ALL {
            let pw = reweight(w, &p, &failing, 3);
            assert!((pw.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        }
        let low = reweight(Weighting::FailuresLow, &p, &failing, 0);
        assert!((low[0] / low[5] - FAILURE_FACTOR_LOW).abs() < 1e-12);
    }
}
