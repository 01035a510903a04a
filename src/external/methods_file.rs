//! A methods file (`famjoco run --method-file FILE`): one TOML table per external
//! method, each declaring its training command and how famjoco evaluates what it
//! leaves (`docs/src/external.md`):
//!
//! ```toml
//! [mysac]
//! command = ["python", "train.py", "--spec", "{spec}"]
//! action_space = "continuous"      # or "discrete", "any"
//! policy = "torchscript"           # or "command", with policy_command = [...]
//! env = { OMP_NUM_THREADS = "1" }  # optional
//! checkpoint_signal = true         # optional: it checkpoints on SIGTERM and exits 75
//! timeout = "2h"                   # optional: a call's wall-time limit
//! ```

use crate::results::external::{ActionKind, ExternalMethod, PolicyForm};
use crate::results::Method;
use crate::Error;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::Path;

/// How long a policy command may take to answer one observation, unless declared.
pub const DEFAULT_POLICY_TIMEOUT_SECONDS: u64 = 30;

/// A table as written.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Raw {
    command: Vec<String>,
    action_space: ActionKind,
    policy: PolicyForm,
    #[serde(default)]
    policy_command: Vec<String>,
    #[serde(default)]
    env: BTreeMap<String, String>,
    #[serde(default)]
    checkpoint_signal: bool,
    timeout: Option<String>,
    policy_timeout: Option<String>,
}

/// `90` or `90s`, `5m`, `2h`: seconds, at least 1.
fn seconds(text: &str) -> Result<u64, String> {
    let t = text.trim();
    let (num, unit) = t.split_at(t.find(|c: char| !c.is_ascii_digit()).unwrap_or(t.len()));
    let n: u64 = num.parse().map_err(|_| format!("`{t}`: expected a duration (90, 90s, 5m, 2h)"))?;
    let k = match unit {
        "" | "s" => 1,
        "m" => 60,
        "h" => 3600,
        u => return Err(format!("`{t}`: unknown unit `{u}` (s, m, h)")),
    };
    match n.checked_mul(k) {
        Some(s) if s >= 1 => Ok(s),
        _ => Err(format!("`{t}`: must be between 1 s and {} h", u64::MAX / 3600)),
    }
}

/// The external methods of the methods file at `path`, by name. Every table is
/// checked: its name (a method name that is not a built-in's), its fields, its
/// commands.
pub fn read(path: &Path) -> Result<BTreeMap<Method, ExternalMethod>, Error> {
    let shown = path.display();
    let text = std::fs::read_to_string(path).map_err(|e| Error::Usage(format!("--method-file {shown}: cannot read it: {e}")))?;
    let tables: toml::Table = toml::from_str(&text).map_err(|e| Error::Usage(format!("{shown}: {}", e.message())))?;
    if tables.is_empty() {
        return Err(Error::Usage(format!("{shown}: declares no method (one [name] table per method)")));
    }
    let workdir = std::path::absolute(path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new(".")))
        .map_err(|e| Error::io(path, e))?;
    let mut out = BTreeMap::new();
    for (name, value) in tables {
        let bad = |msg: String| Error::Usage(format!("{shown}: [{name}]: {msg}"));
        let method = Method::new(&name).map_err(bad)?;
        if crate::agents::registry::entry(&name).is_ok() {
            return Err(bad(format!("`{name}` is a built-in method; an external method needs a name of its own")));
        }
        let toml::Value::Table(t) = value else { return Err(bad("must be a table of fields".into())) };
        let raw: Raw = toml::Value::Table(t).try_into().map_err(|e: toml::de::Error| bad(e.message().to_string()))?;
        out.insert(method, declaration(raw, &workdir, &shown.to_string()).map_err(bad)?);
    }
    Ok(out)
}

