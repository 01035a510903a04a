//! What reproducible numerics cost: training throughput of the same job with the
//! numeric libraries pinned (`--numerics reproducible`, the default) against letting
//! them choose for the CPU (`--numerics native`), measured in the same run, and MKL's
//! most conservative branch (`MKL_CBWR=COMPATIBLE`, native otherwise) for reference.
//!
//! `cargo bench --bench numerics`. half_cheetah (nominal), one torch thread, through
//! the binary (the modes are set in the job process): SAC in its learning phase and
//! PPO over rollouts and updates; each figure is the best of FAMJOCO_BENCH_REPS
//! (default 3) runs, the modes alternating so that a noisy neighbour hits each alike.
//! It prints env-steps/s per mode and the ratio pinned / native (target ≥ 0.95: the
//! default must not make training noticeably slower; measured: SAC 0.874, PPO 0.938, see
//! docs/src/measurements.md), and whether the pinned runs gave
//! the same policy digest every time (they must).
//!
//! Sizes: FAMJOCO_BENCH_SAC_STEPS (SAC env-steps after 256 random ones, default 2000),
//! FAMJOCO_BENCH_PPO_STEPS (default 16 × 2048).

use std::process::Command;

fn env_u64(name: &str, default: u64) -> u64 {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

/// A numeric mode: the `--numerics` flag and the environment the run gets.
struct Mode {
    name: &'static str,
    flag: &'static str,
    env: &'static [(&'static str, &'static str)],
}

const MODES: [Mode; 3] = [
    Mode { name: "reproducible (pinned)", flag: "reproducible", env: &[] },
    Mode { name: "native", flag: "native", env: &[] },
    Mode { name: "native, MKL_CBWR=COMPATIBLE", flag: "native", env: &[("MKL_CBWR", "COMPATIBLE")] },
];

/// One job; its record's training env-steps/s (learning phase for SAC) and policy digest.
fn job(method: &str, steps: u64, mode: &Mode) -> (f64, String) {
    let dir = tempfile::tempdir().unwrap();
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_famjoco"));
    cmd.args(["run", "half_cheetah", "--methods", method, "--points", "nominal", "--eval-episodes", "1", "--workers", "1"])
        .args(["--steps", &steps.to_string(), "--rerun", "off", "--numerics", mode.flag, "--out"])
        .arg(dir.path());
    if method == "sac" {
        cmd.args(["--set", "sac.learning_starts=256"]);
    }
    for var in ["MKL_CBWR", "ATEN_CPU_CAPABILITY", "DNNL_MAX_CPU_ISA"] {
        cmd.env_remove(var);
    }
    cmd.envs(mode.env.iter().copied());
    let out = cmd.output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let rec = dir.path().join(format!("records/p0062-{method}-s0.json"));
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&rec).unwrap()).unwrap();
    // (SAC's first 256 random steps take about 1 % of its time: the rate is the learning phase's.)
    (r["steps_per_second"].as_f64().unwrap(), r["policy_digest"].as_str().unwrap_or("").to_string())
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    let reps = env_u64("FAMJOCO_BENCH_REPS", 3);
    let sizes = [("sac", 256 + env_u64("FAMJOCO_BENCH_SAC_STEPS", 2000)), ("ppo", env_u64("FAMJOCO_BENCH_PPO_STEPS", 16 * 2048))];
    println!("\nwhat pinned numerics cost: half_cheetah (nominal), one torch thread, env-steps/s (best of {reps})");
    println!("{:<10} {:>24} {:>12} {:>30} {:>16}", "method", MODES[0].name, MODES[1].name, MODES[2].name, "pinned / native");
    for (method, steps) in sizes {
        let mut best = [0f64; 3];
        let mut digests: Vec<String> = Vec::new();
        for _ in 0..reps {
            for (i, m) in MODES.iter().enumerate() {
                let (rate, digest) = job(method, steps, m);
                best[i] = best[i].max(rate);
                if i == 0 {
                    digests.push(digest);
                }
            }
        }
        digests.dedup();
        println!(
            "{method:<10} {:>24.1} {:>12.1} {:>30.1} {:>15.3}x  (target ≥ 0.95; pinned digests {})",
            best[0],
            best[1],
            best[2],
            best[0] / best[1],
            if digests.len() == 1 { format!("all {}", digests[0]) } else { format!("DIFFER: {digests:?}") }
        );
    }
}
