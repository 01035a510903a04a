//! Where and with what a job (or a nightly benchmark) ran: the build, the libraries'
//! versions, the CPU and its vector extensions, and how the numeric libraries chose
//! their code paths. Two results are comparable number for number only when the
//! [`Provenance::numbers_key`]s agree (see [`Numerics`]).

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// How a job's numeric libraries choose their code paths.
///
/// `reproducible` (the default) pins every path that varies with the CPU to one that
/// every x86-64-v3 CPU (AVX2 and FMA) has — libtorch's MKL to its conditional numerical
/// reproducibility branch, ATen's vectorized kernels and oneDNN to AVX2 — so that the
/// same build, seed and settings give bit-identical results on any such machine.
/// `native` lets each library pick the fastest path for the CPU (results then depend on
/// the machine).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Numerics {
    #[default]
    Reproducible,
    Native,
}

impl Numerics {
    pub const ALL: [Numerics; 2] = [Numerics::Reproducible, Numerics::Native];
    pub fn name(self) -> &'static str {
        match self {
            Numerics::Reproducible => "reproducible",
            Numerics::Native => "native",
        }
    }
    pub fn from_name(s: &str) -> Option<Numerics> {
        Numerics::ALL.into_iter().find(|n| n.name() == s)
    }
}

/// The numeric modes a job ran with.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct NumericsRecord {
    pub mode: Numerics,
    /// The variables that choose code paths, as the job process saw them (pinned by
    /// famjoco in `reproducible` mode; whatever the environment had in `native`).
    pub env: BTreeMap<String, String>,
    /// Whether the CPU has what the pinned paths need (AVX2 and FMA); when not, the
    /// libraries fall back to what it has and the results are this machine's own.
    pub honoured: bool,
}

/// Where and with what something ran.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    pub famjoco: String,
    /// The git commit famjoco was built from (`-dirty` with local changes), if any.
    pub commit: Option<String>,
    pub mujoco: String,
    /// Which MuJoCo build (Debian's `libmujoco-dev`, the PyPI wheel's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mujoco_source: Option<String>,
    pub libtorch: Option<String>,
    pub cpu: String,
    pub cores: usize,
    pub host: String,
    /// The CPU's vector extensions that numeric libraries dispatch on.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub cpu_features: Vec<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub numerics: Option<NumericsRecord>,
}

/// The vector extensions numeric libraries choose code paths by.
pub const DISPATCH_FEATURES: [&str; 8] = ["sse4_2", "avx", "avx2", "fma", "avx512f", "avx512bw", "avx512vl", "avx512_vnni"];

/// The CPU's model name and its [`DISPATCH_FEATURES`] (from `/proc/cpuinfo`; the
/// architecture's name and none where there is none).
pub fn cpu() -> (String, Vec<String>) {
    let text = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let field =
        |name: &str| text.lines().find_map(|l| l.strip_prefix(name).map(|v| v.trim_start_matches([' ', '\t', ':']).trim().to_string()));
    let model = field("model name").unwrap_or_else(|| std::env::consts::ARCH.to_string());
    let flags = field("flags").unwrap_or_default();
    let have: Vec<&str> = flags.split_whitespace().collect();
    (model, DISPATCH_FEATURES.iter().filter(|f| have.contains(f)).map(|f| f.to_string()).collect())
}

/// This machine's name.
pub fn host() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname").map(|h| h.trim().to_string()).unwrap_or_else(|_| "unknown".into())
}

impl Provenance {
    /// The machine: throughput is compared only between runs with the same one.
    pub fn machine(&self) -> String {
        format!("{} × {} on {}", self.cpu, self.cores, self.host)
    }

