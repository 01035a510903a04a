//! One compiled MuJoCo model per point MDP: rewrite the family's base MJCF for the
//! point's context, compile it, and verify field by field that the compiled model
//! carries the context (and that nothing else moved).

use crate::mujoco::{self, GeomType, Model, Obj};
use famjoco_family::mjcf::{self, Edit};
use famjoco_family::{Family, Mode, Point, Target};
use std::sync::Arc;

#[derive(Debug, thiserror::Error)]
pub enum PointError {
    #[error("{file}: feature `{feature}`: {msg}")]
    Template { file: String, feature: String, msg: String },
    #[error("{file}: base model `{model}`: {msg}")]
    Base { file: String, model: String, msg: String },
    #[error("{file}: point {id} ({context}): {msg}")]
    Rejected { file: String, id: usize, context: String, msg: String },
}

impl PointError {
    /// Whether the error is in the user's input (exit status 2): always, the context and model come from the family.
    pub fn is_usage(&self) -> bool {
        true
    }
}

/// A point MDP's rewritten MJCF and its compiled model.
pub struct PointModel {
    pub id: usize,
    pub xml: String,
    pub model: Arc<Model>,
}

impl PointModel {
    /// An environment of `family`'s task on this point MDP, seeded with `seed`.
    pub fn env(&self, family: &Family, seed: u64) -> Result<crate::tasks::Env, crate::tasks::TaskError> {
        let f = family;
        crate::tasks::Env::with_integrator(f.task, self.model.clone(), f.frame_skip, f.episode_steps, f.kinematics_integrator, seed)
    }
}

/// The edits that put `context` (its features, then its derived features) into the base model.
pub fn edits(family: &Family, context: &[f64]) -> Vec<Edit> {
    family.settings(context).into_iter().map(|(_, target, mode, v)| target.edit(mode, v)).collect()
}

/// Compile the family's unmodified base model.
pub fn compile_base(family: &Family) -> Result<Model, PointError> {
    if family.task == famjoco_family::TaskKind::External {
        return Err(PointError::Base {
            file: family.source.clone(),
            model: "(none)".into(),
            msg: "task = \"external\": this family has no model to simulate, only scores to aggregate".into(),
        });
    }
    mujoco::load_xml(&family.model_xml).map_err(|e| PointError::Base {
        file: family.source.clone(),
        model: family.model.clone(),
        msg: e.to_string(),
    })
}

/// The rewritten MJCF for a context (no compilation).
pub fn mjcf_for(family: &Family, context: &[f64]) -> Result<String, PointError> {
    // Apply edits one by one so an error names the feature responsible.
    let mut xml = family.model_xml.clone();
    for ((name, ..), e) in family.settings(context).into_iter().zip(edits(family, context)) {
        xml = mjcf::rewrite(&xml, std::slice::from_ref(&e)).map_err(|m| PointError::Template {
            file: family.source.clone(),
            feature: name.to_string(),
            msg: m.to_string(),
        })?;
    }
    Ok(xml)
}

/// Rewrite, compile and verify one point. `base` is the compiled base model (for
/// features in `scale` mode and for the untouched-fields check).
pub fn compile_point(family: &Family, base: &Model, point: &Point) -> Result<PointModel, PointError> {
    let xml = mjcf_for(family, &point.context)?;
    let rejected =
        |msg: String| PointError::Rejected { file: family.source.clone(), id: point.id, context: family.describe(&point.context), msg };
    let model = mujoco::load_xml(&xml).map_err(|e| rejected(e.to_string()))?;
    verify(family, base, &model, &point.context).map_err(|m| rejected(format!("compiled model does not carry the context: {m}")))?;
    check_untouched(family, base, &model).map_err(|m| rejected(format!("compiled model changed outside the context: {m}")))?;
    Ok(PointModel { id: point.id, xml, model: Arc::new(model) })
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * (1.0 + a.abs().max(b.abs()))
}

fn need(m: &Model, obj: Obj, name: &str) -> Result<usize, String> {
    m.id(obj, name).ok_or_else(|| format!("no {obj:?} named `{name}`").to_lowercase())
}

