//! Rerun recordings, behind one small module: nothing else in famjoco names a rerun
//! type. A [`Recording`] is either a file being written (`.rrd`, renamed into place
//! when finished, so a killed job never leaves a half file under the final name), a
//! live viewer, or nothing.
//!
//! What a job's recording holds (timeline `env_step` for training, `eval_frame` for
//! the evaluation rollout):
//! - `info/summary` (static, Markdown) and `info/context` (static, JSON: family, point
//!   id, method, seed, context by feature name);
//! - scalars `train/episode_return`, `train/<loss or statistic>` (as each algorithm
//!   reports them), `train/steps_per_second`, `eval/return`, `eval/score`,
//!   `eval/score_raw`, and per frame `eval/reward`;
//! - `world/geoms/<id>_<name>`: every geom of the compiled model with its type and
//!   size (static), and its world pose from `mjData` at every evaluation frame.
//!
//! A family view holds, per method (and per value or tertile of the other feature that
//! varies most among the shown points),
//! `family/<method>/panel<k>`: one 2-D point per point MDP at two chosen features, with
//! axes, coloured by its normalized score on one absolute scale with a colour bar.
//!
//! A run's recording (`OUT/run.rrd`, [`RunView`]) overlays every job's curves under
//! `<method>/p<point>/s<seed>/`, the final scores per point, and the family view.
//!
//! Every recording carries the layout it opens on (a blueprint, see `layout`), and
//! sends its samples as columns: one chunk per entity and timeline.
//!
//! Built without the `rerun` cargo feature, the only recording is none ([`off`]): jobs
//! run with `--rerun off`, and asking for a recording is an error saying why.

/// The rerun version recordings are written with (open them with the same viewer).
pub const RERUN_VERSION: &str = "0.36.3";

#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    #[error("rerun recording {path}: {msg}")]
    Io { path: String, msg: String },
    #[error("--rerun spawn: cannot start or reach a rerun viewer ({0}); install the viewer matching rerun {version} (`pip install rerun-sdk=={version}`) or use --rerun save", version = RERUN_VERSION)]
    Spawn(String),
    /// This famjoco was built without the `rerun` feature.
    #[error(
        "{0}: this famjoco was built without rerun recordings (cargo feature `rerun`, on by default); rebuild with it, or use --rerun off"
    )]
    NotBuilt(String),
}

impl RecordingError {
    /// Whether the error is in the user's input (exit status 2): asking for a recording
    /// this build cannot make.
    pub fn is_usage(&self) -> bool {
        matches!(self, RecordingError::NotBuilt(_))
    }
}

/// Where a recording goes (the results crate's type: a job spec names it).
pub use crate::results::RecordingMode as Mode;

/// Scalar samples of one entity on one timeline: (entity, timeline, times, values).
pub type Series = (String, String, Vec<i64>, Vec<f64>);

/// The timelines scalars are logged on.
pub const TIMELINES: [&str; 2] = ["env_step", "eval_frame"];

/// How normalized score `s` reads on the family's scale, for a recording's text: which
/// way is better, and whether it is a failure (on a lower-is-better family a 1.0 is the
/// worst there is, and nothing but these words says so).
pub fn verdict(f: &crate::family::Family, s: f64) -> String {
    use crate::family::Direction;
    let sc = &f.score;
    let (scale, beyond) = match sc.direction {
        Direction::Higher => ("higher is better", "≤"),
        Direction::Lower => ("lower is better", "≥"),
    };
    if !s.is_finite() {
        format!("no score ({scale})")
    } else if sc.is_failure(s) {
        format!("**a failure** ({scale}; the family counts {beyond} {} as failing)", sc.failure)
    } else {
        format!("not a failure ({scale}; the family counts {beyond} {} as failing)", sc.failure)
    }
}

/// Whether a `rerun` viewer executable is on PATH (what `--rerun spawn` starts).
pub fn viewer_on_path() -> bool {
    crate::on_path("rerun")
}

#[cfg(feature = "rerun")]
mod family_view;
#[cfg(feature = "rerun")]
mod layout;
#[cfg(feature = "rerun")]
mod rr;
#[cfg(feature = "rerun")]
mod run_view;
#[cfg(feature = "rerun")]
mod stream;
#[cfg(feature = "rerun")]
pub use run_view::RunView;
#[cfg(feature = "rerun")]
pub use stream::{quaternion, Recording};

#[cfg(not(feature = "rerun"))]
mod off;
#[cfg(not(feature = "rerun"))]
pub use off::{Recording, RunView};
