//! Training throughput against Stable-Baselines3, measured in the same run.
//!
//! `bash scripts/bench_agents.sh` (installs stable-baselines3 into the venv, then runs
//! `cargo bench --bench agents`). On half_cheetah (nominal point), one torch thread:
//! - SAC env-steps/s in the learning phase (after `learning_starts`), famjoco vs SB3
//!   with the same hyper-parameters (target ≥ 1.4×);
//! - PPO env-steps/s over whole rollouts + updates (target ≥ 4×);
//! - family throughput of `famjoco run --workers 2` vs `--workers 1` on four PPO jobs
//!   (target ≥ 1.8×);
//! - the training throughput of a PPO job with `--rerun save` against `--rerun off`
//!   (target: at most 5 % slower).
//!
//! Sizes: FAMJOCO_BENCH_SAC_STEPS (default 3000), FAMJOCO_BENCH_PPO_STEPS (default 3 × 2048),
//! FAMJOCO_BENCH_WORKER_STEPS (steps per job of the workers comparison, default 16 × 2048).

use famjoco::agents::{self, Hyper, Observer, TrainSpec};
use famjoco::family::Family;
use famjoco::point_model::{compile_base, compile_point};
use std::process::Command;
use std::time::Instant;

fn env_u64(name: &str, default: u64) -> u64 {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

/// Starts a clock when training passes `start_at` steps.
struct Clock {
    start_at: u64,
    start: Option<Instant>,
}
impl Observer for Clock {
    fn steps(&mut self, done: u64) {
        if self.start.is_none() && done >= self.start_at {
            self.start = Some(Instant::now());
        }
    }
}

fn famjoco_rate(method: &str, learning_starts: u64, timed: u64) -> f64 {
    let f = Family::shipped("half_cheetah").unwrap();
    let base = compile_base(&f).unwrap();
    let pm = compile_point(&f, &base, f.point("nominal").unwrap()).unwrap();
    let mut env = pm.env(&f, 0).unwrap();
    let (hyper, total, start_at) = match method {
        "sac" => {
            let c = agents::sac::Config { learning_starts, ..Default::default() };
            (Hyper::Sac(c), learning_starts + 1 + timed, learning_starts + 1)
        }
        "ppo" => (Hyper::Ppo(Default::default()), timed, 0),
        _ => unreachable!(),
    };
    let mut clock = Clock { start_at, start: None };
    let t0 = Instant::now();
    hyper.train(&mut env, TrainSpec { steps: total, seed: 0, device: tch::Device::Cpu }, None, &mut clock).unwrap();
    let t = clock.start.unwrap_or(t0).elapsed().as_secs_f64();
    timed as f64 / t
}

fn sb3_rate(method: &str, learning_starts: u64, timed: u64) -> Result<f64, String> {
    let py = std::env::var("FAMJOCO_PYTHON").unwrap_or_else(|_| concat!(env!("CARGO_MANIFEST_DIR"), "/.venv/bin/python").to_string());
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/reference/sb3_baseline.py");
    let out = Command::new(&py)
        .args([script, "--method", method, "--steps", &timed.to_string(), "--learning-starts", &learning_starts.to_string()])
        .env("OMP_NUM_THREADS", "1")
        .output()
        .map_err(|e| format!("cannot run {py}: {e}"))?;
    if !out.status.success() {
        return Err(format!("SB3 baseline failed: {}", String::from_utf8_lossy(&out.stderr).lines().last().unwrap_or("")));
    }
    let line = String::from_utf8_lossy(&out.stdout).lines().last().unwrap_or("").to_string();
    let v: serde_json::Value = serde_json::from_str(&line).map_err(|e| format!("SB3 output `{line}`: {e}"))?;
    v["steps_per_second"].as_f64().ok_or_else(|| "no steps_per_second".into())
}

fn workers_wall(workers: usize, steps: u64) -> f64 {
    let dir = tempfile::tempdir().unwrap();
    let t0 = Instant::now();
    let st = Command::new(env!("CARGO_BIN_EXE_famjoco"))
        .args(["run", "half_cheetah", "--methods", "ppo", "--points", "0,1,2,3", "--steps", &steps.to_string(), "--eval-episodes", "1"])
        .args(["--workers", &workers.to_string(), "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    t0.elapsed().as_secs_f64()
}

/// Training env-steps/s of one PPO job on half_cheetah with `--rerun MODE`.
fn recorded_rate(mode: &str, steps: u64) -> f64 {
    let dir = tempfile::tempdir().unwrap();
    let st = Command::new(env!("CARGO_BIN_EXE_famjoco"))
        .args([
            "run",
            "half_cheetah",
            "--methods",
            "ppo",
            "--points",
            "0",
            "--steps",
            &steps.to_string(),
            "--eval-episodes",
            "1",
            "--workers",
            "1",
            "--rerun",
            mode,
            "--out",
        ])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.path().join("records/p0000-ppo-s0.json")).unwrap()).unwrap();
    r["steps_per_second"].as_f64().unwrap()
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    tch::set_num_threads(1);
    tch::set_num_interop_threads(1);
    let sac_steps = env_u64("FAMJOCO_BENCH_SAC_STEPS", 3000);
    let ppo_steps = env_u64("FAMJOCO_BENCH_PPO_STEPS", 3 * 2048);
    let ls = 1000;

    let ours_sac = famjoco_rate("sac", ls, sac_steps);
    let ours_ppo = famjoco_rate("ppo", 0, ppo_steps);
    let sb3_sac = sb3_rate("sac", ls, sac_steps);
    let sb3_ppo = sb3_rate("ppo", 0, ppo_steps);
    let wsteps = env_u64("FAMJOCO_BENCH_WORKER_STEPS", 16 * 2048);
    // The VM's cores are noisy: best of three, alternating, for each worker count.
    let (mut w1, mut w2) = (f64::INFINITY, f64::INFINITY);
    for _ in 0..3 {
        w1 = w1.min(workers_wall(1, wsteps));
        w2 = w2.min(workers_wall(2, wsteps));
    }

    let (mut on, mut off) = (0f64, 0f64);
    for _ in 0..3 {
        off = off.max(recorded_rate("off", wsteps));
        on = on.max(recorded_rate("save", wsteps));
    }

    println!("\ntraining throughput on half_cheetah (nominal), one torch thread, env-steps/s");
    println!("{:<34} {:>10} {:>10} {:>8} {:>8}", "", "famjoco", "SB3", "ratio", "target");
    for (name, ours, theirs, target) in
        [("SAC (learning phase)", ours_sac, &sb3_sac, 1.4), ("PPO (rollouts + updates)", ours_ppo, &sb3_ppo, 4.0)]
    {
        match theirs {
            Ok(t) => println!("{name:<34} {ours:>10.1} {t:>10.1} {:>7.2}x {:>7.1}x", ours / t, target),
            Err(e) => println!("{name:<34} {ours:>10.1} {:>10} ({e})", "n/a"),
        }
    }
    println!("\nrecording cost, one PPO job × {wsteps} steps (best of 3): --rerun off {off:.0} env-steps/s, --rerun save {on:.0}: ratio {:.3} (target ≥ 0.95)", on / off);
    println!(
        "\nfamily throughput, 4 PPO jobs × {wsteps} steps (best of 3): --workers 1 {w1:.1} s, --workers 2 {w2:.1} s: {:.2}x (target 1.8x)",
        w1 / w2
    );
}
