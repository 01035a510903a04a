//! `famjoco run` end to end: records, resume after SIGKILL, divergence, pinned errors.
use crate::common::*;
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// Every record of a results dir: file name → bytes.
fn records(out: &Path) -> BTreeMap<String, Vec<u8>> {
    std::fs::read_dir(out.join("records"))
        .map(|d| {
            d.flatten()
                .filter(|e| e.file_name().to_string_lossy().ends_with(".json") && !e.file_name().to_string_lossy().starts_with('.'))
                .map(|e| (e.file_name().to_string_lossy().to_string(), std::fs::read(e.path()).unwrap()))
                .collect()
        })
        .unwrap_or_default()
}

const SMALL: &[&str] = &[
    "run",
    "pendulum5",
    "--methods",
    "ppo,trpo",
    "--steps",
    "1024",
    "--eval-episodes",
    "2",
    "--set",
    "ppo.n_steps=512",
    "--set",
    "trpo.n_steps=512",
];

#[test]
fn a_run_writes_one_complete_record_per_job_and_a_rerun_skips_them() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("res");
    let mut args: Vec<&str> = SMALL.to_vec();
    args.extend(["--points", "0,generic", "--seeds", "2", "--workers", "2", "--out", out.to_str().unwrap()]);
    let o = famjoco().args(&args).assert().success().get_output().stdout.clone();
    let table = String::from_utf8(o).unwrap();
    assert!(table.contains("pendulum5 — score: swing_up_steps (lower is better; normalized)"), "{table}");
    assert!(table.lines().any(|l| l.trim_start().starts_with("2 ")), "generic point row:\n{table}");
    let recs = records(&out);
    assert_eq!(recs.len(), 2 * 2 * 2, "{:?}", recs.keys());
    for (name, bytes) in &recs {
        let r: serde_json::Value = serde_json::from_slice(bytes).unwrap();
        assert_eq!(r["status"], "ok", "{name}");
        assert_eq!(r["train_steps"], 1024);
        assert_eq!(r["eval_returns"].as_array().unwrap().len(), 2);
        // The learning curve: one (env-steps, return) per training episode, in order.
        let curve: Vec<(u64, f64)> = serde_json::from_value(r["train_curve"].clone()).unwrap();
        assert_eq!(curve.len() as u64, r["train_episodes"].as_u64().unwrap(), "{name}");
        assert!(!curve.is_empty() && curve.windows(2).all(|w| w[0].0 < w[1].0) && curve.last().unwrap().0 <= 1024, "{name}: {curve:?}");
        assert!(curve.iter().all(|c| c.1.is_finite() && c.1 <= 0.0), "{name}: pendulum returns are costs: {curve:?}");
        assert!(r["score"].as_f64().unwrap().is_finite());
        assert!(r["metrics"]["swing_up_steps"].as_f64().is_some());
        assert_eq!(r["settings"]["hyper"]["n_steps"], 512, "the hyper-parameters used are recorded");
        let job = name.trim_end_matches(".json");
        for f in ["policy.safetensors", "state.safetensors", "spec.json", "job.log"] {
            assert!(out.join("jobs").join(job).join(f).exists(), "{job}/{f}");
        }
    }
    // Two of five points are not a family estimate: the aggregation says so.
    fails_with(&["aggregate", out.to_str().unwrap()], "method `ppo` has no score for 3 of 5 points (ids 1, 3, 4)");
    // Status: every job done; no Slurm involved.
    famjoco().args(["status", out.to_str().unwrap()]).assert().success().stdout(predicate::str::contains(
        "family pendulum5 — 8 jobs: 8 done, 0 failed or unstable, 0 running, 0 pending on Slurm, 0 checkpointed (unfinished, resume from their checkpoint), 0 not started and not queued",
    ));
    // Rerun: nothing to do, the records are untouched.
    famjoco().args(&args).assert().success();
    assert_eq!(records(&out), recs);
    // Other settings into the same directory are refused, naming the difference.
    let mut other = args.clone();
    other[5] = "2048";
    famjoco().args(&other).assert().code(2).stderr(predicate::str::contains(
        "this job finished with other settings than this run asks for (recorded → asked: steps 1024 → 2048)",
    ));
    let mut other = args.clone();
    other.extend(["--seed-scheme", "per-point"]);
    famjoco().args(&other).assert().code(2).stderr(predicate::str::contains("(recorded → asked: seed scheme shared → per-point)"));
    // Per-point streams: another directory, the scheme recorded, other results than
    // the shared streams at point 2 (point 0 too: its stream is not seed 0's).
    let per = dir.path().join("per-point");
    let mut pp = args.clone();
    let at = pp.iter().position(|a| *a == "--out").unwrap();
    pp[at + 1] = per.to_str().unwrap();
    pp.extend(["--seed-scheme", "per-point"]);
    famjoco().args(&pp).assert().success();
    let pr = records(&per);
    for ((name, a), (_, b)) in recs.iter().zip(&pr) {
        let (a, b): (serde_json::Value, serde_json::Value) = (serde_json::from_slice(a).unwrap(), serde_json::from_slice(b).unwrap());
        assert_eq!(b["settings"]["seed_scheme"], "per-point", "{name}");
        assert!(a["settings"].get("seed_scheme").is_none(), "{name}");
        assert_ne!(a["eval_returns"], b["eval_returns"], "{name}: the same streams");
    }
}