    /// What must agree for two results to be the same number for number: the build
    /// and libraries, and the numeric mode — pinned and honoured, the CPU model does
    /// not matter; otherwise (native, or a CPU without the pinned paths) it does.
    pub fn numbers_key(&self) -> String {
        let build = format!(
            "famjoco {} ({}), MuJoCo {}, libtorch {}",
            self.famjoco,
            self.commit.as_deref().unwrap_or("no commit"),
            self.mujoco,
            self.libtorch.as_deref().unwrap_or("?")
        );
        match &self.numerics {
            Some(n) if n.mode == Numerics::Reproducible && n.honoured => {
                let pins: Vec<String> = n.env.iter().map(|(k, v)| format!("{k}={v}")).collect();
                format!("{build}; reproducible ({}) on any x86-64-v3 CPU", pins.join(" "))
            }
            Some(n) => format!("{build}; {} numerics on {} [{}]", n.mode.name(), self.cpu, self.cpu_features.join(" ")),
            None => format!("{build}; numerics unrecorded, on {}", self.cpu),
        }
    }
}

/// Records that share a [`Provenance::numbers_key`]: their numbers are comparable bit for
/// bit; records of different groups are not.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Group {
    pub key: String,
    pub records: usize,
    /// The machines the group's records ran on.
    pub machines: std::collections::BTreeSet<String>,
}

/// The records' provenance groups, largest first (records without provenance form one
/// group of their own).
pub fn groups(records: &[crate::JobRecord]) -> Vec<Group> {
    let mut by: BTreeMap<String, Group> = BTreeMap::new();
    for r in records {
        let (mut key, machine) = match &r.provenance {
            Some(p) => (p.numbers_key(), p.machine()),
            None => ("provenance not recorded (a record of an older famjoco)".to_string(), "unknown".to_string()),
        };
        // Parallel reductions split by thread count: numbers are comparable only at the
        // same number of torch threads.
        if r.threads != 1 {
            key += &format!("; {} torch threads", r.threads);
        }
        let g = by.entry(key.clone()).or_insert_with(|| Group { key, records: 0, machines: Default::default() });
        g.records += 1;
        g.machines.insert(machine);
    }
    let mut v: Vec<Group> = by.into_values().collect();
    v.sort_by(|a, b| b.records.cmp(&a.records).then(a.key.cmp(&b.key)));
    v
}

/// A warning when records of different groups are mixed, naming each group.
pub fn mixed_warning(groups: &[Group]) -> Option<String> {
    (groups.len() > 1).then(|| {
        let lines: Vec<String> = groups
            .iter()
            .map(|g| format!("{} record(s): {} (on {})", g.records, g.key, g.machines.iter().cloned().collect::<Vec<_>>().join(", ")))
            .collect();
        format!(
            "these records come from {} different builds, machines or numeric modes, whose numbers are not comparable bit for bit:\n  {}",
            groups.len(),
            lines.join("\n  ")
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn prov(cpu: &str, mode: Numerics, honoured: bool) -> Provenance {
        let env = BTreeMap::from([("MKL_CBWR".to_string(), "AVX2".to_string())]);
        Provenance {
            famjoco: "0.1.0".into(),
            commit: Some("abc".into()),
            mujoco: "2.2.2".into(),
            mujoco_source: None,
            libtorch: Some("2.13.0".into()),
            cpu: cpu.into(),
            cores: 2,
            host: "h".into(),
            cpu_features: vec!["avx2".into(), "fma".into()],
            numerics: Some(NumericsRecord { mode, env, honoured }),
        }
    }

    #[test]
    fn reproducible_numbers_agree_across_cpus_native_ones_do_not() {
        let (a, b) = (prov("AMD EPYC", Numerics::Reproducible, true), prov("Intel Xeon", Numerics::Reproducible, true));
        assert_eq!(a.numbers_key(), b.numbers_key());
        let (c, d) = (prov("AMD EPYC", Numerics::Native, true), prov("Intel Xeon", Numerics::Native, true));
        assert_ne!(c.numbers_key(), d.numbers_key());
        assert_ne!(a.numbers_key(), c.numbers_key());
        assert_ne!(a.numbers_key(), prov("Old CPU", Numerics::Reproducible, false).numbers_key());
        // Older records without the new fields read back.
        let old = r#"{"famjoco":"0.1.0","commit":null,"mujoco":"2.2.2","libtorch":"2.13.0","cpu":"x","cores":2,"host":"h"}"#;
        let p: Provenance = serde_json::from_str(old).unwrap();
        assert!(p.numerics.is_none() && p.cpu_features.is_empty());
        assert!(cpu().0.len() > 1);
    }
}
