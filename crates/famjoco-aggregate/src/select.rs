//! Budgeted approximations (methodology §3): choose K = ⌊N/n⌋ points before training.
//!
//! Every method returns points with weights; the estimate is Σ weight_i · s_i:
//! - M1: K i.i.d. draws from p; weight = draws / K (repeats count again).
//! - M2: K distinct points drawn successively ∝ p among those left; weight
//!   q_i = p_i / Σ_{j∈X} p_j. (Unbiased for uniform p; for non-uniform p this ratio
//!   estimator has a small bias, as any successive-sampling ratio estimator does.)
//! - M3: k-means (linfa) with k = K on the standardized features (log first where a
//!   feature declares it), points weighted equally, seeded, with restarts; each
//!   centroid is replaced by its nearest family member (ties: uniformly at random
//!   among the tied members, from the selection's seed; a member already taken goes
//!   to the next nearest); weight = the summed p of the cluster.
//!
//! With K ≥ |U| every method returns the whole family with weights p, so the
//! estimate is E_R exactly.

use famjoco_family::Family;
use linfa::traits::{Fit, Predict};
use linfa::DatasetBase;
use linfa_clustering::{KMeans, KMeansInit};
use ndarray::Array2;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SelMethod {
    M1,
    M2,
    M3,
    /// M2's draws with Des Raj's unbiased estimator instead of the ratio estimator.
    M2u,
}

impl SelMethod {
    pub const ALL: [SelMethod; 4] = [SelMethod::M1, SelMethod::M2, SelMethod::M3, SelMethod::M2u];
    /// The method of a name (`m1`, `m2`, `m3`, `m2u`).
    pub fn from_name(name: &str) -> Option<SelMethod> {
        SelMethod::ALL.into_iter().find(|m| m.name() == name)
    }
    pub fn name(self) -> &'static str {
        match self {
            SelMethod::M1 => "m1",
            SelMethod::M2 => "m2",
            SelMethod::M3 => "m3",
            SelMethod::M2u => "m2u",
        }
    }
    /// Whether the weights of a selection sum to 1 (all but M2u's unbiased weights).
    pub fn normalized(self) -> bool {
        self != SelMethod::M2u
    }
}

/// A chosen point and its weight in the estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct Chosen {
    pub id: usize,
    pub weight: f64,
    /// How often M1 drew it (1 for M2 and M3).
    pub draws: usize,
}

/// Estimate Σ weight · s over a selection.
pub fn estimate(sel: &[Chosen], s: &[f64]) -> f64 {
    sel.iter().map(|c| c.weight * s[c.id]).sum()
}

/// The whole family: every point of positive importance, weighted by p (points of
/// zero importance would cost a training and weigh nothing).
fn whole(p: &[f64]) -> Vec<Chosen> {
    p.iter().enumerate().filter(|(_, &w)| w > 0.0).map(|(id, &w)| Chosen { id, weight: w, draws: 1 }).collect()
}

/// Index drawn ∝ weights (a cumulative table and a binary search).
fn draw(cdf: &[f64], rng: &mut StdRng) -> usize {
    let u = rng.gen::<f64>() * cdf[cdf.len() - 1];
    cdf.partition_point(|&c| c <= u).min(cdf.len() - 1)
}

/// M1: random with replacement.
pub fn m1(p: &[f64], k: usize, rng: &mut StdRng) -> Vec<Chosen> {
    if k >= p.len() {
        return whole(p);
    }
    let mut cdf = Vec::with_capacity(p.len());
    let mut acc = 0.0;
    for w in p {
        acc += w;
        cdf.push(acc);
    }
    let mut counts = vec![0usize; p.len()];
    for _ in 0..k {
        counts[draw(&cdf, rng)] += 1;
    }
    counts.iter().enumerate().filter(|(_, &c)| c > 0).map(|(id, &c)| Chosen { id, weight: c as f64 / k as f64, draws: c }).collect()
}

