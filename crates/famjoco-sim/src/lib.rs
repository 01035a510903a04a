//! Simulation: native MuJoCo stepping the point MDPs of a family.
//!
//! - [`mujoco`]: the MuJoCo FFI (all `unsafe` of famjoco lives there).
//! - [`point_model`]: one verified compiled model per point MDP.
//! - [`tasks`]: observation, action, reward and task metrics per task.
//! - [`evaluate`]: evaluation episodes and scores.
//! - [`policy`]: a trained policy as a job saves it, acting without libtorch.
//! - [`oracle`]: model-based controllers that prove each point solvable.
//! - [`rng`]: the seeded generator whose state checkpoints save.

pub mod evaluate;
#[allow(unsafe_code)] // the FFI: every block carries its SAFETY comment
pub mod mujoco;
pub mod oracle;
pub mod point_model;
pub mod policy;
pub mod rng;
pub mod tasks;
pub use famjoco_family::TaskKind;
