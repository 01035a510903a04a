//! Hyper-parameter presets (`presets.toml`, compiled in): `famjoco` (every method's own
//! defaults), `sb3` (the libraries' bare defaults) and `zoo` (RL Baselines3 Zoo's tuned
//! settings for the classic task of each family's task). A preset is one more layer under
//! a `--hyper` file and `--set`: defaults < preset < file < `--set`. Every entry carries
//! its source; a method and task no entry covers, or one the reference sets with
//! something famjoco does not implement, is refused with the reason.

use crate::AgentError;
use famjoco_sim::TaskKind;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::sync::OnceLock;

/// The presets' file, as shipped.
pub const TEXT: &str = include_str!("../presets.toml");

/// The preset a run gets when it names none.
pub const DEFAULT: &str = "famjoco";

/// One method's entry: its overrides and where they come from, or why not.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Entry {
    #[serde(default)]
    pub source: String,
    #[serde(default)]
    pub set: toml::Table,
    /// The reference's setting famjoco cannot reproduce.
    pub refused: Option<String>,
}

/// The entries of one task (the Zoo's: its classic environment's).
#[derive(Debug, Clone, Deserialize)]
pub struct TaskEntries {
    /// The reference's environment id (`CartPole-v1`).
    pub env: String,
    #[serde(flatten)]
    pub methods: BTreeMap<String, Entry>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Preset {
    pub about: String,
    /// Another preset this one is applied on top of.
    pub base: Option<String>,
    /// Entries for every task.
    #[serde(default)]
    pub methods: BTreeMap<String, Entry>,
    /// Entries per task.
    #[serde(default)]
    pub tasks: BTreeMap<String, TaskEntries>,
}

/// Every preset, by name.
pub fn all() -> &'static BTreeMap<String, Preset> {
    static ALL: OnceLock<BTreeMap<String, Preset>> = OnceLock::new();
    ALL.get_or_init(|| toml::from_str(TEXT).expect("presets.toml parses (a unit test checks it)"))
}

/// The presets' names, joined.
pub fn names() -> String {
    all().keys().map(String::as_str).collect::<Vec<_>>().join(", ")
}

/// A preset's layer for one method: the source and overrides to apply, `None` where it
/// keeps the defaults (`famjoco`).
#[derive(Debug, Clone, PartialEq)]
pub struct Layer {
    pub source: String,
    pub set: toml::Table,
}

/// Preset `name`'s layer for `method` on `task`, its base's under it.
pub fn layer(name: &str, method: &str, task: TaskKind) -> Result<Option<Layer>, AgentError> {
    let bad = |msg: String| AgentError::Config { source_name: format!("--preset {name}"), msg };
    let p = all().get(name).ok_or_else(|| bad(format!("unknown preset (known: {})", names())))?;
    let mut out = match &p.base {
        Some(b) => layer(b, method, task)?,
        None => None,
    };
    let entry = if p.tasks.is_empty() {
        p.methods.get(method)
    } else {
        let Some(t) = p.tasks.get(task.name()) else {
            let has = p.tasks.keys().map(String::as_str).collect::<Vec<_>>().join(", ");
            return Err(bad(format!("no settings for task {} (it has settings for {has})", task.name())));
        };
        let Some(e) = t.methods.get(method) else {
            let has = t.methods.iter().filter(|(_, e)| e.refused.is_none()).map(|(m, _)| m.as_str()).collect::<Vec<_>>().join(", ");
            return Err(bad(format!("no {method} settings for task {} ({}; it has {has})", task.name(), t.env)));
        };
        Some(e)
    };
    let Some(e) = entry else {
        if p.methods.is_empty() && p.tasks.is_empty() {
            return Ok(out);
        }
        return Err(bad(format!("no {method} settings")));
    };
    if let Some(why) = &e.refused {
        return Err(bad(format!("{method} on task {}: {why}", task.name())));
    }
    let l = out.get_or_insert_with(|| Layer { source: String::new(), set: toml::Table::new() });
    l.set.extend(e.set.iter().map(|(k, v)| (k.clone(), v.clone())));
    l.source = if l.source.is_empty() { e.source.clone() } else { format!("{}; on top of {}", e.source, l.source) };
    Ok(out)
}

