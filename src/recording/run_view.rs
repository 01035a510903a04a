//! `OUT/run.rrd`: one recording for a whole run, so a single viewer window compares its
//! jobs. It holds every finished job's curves (read back from the job's own recording)
//! under `returns/<method>/p<point>/s<seed>/{train,eval}` and
//! `losses|statistics/<method>/<series>/p<point>/s<seed>` (one plot per series, a colour
//! per point), every point's final normalized score on one shared scale (`by_point/`), a
//! summary table, and the
//! family view at the two features that vary most among its points. It is rewritten, atomically, as jobs
//! finish (at most every [`REWRITE_EVERY`], and once when the run ends).

use super::layout::{grid_of, series_upto, Node};
use super::rr;
use super::{Mode, Recording, RecordingError};
use crate::family::Family;
use rr::external::re_log_encoding::rrd::DecoderApp;
use rr::external::re_log_types::{LogMsg, StoreKind, TimelineName};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// How often, at most, a run's recording is rewritten while its jobs finish; a large
/// run's file is rewritten less often (see [`RunView::maybe_write`]).
pub const REWRITE_EVERY: Duration = Duration::from_secs(30);

/// One finished job, as the run recording shows it.
struct Job {
    method: String,
    point: usize,
    seed: u64,
    score: Option<f64>,
    /// (entity, env_step, value) series from the job's recording.
    curves: Vec<(String, Vec<i64>, Vec<f64>)>,
}

pub struct RunView {
    path: PathBuf,
    family: Family,
    jobs: BTreeMap<String, Job>,
    written: Option<Instant>,
    /// How long the last write took.
    took: Duration,
    changed: bool,
}

impl RunView {
    pub fn new(path: &Path, family: &Family) -> RunView {
        RunView {
            path: path.to_path_buf(),
            family: family.clone(),
            jobs: BTreeMap::new(),
            written: None,
            took: Duration::ZERO,
            changed: false,
        }
    }

    /// A finished job (`key`), with its normalized score (None if it has none) and its
    /// recording, whose training and evaluation curves are read once, here.
    pub fn add(&mut self, key: &str, method: &str, point: usize, seed: u64, score: Option<f64>, recording: Option<&Path>) {
        let curves = recording.map(read_curves).unwrap_or_default();
        self.jobs.insert(key.to_string(), Job { method: method.to_string(), point, seed, score, curves });
        self.changed = true;
    }

    /// Rewrite the file if jobs were added and [`REWRITE_EVERY`] — or 20 times the last
    /// write's duration, for a run whose file has grown large — passed since the last
    /// write, so rewriting costs the run at most ~5 % of its time.
    pub fn maybe_write(&mut self) -> Result<(), RecordingError> {
        let every = REWRITE_EVERY.max(self.took * 20);
        if self.changed && self.written.is_none_or(|t| t.elapsed() >= every) {
            self.write()?;
        }
        Ok(())
    }

    /// Write the file now (atomically: a viewer or a kill never sees half of it).
    pub fn write(&mut self) -> Result<Option<PathBuf>, RecordingError> {
        if self.jobs.is_empty() {
            return Ok(None);
        }
        let t0 = Instant::now();
        let name = format!("{} run", self.family.name);
        let rec = Recording::open(Mode::Save, &self.path, &name)?;
        if let Some(s) = rec.stream() {
            self.log(s);
        }
        let done = rec.finish();
        self.written = Some(Instant::now());
        self.took = t0.elapsed();
        self.changed = false;
        done
    }

    /// Per method: mean normalized score per point over its seeds with a score.
    fn scores(&self) -> BTreeMap<String, Vec<(usize, f64)>> {
        let mut sums: BTreeMap<String, BTreeMap<usize, (f64, usize)>> = BTreeMap::new();
        for j in self.jobs.values() {
            let e = sums.entry(j.method.clone()).or_default().entry(j.point).or_insert((0.0, 0));
            if let Some(s) = j.score {
                e.0 += s;
                e.1 += 1;
            }
        }
        sums.into_iter()
            .map(|(m, p)| (m, p.into_iter().map(|(id, (s, n))| (id, if n > 0 { s / n as f64 } else { f64::NAN })).collect()))
            .collect()
    }

