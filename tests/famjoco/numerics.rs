//! Reproducibility across machines, and the provenance that says where numbers come from.
//!
//! The golden test trains one short job per method in the default `reproducible`
//! numeric mode and asserts that its record equals the committed golden one
//! (`tests/fixtures/golden_numerics.json`): the mean evaluation return to the last bit
//! and the policy file's digest. The goldens were measured on one machine; a CI machine
//! with another CPU that does not reproduce them fails here, naming its CPU, its vector
//! extensions and the pinned modes — not as a learning test's bar missed by a drift
//! nobody can explain. The pinned paths need AVX2 and FMA (x86-64-v3): on a CPU without
//! them the libraries fall back to what it has, exact equality cannot be had, and the
//! test says so and leaves the check to the learning tests' statistical bars.
//!
//! The goldens change with anything that changes training (an algorithm, a default, the
//! MuJoCo model, libtorch's version): regenerate them with
//! `FAMJOCO_GOLDEN=write cargo test --release --test famjoco numerics::golden`, and say
//! why in the commit.
use crate::common::*;
use std::collections::BTreeMap;

/// One short job per method: (method, family arguments, env-steps, extra arguments).
fn golden_jobs() -> Vec<(&'static str, Vec<String>, u64, Vec<&'static str>)> {
    let cartpole = fixture("cartpole_classic.toml").display().to_string();
    let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>();
    vec![
        // The 6-D half_cheetah: its matrices go through MKL's sgemm, whose branch differs
        // between CPUs (TRPO there trained to 2 394 or 1 751 on one CPU by mode alone).
        ("ppo", s(&["half_cheetah", "--points", "nominal"]), 4096, vec!["--set", "ppo.n_steps=1024"]),
        ("trpo", s(&["half_cheetah", "--points", "nominal"]), 4096, vec!["--set", "trpo.n_steps=1024"]),
        ("ars", s(&["half_cheetah", "--points", "nominal"]), 4000, vec![]),
        ("sac", s(&["pendulum5", "--points", "0"]), 1200, vec!["--set", "sac.learning_starts=400"]),
        ("td3", s(&["pendulum5", "--points", "0"]), 1200, vec!["--set", "td3.learning_starts=400"]),
        ("dqn", s(&["--family-file", &cartpole, "--points", "nominal"]), 3000, vec!["--set", "dqn.learning_starts=500"]),
    ]
}

/// The golden part of a record: its mean return (exact: JSON keeps every bit of an
/// f64) and its policy digest.
fn golden_part(r: &serde_json::Value) -> serde_json::Value {
    serde_json::json!({ "mean_return": r["mean_return"], "policy_digest": r["policy_digest"], "train_steps": r["train_steps"] })
}

fn train(dir: &Path, method: &str, family: &[String], steps: u64, extra: &[&str]) -> serde_json::Value {
    let out = dir.join(method);
    famjoco()
        .arg("run")
        .args(family)
        .args(["--methods", method, "--steps", &steps.to_string(), "--eval-episodes", "2", "--rerun", "off", "--workers", "1"])
        .args(extra)
        .arg("--out")
        .arg(&out)
        .assert()
        .success();
    let rec = std::fs::read_dir(out.join("records")).unwrap().flatten().next().expect("a record").path();
    serde_json::from_slice(&std::fs::read(rec).unwrap()).unwrap()
}

