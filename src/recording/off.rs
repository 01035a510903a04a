//! [`Recording`] in a famjoco built without the `rerun` cargo feature: there is no
//! recording but "none". Jobs run with `--rerun off`; asking for a file or a viewer is
//! refused with [`RecordingError::NotBuilt`] before anything runs.

use super::{Mode, RecordingError};
use crate::family::{Family, Point};
use crate::mujoco::{Data, Model};
use std::path::{Path, PathBuf};

/// No recording: every method records nothing, as a `--rerun off` recording does in a
/// build with rerun.
pub struct Recording;

impl Recording {
    pub fn disabled() -> Recording {
        Recording
    }

    /// `--rerun off` only; a file or a viewer needs the `rerun` feature.
    pub fn open(mode: Mode, path: &Path, _name: &str) -> Result<Recording, RecordingError> {
        match mode {
            Mode::Off => Ok(Recording),
            Mode::Save => Err(RecordingError::NotBuilt(path.display().to_string())),
            Mode::Spawn => Err(RecordingError::NotBuilt("--rerun spawn".into())),
        }
    }

    pub fn is_on(&self) -> bool {
        false
    }
    pub fn context(&self, _family: &Family, _point: &Point, _method: Option<&str>, _seed: Option<u64>) {}
    pub fn outcome(&self, _markdown: &str) {}
    pub fn no_updates_note(&mut self, _note: &str) {}
    pub fn job_layout(&self, _steps: u64, _done: bool) {}
    pub fn episode_layout(&self) {}
    pub fn scalar(&self, _timeline: &'static str, _t: u64, _key: &str, _v: f64) {}
    pub fn model(&mut self, _model: &Model) {}
    pub fn frame(&self, _k: u64, _data: &Data) {}
    pub fn pose(&self, _timeline: &'static str, _t: u64, _data: &Data) {}
    pub fn family_views(&self, _family: &Family, _methods: &std::collections::BTreeMap<String, Vec<(usize, f64)>>, _x: usize, _y: usize) {}
    pub fn finish(self) -> Result<Option<PathBuf>, RecordingError> {
        Ok(None)
    }
    pub fn unsent_scalars(&self) -> Vec<super::Series> {
        Vec::new()
    }
    pub fn restore_scalars(&self, _series: Vec<super::Series>) {}
    pub fn abandon(self) {}
}

/// No run recording: a run without rerun writes no `run.rrd`.
pub struct RunView;

impl RunView {
    pub fn new(_path: &Path, _family: &Family) -> RunView {
        RunView
    }
    pub fn add(&mut self, _key: &str, _method: &str, _point: usize, _seed: u64, _score: Option<f64>, _recording: Option<&Path>) {}
    pub fn maybe_write(&mut self) -> Result<(), RecordingError> {
        Ok(())
    }
    pub fn write(&mut self) -> Result<Option<PathBuf>, RecordingError> {
        Ok(None)
    }
}