/// One successive draw ∝ p among the points `left`, which loses the drawn point (M2
/// and M2u share it, so with one seed they draw the same points).
fn draw_from(left: &mut Vec<usize>, p: &[f64], rng: &mut StdRng) -> usize {
    let mass: f64 = left.iter().map(|&i| p[i]).sum();
    let u = rng.gen::<f64>() * mass;
    let mut acc = 0.0;
    let mut pick = left.len() - 1;
    for (j, &i) in left.iter().enumerate() {
        acc += p[i];
        if u < acc {
            pick = j;
            break;
        }
    }
    left.swap_remove(pick)
}

/// M2: random without replacement, successive draws ∝ p among the points of positive
/// importance (never spending budget on a point that weighs nothing: with K at least
/// their number, it is the whole family).
pub fn m2(p: &[f64], k: usize, rng: &mut StdRng) -> Vec<Chosen> {
    let mut left: Vec<usize> = (0..p.len()).filter(|&i| p[i] > 0.0).collect();
    if k >= left.len() {
        return whole(p);
    }
    let mut chosen = Vec::with_capacity(k);
    for _ in 0..k {
        chosen.push(draw_from(&mut left, p, rng));
    }
    chosen.sort_unstable();
    let total: f64 = chosen.iter().map(|&i| p[i]).sum();
    chosen.into_iter().map(|id| Chosen { id, weight: p[id] / total, draws: 1 }).collect()
}

/// M2u: M2's successive draws ∝ p without replacement, estimated with Des Raj's
/// ordered estimator, which is unbiased for E_R under any p (M2's ratio estimator is
/// biased when p is not uniform). With draws x_1..x_K in order and P_j the importance
/// drawn before x_j, t_j = Σ_{i<j} p_{x_i} s_{x_i} + (1 − P_j) s_{x_j} is unbiased
/// given the earlier draws, and the estimate is their mean. As weights on s:
/// w_{x_j} = ((K − j) p_{x_j} + 1 − P_j) / K (1-based j), which need not sum to 1.
pub fn m2u(p: &[f64], k: usize, rng: &mut StdRng) -> Vec<Chosen> {
    let mut left: Vec<usize> = (0..p.len()).filter(|&i| p[i] > 0.0).collect();
    if k >= left.len() {
        return whole(p);
    }
    let total: f64 = left.iter().map(|&i| p[i]).sum();
    let mut out = Vec::with_capacity(k);
    let mut before = 0.0;
    for j in 1..=k {
        let id = draw_from(&mut left, p, rng);
        let pi = p[id] / total;
        out.push(Chosen { id, weight: ((k - j) as f64 * pi + 1.0 - before) / k as f64, draws: 1 });
        before += pi;
    }
    out.sort_by_key(|c| c.id);
    out
}

/// The k-means part of M3, which does not depend on p: the partition and each
/// cluster's exact centroid, so callers can re-weight cheaply ([`Clustering::weights`]
/// chooses the representatives for a given p).
#[derive(Debug, Clone)]
pub struct Clustering {
    /// Cluster of each point.
    pub labels: Vec<usize>,
    /// The exact mean of each cluster's members in standardized space (methodology §3: not
    /// an iterate of the solver, which stops about 1e-7 away and would break ties by
    /// accident).
    pub centroids: Vec<Vec<f64>>,
}

/// Relative tolerance for comparing squared distances (methodology §3): equidistant members
/// tie, and a tie is broken at random (see [`Clustering::weights`]).
pub const TIE_TOLERANCE: f64 = 1e-9;

/// Is `a` smaller than `b` beyond the relative tolerance?
fn clearly_less(a: f64, b: f64) -> bool {
    a < b - TIE_TOLERANCE * (a.abs().max(b.abs()) + f64::MIN_POSITIVE)
}

fn sq_dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

impl Clustering {
    /// Each point its own cluster (K >= |U|).
    pub fn identity(z: &[Vec<f64>]) -> Clustering {
        Clustering { labels: (0..z.len()).collect(), centroids: z.to_vec() }
    }

