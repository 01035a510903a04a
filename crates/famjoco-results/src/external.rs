//! An external method as the results directory stores it: the declaration of its
//! training command (from a methods file, `famjoco run --method-file`), kept whole in
//! every job's [`Settings`](crate::Settings) — so a job on a Slurm node needs nothing
//! but its spec, and a changed command is "other settings", never resumed into — and
//! what a job's record says of the command's calls ([`CommandRun`]).
//!
//! The contract with the command (its job spec, progress lines, exit statuses, policy
//! forms) is `docs/src/external.md`; this module holds only the stored data.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::PathBuf;

/// The version of the job spec an external command reads (`famjoco_spec` in it).
pub const COMMAND_SPEC_VERSION: u32 = 1;

/// The exit status that means "checkpointed, call me again" (BSD's `EX_TEMPFAIL`).
pub const EXIT_CHECKPOINTED: i32 = 75;

/// The action spaces an external method can act in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ActionKind {
    Continuous,
    Discrete,
    Any,
}

impl ActionKind {
    pub fn name(self) -> &'static str {
        match self {
            ActionKind::Continuous => "continuous",
            ActionKind::Discrete => "discrete",
            ActionKind::Any => "any",
        }
    }
}

/// What the training command leaves for famjoco to evaluate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PolicyForm {
    /// `OUT/policy.pt`: a TorchScript module, observation `[1, obs_dim]` float32 →
    /// action, evaluated inside the job process.
    Torchscript,
    /// A policy command that answers observations with actions on stdin/stdout.
    Command,
}

impl PolicyForm {
    pub fn name(self) -> &'static str {
        match self {
            PolicyForm::Torchscript => "torchscript",
            PolicyForm::Command => "command",
        }
    }
}

/// One external method, as declared (paths made absolute, durations in seconds).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExternalMethod {
    /// The training command and its arguments, with `{spec}`, `{out}`, `{seed}`,
    /// `{steps}` and `{point}` placeholders.
    pub command: Vec<String>,
    pub action_space: ActionKind,
    pub policy: PolicyForm,
    /// The policy command of [`PolicyForm::Command`] (same placeholders).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub policy_command: Vec<String>,
    /// Variables added to the command's environment.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub env: BTreeMap<String, String>,
    /// The command checkpoints when signalled and exits with [`EXIT_CHECKPOINTED`].
    #[serde(default)]
    pub checkpoint_signal: bool,
    /// Wall-time limit of one call of the training command.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub timeout_seconds: Option<u64>,
    /// How long the policy command may take to answer one observation.
    pub policy_timeout_seconds: u64,
    /// Where the commands run: the methods file's directory.
    pub workdir: PathBuf,
    /// The methods file it was declared in (for messages; not a setting).
    #[serde(default)]
    pub source: String,
}

/// What a record says of an external method's training command.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CommandRun {
    /// The last call's arguments, placeholders substituted.
    pub command: Vec<String>,
    /// Its exit status (absent: ended by a signal, or still running when famjoco
    /// stopped it).
    pub exit_status: Option<i32>,
    /// The signal that ended it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub signal: Option<i32>,
    /// Calls of the command (more than one: it checkpointed and was called again).
    pub calls: u32,
    /// Wall time in the command, over every call.
    pub seconds: f64,
    /// Its stdout and stderr logs, relative to the results directory.
    pub stdout: String,
    pub stderr: String,
    pub policy_form: PolicyForm,
}

/// The calls of an external job's command before this one (kept in the job directory
/// between calls, so a record counts them all).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CommandHistory {
    /// The digest of the settings the calls were made with: a history of other
    /// settings (a retried job whose settings changed) is not continued.
    pub settings: String,
    pub calls: u32,
    pub seconds: f64,
    /// The highest env-step the command reported.
    #[serde(default)]
    pub progress: u64,
    /// The training episodes it reported: `[env-steps, return]`.
    #[serde(default)]
    pub curve: Vec<(u64, f64)>,
    /// The env-steps (as reported) at which each call after the first began.
    #[serde(default)]
    pub resumed_at: Vec<u64>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_declaration_round_trips_and_refuses_unknown_fields() {
        let m = ExternalMethod {
            command: vec!["python".into(), "train.py".into(), "{spec}".into()],
            action_space: ActionKind::Continuous,
            policy: PolicyForm::Torchscript,
            policy_command: vec![],
            env: BTreeMap::new(),
            checkpoint_signal: true,
            timeout_seconds: Some(60),
            policy_timeout_seconds: 10,
            workdir: "/x".into(),
            source: "m.toml".into(),
        };
        let v = serde_json::to_value(&m).unwrap();
        assert_eq!(v["policy"], "torchscript");
        assert!(v.get("policy_command").is_none());
        assert_eq!(serde_json::from_value::<ExternalMethod>(v.clone()).unwrap(), m);
        let mut bad = v;
        bad["comand"] = serde_json::json!([]);
        assert!(serde_json::from_value::<ExternalMethod>(bad).unwrap_err().to_string().contains("comand"));
    }
}
