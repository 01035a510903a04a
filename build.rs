//! The `famjoco` binary's build script: libtorch's RUNPATH (see `famjoco-build`), and
//! the checkout's commit for provenance.
use std::env;
use std::path::Path;

fn main() {
    // No `rerun-if-changed=build.rs`: cargo reruns a build script whenever the script
    // itself is rebuilt.
    git_commit();
    famjoco_build::libtorch();
}

/// `FAMJOCO_GIT_COMMIT`: the checkout's commit (with `-dirty` for local changes), for
/// provenance (anchors, records); unset when not built from a git checkout.
fn git_commit() {
    let root = Path::new(&env::var("CARGO_MANIFEST_DIR").unwrap_or_default()).to_path_buf();
    let git = |args: &[&str]| std::process::Command::new("git").args(args).current_dir(&root).output().ok().filter(|o| o.status.success());
    if let Some(head) = git(&["rev-parse", "--short=12", "HEAD"]) {
        let mut commit = String::from_utf8_lossy(&head.stdout).trim().to_string();
        if git(&["diff", "--quiet", "HEAD"]).is_none() {
            commit.push_str("-dirty");
        }
        println!("cargo:rustc-env=FAMJOCO_GIT_COMMIT={commit}");
    }
    // Rerun when HEAD moves or the index changes (a commit, a checkout).
    for f in [".git/HEAD", ".git/index"] {
        if root.join(f).exists() {
            println!("cargo:rerun-if-changed={}", root.join(f).display());
        }
    }
}
