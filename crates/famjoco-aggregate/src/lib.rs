//! Aggregation: from per-point scores to the conclusions of the methodology (`docs/src/methodology.md`) §1–§6.
//!
//! Pure math over tables. Nothing here imports MuJoCo or torch (the module only uses
//! the pure `family` data), so it can be built and tested on its own.
//!
//! - [`ScoreTable`]: normalized scores per (method, point, seed), from a `famjoco run`
//!   results directory or an imported CSV.
//! - [`stats`]: overall performance E_R, bootstrap intervals, weighted median, IQM,
//!   failure mass, worst decile.
//! - [`select`]: budgeted selections M1/M2/M3 (methodology §3).
//! - [`sensitivity`]: how good each selection method is (methodology §4).
//! - [`profile`]: weighted performance profiles and dominance (methodology §5).
//! - [`report`]: the point-MDP-vs-family headline (methodology §6); [`charts`] draws it.

pub mod charts;
pub mod contribution;
pub mod nightly;
pub mod profile;
pub mod report;
pub mod report_dir;
pub mod select;
pub mod sensitivity;
pub mod stats;

use famjoco_family::Family;
use famjoco_results::{JobStatus, Layout, RecordError};
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

#[derive(Debug, thiserror::Error)]
pub enum TableError {
    #[error("{file}: {msg}")]
    Bad { file: String, msg: String },
    #[error("{file}: row {row}: {msg}")]
    Row { file: String, row: usize, msg: String },
    /// A results directory's record that cannot be used (see `famjoco_results::read`).
    #[error(transparent)]
    Record(#[from] RecordError),
}

impl TableError {
    /// Whether the error is in the user's input (exit status 2): a score table or
    /// record is the user's; failing to read one (I/O) is not.
    pub fn is_usage(&self) -> bool {
        match self {
            TableError::Record(e) => e.is_usage(),
            _ => true,
        }
    }
}

/// The scored points of a table ([`ScoreTable::complete`]), as parallel arrays.
#[derive(Debug, Clone)]
pub struct Complete {
    /// Family point ids kept.
    pub ids: Vec<usize>,
    /// Their importance (not renormalized: the points left out all have p = 0).
    pub p: Vec<f64>,
    /// `means[m][j]`: method m's mean score on point `ids[j]`.
    pub means: Vec<Vec<f64>>,
    /// `seeds[m][j]`: its per-seed scores.
    pub seeds: Vec<Vec<Vec<f64>>>,
}

impl Complete {
    /// Only the points with p > 0 (what profiles and histograms are drawn over).
    pub fn weighted(&self) -> Complete {
        let keep: Vec<usize> = (0..self.ids.len()).filter(|&j| self.p[j] > 0.0).collect();
        Complete {
            ids: keep.iter().map(|&j| self.ids[j]).collect(),
            p: keep.iter().map(|&j| self.p[j]).collect(),
            means: self.means.iter().map(|m| keep.iter().map(|&j| m[j]).collect()).collect(),
            seeds: self.seeds.iter().map(|m| keep.iter().map(|&j| m[j].clone()).collect()).collect(),
        }
    }
}

/// Normalized scores: `scores[m][i]` holds one value per seed of method `m` on point `i`.
#[derive(Debug, Clone)]
pub struct ScoreTable {
    pub family: Family,
    /// Importance p_i (the family's, or the table's `importance` column).
    pub importance: Vec<f64>,
    pub methods: Vec<String>,
    pub scores: Vec<Vec<Vec<f64>>>,
    /// The raw scores behind `scores`, same shape: a point's score is the mean of its
    /// raw seeds, normalized once (methodology §1), not a mean of rounded normalized values.
    pub raw: Vec<Vec<Vec<f64>>>,
    /// Where the table came from, for messages.
    pub source: String,
}

impl ScoreTable {
    /// An empty table over a family.
    pub fn new(family: Family, source: &str) -> Self {
        let importance = family.points.iter().map(|p| p.importance).collect();
        ScoreTable { family, importance, methods: Vec::new(), scores: Vec::new(), raw: Vec::new(), source: source.to_string() }
    }

