//! Hyper-parameters per method: defaults < `--hyper FILE` tables < `--set m.key=value`.

use crate::agents::{Hyper, Method};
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
    if let Some(k) = table.keys().find(|k| Method::parse(k).is_err()) {
        return Err(Error::Usage(format!("{}: unknown method table [{k}] (known: sac, td3, ppo, trpo, dqn, ars)", p.display())));
    }
    Ok(HyperFile { name: p.display().to_string(), table })
}

/// `--set` overrides by method, checked against the methods of the run.
fn overrides(methods: &[Method], sets: &[String]) -> Result<BTreeMap<Method, Vec<(String, String)>>, Error> {
    let mut per: BTreeMap<Method, Vec<(String, String)>> = BTreeMap::new();
    for s in sets {
        let expected = || Error::Usage(format!("--set {s}: expected METHOD.KEY=VALUE"));
        let (lhs, value) = s.split_once('=').ok_or_else(expected)?;
        let (m, key) = lhs.split_once('.').ok_or_else(expected)?;
        let m = Method::parse(m)?;
        if !methods.contains(&m) {
            return Err(Error::Usage(format!("--set {s}: {m} is not among --methods")));
        }
        per.entry(m).or_default().push((key.trim().to_string(), value.trim().to_string()));
    }
    Ok(per)
}

/// The hyper-parameters of every method of the run.
pub fn resolve(methods: &[Method], file: Option<&Path>, sets: &[String]) -> Result<BTreeMap<Method, Hyper>, Error> {
    let file = file.map(read_file).transpose()?;
    let per = overrides(methods, sets)?;
    let mut out = BTreeMap::new();
    for &m in methods {
        let sub = match &file {
            Some(f) => match f.table.get(m.name()) {
                Some(toml::Value::Table(t)) => Some((f.name.as_str(), t)),
                Some(_) => return Err(Error::Usage(format!("{}: [{m}] must be a table", f.name))),
                None => None,
            },
            None => None,
        };
        out.insert(m, Hyper::resolve(m, sub, per.get(&m).map(|v| v.as_slice()).unwrap_or(&[]))?);
    }
    Ok(out)
}
