//! What a context feature changes in the base model ([`Target`]), whether its values are
//! absolute or a scale of the base value ([`Mode`]), and everything that differs between
//! target kinds in one place: the MJCF edit, the physical range, the words.

use crate::{mjcf, MAX_GRAVITY};
use serde::{Deserialize, Serialize};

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
