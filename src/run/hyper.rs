//! Hyper-parameters per method: defaults < `--hyper FILE` tables < `--set m.key=value`,
//! resolved through the method registry (`famjoco_agents::Hyper::resolve`).

use super::args::Override;
use crate::agents::Hyper;
use crate::results::Method;
use crate::Error;
use std::collections::BTreeMap;
use std::path::Path;

/// A `--hyper` file, parsed, with its name for messages.
struct HyperFile {
    name: String,
    table: toml::Table,
}

fn read_file(p: &Path) -> Result<HyperFile, Error> {
    let text = std::fs::read_to_string(p)
        .map_err(|e| Error::Usage(format!("--hyper {}: cannot read the hyper-parameter file: {e}", p.display())))?;
    let table: toml::Table = toml::from_str(&text).map_err(|e| Error::Usage(format!("{}: {}", p.display(), e.message())))?;
    if let Some(k) = table.keys().find(|k| crate::methods::resolve(k).is_err()) {
        return Err(Error::Usage(format!("{}: unknown method table [{k}] (known: {})", p.display(), crate::methods::known())));
    }
    Ok(HyperFile { name: p.display().to_string(), table })
}

/// `--set` overrides by method, checked against the methods of the run.
fn overrides<'a>(methods: &[Method], sets: &'a [Override]) -> Result<BTreeMap<Method, Vec<&'a Override>>, Error> {
    let mut per: BTreeMap<Method, Vec<&Override>> = BTreeMap::new();
    for o in sets {
        let m = crate::methods::resolve(&o.method)?;
        if !methods.contains(&m) {
            return Err(Error::Usage(format!("--set {o}: {m} is not among --methods")));
        }
        per.entry(m).or_default().push(o);
    }
    Ok(per)
}

/// The hyper-parameters of every method of the run.
pub fn resolve(methods: &[Method], file: Option<&Path>, sets: &[Override]) -> Result<BTreeMap<Method, Hyper>, Error> {
    let file = file.map(read_file).transpose()?;
    let per = overrides(methods, sets)?;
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
        out.insert(m.clone(), Hyper::resolve(m.as_str(), sub, &sets)?);
    }
    Ok(out)
}
