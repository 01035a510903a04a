//! External methods (`famjoco run --method-file`): a researcher's training command run
//! per point MDP beside the built-ins, evaluated by famjoco's own protocol. The methods
//! are `tests/fixtures/external/`: a tiny Python random search leaving TorchScript, a
//! shell "trainer" with a Perl policy command (the protocol is any language's), and
//! one method per failure mode.
use crate::common::*;
use std::io::Read;
use std::time::{Duration, Instant};

fn methods(file: &str) -> String {
    fixture("external").join(file).display().to_string()
}

/// PATH with the project's venv first: the fixtures' `python` has torch and famjoco.
fn path_with_venv() -> String {
    let py = std::env::var("FAMJOCO_PYTHON").map(PathBuf::from).unwrap_or_else(|_| repo(".venv/bin/python"));
    format!("{}:{}", py.parent().unwrap().display(), std::env::var("PATH").unwrap_or_default())
}

fn run_args(out: &Path, methods_csv: &str, file: &str, steps: &str) -> Vec<String> {
    let a = ["run", "pendulum5", "--points", "0,3", "--methods", methods_csv, "--method-file", &methods(file), "--steps", steps];
    let mut v: Vec<String> = a.iter().map(|s| s.to_string()).collect();
    v.extend(["--eval-episodes", "3", "--rerun", "off", "--out"].map(String::from));
    v.push(out.display().to_string());
    v
}

fn record(out: &Path, key: &str) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(out.join("records").join(format!("{key}.json"))).unwrap()).unwrap()
}

#[test]
fn an_external_method_runs_beside_a_built_in_with_the_same_records_and_report() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r");
    let mut a = run_args(&out, "tiny-rs,ppo", "methods.toml", "1000");
    a[3] = "all".into();
    famjoco().args(&a).arg("--set").arg("ppo.n_steps=500").env("PATH", path_with_venv()).assert().success().stderr(
        predicate::str::contains("10 jobs (5 points × 2 methods × 1 seeds)").and(predicate::str::contains("p0003-tiny-rs-s0: ok, score")),
    );
    let r = record(&out, "p0003-tiny-rs-s0");
    assert_eq!((r["status"].as_str(), r["eval_returns"].as_array().unwrap().len()), (Some("ok"), 3));
    assert_eq!(r["settings"]["external"]["policy"], "torchscript");
    assert_eq!((r["command"]["exit_status"].as_i64(), r["command"]["calls"].as_u64()), (Some(0), Some(1)));
    assert_eq!(r["policy"], "jobs/p0003-tiny-rs-s0/out/policy.pt");
    assert_eq!(r["train_curve"].as_array().unwrap().len(), 5, "one point per reported training episode");
    assert!(r["policy_digest"].as_str().is_some_and(|d| d.len() == 16));
    // The command got the job's spec; the evaluation is famjoco's (its seed, its episodes).
    let spec: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("jobs/p0003-tiny-rs-s0/command-spec.json")).unwrap()).unwrap();
    assert_eq!((spec["famjoco_spec"].as_u64(), spec["point"].as_u64(), spec["steps"].as_u64()), (Some(1), Some(3), Some(1000)));
    assert_eq!(spec["context"]["mass"], r["context_named"]["mass"]);
    assert!(std::fs::read_to_string(out.join("jobs/p0003-tiny-rs-s0/command.stdout.log")).unwrap().contains("famjoco-progress 1000"));
    // Downstream, an external method is a method: the report lists it beside PPO.
    let rep = dir.path().join("report");
    stdout(&["report", out.to_str().unwrap(), "--out", rep.to_str().unwrap()]);
    let md = std::fs::read_to_string(rep.join("report.md")).unwrap();
    assert!(md.contains("tiny-rs") && md.contains("ppo"), "{md}");
    // Run again: nothing to do, the same records.
    famjoco().args(&a).arg("--set").arg("ppo.n_steps=500").env("PATH", path_with_venv()).assert().success();
    assert_eq!(record(&out, "p0003-tiny-rs-s0"), r, "a finished external job is not run again");
    // A changed command is other settings, not the same job.
    let edited = dir.path().join("edited.toml");
    std::fs::write(&edited, std::fs::read_to_string(methods("methods.toml")).unwrap().replace("\"tiny_rs.py\"", "\"./tiny_rs.py\""))
        .unwrap();
    let mut b = run_args(&out, "tiny-rs", "methods.toml", "1000");
    b[7] = edited.display().to_string();
    famjoco().args(&b).env("PATH", path_with_venv()).assert().code(2).stderr(predicate::str::contains("recorded → asked"));
}

