//! The rerun implementation of [`Recording`] (cargo feature `rerun`).

use super::{Mode, RecordingError};
use crate::family::{Family, Point};
use crate::mujoco::{Data, GeomType, Model, Obj};
use nalgebra::{Matrix3, Rotation3, UnitQuaternion};
use std::path::{Path, PathBuf};

/// How long a file recording gathers rows before writing them as chunks.
const FILE_FLUSH_TICK: std::time::Duration = std::time::Duration::from_secs(30);

pub struct Recording {
    rec: Option<rerun::RecordingStream>,
    /// (temporary path being written, final path) in save mode.
    files: Option<(PathBuf, PathBuf)>,
    /// The geoms' entity paths, once the model was logged.
    geoms: Vec<String>,
    /// The plane geoms (floors), drawn as a tile that follows the body.
    planes: Vec<usize>,
}

/// Half-width of the floor tile, m.
const FLOOR_HALF: f32 = 2.0;
/// Grid spacing of the floor tile, m; the tile moves in whole steps of it, so its lines
/// stand still in the world while it follows the body.
const FLOOR_STEP: f32 = 0.5;

/// A floor tile: grid lines every [`FLOOR_STEP`] over ±`hx` × ±`hy`.
fn floor_tile(hx: f32, hy: f32, color: rerun::Color) -> rerun::LineStrips3D {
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
    rerun::LineStrips3D::new(strips).with_colors([color]).with_radii([0.005])
}

impl Recording {
    pub fn disabled() -> Recording {
        Recording { rec: None, files: None, geoms: Vec::new(), planes: Vec::new() }
    }

