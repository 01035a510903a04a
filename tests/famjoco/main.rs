//! The integration tests, in one test binary (one link of the whole program, not one per
//! file): each module drives the `famjoco` binary as a user would and pins its messages.

mod common;

mod aggregate;
mod calibrate;
mod checkpoint;
mod cli;
mod docs;
mod every_point;
mod external;
mod hardening;
mod learning;
mod nightly;
mod numerics;
#[cfg(feature = "rerun")]
mod recording;
mod run;
mod slurm;