    fn method_index(&mut self, m: &str) -> usize {
        if let Some(i) = self.methods.iter().position(|x| x == m) {
            return i;
        }
        self.methods.push(m.to_string());
        self.scores.push(vec![Vec::new(); self.family.points.len()]);
        self.raw.push(vec![Vec::new(); self.family.points.len()]);
        self.methods.len() - 1
    }

    /// Add a raw score (normalized here, as the family declares).
    pub fn push_raw(&mut self, method: &str, point: usize, raw: f64) {
        let s = self.family.score.normalization.apply(raw);
        let m = self.method_index(method);
        self.scores[m][point].push(s);
        self.raw[m][point].push(raw);
    }

    /// Per-point score: the mean of the raw seeds, normalized (None where a point has
    /// no score).
    pub fn point_means(&self, m: usize) -> Vec<Option<f64>> {
        let norm = &self.family.score.normalization;
        self.raw[m].iter().map(|v| (!v.is_empty()).then(|| norm.apply(v.iter().sum::<f64>() / v.len() as f64))).collect()
    }

    /// Per-point means, requiring every point with non-zero importance to have a
    /// score (zero-importance points may be missing; they count as 0 · anything).
    pub fn complete_means(&self, m: usize) -> Result<Vec<f64>, TableError> {
        let means = self.point_means(m);
        let missing: Vec<usize> = (0..means.len()).filter(|&i| means[i].is_none() && self.importance[i] > 0.0).collect();
        if !missing.is_empty() {
            let shown: Vec<String> = missing.iter().take(10).map(|i| i.to_string()).collect();
            return Err(TableError::Bad {
                file: self.source.clone(),
                msg: format!(
                    "method `{}` has no score for {} of {} points (ids {}{}); give the selection it was run on (--selection FILE) or the missing scores",
                    self.methods[m],
                    missing.len(),
                    means.len(),
                    shown.join(", "),
                    if missing.len() > 10 { ", …" } else { "" }
                ),
            });
        }
        Ok(means.into_iter().map(|x| x.unwrap_or(0.0)).collect())
    }

    /// The points every analysis over re-weightings or selections may use (methodology §3,
    /// "Missing scores"): a point with p > 0 must have a score for every method (else
    /// an error naming the points: never a zero in its place), and a point with p = 0
    /// is kept only where every method has a score.
    pub fn complete(&self) -> Result<Complete, TableError> {
        let all: Vec<Vec<Option<f64>>> = (0..self.methods.len()).map(|m| self.point_means(m)).collect();
        for m in 0..self.methods.len() {
            self.complete_means(m)?; // the error for missing scores at p > 0
        }
        let ids: Vec<usize> = (0..self.importance.len()).filter(|&i| all.iter().all(|mm| mm[i].is_some())).collect();
        Ok(Complete {
            p: ids.iter().map(|&i| self.importance[i]).collect(),
            means: all.iter().map(|mm| ids.iter().map(|&i| mm[i].expect("kept points are scored")).collect()).collect(),
            seeds: self.scores.iter().map(|sm| ids.iter().map(|&i| sm[i].clone()).collect()).collect(),
            ids,
        })
    }

    /// Estimate from a selection instead of the whole family: the importance becomes
    /// the selection's weights (methodology §3). Returns a description of the estimate.
    pub fn use_selection(&mut self, sel: &select::SelectionFile, path: &Path) -> String {
        let mut p = vec![0.0; self.family.points.len()];
        for c in sel.chosen() {
            p[c.id] += c.weight;
        }
        self.importance = p;
        format!(
            "selection {} of {} points (budget {}, {} seeds per point; {})",
            sel.method.name().to_uppercase(),
            sel.points.len(),
            sel.budget,
            sel.seeds_per_point,
            path.display()
        )
    }

    /// Keep only the named methods, in that order; each must have rows.
    pub fn restrict(&mut self, methods: &[String]) -> Result<(), TableError> {
        let mut scores = Vec::new();
        let mut raw = Vec::new();
        for m in methods {
            let i = self.methods.iter().position(|x| x == m).ok_or_else(|| TableError::Bad {
                file: self.source.clone(),
                msg: format!("method `{m}` has no rows (the table has {})", self.methods.join(", ")),
            })?;
            scores.push(self.scores[i].clone());
            raw.push(self.raw[i].clone());
        }
        self.methods = methods.to_vec();
        self.scores = scores;
        self.raw = raw;
        Ok(())
    }

