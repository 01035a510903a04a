//! Families of point MDPs as data: the TOML schema, its validation, point enumeration
//! and importance weights. Pure data: imports neither MuJoCo nor torch, so the
//! aggregation code can use it on its own.
//!
//! **Point ids.** For `points.kind = "grid"` the points are the Cartesian product of the
//! features' value lists, numbered row-major in declaration order: the *first* feature
//! is the most significant digit and the last feature varies fastest. For
//! `points.kind = "list"` the id is the row's position in `points.contexts`. An id
//! therefore names the same context as long as the file's feature order and value lists
//! are unchanged; a family can grow without renumbering by appending values to its
//! first feature (grid) or appending rows (list). Every result record stores the
//! context next to the id, and readers check it against the family.
//!
//! [`mjcf`] rewrites a model's MJCF per context (pure XML).

pub mod formula;
pub mod mjcf;

pub use formula::Formula;

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Error in a family file or in a reference to one. All of these are user errors
/// (exit status 2).
#[derive(Debug, thiserror::Error)]
pub enum FamilyError {
    #[error("{file}: {msg}")]
    Invalid { file: String, msg: String },
    #[error("{file}: cannot read the family file")]
    Io {
        file: String,
        #[source]
        source: std::io::Error,
    },
    #[error("unknown family `{name}` (shipped families: {known}; use --family-file PATH for your own)")]
    Unknown { name: String, known: String },
    #[error("{file}: no point with id `{id}` (family `{family}` has ids 0..={max})")]
    UnknownPoint { file: String, family: String, id: String, max: usize },
}

impl FamilyError {
    /// Whether the error is in the user's input (exit status 2): always, a family file is the user's.
    pub fn is_usage(&self) -> bool {
        true
    }
}

/// The most points a family may have. Every command enumerates the points (ids,
/// importance, standardized features), so a family is refused above this before
/// anything is allocated: three ranges of 1 000 values would otherwise ask for 10⁹.
pub const MAX_POINTS: usize = 100_000;

/// The largest gravity magnitude a family may declare, in m/s² (about 100 g): beyond it
/// MuJoCo's integrator explodes and resets the simulation, which would score as a
/// state the policy never reached.
pub const MAX_GRAVITY: f64 = 1000.0;

/// The shipped family files, embedded so the binary works from any directory.
pub const SHIPPED_FAMILIES: &[(&str, &str)] = &[
    ("pendulum", include_str!("../../../families/pendulum.toml")),
    ("half_cheetah", include_str!("../../../families/half_cheetah.toml")),
    ("cartpole", include_str!("../../../families/cartpole.toml")),
    ("swimmer5", include_str!("../../../families/swimmer5.toml")),
    ("pendulum5", include_str!("../../../families/pendulum5.toml")),
];

/// The shipped base models (`models/`), by file name.
pub const SHIPPED_MODELS: &[(&str, &str)] = &[
    ("pendulum.xml", include_str!("../../../models/pendulum.xml")),
    ("half_cheetah.xml", include_str!("../../../models/half_cheetah.xml")),
    ("swimmer.xml", include_str!("../../../models/swimmer.xml")),
    ("cartpole.xml", include_str!("../../../models/cartpole.xml")),
];

// ---------------------------------------------------------------------------------
// The TOML schema
// ---------------------------------------------------------------------------------

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct FamilyFile {
    name: String,
    #[serde(default)]
    description: String,
    /// Base MJCF: a path relative to the family file, or a shipped model's file name.
    /// Not needed for `task = "external"` (scores produced elsewhere).
    #[serde(default)]
    model: String,
    task: TaskKind,
    episode_steps: usize,
    frame_skip: usize,
    features: Vec<FeatureSpec>,
    #[serde(default)]
    derived: Vec<DerivedSpec>,
    #[serde(default)]
    points: PointsSpec,
    #[serde(default)]
    importance: ImportanceSpec,
    #[serde(default)]
    special: SpecialSpec,
    score: Score,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct FeatureSpec {
    name: String,
    unit: String,
    #[serde(default)]
    description: String,
    values: Option<Vec<f64>>,
    range: Option<RangeSpec>,
    target: Target,
    #[serde(default)]
    mode: Mode,
    #[serde(default)]
    log_scale: bool,
}

/// A model value computed from the context features by a formula (an actuator limit
/// that must follow the physics for every point to stay solvable).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct DerivedSpec {
    name: String,
    unit: String,
    #[serde(default)]
    description: String,
    formula: String,
    target: Target,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RangeSpec {
    min: f64,
    max: f64,
    num: usize,
    #[serde(default)]
    log: bool,
}

/// What a context feature changes in the base model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Target {
    /// `<option gravity>`'s z component. `signed = false`: the value is a magnitude
    /// along −z; `signed = true`: the value is g_z itself.
    Gravity {
        #[serde(default)]
        signed: bool,
    },
    /// Total mass of one body: its geoms' explicit `mass` attributes are rescaled
    /// together (their ratios kept), so inertia follows the geometry exactly.
    BodyMass { body: String },
    /// Sliding friction (first component of `friction`) of the named geoms, or of
    /// every geom (all defaults and explicit attributes) when `geoms` is omitted.
    Friction { geoms: Option<Vec<String>> },
    /// Radius (first `size` component) of a geom.
    GeomRadius { geom: String },
    /// Length of a `fromto` geom (the start stays, the end moves along the axis);
    /// the geom is `factor` × value long (CartPole's `length` is a half-length: 2).
    GeomLength {
        geom: String,
        #[serde(default = "one")]
        factor: f64,
    },
    /// First gear component of an actuator (a force or torque magnifier).
    ActuatorGear { actuator: String },
    /// A symmetric control range [−v, v] of an actuator (a torque or force limit).
    ActuatorRange { actuator: String },
    /// The value of a `<custom><numeric>` element: a task parameter carried by the
    /// compiled model (the pendulum's angular-velocity limit).
    Numeric { name: String },
}

fn one() -> f64 {
    1.0
}