#[test]
fn a_policy_command_in_another_language_acts_through_the_line_protocol() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r");
    let cartpole = fixture("cartpole_classic.toml").display().to_string();
    famjoco()
        .args(["run", "--family-file", &cartpole, "--methods", "heuristic", "--method-file", &methods("methods.toml")])
        .args(["--steps", "1000", "--eval-episodes", "4", "--rerun", "off", "--out"])
        .arg(&out)
        .assert()
        .success();
    let r = record(&out, "p0000-heuristic-s0");
    // The pole-following heuristic balances the classic cart-pole for all 500 steps.
    assert_eq!(r["eval_returns"], serde_json::json!([500.0, 500.0, 500.0, 500.0]), "{r}");
    assert_eq!(r["command"]["policy_form"], "command");
    assert_eq!(r["policy"], "jobs/p0000-heuristic-s0/out");
    // Replayed from what the command left, the evaluation is the record's.
    let rrd = dir.path().join("replay.rrd");
    let said = stdout(&["replay", out.to_str().unwrap(), "--point", "0", "--method", "heuristic", "--out", rrd.to_str().unwrap()]);
    assert!(said.starts_with("p0000-heuristic-s0: returns [500.0, 500.0, 500.0, 500.0], score 1.0000"), "{said}");
    // A policy changed since the evaluation is refused.
    std::fs::write(out.join("jobs/p0000-heuristic-s0/out/gain"), "0.9\n").unwrap();
    fails_with(
        &["replay", out.to_str().unwrap(), "--point", "0", "--method", "heuristic", "--out", rrd.to_str().unwrap()],
        "not the policy job p0000-heuristic-s0 was evaluated with",
    );
    // A discrete method on a continuous task is refused at planning, naming the file.
    fails_with(
        &[
            "run",
            "pendulum5",
            "--methods",
            "heuristic",
            "--method-file",
            &methods("methods.toml"),
            "--out",
            dir.path().join("x").to_str().unwrap(),
        ],
        "methods.toml: [heuristic] declares action_space = \"discrete\"; task `pendulum` has a 1-dimensional continuous action",
    );
}

#[test]
fn every_way_an_external_method_fails_gives_a_failed_record_with_its_reason_and_no_score() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r");
    let names = "exits-3,no-policy,overruns,not-found,killed,bad-module,nan-policy,short-policy,silent-policy,dying-policy";
    let mut a = run_args(&out, names, "failing.toml", "200");
    a[3] = "0".into();
    famjoco().args(&a).assert().code(1).stderr(predicate::str::contains("10 job(s) failed"));
    let workdir = fixture("external").display().to_string();
    let want = [
        (
            "exits-3",
            "the command exited with status 3 (call 1); jobs/p0000-exits-3-s0/command.stderr.log ends: Traceback: boom".to_string(),
        ),
        ("no-policy", "the command exited 0 but left no policy: jobs/p0000-no-policy-s0/out/policy.pt does not exist".into()),
        ("overruns", "the command overran its timeout of 1 s and was stopped (call 1); its logs are empty".into()),
        (
            "not-found",
            format!("the command could not be started: `./no-such-trainer`: No such file or directory (working directory {workdir})"),
        ),
        ("killed", "the command was killed by signal 9 (call 1); its logs are empty".into()),
        (
            "bad-module",
            format!(
                "{}: not a TorchScript module tch can load: PytorchStreamReader failed reading zip archive: not a ZIP archive",
                out.join("jobs/p0000-bad-module-s0/out/policy.pt").display()
            ),
        ),
        ("nan-policy", "the policy gave a non-finite action (NaN) (evaluation episode 1, step 1)".into()),
        ("short-policy", "the policy gave 2 action numbers; the task takes 1 (evaluation episode 1, step 1)".into()),
        ("silent-policy", "the policy command did not answer within 1 s (policy_timeout) (evaluation episode 1, step 1)".into()),
        ("dying-policy", "the policy command exited (exit status: 4) before the evaluation ended (evaluation episode 1, step 1)".into()),
    ];
    for (m, reason) in want {
        let r = record(&out, &format!("p0000-{m}-s0"));
        assert_eq!((r["status"].as_str(), r["reason"].as_str()), (Some("failed"), Some(reason.as_str())), "{m}");
        assert!(r["score"].is_null() && r["mean_return"].is_null(), "{m}: a failed job has no score");
    }
    // --retry-failed calls a failed command afresh: call 1 again, not a resume.
    let mut b = run_args(&out, "exits-3", "failing.toml", "200");
    b[3] = "0".into();
    famjoco().args(&b).arg("--retry-failed").assert().code(1);
    let r = record(&out, "p0000-exits-3-s0");
    assert_eq!((r["command"]["calls"].as_u64(), r["status"].as_str()), (Some(1), Some("failed")));
    let spec: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("jobs/p0000-exits-3-s0/command-spec.json")).unwrap()).unwrap();
    assert_eq!((spec["call"].as_u64(), spec["resume"].as_bool()), (Some(1), Some(false)));
}