    /// Read a CSV score table. Columns: `point`, `method`, `seed`, `score` (the raw
    /// score metric), optional `importance`, optional one column per context feature
    /// (checked against the family). Extra columns are an error.
    pub fn from_csv(family: Family, path: &Path) -> Result<ScoreTable, TableError> {
        let file = path.display().to_string();
        let bad = |msg: String| TableError::Bad { file: file.clone(), msg };
        let mut rdr = csv::ReaderBuilder::new().trim(csv::Trim::All).from_path(path).map_err(|e| bad(format!("cannot read: {e}")))?;
        let head: Vec<String> = rdr.headers().map_err(|e| bad(format!("bad header: {e}")))?.iter().map(String::from).collect();
        let cols = Columns::of(head, &family).map_err(&bad)?;
        let mut table = ScoreTable::new(family, &file);
        let n = table.family.points.len();
        let mut imp: Vec<Option<f64>> = vec![None; n];
        let mut seen: HashMap<(usize, String, u64), usize> = HashMap::new();
        for (r, rec) in rdr.records().enumerate() {
            let row = r + 2; // 1-based, after the header
            let rowerr = |msg: String| TableError::Row { file: file.clone(), row, msg };
            let rec = rec.map_err(|e| rowerr(e.to_string()))?;
            let x = cols.row(&rec, &table.family).map_err(rowerr)?;
            if let Some(w) = x.importance {
                match imp[x.point] {
                    Some(prev) if prev != w => {
                        return Err(rowerr(format!("importance {w} of point {} differs from {prev} on an earlier row", x.point)))
                    }
                    _ => imp[x.point] = Some(w),
                }
            }
            if let Some(prev) = seen.insert((x.point, x.method.clone(), x.seed), row) {
                return Err(rowerr(format!("repeats (point {}, method {}, seed {}) of row {prev}", x.point, x.method, x.seed)));
            }
            table.push_raw(&x.method, x.point, x.score);
        }
        if table.methods.is_empty() {
            return Err(bad("the table has no rows".into()));
        }
        if cols.importance.is_some() {
            // Points without rows keep importance 0 only if the column gives none.
            let p: Vec<f64> = imp.iter().map(|w| w.unwrap_or(0.0)).collect();
            let sum: f64 = p.iter().sum();
            if (sum - 1.0).abs() > 1e-6 {
                return Err(bad(format!("the importance column sums to {sum} over the family's points, must sum to 1")));
            }
            table.importance = p;
        }
        Ok(table)
    }