#[test]
fn a_run_killed_mid_way_resumes_to_the_same_set_of_records() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("res");
    let mut args: Vec<String> = SMALL.iter().map(|s| s.to_string()).collect();
    args.extend(["--points", "all", "--seeds", "2", "--workers", "1", "--out", out.to_str().unwrap()].map(String::from));
    let bin = assert_cmd::cargo::cargo_bin("famjoco");
    let mut child = std::process::Command::new(&bin)
        .args(&args)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while records(&out).len() < 2 {
        assert!(t0.elapsed() < Duration::from_secs(120), "no records appeared");
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().unwrap(); // SIGKILL, in the middle of the third job
    child.wait().unwrap();
    let before = records(&out);
    assert!(before.len() >= 2 && before.len() < 20, "{} records", before.len());
    // The job processes notice that their run is gone and stop.
    std::thread::sleep(Duration::from_millis(500));
    famjoco().args(&args).assert().success();
    let after = records(&out);
    assert_eq!(after.len(), 5 * 2 * 2);
    let mut keys = std::collections::BTreeSet::new();
    for (name, bytes) in &after {
        let r: serde_json::Value = serde_json::from_slice(bytes).unwrap();
        assert_eq!(r["status"], "ok");
        assert!(
            keys.insert((r["point"].as_u64().unwrap(), r["method"].as_str().unwrap().to_string(), r["seed"].as_u64().unwrap())),
            "duplicate {name}"
        );
        if let Some(b) = before.get(name) {
            assert_eq!(b, bytes, "{name} was finished before the kill and must not be redone");
        }
    }
    // The aggregation reads the directory as it is.
    famjoco().args(["aggregate", out.to_str().unwrap(), "--reps", "50"]).assert().success().stdout(predicate::str::contains("trpo"));
    let leftovers: Vec<_> =
        std::fs::read_dir(out.join("records")).unwrap().flatten().filter(|e| e.file_name().to_string_lossy().starts_with('.')).collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
}

#[test]
fn a_diverging_job_is_recorded_as_diverged_and_the_run_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("res");
    famjoco()
        .args(["run", "pendulum5", "--points", "nominal", "--methods", "sac,ppo", "--steps", "600", "--eval-episodes", "1"])
        .args(["--set", "sac.learning_starts=50", "--set", "sac.lr=1e30", "--set", "sac.hidden=[16]", "--set", "ppo.n_steps=200"])
        .arg("--out")
        .arg(&out)
        .assert()
        .success()
        .stdout(predicate::str::contains("diverged"));
    let sac: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("records/p0000-sac-s0.json")).unwrap()).unwrap();
    assert_eq!(sac["status"], "diverged");
    let reason = sac["reason"].as_str().unwrap();
    assert!(reason.contains("is NaN at step") || reason.contains("is inf at step") || reason.contains("non-finite"), "{reason}");
    let ppo: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("records/p0000-ppo-s0.json")).unwrap()).unwrap();
    assert_eq!(ppo["status"], "ok");
}

