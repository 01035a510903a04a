//! External methods: a researcher's own training command, declared in a methods file
//! and run by famjoco per point MDP like a built-in method — same plan, job keys,
//! records, Slurm arrays, stop signals and resume — and evaluated by famjoco's own
//! protocol from the policy it leaves. The contract is `docs/src/external.md`.
//!
//! [`methods_file`] reads the declarations; [`command_spec`] is what the command is
//! given; [`spawn`] runs one call of it; [`policy`] evaluates what it left; [`job`]
//! is the job process's part.

pub mod command_spec;
pub mod job;
pub mod methods_file;
pub mod policy;
pub mod spawn;

use crate::agents::AgentError;
use crate::family::TaskKind;
use crate::results::external::{ActionKind, ExternalMethod};
use crate::results::Method;
use crate::tasks::ActionSpace;
use crate::Error;
use std::path::Path;

/// Whether external method `m` can act in the task's action space.
pub fn check_action_space(m: &Method, e: &ExternalMethod, task: TaskKind, space: ActionSpace) -> Result<(), Error> {
    let fits = matches!(
        (e.action_space, space),
        (ActionKind::Any, _)
            | (ActionKind::Continuous, ActionSpace::Continuous { .. })
            | (ActionKind::Discrete, ActionSpace::Discrete { .. })
    );
    if fits {
        return Ok(());
    }
    let has = match space {
        ActionSpace::Discrete { n } => format!("{n} discrete actions"),
        ActionSpace::Continuous { dim } => format!("a {dim}-dimensional continuous action"),
    };
    Err(Error::Agent(AgentError::Config {
        source_name: e.source.clone(),
        msg: format!("[{m}] declares action_space = \"{}\"; task `{}` has {has}", e.action_space.name(), task.name()),
    }))
}

/// FNV-1a digest of a policy: the file, or every file under a directory (sorted by
/// path, each path and its bytes), for a policy command's output directory.
pub fn digest(path: &Path) -> std::io::Result<String> {
    if path.is_file() {
        return crate::results::record::file_digest(path);
    }
    let mut files = Vec::new();
    let mut todo = vec![path.to_path_buf()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(&d)? {
            let p = e?.path();
            if p.is_dir() {
                todo.push(p);
            } else {
                files.push(p);
            }
        }
    }
    files.sort();
    let mut bytes = Vec::new();
    for f in files {
        bytes.extend_from_slice(f.strip_prefix(path).unwrap_or(&f).to_string_lossy().as_bytes());
        bytes.push(0);
        bytes.extend_from_slice(&std::fs::read(&f)?);
    }
    Ok(crate::results::record::fnv_hex(&bytes))
}
