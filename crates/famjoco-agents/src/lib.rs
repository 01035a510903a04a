//! Deep-RL agents on libtorch, one readable file per algorithm in the CleanRL manner:
//! [`sac`], [`td3`], [`ppo`], [`trpo`], [`dqn`], and [`ars`] (no torch: a linear
//! policy). Each file starts with its documented hyper-parameter struct, then its
//! networks, its update, and its training loop, and implements
//! [`registry::Algorithm`]; the list below is the method registry.
//!
//! Shared parts: [`training`] (what a loop reports and leaves, and the [`Driver`] of
//! its checkpoints), [`nets`] (MLPs, SAC's and TD3's twin Q, Adam, polyak averaging,
//! finiteness checks), [`actor_critic`] (PPO's and TRPO's policy, value and
//! advantages), [`buffer`] (replay with termination vs truncation), [`rollout`]
//! (on-policy storage, the host-side collector, GAE), [`normalize`] (running
//! observation / reward statistics), [`policy`] (the trained, deterministic policy as
//! saved with every job and evaluated without torch), [`checkpoint`] (the
//! mid-training checkpoint container), [`param`] (one error per bad hyper-parameter).

pub mod actor_critic;
pub mod buffer;
pub mod checkpoint;
pub mod device;
mod error;
pub mod nets;
pub mod normalize;
pub mod param;
pub mod policy;
pub mod preset;
pub mod registry;
pub mod rollout;
pub mod training;

pub use error::AgentError;
pub use registry::{check_action_space, Algorithm};
pub use training::{Driver, Observer, Quiet, TrainSpec, Trained};

/// Declares the algorithm modules and derives the registry from them: the typed
/// hyper-parameters [`Hyper`] (one variant per algorithm, holding its `Config`) and
/// [`ALGORITHMS`], in the order given (the order the command line lists them).
macro_rules! algorithms {
    ($($module:ident :: $alg:ident),* $(,)?) => {
        $(pub mod $module;)*

        /// The hyper-parameters of one method: its algorithm's `Config`, checked when
        /// made by [`Hyper::resolve`] or [`Hyper::from_json`].
        #[derive(Debug, Clone, PartialEq)]
        pub enum Hyper {
            $($alg(<$module::$alg as Algorithm>::Config),)*
        }

        /// Every built-in method, in the order the command line lists them.
        pub static ALGORITHMS: &[registry::Entry] = &[$(registry::Entry::of::<$module::$alg>(),)*];

        $(impl From<<$module::$alg as Algorithm>::Config> for Hyper {
            fn from(c: <$module::$alg as Algorithm>::Config) -> Hyper {
                Hyper::$alg(c)
            }
        })*

        impl Hyper {
            /// The method's name.
            pub fn name(&self) -> &'static str {
                match self {
                    $(Hyper::$alg(_) => <$module::$alg as Algorithm>::NAME,)*
                }
            }

            /// Apply `v` to this method's algorithm and config.
            pub fn visit<V: registry::Visit>(&self, v: V) -> V::Out {
                match self {
                    $(Hyper::$alg(c) => v.visit::<$module::$alg>(Some(c)),)*
                }
            }

            /// Apply `v` to method `name`'s algorithm (no config yet).
            pub fn by_name<V: registry::Visit>(name: &str, v: V) -> Result<V::Out, AgentError> {
                $(if name == <$module::$alg as Algorithm>::NAME {
                    return Ok(v.visit::<$module::$alg>(None));
                })*
                Err(registry::entry(name).expect_err("an unregistered name"))
            }
        }
    };
}

algorithms! {
    sac::Sac,
    td3::Td3,
    ppo::Ppo,
    trpo::Trpo,
    dqn::Dqn,
    ars::Ars,
}