/// Everything that differs between target kinds, in one place: what a value means
/// (the MJCF edit), which values are physical, and how the target reads in words.
/// (How a compiled model is checked to carry a value is in `famjoco-sim`'s
/// `point_model`, next to the model's fields.)
impl Target {
    /// The MJCF edit that puts value `v` of this target into a model.
    pub fn edit(&self, mode: Mode, v: f64) -> mjcf::Edit {
        use mjcf::{Edit, Op};
        let op = |x: f64| match mode {
            Mode::Absolute => Op::Set(x),
            // A scale multiplies the base value, whatever the sign or factor convention.
            Mode::Scale => Op::Scale(v),
        };
        match self {
            Target::Gravity { signed } => Edit::GravityZ(op(if *signed { v } else { -v })),
            Target::BodyMass { body } => Edit::BodyMass { body: body.clone(), op: op(v) },
            Target::Friction { geoms } => Edit::Friction { geoms: geoms.clone(), op: op(v) },
            Target::GeomRadius { geom } => Edit::GeomRadius { geom: geom.clone(), op: op(v) },
            Target::GeomLength { geom, factor } => Edit::GeomLength { geom: geom.clone(), op: op(v * factor) },
            Target::ActuatorGear { actuator } => Edit::ActuatorGear { actuator: actuator.clone(), op: op(v) },
            Target::ActuatorRange { actuator } => Edit::ActuatorRange { actuator: actuator.clone(), op: op(v) },
            Target::Numeric { name } => Edit::Numeric { name: name.clone(), op: op(v) },
        }
    }

    /// Whether `v` (a scale of the base value when `scale`) is physical, and the rule.
    pub fn physical(&self, scale: bool, v: f64) -> (bool, &'static str) {
        match self {
            Target::BodyMass { .. } => (v > 0.0, "a mass must be > 0"),
            Target::Friction { .. } => (v >= 0.0, "a friction coefficient must be >= 0"),
            Target::GeomRadius { .. } => (v > 0.0, "a radius must be > 0"),
            Target::GeomLength { .. } => (v > 0.0, "a length must be > 0"),
            Target::ActuatorGear { .. } => (v != 0.0, "a gear must be non-zero"),
            Target::ActuatorRange { .. } => (v > 0.0, "a control limit must be > 0"),
            Target::Numeric { .. } => (v.is_finite(), "a numeric value must be finite"),
            Target::Gravity { .. } if scale => (v.abs() <= 100.0, "a gravity scale must be within [-100, 100]"),
            Target::Gravity { signed: true } => (v.abs() <= MAX_GRAVITY, "gravity z must be within [-1000, 1000] m/s²"),
            Target::Gravity { signed: false } => ((0.0..=MAX_GRAVITY).contains(&v), "a gravity magnitude must be within [0, 1000] m/s²"),
        }
    }

    /// What the target changes, in words (`famjoco show`).
    pub fn describe(&self) -> String {
        match self {
            Target::Gravity { signed: false } => "gravity magnitude along -z (<option gravity>)".to_string(),
            Target::Gravity { signed: true } => "gravity z, signed (<option gravity>)".to_string(),
            Target::BodyMass { body } => format!("mass of body `{body}` (its geoms' mass)"),
            Target::Friction { geoms: None } => "sliding friction of every geom".to_string(),
            Target::Friction { geoms: Some(g) } => format!("sliding friction of geoms {}", g.join(", ")),
            Target::GeomRadius { geom } => format!("radius of geom `{geom}`"),
            Target::GeomLength { geom, factor } if *factor == 1.0 => format!("length of geom `{geom}`"),
            Target::GeomLength { geom, factor } => format!("length of geom `{geom}` / {factor}"),
            Target::ActuatorGear { actuator } => format!("gear of actuator `{actuator}`"),
            Target::ActuatorRange { actuator } => format!("control range [-v, v] of actuator `{actuator}`"),
            Target::Numeric { name } => format!("custom numeric `{name}` (a task parameter)"),
        }
    }
}

/// A value is an absolute physical value unless the feature declares `scale`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    #[default]
    Absolute,
    Scale,
}

#[derive(Debug, Default, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
enum PointsSpec {
    #[default]
    Grid,
    List {
        contexts: Vec<Vec<f64>>,
    },
}

#[derive(Debug, Default, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
enum ImportanceSpec {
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
struct SpecialSpec {
    nominal: Option<SpecialSpecPoint>,
    generic: Option<SpecialSpecPoint>,
    simplified: Option<SpecialSpecPoint>,
    /// Where each special point's definition comes from (`famjoco show` prints it).
    #[serde(default)]
    source: BTreeMap<String, String>,
}

#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum SpecialSpecPoint {
    /// `"mean"`: the importance-weighted parametric mean of the family.
    Keyword(String),
    Context(BTreeMap<String, f64>),
}

/// How a point's evaluation becomes its score.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Score {
    /// A task metric (see `TaskKind::metrics`).
    pub metric: String,
    pub direction: Direction,
    pub normalization: Normalization,
    /// A normalized score at least as bad as this is a failure.
    pub failure: f64,
    #[serde(default)]
    pub description: String,
    /// Where the normalization's numbers come from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub anchors: Option<Anchors>,
}

/// The provenance of a family's normalization anchors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Anchors {
    /// `family`: one pair of anchors for every point (measured at `point`).
    pub scope: AnchorScope,
    /// For a normalization that is a definition (a ratio to the episode length): what
    /// it is.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub definition: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub low: Option<Anchor>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub high: Option<Anchor>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AnchorScope {
    Family,
}

/// One measured anchor: a policy's mean raw score at one point, with how it was measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Anchor {
    pub value: f64,
    /// Half-width of the 95 % interval of the mean.
    pub ci95: f64,
    /// `random`, or the training method (`ppo`, `sac`, …).
    pub policy: String,
    pub point: usize,
    /// Evaluation episodes per seed.
    pub episodes: usize,
    pub seeds: Vec<u64>,
    /// Training env-steps per seed (a trained policy only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub steps: Option<u64>,
    /// The command that reproduces the measurement.
    pub command: String,
    /// famjoco version (and commit) that measured it.
    pub famjoco: String,
    /// UTC date of the measurement.
    pub date: String,
}

