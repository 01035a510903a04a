//! Learning tests: each method, with fixed seeds and a fixed step budget, must learn.
//! They go through the binary, so they also cover the run, the saved policy and the
//! deterministic evaluation.
//!
//! Every bar below is set from the distribution of the test's own configuration over
//! seeds 0–9, measured with the default reproducible numerics (which give the same
//! numbers on every x86-64-v3 machine: docs/src/reproducibility.md) and, where cheap
//! enough, with native numerics too (pooled), so that a correct method fails it with
//! probability about 10⁻³ under a normal fit: for the median of n seeds that is the
//! per-seed quantile p with P(Binomial(n, p) ≥ ⌈n/2⌉) = 10⁻³ (n = 1: p = 0.001,
//! z = −3.09; n = 5: p = 0.048, z = −1.67; n = 9: p = 0.10, z = −1.27). A bar measured
//! on one machine's native kernels did not carry to another CPU (TRPO's half_cheetah
//! median of 3 was 1 620 on one, 1 054 on the next, against a bar of 1 200).
//!
//! Pendulum (nominal: m = 1 kg, l = 1 m, g = 10): the reward is −(θ² + 0.1 θ̇² + 0.001 u²)
//! per step over 200 steps from a uniformly random angle. A policy that does not swing
//! up stays near the bottom, costing ≥ π²/2 ≈ 5 per step, about −1 000 per episode; a
//! uniform-random policy scores about −1 300. One seed, 15 000 steps, 10 evaluation
//! episodes. TD3 over seeds 0–9: returns −200, −189, −125, −194, −124, −204, −165,
//! −178, −162, −109 (mean −165, sd 35), swing-up steps 26–45 (mean 34.5, sd 6.1):
//! bars −270 and 55 steps. SAC: −197, −134, −117, −179, −117, −195, −165, −175, −161,
//! −108 (mean −155, sd 33), swing-up steps 25–39 (mean 31.8, sd 4.9): bars −260, 50.
//! (Pinned only: 4 minutes per seed on this machine.)
//!
//! Cart-pole (the classic discrete task, `tests/fixtures/cartpole_classic.toml`): +1 per
//! step until the pole falls, 500 steps at most; a random policy lasts about 22 steps.
//! Median over 5 seeds of the mean of 10 evaluation returns. PPO, TRPO and ARS reach
//! 500 on all ten seeds 0–9 in both modes (bar 400); DQN after 200k steps, pinned: 324,
//! 498, 492, 500, 500, 500, 488, 463, 500, 500; native: 379, 500, 500, 500, 500, 500,
//! 488, 463, 376, 500 (pooled mean 474, sd 51: bar 385).
//!
//! Half-cheetah (nominal, 6 action dimensions; the uniform random policy returns −286):
//! median over 9 seeds after 100 000 steps, 5 evaluation episodes. TRPO over seeds 0–9,
//! pinned: 1 751, 1 037, 624, 234, 871, 1 179, 1 188, 1 859, 942, 2 109; native: 2 394,
//! 827, 1 055, −102, 1 799, 1 771, 868, 1 499, 486, 679 (pooled mean 1 154, sd 646: bar
//! 330). PPO, pinned: 1 656, 841, 860, 1 160, 774, 442, 411, 363, 1 518, 1 555; native:
//! 835, 1 349, 827, −77, 1 012, 1 604, 1 737, 994, 669, 711 (pooled mean 962, sd 492:
//! bar 330). The seed-to-seed spread is wide, so these only say "runs
//! forward"; the trust region, the natural step and the conjugate gradient are pinned by
//! TRPO's unit tests (a 6× too small trust region, the KL summed over the 6 dimensions,
//! once gave 5, 637, 218 here).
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

fn cartpole_balance(method: &str, steps: u64, bar: f64) {
    let f = classic_cartpole();
    let recs = train_seeds(&["--family-file", &f], method, steps, 5, 10);
    let (med, all) = median_return(&recs);
    eprintln!("{method}: mean returns {all:?}");
    assert!(med >= bar, "{method} on the classic cart-pole: median return {med:.1} of 500 (bar {bar}) over seeds {all:?}");
}

#[test]
fn ppo_balances_the_cartpole() {
    cartpole_balance("ppo", 50_000, 400.0);
}

#[test]
fn trpo_balances_the_cartpole() {
    cartpole_balance("trpo", 50_000, 400.0);
}

#[test]
fn dqn_balances_the_cartpole() {
    cartpole_balance("dqn", 200_000, 385.0);
}

#[test]
fn ars_balances_the_cartpole() {
    cartpole_balance("ars", 60_000, 400.0);
}

/// The median over 9 seeds of `method` on the nominal half_cheetah after 100k steps
/// must exceed `bar` (the uniform random policy: −286).
fn half_cheetah_forward(method: &str, bar: f64) {
    let recs = train_seeds(&["half_cheetah"], method, 100_000, 9, 5);
    let (med, all) = median_return(&recs);
    eprintln!("{method} half_cheetah: mean returns {all:?}");
    assert!(med > bar, "{method} on half_cheetah after 100k steps: median return {med:.1} (bar {bar}, random -286) over {all:?}");
}

#[test]
fn ppo_runs_forward_on_the_six_dimensional_half_cheetah() {
    half_cheetah_forward("ppo", 330.0);
}

#[test]
fn trpo_runs_forward_on_the_six_dimensional_half_cheetah() {
    half_cheetah_forward("trpo", 330.0);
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

/// One seed: the mean return must exceed `return_bar` and the pole be up within
/// `swing_bar` steps on average (both the 10⁻³ quantiles of the method's seeds 0–9).
fn pendulum_swing_up(method: &str, return_bar: f64, swing_bar: f64) {
    let ls = format!("{method}.learning_starts=1000");
    let r = train("pendulum", method, 15_000, &["--set", &ls]);
    let ret = r["mean_return"].as_f64().unwrap();
    let swing = r["metrics"]["swing_up_steps"].as_f64().unwrap();
    eprintln!("{method}: mean return {ret:.1}, swing-up steps {swing:.1}, returns {}", r["eval_returns"]);
    assert!(ret > return_bar, "{method} did not learn the swing-up: mean return {ret:.1} (bar {return_bar})");
    assert!(swing < swing_bar, "{method}: pole up only after {swing:.1} of 200 steps on average (bar {swing_bar})");
}

#[test]
fn sac_learns_the_pendulum_swing_up() {
    pendulum_swing_up("sac", -260.0, 50.0);
}

#[test]
fn td3_learns_the_pendulum_swing_up() {
    pendulum_swing_up("td3", -270.0, 55.0);
}
