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
pub mod plotting;
mod points;
mod schema;
mod score;
mod shipped;
mod special;
mod standardize;
mod target;
mod task;
mod validate;

pub use formula::Formula;
pub use score::{Anchor, AnchorScope, Anchors, Direction, Normalization, Score, SCORE_TOLERANCE};
pub use shipped::{SHIPPED_FAMILIES, SHIPPED_MODELS};
pub use special::{Special, SpecialPoint};
pub use standardize::{standardize, Standardizer};
pub use target::{Mode, Target};
pub use task::{KinematicsIntegrator, TaskKind};

use points::{grid, importance};
use schema::{FamilyFile, PointsSpec};
use serde::Serialize;
use special::resolve_special;
use std::path::Path;
use validate::{check_top_level, derived, feature, line_of, list_contexts, resolve_model};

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

/// The longest episode and the largest frame skip a family may declare: a million
/// control steps is an hour of simulated time at 20 ms a step, far above any task's,
/// and an episode of 10¹² steps would never end (the evaluation and the oracles would
/// run forever).
pub const MAX_EPISODE_STEPS: usize = 1_000_000;
pub const MAX_FRAME_SKIP: usize = 1_000;

/// The largest gravity magnitude a family may declare, in m/s² (about 100 g): beyond it
/// MuJoCo's integrator explodes and resets the simulation, which would score as a
/// state the policy never reached.
pub const MAX_GRAVITY: f64 = 1000.0;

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
    /// The cart-pole's integrator (only the cart-pole tasks have a choice).
    #[serde(skip_serializing_if = "KinematicsIntegrator::is_default")]
    pub kinematics_integrator: KinematicsIntegrator,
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
        special.random = special::draw_random(&raw.name, &points);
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
            kinematics_integrator: raw.kinematics_integrator,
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

    /// A point by id text (a number, or `nominal` / `generic` / `simplified` / `random`).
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
            "random" => self.special.random.as_ref().map(|s| s.id).ok_or_else(unknown)?,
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
        // id 1. Over the members alone (methodology §1), length decides: id 3.
        let list = "[[features]]\nname = \"mass\"\nunit = \"kg\"\ntarget = { kind = \"body_mass\", body = \"pole\" }\n[[features]]\nname = \"length\"\nunit = \"m\"\ntarget = { kind = \"geom_length\", geom = \"pole\" }\n[points]\nkind = \"list\"\ncontexts = [[1, 1], [2, 1.5], [3, 1], [11, 5]]\n";
        let f = Family::parse(&minimal("[special]\nnominal = { mass = 2.5, length = 40 }\n", list), "t.toml", None).unwrap();
        assert_eq!(f.special.nominal.as_ref().unwrap().id, 3);
        let z = standardize(&f.features, &f.points.iter().map(|p| p.context.clone()).collect::<Vec<_>>());
        let st = Standardizer::fit(&f.features, &f.points.iter().map(|p| p.context.clone()).collect::<Vec<_>>());
        assert_eq!(st.apply(&f.points[2].context), z[2]);
    }
}