/// Check every context feature against the compiled model's own fields.
pub fn verify(family: &Family, base: &Model, m: &Model, context: &[f64]) -> Result<(), String> {
    for (name, target, mode, v) in family.settings(context) {
        let expect = |base_value: f64, absolute: f64| match mode {
            Mode::Absolute => absolute,
            Mode::Scale => base_value * v,
        };
        let mismatch = |field: &str, got: f64, want: f64| Err(format!("feature `{name}` = {v}: {field} is {got}, expected {want}"));
        match target {
            Target::Gravity { signed } => {
                let want = expect(base.gravity()[2], if *signed { v } else { -v });
                if !close(m.gravity()[2], want) {
                    return mismatch("opt.gravity[2]", m.gravity()[2], want);
                }
            }
            Target::BodyMass { body } => {
                let b = need(m, Obj::Body, body)?;
                let want = expect(base.body_mass()[b], v);
                if !close(m.body_mass()[b], want) {
                    return mismatch(&format!("body_mass[{body}]"), m.body_mass()[b], want);
                }
            }
            Target::Friction { geoms } => {
                let ids: Vec<usize> = match geoms {
                    None => (0..m.ngeom()).collect(),
                    Some(names) => names.iter().map(|g| need(m, Obj::Geom, g)).collect::<Result<_, _>>()?,
                };
                for g in ids {
                    let want = expect(base.geom_friction()[3 * g], v);
                    if !close(m.geom_friction()[3 * g], want) {
                        return mismatch(&format!("geom_friction[{}][0]", m.name(Obj::Geom, g)), m.geom_friction()[3 * g], want);
                    }
                }
            }
            Target::GeomRadius { geom } => {
                let g = need(m, Obj::Geom, geom)?;
                let want = expect(base.geom_size()[3 * g], v);
                if !close(m.geom_size()[3 * g], want) {
                    return mismatch(&format!("geom_size[{geom}][0]"), m.geom_size()[3 * g], want);
                }
            }
            Target::GeomLength { geom, factor } => {
                let g = need(m, Obj::Geom, geom)?;
                if !matches!(m.geom_type(g), GeomType::Capsule | GeomType::Cylinder) {
                    return Err(format!("feature `{name}`: geom `{geom}` is not a capsule or cylinder"));
                }
                // size[1] is the half-length of a capsule/cylinder.
                let got = 2.0 * m.geom_size()[3 * g + 1];
                let want = expect(2.0 * base.geom_size()[3 * g + 1], v * factor);
                if !close(got, want) {
                    return mismatch(&format!("2 * geom_size[{geom}][1]"), got, want);
                }
            }
            Target::ActuatorGear { actuator } => {
                let a = need(m, Obj::Actuator, actuator)?;
                let want = expect(base.actuator_gear()[6 * a], v);
                if !close(m.actuator_gear()[6 * a], want) {
                    return mismatch(&format!("actuator_gear[{actuator}][0]"), m.actuator_gear()[6 * a], want);
                }
            }
            Target::ActuatorRange { actuator } => {
                let a = need(m, Obj::Actuator, actuator)?;
                let want = expect(base.actuator_ctrlrange()[2 * a + 1], v);
                let (lo, hi) = (m.actuator_ctrlrange()[2 * a], m.actuator_ctrlrange()[2 * a + 1]);
                if !close(hi, want) || !close(lo, -want) {
                    return mismatch(&format!("actuator_ctrlrange[{actuator}] upper"), hi, want);
                }
            }
            Target::Numeric { name: n } => {
                let id = need(m, Obj::Numeric, n)?;
                let want = expect(base.numeric(id).first().copied().unwrap_or(f64::NAN), v);
                let got = m.numeric(id).first().copied().unwrap_or(f64::NAN);
                if !close(got, want) {
                    return mismatch(&format!("numeric[{n}][0]"), got, want);
                }
            }
        }
    }
    Ok(())
}