    /// Read a `famjoco run` results directory: `records/*.json`, one per job, read by
    /// `famjoco_results::read` (a damaged, misplaced or foreign record file is an
    /// error naming it, never skipped).
    pub fn from_results(family: Family, dir: &Path) -> Result<ScoreTable, TableError> {
        let file = dir.display().to_string();
        let layout = Layout::new(dir);
        if !layout.records_dir().is_dir() {
            return Err(TableError::Bad { file, msg: format!("cannot read {}: no such directory", layout.records_dir().display()) });
        }
        let records = famjoco_results::read::scan(&layout)?.checked()?;
        let mut table = ScoreTable::new(family, &file);
        let mut by_key: BTreeMap<(usize, String, u64), f64> = BTreeMap::new();
        for r in records {
            let pf = layout.record(&r.key()).display().to_string();
            let n = table.family.points.len();
            let point = table.family.points.get(r.point).ok_or_else(|| TableError::Bad {
                file: pf.clone(),
                msg: format!("unknown point id `{}` (family `{}` has ids 0..={})", r.point, table.family.name, n - 1),
            })?;
            if point.context != r.context {
                return Err(TableError::Bad {
                    file: pf.clone(),
                    msg: format!(
                        "point {} has context {:?} in the record but {:?} in the family: the family file changed",
                        r.point, r.context, point.context
                    ),
                });
            }
            if r.status != JobStatus::Ok {
                continue;
            }
            let raw = r
                .score_raw
                .filter(|s| s.is_finite())
                .ok_or_else(|| TableError::Bad { file: pf.clone(), msg: "status ok without a finite score_raw".into() })?;
            by_key.insert((r.point, r.method.to_string(), r.seed), raw);
        }
        for ((point, method, _), raw) in by_key {
            table.push_raw(&method, point, raw);
        }
        if table.methods.is_empty() {
            return Err(TableError::Bad { file, msg: "no finished (status ok) records".into() });
        }
        Ok(table)
    }
}

/// The columns of a CSV score table.
struct Columns {
    head: Vec<String>,
    point: usize,
    method: usize,
    seed: usize,
    score: usize,
    importance: Option<usize>,
    /// (feature index, column) of the feature columns present.
    features: Vec<(usize, usize)>,
}

/// One row of a CSV score table, checked against the family.
struct CsvRow {
    point: usize,
    method: String,
    seed: u64,
    score: f64,
    importance: Option<f64>,
}

impl Columns {
    /// The header: no column twice, the four required ones, nothing unknown.
    fn of(head: Vec<String>, family: &Family) -> Result<Columns, String> {
        if let Some((j, h)) = head.iter().enumerate().find(|(j, h)| head[..*j].contains(h)) {
            let first = head.iter().position(|x| x == h).unwrap_or(0);
            return Err(format!("column `{h}` appears twice in the header (columns {} and {})", first + 1, j + 1));
        }
        let col = |name: &str| head.iter().position(|h| h == name);
        let expected = "point, method, seed, score[, importance][, one column per feature]";
        let need = |name: &str| col(name).ok_or_else(|| format!("missing column `{name}` (columns: {expected})"));
        let (point, method, seed, score) = (need("point")?, need("method")?, need("seed")?, need("score")?);
        let features = family.features.iter().enumerate().filter_map(|(k, f)| col(&f.name).map(|c| (k, c))).collect();
        for h in &head {
            let known =
                ["point", "method", "seed", "score", "importance"].contains(&h.as_str()) || family.features.iter().any(|f| &f.name == h);
            if !known {
                return Err(format!(
                    "unknown column `{h}` (columns: {expected}; features of `{}`: {})",
                    family.name,
                    family.features.iter().map(|f| f.name.as_str()).collect::<Vec<_>>().join(", ")
                ));
            }
        }
        let importance = col("importance");
        Ok(Columns { head, point, method, seed, score, importance, features })
    }

