//! The methods a command can name: the built-in algorithms of the registry
//! (`famjoco_agents::ALGORITHMS`), in its order, and a run's external methods from its
//! methods file ([`Methods`]). Every list of methods the command line prints — its
//! help, errors, `famjoco show` — comes from here.

use crate::agents::{registry, AgentError, ALGORITHMS};
use crate::results::external::ExternalMethod;
use crate::results::Method;
use crate::Error;
use std::collections::BTreeMap;
use std::path::Path;

/// The methods one run can name: every built-in, and the external methods of its
/// methods file (`--method-file`), which cannot shadow a built-in.
#[derive(Debug, Clone, Default)]
pub struct Methods {
    external: BTreeMap<Method, ExternalMethod>,
    file: Option<String>,
}

impl Methods {
    /// The built-ins, and the external methods `file` declares.
    pub fn load(file: Option<&Path>) -> Result<Methods, Error> {
        match file {
            None => Ok(Methods::default()),
            Some(p) => Ok(Methods { external: crate::external::methods_file::read(p)?, file: Some(p.display().to_string()) }),
        }
    }

    /// The method `name` names (case and surrounding spaces ignored).
    pub fn resolve(&self, name: &str) -> Result<Method, Error> {
        let n = name.trim().to_ascii_lowercase();
        if let Some((m, _)) = self.external.get_key_value(n.as_str()) {
            return Ok(m.clone());
        }
        resolve(name).map_err(|e| match (e, &self.file) {
            (Error::Agent(AgentError::UnknownMethod { name, .. }), Some(_)) => {
                Error::Agent(AgentError::UnknownMethod { name, known: self.known() })
            }
            (e, _) => e,
        })
    }

    pub fn resolve_all(&self, names: &[String]) -> Result<Vec<Method>, Error> {
        names.iter().map(|n| self.resolve(n)).collect()
    }

    /// The declaration of `m` when it is an external method.
    pub fn external(&self, m: &Method) -> Option<&ExternalMethod> {
        self.external.get(m)
    }

    /// The declarations of the external methods among `methods`, one JSON line each
    /// (empty when there are none): what a nightly suite's settings hash adds.
    pub fn describe_external(&self, methods: &[Method]) -> String {
        let mut s = String::new();
        for m in methods {
            if let Some(e) = self.external(m) {
                let mut e = e.clone();
                e.source.clear(); // where the file is does not change the jobs
                s.push_str(&format!("\nexternal {m} {}", serde_json::to_string(&e).expect("declarations serialize")));
            }
        }
        s
    }

    /// Every name: the built-ins, then the methods file's (`…, ars, mysac (from FILE)`).
    pub fn known(&self) -> String {
        let mut k = known();
        if let Some(f) = &self.file {
            let ext: Vec<&str> = self.external.keys().map(|m| m.as_str()).collect();
            k.push_str(&format!(", {} (from {f})", ext.join(", ")));
        }
        k
    }
}

/// The built-in method `name` names (case and surrounding spaces ignored), if it is
/// registered.
pub fn resolve(name: &str) -> Result<Method, Error> {
    let n = name.trim().to_ascii_lowercase();
    registry::entry(&n)?;
    Method::new(&n).map_err(|_| Error::Agent(AgentError::UnknownMethod { name: name.to_string(), known: known() }))
}

/// A comma-separated list of names, each resolved.
pub fn resolve_all(names: &[String]) -> Result<Vec<Method>, Error> {
    names.iter().map(|n| resolve(n)).collect()
}

/// Every registered name: `sac, td3, ppo, trpo, dqn, ars`.
pub fn known() -> String {
    registry::names(", ")
}

/// The registered names for a `--methods` help line.
pub fn help_list() -> String {
    ALGORITHMS.iter().map(|e| e.name).collect::<Vec<_>>().join(", ")
}

/// The registered methods that can act in `task`'s action space, in registry order
/// (none for an external family).
pub fn for_task(task: crate::family::TaskKind) -> Vec<&'static str> {
    use crate::agents::registry::Actions;
    if task == crate::family::TaskKind::External {
        return Vec::new();
    }
    let discrete = task.has_discrete_actions();
    let fits = |a: Actions| matches!((a, discrete), (Actions::Both, _) | (Actions::Continuous, false) | (Actions::Discrete, true));
    ALGORITHMS.iter().filter(|e| fits(e.actions)).map(|e| e.name).collect()
}

/// The registry's rank of a method (unregistered names after every registered one):
/// the order tables list methods in.
pub fn rank(m: &Method) -> usize {
    ALGORITHMS.iter().position(|e| e.name == m.as_str()).unwrap_or(ALGORITHMS.len())
}

/// The golden numerics test's fixture: each built-in method's short job, pinned to the
/// last bit of its return and its policy digest.
const GOLDEN: &str = include_str!("../tests/fixtures/golden_numerics.json");

/// A built-in method's training version, as an anchor records it: the policy digest the
/// golden numerics test pins for it (`tests/fixtures/golden_numerics.json`). Any change
/// to the method's training, its defaults or the task it is pinned on changes that
/// digest, and the golden test fails until the fixture is regenerated, so the digest
/// built into this binary is this binary's training. `None` for a name the fixture
/// does not pin (the random policy, an external method).
pub fn training_version(method: &str) -> Option<String> {
    let golden: serde_json::Value = serde_json::from_str(GOLDEN).ok()?;
    golden["jobs"][method]["policy_digest"].as_str().map(|d| format!("golden {d}"))
}