#[test]
fn bad_run_arguments_name_the_problem() {
    fails_with(&["run", "pendulum5", "--methods", "sac,a2c"], "unknown method `a2c` (known: sac, td3, ppo, trpo, dqn, ars)");
    fails_with(
        &["run", "pendulum5", "--set", "sac.learning_rate=1"],
        "--set sac.learning_rate=1: sac hyper-parameters: unknown field `learning_rate`",
    );
    fails_with(
        &["run", "pendulum5", "--set", "sac.batch_size=\"big\""],
        "sac hyper-parameters: invalid type: string \"big\", expected usize",
    );
    fails_with(&["run", "pendulum5", "--methods", "sac", "--set", "ppo.lr=1"], "--set ppo.lr=1: ppo is not among --methods");
    fails_with(&["run", "pendulum5", "--set", "sac.tau=2"], "--set sac.tau=2: sac hyper-parameters: tau = 2: must lie in [0, 1]");
    fails_with(&["run", "pendulum5", "--points", "0,7"], "no point with id `7` (family `pendulum5` has ids 0..=4)");
    for (flag, meta) in [
        ("--seeds", "SEEDS"),
        ("--steps", "STEPS"),
        ("--eval-episodes", "EVAL_EPISODES"),
        ("--workers", "WORKERS"),
        ("--threads", "THREADS"),
    ] {
        fails_with(&["run", "pendulum5", flag, "0"], &format!("invalid value '0' for '{flag} <{meta}>': must be at least 1"));
    }
    fails_with(&["run", "pendulum5", "--device", "tpu"], "invalid value 'tpu' for '--device <DEVICE>': expected cpu, cuda or cuda:N");
    if !std::path::Path::new("/proc/driver/nvidia/version").exists() {
        fails_with(&["run", "pendulum5", "--device", "cuda"], "--device cuda:0: this famjoco was built without CUDA");
    }
    let dir = tempfile::tempdir().unwrap();
    let hyper = dir.path().join("hyper.toml");
    std::fs::write(&hyper, "[sac]\nlr = 1e-3\n[a2c]\nlr = 1\n").unwrap();
    fails_with(
        &["run", "pendulum5", "--hyper", hyper.to_str().unwrap()],
        "hyper.toml: unknown method table [a2c] (known: sac, td3, ppo, trpo, dqn, ars)",
    );
    std::fs::write(&hyper, "[sac]\ngamma = \"high\"\n").unwrap();
    fails_with(
        &["run", "pendulum5", "--hyper", hyper.to_str().unwrap()],
        "hyper.toml [sac]: sac hyper-parameters: invalid type: string \"high\", expected f64",
    );
}

#[test]
fn a_results_dir_of_another_family_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("res");
    let o = out.to_str().unwrap();
    famjoco()
        .args([
            "run",
            "pendulum5",
            "--points",
            "0",
            "--methods",
            "ppo",
            "--steps",
            "256",
            "--set",
            "ppo.n_steps=256",
            "--eval-episodes",
            "1",
            "--out",
            o,
        ])
        .assert()
        .success();
    fails_with(
        &["run", "cartpole", "--points", "0", "--methods", "ppo", "--out", o],
        "this results directory holds another family file (`pendulum5`)",
    );
}

