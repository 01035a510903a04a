//! The checks of a family file: its top-level fields, each feature's values and target,
//! a list family's contexts, the derived features, names, the model's resolution, and
//! each value's physical range. Every message names the field and the value.

use crate::schema::{FamilyFile, FeatureSpec, PointsSpec, RangeSpec};
use crate::{
    Derived, Feature, Formula, Mode, Normalization, Point, Target, TaskKind, MAX_EPISODE_STEPS, MAX_FRAME_SKIP, MAX_POINTS, SHIPPED_MODELS,
};
use std::path::{Path, PathBuf};

pub(crate) fn check_top_level(raw: &FamilyFile) -> Result<(), String> {
    check_name(&raw.name).map_err(|m| format!("field `name` = {:?}: {m}", raw.name))?;
    if raw.features.is_empty() {
        return Err("field `features` is empty: a family needs at least one context feature".into());
    }
    for (field, v, max) in [("episode_steps", raw.episode_steps, MAX_EPISODE_STEPS), ("frame_skip", raw.frame_skip, MAX_FRAME_SKIP)] {
        if !(1..=max).contains(&v) {
            return Err(format!("field `{field}` = {v}: must lie in [1, {max}]"));
        }
    }
    if !raw.kinematics_integrator.is_default() && !matches!(raw.task, TaskKind::Cartpole | TaskKind::CartpoleContinuous) {
        return Err(format!(
            "field `kinematics_integrator` = \"{}\": only the cart-pole tasks integrate their own equations (task `{}` is stepped by MuJoCo)",
            raw.kinematics_integrator.name(),
            raw.task.name()
        ));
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
pub(crate) fn feature(raw: &FamilyFile, k: usize) -> Result<Feature, String> {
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
pub(crate) fn list_contexts(contexts: &[Vec<f64>], raw: &[FeatureSpec], features: &mut [Feature]) -> Result<Vec<Vec<f64>>, String> {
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

pub(crate) fn derived(raw: &FamilyFile, features: &[Feature], points: &[Point]) -> Result<Vec<Derived>, String> {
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

pub(crate) fn line_of(text: &str, byte: usize) -> usize {
    text[..byte.min(text.len())].matches('\n').count() + 1
}

/// A family name is a path component of the default results directory
/// (`results/NAME`) and of file names: a safe identifier, never a path.
pub(crate) fn check_name(name: &str) -> Result<(), String> {
    let ok_char = |c: char| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.');
    if name.is_empty() {
        return Err("is empty".into());
    }
    if name.len() > 64 || !name.chars().all(ok_char) || !name.starts_with(|c: char| c.is_ascii_alphanumeric()) {
        return Err("must be 1-64 characters of ASCII letters, ASCII digits, `_`, `-` and `.`, starting with an ASCII letter or digit (it names the results directory)".into());
    }
    Ok(())
}

/// The base model's MJCF text. A file next to the family file wins; a bare file name
/// with no such file is a shipped model; a path with directories must exist (never a
/// silent fall-back to a shipped model that happens to share its base name).
pub(crate) fn resolve_model(name: &str, dir: Option<&Path>) -> Result<String, String> {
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
pub(crate) fn check_physical(target: &Target, mode: Mode, v: f64) -> Result<(), String> {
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
pub(crate) fn num(v: f64) -> String {
    if v != 0.0 && (v.abs() >= 1e6 || v.abs() < 1e-4) {
        format!("{v:e}")
    } else {
        v.to_string()
    }
}

/// The number of grid points, refused above [`MAX_POINTS`] before anything is built.
pub(crate) fn grid_size(features: &[FeatureSpec]) -> Result<usize, String> {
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

pub(crate) fn too_many(features: &[FeatureSpec]) -> String {
    let sizes: Vec<String> = features
        .iter()
        .map(|f| format!("{} ({})", f.name, f.values.as_ref().map(|v| v.len()).or(f.range.as_ref().map(|r| r.num)).unwrap_or(1)))
        .collect();
    format!(
        "the grid of {} has more than {MAX_POINTS} points (the most a family may have): use fewer values, or a list family",
        sizes.join(" × ")
    )
}

pub(crate) fn range_values(r: &RangeSpec) -> Result<Vec<f64>, String> {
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
