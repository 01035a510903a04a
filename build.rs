//! Generates the MuJoCo bindings from Debian's `libmujoco-dev` headers and links `libmujoco`.
use std::env;
use std::path::PathBuf;

const HEADER: &str = "/usr/include/mujoco/mujoco.h";

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-changed={HEADER}");
    if !std::path::Path::new(HEADER).exists() {
        panic!(
            "{HEADER} not found: install MuJoCo 2.2 with `apt-get install libmujoco-dev clang libclang-dev` \
             (the README's setup command does this)"
        );
    }
    println!("cargo:rustc-link-lib=dylib=mujoco");

    // torch-sys links libtorch but sets no RUNPATH: carry it in our binaries so
    // users never need LD_LIBRARY_PATH. torch-sys exports the directory to direct
    // dependents as DEP_TCH_LIBTORCH_LIB (its `links = "tch"`).
    println!("cargo:rerun-if-env-changed=DEP_TCH_LIBTORCH_LIB");
    println!("cargo::rustc-check-cfg=cfg(famjoco_cuda)");
    println!("cargo:rerun-if-env-changed=FAMJOCO_CUDA");
    match env::var("DEP_TCH_LIBTORCH_LIB") {
        Ok(dir) => {
            println!("cargo:rustc-link-arg=-Wl,-rpath,{dir}");
            // torch-sys asks for libtorch_cuda, but the linker drops it as unused, so
            // CUDA would never be available. Keep it where a GPU can use it: an NVIDIA
            // driver on the build machine, or FAMJOCO_CUDA=1. On CPU-only machines it
            // stays out (it costs ~0.2 s and ~400 MB of mappings at every job start).
            let wanted = match env::var("FAMJOCO_CUDA").as_deref() {
                Ok("1") => true,
                Ok("0") => false,
                _ => std::path::Path::new("/proc/driver/nvidia/version").exists(),
            };
            if wanted && std::path::Path::new(&dir).join("libtorch_cuda.so").exists() {
                println!("cargo:rustc-link-arg=-Wl,--no-as-needed,-ltorch_cuda,--as-needed");
                println!("cargo:rustc-cfg=famjoco_cuda");
            }
        }
        Err(_) => panic!(
            "torch-sys did not report its libtorch directory: build through scripts/setup.sh \
             (LIBTORCH_USE_PYTORCH=1 with the project's .venv active)"
        ),
    }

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
