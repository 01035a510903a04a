//! The workspace's one build script, shared by the crates that touch native libraries
//! (`build = "../../build.rs"`); what it does depends on the crate it builds:
//! - `famjoco-sim`: generate the MuJoCo bindings from Debian's `libmujoco-dev` headers
//!   (bindgen) and link `libmujoco`;
//! - `famjoco-agents` and `famjoco` (they link libtorch through tch): write libtorch's
//!   directory as RUNPATH into their binaries and tests, so nobody needs LD_LIBRARY_PATH.
use std::env;
use std::path::{Path, PathBuf};

const HEADER: &str = "/usr/include/mujoco/mujoco.h";

fn main() {
    // No `rerun-if-changed=build.rs`: cargo reruns a build script whenever the script
    // itself is rebuilt, and a relative path would name a missing file in the member
    // crates (making cargo rerun the script, and rebuild the crate, every time).
    match env::var("CARGO_PKG_NAME").as_deref() {
        Ok("famjoco-sim") => mujoco_bindings(),
        Ok("famjoco") => {
            git_commit();
            libtorch_runpath()
        }
        _ => libtorch_runpath(),
    }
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

fn mujoco_bindings() {
    println!("cargo:rerun-if-changed={HEADER}");
    if !Path::new(HEADER).exists() {
        panic!(
            "{HEADER} not found: install MuJoCo 2.2 with `apt-get install libmujoco-dev clang libclang-dev` \
             (the README's setup command does this)"
        );
    }
    println!("cargo:rustc-link-lib=dylib=mujoco");
    // The allowlist keeps math.h's constants (FP_NAN, …) out: without it they collide.
    let bindings = bindgen::Builder::default()
        .header(HEADER)
        .clang_arg("-I/usr/include")
        .allowlist_function("mj.*")
        .allowlist_type("mj.*")
        .allowlist_var("mj.*")
        .prepend_enum_name(false)
        .layout_tests(false)
        .derive_default(true)
        .generate()
        .expect("bindgen failed on mujoco.h");
    let out = PathBuf::from(env::var("OUT_DIR").unwrap()).join("mujoco_bindings.rs");
    bindings.write_to_file(out).expect("write bindings");
}

/// torch-sys links libtorch but sets no RUNPATH; it exports its directory to direct
/// dependents as DEP_TCH_LIBTORCH_LIB (its `links = "tch"`).
fn libtorch_runpath() {
    println!("cargo:rerun-if-env-changed=DEP_TCH_LIBTORCH_LIB");
    println!("cargo::rustc-check-cfg=cfg(famjoco_cuda)");
    println!("cargo:rerun-if-env-changed=FAMJOCO_CUDA");
    let Ok(dir) = env::var("DEP_TCH_LIBTORCH_LIB") else {
        panic!(
            "torch-sys did not report its libtorch directory: build through scripts/setup.sh \
             (LIBTORCH_USE_PYTORCH=1 with the project's .venv active)"
        )
    };
    println!("cargo:rustc-link-arg=-Wl,-rpath,{dir}");
    // The libtorch version, for provenance (nightly history): PyTorch's `torch/version.py`
    // next to `torch/lib`.
    let version_py = Path::new(&dir).join("../version.py");
    println!("cargo:rerun-if-changed={}", version_py.display());
    if let Ok(text) = std::fs::read_to_string(&version_py) {
        if let Some(v) = text.lines().find_map(|l| l.strip_prefix("__version__ = ")) {
            println!("cargo:rustc-env=FAMJOCO_LIBTORCH_VERSION={}", v.trim().trim_matches('\''));
        }
    }
    // torch-sys asks for libtorch_cuda, but the linker drops it as unused, so CUDA would
    // never be available. Keep it where a GPU can use it: an NVIDIA driver on the build
    // machine, or FAMJOCO_CUDA=1. On CPU-only machines it stays out (it costs ~0.2 s and
    // ~400 MB of mappings at every job start).
    let wanted = match env::var("FAMJOCO_CUDA").as_deref() {
        Ok("1") => true,
        Ok("0") => false,
        _ => Path::new("/proc/driver/nvidia/version").exists(),
    };
    if wanted && Path::new(&dir).join("libtorch_cuda.so").exists() {
        println!("cargo:rustc-link-arg=-Wl,--no-as-needed,-ltorch_cuda,--as-needed");
        println!("cargo:rustc-cfg=famjoco_cuda");
    }
}
