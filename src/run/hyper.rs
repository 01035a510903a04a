//! Hyper-parameters per method: defaults < `--preset` < `--hyper FILE` tables <
//! `--set m.key=value`, resolved through the method registry
//! (`famjoco_agents::Hyper::resolve_layers`). An external method's table and `--set`
//! values are passed to its command as written (its job spec's `hyper`): it checks them.

use super::args::Override;
use crate::agents::Hyper;
use crate::methods::Methods;
use crate::results::Method;
use crate::Error;
use std::collections::BTreeMap;
use std::path::Path;

/// A `--hyper` file, parsed, with its name for messages.
struct HyperFile {
    name: String,
    table: toml::Table,
}

fn read_file(p: &Path, registry: &Methods) -> Result<HyperFile, Error> {
    let text = std::fs::read_to_string(p)
        .map_err(|e| Error::Usage(format!("--hyper {}: cannot read the hyper-parameter file: {e}", p.display())))?;
    let table: toml::Table = toml::from_str(&text).map_err(|e| Error::Usage(format!("{}: {}", p.display(), e.message())))?;
    if let Some(k) = table.keys().find(|k| registry.resolve(k).is_err()) {
        return Err(Error::Usage(format!("{}: unknown method table [{k}] (known: {})", p.display(), registry.known())));
    }
    Ok(HyperFile { name: p.display().to_string(), table })
}

/// `--set` overrides by method, checked against the methods of the run.
fn overrides<'a>(methods: &[Method], sets: &'a [Override], registry: &Methods) -> Result<BTreeMap<Method, Vec<&'a Override>>, Error> {
    let mut per: BTreeMap<Method, Vec<&Override>> = BTreeMap::new();
    for o in sets {
        let m = registry.resolve(&o.method)?;
        if !methods.contains(&m) {
            return Err(Error::Usage(format!("--set {o}: {m} is not among --methods")));
        }
        per.entry(m).or_default().push(o);
    }
    Ok(per)
}

/// The hyper-parameters of every method of the run, as its job specs store them: a
/// built-in's every field under preset `preset.0` for the family's task `preset.1`, an
/// external method's table and overrides as written.
pub fn resolve(
    methods: &[Method],
    registry: &Methods,
    preset: (&str, crate::family::TaskKind),
    file: Option<&Path>,
    sets: &[Override],
) -> Result<BTreeMap<Method, serde_json::Value>, Error> {
    let file = file.map(|f| read_file(f, registry)).transpose()?;
    let per = overrides(methods, sets, registry)?;
    let mut out = BTreeMap::new();
    for m in methods {
        let sub = match &file {
            Some(f) => match f.table.get(m.as_str()) {
                Some(toml::Value::Table(t)) => Some((f.name.as_str(), t)),
                Some(_) => return Err(Error::Usage(format!("{}: [{m}] must be a table", f.name))),
                None => None,
            },
            None => None,
        };
        let sets: Vec<(String, toml::Value, String)> =
            per.get(m).into_iter().flatten().map(|o| (o.key.clone(), o.value.clone(), o.text.clone())).collect();
        if registry.external(m).is_some() {
            out.insert(m.clone(), external(sub.map(|s| s.1), &sets));
            continue;
        }
        let layer = crate::agents::preset::layer(preset.0, m.as_str(), preset.1)?;
        let names = (
            format!("--preset {} ({})", preset.0, layer.as_ref().map_or("", |l| l.source.as_str())),
            sub.map(|(f, _)| format!("{f} [{m}]")),
        );
        let mut tables: Vec<(&str, &toml::Table)> = Vec::new();
        if let Some(l) = &layer {
            tables.push((names.0.as_str(), &l.set));
        }
        if let (Some((_, t)), Some(n)) = (sub, &names.1) {
            tables.push((n.as_str(), t));
        }
        out.insert(m.clone(), Hyper::resolve_layers(m.as_str(), &tables, &sets)?.to_json());
    }
    Ok(out)
}

/// An external method's `--hyper` table overridden by its `--set` values, as JSON.
fn external(table: Option<&toml::Table>, sets: &[(String, toml::Value, String)]) -> serde_json::Value {
    let mut t = table.cloned().unwrap_or_default();
    for (k, v, _) in sets {
        t.insert(k.clone(), v.clone());
    }
    serde_json::to_value(t).expect("TOML values are JSON values")
}