/// Relative tolerance for comparing normalized scores (failure threshold, ties in
/// rankings): differences below it are floating-point noise of averaging, not results.
pub const SCORE_TOLERANCE: f64 = 1e-9;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    Higher,
    Lower,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Normalization {
    /// s = raw.
    None,
    /// s = (raw − low) / (high − low).
    Linear { low: f64, high: f64 },
    /// s = raw / baseline.
    Ratio { baseline: f64 },
}

impl Direction {
    /// "higher is better" / "lower is better".
    pub fn word(self) -> &'static str {
        match self {
            Direction::Higher => "higher is better",
            Direction::Lower => "lower is better",
        }
    }
}

impl Normalization {
    pub fn apply(&self, raw: f64) -> f64 {
        match *self {
            Normalization::None => raw,
            Normalization::Linear { low, high } => (raw - low) / (high - low),
            Normalization::Ratio { baseline } => raw / baseline,
        }
    }
}

impl Score {
    /// Is a normalized score a failure (at least as bad as the threshold)? A score
    /// within [`SCORE_TOLERANCE`] of the threshold counts as at it: the mean of three
    /// seeds at 0.2 is 0.20000000000000004, and it fails like two seeds at 0.2 do.
    pub fn is_failure(&self, s: f64) -> bool {
        let tol = SCORE_TOLERANCE * (1.0 + self.failure.abs());
        match self.direction {
            Direction::Higher => s <= self.failure + tol,
            Direction::Lower => s >= self.failure - tol,
        }
    }
}

/// The tasks famjoco implements. Listed here (not in `tasks`) so that pure code can
/// validate a family without linking MuJoCo.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TaskKind {
    Pendulum,
    HalfCheetah,
    Swimmer,
    /// The classic, discrete cart-pole (push left / push right).
    Cartpole,
    /// The cart-pole with a continuous force in [−1, 1] × the magnifier.
    CartpoleContinuous,
    /// Scores produced elsewhere (another simulator or library): the family only
    /// describes the points for aggregation; any score metric name is accepted.
    External,
}

impl TaskKind {
    /// Metrics an episode of this task reports (each usable as a family's score).
    pub fn metrics(self) -> &'static [&'static str] {
        match self {
            TaskKind::Pendulum => &["return", "swing_up_steps"],
            TaskKind::HalfCheetah => &["return", "forward_velocity"],
            TaskKind::Swimmer => &["return", "goal_steps", "distance"],
            TaskKind::Cartpole | TaskKind::CartpoleContinuous => &["return", "balanced_fraction"],
            TaskKind::External => &[],
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            TaskKind::Pendulum => "pendulum",
            TaskKind::HalfCheetah => "half_cheetah",
            TaskKind::Swimmer => "swimmer",
            TaskKind::Cartpole => "cartpole",
            TaskKind::CartpoleContinuous => "cartpole_continuous",
            TaskKind::External => "external",
        }
    }
}

// ---------------------------------------------------------------------------------
// The resolved family
// ---------------------------------------------------------------------------------

#[derive(Debug, Clone, Serialize)]
pub struct Feature {
    pub name: String,
    pub unit: String,
    pub description: String,
    /// The declared values (grid) or the distinct values used by the list.
    pub values: Vec<f64>,
    pub target: Target,
    pub mode: Mode,
    pub log_scale: bool,
}

