//! The method registry: what an algorithm file implements ([`Algorithm`]) and the one
//! list of them (the `algorithms!` line in `lib.rs`), from which everything that names
//! methods is derived — [`ALGORITHMS`](crate::ALGORITHMS), the typed hyper-parameters
//! [`Hyper`](crate::Hyper), parsing, validation, the action-space check, training. A
//! new method is one file implementing [`Algorithm`] and one line in that list; the
//! command line's help, `--hyper` tables, `famjoco show` and every error message list
//! it from here.

use crate::checkpoint::{check_method, Checkpoint};
use crate::param::ParamError;
use crate::training::{Driver, Observer, TrainSpec, Trained};
use crate::{AgentError, Hyper, ALGORITHMS};
use famjoco_sim::tasks::{ActionSpace, Env};
use serde::de::DeserializeOwned;
use serde::Serialize;

/// A method's hyper-parameters: every field has a default (the reference
/// implementation's), and [`Config::validate`] says which values are usable.
pub trait Config: Serialize + DeserializeOwned + Default + Clone + std::fmt::Debug + PartialEq + Send + Sync + 'static {
    fn validate(&self) -> Result<(), ParamError>;
}

/// The action spaces a method can act in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Actions {
    Continuous,
    Discrete,
    Both,
}

impl Actions {
    pub fn accepts(self, space: ActionSpace) -> bool {
        matches!(
            (self, space),
            (Actions::Both, _) | (Actions::Continuous, ActionSpace::Continuous { .. }) | (Actions::Discrete, ActionSpace::Discrete { .. })
        )
    }
    pub fn word(self) -> &'static str {
        match self {
            Actions::Continuous => "continuous",
            Actions::Discrete => "discrete",
            Actions::Both => "continuous or discrete",
        }
    }
}

/// One algorithm, as its file implements it.
pub trait Algorithm: 'static {
    /// The method's name (`--methods`, job keys, `[name]` tables of a `--hyper` file).
    const NAME: &'static str;
    /// One line: what it is and whose defaults it follows.
    const ABOUT: &'static str;
    const ACTIONS: Actions;
    type Config: Config;
    /// Train on `env` for `driver.spec.steps` env-steps, resuming from the driver's
    /// checkpoint when there is one.
    fn train(c: &Self::Config, env: &mut Env, driver: &mut Driver<'_>) -> Result<Trained, AgentError>;
}

/// A registry entry: the algorithm's constants, without its types.
#[derive(Debug, Clone, Copy)]
pub struct Entry {
    pub name: &'static str,
    pub about: &'static str,
    pub actions: Actions,
}

impl Entry {
    pub const fn of<A: Algorithm>() -> Entry {
        Entry { name: A::NAME, about: A::ABOUT, actions: A::ACTIONS }
    }
}

/// An operation on one algorithm's types, applied by name ([`Hyper::by_name`]) or to a
/// [`Hyper`]'s algorithm ([`Hyper::visit`]).
pub trait Visit {
    type Out;
    fn visit<A: Algorithm>(self, config: Option<&A::Config>) -> Self::Out
    where
        Hyper: From<A::Config>;
}

/// The registry's entry of `name`, or the error listing the known names.
pub fn entry(name: &str) -> Result<&'static Entry, AgentError> {
    ALGORITHMS.iter().find(|e| e.name == name).ok_or_else(|| AgentError::UnknownMethod { name: name.to_string(), known: names(", ") })
}

/// Every registered name, in registry order, joined by `sep`.
pub fn names(sep: &str) -> String {
    ALGORITHMS.iter().map(|e| e.name).collect::<Vec<_>>().join(sep)
}

/// `a, b, c or d`.
fn or_list(items: &[&str]) -> String {
    match items {
        [] => String::new(),
        [one] => one.to_string(),
        [rest @ .., last] => format!("{} or {last}", rest.join(", ")),
    }
}

/// Whether method `name` can act in `task`'s action space; the error names the
/// registered methods that can.
pub fn check_action_space(name: &str, task: famjoco_sim::TaskKind, space: ActionSpace) -> Result<(), AgentError> {
    let e = entry(name)?;
    if e.actions.accepts(space) {
        return Ok(());
    }
    let can: Vec<&str> = ALGORITHMS.iter().filter(|a| a.actions.accepts(space)).map(|a| a.name).collect();
    let has = match space {
        ActionSpace::Discrete { n } => format!("{n} discrete actions"),
        ActionSpace::Continuous { dim } => format!("a {dim}-dimensional continuous action"),
    };
    Err(AgentError::ActionSpace { method: name.to_string(), task: task.name(), needs: e.actions.word(), has, instead: or_list(&can) })
}

/// A `--set` value as typed: TOML syntax (`3e-4`, `[64, 64]`, `true`, `"tch"`), or a
/// bare word taken as a string (`tch`).
pub fn set_value(text: &str) -> toml::Value {
    toml::from_str::<toml::Table>(&format!("x = {text}"))
        .ok()
        .and_then(|mut t| t.remove("x"))
        .unwrap_or_else(|| toml::Value::String(text.to_string()))
}

/// Parse `value` (a whole table of fields) as `A`'s config and validate it.
fn parse<A: Algorithm, E: std::fmt::Display>(value: Result<A::Config, E>, source_name: &str) -> Result<A::Config, AgentError> {
    let bad =
        |msg: String| AgentError::Config { source_name: source_name.to_string(), msg: format!("{} hyper-parameters: {msg}", A::NAME) };
    let c = value.map_err(|e| bad(e.to_string()))?;
    c.validate().map_err(|e| bad(e.to_string()))?;
    Ok(c)
}