/// Check that what no feature targets is unchanged from the base model: gravity,
/// body masses, geom sizes, friction and actuator gears. A body whose geoms a
/// radius/length feature resizes may change mass through its density, so it is
/// exempt from the mass check (its size is checked).
pub fn check_untouched(family: &Family, base: &Model, m: &Model) -> Result<(), String> {
    if (m.nbody(), m.ngeom(), m.nu(), m.nq()) != (base.nbody(), base.ngeom(), base.nu(), base.nq()) {
        return Err("the model's structure (bodies, geoms, actuators, dofs) differs from the base".into());
    }
    let mut gravity = false;
    let mut friction_all = false;
    let mut bodies = vec![false; m.nbody()];
    let mut geom_sized = vec![false; m.ngeom()];
    let mut geom_friction = vec![false; m.ngeom()];
    let mut gears = vec![false; m.nu()];
    let mut ranges = vec![false; m.nu()];
    let mut numerics = vec![false; m.nnumeric()];
    if m.nnumeric() != base.nnumeric() {
        return Err("the model's custom numeric elements differ from the base".into());
    }
    let targets = family.features.iter().map(|f| &f.target).chain(family.derived.iter().map(|d| &d.target));
    for target in targets {
        match target {
            Target::Gravity { .. } => gravity = true,
            Target::BodyMass { body } => bodies[need(m, Obj::Body, body)?] = true,
            Target::Friction { geoms: None } => friction_all = true,
            Target::Friction { geoms: Some(gs) } => {
                for g in gs {
                    geom_friction[need(m, Obj::Geom, g)?] = true;
                }
            }
            Target::GeomRadius { geom } | Target::GeomLength { geom, .. } => {
                let g = need(m, Obj::Geom, geom)?;
                geom_sized[g] = true;
                bodies[m.geom_bodyid()[g] as usize] = true;
            }
            Target::ActuatorGear { actuator } => gears[need(m, Obj::Actuator, actuator)?] = true,
            Target::ActuatorRange { actuator } => ranges[need(m, Obj::Actuator, actuator)?] = true,
            Target::Numeric { name } => numerics[need(m, Obj::Numeric, name)?] = true,
        }
    }
    let same = |what: String, a: f64, b: f64| if close(a, b) { Ok(()) } else { Err(format!("{what} is {a}, base has {b}")) };
    if !gravity {
        for k in 0..3 {
            same(format!("opt.gravity[{k}]"), m.gravity()[k], base.gravity()[k])?;
        }
    }
    for b in (0..m.nbody()).filter(|&b| !bodies[b]) {
        same(format!("body_mass[{}]", m.name(Obj::Body, b)), m.body_mass()[b], base.body_mass()[b])?;
    }
    for g in 0..m.ngeom() {
        let name = m.name(Obj::Geom, g);
        if !geom_sized[g] {
            for k in 0..3 {
                same(format!("geom_size[{name}][{k}]"), m.geom_size()[3 * g + k], base.geom_size()[3 * g + k])?;
            }
        }
        if !friction_all && !geom_friction[g] {
            same(format!("geom_friction[{name}][0]"), m.geom_friction()[3 * g], base.geom_friction()[3 * g])?;
        }
        for k in 1..3 {
            same(format!("geom_friction[{name}][{k}]"), m.geom_friction()[3 * g + k], base.geom_friction()[3 * g + k])?;
        }
    }
    for a in (0..m.nu()).filter(|&a| !gears[a]) {
        same(format!("actuator_gear[{}][0]", m.name(Obj::Actuator, a)), m.actuator_gear()[6 * a], base.actuator_gear()[6 * a])?;
    }
    for a in (0..m.nu()).filter(|&a| !ranges[a]) {
        for k in 0..2 {
            let name = m.name(Obj::Actuator, a);
            same(format!("actuator_ctrlrange[{name}][{k}]"), m.actuator_ctrlrange()[2 * a + k], base.actuator_ctrlrange()[2 * a + k])?;
        }
    }
    for n in (0..m.nnumeric()).filter(|&n| !numerics[n]) {
        if m.numeric(n) != base.numeric(n) {
            return Err(format!("numeric[{}] is {:?}, base has {:?}", m.name(Obj::Numeric, n), m.numeric(n), base.numeric(n)));
        }
    }
    Ok(())
}