    fn log(&self, rec: &rr::RecordingStream) {
        use super::layout::{horizontal, tabs, text};
        let scores = self.scores();
        let methods: Vec<String> = scores.keys().cloned().collect();
        let shown: Vec<usize> = scores.values().flatten().map(|p| p.0).collect();
        let mut points = shown.clone();
        points.sort_unstable();
        points.dedup();
        let end_of_curves =
            self.jobs.values().filter_map(|j| j.curves.iter().flat_map(|c| c.1.last()).max().copied()).max().unwrap_or(1) as u64;
        let (leaves, mut returns) = self.log_curves(rec, &points, end_of_curves);
        let _ = rec.log_static("info/summary", &rr::TextDocument::from_markdown(self.summary(&scores)));
        let (x, y) = crate::family::plotting::varying_pair(&self.family, &shown);
        let family = super::family_view::log(rec, &self.family, &scores, x, y);
        let by_point =
            horizontal(vec![super::family_view::log_by_point(rec, &self.family, &scores), text("summary", "/info/summary").node()])
                .shares(&[2.0, 1.0]);
        let end = end_of_curves + end_of_curves.div_ceil(33);
        let (lo, hi) = robust_range(&mut returns);
        let returns = methods
            .iter()
            .map(|m| {
                series_upto(
                    &format!("{m}: returns, binned training episodes and final evaluation (env_step)"),
                    &format!("/returns/{m}"),
                    end,
                )
                .y_range(lo, hi)
                // The points table beside the plots is the legend (colour per point).
                .no_legend()
                .node()
            })
            .collect();
        let per = |group: &'static str| -> Vec<Node> {
            let views = methods.iter().flat_map(|m| {
                let l = leaves.get(&(group, m.clone())).cloned().unwrap_or_default();
                l.into_iter().map(move |leaf| {
                    series_upto(&format!("{m}: {leaf} (env_step)"), &format!("/{group}/{m}/{leaf}"), end).no_legend().node()
                })
            });
            views.collect()
        };
        let _ = rec.log_static("info/points", &rr::TextDocument::from_markdown(self.points_table(&points)));
        let returns = horizontal(vec![grid_of(returns), text("points (colour: p0 blue, p1 orange, … in id order)", "/info/points").node()])
            .shares(&[3.0, 1.0]);
        let root = tabs(vec![
            returns.named("returns (env_step)"),
            by_point.named("scores by point"),
            family.named("family view"),
            grid_of(per("losses")).named("losses (env_step)"),
            grid_of(per("statistics")).named("statistics (env_step)"),
        ]);
        let _ = super::layout::send(rec, root, Some("env_step"));
    }

    /// Every job's curves, binned, a colour per point: per (group, method) the series
    /// logged, and the drawn returns (for the y range).
    fn log_curves(&self, rec: &rr::RecordingStream, points: &[usize], end_of_curves: u64) -> (Leaves, Vec<f64>) {
        let mut leaves = Leaves::new();
        let mut returns = Vec::new();
        for j in self.jobs.values() {
            let colour = super::family_view::method_color(points.binary_search(&j.point).unwrap_or(0));
            let label = format!("p{} s{}", j.point, j.seed);
            for (entity, t, v) in &j.curves {
                let Some((group, leaf)) = group_of(entity) else { continue };
                let path = match group {
                    "returns" => format!("returns/{}/p{:04}/s{}/{leaf}", j.method, j.point, j.seed),
                    _ => format!("{group}/{}/{leaf}/p{:04}/s{}", j.method, j.point, j.seed),
                };
                leaves.entry((group, j.method.clone())).or_default().insert(leaf.to_string());
                let _ = if leaf == "eval" {
                    // One value at the end of training: a marker, not a line.
                    let m = rr::SeriesPoints::new().with_names([format!("{label} final")]).with_marker_sizes([6.0]).with_colors([colour]);
                    rec.log_static(path.as_str(), &m)
                } else {
                    rec.log_static(path.as_str(), &rr::SeriesLines::new().with_names([label.clone()]).with_colors([colour]))
                };
                let (t, v) = binned(t, v, end_of_curves.div_ceil(BINS as u64).max(1) as i64);
                if group == "returns" {
                    // The range of what is drawn (bin means), not of the raw episodes:
                    // a failing point's many short episodes would outnumber the rest.
                    returns.extend(v.iter().copied());
                }
                let time = rr::log::TimeColumn::new_sequence("env_step", t);
                let _ = rec.send_columns(path.as_str(), [time], rr::Scalars::new(v).columns_of_unit_batches().into_iter().flatten());
            }
        }
        (leaves, returns)
    }

    /// The run's points, their colour in the overlays and their context in the features
    /// that vary among them (hovering a curve names its `p<id> s<seed>`).
    fn points_table(&self, points: &[usize]) -> String {
        const NAMES: [&str; 6] = ["blue", "orange", "green", "pink", "sky blue", "vermillion"];
        let mut md = String::from("| point | colour | context |\n|---|---|---|\n");
        for (k, &p) in points.iter().enumerate() {
            md += &format!("| p{p} | {} | {} |\n", NAMES[k % NAMES.len()], self.context_label(p, points));
        }
        md + "\nCurves are means over bins of 1/50 of the budget; the final evaluation is a marker at the budget. The y range of the returns runs from their 2nd percentile to their maximum (a far worse outlier falls outside).\n"
    }

    /// The context of `point` in the features that vary among the run's `points` (at
    /// most three), e.g. `gravity 9.8, pole_length 0.5`.
    fn context_label(&self, point: usize, points: &[usize]) -> String {
        let c = &self.family.points[point].context;
        let varies = |f: usize| points.iter().any(|&p| self.family.points[p].context[f] != c[f]);
        let parts: Vec<String> =
            (0..c.len()).filter(|&f| varies(f)).take(3).map(|f| format!("{} {}", self.family.features[f].name, c[f])).collect();
        if parts.is_empty() {
            "the only point".into()
        } else {
            parts.join(", ")
        }
    }

    /// A Markdown table: per method, jobs, points, the normalized score's mean over
    /// points (uniform; the run's report has the weighted estimate and intervals), the
    /// worst and best point in the family's score direction, and the failures.
    fn summary(&self, scores: &BTreeMap<String, Vec<(usize, f64)>>) -> String {
        let sc = &self.family.score;
        let higher = sc.direction == crate::family::Direction::Higher;
        let mut md = format!("# {} — {} finished jobs\n\n", self.family.name, self.jobs.len());
        md += &format!("score: `{}`, normalized, **{}**\n\n", sc.metric, sc.direction.word());
        md += "| method | jobs | points | mean score over points | worst point | best point | failures |\n|---|---|---|---|---|---|---|\n";
        for (m, pts) in scores {
            let jobs = self.jobs.values().filter(|j| &j.method == m).count();
            let v: Vec<(usize, f64)> = pts.iter().copied().filter(|p| p.1.is_finite()).collect();
            let mean = v.iter().map(|p| p.1).sum::<f64>() / v.len().max(1) as f64;
            // "Better" follows the score's direction: on a lower-is-better family the
            // largest normalized score is the worst point.
            let better = |a: &(usize, f64), b: &(usize, f64)| if higher { a.1.total_cmp(&b.1) } else { b.1.total_cmp(&a.1) };
            let cell = |p: Option<&(usize, f64)>| p.map_or("-".to_string(), |p| format!("{:.3} (point {})", p.1, p.0));
            let failures = v.iter().filter(|p| sc.is_failure(p.1)).count();
            md += &format!(
                "| {m} | {jobs} | {} | {mean:.3} | {} | {} | {failures} of {} |\n",
                pts.len(),
                cell(v.iter().min_by(|a, b| better(a, b))),
                cell(v.iter().max_by(|a, b| better(a, b))),
                v.len()
            );
        }
        md += "\nScores are normalized (the family's anchors; see `famjoco show`); the mean is uniform over the points finished so far. `famjoco report` gives the importance-weighted estimate with its interval.\n";
        md
    }
}