#[test]
fn methods_files_are_checked_before_anything_runs() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("m.toml");
    let out = dir.path().join("r");
    let check = |text: &str, msg: &str| {
        std::fs::write(&file, text).unwrap();
        fails_with(&["run", "pendulum5", "--methods", "sac", "--method-file", file.to_str().unwrap(), "--out", out.to_str().unwrap()], msg);
        assert!(!out.exists(), "nothing is written for a bad methods file");
    };
    let ok = "command = [\"x\"]\naction_space = \"any\"\npolicy = \"torchscript\"\n";
    check(&format!("[td3]\n{ok}"), "m.toml: [td3]: `td3` is a built-in method; an external method needs a name of its own");
    check(&format!("[mine]\n{ok}poilcy = 1\n"), "m.toml: [mine]: unknown field `poilcy`");
    check(&format!("[mine]\n{ok}").replace("[\"x\"]", "[\"x\", \"{sped}\"]"), "unknown placeholder {sped}");
    std::fs::write(&file, format!("[mine]\n{ok}")).unwrap();
    fails_with(
        &["run", "pendulum5", "--methods", "mien", "--method-file", file.to_str().unwrap()],
        &format!("unknown method `mien` (known: sac, td3, ppo, trpo, dqn, ars, mine (from {}))", file.display()),
    );
    fails_with(&["run", "pendulum5", "--methods", "mine"], "unknown method `mine` (known: sac, td3, ppo, trpo, dqn, ars)");
}

#[test]
fn a_checkpointing_command_stopped_with_sigterm_resumes_to_the_uninterrupted_record() {
    let dir = tempfile::tempdir().unwrap();
    // Its hyper-parameter `pause` (seconds after each episode) leaves time to stop it.
    let args = |out: &Path| {
        let mut a = run_args(out, "tiny-rs", "methods.toml", "2000");
        a[3] = "3".into();
        a.extend(["--set", "tiny-rs.pause=0.3"].map(String::from));
        a
    };
    let once = dir.path().join("once");
    famjoco().args(args(&once)).env("PATH", path_with_venv()).assert().success();
    let want = record(&once, "p0003-tiny-rs-s0");
    let out = dir.path().join("stopped");
    let b = args(&out);
    let mut run = std::process::Command::new(assert_cmd::cargo::cargo_bin("famjoco"))
        .args(&b)
        .env("PATH", path_with_venv())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let log = out.join("jobs/p0003-tiny-rs-s0/command.stdout.log");
    let t0 = Instant::now();
    while !std::fs::read_to_string(&log).unwrap_or_default().contains("famjoco-progress 400") {
        assert!(t0.elapsed() < Duration::from_secs(120), "the command reported no progress");
        std::thread::sleep(Duration::from_millis(20));
    }
    rustix::process::kill_process(rustix::process::Pid::from_child(&run), rustix::process::Signal::TERM).unwrap();
    let status = run.wait().unwrap();
    let mut err = String::new();
    run.stderr.take().unwrap().read_to_string(&mut err).unwrap();
    assert_eq!(status.code(), Some(1), "{err}");
    assert!(err.contains("checkpointed"), "{err}");
    assert!(!out.join("records/p0003-tiny-rs-s0.json").exists());
    assert!(out.join("jobs/p0003-tiny-rs-s0/out/checkpoint.json").exists(), "the command saved its checkpoint");
    famjoco()
        .args(["status", out.to_str().unwrap()])
        .assert()
        .success()
        .stdout(predicate::str::contains("1 jobs: 0 done, 0 failed or unstable, 0 running, 0 pending on Slurm, 1 checkpointed"));
    famjoco().args(&b).env("PATH", path_with_venv()).assert().success();
    let got = record(&out, "p0003-tiny-rs-s0");
    assert_eq!(got["command"]["calls"], 2, "called again after its checkpoint");
    let at = got["resumed_at"].as_array().unwrap();
    assert!(at.len() == 1 && (400..2000).contains(&at[0].as_u64().unwrap()), "resumed where it stopped: {at:?}");
    assert!(want.get("resumed_at").is_none(), "the uninterrupted job never resumed");
    assert!(std::fs::read_to_string(out.join("jobs/p0003-tiny-rs-s0/command.stderr.log")).unwrap().contains("resumed at env-step"));
    for k in ["eval_returns", "score", "score_raw", "train_curve"] {
        assert_eq!(got[k], want[k], "{k}");
    }
}

#[test]
fn the_examples_stable_baselines3_and_cleanrl_run_as_external_methods() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r");
    let file = repo("examples/external/methods.toml").display().to_string();
    famjoco()
        .args(["run", "pendulum5", "--points", "2", "--methods", "sb3-ppo,cleanrl-ppo,ppo", "--method-file", &file, "--steps", "512"])
        .args(["--set", "sb3-ppo.n_steps=256", "--set", "sb3-ppo.batch_size=64", "--set", "cleanrl-ppo.num_steps=256"])
        .args(["--set", "ppo.n_steps=256", "--eval-episodes", "2", "--rerun", "off", "--out"])
        .arg(&out)
        .env("PATH", path_with_venv())
        .assert()
        .success();
    for m in ["sb3-ppo", "cleanrl-ppo"] {
        let r = record(&out, &format!("p0002-{m}-s0"));
        assert_eq!(r["status"], "ok", "{m}: {r}");
        assert!(!r["train_curve"].as_array().unwrap().is_empty(), "{m}: its training episodes were reported");
        let spec: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join(format!("jobs/p0002-{m}-s0/command-spec.json"))).unwrap()).unwrap();
        assert!(spec["hyper"].as_object().unwrap().contains_key(if m == "sb3-ppo" { "batch_size" } else { "num_steps" }));
    }
}
