//! JSON exports.

use crate::family::Family;
use serde_json::{json, Map, Value};

/// A context by feature name.
pub fn context(f: &Family, c: &[f64]) -> Map<String, Value> {
    f.features.iter().zip(c).map(|(x, v)| (x.name.clone(), json!(v))).collect()
}

/// `famjoco show --json`: the family's definition.
pub fn show(f: &Family, methods: &[&str]) -> Value {
    let special: Map<String, Value> = f
        .special
        .iter()
        .map(|(k, s)| {
            (k.to_string(), json!({ "id": s.id, "context": context(f, &f.points[s.id].context), "declared": context(f, &s.declared) }))
        })
        .collect();
    json!({
        "name": f.name, "description": f.description, "source": f.source, "model": f.model,
        "task": f.task, "reward": f.task.reward(), "episode_steps": f.episode_steps, "frame_skip": f.frame_skip,
        // The cart-pole's own integrator (the other tasks are stepped by MuJoCo only).
        "kinematics_integrator": matches!(f.task, crate::family::TaskKind::Cartpole | crate::family::TaskKind::CartpoleContinuous).then(|| f.kinematics_integrator.name()),
        "points": f.points.len(), "features": f.features, "special": special, "score": f.score,
        "importance_sum": f.points.iter().map(|p| p.importance).sum::<f64>(),
        "methods": methods,
    })
}

/// Pretty JSON and a newline.
pub fn write(out: &mut impl std::io::Write, v: &impl serde::Serialize) -> Result<(), crate::Error> {
    // Serializing famjoco's own values cannot fail; writing them can (a closed stdout).
    serde_json::to_writer_pretty(&mut *out, v).map_err(|e| crate::Error::Output(e.into()))?;
    writeln!(out)?;
    Ok(())
}
