//! The rerun SDK as famjoco uses it, in one place: recording streams from `re_sdk`, the
//! archetypes, components and blueprint types from `re_sdk_types`, columns and chunks
//! from `re_chunk`, the `.rrd` codec from `re_log_encoding` — the crates the `rerun`
//! crate re-exports, without its server, authentication and chunk-store layers (see
//! `Cargo.toml`). The names are the `rerun` crate's.

pub use re_sdk::{blueprint, RecordingStream, RecordingStreamBuilder, RecordingStreamResult};
pub use re_sdk_types::archetypes::*;
pub use re_sdk_types::components::{Color, MarkerShape};
pub use re_sdk_types::datatypes::Quaternion;
pub use re_sdk_types::{AsComponents, SerializedComponentBatch};

/// Logging in columns, and the chunks a recording is made of.
pub mod log {
    pub use re_chunk::{Chunk, TimeColumn};
}

/// The SDK's own crates, where famjoco reaches below the surface.
pub mod external {
    pub use {re_log_encoding, re_log_types, re_sdk_types};
}