#[derive(Debug, Clone, Serialize)]
pub struct Point {
    pub id: usize,
    /// One value per feature, in feature order.
    pub context: Vec<f64>,
    pub importance: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct SpecialPoint {
    /// The member point that stands for it.
    pub id: usize,
    /// The declared (or computed, for `mean`) context; may not be a member.
    pub declared: Vec<f64>,
    /// Where the definition comes from (the family file's `special.source`, or the
    /// rule for `mean`).
    pub source: String,
}

#[derive(Debug, Clone, Default, Serialize)]
pub struct Special {
    pub nominal: Option<SpecialPoint>,
    pub generic: Option<SpecialPoint>,
    pub simplified: Option<SpecialPoint>,
}

impl Special {
    pub fn iter(&self) -> impl Iterator<Item = (&'static str, &SpecialPoint)> {
        [("nominal", &self.nominal), ("generic", &self.generic), ("simplified", &self.simplified)]
            .into_iter()
            .filter_map(|(k, v)| v.as_ref().map(|v| (k, v)))
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct Family {
    pub name: String,
    pub description: String,
    /// Where the family came from (a path, or `families/NAME.toml` for shipped ones).
    pub source: String,
    /// Base model file name and its MJCF text.
    pub model: String,
    #[serde(skip)]
    pub model_xml: String,
    /// The family file's TOML text, as read (results directories keep a copy).
    #[serde(skip)]
    pub text: String,
    pub task: TaskKind,
    pub episode_steps: usize,
    pub frame_skip: usize,
    pub features: Vec<Feature>,
    /// Model values computed from each point's context (after the features' edits).
    pub derived: Vec<Derived>,
    pub points: Vec<Point>,
    pub special: Special,
    pub score: Score,
}

/// A derived feature: a formula over the context features and the model value it sets.
#[derive(Debug, Clone, Serialize)]
pub struct Derived {
    pub name: String,
    pub unit: String,
    pub description: String,
    #[serde(serialize_with = "as_text")]
    pub formula: Formula,
    pub target: Target,
}

fn as_text<S: serde::Serializer>(f: &Formula, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(&f.to_string())
}

/// The fields that need no features or points: name, sizes, score, point count.
fn check_top_level(raw: &FamilyFile) -> Result<(), String> {
    check_name(&raw.name).map_err(|m| format!("field `name` = {:?}: {m}", raw.name))?;
    if raw.features.is_empty() {
        return Err("field `features` is empty: a family needs at least one context feature".into());
    }
    if raw.episode_steps == 0 {
        return Err("field `episode_steps` = 0: must be at least 1".into());
    }
    if raw.frame_skip == 0 {
        return Err("field `frame_skip` = 0: must be at least 1".into());
    }
    if raw.task != TaskKind::External && !raw.task.metrics().contains(&raw.score.metric.as_str()) {
        return Err(format!(
            "field `score.metric` = \"{}\": task `{}` reports {}",
            raw.score.metric,
            raw.task.name(),
            raw.task.metrics().join(", ")
        ));
    }
    match raw.score.normalization {
        Normalization::Linear { low, high } if !(high - low).is_normal() || !low.is_finite() || !high.is_finite() => {
            return Err(format!("field `score.normalization`: low = {low} and high = {high} must be finite and differ"))
        }
        Normalization::Ratio { baseline } if baseline == 0.0 || !baseline.is_finite() => {
            return Err(format!("field `score.normalization.baseline` = {baseline}: must be finite and non-zero"))
        }
        _ => {}
    }
    if !raw.score.failure.is_finite() {
        return Err(format!("field `score.failure` = {}: must be finite", raw.score.failure));
    }
    match &raw.points {
        PointsSpec::Grid => grid_size(&raw.features).map(|_| ()),
        PointsSpec::List { contexts } if contexts.len() > MAX_POINTS => {
            Err(format!("points.contexts has {} rows, more than {MAX_POINTS} (the most a family may have)", contexts.len()))
        }
        PointsSpec::List { .. } => Ok(()),
    }
}

/// Feature `k` of the file, checked: its name, its values (listed or a range; a list
/// family may leave them to its contexts), each value's physical range, the target.
fn feature(raw: &FamilyFile, k: usize) -> Result<Feature, String> {
    let f = &raw.features[k];
    let at = format!("features[{k}] (`{}`)", f.name);
    if f.name.trim().is_empty() {
        return Err(format!("features[{k}].name is empty"));
    }
    if raw.features[..k].iter().any(|g| g.name == f.name) {
        return Err(format!("{at}: duplicate feature name `{}`", f.name));
    }
    let values = match (&f.values, &f.range, &raw.points) {
        (Some(_), Some(_), _) => return Err(format!("{at}: give `values` or `range`, not both")),
        (Some(v), None, _) => v.clone(),
        (None, Some(r), _) if r.num > MAX_POINTS => return Err(format!("{at}.range.num = {}: more than {MAX_POINTS} values", r.num)),
        (None, Some(r), _) => range_values(r).map_err(|m| format!("{at}.range: {m}"))?,
        (None, None, PointsSpec::Grid) => return Err(format!("{at}: a grid family needs `values` or `range` for every feature")),
        (None, None, PointsSpec::List { .. }) => Vec::new(),
    };
    if let Some(v) = values.iter().find(|v| !v.is_finite()) {
        return Err(format!("{at}.values: {v} is not a finite number"));
    }
    for &v in &values {
        check_physical(&f.target, f.mode, v).map_err(|m| format!("{at}.values: {m}"))?;
    }
    if matches!(raw.points, PointsSpec::Grid) && values.is_empty() {
        return Err(format!("{at}.values is empty"));
    }
    if let Target::GeomLength { factor, .. } = f.target {
        if !(factor > 0.0 && factor.is_finite()) {
            return Err(format!("{at}.target.factor = {factor}: must be positive"));
        }
    }
    Ok(Feature {
        name: f.name.clone(),
        unit: f.unit.clone(),
        description: f.description.clone(),
        values,
        target: f.target.clone(),
        mode: f.mode,
        log_scale: f.log_scale,
    })
}

/// A list family's contexts, checked (width, finite, distinct, physical), and each
/// feature's values: the declared ones must cover the contexts, else they are taken
/// from the contexts.
fn list_contexts(contexts: &[Vec<f64>], raw: &[FeatureSpec], features: &mut [Feature]) -> Result<Vec<Vec<f64>>, String> {
    let mut seen: std::collections::HashMap<Vec<u64>, usize> = std::collections::HashMap::with_capacity(contexts.len());
    for (i, c) in contexts.iter().enumerate() {
        if c.len() != features.len() {
            return Err(format!("points.contexts[{i}] has {} values, the family has {} features", c.len(), features.len()));
        }
        if let Some(v) = c.iter().find(|v| !v.is_finite()) {
            return Err(format!("points.contexts[{i}]: {v} is not a finite number"));
        }
        // -0.0 and 0.0 are one context.
        let key: Vec<u64> = c.iter().map(|v| (v + 0.0).to_bits()).collect();
        if let Some(j) = seen.insert(key, i) {
            return Err(format!("points.contexts[{i}] repeats points.contexts[{j}] {c:?}"));
        }
        for (k, (&v, fs)) in c.iter().zip(raw).enumerate() {
            check_physical(&fs.target, fs.mode, v).map_err(|m| format!("points.contexts[{i}][{k}] (`{}`): {m}", fs.name))?;
        }
    }
    for (k, f) in features.iter_mut().enumerate() {
        let mut vals: Vec<f64> = contexts.iter().map(|c| c[k]).collect();
        vals.sort_by(f64::total_cmp);
        vals.dedup();
        if f.values.is_empty() {
            f.values = vals;
        } else if let Some(v) = vals.iter().find(|v| !f.values.contains(v)) {
            return Err(format!("points.contexts uses {} = {v}, not among its declared values", f.name));
        }
    }
    Ok(contexts.to_vec())
}

impl Family {
    /// A shipped family by name.
    pub fn shipped(name: &str) -> Result<Family, FamilyError> {
        let text = SHIPPED_FAMILIES.iter().find(|(n, _)| *n == name).map(|(_, t)| *t).ok_or_else(|| FamilyError::Unknown {
            name: name.to_string(),
            known: SHIPPED_FAMILIES.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", "),
        })?;
        Family::parse(text, &format!("families/{name}.toml"), None)
    }

    /// A user family file; its `model` resolves next to the file first.
    pub fn from_file(path: &Path) -> Result<Family, FamilyError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| FamilyError::Io { file: file.clone(), source })?;
        Family::parse(&text, &file, path.parent())
    }

