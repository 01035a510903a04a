//! What a build script of a crate that links libtorch (through tch) must do, in one
//! place: `famjoco-agents`' (for its tests) and the `famjoco` binary's.
//!
//! - Write libtorch's directory into the RUNPATH of the crate's binaries and tests, so
//!   nobody needs `LD_LIBRARY_PATH`. torch-sys links libtorch but sets no RUNPATH; it
//!   exports its directory to direct dependents as `DEP_TCH_LIBTORCH_LIB` (its
//!   `links = "tch"`), so the crate must depend on torch-sys directly.
//! - Link libtorch_cuda where a GPU can use it (an NVIDIA driver on the build machine,
//!   or `FAMJOCO_CUDA=1`) and set `cfg(famjoco_cuda)`; on CPU-only machines it stays out
//!   (it costs ~0.2 s and ~400 MB of mappings at every job start).
//! - Export libtorch's version as `FAMJOCO_LIBTORCH_VERSION`, for provenance.

use std::env;
use std::path::Path;

/// Emit the RUNPATH, the CUDA link and cfg, and the version (see the crate docs).
pub fn libtorch() {
    println!("cargo:rerun-if-env-changed=DEP_TCH_LIBTORCH_LIB");
    println!("cargo::rustc-check-cfg=cfg(famjoco_cuda)");
    println!("cargo:rerun-if-env-changed=FAMJOCO_CUDA");
    let Ok(dir) = env::var("DEP_TCH_LIBTORCH_LIB") else {
        panic!(
            "torch-sys did not report its libtorch directory: build through scripts/setup.sh \
             (LIBTORCH_USE_PYTORCH set, with the project's .venv active)"
        )
    };
    println!("cargo:rustc-link-arg=-Wl,-rpath,{dir}");
    // PyTorch's `torch/version.py` lies next to `torch/lib`.
    let version_py = Path::new(&dir).join("../version.py");
    println!("cargo:rerun-if-changed={}", version_py.display());
    if let Ok(text) = std::fs::read_to_string(&version_py) {
        if let Some(v) = text.lines().find_map(|l| l.strip_prefix("__version__ = ")) {
            println!("cargo:rustc-env=FAMJOCO_LIBTORCH_VERSION={}", v.trim().trim_matches('\''));
        }
    }
    // torch-sys asks for libtorch_cuda, but the linker drops it as unused, so CUDA would
    // never be available without this.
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
