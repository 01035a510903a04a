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
