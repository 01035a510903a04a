//! The job spec an external method's command reads (`jobs/KEY/command-spec.json`,
//! its path in `{spec}` and `$FAMJOCO_SPEC`): everything about its point MDP, its seed
//! and budget, and where to leave its policy. Versioned ([`COMMAND_SPEC_VERSION`]);
//! every field is documented in `docs/src/external.md`. All paths are absolute.

use crate::results::external::{ExternalMethod, PolicyForm, COMMAND_SPEC_VERSION};
use crate::run::job::Loaded;
use crate::tasks::ActionSpace;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::PathBuf;

#[derive(Debug, Serialize)]
pub struct CommandSpec {
    pub famjoco_spec: u32,
    pub famjoco_version: &'static str,
    pub method: String,
    pub family: String,
    /// The results directory's copy of the family file (`famjoco.make_from_spec` builds
    /// the point's environment from it).
    pub family_file: PathBuf,
    pub task: &'static str,
    pub point: usize,
    /// Feature name → value, and the values in the family's feature order.
    pub context: BTreeMap<String, f64>,
    pub context_vector: Vec<f64>,
    /// The point's MJCF, compiled and verified by famjoco (the model it is evaluated on).
    pub mjcf: PathBuf,
    pub observation_dim: usize,
    pub action_space: Actions,
    pub episode_steps: usize,
    pub frame_skip: usize,
    /// The seed index (`--seeds`) and the seed of the job's streams under its scheme.
    pub seed: u64,
    pub stream_seed: u64,
    pub seed_scheme: &'static str,
    /// The training budget in environment steps.
    pub steps: u64,
    /// famjoco's evaluation of what the command leaves (not the command's to do).
    pub eval_episodes: usize,
    /// The method's `--hyper` table and `--set` values, as written.
    pub hyper: serde_json::Value,
    pub threads: usize,
    pub device: String,
    /// Where the command writes: its policy, its own checkpoints, anything else.
    pub out_dir: PathBuf,
    pub job_dir: PathBuf,
    pub policy: PolicyOut,
    /// This call's number (1 = first) and whether an earlier call checkpointed.
    pub call: u32,
    pub resume: bool,
    pub checkpoint_signal: bool,
    /// How to build the point's environment from Python (the `famjoco` package).
    pub python_env: String,
}

/// The point's action space.
#[derive(Debug, Serialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum Actions {
    /// `dim` numbers; the task clips each to `[low, high]` (the actuators' ranges).
    Continuous { dim: usize, low: Vec<f64>, high: Vec<f64> },
    /// One index in `0..n`.
    Discrete { n: usize },
}

/// What famjoco evaluates when the command exits 0.
#[derive(Debug, Serialize)]
pub struct PolicyOut {
    pub form: PolicyForm,
    /// The TorchScript file to write (form `torchscript`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub path: Option<PathBuf>,
}

fn absolute(p: &std::path::Path) -> PathBuf {
    std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf())
}

impl CommandSpec {
    pub fn new(j: &Loaded, ext: &ExternalMethod, env: &crate::tasks::Env, call: u32) -> CommandSpec {
        let (s, f, key) = (&j.spec, &j.family, j.spec.key());
        let (low, high) = env.action_bounds();
        let action_space = match env.action_space() {
            ActionSpace::Discrete { n } => Actions::Discrete { n },
            ActionSpace::Continuous { dim } => Actions::Continuous { dim, low: low.to_vec(), high: high.to_vec() },
        };
        let path = (ext.policy == PolicyForm::Torchscript).then(|| absolute(&j.layout.job_torchscript_policy(&key)));
        CommandSpec {
            famjoco_spec: COMMAND_SPEC_VERSION,
            famjoco_version: env!("CARGO_PKG_VERSION"),
            method: s.method.to_string(),
            family: f.name.clone(),
            family_file: absolute(&s.family_file),
            task: f.task.name(),
            point: s.point,
            context: f.features.iter().map(|x| x.name.clone()).zip(j.point.context.iter().copied()).collect(),
            context_vector: j.point.context.clone(),
            mjcf: absolute(&j.layout.job_point_model(&key)),
            observation_dim: env.obs_dim(),
            action_space,
            episode_steps: env.episode_steps(),
            frame_skip: env.frame_skip(),
            seed: s.seed,
            stream_seed: s.stream_seed(),
            seed_scheme: s.settings.seed_scheme.name(),
            steps: s.settings.steps,
            eval_episodes: s.settings.eval_episodes,
            hyper: s.settings.hyper.clone(),
            threads: s.threads,
            device: s.device.to_string(),
            out_dir: absolute(&j.layout.job_command_out(&key)),
            job_dir: absolute(&j.layout.job_dir(&key)),
            policy: PolicyOut { form: ext.policy, path },
            call,
            resume: call > 1,
            checkpoint_signal: ext.checkpoint_signal,
            python_env: format!(
                "import famjoco; env = famjoco.make_from_spec({:?})",
                absolute(&j.layout.job_command_spec(&key)).display().to_string()
            ),
        }
    }
}
