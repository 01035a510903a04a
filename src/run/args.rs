//! What `famjoco run` is asked, typed once ([`RunArgs`]): every entry point — the
//! command line, `calibrate`, `nightly` — starts from [`RunArgs::new`]'s defaults and
//! sets what it needs. Points and `--set` overrides are parsed when the flags are
//! ([`Points`], [`Override`]), and checked against the family and methods by the plan.

use crate::family::Family;
use crate::results::{CheckpointEvery, Device, Method, Numerics, RecordingMode, SeedScheme};
use std::path::PathBuf;
use std::str::FromStr;

/// Training env-steps per job unless asked otherwise.
pub const DEFAULT_STEPS: u64 = 1_000_000;
/// Deterministic evaluation episodes of each final policy unless asked otherwise.
pub const DEFAULT_EVAL_EPISODES: usize = 10;
/// The method of a run that names none.
pub const DEFAULT_METHOD: &str = "sac";

/// One point named on the command line: an id, or a special point of the family.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PointRef {
    Id(usize),
    Special(String),
}

/// Which points to run.
#[derive(Debug, Clone, PartialEq)]
pub enum Points {
    /// Every point of the family.
    All,
    /// These points (ids and special names, repeats dropped), in order.
    Some(Vec<PointRef>),
    /// A selection file written by `famjoco select`.
    Selection(PathBuf),
}

impl FromStr for Points {
    type Err = String;
    /// `all`, or a comma list of ids and `nominal` / `generic` / `simplified` / `random`.
    fn from_str(s: &str) -> Result<Points, String> {
        if s.trim() == "all" {
            return Ok(Points::All);
        }
        let mut refs = Vec::new();
        for tok in s.split(',').map(str::trim).filter(|t| !t.is_empty()) {
            let r = match tok {
                "nominal" | "generic" | "simplified" | "random" => PointRef::Special(tok.to_string()),
                _ => PointRef::Id(
                    tok.parse()
                        .map_err(|_| format!("`{tok}` is not a point id (give `all`, ids, or nominal/generic/simplified/random)"))?,
                ),
            };
            refs.push(r);
        }
        if refs.is_empty() {
            return Err("give `all`, point ids or nominal/generic/simplified/random".into());
        }
        Ok(Points::Some(refs))
    }
}

impl std::fmt::Display for PointRef {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PointRef::Id(n) => write!(f, "{n}"),
            PointRef::Special(s) => f.write_str(s),
        }
    }
}

/// One `--set METHOD.KEY=VALUE` override: the value in TOML syntax (a bare word is a
/// string), and the value as typed (for messages).
#[derive(Debug, Clone, PartialEq)]
pub struct Override {
    pub method: String,
    pub key: String,
    pub value: toml::Value,
    pub text: String,
}

impl FromStr for Override {
    type Err = String;
    fn from_str(s: &str) -> Result<Override, String> {
        let expected = || format!("{s}: expected METHOD.KEY=VALUE");
        let (lhs, text) = s.split_once('=').ok_or_else(expected)?;
        let (method, key) = lhs.split_once('.').ok_or_else(expected)?;
        let (method, key, text) = (method.trim().to_ascii_lowercase(), key.trim().to_string(), text.trim().to_string());
        if method.is_empty() || key.is_empty() {
            return Err(expected());
        }
        let value = crate::agents::registry::set_value(&text);
        Ok(Override { method, key, value, text })
    }
}

impl std::fmt::Display for Override {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}.{}={}", self.method, self.key, self.text)
    }
}

/// Everything `famjoco run` was asked, parsed.
#[derive(Debug, Clone)]
pub struct RunArgs {
    pub family: Family,
    pub methods: Vec<Method>,
    /// The methods it can name: the built-ins, and a methods file's external ones.
    pub registry: crate::methods::Methods,
    pub points: Points,
    pub seeds: u64,
    pub steps: u64,
    pub eval_episodes: usize,
    pub threads: usize,
    pub out: PathBuf,
    pub device: Device,
    /// The hyper-parameter preset under the file and the overrides
    /// (`famjoco_agents::preset`).
    pub preset: String,
    pub hyper_file: Option<PathBuf>,
    pub overrides: Vec<Override>,
    pub retry_failed: bool,
    pub rerun: RecordingMode,
    pub seed_scheme: SeedScheme,
    pub checkpoint_every: CheckpointEvery,
    pub numerics: Numerics,
}

impl RunArgs {
    /// `famjoco run`'s defaults for `family` into `out`: SAC on every point, one seed,
    /// [`DEFAULT_STEPS`] env-steps, [`DEFAULT_EVAL_EPISODES`] evaluation episodes, one
    /// torch thread on the CPU, recordings saved, shared seeds, a checkpoint every 5
    /// minutes, reproducible numerics.
    pub fn new(family: Family, out: PathBuf) -> RunArgs {
        RunArgs {
            family,
            methods: vec![Method::new(DEFAULT_METHOD).expect("a method name")],
            registry: crate::methods::Methods::default(),
            points: Points::All,
            seeds: 1,
            steps: DEFAULT_STEPS,
            eval_episodes: DEFAULT_EVAL_EPISODES,
            threads: 1,
            out,
            device: Device::Cpu,
            preset: crate::agents::preset::DEFAULT.to_string(),
            hyper_file: None,
            overrides: Vec::new(),
            retry_failed: false,
            rerun: RecordingMode::Save,
            seed_scheme: SeedScheme::Shared,
            checkpoint_every: CheckpointEvery::default(),
            numerics: Numerics::Reproducible,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn points_and_overrides_parse_once() {
        assert_eq!("all".parse::<Points>(), Ok(Points::All));
        assert_eq!(
            "3, nominal,17".parse::<Points>(),
            Ok(Points::Some(vec![PointRef::Id(3), PointRef::Special("nominal".into()), PointRef::Id(17)]))
        );
        assert!("3,x".parse::<Points>().unwrap_err().contains("`x` is not a point id"));
        let o: Override = "ppo.hidden=[64, 64]".parse().unwrap();
        assert_eq!((o.method.as_str(), o.key.as_str(), o.text.as_str()), ("ppo", "hidden", "[64, 64]"));
        assert_eq!(o.value, toml::Value::Array(vec![64.into(), 64.into()]));
        let w: Override = "sac.init=tch".parse().unwrap();
        assert_eq!(w.value, toml::Value::String("tch".into()), "a bare word is a string");
        assert_eq!("sac.lr".parse::<Override>().unwrap_err(), "sac.lr: expected METHOD.KEY=VALUE");
    }
}
