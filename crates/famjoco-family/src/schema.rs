//! The family file's TOML schema, as read (before validation: see `validate`).

use crate::{KinematicsIntegrator, Mode, Score, Target, TaskKind};
use serde::Deserialize;
use std::collections::BTreeMap;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct FamilyFile {
    pub(crate) name: String,
    #[serde(default)]
    pub(crate) description: String,
    /// Base MJCF: a path relative to the family file, or a shipped model's file name.
    /// Not needed for `task = "external"` (scores produced elsewhere).
    #[serde(default)]
    pub(crate) model: String,
    pub(crate) task: TaskKind,
    pub(crate) episode_steps: usize,
    pub(crate) frame_skip: usize,
    /// The cart-pole tasks' integrator (Gym's `kinematics_integrator`).
    #[serde(default)]
    pub(crate) kinematics_integrator: KinematicsIntegrator,
    pub(crate) features: Vec<FeatureSpec>,
    #[serde(default)]
    pub(crate) derived: Vec<DerivedSpec>,
    #[serde(default)]
    pub(crate) points: PointsSpec,
    #[serde(default)]
    pub(crate) importance: ImportanceSpec,
    #[serde(default)]
    pub(crate) special: SpecialSpec,
    pub(crate) score: Score,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct FeatureSpec {
    pub(crate) name: String,
    pub(crate) unit: String,
    #[serde(default)]
    pub(crate) description: String,
    pub(crate) values: Option<Vec<f64>>,
    pub(crate) range: Option<RangeSpec>,
    pub(crate) target: Target,
    #[serde(default)]
    pub(crate) mode: Mode,
    #[serde(default)]
    pub(crate) log_scale: bool,
}

/// A model value computed from the context features by a formula (an actuator limit
/// that must follow the physics for every point to stay solvable).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct DerivedSpec {
    pub(crate) name: String,
    pub(crate) unit: String,
    #[serde(default)]
    pub(crate) description: String,
    pub(crate) formula: String,
    pub(crate) target: Target,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RangeSpec {
    pub(crate) min: f64,
    pub(crate) max: f64,
    pub(crate) num: usize,
    #[serde(default)]
    pub(crate) log: bool,
}

/// What a context feature changes in the base model.
#[derive(Debug, Default, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub(crate) enum PointsSpec {
    #[default]
    Grid,
    List {
        contexts: Vec<Vec<f64>>,
    },
}

#[derive(Debug, Default, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub(crate) enum ImportanceSpec {
    #[default]
    Uniform,
    /// One weight per point id; must sum to 1.
    Points { weights: Vec<f64> },
    /// Per-feature weights over each feature's values; a point's importance is the
    /// product, renormalized over the family (grid families only).
    Marginals { weights: BTreeMap<String, Vec<f64>> },
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct SpecialSpec {
    pub(crate) nominal: Option<SpecialSpecPoint>,
    pub(crate) generic: Option<SpecialSpecPoint>,
    pub(crate) simplified: Option<SpecialSpecPoint>,
    /// Where each special point's definition comes from (`famjoco show` prints it).
    #[serde(default)]
    pub(crate) source: BTreeMap<String, String>,
}

#[derive(Debug, Deserialize)]
#[serde(untagged)]
pub(crate) enum SpecialSpecPoint {
    /// `"mean"`: the importance-weighted parametric mean of the family.
    Keyword(String),
    Context(BTreeMap<String, f64>),
}
