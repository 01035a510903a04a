//! libtorch's RUNPATH for this crate's tests and benches (see `famjoco-build`).
fn main() {
    famjoco_build::libtorch();
}