    /// From a partition: centroids are the exact means of the members.
    pub fn from_labels(z: &[Vec<f64>], labels: Vec<usize>, k: usize) -> Clustering {
        let d = z.first().map_or(0, |r| r.len());
        let mut sum = vec![vec![0.0; d]; k];
        let mut count = vec![0usize; k];
        for (row, &c) in z.iter().zip(&labels) {
            count[c] += 1;
            for (s, x) in sum[c].iter_mut().zip(row) {
                *s += x;
            }
        }
        let centroids = sum
            .into_iter()
            .zip(&count)
            .map(|(s, &n)| s.into_iter().map(|x| if n > 0 { x / n as f64 } else { f64::NAN }).collect())
            .collect();
        Clustering { labels, centroids }
    }

    /// Sum of squared distances of the points to their exact centroids.
    pub fn inertia(&self, z: &[Vec<f64>]) -> f64 {
        z.iter().zip(&self.labels).map(|(r, &c)| sq_dist(r, &self.centroids[c])).sum()
    }

    /// The selection for importance `p` (methodology §3): each cluster weighs the summed p of
    /// its members and is represented by the point nearest its centroid among those
    /// with p > 0 and not taken by another cluster. Members within [`TIE_TOLERANCE`] of
    /// the nearest tie, and the tie is broken uniformly at random by a generator
    /// derived from `seed`. Why not the lowest id: on symmetric grids the exact
    /// centroids are often equidistant from 2–8 members, and the lowest id is always
    /// the lowest value of the first features — a systematic choice that biased M3
    /// (+0.048 on a three-feature grid at K = 10, worse than M1). A cluster of zero
    /// weight gets no representative and trains nothing: K shrinks by one. Clusters are
    /// served in the order of their lowest member id and tied members are drawn from in
    /// id order, so the result depends on the seed, not on the solver's labels or the
    /// points' order in memory.
    pub fn weights(&self, z: &[Vec<f64>], p: &[f64], seed: u64) -> Vec<Chosen> {
        let k = self.centroids.len();
        let mut w = vec![0.0; k];
        let mut first = vec![usize::MAX; k];
        for (i, &c) in self.labels.iter().enumerate() {
            w[c] += p[i];
            first[c] = first[c].min(i);
        }
        let mut order: Vec<usize> = (0..k).filter(|&c| w[c] > 0.0).collect();
        order.sort_by_key(|&c| first[c]);
        let mut rng = StdRng::seed_from_u64(seed ^ TIE_STREAM);
        let mut taken = vec![false; z.len()];
        let mut out = Vec::with_capacity(order.len());
        for c in order {
            let free = |i: &usize| p[*i] > 0.0 && !taken[*i];
            let d2: Vec<(usize, f64)> = (0..z.len()).filter(free).map(|i| (i, sq_dist(&z[i], &self.centroids[c]))).collect();
            let nearest = d2.iter().map(|&(_, d)| d).fold(f64::INFINITY, f64::min);
            assert!(nearest.is_finite(), "no more clusters of positive weight than points of positive importance");
            let tied: Vec<usize> = d2.iter().filter(|&&(_, d)| !clearly_less(nearest, d)).map(|&(i, _)| i).collect();
            let id = tied[if tied.len() > 1 { rng.gen_range(0..tied.len()) } else { 0 }];
            taken[id] = true;
            out.push(Chosen { id, weight: w[c], draws: 1 });
        }
        out.sort_by_key(|c| c.id);
        out
    }
}

/// Mixed into a selection's seed for M3's tie-breaking, so that its stream is not
/// k-means++'s.
const TIE_STREAM: u64 = 0x7469_655f_6272_6b21;