    /// A recording named `name`; in save mode written to `path`.
    pub fn open(mode: Mode, path: &Path, name: &str) -> Result<Recording, RecordingError> {
        let builder = rerun::RecordingStreamBuilder::new("famjoco").recording_name(name);
        match mode {
            Mode::Off => Ok(Recording::disabled()),
            Mode::Spawn => {
                let rec = builder.spawn().map_err(|e| RecordingError::Spawn(e.to_string()))?;
                Ok(Recording { rec: Some(rec), files: None, geoms: Vec::new(), planes: Vec::new() })
            }
            Mode::Save => {
                // A file is read after the job: batch rows into large chunks (a chunk per
                // 200 ms, the default, costs ~1 KB of metadata per scalar at training rates).
                let builder = builder.batcher_config(rerun::log::ChunkBatcherConfig { flush_tick: FILE_FLUSH_TICK, ..Default::default() });
                let io = |msg: String| RecordingError::Io { path: path.display().to_string(), msg };
                let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
                std::fs::create_dir_all(dir).map_err(|e| io(e.to_string()))?;
                let tmp = crate::atomic::temp_path(path);
                let rec = builder.save(&tmp).map_err(|e| io(e.to_string()))?;
                Ok(Recording { rec: Some(rec), files: Some((tmp, path.to_path_buf())), geoms: Vec::new(), planes: Vec::new() })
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
        let _ = rec.log_static("info/summary", &rerun::TextDocument::from_markdown(md));
        let _ = rec.log_static("info/context", &rerun::TextDocument::new(json.to_string()));
    }

    /// One scalar sample of `key` at `t` on `timeline`.
    pub fn scalar(&self, timeline: &'static str, t: u64, key: &str, v: f64) {
        let Some(rec) = &self.rec else { return };
        // Times are sticky per stream: clear them, so a sample carries only its own
        // timeline (an evaluation reward no `env_step`, a loss no `eval_frame`).
        rec.reset_time();
        rec.set_time_sequence(timeline, t as i64);
        let _ = rec.log(key, &rerun::Scalars::single(v));
    }

    /// The outcome (the final score), as `info/result` (static Markdown).
    pub fn outcome(&self, markdown: &str) {
        let Some(rec) = &self.rec else { return };
        let _ = rec.log_static("info/result", &rerun::TextDocument::from_markdown(markdown));
    }

    /// The layout a job's recording opens on, sent as its blueprint (active and the
    /// default, so a layout changed on one job does not carry over to the next): the
    /// return curves (training episodes and the final evaluation), the losses, the
    /// algorithm's other statistics (training speed stays in the streams: its scale would
    /// flatten them); the context and the final score, the evaluation episode in 3D and
    /// its rewards (on the `eval_frame` timeline). The time panel follows the end of `env_step`
    /// (the viewer opens on the finished training, not replaying it from step 0).
    pub fn job_layout(&self) {
        use rerun::blueprint::components::PlayState;
        use rerun::blueprint::{
            Blueprint, BlueprintActivation, Horizontal, Spatial3DView, TextDocumentView, TimePanel, TimeSeriesView, Vertical,
        };
        let Some(rec) = &self.rec else { return };
        let curves = Vertical::new([
            TimeSeriesView::new("returns: training episodes, final evaluation")
                .with_contents(["/train/episode_return", "/eval/return"])
                .into(),
            TimeSeriesView::new("losses").with_origin("/train/loss").into(),
            TimeSeriesView::new("statistics")
                .with_contents(["/train/**", "- /train/loss/**", "- /train/episode_return", "- /train/steps_per_second"])
                .into(),
        ]);
        let point = Vertical::new([
            Horizontal::new([
                TextDocumentView::new("context").with_origin("/info/summary").into(),
                TextDocumentView::new("final score").with_origin("/info/result").into(),
            ])
            .into(),
            Spatial3DView::new("final evaluation episode").with_origin("/world").into(),
            TimeSeriesView::new("evaluation reward per frame").with_origin("/eval/reward").into(),
        ]);
        let time = TimePanel::new().with_timeline("env_step").with_play_state(PlayState::Following);
        let bp = Blueprint::new(Horizontal::new([curves.into(), point.into()])).with_time_panel(time);
        let _ = bp.send(rec, BlueprintActivation { make_active: true, make_default: true });
    }

    /// Every geom of the model, with its type, size and colour (static). Meshes and
    /// height fields are drawn as small boxes at their frame (the shipped models have none).
    pub fn model(&mut self, model: &Model) {
        let Some(rec) = &self.rec else { return };
        let _ = rec.log_static("world", &rerun::ViewCoordinates::RIGHT_HAND_Z_UP());
        let size = model.geom_size();
        let rgba = model.geom_rgba();
        self.geoms.clear();
        self.planes.clear();
        for g in 0..model.ngeom() {
            let name = model.name(Obj::Geom, g);
            let path = format!("world/geoms/{g}_{}", if name.is_empty() { "geom" } else { &name });
            let (s0, s1, s2) = (size[3 * g] as f32, size[3 * g + 1] as f32, size[3 * g + 2] as f32);
            let c = &rgba[4 * g..4 * g + 4];
            let color = rerun::Color::from_unmultiplied_rgba(
                (c[0] * 255.0) as u8,
                (c[1] * 255.0) as u8,
                (c[2] * 255.0) as u8,
                (c[3] * 255.0) as u8,
            );
            let _ = match model.geom_type(g) {
                // MuJoCo's capsule and cylinder: radius, half-length along local z, centred.
                GeomType::Capsule => rec.log_static(
                    path.as_str(),
                    &rerun::Capsules3D::from_lengths_and_radii([2.0 * s1], [s0]).with_translations([[0.0, 0.0, -s1]]).with_colors([color]),
                ),
                GeomType::Cylinder => {
                    rec.log_static(path.as_str(), &rerun::Cylinders3D::from_lengths_and_radii([2.0 * s1], [s0]).with_colors([color]))
                }
                GeomType::Sphere => rec.log_static(path.as_str(), &rerun::Ellipsoids3D::from_radii([s0]).with_colors([color])),
                GeomType::Ellipsoid => {
                    rec.log_static(path.as_str(), &rerun::Ellipsoids3D::from_half_sizes([[s0, s1, s2]]).with_colors([color]))
                }
                GeomType::Box => rec.log_static(path.as_str(), &rerun::Boxes3D::from_half_sizes([[s0, s1, s2]]).with_colors([color])),
                // A floor is drawn as a bounded tile under the body (see `frame`), not at
                // its MJCF size: an 80 m slab would make the camera frame the floor and the
                // body a speck, and a body that runs would leave any fixed tile.
                GeomType::Plane => {
                    let (hx, hy) =
                        (if s0 > 0.0 { s0.min(FLOOR_HALF) } else { FLOOR_HALF }, if s1 > 0.0 { s1.min(FLOOR_HALF) } else { FLOOR_HALF });
                    self.planes.push(g);
                    rec.log_static(path.as_str(), &floor_tile(hx, hy, color))
                }
                GeomType::Mesh | GeomType::Hfield => {
                    rec.log_static(path.as_str(), &rerun::Boxes3D::from_half_sizes([[0.05, 0.05, 0.05]]).with_colors([color]))
                }
            };
            self.geoms.push(path);
        }
    }

    /// Every geom's world pose at evaluation frame `k`.
    pub fn frame(&self, k: u64, data: &Data) {
        self.pose("eval_frame", k, data);
    }

    /// Every geom's world pose, at `t` on `timeline`. `frame` uses `eval_frame`; a job
    /// also logs the start pose once on `env_step` at the end of training, so the 3D
    /// view shows the body, not geoms stacked at the origin, on the training timeline.
    pub fn pose(&self, timeline: &'static str, t: u64, data: &Data) {
        let Some(rec) = &self.rec else { return };
        rec.reset_time();
        rec.set_time_sequence(timeline, t as i64);
        let (pos, mat) = (data.geom_xpos(), data.geom_xmat());
        // Where the body is: the mean position of the geoms that are not floors.
        let body: Vec<usize> = (0..self.geoms.len()).filter(|g| !self.planes.contains(g)).collect();
        let centre = |k: usize| body.iter().map(|&g| pos[3 * g + k]).sum::<f64>() / body.len().max(1) as f64;
        let snap = |v: f64| (v as f32 / FLOOR_STEP).round() * FLOOR_STEP;
        for (g, path) in self.geoms.iter().enumerate() {
            let mut p = [pos[3 * g] as f32, pos[3 * g + 1] as f32, pos[3 * g + 2] as f32];
            if self.planes.contains(&g) {
                // The tile follows the body over the plane, in whole grid steps.
                p[0] += snap(centre(0));
                p[1] += snap(centre(1));
            }
            let q = quaternion(&mat[9 * g..9 * g + 9]);
            let _ = rec.log(path.as_str(), &rerun::Transform3D::from_translation_rotation(p, rerun::Quaternion::from_xyzw(q)));
        }
    }

    /// The family view of one method: one 2-D point per point MDP at features
    /// (`x`, `y`), coloured from red (worst) to green (best) by its normalized score.
    pub fn family_view(&self, family: &Family, method: &str, x: usize, y: usize, scores: &[(usize, f64)]) {
        let Some(rec) = &self.rec else { return };
        let higher = family.score.direction == crate::family::Direction::Higher;
        let finite: Vec<f64> = scores.iter().map(|s| s.1).filter(|v| v.is_finite()).collect();
        let (lo, hi) = finite.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
        let mut positions = Vec::new();
        let mut colors = Vec::new();
        let mut labels = Vec::new();
        for &(id, s) in scores {
            let c = &family.points[id].context;
            positions.push([c[x] as f32, c[y] as f32]);
            let t = if hi > lo { (s - lo) / (hi - lo) } else { 1.0 };
            let good = if higher { t } else { 1.0 - t };
            colors.push(if s.is_finite() {
                rerun::Color::from_rgb((255.0 * (1.0 - good)) as u8, (200.0 * good) as u8, 60)
            } else {
                rerun::Color::from_rgb(128, 128, 128)
            });
            labels.push(format!("{id}: {s:.3}"));
        }
        let _ = rec.log_static(
            format!("family/{method}").as_str(),
            &rerun::Points2D::new(positions).with_colors(colors).with_labels(labels).with_radii([0.05]),
        );
        let _ = rec.log_static(
            format!("family/{method}/axes").as_str(),
            &rerun::TextDocument::new(format!(
                "x = {} ({}), y = {} ({}); colour: {} from red (worst) to green (best)",
                family.features[x].name, family.features[x].unit, family.features[y].name, family.features[y].unit, family.score.metric
            )),
        );
    }

    /// Flush and, in save mode, move the file into place.
    pub fn finish(self) -> Result<Option<PathBuf>, RecordingError> {
        let Some(rec) = self.rec else { return Ok(None) };
        let flushed = rec.flush_blocking();
        drop(rec);
        match self.files {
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

    #[test]
    fn quaternion_of_a_quarter_turn_about_z() {
        // Rows of R_z(90°): x ↦ y.
        let q = quaternion(&[0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
        let h = std::f32::consts::FRAC_1_SQRT_2;
        assert!((q[2] - h).abs() < 1e-6 && (q[3] - h).abs() < 1e-6 && q[0].abs() < 1e-6 && q[1].abs() < 1e-6, "{q:?}");
    }
}
