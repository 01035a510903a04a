//! The agents' one error type.

/// What can stop training or loading a policy.
#[derive(Debug, thiserror::Error)]
pub enum AgentError {
    /// A device this build or machine does not have.
    #[error("{0}")]
    Device(String),
    /// A name that is no registered method (the names are the registry's).
    #[error("unknown method `{name}` (known: {known})")]
    UnknownMethod { name: String, known: String },
    /// A hyper-parameter file or `--set` override that does not fit the method.
    #[error("{source_name}: {msg}")]
    Config { source_name: String, msg: String },
    /// NaN or inf in a loss, a network output or the environment.
    #[error("{0}")]
    Diverged(String),
    #[error(transparent)]
    Policy(#[from] famjoco_sim::policy::PolicyError),
    /// A method that cannot act in the task's action space (SAC/TD3 on discrete
    /// actions, DQN on continuous ones).
    #[error("method `{method}` needs {needs} actions; task `{task}` has {has} (use {instead})")]
    ActionSpace { method: String, task: &'static str, needs: &'static str, has: String, instead: String },
    #[error("torch: {0}")]
    Torch(#[from] tch::TchError),
    /// Training saved a checkpoint and stopped as asked (a signal): not finished.
    #[error("training stopped after a checkpoint at env-step {step}")]
    Checkpointed { step: u64 },
    /// A task that cannot make the environments a method asks for (`n_envs`).
    #[error("{0}")]
    Task(#[from] famjoco_sim::tasks::TaskError),
    /// A checkpoint that does not fit the job resuming from it.
    #[error("cannot resume from the checkpoint: {0}")]
    Resume(String),
}

impl AgentError {
    /// Whether the error is in the user's input (exit status 2): a method name or
    /// hyper-parameters; a divergence, a damaged policy file or torch are not.
    pub fn is_usage(&self) -> bool {
        matches!(
            self,
            AgentError::UnknownMethod { .. } | AgentError::Config { .. } | AgentError::Device(_) | AgentError::ActionSpace { .. }
        )
    }
}