/// k-means++ seeding (D² sampling), O(n·k·d) with running minimum distances.
fn kmeans_pp(z: &[Vec<f64>], k: usize, rng: &mut StdRng) -> Array2<f64> {
    let (n, d) = (z.len(), z[0].len());
    let dist = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>();
    let mut centers = Array2::zeros((k, d));
    let first = rng.gen_range(0..n);
    centers.row_mut(0).assign(&ndarray::ArrayView1::from(&z[first][..]));
    let mut best: Vec<f64> = z.iter().map(|x| dist(x, &z[first])).collect();
    for c in 1..k {
        let total: f64 = best.iter().sum();
        let pick = if total > 0.0 {
            let u = rng.gen::<f64>() * total;
            let mut acc = 0.0;
            best.iter()
                .position(|&b| {
                    acc += b;
                    acc > u
                })
                .unwrap_or(n - 1)
        } else {
            rng.gen_range(0..n)
        };
        centers.row_mut(c).assign(&ndarray::ArrayView1::from(&z[pick][..]));
        for (b, x) in best.iter_mut().zip(z) {
            *b = b.min(dist(x, &z[pick]));
        }
    }
    centers
}

/// k-means with k clusters on standardized rows `z`, seeded, `restarts` runs (the
/// lowest inertia wins; within the tie tolerance, the earlier run). linfa runs Lloyd's
/// iterations from our own k-means++ seeds: its built-in k-means++ costs O(n·k²),
/// which dominates for large k.
pub fn cluster(z: &[Vec<f64>], k: usize, seed: u64, restarts: usize) -> Clustering {
    let n = z.len();
    if k >= n {
        return Clustering::identity(z);
    }
    let d = z[0].len();
    let data = Array2::from_shape_vec((n, d), z.iter().flatten().copied().collect()).expect("rectangular rows");
    let ds = DatasetBase::from(data.clone());
    let mut rng = StdRng::seed_from_u64(seed);
    let mut best: Option<(f64, Clustering)> = None;
    for _ in 0..restarts.max(1) {
        let init = kmeans_pp(z, k, &mut rng);
        let model = KMeans::params_with_rng(k, StdRng::seed_from_u64(rng.gen()))
            .init_method(KMeansInit::Precomputed(init))
            .n_runs(1)
            .max_n_iterations(300)
            .tolerance(1e-6)
            .fit(&ds)
            .expect("k-means on finite standardized data with k < n");
        let cl = Clustering::from_labels(z, model.predict(&data).to_vec(), k);
        let inertia = cl.inertia(z);
        if best.as_ref().is_none_or(|b| clearly_less(inertia, b.0)) {
            best = Some((inertia, cl));
        }
    }
    best.expect("at least one run").1
}

/// The thesis (§8.1) finds k-means "inefficient when the point MDP distribution has a
/// higher number of dimensions" and recommends random sampling with replacement (M1)
/// there. famjoco's reading of "higher": fewer clusters than the 2^d corners of the d
/// features that vary among the points with importance, so K clusters cannot split the
/// family along every feature at once. The warning, or `None`.
pub fn m3_dimension_warning(f: &Family, k: usize) -> Option<String> {
    let weighted: Vec<usize> = f.points.iter().filter(|p| p.importance > 0.0).map(|p| p.id).collect();
    let varying: Vec<&str> = f
        .features
        .iter()
        .enumerate()
        .filter(|(j, _)| famjoco_family::plotting::distinct_values(f, &weighted, *j) > 1)
        .map(|(_, x)| x.name.as_str())
        .collect();
    let corners = 1u64.checked_shl(varying.len() as u32).unwrap_or(u64::MAX);
    ((k as u64) < corners).then(|| {
        format!(
            "M3 with K = {k} on {} varying features ({}): fewer clusters than their 2^{} = {corners} corners, where the thesis (§8.1) finds k-means inefficient and recommends random sampling with replacement (--method m1); `famjoco sensitivity` measures which selection is more accurate on a family's scores",
            varying.len(),
            varying.join(", "),
            varying.len()
        )
    })
}

/// M3 for standardized rows `z` and importance `p`.
pub fn m3(z: &[Vec<f64>], p: &[f64], k: usize, seed: u64, restarts: usize) -> Vec<Chosen> {
    if k >= p.len() {
        return whole(p);
    }
    cluster(z, k, seed, restarts).weights(z, p, seed)
}

