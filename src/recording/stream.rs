//! The rerun implementation of [`Recording`] (cargo feature `rerun`).

use super::rr;
use super::{Mode, RecordingError};
use crate::family::{Family, Point};
use crate::mujoco::{Data, GeomType, Model, Obj};
use nalgebra::{Matrix3, Rotation3, UnitQuaternion};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::{Duration, Instant};

pub struct Recording {
    rec: Option<rr::RecordingStream>,
    /// (temporary path being written, final path) in save mode.
    files: Option<(PathBuf, PathBuf)>,
    /// The geoms' entity paths, once the model was logged.
    geoms: Vec<String>,
    /// The plane geoms (floors), drawn as a tile that follows the body.
    planes: Vec<usize>,
    /// The body the 3D view's camera follows (`world/follow`).
    followed: usize,
    /// The moving bodies' extent (m): the 3D camera stands back in proportion.
    extent: f32,
    /// Samples not yet sent (see [`Pending`]).
    pending: Mutex<Pending>,
    /// What the job view's "updates" panel says when the job logged no losses or
    /// statistics (an external method's are in its command's logs).
    no_updates: Option<String>,
    /// Send pending samples at least this often (a live viewer); `None` sends them once,
    /// when the recording finishes (a file).
    live: Option<Duration>,
}

/// Samples gathered per entity and sent as columns: one chunk per entity and timeline
/// instead of a chunk (≈ 1 KB of metadata) per sample or per batcher tick.
#[derive(Default)]
struct Pending {
    scalars: BTreeMap<Series, (Vec<i64>, Vec<f64>)>,
    /// Every scalar entity logged so far (sent or not): the layout plots each.
    seen: std::collections::BTreeSet<String>,
    poses: BTreeMap<Series, Poses>,
    sent: Option<Instant>,
}