#[test]
fn golden_records_are_reproduced_bit_for_bit_in_the_reproducible_mode() {
    let dir = tempfile::tempdir().unwrap();
    let mut got = BTreeMap::new();
    let mut provenance = serde_json::Value::Null;
    for (method, family, steps, extra) in golden_jobs() {
        let r = train(dir.path(), method, &family, steps, &extra);
        provenance = r["provenance"].clone();
        got.insert(method.to_string(), golden_part(&r));
    }
    let file = fixture("golden_numerics.json");
    let machine = format!(
        "{} [{}]",
        provenance["cpu"].as_str().unwrap_or("?"),
        provenance["cpu_features"]
            .as_array()
            .map(|v| v.iter().filter_map(|x| x.as_str()).collect::<Vec<_>>().join(" "))
            .unwrap_or_default()
    );
    if std::env::var("FAMJOCO_GOLDEN").as_deref() == Ok("write") {
        let v = serde_json::json!({ "measured_on": machine, "numerics": provenance["numerics"], "libtorch": provenance["libtorch"], "jobs": got });
        std::fs::write(&file, serde_json::to_string_pretty(&v).unwrap() + "\n").unwrap();
        eprintln!("wrote {}", file.display());
        return;
    }
    if provenance["numerics"]["honoured"] != true {
        eprintln!(
            "golden test skipped: this CPU ({machine}) lacks AVX2 or FMA, so the pinned numeric paths fall back to what it has and \
             exact equality with the goldens cannot be had; the learning tests' statistical bars check this machine"
        );
        return;
    }
    let want: serde_json::Value = serde_json::from_slice(&std::fs::read(&file).unwrap()).unwrap();
    let pins = provenance["numerics"]["env"]
        .as_object()
        .map(|m| m.iter().map(|(k, v)| format!("{k}={}", v.as_str().unwrap_or("?"))).collect::<Vec<_>>().join(" "));
    let mut wrong = Vec::new();
    for (method, g) in &got {
        if &want["jobs"][method] != g {
            wrong.push(format!("{method}: got {g}, golden {}", want["jobs"][method]));
        }
    }
    assert!(
        wrong.is_empty(),
        "the reproducible numeric mode ({}) did not reproduce the golden records on this machine ({machine}); they were measured on {}:\n  {}\n\
         Either training changed (regenerate the goldens, see this file's header) or a numeric library takes another path on this CPU \
         than the pins cover: its results are this machine's own.",
        pins.unwrap_or_default(),
        want["measured_on"],
        wrong.join("\n  ")
    );
}

#[test]
fn every_record_says_where_and_how_it_was_computed_and_mixed_modes_are_flagged() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("res");
    let o = out.to_str().unwrap();
    let run = |points: &str, numerics: &str| {
        famjoco()
            .args(["run", "pendulum5", "--methods", "ppo", "--points", points, "--steps", "256", "--set", "ppo.n_steps=128"])
            .args(["--eval-episodes", "1", "--rerun", "off", "--numerics", numerics, "--out", o])
            .assert()
            .success()
    };
    run("0", "reproducible");
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("records/p0000-ppo-s0.json")).unwrap()).unwrap();
    let p = &r["provenance"];
    for field in ["famjoco", "mujoco", "libtorch", "cpu", "host"] {
        assert!(p[field].as_str().is_some_and(|s| !s.is_empty()), "provenance.{field} in {p}");
    }
    assert_eq!(p["mujoco"], "2.2.2", "{p}");
    assert_eq!(p["numerics"]["mode"], "reproducible", "{p}");
    assert_eq!(
        p["numerics"]["env"],
        serde_json::json!({ "ATEN_CPU_CAPABILITY": "avx2", "DNNL_MAX_CPU_ISA": "AVX2", "MKL_CBWR": "AVX2" }),
        "the pins the job process ran with: {p}"
    );
    assert!(p["cpu_features"].as_array().is_some_and(|f| f.iter().any(|x| x == "sse4_2")), "{p}");
    // One directory, two modes: status, aggregate and report say the numbers differ in kind.
    run("all", "native");
    let r1: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("records/p0001-ppo-s0.json")).unwrap()).unwrap();
    assert_eq!(r1["provenance"]["numerics"]["mode"], "native");
    let warning = "these records come from 2 different builds, machines or numeric modes, whose numbers are not comparable bit for bit:";
    famjoco().args(["status", o]).assert().success().stdout(predicate::str::contains(warning));
    famjoco().args(["aggregate", o, "--reps", "10"]).assert().success().stderr(predicate::str::contains(warning));
    let rep = dir.path().join("report");
    famjoco()
        .args(["report", o, "--reps", "10", "--sensitivity-reps", "2", "--out", rep.to_str().unwrap()])
        .assert()
        .success()
        .stderr(predicate::str::contains(warning));
    let md = std::fs::read_to_string(rep.join("report.md")).unwrap();
    assert!(md.contains("## Where these numbers come from") && md.contains("reproducible (ATEN_CPU_CAPABILITY=avx2"), "{md}");
    assert!(md.contains("native numerics on"), "{md}");
}