/// Run one selection method with K points.
pub fn select(method: SelMethod, family: &Family, p: &[f64], k: usize, seed: u64, restarts: usize) -> Vec<Chosen> {
    let mut rng = StdRng::seed_from_u64(seed);
    match method {
        SelMethod::M1 => m1(p, k, &mut rng),
        SelMethod::M2 => m2(p, k, &mut rng),
        SelMethod::M3 => m3(&family.standardized(), p, k, seed, restarts),
        SelMethod::M2u => m2u(p, k, &mut rng),
    }
}

/// The published selection: which points to train, with their weights.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SelectionFile {
    pub family: String,
    pub method: SelMethod,
    /// Models that may be trained (N).
    pub budget: usize,
    pub seeds_per_point: usize,
    /// K = ⌊N / n⌋ (M1 may list fewer distinct points: repeats raise `draws`).
    pub k: usize,
    pub seed: u64,
    pub points: Vec<SelectedPoint>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SelectedPoint {
    pub id: usize,
    pub weight: f64,
    pub draws: usize,
    pub context: BTreeMap<String, f64>,
}

#[derive(Debug, thiserror::Error)]
#[error("{file}: {msg}")]
pub struct SelectionError {
    pub file: String,
    pub msg: String,
}

impl SelectionError {
    /// Whether the error is in the user's input (exit status 2): always, a selection file is the user's.
    pub fn is_usage(&self) -> bool {
        true
    }
}

impl SelectionFile {
    pub fn new(family: &Family, method: SelMethod, budget: usize, seeds_per_point: usize, seed: u64, chosen: &[Chosen]) -> Self {
        SelectionFile {
            family: family.name.clone(),
            method,
            budget,
            seeds_per_point,
            k: budget / seeds_per_point,
            seed,
            points: chosen
                .iter()
                .map(|c| SelectedPoint {
                    id: c.id,
                    weight: c.weight,
                    draws: c.draws,
                    context: family.features.iter().zip(&family.points[c.id].context).map(|(f, v)| (f.name.clone(), *v)).collect(),
                })
                .collect(),
        }
    }

    /// The file's text: a comment saying what it is and how to use it, then the TOML.
    pub fn to_text(&self) -> String {
        format!(
            "# famjoco selection: {} of family `{}`, budget {}, {} seed(s) per point, seed {}.\n# Estimate E_R as the sum of weight x score over these points.\n{}",
            self.method.name().to_uppercase(),
            self.family,
            self.budget,
            self.seeds_per_point,
            self.seed,
            toml::to_string(self).expect("a selection serializes")
        )
    }

    pub fn chosen(&self) -> Vec<Chosen> {
        self.points.iter().map(|p| Chosen { id: p.id, weight: p.weight, draws: p.draws }).collect()
    }