#[test]
fn a_selection_runs_only_its_points_and_weights_the_estimate() {
    let dir = tempfile::tempdir().unwrap();
    let sel = dir.path().join("sel.toml");
    let out = dir.path().join("res");
    famjoco().args(["select", "pendulum5", "--budget", "2", "--method", "m3", "--out", sel.to_str().unwrap()]).assert().success();
    let text = std::fs::read_to_string(&sel).unwrap();
    let o = famjoco()
        .args([
            "run",
            "pendulum5",
            "--methods",
            "ppo",
            "--steps",
            "256",
            "--set",
            "ppo.n_steps=256",
            "--eval-episodes",
            "1",
            "--selection",
            sel.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .assert()
        .success()
        .get_output()
        .stdout
        .clone();
    let table = String::from_utf8(o).unwrap();
    assert!(table.contains("selection estimate of E_R"), "{table}");
    assert_eq!(records(&out).len(), 2);
    assert_eq!(std::fs::read_to_string(out.join("selection.toml")).unwrap(), text);
    // The aggregation estimates from the same selection.
    famjoco().args(["aggregate", out.to_str().unwrap(), "--selection", sel.to_str().unwrap(), "--reps", "20"]).assert().success();
    fails_with(&["run", "pendulum5", "--points", "0", "--selection", sel.to_str().unwrap()], "cannot be used with");
}

#[test]
fn the_thesis_cartpole_methods_run_on_the_discrete_cartpole_and_mismatches_are_refused_first() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("res");
    let o = out.to_str().unwrap();
    famjoco()
        .args(["run", "cartpole", "--points", "nominal,0", "--methods", "ars,ppo,trpo,dqn", "--steps", "600", "--eval-episodes", "1"])
        .args(["--set", "ppo.n_steps=256", "--set", "trpo.n_steps=256", "--set", "dqn.learning_starts=100", "--rerun", "off", "--out", o])
        .assert()
        .success()
        .stdout(predicate::str::contains("ars").and(predicate::str::contains("dqn")));
    let recs = records(&out);
    assert_eq!(recs.len(), 8, "2 points × 4 methods: {:?}", recs.keys());
    for (k, r) in &recs {
        let v: serde_json::Value = serde_json::from_slice(r).unwrap();
        assert_eq!(v["status"], "ok", "{k}: {v}");
        assert_eq!(v["train_steps"], 600, "{k}: the budget is exact");
    }
    // Before anything is written: SAC and TD3 need continuous actions, DQN discrete ones.
    let o2 = dir.path().join("none");
    fails_with(
        &["run", "cartpole", "--methods", "sac", "--out", o2.to_str().unwrap()],
        "method `sac` needs continuous actions; task `cartpole` has 2 discrete actions (use ppo, trpo, dqn or ars)",
    );
    fails_with(
        &["run", "pendulum5", "--methods", "dqn", "--out", o2.to_str().unwrap()],
        "method `dqn` needs discrete actions; task `pendulum` has a 1-dimensional continuous action (use sac, td3, ppo, trpo or ars)",
    );
    assert!(!o2.exists(), "a refused run writes nothing");
}

#[test]
fn a_preset_sets_what_its_reference_sets_under_the_file_and_the_overrides_and_refuses_what_it_cannot() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("res");
    let o = out.to_str().unwrap();
    let cartpole = fixture("cartpole_classic.toml").display().to_string();
    // The Zoo's CartPole-v1 PPO (8 environments × 32 steps, SB3's linear schedules, no
    // normalization) and DQN (128 gradient steps every 256, Huber loss), with one
    // `--set` over the preset.
    famjoco()
        .args(["run", "--family-file", &cartpole, "--points", "nominal", "--methods", "ppo,dqn", "--preset", "zoo"])
        .args(["--steps", "1100", "--eval-episodes", "1", "--rerun", "off", "--set", "dqn.learning_starts=500", "--out", o])
        .assert()
        .success();
    let recs = records(&out);
    let hyper = |m: &str| -> serde_json::Value {
        let (_, bytes) = recs.iter().find(|(k, _)| k.contains(&format!("-{m}-"))).unwrap_or_else(|| panic!("{m}: {:?}", recs.keys()));
        serde_json::from_slice::<serde_json::Value>(bytes).unwrap()["settings"]["hyper"].clone()
    };
    let ppo = hyper("ppo");
    assert_eq!((ppo["n_envs"].as_u64(), ppo["n_steps"].as_u64(), ppo["batch_size"].as_u64()), (Some(8), Some(32), Some(256)), "{ppo}");
    assert_eq!(
        (ppo["linear_lr"].as_bool(), ppo["linear_clip_range"].as_bool(), ppo["norm_obs"].as_bool()),
        (Some(true), Some(true), Some(false))
    );
    let dqn = hyper("dqn");
    assert_eq!(
        (dqn["gradient_steps"].as_u64(), dqn["train_frequency"].as_u64(), dqn["loss"].as_str()),
        (Some(128), Some(256), Some("huber")),
        "{dqn}"
    );
    assert_eq!(dqn["learning_starts"], 500, "--set wins over the preset");
    // Refused: what the reference sets and famjoco lacks, a task without entries, a
    // preset that does not exist. Nothing is written.
    let d2 = dir.path().join("refused");
    let r = d2.to_str().unwrap();
    fails_with(
        &["run", "pendulum5", "--methods", "ppo", "--preset", "zoo", "--out", r],
        "--preset zoo: ppo on task pendulum: hyperparams/ppo.yml Pendulum-v1 uses gSDE (use_sde: True, sde_sample_freq: 4), which famjoco's PPO does not implement",
    );
    fails_with(
        &["run", "pendulum5", "--methods", "sac", "--preset", "sb4", "--out", r],
        "--preset sb4: unknown preset (known: famjoco, sb3, zoo)",
    );
    assert!(!d2.exists());
}