/// Defaults, overridden by tables in order (a preset's, a `--hyper` file's), then by
/// `--set` values.
struct Resolve<'a> {
    tables: &'a [(&'a str, &'a toml::Table)],
    sets: &'a [(String, toml::Value, String)],
}

impl Visit for Resolve<'_> {
    type Out = Result<Hyper, AgentError>;
    fn visit<A: Algorithm>(self, _: Option<&A::Config>) -> Self::Out
    where
        Hyper: From<A::Config>,
    {
        let Ok(toml::Value::Table(mut value)) = toml::Value::try_from(A::Config::default()) else {
            unreachable!("hyper-parameter structs serialize to tables")
        };
        let mut source_name = "defaults".to_string();
        for (name, t) in self.tables {
            value.extend(t.iter().map(|(k, v)| (k.clone(), v.clone())));
            source_name = name.to_string();
        }
        for (key, v, text) in self.sets {
            value.insert(key.clone(), v.clone());
            source_name = format!("--set {}.{key}={text}", A::NAME);
        }
        let typed = toml::Value::Table(value).try_into::<A::Config>().map_err(|e| e.message().to_string());
        Ok(Hyper::from(parse::<A, _>(typed, &source_name)?))
    }
}

struct FromJson<'a>(&'a serde_json::Value, &'a str);

impl Visit for FromJson<'_> {
    type Out = Result<Hyper, AgentError>;
    fn visit<A: Algorithm>(self, _: Option<&A::Config>) -> Self::Out
    where
        Hyper: From<A::Config>,
    {
        Ok(Hyper::from(parse::<A, _>(serde_json::from_value::<A::Config>(self.0.clone()), self.1)?))
    }
}

struct ToJson;

impl Visit for ToJson {
    type Out = serde_json::Value;
    fn visit<A: Algorithm>(self, c: Option<&A::Config>) -> Self::Out
    where
        Hyper: From<A::Config>,
    {
        serde_json::to_value(c.expect("a Hyper's own config")).expect("hyper-parameters serialize")
    }
}

struct Train<'e, 'o> {
    env: &'e mut Env,
    driver: Driver<'o>,
}

impl Visit for Train<'_, '_> {
    type Out = Result<Trained, AgentError>;
    fn visit<A: Algorithm>(mut self, c: Option<&A::Config>) -> Self::Out
    where
        Hyper: From<A::Config>,
    {
        A::train(c.expect("a Hyper's own config"), self.env, &mut self.driver)
    }
}

impl Hyper {
    /// Method `name`'s defaults, overridden by a `--hyper` file's table (file name,
    /// table), then by `--set` overrides (key, value, the value as typed). Unknown
    /// keys, wrong types and values out of range are errors naming their source.
    pub fn resolve(name: &str, table: Option<(&str, &toml::Table)>, sets: &[(String, toml::Value, String)]) -> Result<Hyper, AgentError> {
        let file = table.map(|(f, t)| (format!("{f} [{name}]"), t));
        let tables: Vec<(&str, &toml::Table)> = file.iter().map(|(f, t)| (f.as_str(), *t)).collect();
        Hyper::resolve_layers(name, &tables, sets)
    }

    /// Method `name`'s defaults, overridden by `tables` in order (each named for
    /// errors: a preset's layer, a `--hyper` file's table), then by `--set` overrides.
    pub fn resolve_layers(
        name: &str,
        tables: &[(&str, &toml::Table)],
        sets: &[(String, toml::Value, String)],
    ) -> Result<Hyper, AgentError> {
        Hyper::by_name(name, Resolve { tables, sets })?
    }

    /// Method `name`'s defaults.
    pub fn defaults(name: &str) -> Result<Hyper, AgentError> {
        Hyper::resolve(name, None, &[])
    }

    /// The hyper-parameters of method `name` as a job spec or record stores them
    /// ([`Hyper::to_json`]), checked; `source_name` names the file for errors.
    pub fn from_json(name: &str, value: &serde_json::Value, source_name: &str) -> Result<Hyper, AgentError> {
        Hyper::by_name(name, FromJson(value, source_name))?
    }

    /// Every field, as written into every spec and record.
    pub fn to_json(&self) -> serde_json::Value {
        self.visit(ToJson)
    }

    /// Train this method on `env` for `spec.steps` env-steps, continuing from a
    /// checkpoint of the same job when there is one: the result is the uninterrupted
    /// job's. The checkpoint is dropped once loaded.
    pub fn train(
        &self,
        env: &mut Env,
        spec: TrainSpec,
        from: Option<Checkpoint>,
        observer: &mut dyn Observer,
    ) -> Result<Trained, AgentError> {
        if let Some(ck) = &from {
            check_method(ck, self.name())?;
            if ck.step > spec.steps {
                return Err(AgentError::Resume(format!("saved at env-step {}, beyond the job's {} steps", ck.step, spec.steps)));
            }
        }
        check_action_space(self.name(), env.kind(), env.action_space())?;
        tch::manual_seed(spec.seed as i64);
        let driver = Driver::new(self.name(), spec, from, observer);
        self.visit(Train { env, driver })
    }
}