/// An entity path and the timeline its samples are on.
type Series = (String, &'static str);
/// Times, translations and rotations (quaternions x, y, z, w).
type Poses = (Vec<i64>, Vec<[f32; 3]>, Vec<[f32; 4]>);

/// How often a live viewer gets the pending samples.
const LIVE_FLUSH: Duration = Duration::from_secs(1);

/// Half-width of the floor tile, m.
const FLOOR_HALF: f32 = 2.0;
/// Grid spacing of the floor tile, m; the tile moves in whole steps of it, so its lines
/// stand still in the world while it follows the body.
const FLOOR_STEP: f32 = 0.5;
/// The entity the 3D view's camera tracks: the followed body's frame.
pub const FOLLOW: &str = "world/follow";

/// A floor tile: grid lines every [`FLOOR_STEP`] over ±`hx` × ±`hy`.
fn floor_tile(hx: f32, hy: f32, color: rr::Color) -> rr::LineStrips3D {
    let nx = (hx / FLOOR_STEP).floor() as i32;
    let ny = (hy / FLOOR_STEP).floor() as i32;
    let mut strips: Vec<Vec<[f32; 3]>> = Vec::new();
    for i in -nx..=nx {
        let x = i as f32 * FLOOR_STEP;
        strips.push(vec![[x, -hy, 0.0], [x, hy, 0.0]]);
    }
    for j in -ny..=ny {
        let y = j as f32 * FLOOR_STEP;
        strips.push(vec![[-hx, y, 0.0], [hx, y, 0.0]]);
    }
    rr::LineStrips3D::new(strips).with_colors([color]).with_radii([0.005])
}

impl Recording {
    fn with(rec: Option<rr::RecordingStream>, files: Option<(PathBuf, PathBuf)>, live: Option<Duration>) -> Recording {
        let pending = Mutex::default();
        Recording { rec, files, geoms: Vec::new(), planes: Vec::new(), followed: 0, extent: 1.0, pending, no_updates: None, live }
    }

    pub fn disabled() -> Recording {
        Recording::with(None, None, None)
    }

    /// A recording named `name`; in save mode written to `path`. Its recording id is the
    /// file's absolute path: the same file always has the same id (a viewer that reopens
    /// it replaces it), two files never share one (a viewer never merges two jobs).
    pub fn open(mode: Mode, path: &Path, name: &str) -> Result<Recording, RecordingError> {
        let id = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
        // An explicit id turns rerun's recording properties (the name) off; one writer per
        // file, so they go back on.
        let builder = rr::RecordingStreamBuilder::new("famjoco")
            .recording_id(format!("famjoco:{}", id.display()))
            .recording_name(name)
            .send_properties(true);
        match mode {
            Mode::Off => Ok(Recording::disabled()),
            Mode::Spawn => {
                let rec = builder.spawn().map_err(|e| RecordingError::Spawn(e.to_string()))?;
                Ok(Recording::with(Some(rec), None, Some(LIVE_FLUSH)))
            }
            Mode::Save => {
                let io = |msg: String| RecordingError::Io { path: path.display().to_string(), msg };
                let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
                std::fs::create_dir_all(dir).map_err(|e| io(e.to_string()))?;
                let tmp = crate::atomic::temp_path(path);
                let rec = builder.save(&tmp).map_err(|e| io(e.to_string()))?;
                Ok(Recording::with(Some(rec), Some((tmp, path.to_path_buf())), None))
            }
        }
    }

    pub fn is_on(&self) -> bool {
        self.rec.is_some()
    }

    /// The family, point and (for a job) method and seed, as static data.
    pub fn context(&self, family: &Family, point: &Point, method: Option<&str>, seed: Option<u64>) {
        let Some(rec) = &self.rec else { return };
        let ctx: serde_json::Map<String, serde_json::Value> =
            family.features.iter().zip(&point.context).map(|(f, v)| (f.name.clone(), serde_json::json!(v))).collect();
        let json = serde_json::json!({ "family": family.name, "point": point.id, "method": method, "seed": seed, "context": ctx });
        let mut md = format!("# {} — point {}\n\n", family.name, point.id);
        if let (Some(m), Some(s)) = (method, seed) {
            md += &format!("method **{m}**, seed {s}\n\n");
        }
        md += "| feature | value | unit |\n|---|---|---|\n";
        for (f, v) in family.features.iter().zip(&point.context) {
            md += &format!("| {} | {v} | {} |\n", f.name, f.unit);
        }
        md += &format!("\nscore: `{}` ({})\n", family.score.metric, family.score.direction.word());
        let _ = rec.log_static("info/summary", &rr::TextDocument::from_markdown(md));
        let _ = rec.log_static("info/context", &rr::TextDocument::new(json.to_string()));
    }

    /// One scalar sample of `key` at `t` on `timeline` (gathered; see [`Pending`]). A
    /// sample carries its own timeline only: an evaluation reward no `env_step`, a loss
    /// no `eval_frame`.
    pub fn scalar(&self, timeline: &'static str, t: u64, key: &str, v: f64) {
        if self.rec.is_none() {
            return;
        }
        let mut p = self.pending.lock().unwrap_or_else(|e| e.into_inner());
        if !p.seen.contains(key) {
            p.seen.insert(key.to_string());
        }
        let s = p.scalars.entry((key.to_string(), timeline)).or_default();
        s.0.push(t as i64);
        s.1.push(v);
        self.maybe_send(&mut p);
    }

    /// In a live viewer, send what is pending once [`LIVE_FLUSH`] has passed.
    fn maybe_send(&self, p: &mut Pending) {
        if let Some(every) = self.live {
            if p.sent.is_none_or(|t| t.elapsed() >= every) {
                self.send(p);
            }
        }
    }

    /// Send every pending sample, one chunk per entity and timeline.
    fn send(&self, p: &mut Pending) {
        p.sent = Some(Instant::now());
        let Some(rec) = &self.rec else { return };
        for ((key, timeline), (t, v)) in std::mem::take(&mut p.scalars) {
            let time = rr::log::TimeColumn::new_sequence(timeline, t);
            let _ = rec.send_columns(key.as_str(), [time], rr::Scalars::new(v).columns_of_unit_batches().into_iter().flatten());
        }
        for ((key, timeline), (t, pos, quat)) in std::mem::take(&mut p.poses) {
            let time = rr::log::TimeColumn::new_sequence(timeline, t);
            let quat: Vec<rr::Quaternion> = quat.into_iter().map(rr::Quaternion::from_xyzw).collect();
            let cols = rr::Transform3D::update_fields().with_many_translation(pos).with_many_quaternion(quat).columns_of_unit_batches();
            let _ = rec.send_columns(key.as_str(), [time], cols.into_iter().flatten());
        }
    }

    /// The scalar samples not yet sent (a file's: all of them), for a job's checkpoint:
    /// (entity, timeline, times, values).
    pub fn unsent_scalars(&self) -> Vec<super::Series> {
        let p = self.pending.lock().unwrap_or_else(|e| e.into_inner());
        p.scalars.iter().map(|((k, tl), (t, v))| (k.clone(), tl.to_string(), t.clone(), v.clone())).collect()
    }

    /// Put back [`Recording::unsent_scalars`] of the recording a resumed job continues.
    pub fn restore_scalars(&self, series: Vec<super::Series>) {
        if self.rec.is_none() {
            return;
        }
        let mut p = self.pending.lock().unwrap_or_else(|e| e.into_inner());
        for (k, tl, t, v) in series {
            let Some(tl) = super::TIMELINES.iter().find(|x| **x == tl) else { continue };
            p.seen.insert(k.clone());
            let s = p.scalars.entry((k, tl)).or_default();
            s.0.extend(t);
            s.1.extend(v);
        }
    }

    /// Drop the recording without finishing it (a job that stopped at a checkpoint:
    /// the resumed job writes the whole file).
    pub fn abandon(self) {
        let Recording { rec, files, .. } = self;
        drop(rec);
        if let Some((tmp, _)) = files {
            let _ = std::fs::remove_file(tmp);
        }
    }

    /// The outcome (the final score), as `info/result` (static Markdown).
    pub fn outcome(&self, markdown: &str) {
        let Some(rec) = &self.rec else { return };
        let _ = rec.log_static("info/result", &rr::TextDocument::from_markdown(markdown));
    }

    /// The layout a job's recording opens on (see [`layout`]), from what it has logged.
    /// Two tabs, one per timeline, so no view of the default tab lacks its timeline:
    /// "training" (`env_step`, the default): the return curves with the final
    /// evaluation as a marker, one plot per loss and one per statistic (each its own
    /// y scale: an entropy of 8 and a KL of 0.01 cannot share one), the context and
    /// the final score; "final evaluation" (`eval_frame`): the episode in 3D with the
    /// camera following the body, its reward per frame, the context. The training
    /// plots span [0, 1.03 · steps] so the final marker is not cut at the edge. A
    /// file gets its layout once, at the end (`done`); a live viewer at the start too.
    /// Say `note` (markdown) in the job view's "updates" panel instead of "no update".
    pub fn no_updates_note(&mut self, note: &str) {
        self.no_updates = Some(note.to_string());
    }

    pub fn job_layout(&self, steps: u64, done: bool) {
        use super::layout::{grid_of, horizontal, series_upto, tabs, text, vertical};
        let Some(rec) = &self.rec else { return };
        if !done && self.live.is_none() {
            return;
        }
        let seen = self.pending.lock().unwrap_or_else(|e| e.into_inner()).seen.clone();
        let end = steps + steps.div_ceil(33);
        let _ = rec.log_static(
            "eval/return",
            &rr::SeriesPoints::new().with_markers([rr::MarkerShape::Circle]).with_marker_sizes([6.0]).with_names(["final evaluation"]),
        );
        let _ = rec.log_static("train/episode_return", &rr::SeriesLines::new().with_names(["training episodes"]));
        let plot = |key: &String| series_upto(&format!("{} (env_step)", key.trim_start_matches("train/")), &format!("/{key}"), end).node();
        let losses: Vec<_> = seen.iter().filter(|k| k.starts_with("train/loss/")).map(plot).collect();
        let stats: Vec<_> = seen
            .iter()
            .filter(|k| k.starts_with("train/") && !k.starts_with("train/loss/") && *k != "train/episode_return")
            .map(plot)
            .collect();
        let mut curves = vec![series_upto("returns: training episodes, final evaluation (env_step)", "/", end)
            .contents(["/train/episode_return", "/eval/return"])
            .node()];
        if losses.is_empty() && stats.is_empty() {
            let note = self.no_updates.as_deref().unwrap_or(
                "No losses or statistics: the algorithm made no update in this job (off-policy methods start after `learning_starts` env-steps).",
            );
            let _ = rec.log_static("info/updates", &rr::TextDocument::from_markdown(note));
            curves.push(text("updates", "/info/updates").node());
        }
        curves.extend([losses, stats].into_iter().filter(|g| !g.is_empty()).map(|g| grid_of(g).named("plots")));
        let n = curves.len();
        let curves = vertical(curves).shares(&[[2.0].as_slice(), &vec![1.5; n - 1]].concat());
        let side = vertical(vec![text("context", "/info/summary").node(), text("final score", "/info/result").node()]).shares(&[2.0, 1.0]);
        let training = horizontal(vec![curves, side]).shares(&[3.0, 1.0]).named("training (timeline env_step)");
        let evaluation = horizontal(vec![
            super::layout::space3d("final evaluation episode (eval_frame)", "/world", Some(&format!("/{FOLLOW}")))
                .eye_at(self.eye())
                .node(),
            vertical(vec![
                super::layout::series("reward per frame (eval_frame)", "/eval/reward").node(),
                text("context", "/info/summary").node(),
            ]),
        ])
        .shares(&[2.0, 1.0])
        .named("final evaluation (timeline eval_frame)");
        let _ = super::layout::send(rec, tabs(vec![training, evaluation]), Some("env_step"));
    }

    /// Where the 3D camera starts: in front of the followed body and a little above,
    /// far enough back to frame the whole model (a 10 m pole and a 5 cm one alike).
    fn eye(&self) -> [f32; 3] {
        [0.0, -2.2 * self.extent, 0.6 * self.extent]
    }

    /// The family view of `methods` (name, per-point normalized scores) at features
    /// `x`, `y`, with the layout showing it (see [`super::family_view`]).
    pub fn family_views(&self, family: &Family, methods: &BTreeMap<String, Vec<(usize, f64)>>, x: usize, y: usize) {
        let Some(rec) = &self.rec else { return };
        let node = super::family_view::log(rec, family, methods, x, y);
        let _ = super::layout::send(rec, node, None);
    }

    /// The stream, for the views built in sibling modules.
    pub(super) fn stream(&self) -> Option<&rr::RecordingStream> {
        self.rec.as_ref()
    }

    /// The layout of a recording of one episode (a replay, a rollout): the context and
    /// the outcome, the episode in 3D with the camera following the body, and its
    /// rewards, on the `eval_frame` timeline.
    pub fn episode_layout(&self) {
        use super::layout::{horizontal, series, space3d, text, vertical};
        let Some(rec) = &self.rec else { return };
        let root = horizontal(vec![
            vertical(vec![
                text("context", "/info/summary").node(),
                text("outcome", "/info/result").node(),
                series("reward per frame", "/eval/reward").node(),
            ])
            // The context gets the room for its whole table (cart-pole's five features).
            .shares(&[2.0, 1.0, 1.5]),
            space3d("episode", "/world", Some(&format!("/{FOLLOW}"))).node(),
        ])
        .shares(&[1.0, 2.0]);
        let _ = super::layout::send(rec, root, Some("eval_frame"));
    }

    /// Every geom of the model, with its type, size and colour (static), and the marker
    /// of the followed body: the first body under the world (the pendulum's pivot, the
    /// cart, the torso). Meshes and height fields are drawn as small boxes at their
    /// frame (the shipped models have none).
    pub fn model(&mut self, model: &Model) {
        let Some(rec) = &self.rec else { return };
        let _ = rec.log_static("world", &rr::ViewCoordinates::RIGHT_HAND_Z_UP());
        let size = model.geom_size();
        let rgba = model.geom_rgba();
        self.geoms.clear();
        self.planes.clear();
        self.followed = model.nbody().min(2).saturating_sub(1);
        // The moving bodies' size, not the whole model's (a cart-pole's 5 m rail would
        // make its 5 cm pole a speck): twice the largest bounding sphere of a geom not
        // on the world body.
        let moving = model.geom_bodyid().iter().zip(model.geom_rbound()).filter(|(b, _)| **b > 0).map(|(_, r)| *r);
        self.extent = (2.0 * moving.fold(0.0, f64::max) as f32).clamp(0.1, 50.0);
        // The viewer frames a tracked entity by its bounding box: an invisible box of the
        // model's extent makes the camera stand back enough for a 10 m pole and come
        // close enough for a 5 cm one.
        let e = self.extent;
        let frame =
            rr::Boxes3D::from_half_sizes([[e, e, e]]).with_colors([rr::Color::from_unmultiplied_rgba(0, 0, 0, 0)]).with_radii([0.0]);
        let _ = rec.log_static(FOLLOW, &frame);
        for g in 0..model.ngeom() {
            let name = model.name(Obj::Geom, g);
            let path = format!("world/geoms/{g}_{}", if name.is_empty() { "geom" } else { &name });
            let (s0, s1, s2) = (size[3 * g] as f32, size[3 * g + 1] as f32, size[3 * g + 2] as f32);
            let c = &rgba[4 * g..4 * g + 4];
            let color =
                rr::Color::from_unmultiplied_rgba((c[0] * 255.0) as u8, (c[1] * 255.0) as u8, (c[2] * 255.0) as u8, (c[3] * 255.0) as u8);
            let _ = match model.geom_type(g) {
                // MuJoCo's capsule and cylinder: radius, half-length along local z, centred.
                GeomType::Capsule => rec.log_static(
                    path.as_str(),
                    &rr::Capsules3D::from_lengths_and_radii([2.0 * s1], [s0]).with_translations([[0.0, 0.0, -s1]]).with_colors([color]),
                ),
                GeomType::Cylinder => {
                    rec.log_static(path.as_str(), &rr::Cylinders3D::from_lengths_and_radii([2.0 * s1], [s0]).with_colors([color]))
                }
                GeomType::Sphere => rec.log_static(path.as_str(), &rr::Ellipsoids3D::from_radii([s0]).with_colors([color])),
                GeomType::Ellipsoid => {
                    rec.log_static(path.as_str(), &rr::Ellipsoids3D::from_half_sizes([[s0, s1, s2]]).with_colors([color]))
                }
                GeomType::Box => rec.log_static(path.as_str(), &rr::Boxes3D::from_half_sizes([[s0, s1, s2]]).with_colors([color])),
                // A floor is drawn as a bounded tile under the body (see `pose`), not at
                // its MJCF size: an 80 m slab would make the camera frame the floor and the
                // body a speck, and a body that runs would leave any fixed tile.
                GeomType::Plane => {
                    let (hx, hy) =
                        (if s0 > 0.0 { s0.min(FLOOR_HALF) } else { FLOOR_HALF }, if s1 > 0.0 { s1.min(FLOOR_HALF) } else { FLOOR_HALF });
                    self.planes.push(g);
                    rec.log_static(path.as_str(), &floor_tile(hx, hy, color))
                }
                GeomType::Mesh | GeomType::Hfield => {
                    rec.log_static(path.as_str(), &rr::Boxes3D::from_half_sizes([[0.05, 0.05, 0.05]]).with_colors([color]))
                }
            };
            self.geoms.push(path);
        }
    }

    /// Every geom's world pose at evaluation frame `k`.
    pub fn frame(&self, k: u64, data: &Data) {
        self.pose("eval_frame", k, data);
    }

    /// Every geom's world pose and the followed body's position, at `t` on `timeline`.
    /// `frame` uses `eval_frame`; a job also logs the start pose once on `env_step` at
    /// the end of training, so the 3D view shows the body, not geoms stacked at the
    /// origin, on the training timeline.
    pub fn pose(&self, timeline: &'static str, t: u64, data: &Data) {
        if self.rec.is_none() {
            return;
        }
        let (pos, mat) = (data.geom_xpos(), data.geom_xmat());
        let body = &data.xpos()[3 * self.followed..3 * self.followed + 3];
        let snap = |v: f64| (v as f32 / FLOOR_STEP).round() * FLOOR_STEP;
        let mut p = self.pending.lock().unwrap_or_else(|e| e.into_inner());
        let mut push = |path: &str, xyz: [f32; 3], q: [f32; 4]| {
            let s = p.poses.entry((path.to_string(), timeline)).or_default();
            s.0.push(t as i64);
            s.1.push(xyz);
            s.2.push(q);
        };
        push(FOLLOW, [body[0] as f32, body[1] as f32, body[2] as f32], [0.0, 0.0, 0.0, 1.0]);
        for (g, path) in self.geoms.iter().enumerate() {
            let mut xyz = [pos[3 * g] as f32, pos[3 * g + 1] as f32, pos[3 * g + 2] as f32];
            if self.planes.contains(&g) {
                // The tile follows the body over the plane, in whole grid steps.
                xyz[0] += snap(body[0]);
                xyz[1] += snap(body[1]);
            }
            push(path, xyz, quaternion(&mat[9 * g..9 * g + 9]));
        }
        self.maybe_send(&mut p);
    }

    /// Flush and, in save mode, move the file into place.
    pub fn finish(self) -> Result<Option<PathBuf>, RecordingError> {
        let Some(rec) = &self.rec else { return Ok(None) };
        self.send(&mut self.pending.lock().unwrap_or_else(|e| e.into_inner()));
        let flushed = rec.flush_blocking();
        let Recording { rec, files, .. } = self;
        drop(rec);
        match files {
            None => Ok(None),
            Some((tmp, path)) => {
                let io = |msg: String| RecordingError::Io { path: path.display().to_string(), msg };
                flushed.map_err(|e| io(e.to_string()))?;
                crate::atomic::commit(&tmp, &path).map_err(|e| io(e.to_string()))?;
                Ok(Some(path))
            }
        }
    }
}

/// A MuJoCo rotation matrix (row-major `xmat`) as a quaternion [x, y, z, w].
pub fn quaternion(xmat: &[f64]) -> [f32; 4] {
    let m = Matrix3::from_row_slice(xmat);
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m));
    [q.i as f32, q.j as f32, q.k as f32, q.w as f32]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Scalars logged over longer than rerun's batcher tick (200 ms) still land in one
    /// chunk per series (each chunk costs ~1 KB of metadata on disk).
    #[test]
    fn a_series_is_one_chunk_however_long_it_is_logged() {
        use rr::external::re_log_encoding::rrd::DecoderApp;
        use rr::external::re_log_types::LogMsg;
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("r.rrd");
        let rec = Recording::open(Mode::Save, &path, "chunks").unwrap();
        for t in 0..60u64 {
            rec.scalar("env_step", t, "train/loss/x", t as f64);
            std::thread::sleep(Duration::from_millis(10));
        }
        rec.finish().unwrap();
        let chunks = DecoderApp::decode_lazy(std::io::BufReader::new(std::fs::File::open(&path).unwrap()))
            .filter_map(|m| match m.unwrap() {
                LogMsg::ArrowMsg(_, a) => Some(rr::log::Chunk::from_arrow_msg(&a).unwrap()),
                _ => None,
            })
            .filter(|c| c.entity_path().to_string().trim_start_matches('/') == "train/loss/x")
            .count();
        assert_eq!(chunks, 1);
    }

    /// What a 1M-step SAC job on half_cheetah logs — 1 000 training episodes, five
    /// statistics every 1 000 updates, steps/s every 1 000 steps, the final evaluation
    /// with its 1 000 frames of every geom — fits in 1.5 MB, with the layout, the
    /// context and the model.
    #[test]
    fn a_million_step_sac_recording_fits_in_1_5_mb() {
        let family = Family::shipped("half_cheetah").unwrap();
        let base = crate::point_model::compile_base(&family).unwrap();
        let pm = crate::point_model::compile_point(&family, &base, &family.points[0]).unwrap();
        let mut env = pm.env(&family, 0).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("recording.rrd");
        let mut rec = Recording::open(Mode::Save, &path, "size").unwrap();
        rec.context(&family, &family.points[0], Some("sac"), Some(0));
        let mut scalars = 0u64;
        for step in (1000..=1_000_000u64).step_by(1000) {
            rec.scalar("env_step", step, "train/episode_return", step as f64 * 1e-3);
            for k in ["loss/critic", "loss/actor", "loss/alpha", "alpha", "entropy"] {
                rec.scalar("env_step", step, &format!("train/{k}"), (step as f64).sqrt());
            }
            rec.scalar("env_step", step, "train/steps_per_second", 110.0);
            scalars += 7;
        }
        let mut eps = vec![0f32; env.act_dim()];
        let ep = crate::run::job::record_episode(&mut env, &mut rec, &pm.model, Some(1_000_000), |_, a| {
            a.copy_from_slice(&eps);
            eps.iter_mut().for_each(|x| *x = -*x + 0.1);
        });
        scalars += ep.steps as u64;
        for k in ["eval/return", "eval/score", "eval/score_raw"] {
            rec.scalar("env_step", 1_000_000, k, ep.ret);
        }
        rec.outcome("final evaluation");
        rec.job_layout(1_000_000, true);
        rec.finish().unwrap();
        let bytes = std::fs::metadata(&path).unwrap().len();
        eprintln!("1M-step SAC half_cheetah recording: {bytes} B ({scalars} scalars, 1 001 frames × {} geoms)", pm.model.ngeom());
        assert!(bytes <= 1_500_000, "{bytes} B");
    }

    #[test]
    fn quaternion_of_a_quarter_turn_about_z() {
        // Rows of R_z(90°): x ↦ y.
        let q = quaternion(&[0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
        let h = std::f32::consts::FRAC_1_SQRT_2;
        assert!((q[2] - h).abs() < 1e-6 && (q[3] - h).abs() < 1e-6 && q[0].abs() < 1e-6 && q[1].abs() < 1e-6, "{q:?}");
    }
}