/// The presets as the documentation's tables (docs/src/presets.md holds this text; a
/// test keeps it in step with `presets.toml`).
pub fn markdown() -> String {
    let mut out = String::new();
    let value = |v: &toml::Value| v.to_string().replace('"', "");
    let sets = |t: &toml::Table| t.iter().map(|(k, v)| format!("`{k} = {}`", value(v))).collect::<Vec<_>>().join(", ");
    for (name, p) in all() {
        out.push_str(&format!("### `{name}`\n\n{}.", p.about));
        if let Some(b) = &p.base {
            out.push_str(&format!(" Applied on top of `{b}`."));
        }
        out.push_str("\n\n");
        let mut rows: Vec<(String, String, &Entry)> = p.methods.iter().map(|(m, e)| ("every task".to_string(), m.clone(), e)).collect();
        for (task, t) in &p.tasks {
            rows.extend(t.methods.iter().map(|(m, e)| (format!("{task} ({})", t.env), m.clone(), e)));
        }
        if rows.is_empty() {
            out.push_str("Every method keeps its defaults (the tables of [Algorithms](algorithms.md)).\n\n");
            continue;
        }
        out.push_str("| task | method | sets | source |\n|---|---|---|---|\n");
        for (task, m, e) in rows {
            let (set, source) = match &e.refused {
                Some(why) => ("refused".to_string(), why.clone()),
                None => (sets(&e.set), e.source.clone()),
            };
            out.push_str(&format!("| {task} | {m} | {set} | {source} |\n"));
        }
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Hyper, ALGORITHMS};

    const TASKS: [TaskKind; 5] =
        [TaskKind::Cartpole, TaskKind::CartpoleContinuous, TaskKind::Pendulum, TaskKind::HalfCheetah, TaskKind::Swimmer];

    #[test]
    fn every_entry_names_real_fields_with_usable_values_and_says_where_it_comes_from() {
        assert_eq!(names(), "famjoco, sb3, zoo");
        for (name, p) in all() {
            let entries = p.methods.iter().chain(p.tasks.values().flat_map(|t| t.methods.iter()));
            for (method, e) in entries {
                assert!(ALGORITHMS.iter().any(|a| a.name == method), "{name}: unknown method {method}");
                assert!(e.refused.is_some() == e.source.is_empty(), "{name}.{method}: a source, or the reason it is refused");
            }
            for m in ALGORITHMS {
                for task in TASKS {
                    // Whatever a preset lets through resolves (field names and ranges).
                    if let Ok(l) = layer(name, m.name, task) {
                        let tables = l.as_ref().map(|l| vec![("preset", &l.set)]).unwrap_or_default();
                        Hyper::resolve_layers(m.name, &tables, &[]).unwrap_or_else(|e| panic!("{name} {} {}: {e}", m.name, task.name()));
                    }
                }
            }
        }
    }

    #[test]
    fn famjoco_keeps_the_defaults_sb3_and_zoo_say_what_they_change() {
        assert_eq!(layer("famjoco", "ppo", TaskKind::Pendulum).unwrap(), None);
        let sb3 = layer("sb3", "ppo", TaskKind::Pendulum).unwrap().unwrap();
        assert_eq!(sb3.set.get("norm_obs"), Some(&toml::Value::Boolean(false)));
        // The Zoo on top of sb3: its own values win, sb3's stay where it says nothing.
        let zoo = layer("zoo", "ppo", TaskKind::Cartpole).unwrap().unwrap();
        assert_eq!(zoo.set.get("n_envs"), Some(&toml::Value::Integer(8)));
        assert_eq!(zoo.set.get("norm_reward"), Some(&toml::Value::Boolean(false)));
        assert!(
            zoo.source.starts_with("hyperparams/ppo.yml CartPole-v1") && zoo.source.contains("stable_baselines3/ppo/ppo.py"),
            "{}",
            zoo.source
        );
        let dqn = layer("zoo", "dqn", TaskKind::Cartpole).unwrap().unwrap();
        assert_eq!(
            (dqn.set.get("gradient_steps"), dqn.set.get("loss")),
            (Some(&toml::Value::Integer(128)), Some(&toml::Value::String("huber".into())))
        );
    }

    #[test]
    fn combinations_without_a_faithful_entry_are_refused_with_the_reason() {
        let msg = |p: &str, m: &str, t: TaskKind| layer(p, m, t).unwrap_err().to_string();
        assert_eq!(
            msg("zoo", "ppo", TaskKind::Pendulum),
            "--preset zoo: ppo on task pendulum: hyperparams/ppo.yml Pendulum-v1 uses gSDE (use_sde: True, sde_sample_freq: 4), which famjoco's PPO does not implement"
        );
        assert_eq!(msg("zoo", "dqn", TaskKind::Pendulum), "--preset zoo: no dqn settings for task pendulum (Pendulum-v1; it has sac, td3)");
        assert_eq!(
            msg("zoo", "ppo", TaskKind::CartpoleContinuous),
            "--preset zoo: no settings for task cartpole_continuous (it has settings for cartpole, half_cheetah, pendulum, swimmer)"
        );
        assert_eq!(msg("sb4", "ppo", TaskKind::Pendulum), "--preset sb4: unknown preset (known: famjoco, sb3, zoo)");
    }
}
