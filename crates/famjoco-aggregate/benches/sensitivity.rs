//! Sensitivity analysis at the scale of the cartpole family: 576 points, 6 methods,
//! budgets 5…576, R = 100 repetitions of M1/M2/M3 under the 4 weightings.
//!
//! Prints the wall time, the number of estimates per second, and the speed-up of
//! famjoco's M3 clustering (own k-means++ seeding + linfa's Lloyd iterations) over
//! linfa's built-in k-means++ initialisation, timed on the same clusterings here.
//! Scores are synthetic (seeded): the cost does not depend on their values.
//!
//! Run: `cargo bench -p famjoco-aggregate --bench sensitivity` (no torch or MuJoCo needed).
use famjoco_aggregate::select::cluster;
use famjoco_aggregate::sensitivity::{analyse, default_budgets, Params};
use famjoco_family::Family;
use linfa::traits::Fit;
use linfa::DatasetBase;
use linfa_clustering::KMeans;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::time::Instant;

fn main() {
    let f = Family::shipped("cartpole").unwrap();
    let n = f.points.len();
    let p: Vec<f64> = f.points.iter().map(|x| x.importance).collect();
    let z = f.standardized();
    let mut rng = StdRng::seed_from_u64(0);
    let methods: Vec<String> = ["sac", "td3", "ppo", "trpo", "ddpg", "a2c"].iter().map(|s| s.to_string()).collect();
    let means: Vec<Vec<f64>> = methods.iter().map(|_| (0..n).map(|_| rng.gen::<f64>()).collect()).collect();
    let budgets = default_budgets(n);
    let reps = 100;

    let t = Instant::now();
    let rows = analyse(&methods, &means, &p, &z, &f.score, &Params { budgets: budgets.clone(), reps, seed: 1, restarts: 3 });
    let secs = t.elapsed().as_secs_f64();
    let estimates = budgets.len() * reps * 4 * 3 * methods.len();
    println!("budgets {budgets:?}, R = {reps}, 6 methods, 4 weightings, M1/M2/M3: {} rows", rows.len());
    println!("sensitivity analysis: {secs:.2} s wall, {estimates} estimates, {:.0} estimates/s", estimates as f64 / secs);

    // Clustering cost against linfa's own k-means++ init (3 runs each), same k values.
    let data = ndarray::Array2::from_shape_vec((n, z[0].len()), z.iter().flatten().copied().collect()).unwrap();
    let ds = DatasetBase::from(data);
    let ks: Vec<usize> = budgets.iter().copied().filter(|&k| k < n).collect();
    let trials = 3;
    let t = Instant::now();
    for s in 0..trials {
        for &k in &ks {
            cluster(&z, k, s, 3);
        }
    }
    let ours = t.elapsed().as_secs_f64();
    let t = Instant::now();
    for s in 0..trials {
        for &k in &ks {
            KMeans::params_with_rng(k, StdRng::seed_from_u64(s)).n_runs(3).max_n_iterations(300).tolerance(1e-6).fit(&ds).unwrap();
        }
    }
    let linfa = t.elapsed().as_secs_f64();
    println!(
        "one sweep of clusterings (k = {ks:?}, 3 restarts): famjoco {:.1} ms, linfa built-in init {:.1} ms: {:.1}x faster",
        ours * 1000.0 / trials as f64,
        linfa * 1000.0 / trials as f64,
        linfa / ours
    );
}