/// Per (tab, method), the series logged.
type Leaves = BTreeMap<(&'static str, String), std::collections::BTreeSet<String>>;

/// Curves are drawn as means over this many bins of the run's budget.
const BINS: usize = 50;

/// Which tab a job's series goes to, and its name there (None: not drawn; the scores
/// by point show the per-job scores).
fn group_of(entity: &str) -> Option<(&'static str, &str)> {
    match entity {
        "train/episode_return" => Some(("returns", "train")),
        "eval/return" => Some(("returns", "eval")),
        "eval/score" | "eval/score_raw" => None,
        e if e.starts_with("train/loss/") => Some(("losses", e.trim_start_matches("train/loss/"))),
        e => Some(("statistics", e.trim_start_matches("train/"))),
    }
}

/// `(t, v)` as the means over bins of `width` env-steps, each at its samples' mean
/// time (the same bins for every job, so curves are comparable; a DQN run's thousands
/// of episode returns are a hairball drawn raw).
fn binned(t: &[i64], v: &[f64], width: i64) -> (Vec<i64>, Vec<f64>) {
    let mut bins: BTreeMap<i64, (f64, f64, usize)> = BTreeMap::new();
    for (&ti, &vi) in t.iter().zip(v) {
        let b = bins.entry(ti.max(1).saturating_sub(1) / width.max(1)).or_insert((0.0, 0.0, 0));
        (b.0, b.1, b.2) = (b.0 + ti as f64, b.1 + vi, b.2 + 1);
    }
    bins.values().map(|&(st, sv, n)| ((st / n as f64).round() as i64, sv / n as f64)).unzip()
}

/// The y range of the returns plots: from the 2nd percentile of what is drawn to its
/// maximum, widened by a tenth. Returns are bounded above (the best a task allows) but
/// not below: a job whose heavy pendulum spins at −26 000 per episode would squash
/// every other curve, while the best curves are the ones to see.
fn robust_range(v: &mut [f64]) -> (f64, f64) {
    v.sort_by(f64::total_cmp);
    let finite: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    let (Some(&lowest), Some(&hi)) = (finite.first(), finite.last()) else { return (0.0, 1.0) };
    let lo = finite[((finite.len() - 1) as f64 * 0.02).round() as usize].max(lowest);
    let pad = ((hi - lo) * 0.1).max(1e-6 * hi.abs().max(1.0));
    (lo - pad, hi + pad)
}

/// The `env_step` scalar series of a job recording (training curves, evaluation return
/// and score; not the per-frame evaluation reward). An unreadable file gives what was
/// read before the damage: the run recording is a view, the records are the results.
fn read_curves(path: &Path) -> Vec<(String, Vec<i64>, Vec<f64>)> {
    let Ok(f) = std::fs::File::open(path) else { return Vec::new() };
    let mut out: BTreeMap<String, Vec<(i64, f64)>> = BTreeMap::new();
    let timeline = TimelineName::from("env_step");
    for msg in DecoderApp::decode_lazy(std::io::BufReader::new(f)) {
        let Ok(LogMsg::ArrowMsg(store, m)) = msg else { continue };
        if store.kind() != StoreKind::Recording {
            continue;
        }
        let Ok(c) = rr::log::Chunk::from_arrow_msg(&m) else { continue };
        let entity = c.entity_path().to_string().trim_start_matches('/').to_string();
        if !(entity.starts_with("train/") || entity.starts_with("eval/")) || entity == "eval/reward" {
            continue;
        }
        let Some(desc) = c.component_descriptors().find(|d| d.component.as_str().ends_with("scalars")) else { continue };
        let times: Vec<i64> = c.iter_indices(&timeline).map(|(t, _)| t.as_i64()).collect();
        let series = out.entry(entity).or_default();
        for (t, v) in times.iter().zip(c.iter_slices::<f64>(desc.component)) {
            series.extend(v.iter().map(|x| (*t, *x)));
        }
    }
    out.into_iter()
        .filter(|(_, s)| !s.is_empty())
        .map(|(e, mut s)| {
            s.sort_by_key(|p| p.0);
            (e, s.iter().map(|p| p.0).collect(), s.iter().map(|p| p.1).collect())
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn long_curves_are_drawn_as_bin_means_and_outliers_do_not_set_the_range() {
        let t: Vec<i64> = (1..=1000).collect();
        let v: Vec<f64> = t.iter().map(|&x| x as f64).collect();
        let (bt, bv) = binned(&t, &v, 10);
        assert_eq!((bt.len(), bv.len()), (100, 100));
        assert_eq!((bt[0], bv[0]), (6, 5.5));
        assert_eq!(binned(&t[..50], &v[..50], 1).0.len(), 50, "bins of one step keep every sample");
        let mut r: Vec<f64> = (0..100).map(|i| -100.0 - i as f64).collect();
        r.push(-26_000.0);
        r.push(-50.0);
        let (lo, hi) = robust_range(&mut r);
        assert!(lo > -300.0 && (-50.0..-30.0).contains(&hi), "the low outlier is out, the best curve in: ({lo}, {hi})");
    }
}
