//! `OUT/run.rrd`: one recording for a whole run, so a single viewer window compares its
//! jobs. It holds every finished job's curves (read back from the job's own recording)
//! under `returns|losses|statistics/<method>/p<point>/s<seed>/<series>`, each point's final normalized score per method
//! (`scores/<method>` on the `point` timeline: x = point id), a summary table, and the
//! family view at the two features that vary most among its points. It is rewritten, atomically, as jobs
//! finish (at most every [`REWRITE_EVERY`], and once when the run ends).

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
        use super::layout::{bars, grid, horizontal, series, tabs, text, vertical};
        let scores = self.scores();
        let methods: Vec<String> = scores.keys().cloned().collect();
        for j in self.jobs.values() {
            for (entity, t, v) in &j.curves {
                // Grouped by kind first: a view's contents are path prefixes (rerun's
                // queries have no `**` inside a path).
                let (group, leaf) = match entity.as_str() {
                    "train/episode_return" => ("returns", "train"),
                    "eval/return" => ("returns", "eval"),
                    "eval/score" | "eval/score_raw" => ("scores", entity.trim_start_matches("eval/")),
                    e if e.starts_with("train/loss/") => ("losses", e.trim_start_matches("train/loss/")),
                    e => ("statistics", e.trim_start_matches("train/")),
                };
                if group == "scores" {
                    continue; // the per-point scores below show them
                }
                let path = format!("{group}/{}/p{:04}/s{}/{leaf}", j.method, j.point, j.seed);
                let label = format!("p{} s{} {leaf}", j.point, j.seed);
                let _ = if leaf == "eval" {
                    // One value at the end of training: a marker, not a line.
                    rec.log_static(path.as_str(), &rr::SeriesPoints::new().with_names([label]).with_marker_sizes([5.0]))
                } else {
                    rec.log_static(path.as_str(), &rr::SeriesLines::new().with_names([label]))
                };
                let time = rr::log::TimeColumn::new_sequence("env_step", t.iter().copied());
                let _ = rec.send_columns(
                    path.as_str(),
                    [time],
                    rr::Scalars::new(v.iter().copied()).columns_of_unit_batches().into_iter().flatten(),
                );
            }
        }
        for (m, pts) in &scores {
            // A static bar chart (x = point id): it shows whatever timeline is active.
            let ids: Vec<i64> = pts.iter().map(|p| p.0 as i64).collect();
            let values: Vec<f64> = pts.iter().map(|p| p.1).collect();
            let _ = rec.log_static(
                format!("scores/{m}"),
                &rr::BarChart::new(values.as_slice()).with_abscissa(ids.as_slice()).with_color(rr::Color::from_rgb(33, 145, 140)),
            );
        }
        let _ = rec.log_static("info/summary", &rr::TextDocument::from_markdown(self.summary(&scores)));
        let shown: Vec<usize> = scores.values().flatten().map(|p| p.0).collect();
        let (x, y) = crate::family::plotting::varying_pair(&self.family, &shown);
        let family = super::family_view::log(rec, &self.family, &scores, x, y);
        let per = |group: &str, title: &str| {
            grid(methods.iter().map(|m| series(&format!("{m}: {title}"), &format!("/{group}/{m}")).node()).collect(), 2)
        };
        let returns = per("returns", "returns (training episodes; final evaluation)");
        let losses = per("losses", "losses");
        let stats = per("statistics", "statistics");
        let bars =
            methods.iter().map(|m| bars(&format!("{m}: final normalized score per point (x = point id)"), &format!("/scores/{m}")).node());
        let by_point = horizontal(vec![vertical(bars.collect()), text("summary", "/info/summary").node()]).shares(&[2.0, 1.0]);
        let root = tabs(vec![
            vertical(vec![returns]).named("returns"),
            by_point.named("scores by point"),
            family.named("family view"),
            vertical(vec![losses]).named("losses"),
            vertical(vec![stats]).named("statistics"),
        ]);
        let _ = super::layout::send(rec, root, "env_step");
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
