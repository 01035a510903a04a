//! Learning tests: each method, with fixed seeds and a fixed step budget, must learn.
//! They go through the binary, so they also cover the run, the saved policy and the
//! deterministic evaluation.
//!
//! Pendulum (nominal: m = 1 kg, l = 1 m, g = 10): the reward is −(θ² + 0.1 θ̇² + 0.001 u²)
//! per step over 200 steps from a uniformly random angle. Holding the pole up from the
//! start of the episode costs only the swing itself: well-trained agents score about
//! −150 on average (−0 from upright starts, about −400 from the bottom). A policy that
//! does not swing up stays near the bottom, costing ≥ π²/2 ≈ 5 per step on average,
//! about −1 000 per episode; a uniform-random policy scores about −1 300. So a mean
//! return above −400 over 10 evaluation episodes means the pole is swung up and held in
//! most episodes, which the swing-up metric checks too.
//!
//! Cart-pole (the classic discrete task, `tests/fixtures/cartpole_classic.toml`): +1 per
//! step until the pole falls, 500 steps at most; a random policy lasts about 22 steps.
//! A working method balances it for most of the episode: the median over 3 seeds of
//! the mean evaluation return must reach 400 (PPO, TRPO and ARS reach 500 within the
//! budgets below on every seed, DQN 407–500).
//!
//! Half-cheetah (nominal, 6 action dimensions): the uniform random policy returns
//! −286; PPO's median over 3 seeds after 100 000 steps must exceed 300. TRPO's must
//! exceed 1 200: it reaches 1 623, 806, 1 620 (median 1 620), while a trust region 6×
//! too small (the KL summed over the 6 dimensions) gives 5, 637, 218, one 6× too large
//! 1 513, −288, 748, and 1 or 3 conjugate-gradient iterations 782, 1 228, 731 and
//! 844, 1 396, 973 — mistakes the cart-pole test does not see (one CG iteration and
//! the 6× larger bound reach 500 on its three seeds; with one action dimension the
//! summed KL is the mean).
use crate::common::*;

/// Train `method` on the nominal point for `seeds` seeds; the records.
fn train_seeds(family: &[&str], method: &str, steps: u64, seeds: u64, eval_episodes: usize) -> Vec<serde_json::Value> {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("res");
    Command::cargo_bin("famjoco")
        .unwrap()
        .arg("run")
        .args(family)
        .args(["--points", "nominal", "--methods", method, "--steps", &steps.to_string(), "--seeds", &seeds.to_string()])
        .args(["--eval-episodes", &eval_episodes.to_string(), "--workers", "2", "--rerun", "off"])
        .arg("--out")
        .arg(&out)
        .assert()
        .success();
    let recs: Vec<serde_json::Value> = std::fs::read_dir(out.join("records"))
        .unwrap()
        .flatten()
        .map(|e| serde_json::from_slice(&std::fs::read(e.path()).unwrap()).unwrap())
        .collect();
    assert_eq!(recs.len(), seeds as usize);
    for r in &recs {
        assert_eq!(r["status"], "ok", "{r}");
    }
    recs
}

fn median_return(recs: &[serde_json::Value]) -> (f64, Vec<f64>) {
    let mut v: Vec<f64> = recs.iter().map(|r| r["mean_return"].as_f64().unwrap()).collect();
    v.sort_by(f64::total_cmp);
    (v[v.len() / 2], v)
}

fn classic_cartpole() -> String {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/cartpole_classic.toml").display().to_string()
}

fn cartpole_balance(method: &str, steps: u64) {
    let f = classic_cartpole();
    let recs = train_seeds(&["--family-file", &f], method, steps, 3, 10);
    let (med, all) = median_return(&recs);
    eprintln!("{method}: mean returns {all:?}");
    assert!(med >= 400.0, "{method} on the classic cart-pole: median return {med:.1} of 500 over seeds {all:?}");
}

#[test]
fn ppo_balances_the_cartpole() {
    cartpole_balance("ppo", 50_000);
}

#[test]
fn trpo_balances_the_cartpole() {
    cartpole_balance("trpo", 50_000);
}

#[test]
fn dqn_balances_the_cartpole() {
    cartpole_balance("dqn", 200_000);
}

#[test]
fn ars_balances_the_cartpole() {
    cartpole_balance("ars", 60_000);
}

/// The median over 3 seeds of `method` on the nominal half_cheetah after 100k steps
/// must exceed `bar` (the uniform random policy: −286).
fn half_cheetah_forward(method: &str, bar: f64) {
    let recs = train_seeds(&["half_cheetah"], method, 100_000, 3, 5);
    let (med, all) = median_return(&recs);
    eprintln!("{method} half_cheetah: mean returns {all:?}");
    assert!(med > bar, "{method} on half_cheetah after 100k steps: median return {med:.1} (bar {bar}, random -286) over {all:?}");
}

#[test]
fn ppo_runs_forward_on_the_six_dimensional_half_cheetah() {
    half_cheetah_forward("ppo", 300.0);
}

#[test]
fn trpo_runs_forward_on_the_six_dimensional_half_cheetah() {
    half_cheetah_forward("trpo", 1200.0);
}

fn train(family: &str, method: &str, steps: u64, extra: &[&str]) -> serde_json::Value {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("res");
    Command::cargo_bin("famjoco")
        .unwrap()
        .args([
            "run",
            family,
            "--points",
            "nominal",
            "--methods",
            method,
            "--steps",
            &steps.to_string(),
            "--eval-episodes",
            "10",
            "--workers",
            "1",
        ])
        .args(extra)
        .arg("--out")
        .arg(&out)
        .assert()
        .success();
    let recs: Vec<_> = std::fs::read_dir(out.join("records")).unwrap().flatten().collect();
    assert_eq!(recs.len(), 1);
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(recs[0].path()).unwrap()).unwrap();
    assert_eq!(r["status"], "ok", "{r}");
    r
}

fn pendulum_swing_up(method: &str) {
    let ls = format!("{method}.learning_starts=1000");
    let r = train("pendulum", method, 15_000, &["--set", &ls]);
    let ret = r["mean_return"].as_f64().unwrap();
    let swing = r["metrics"]["swing_up_steps"].as_f64().unwrap();
    eprintln!("{method}: mean return {ret:.1}, swing-up steps {swing:.1}, returns {}", r["eval_returns"]);
    assert!(ret > -400.0, "{method} did not learn the swing-up: mean return {ret:.1}");
    assert!(swing < 120.0, "{method}: pole up only after {swing:.1} of 200 steps on average");
}

#[test]
fn sac_learns_the_pendulum_swing_up() {
    pendulum_swing_up("sac");
}

#[test]
fn td3_learns_the_pendulum_swing_up() {
    pendulum_swing_up("td3");
}