    /// A row's values: a known point, a method, a seed, a finite score, feature values
    /// equal to the point's context, an importance ≥ 0.
    fn row(&self, rec: &csv::StringRecord, family: &Family) -> Result<CsvRow, String> {
        let get = |c: usize| rec.get(c).unwrap_or("");
        let n = family.points.len();
        let point: usize = get(self.point).parse().map_err(|_| format!("point `{}` is not a point id", get(self.point)))?;
        if point >= n {
            return Err(format!("unknown point id `{point}` (family `{}` has ids 0..={})", family.name, n - 1));
        }
        let method = get(self.method).to_string();
        if method.is_empty() {
            return Err("empty method".into());
        }
        let seed: u64 = get(self.seed).parse().map_err(|_| format!("seed `{}` is not a non-negative integer", get(self.seed)))?;
        let score: f64 = get(self.score).parse().map_err(|_| format!("score `{}` is not a number", get(self.score)))?;
        if !score.is_finite() {
            return Err(format!("score `{}` is not a finite number", get(self.score)));
        }
        for &(k, c) in &self.features {
            let h = &self.head[c];
            let v: f64 = get(c).parse().map_err(|_| format!("{h} `{}` is not a number", get(c)))?;
            if !v.is_finite() {
                return Err(format!("{h} `{}` is not a finite number", get(c)));
            }
            let want = family.points[point].context[k];
            if (v - want).abs() > 1e-9 * (1.0 + want.abs()) {
                return Err(format!("{h} = {v} but point {point} of family `{}` has {h} = {want}", family.name));
            }
        }
        let importance = match self.importance {
            None => None,
            Some(c) => {
                let w: f64 = get(c).parse().map_err(|_| format!("importance `{}` is not a number", get(c)))?;
                if !(w.is_finite() && w >= 0.0) {
                    return Err(format!("importance `{}` must be a finite number >= 0", get(c)));
                }
                Some(w)
            }
        };
        Ok(CsvRow { point, method, seed, score, importance })
    }
}

/// Load a score table: a directory is a results dir, anything else a CSV.
pub fn load(family: Family, path: &Path) -> Result<ScoreTable, TableError> {
    if path.is_dir() {
        ScoreTable::from_results(family, path)
    } else {
        ScoreTable::from_csv(family, path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An external family of `n` points on one feature, with the given importance.
    fn family(p: &[f64], failure: f64, direction: &str) -> Family {
        let values: Vec<String> = (0..p.len()).map(|i| i.to_string()).collect();
        let weights: Vec<String> = p.iter().map(|w| w.to_string()).collect();
        let text = format!(
            "name = \"t\"\ntask = \"external\"\nepisode_steps = 1\nframe_skip = 1\n[[features]]\nname = \"x\"\nunit = \"-\"\nvalues = [{}]\ntarget = {{ kind = \"gravity\" }}\n[importance]\nkind = \"points\"\nweights = [{}]\n[score]\nmetric = \"s\"\ndirection = \"{direction}\"\nnormalization = {{ kind = \"none\" }}\nfailure = {failure}\n",
            values.join(", "),
            weights.join(", ")
        );
        Family::parse(&text, "t.toml", None).unwrap()
    }

    #[test]
    fn missing_scores_are_never_zeros() {
        // Point 2 has p = 0 and no score: left out. Point 3 has p = 0 and a score: kept.
        let mut t = ScoreTable::new(family(&[0.5, 0.5, 0.0, 0.0], 0.2, "lower"), "t");
        for (m, pt, v) in [("a", 0, 0.4), ("a", 1, 0.6), ("a", 3, 0.9), ("b", 0, 0.3), ("b", 1, 0.1), ("b", 3, 0.2)] {
            t.push_raw(m, pt, v);
        }
        let c = t.complete().unwrap();
        assert_eq!(c.ids, vec![0, 1, 3]);
        assert_eq!(c.means[0], vec![0.4, 0.6, 0.9]);
        assert_eq!(c.weighted().ids, vec![0, 1], "profiles and histograms only use points that carry importance");
        // A point with p > 0 and no score for one method is an error naming it.
        let mut t = ScoreTable::new(family(&[0.5, 0.5, 0.0], 0.2, "lower"), "t");
        t.push_raw("a", 0, 0.4);
        t.push_raw("a", 1, 0.4);
        t.push_raw("b", 0, 0.4);
        let e = t.complete().unwrap_err().to_string();
        assert!(
            e.contains("method `b` has no score for 2 of 3 points (ids 1, 2)")
                || e.contains("method `b` has no score for 1 of 3 points (ids 1)"),
            "{e}"
        );
    }

    #[test]
    fn seeds_exactly_at_the_failure_threshold_fail_whatever_their_number() {
        let f = family(&[0.5, 0.5], 0.2, "higher");
        let mut t = ScoreTable::new(f, "t");
        for _ in 0..3 {
            t.push_raw("three", 0, 0.2);
        }
        t.push_raw("three", 1, 0.9);
        for _ in 0..2 {
            t.push_raw("two", 0, 0.2);
        }
        t.push_raw("two", 1, 0.9);
        for m in 0..2 {
            let means = t.complete_means(m).unwrap();
            assert_eq!(stats::failure_mass(&t.importance, &means, &t.family.score), 0.5, "{}", t.methods[m]);
        }
        // An empty failure mass is +0, never printed as -0.000.
        let none = stats::failure_mass(&[0.5, 0.5], &[0.9, 0.9], &t.family.score);
        assert!(none == 0.0 && none.is_sign_positive());
    }

    #[test]
    fn identical_methods_share_their_rank() {
        // The same score reached through different float paths still ties.
        let (a, b) = (0.1 + 0.2, 0.3);
        assert_ne!(a, b, "the two differ in the last bit");
        assert_eq!(report::ranks(&[a, b], famjoco_family::Direction::Higher), vec![1.5, 1.5]);
        assert_eq!(report::ranks(&[a, b, 0.1], famjoco_family::Direction::Lower), vec![2.5, 2.5, 1.0]);
    }
}