    /// Read and check a selection against its family.
    pub fn load(path: &Path, family: &Family) -> Result<SelectionFile, SelectionError> {
        let file = path.display().to_string();
        let bad = |msg: String| SelectionError { file: file.clone(), msg };
        let text = std::fs::read_to_string(path).map_err(|e| bad(format!("cannot read: {e}")))?;
        let s: SelectionFile = toml::from_str(&text).map_err(|e| bad(e.message().to_string()))?;
        if s.family != family.name {
            return Err(bad(format!("selection is for family `{}`, not `{}`", s.family, family.name)));
        }
        for (k, sp) in s.points.iter().enumerate() {
            let p =
                family.points.get(sp.id).ok_or_else(|| bad(format!("points[{k}].id = {}: no such point in `{}`", sp.id, family.name)))?;
            for (f, v) in family.features.iter().zip(&p.context) {
                if sp.context.get(&f.name) != Some(v) {
                    return Err(bad(format!("points[{k}] (id {}): context does not match the family's ({} = {v})", sp.id, f.name)));
                }
            }
            if !(sp.weight.is_finite() && sp.weight >= 0.0) {
                return Err(bad(format!("points[{k}].weight = {}: must be finite and >= 0", sp.weight)));
            }
        }
        let total: f64 = s.points.iter().map(|p| p.weight).sum();
        if s.method.normalized() && (total - 1.0).abs() > 1e-6 {
            return Err(bad(format!("weights sum to {total}, must sum to 1")));
        }
        Ok(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn uniform(n: usize) -> Vec<f64> {
        vec![1.0 / n as f64; n]
    }

    #[test]
    fn full_budget_returns_the_family_exactly() {
        let p = [0.1, 0.2, 0.7];
        let s = [1.0, 5.0, -2.0];
        let truth: f64 = p.iter().zip(&s).map(|(a, b)| a * b).sum();
        let z: Vec<Vec<f64>> = (0..3).map(|i| vec![i as f64]).collect();
        let mut rng = StdRng::seed_from_u64(0);
        for sel in [m1(&p, 3, &mut rng), m2(&p, 5, &mut rng), m3(&z, &p, 3, 0, 3)] {
            assert_eq!(estimate(&sel, &s), truth);
        }
    }

    #[test]
    fn single_point_family() {
        let mut rng = StdRng::seed_from_u64(0);
        assert_eq!(m1(&[1.0], 1, &mut rng), vec![Chosen { id: 0, weight: 1.0, draws: 1 }]);
        assert_eq!(m2(&[1.0], 1, &mut rng)[0].weight, 1.0);
    }

    #[test]
    fn m2_draws_distinct_points_and_renormalizes() {
        let p = [0.5, 0.3, 0.1, 0.1, 0.0];
        let mut rng = StdRng::seed_from_u64(3);
        for _ in 0..200 {
            let sel = m2(&p, 2, &mut rng);
            assert_eq!(sel.len(), 2);
            assert_ne!(sel[0].id, sel[1].id);
            assert!((sel.iter().map(|c| c.weight).sum::<f64>() - 1.0).abs() < 1e-12);
            assert!(sel.iter().all(|c| c.id != 4), "a zero-importance point is never drawn while others remain");
        }
    }

    /// Mean of `reps` estimates must be within 4 standard errors of the truth.
    fn assert_unbiased(mut est: impl FnMut(u64) -> f64, truth: f64, reps: usize) {
        let xs: Vec<f64> = (0..reps as u64).map(&mut est).collect();
        let mean = xs.iter().sum::<f64>() / reps as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (reps - 1) as f64;
        let se = (var / reps as f64).sqrt();
        assert!((mean - truth).abs() < 4.0 * se, "mean {mean} vs truth {truth} (se {se})");
    }

    #[test]
    fn m1_is_unbiased_for_any_importance() {
        let n = 50;
        let raw: Vec<f64> = (0..n).map(|i| 1.0 + (i % 7) as f64).collect();
        let total: f64 = raw.iter().sum();
        let p: Vec<f64> = raw.iter().map(|x| x / total).collect();
        let s: Vec<f64> = (0..n).map(|i| ((i * 37) % 11) as f64).collect();
        let truth: f64 = p.iter().zip(&s).map(|(a, b)| a * b).sum();
        assert_unbiased(|r| estimate(&m1(&p, 5, &mut StdRng::seed_from_u64(r)), &s), truth, 20_000);
    }

    #[test]
    fn m2_is_unbiased_for_uniform_importance() {
        let n = 50;
        let p = uniform(n);
        let s: Vec<f64> = (0..n).map(|i| ((i * 37) % 11) as f64).collect();
        let truth: f64 = p.iter().zip(&s).map(|(a, b)| a * b).sum();
        assert_unbiased(|r| estimate(&m2(&p, 5, &mut StdRng::seed_from_u64(r)), &s), truth, 20_000);
    }

    #[test]
    fn m3_recovers_planted_clusters() {
        // Three tight, well-separated blobs of 4, 5 and 6 points.
        let centers = [(-10.0, 0.0), (0.0, 10.0), (10.0, 0.0)];
        let sizes = [4, 5, 6];
        let mut z = Vec::new();
        let mut truth = Vec::new();
        for (c, (&(x, y), &m)) in centers.iter().zip(&sizes).enumerate() {
            for j in 0..m {
                z.push(vec![x + 0.01 * j as f64, y - 0.01 * j as f64]);
                truth.push(c);
            }
        }
        let p = uniform(z.len());
        for seed in 0..5 {
            let cl = cluster(&z, 3, seed, 5);
            // Same partition up to label names.
            for i in 0..z.len() {
                for j in 0..z.len() {
                    assert_eq!(cl.labels[i] == cl.labels[j], truth[i] == truth[j]);
                }
            }
            let mut w: Vec<f64> = cl.weights(&z, &p, seed).iter().map(|c| c.weight * 15.0).collect();
            w.sort_by(f64::total_cmp);
            assert!(w.iter().zip([4.0, 5.0, 6.0]).all(|(a, b)| (a - b).abs() < 1e-9), "{w:?}");
            // Each representative is a member of its own blob.
            let sel = cl.weights(&z, &p, seed);
            let mut blobs: Vec<usize> = sel.iter().map(|c| truth[c.id]).collect();
            blobs.sort_unstable();
            assert_eq!(blobs, vec![0, 1, 2]);
        }
    }

    #[test]
    fn m3_representatives_are_distinct_members() {
        let z: Vec<Vec<f64>> = (0..30).map(|i| vec![(i / 3) as f64, 0.0]).collect(); // triplicated values
        let cl = cluster(&z, 12, 1, 3);
        let mut reps: Vec<usize> = cl.weights(&z, &uniform(30), 1).iter().map(|c| c.id).collect();
        let n = reps.len();
        reps.sort_unstable();
        reps.dedup();
        assert_eq!(reps.len(), n, "two clusters share a representative");
        // One per non-empty cluster: 12 centroids over 10 distinct locations leave some
        // clusters empty, and an empty cluster weighs nothing and trains nothing.
        let mut nonempty = cl.labels.clone();
        nonempty.sort_unstable();
        nonempty.dedup();
        assert_eq!(n, nonempty.len());
    }

    #[test]
    fn m3_ties_are_broken_at_random_by_the_seed_and_reproducibly() {
        // Four pairs on a line, each pair symmetric about its mean: both members of a
        // pair are equidistant from the exact centroid, so each pair's representative
        // is a coin flip of the seed.
        let xs = [0.0, 1.0, 10.0, 11.0, 20.0, 21.0, 30.0, 31.0];
        let z: Vec<Vec<f64>> = xs.iter().map(|&x| vec![x / 10.0, 0.0]).collect();
        let p = uniform(8);
        let mut upper = [0usize; 4];
        let seeds = 400;
        for seed in 0..seeds {
            let sel = m3(&z, &p, 4, seed, 3);
            assert_eq!(sel, m3(&z, &p, 4, seed, 3), "a seed reproduces its selection");
            assert_eq!(sel.len(), 4);
            for (pair, c) in sel.iter().enumerate() {
                assert!(c.id / 2 == pair && (c.weight - 0.25).abs() < 1e-12, "seed {seed}: {sel:?}");
                upper[pair] += c.id % 2;
            }
        }
        // Each pair's upper member wins with probability 1/2: within 4 standard errors.
        for (pair, &u) in upper.iter().enumerate() {
            let frac = u as f64 / seeds as f64;
            assert!((frac - 0.5).abs() < 4.0 * (0.25 / seeds as f64).sqrt(), "pair {pair}: upper member chosen {frac}");
        }
    }

    #[test]
    fn m3_is_unbiased_on_a_symmetric_grid_where_lowest_id_ties_are_not() {
        // A 4 × 4 × 4 grid, K = 8: k-means splits it into octants whose exact centroids
        // are equidistant from the 8 members around them. The score rises with every
        // feature, so picking the lowest id (the lowest corner) underestimates.
        let grid: Vec<Vec<f64>> = (0..64).map(|i| vec![(i / 16) as f64, ((i / 4) % 4) as f64, (i % 4) as f64]).collect();
        let s: Vec<f64> = grid.iter().map(|r| r[0] + 0.5 * r[1] + 0.25 * r[2] + 0.1 * r[0] * r[1]).collect();
        let p = uniform(64);
        let truth: f64 = s.iter().sum::<f64>() / 64.0;
        let reps = 200;
        let est: Vec<f64> = (0..reps).map(|seed| estimate(&m3(&grid, &p, 8, seed, 3), &s)).collect();
        let mean = est.iter().sum::<f64>() / reps as f64;
        let var = est.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / (reps - 1) as f64;
        let se = (var / reps as f64).sqrt();
        assert!((mean - truth).abs() < 3.0 * se + 1e-9, "mean {mean} truth {truth} se {se}");
        // The lowest-id rule (first of the tied members) is biased far beyond that.
        let low: f64 = {
            let cl = cluster(&grid, 8, 0, 3);
            let mut sum = 0.0;
            for c in 0..8 {
                let members: Vec<usize> = (0..64).filter(|&i| cl.labels[i] == c).collect();
                let d = |i: usize| sq_dist(&grid[i], &cl.centroids[c]);
                let near = members.iter().map(|&i| d(i)).fold(f64::INFINITY, f64::min);
                let lowest = *members.iter().find(|&&i| !clearly_less(near, d(i))).unwrap();
                sum += s[lowest] * members.len() as f64 / 64.0;
            }
            sum
        };
        assert!(truth - low > 10.0 * se, "lowest-id estimate {low} vs truth {truth} (se {se})");
    }

    #[test]
    fn m3_never_spends_budget_on_zero_importance_points() {
        // Pair (0, 1): 0 has p = 0, so 1 represents, whatever the tie's draw. Pair (6, 7)
        // weighs nothing: it gets no representative and K shrinks to 3.
        let xs = [0.0, 1.0, 10.0, 11.0, 20.0, 21.0, 30.0, 31.0];
        let z: Vec<Vec<f64>> = xs.iter().map(|&x| vec![x / 10.0]).collect();
        let p = [0.0, 0.2, 0.2, 0.2, 0.2, 0.2, 0.0, 0.0];
        for seed in 0..6 {
            let sel = m3(&z, &p, 4, seed, 3);
            let ids: Vec<usize> = sel.iter().map(|c| c.id).collect();
            assert!(ids.len() == 3 && ids[0] == 1 && ids[1] / 2 == 1 && ids[2] / 2 == 2, "seed {seed}: {ids:?}");
            let w: Vec<f64> = sel.iter().map(|c| c.weight).collect();
            assert!((w[0] - 0.2).abs() < 1e-12 && (w[1] - 0.4).abs() < 1e-12 && (w[2] - 0.4).abs() < 1e-12, "{w:?}");
        }
        // M1 and M2 never draw them either, and the whole family leaves them out.
        let mut rng = StdRng::seed_from_u64(0);
        for _ in 0..200 {
            for sel in [m1(&p, 3, &mut rng), m2(&p, 3, &mut rng), m2u(&p, 3, &mut rng), m2(&p, 7, &mut rng)] {
                assert!(sel.iter().all(|c| p[c.id] > 0.0), "{sel:?}");
            }
        }
    }

    #[test]
    fn m2u_is_unbiased_under_non_uniform_importance_where_m2_is_not() {
        let n = 30;
        let raw: Vec<f64> = (0..n).map(|i| 1.0 + (i % 5) as f64 * 3.0).collect();
        let total: f64 = raw.iter().sum();
        let p: Vec<f64> = raw.iter().map(|x| x / total).collect();
        // Scores correlated with p: the ratio estimator's bias is visible.
        let s: Vec<f64> = (0..n).map(|i| (i % 5) as f64 + ((i * 7) % 3) as f64 * 0.1).collect();
        let truth: f64 = p.iter().zip(&s).map(|(a, b)| a * b).sum();
        assert_unbiased(|r| estimate(&m2u(&p, 6, &mut StdRng::seed_from_u64(r)), &s), truth, 40_000);
        let reps = 40_000;
        let m2_mean = (0..reps).map(|r| estimate(&m2(&p, 6, &mut StdRng::seed_from_u64(r)), &s)).sum::<f64>() / reps as f64;
        assert!((m2_mean - truth).abs() > 0.01, "M2's ratio estimator is biased here: {m2_mean} vs {truth}");
    }
}