fn declaration(raw: Raw, workdir: &Path, source: &str) -> Result<ExternalMethod, String> {
    if raw.command.first().is_none_or(|c| c.trim().is_empty()) {
        return Err("command: name the program to run, e.g. [\"python\", \"train.py\", \"--spec\", \"{spec}\"]".into());
    }
    match (raw.policy, raw.policy_command.is_empty()) {
        (PolicyForm::Command, true) => {
            return Err("policy = \"command\" needs policy_command = [\"program\", …] (it answers observations with actions)".into())
        }
        (PolicyForm::Torchscript, false) => {
            return Err("policy_command is only for policy = \"command\" (a TorchScript policy is OUT/policy.pt)".into())
        }
        _ => {}
    }
    for arg in raw.command.iter().chain(&raw.policy_command) {
        crate::external::spawn::check_placeholders(arg)?;
    }
    let timeout_seconds = raw.timeout.as_deref().map(seconds).transpose().map_err(|e| format!("timeout: {e}"))?;
    let policy_timeout_seconds = raw
        .policy_timeout
        .as_deref()
        .map(seconds)
        .transpose()
        .map_err(|e| format!("policy_timeout: {e}"))?
        .unwrap_or(DEFAULT_POLICY_TIMEOUT_SECONDS);
    Ok(ExternalMethod {
        command: raw.command,
        action_space: raw.action_space,
        policy: raw.policy,
        policy_command: raw.policy_command,
        env: raw.env,
        checkpoint_signal: raw.checkpoint_signal,
        timeout_seconds,
        policy_timeout_seconds,
        workdir: workdir.to_path_buf(),
        source: source.to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read_text(text: &str) -> Result<BTreeMap<Method, ExternalMethod>, String> {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("methods.toml");
        std::fs::write(&p, text).unwrap();
        read(&p).map_err(|e| e.to_string().replace(&p.display().to_string(), "M"))
    }

    #[test]
    fn a_methods_file_declares_commands_with_their_policy_form() {
        let m = read_text(
            "[mysac]\ncommand = [\"python\", \"train.py\", \"{spec}\"]\naction_space = \"continuous\"\npolicy = \"torchscript\"\ntimeout = \"2h\"\n\
             [jax-ppo]\ncommand = [\"./train\"]\naction_space = \"any\"\npolicy = \"command\"\npolicy_command = [\"./act\", \"{out}\"]\nenv = { A = \"1\" }\n",
        )
        .unwrap();
        let s = &m[&Method::new("mysac").unwrap()];
        assert_eq!((s.timeout_seconds, s.policy_timeout_seconds, s.checkpoint_signal), (Some(7200), 30, false));
        assert!(s.workdir.is_absolute());
        let j = &m[&Method::new("jax-ppo").unwrap()];
        assert_eq!((j.policy, j.action_space, j.env["A"].as_str()), (PolicyForm::Command, ActionKind::Any, "1"));
    }

    #[test]
    fn bad_declarations_name_the_file_the_table_and_the_field() {
        let base = "command = [\"x\"]\naction_space = \"continuous\"\npolicy = \"torchscript\"\n";
        let cases = [
            (format!("[sac]\n{base}"), "M: [sac]: `sac` is a built-in method; an external method needs a name of its own"),
            (format!("[My]\n{base}"), "M: [My]: `My` is not a method name"),
            (format!("[m]\n{base}comand = 1\n"), "M: [m]: unknown field `comand`"),
            ("[m]\ncommand = []\naction_space = \"any\"\npolicy = \"torchscript\"\n".into(), "M: [m]: command: name the program to run"),
            (
                "[m]\ncommand = [\"x\"]\naction_space = \"any\"\npolicy = \"command\"\n".into(),
                "M: [m]: policy = \"command\" needs policy_command",
            ),
            (format!("[m]\n{base}timeout = \"5d\"\n"), "M: [m]: timeout: `5d`: unknown unit `d` (s, m, h)"),
            (format!("[m]\n{base}").replace("\"x\"", "\"{sepc}\""), "M: [m]: unknown placeholder {sepc}"),
            ("[m]\ncommand = [\"x\"]\naction_space = \"both\"\npolicy = \"torchscript\"\n".into(), "M: [m]: unknown variant `both`"),
            (String::new(), "M: declares no method"),
        ];
        for (text, want) in cases {
            let e = read_text(&text).unwrap_err();
            assert!(e.starts_with(want), "{text}\n got: {e}\nwant: {want}");
        }
    }
}
