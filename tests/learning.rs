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
//! Cart-pole (nominal): +1 per step until the pole falls, 500 steps at most; a random
//! policy lasts about 14 steps. PPO and TRPO must reach a mean return above 150.
use assert_cmd::Command;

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

fn cartpole_balance(method: &str) {
    let r = train("cartpole", method, 20_480, &[]);
    let ret = r["mean_return"].as_f64().unwrap();
    eprintln!("{method}: mean return {ret:.1}, returns {}", r["eval_returns"]);
    assert!(ret > 150.0, "{method} on cart-pole: mean return {ret:.1} (random ≈ 14)");
}

#[test]
fn ppo_beats_random_on_cartpole() {
    cartpole_balance("ppo");
}

#[test]
fn trpo_beats_random_on_cartpole() {
    cartpole_balance("trpo");
}
