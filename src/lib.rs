//! famjoco: evaluate deep-RL methods over families of MuJoCo MDPs.
//!
//! This crate is the command line and the run orchestration; the work lives in the
//! workspace's crates, re-exported here under their short names:
//! - [`family`] (`famjoco-family`): family files and, in [`mjcf`], the MJCF templating;
//! - [`results`] (`famjoco-results`): the results directory, job specs and records;
//! - [`aggregate`] (`famjoco-aggregate`): statistics over score tables, no torch or MuJoCo;
//! - [`mujoco`], [`point_model`], [`tasks`], [`evaluate`], [`oracle`] (`famjoco-sim`): simulation;
//! - [`agents`] (`famjoco-agents`): the deep-RL methods on libtorch, and their registry;
//! - [`atomic`] (`famjoco-atomic`): the atomic writes every writer uses.

pub use famjoco_agents as agents;
pub use famjoco_aggregate as aggregate;
pub use famjoco_atomic as atomic;
pub use famjoco_family as family;
pub use famjoco_family::mjcf;
pub use famjoco_results as results;
pub use famjoco_sim::{evaluate, mujoco, oracle, point_model, tasks};

pub mod calibrate;
pub mod cli;
pub mod error;
pub mod export;
pub mod external;
pub mod methods;
pub mod nightly;
pub mod numerics;
pub mod recording;
pub mod run;

pub use error::Error;

/// Whether `program` is an executable file in a directory of PATH.
pub fn on_path(program: &str) -> bool {
    std::env::var_os("PATH").is_some_and(|paths| std::env::split_paths(&paths).any(|d| d.join(program).is_file()))
}

/// A progress bar with ETA for `n` units of `what`.
pub fn progress(n: u64, what: &str) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(n);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} ({per_sec}, ETA {eta})")
            .expect("static template")
            .progress_chars("=> "),
    );
    bar.set_message(what.to_string());
    bar
}

/// "0.1.0 (commit 1a2b3c4d5e6f)": the version, and the git commit when built from a checkout.
pub fn version_string() -> String {
    match option_env!("FAMJOCO_GIT_COMMIT") {
        Some(c) => format!("{} (commit {c})", env!("CARGO_PKG_VERSION")),
        None => env!("CARGO_PKG_VERSION").to_string(),
    }
}