    /// Parse and validate family TOML. `dir` is where relative model paths resolve.
    pub fn parse(text: &str, file: &str, dir: Option<&Path>) -> Result<Family, FamilyError> {
        let bad = |msg: String| FamilyError::Invalid { file: file.to_string(), msg };
        let raw: FamilyFile = toml::from_str(text).map_err(|e| {
            // Quote the offending line so the message names the field and the value.
            let at = e.span().map(|r| {
                let n = line_of(text, r.start);
                format!("line {n}: `{}`: ", text.lines().nth(n - 1).unwrap_or("").trim())
            });
            bad(format!("{}{}", at.unwrap_or_default(), e.message().trim().replace('\n', "; ")))
        })?;

        check_top_level(&raw).map_err(&bad)?;
        let model_xml = if raw.task == TaskKind::External { String::new() } else { resolve_model(&raw.model, dir).map_err(&bad)? };
        let mut features = Vec::with_capacity(raw.features.len());
        for k in 0..raw.features.len() {
            features.push(feature(&raw, k).map_err(&bad)?);
        }
        let contexts: Vec<Vec<f64>> = match &raw.points {
            PointsSpec::Grid => grid(&features),
            PointsSpec::List { contexts } => list_contexts(contexts, &raw.features, &mut features).map_err(&bad)?,
        };
        if contexts.is_empty() {
            return Err(bad("the family has no points".into()));
        }
        for f in &features {
            if f.log_scale {
                if let Some(v) = f.values.iter().find(|v| **v <= 0.0) {
                    return Err(bad(format!("feature `{}`: log_scale needs positive values, found {v}", f.name)));
                }
            }
        }

        let importance = importance(&raw.importance, &features, &contexts, &raw.points).map_err(bad)?;
        let points: Vec<Point> =
            contexts.into_iter().zip(importance).enumerate().map(|(id, (context, importance))| Point { id, context, importance }).collect();

        let mut special = Special::default();
        for (key, spec, slot) in [
            ("nominal", &raw.special.nominal, &mut special.nominal),
            ("generic", &raw.special.generic, &mut special.generic),
            ("simplified", &raw.special.simplified, &mut special.simplified),
        ] {
            if let Some(spec) = spec {
                *slot = Some(resolve_special(key, spec, raw.special.source.get(key), &features, &points).map_err(bad)?);
            }
        }
        for key in raw.special.source.keys() {
            let declared = match key.as_str() {
                "nominal" => raw.special.nominal.is_some(),
                "generic" => raw.special.generic.is_some(),
                "simplified" => raw.special.simplified.is_some(),
                _ => return Err(bad(format!("special.source.{key}: not a special point (nominal, generic, simplified)"))),
            };
            if !declared {
                return Err(bad(format!("special.source.{key}: the family declares no {key} point")));
            }
        }
        let derived = derived(&raw, &features, &points).map_err(bad)?;

        Ok(Family {
            name: raw.name,
            description: raw.description,
            source: file.to_string(),
            model: raw.model,
            model_xml,
            text: text.to_string(),
            task: raw.task,
            episode_steps: raw.episode_steps,
            frame_skip: raw.frame_skip,
            features,
            derived,
            points,
            special,
            score: raw.score,
        })
    }

    /// Load by shipped name, or from a file when `file` is given.
    pub fn load(name: Option<&str>, file: Option<&Path>) -> Result<Family, FamilyError> {
        match (name, file) {
            (_, Some(p)) => Family::from_file(p),
            (Some(n), None) => Family::shipped(n),
            (None, None) => Err(FamilyError::Unknown {
                name: String::new(),
                known: SHIPPED_FAMILIES.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", "),
            }),
        }
    }

    /// A point by id text (a number, or `nominal` / `generic` / `simplified`).
    pub fn point(&self, id: &str) -> Result<&Point, FamilyError> {
        let unknown = || FamilyError::UnknownPoint {
            file: self.source.clone(),
            family: self.name.clone(),
            id: id.to_string(),
            max: self.points.len() - 1,
        };
        let n = match id {
            "nominal" => self.special.nominal.as_ref().map(|s| s.id).ok_or_else(unknown)?,
            "generic" => self.special.generic.as_ref().map(|s| s.id).ok_or_else(unknown)?,
            "simplified" => self.special.simplified.as_ref().map(|s| s.id).ok_or_else(unknown)?,
            _ => id.trim().parse::<usize>().map_err(|_| unknown())?,
        };
        self.points.get(n).ok_or_else(unknown)
    }

    /// The derived features' values at a context, in declaration order.
    pub fn derived_values(&self, context: &[f64]) -> Vec<f64> {
        self.derived.iter().map(|d| d.formula.eval(context)).collect()
    }

    /// Everything a context sets in the model: (name, target, mode, value) for each
    /// feature, then each derived feature (always absolute).
    pub fn settings(&self, context: &[f64]) -> Vec<(&str, &Target, Mode, f64)> {
        let own = self.features.iter().zip(context).map(|(f, &v)| (f.name.as_str(), &f.target, f.mode, v));
        let derived = self.derived.iter().zip(self.derived_values(context)).map(|(d, v)| (d.name.as_str(), &d.target, Mode::Absolute, v));
        own.chain(derived).collect()
    }

    /// "mass=1 kg, length=4 m" for a context.
    pub fn describe(&self, context: &[f64]) -> String {
        self.features.iter().zip(context).map(|(f, v)| format!("{}={}", f.name, v)).collect::<Vec<_>>().join(", ")
    }

    /// Standardized (z-scored, log first where declared) feature matrix, one row per
    /// point. Constant features become 0.
    pub fn standardized(&self) -> Vec<Vec<f64>> {
        standardize(&self.features, &self.points.iter().map(|p| p.context.clone()).collect::<Vec<_>>())
    }
}

