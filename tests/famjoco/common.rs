//! What every integration test uses: the binary, the repository's files, and the
//! pinned-error check.
#![allow(dead_code)] // each test module uses some of these

pub use assert_cmd::Command;
pub use predicates::prelude::*;
pub use std::path::{Path, PathBuf};

/// The `famjoco` binary of this build.
pub fn famjoco() -> Command {
    Command::cargo_bin("famjoco").unwrap()
}

/// A file of the repository.
pub fn repo(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// A test fixture (`tests/fixtures/NAME`).
pub fn fixture(name: &str) -> PathBuf {
    repo("tests/fixtures").join(name)
}

/// The stdout of a successful command.
pub fn stdout(args: &[&str]) -> String {
    String::from_utf8(famjoco().args(args).assert().success().get_output().stdout.clone()).unwrap()
}

/// The command fails on the user's input: exit status 2, nothing on stdout, and `msg`
/// in the error.
pub fn fails_with(args: &[&str], msg: &str) {
    famjoco().args(args).assert().code(2).stdout("").stderr(predicate::str::contains(msg));
}
