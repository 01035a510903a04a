//! What every training loop shares: its inputs ([`TrainSpec`]), what it reports
//! ([`Observer`]), what it leaves ([`Trained`]), and the [`Driver`] that runs its
//! checkpoint bookkeeping, so that each algorithm's file holds only its own math.
//!
//! A training loop keeps its state in one struct that implements [`Resumable`]; it
//! calls [`Driver::start`] once (which restores that state and the environment from a
//! checkpoint, if the job has one, and says where to start) and [`Driver::boundary`]
//! wherever it can stop and resume (which saves a checkpoint when the observer asks,
//! and ends training with [`AgentError::Checkpointed`] when a signal asked for a stop).

use crate::checkpoint::{Boundary, Checkpoint, CheckpointError};
use crate::policy::Policy;
use crate::AgentError;
use famjoco_sim::rng::SeededRng;
use famjoco_sim::tasks::Env;

/// Receives what training produces, for the progress bar and recordings.
pub trait Observer {
    /// Environment steps taken so far.
    fn steps(&mut self, _done: u64) {}
    /// A training episode ended at `step` with return `ret`.
    fn episode(&mut self, _step: u64, _ret: f64, _len: usize) {}
    /// Named scalars (losses, temperature, KL, …) at `step`.
    fn scalars(&mut self, _step: u64, _values: &[(&'static str, f64)]) {}
    /// Training reached a point where it can stop and resume (every env-step of SAC,
    /// TD3 and DQN; before each rollout of PPO and TRPO; before each iteration of ARS),
    /// after `step` env-steps: whether to save a checkpoint here.
    fn boundary(&mut self, _step: u64) -> Boundary {
        Boundary::Continue
    }
    /// The checkpoint asked for; an error ends training.
    fn checkpoint(&mut self, _ck: Checkpoint) -> Result<(), AgentError> {
        Ok(())
    }
}

/// An observer that ignores everything.
pub struct Quiet;
impl Observer for Quiet {}

/// What training leaves behind.
pub struct Trained {
    /// The deterministic policy, as evaluated and saved.
    pub policy: Policy,
    /// Every network's parameters (actor, critics, targets, temperature), for saving.
    pub state: Vec<(String, tch::Tensor)>,
    pub episodes: usize,
    pub env_steps: u64,
    pub updates: u64,
}

/// Where and how to train.
#[derive(Debug, Clone, Copy)]
pub struct TrainSpec {
    pub steps: u64,
    pub seed: u64,
    pub device: tch::Device,
}

/// A training loop's state that a checkpoint carries (the environment is the
/// driver's): each algorithm saves and loads its own parts under its own names.
pub trait Resumable {
    fn save(&self, ck: &mut Checkpoint);
    fn load(&mut self, ck: &Checkpoint) -> Result<(), CheckpointError>;
}

/// What every loop carries besides its networks: the current observation (empty for
/// the on-policy methods, whose collector keeps it), its generator, and the episode
/// and update counts. Saved as `loop/*`.
pub struct Loop {
    pub obs: Vec<f32>,
    pub rng: SeededRng,
    pub episodes: usize,
    pub updates: u64,
}

impl Loop {
    /// A loop whose generator is seeded with `seed` and whose observation has `obs_dim` values.
    pub fn new(seed: u64, obs_dim: usize) -> Loop {
        use rand::SeedableRng;
        Loop { obs: vec![0.0; obs_dim], rng: SeededRng::seed_from_u64(seed), episodes: 0, updates: 0 }
    }
}

impl Resumable for Loop {
    fn save(&self, ck: &mut Checkpoint) {
        ck.put_f32s("loop/obs", &self.obs);
        ck.put_rng("loop/rng", &self.rng);
        ck.put("loop/episodes", &self.episodes);
        ck.put("loop/updates", &self.updates);
    }
    fn load(&mut self, ck: &Checkpoint) -> Result<(), CheckpointError> {
        let saved = ck.f32s("loop/obs")?;
        if saved.len() != self.obs.len() {
            return Err(CheckpointError::Mismatch {
                name: "loop/obs".into(),
                msg: format!("{} values saved, the task observes {}", saved.len(), self.obs.len()),
            });
        }
        self.obs.copy_from_slice(saved);
        (self.rng, self.episodes, self.updates) = (ck.rng("loop/rng")?, ck.get("loop/episodes")?, ck.get("loop/updates")?);
        Ok(())
    }
}

/// Runs a training loop's checkpoints: see the module documentation.
pub struct Driver<'a> {
    pub spec: TrainSpec,
    method: &'static str,
    from: Option<Checkpoint>,
    observer: &'a mut dyn Observer,
}

impl<'a> Driver<'a> {
    pub fn new(method: &'static str, spec: TrainSpec, from: Option<Checkpoint>, observer: &'a mut dyn Observer) -> Driver<'a> {
        Driver { spec, method, from, observer }
    }

    /// Restore `state` and `env` from the job's checkpoint, if it has one (dropping it:
    /// a replay buffer's is ≈ 100 MB); the env-step training starts from.
    pub fn start(&mut self, state: &mut dyn Resumable, env: &mut Env) -> Result<u64, AgentError> {
        let Some(ck) = self.from.take() else { return Ok(0) };
        state.load(&ck)?;
        ck.load_env(env)?;
        Ok(ck.step)
    }

    /// A boundary after `step` env-steps where training can stop and resume: if the
    /// observer wants a checkpoint, build it (only then) and hand it over; if a stop
    /// was asked for, end training with [`AgentError::Checkpointed`].
    pub fn boundary(&mut self, step: u64, state: &dyn Resumable, env: &Env) -> Result<(), AgentError> {
        match self.observer.boundary(step) {
            Boundary::Continue => Ok(()),
            b => {
                let mut ck = Checkpoint::new(self.method, step);
                state.save(&mut ck);
                ck.put_env(env);
                self.observer.checkpoint(ck)?;
                if b == Boundary::SaveAndStop {
                    return Err(AgentError::Checkpointed { step });
                }
                Ok(())
            }
        }
    }

    /// Where training reports its steps, episodes and statistics.
    pub fn observer(&mut self) -> &mut dyn Observer {
        &mut *self.observer
    }
}

/// Fail with `Diverged` when an observation left the finite numbers.
pub fn check_obs(obs: &[f32], step: u64) -> Result<(), AgentError> {
    if obs.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(AgentError::Diverged(format!("the environment returned a non-finite observation at step {step}")))
    }
}