/// The derived features, checked: a unique name, a formula over the features, and a
/// finite, physical value at every point (the first bad point is named).
fn derived(raw: &FamilyFile, features: &[Feature], points: &[Point]) -> Result<Vec<Derived>, String> {
    let names: Vec<&str> = features.iter().map(|f| f.name.as_str()).collect();
    let mut out: Vec<Derived> = Vec::with_capacity(raw.derived.len());
    for (k, d) in raw.derived.iter().enumerate() {
        let at = format!("derived[{k}] (`{}`)", d.name);
        if d.name.trim().is_empty() {
            return Err(format!("derived[{k}].name is empty"));
        }
        if names.contains(&d.name.as_str()) || out.iter().any(|o| o.name == d.name) {
            return Err(format!("{at}: duplicate name `{}` (features and derived features share one namespace)", d.name));
        }
        let formula = Formula::parse(&d.formula, &names).map_err(|m| format!("{at}.formula = {:?}: {m}", d.formula))?;
        for p in points {
            let v = formula.eval(&p.context);
            if !v.is_finite() {
                return Err(format!("{at}.formula = {:?} is {v} at point {} ({:?})", d.formula, p.id, p.context));
            }
            check_physical(&d.target, Mode::Absolute, v).map_err(|m| format!("{at} at point {} ({:?}): {m}", p.id, p.context))?;
        }
        out.push(Derived {
            name: d.name.clone(),
            unit: d.unit.clone(),
            description: d.description.clone(),
            formula,
            target: d.target.clone(),
        });
    }
    Ok(out)
}

fn line_of(text: &str, byte: usize) -> usize {
    text[..byte.min(text.len())].matches('\n').count() + 1
}

/// A family name is a path component of the default results directory
/// (`results/NAME`) and of file names: a safe identifier, never a path.
fn check_name(name: &str) -> Result<(), String> {
    let ok_char = |c: char| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.');
    if name.is_empty() {
        return Err("is empty".into());
    }
    if name.len() > 64 || !name.chars().all(ok_char) || !name.starts_with(|c: char| c.is_ascii_alphanumeric()) {
        return Err("must be 1-64 characters of letters, digits, `_`, `-` and `.`, starting with a letter or digit (it names the results directory)".into());
    }
    Ok(())
}

/// The base model's MJCF text. A file next to the family file wins; a bare file name
/// with no such file is a shipped model; a path with directories must exist (never a
/// silent fall-back to a shipped model that happens to share its base name).
fn resolve_model(name: &str, dir: Option<&Path>) -> Result<String, String> {
    let field = format!("field `model` = {name:?}");
    if name.trim().is_empty() {
        return Err(format!("{field}: name the base MJCF model (a file next to the family file, or a shipped model)"));
    }
    let shipped = || SHIPPED_MODELS.iter().find(|(n, _)| *n == name).map(|(_, t)| t.to_string());
    let list = || SHIPPED_MODELS.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", ");
    let bare = Path::new(name).components().count() == 1 && !Path::new(name).is_absolute();
    let Some(d) = dir else {
        return shipped().ok_or_else(|| format!("{field}: no shipped model of that name (shipped: {})", list()));
    };
    let p: PathBuf = d.join(name);
    match std::fs::read(&p) {
        Ok(bytes) if bytes.iter().all(|b| b.is_ascii_whitespace()) => Err(format!("{field}: {} is empty", p.display())),
        Ok(bytes) => String::from_utf8(bytes).map_err(|_| format!("{field}: {} is not UTF-8 text (an MJCF file is XML)", p.display())),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => match (bare, shipped()) {
            (true, Some(t)) => Ok(t),
            (true, None) => Err(format!(
                "{field}: no such file next to the family file ({}) and no shipped model of that name (shipped: {})",
                p.display(),
                list()
            )),
            (false, _) => Err(format!("{field}: {} does not exist", p.display())),
        },
        Err(e) => Err(format!("{field}: cannot read {}: {e}", p.display())),
    }
}

/// Values MuJoCo would accept but that make no physical sense (a negative mass, a
/// negative friction, a gravity that blows up the integrator) are refused per target.
fn check_physical(target: &Target, mode: Mode, v: f64) -> Result<(), String> {
    let scale = mode == Mode::Scale;
    let (ok, rule) = target.physical(scale, v);
    if ok {
        Ok(())
    } else {
        Err(format!(
            "{} is not physical: {rule}{}",
            num(v),
            if scale && !matches!(target, Target::Gravity { .. }) { " (as a scale of the base value)" } else { "" }
        ))
    }
}

/// A number as a reader would write it: 1e300, not three hundred digits.
fn num(v: f64) -> String {
    if v != 0.0 && (v.abs() >= 1e6 || v.abs() < 1e-4) {
        format!("{v:e}")
    } else {
        v.to_string()
    }
}

/// The number of grid points, refused above [`MAX_POINTS`] before anything is built.
fn grid_size(features: &[FeatureSpec]) -> Result<usize, String> {
    let mut n: usize = 1;
    for f in features {
        let k = match (&f.values, &f.range) {
            (Some(v), _) => v.len(),
            (None, Some(r)) => r.num,
            (None, None) => 1,
        };
        n = n.checked_mul(k).filter(|&n| n <= MAX_POINTS).ok_or_else(|| too_many(features))?;
    }
    Ok(n)
}

fn too_many(features: &[FeatureSpec]) -> String {
    let sizes: Vec<String> = features
        .iter()
        .map(|f| format!("{} ({})", f.name, f.values.as_ref().map(|v| v.len()).or(f.range.as_ref().map(|r| r.num)).unwrap_or(1)))
        .collect();
    format!(
        "the grid of {} has more than {MAX_POINTS} points (the most a family may have): use fewer values, or a list family",
        sizes.join(" × ")
    )
}

fn range_values(r: &RangeSpec) -> Result<Vec<f64>, String> {
    if r.num == 0 {
        return Err("num = 0".into());
    }
    if !(r.min.is_finite() && r.max.is_finite()) || r.min > r.max {
        return Err(format!("min = {} and max = {} must be finite with min <= max", r.min, r.max));
    }
    if r.log && r.min <= 0.0 {
        return Err(format!("log range needs min > 0, got {}", r.min));
    }
    if r.num == 1 {
        return Ok(vec![r.min]);
    }
    let t = |i: usize| i as f64 / (r.num - 1) as f64;
    Ok((0..r.num)
        .map(|i| if r.log { (r.min.ln() + t(i) * (r.max.ln() - r.min.ln())).exp() } else { r.min + t(i) * (r.max - r.min) })
        .collect())
}

