//! The job process's numeric code paths (see `famjoco_results::Numerics`): in
//! `reproducible` mode famjoco pins, before any numeric library runs, every path that
//! varies with the CPU to one every x86-64-v3 CPU (AVX2 and FMA) has; and the
//! provenance every record carries (the build, the libraries, the CPU, the modes).
//!
//! What is pinned, and why:
//! - `MKL_CBWR=AVX2`: libtorch's CPU BLAS (MKL) in its conditional-numerical-
//!   reproducibility mode on its AVX2 branch (fixed kernels, deterministic reductions);
//!   unpinned, MKL dispatches on the CPU and the same seed trains differently on
//!   different machines (measured: TRPO on half_cheetah, 100k steps, 2 394 unpinned
//!   against 1 751 pinned on one AMD EPYC);
//! - `ATEN_CPU_CAPABILITY=avx2`: ATen's own vectorized kernels (elementwise math,
//!   reductions) on their AVX2 variants, not AVX-512 where the CPU has it;
//! - `DNNL_MAX_CPU_ISA=AVX2`: oneDNN, likewise.
//!
//! Not pinned because nothing varies: MuJoCo (Debian's build uses no instruction beyond
//! SSE2 and no run-time dispatch), famjoco's own host-side code (compiled for baseline
//! x86-64), libm (glibc picks its FMA variants on every x86-64-v3 CPU alike), and
//! threading (one torch thread per job unless `--threads`, and no inter-op threads).

use crate::results::{Numerics, NumericsRecord, Provenance};

/// The variables `reproducible` mode sets, and their values.
pub const PINNED: [(&str, &str); 3] = [("MKL_CBWR", "AVX2"), ("ATEN_CPU_CAPABILITY", "avx2"), ("DNNL_MAX_CPU_ISA", "AVX2")];

/// Set the job process's numeric modes; call before anything touches libtorch (the
/// libraries read these variables when first used) and before any other thread runs.
pub fn apply(mode: Numerics) {
    if mode == Numerics::Reproducible {
        for (k, v) in PINNED {
            // Safe here: the job process is single-threaded until training starts, and
            // no library has read its environment yet.
            std::env::set_var(k, v);
        }
    }
}

/// The numeric modes in effect in this process.
pub fn record(mode: Numerics) -> NumericsRecord {
    let env = PINNED.iter().filter_map(|(k, _)| std::env::var(k).ok().map(|v| (k.to_string(), v))).collect();
    let (_, features) = crate::results::provenance::cpu();
    let honoured = features.iter().any(|f| f == "avx2") && features.iter().any(|f| f == "fma");
    NumericsRecord { mode, env, honoured }
}

/// Where and with what this process runs.
pub fn provenance(mode: Option<Numerics>) -> Provenance {
    let (cpu, cpu_features) = crate::results::provenance::cpu();
    Provenance {
        famjoco: env!("CARGO_PKG_VERSION").to_string(),
        commit: option_env!("FAMJOCO_GIT_COMMIT").map(str::to_string),
        mujoco: crate::mujoco::version(),
        mujoco_source: Some("Debian libmujoco-dev (linked at build time)".into()),
        libtorch: option_env!("FAMJOCO_LIBTORCH_VERSION").map(str::to_string),
        cpu,
        cores: std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
        host: crate::results::provenance::host(),
        cpu_features,
        numerics: mode.map(record),
    }
}

/// A warning when the CPU lacks what the pinned paths need (the job still runs).
pub fn warning(r: &NumericsRecord) -> Option<String> {
    (r.mode == Numerics::Reproducible && !r.honoured).then(|| {
        "this CPU lacks AVX2 or FMA: the pinned numeric paths fall back to what it has, so this job's numbers are this machine's own (x86-64-v3 CPUs reproduce each other)".to_string()
    })
}