/// Row-major Cartesian product: first feature most significant.
fn grid(features: &[Feature]) -> Vec<Vec<f64>> {
    let mut out = vec![Vec::new()];
    for f in features {
        out = out
            .into_iter()
            .flat_map(|prefix| {
                f.values.iter().map(move |v| {
                    let mut c = prefix.clone();
                    c.push(*v);
                    c
                })
            })
            .collect();
    }
    out
}

fn importance(spec: &ImportanceSpec, features: &[Feature], contexts: &[Vec<f64>], points: &PointsSpec) -> Result<Vec<f64>, String> {
    let n = contexts.len();
    match spec {
        ImportanceSpec::Uniform => Ok(vec![1.0 / n as f64; n]),
        ImportanceSpec::Points { weights } => {
            if weights.len() != n {
                return Err(format!("importance.weights has {} entries, the family has {n} points", weights.len()));
            }
            if let Some((i, w)) = weights.iter().enumerate().find(|(_, w)| !(w.is_finite() && **w >= 0.0)) {
                return Err(format!("importance.weights[{i}] = {w}: must be a finite number >= 0"));
            }
            let sum: f64 = weights.iter().sum();
            if (sum - 1.0).abs() > 1e-6 {
                return Err(format!("importance.weights sum to {sum}, must sum to 1"));
            }
            Ok(weights.clone())
        }
        ImportanceSpec::Marginals { weights } => {
            if !matches!(points, PointsSpec::Grid) {
                return Err("importance.kind = \"marginals\" needs a grid family".into());
            }
            for name in weights.keys() {
                if !features.iter().any(|f| &f.name == name) {
                    return Err(format!("importance.weights.{name}: unknown feature `{name}`"));
                }
            }
            let mut p = vec![1.0; n];
            for (k, f) in features.iter().enumerate() {
                let Some(w) = weights.get(&f.name) else { continue };
                if w.len() != f.values.len() {
                    return Err(format!(
                        "importance.weights.{} has {} entries, the feature has {} values",
                        f.name,
                        w.len(),
                        f.values.len()
                    ));
                }
                if let Some(x) = w.iter().find(|x| !(x.is_finite() && **x >= 0.0)) {
                    return Err(format!("importance.weights.{} contains {x}: must be finite and >= 0", f.name));
                }
                for (pi, c) in p.iter_mut().zip(contexts) {
                    let j = f.values.iter().position(|v| *v == c[k]).expect("grid value");
                    *pi *= w[j];
                }
            }
            let sum: f64 = p.iter().sum();
            if sum <= 0.0 {
                return Err("importance.weights give every point zero importance".into());
            }
            Ok(p.into_iter().map(|x| x / sum).collect())
        }
    }
}

/// z-score each feature over the rows (log first where declared).
pub fn standardize(features: &[Feature], rows: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let st = Standardizer::fit(features, rows);
    rows.iter().map(|r| st.apply(r)).collect()
}

/// z-scoring fitted on the family's members (log first where declared), applicable to
/// any context: SPEC §1 places a declared special point in the *family's* standardized
/// space, so the declared point must not shift the mean and spread it is measured in.
pub struct Standardizer {
    log: Vec<bool>,
    mean: Vec<f64>,
    sd: Vec<f64>,
}

impl Standardizer {
    pub fn fit(features: &[Feature], rows: &[Vec<f64>]) -> Standardizer {
        let d = features.len();
        let log: Vec<bool> = features.iter().map(|f| f.log_scale).collect();
        let tf = |k: usize, v: f64| if log[k] { v.ln() } else { v };
        let n = rows.len() as f64;
        let mut mean = vec![0.0; d];
        let mut sd = vec![0.0; d];
        for k in 0..d {
            mean[k] = rows.iter().map(|r| tf(k, r[k])).sum::<f64>() / n;
            sd[k] = (rows.iter().map(|r| (tf(k, r[k]) - mean[k]).powi(2)).sum::<f64>() / n).sqrt();
        }
        Standardizer { log, mean, sd }
    }

    /// Constant features become 0.
    pub fn apply(&self, r: &[f64]) -> Vec<f64> {
        (0..self.mean.len())
            .map(|k| {
                let v = if self.log[k] { r[k].ln() } else { r[k] };
                if self.sd[k] > 0.0 {
                    (v - self.mean[k]) / self.sd[k]
                } else {
                    0.0
                }
            })
            .collect()
    }
}

fn resolve_special(
    key: &str,
    spec: &SpecialSpecPoint,
    source: Option<&String>,
    features: &[Feature],
    points: &[Point],
) -> Result<SpecialPoint, String> {
    let declared: Vec<f64> = match spec {
        SpecialSpecPoint::Keyword(k) if k == "mean" => {
            (0..features.len()).map(|j| points.iter().map(|p| p.importance * p.context[j]).sum()).collect()
        }
        SpecialSpecPoint::Keyword(k) => return Err(format!("special.{key} = \"{k}\": expected \"mean\" or a table of feature values")),
        SpecialSpecPoint::Context(map) => {
            for name in map.keys() {
                if !features.iter().any(|f| &f.name == name) {
                    return Err(format!("special.{key}.{name}: unknown feature `{name}`"));
                }
            }
            features
                .iter()
                .map(|f| map.get(&f.name).copied().ok_or_else(|| format!("special.{key}: missing feature `{}`", f.name)))
                .collect::<Result<_, _>>()?
        }
    };
    if let Some((f, v)) = features.iter().zip(&declared).find(|(_, v)| !v.is_finite()) {
        return Err(format!("special.{key}.{} = {v}: must be a finite number", f.name));
    }
    // Nearest member in the family's standardized space (fitted on the members only);
    // ties, within a relative tolerance, go to the lowest id.
    for (k, f) in features.iter().enumerate() {
        if f.log_scale && declared[k] <= 0.0 {
            return Err(format!("special.{key}.{}: log-scaled feature needs a positive value", f.name));
        }
    }
    let rows: Vec<Vec<f64>> = points.iter().map(|p| p.context.clone()).collect();
    let st = Standardizer::fit(features, &rows);
    let target = st.apply(&declared);
    let mut best = (f64::INFINITY, 0usize);
    for (i, r) in rows.iter().enumerate() {
        let d2: f64 = st.apply(r).iter().zip(&target).map(|(a, b)| (a - b).powi(2)).sum();
        if d2 < best.0 - 1e-9 * (1.0 + best.0.min(d2)) {
            best = (d2, i);
        }
    }
    let source = match (source, spec) {
        (Some(s), _) => s.clone(),
        (None, SpecialSpecPoint::Keyword(_)) => "the importance-weighted parametric mean of the family's points (SPEC)".to_string(),
        (None, SpecialSpecPoint::Context(_)) => "declared in the family file (no source given)".to_string(),
    };
    Ok(SpecialPoint { id: points[best.1].id, declared, source })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn minimal(extra: &str, features: &str) -> String {
        format!(
            r#"name = "t"
model = "pendulum.xml"
task = "pendulum"
episode_steps = 200
frame_skip = 5
{extra}
{features}
[score]
metric = "swing_up_steps"
direction = "lower"
normalization = {{ kind = "ratio", baseline = 200 }}
failure = 1.0
"#
        )
    }

    const TWO: &str = r#"
[[features]]
name = "mass"
unit = "kg"
values = [1, 2, 3]
target = { kind = "body_mass", body = "pole" }
[[features]]
name = "length"
unit = "m"
values = [0.5, 1]
target = { kind = "geom_length", geom = "pole" }
"#;

    #[test]
    fn shipped_point_counts() {
        for (name, n) in [("pendulum", 180), ("half_cheetah", 120), ("cartpole", 576), ("swimmer5", 5), ("pendulum5", 5)] {
            let f = Family::shipped(name).unwrap();
            assert_eq!(f.points.len(), n, "{name}");
            let s: f64 = f.points.iter().map(|p| p.importance).sum();
            assert!((s - 1.0).abs() < 1e-9);
        }
    }

    #[test]
    fn grid_ids_are_row_major_first_feature_most_significant() {
        let f = Family::parse(&minimal("", TWO), "t.toml", None).unwrap();
        let ctx: Vec<_> = f.points.iter().map(|p| p.context.clone()).collect();
        assert_eq!(ctx, vec![vec![1., 0.5], vec![1., 1.], vec![2., 0.5], vec![2., 1.], vec![3., 0.5], vec![3., 1.]]);
        // Appending a value to the first feature keeps every existing id.
        let grown = Family::parse(&minimal("", &TWO.replace("[1, 2, 3]", "[1, 2, 3, 4]")), "t.toml", None).unwrap();
        for p in &f.points {
            assert_eq!(grown.points[p.id].context, p.context);
        }
    }

    #[test]
    fn marginal_importance_multiplies() {
        let imp = "[importance]\nkind = \"marginals\"\nweights = { mass = [1, 1, 2] }\n";
        let f = Family::parse(&minimal(imp, TWO), "t.toml", None).unwrap();
        let p: Vec<f64> = f.points.iter().map(|p| p.importance).collect();
        assert_eq!(p, vec![0.125, 0.125, 0.125, 0.125, 0.25, 0.25]);
    }

    #[test]
    fn special_points_resolve_to_nearest_member() {
        let sp = "[special]\nnominal = { mass = 2.1, length = 0.9 }\ngeneric = \"mean\"\n";
        let f = Family::parse(&minimal(sp, TWO), "t.toml", None).unwrap();
        assert_eq!(f.special.nominal.as_ref().unwrap().id, 3);
        let g = f.special.generic.as_ref().unwrap();
        assert_eq!(g.declared, vec![2.0, 0.75]);
        // (2, 0.5) and (2, 1) are equally near: the lowest id wins.
        assert_eq!(g.id, 2);
    }

    #[test]
    fn errors_name_file_field_and_value() {
        let e = Family::parse(&minimal("", &TWO.replace("body_mass", "bodymass")), "x.toml", None).unwrap_err();
        let m = e.to_string();
        assert!(m.starts_with("x.toml: ") && m.contains("bodymass"), "{m}");
        let e = Family::parse(&minimal("[special]\nnominal = { mas = 1, length = 1 }\n", TWO), "x.toml", None).unwrap_err();
        assert_eq!(e.to_string(), "x.toml: special.nominal.mas: unknown feature `mas`");
        let bad = minimal("", TWO).replace("\"swing_up_steps\"", "\"speed\"");
        let e = Family::parse(&bad, "x.toml", None).unwrap_err();
        assert!(e.to_string().contains("score.metric` = \"speed\""), "{e}");
        let imp = "[importance]\nkind = \"points\"\nweights = [0.5, 0.5, 0.5, 0, 0, 0]\n";
        let e = Family::parse(&minimal(imp, TWO), "x.toml", None).unwrap_err();
        assert_eq!(e.to_string(), "x.toml: importance.weights sum to 1.5, must sum to 1");
    }

    #[test]
    fn a_special_point_is_placed_in_the_members_own_standardized_space() {
        // A declared nominal far out in length. Standardized over the members plus the
        // declared point (the old rule), length's spread is inflated and mass decides:
        // id 1. Over the members alone (SPEC §1), length decides: id 3.
        let list = "[[features]]\nname = \"mass\"\nunit = \"kg\"\ntarget = { kind = \"body_mass\", body = \"pole\" }\n[[features]]\nname = \"length\"\nunit = \"m\"\ntarget = { kind = \"geom_length\", geom = \"pole\" }\n[points]\nkind = \"list\"\ncontexts = [[1, 1], [2, 1.5], [3, 1], [11, 5]]\n";
        let f = Family::parse(&minimal("[special]\nnominal = { mass = 2.5, length = 40 }\n", list), "t.toml", None).unwrap();
        assert_eq!(f.special.nominal.as_ref().unwrap().id, 3);
        let z = standardize(&f.features, &f.points.iter().map(|p| p.context.clone()).collect::<Vec<_>>());
        let st = Standardizer::fit(&f.features, &f.points.iter().map(|p| p.context.clone()).collect::<Vec<_>>());
        assert_eq!(st.apply(&f.points[2].context), z[2]);
    }
}
