//! `famjoco run --executor slurm` and `famjoco status` against a real Slurm cluster
//! (`scripts/slurm-test-cluster.sh start`, which `.ci/run` uses). Where no cluster answers
//! `sinfo`, each test says it is skipped and passes — unless FAMJOCO_REQUIRE_SLURM is
//! set (the CI sets it), then it fails.
use crate::common::*;

fn cluster(test: &str) -> bool {
    let up =
        std::process::Command::new("sinfo").args(["-h", "-o", "%T"]).output().is_ok_and(|o| o.status.success() && !o.stdout.is_empty());
    if !up {
        assert!(
            std::env::var_os("FAMJOCO_REQUIRE_SLURM").is_none(),
            "{test}: FAMJOCO_REQUIRE_SLURM is set but no Slurm cluster answers sinfo"
        );
        eprintln!("{test}: SKIPPED — no Slurm cluster answers `sinfo` (start one with `bash scripts/slurm-test-cluster.sh start` and export SLURM_CONF)");
    }
    up
}

const JOBS: &[&str] = &[
    "run",
    "pendulum5",
    "--points",
    "0,1",
    "--methods",
    "ppo",
    "--steps",
    "1024",
    "--set",
    "ppo.n_steps=512",
    "--eval-episodes",
    "2",
    "--rerun",
    "off",
];

fn records(out: &Path) -> Vec<(String, serde_json::Value)> {
    let mut v: Vec<(String, serde_json::Value)> = std::fs::read_dir(out.join("records"))
        .unwrap()
        .flatten()
        .filter(|e| !e.file_name().to_string_lossy().starts_with('.'))
        .map(|e| (e.file_name().to_string_lossy().to_string(), serde_json::from_slice(&std::fs::read(e.path()).unwrap()).unwrap()))
        .collect();
    v.sort_by(|a, b| a.0.cmp(&b.0));
    v
}

#[test]
fn a_family_runs_as_one_array_with_the_records_of_a_local_run_and_is_never_submitted_twice() {
    if !cluster("slurm array") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let (local, remote) = (dir.path().join("local"), dir.path().join("slurm"));
    famjoco().args(JOBS).arg("--out").arg(&local).assert().success();
    // Held: the tasks stay pending, so the second submission surely finds them queued.
    let submit = || {
        famjoco().args(JOBS).args(["--executor", "slurm", "--slurm-time", "00:10:00", "--slurm-arg=--hold", "--out"]).arg(&remote).assert()
    };
    submit().success().stdout(predicate::str::contains("2 job(s) queued on Slurm (2 submitted now, 0 already queued), 0 finished"));
    submit().success().stdout(predicate::str::contains("2 job(s) queued on Slurm (0 submitted now, 2 already queued)"));
    let arrays = std::fs::read_to_string(remote.join("slurm/arrays.jsonl")).unwrap();
    assert_eq!(arrays.lines().count(), 1, "{arrays}");
    let id = serde_json::from_str::<serde_json::Value>(arrays.lines().next().unwrap()).unwrap()["id"].as_str().unwrap().to_string();
    let script = std::fs::read_to_string(remote.join("slurm/array-1.sbatch")).unwrap();
    assert!(
        script.contains("#SBATCH --array=0-1\n") && script.contains("#SBATCH --time=00:10:00") && script.contains("#SBATCH --requeue"),
        "{script}"
    );
    assert_eq!(std::fs::read_to_string(remote.join("slurm/array-1.jobs")).unwrap().lines().count(), 2);
    famjoco().args(["status", remote.to_str().unwrap()]).assert().success().stdout(
        predicate::str::contains("2 jobs: 0 done, 0 failed or unstable, 0 running, 2 pending on Slurm")
            .and(predicate::str::contains(format!("slurm array {id} (slurm/array-1.sbatch): 2 tasks — 2 PENDING"))),
    );
    // A local run of the same directory would redo what Slurm holds: refused.
    famjoco()
        .args(JOBS)
        .arg("--out")
        .arg(&remote)
        .assert()
        .code(2)
        .stderr(predicate::str::contains("2 of these jobs are queued on Slurm (p0000-ppo-s0, p0001-ppo-s0; arrays"));
    assert!(std::process::Command::new("scontrol").args(["release", &id]).status().unwrap().success());
    famjoco()
        .args(["status", remote.to_str().unwrap(), "--wait", "--poll", "1"])
        .timeout(std::time::Duration::from_secs(300))
        .assert()
        .success()
        .stdout(predicate::str::contains("2 jobs: 2 done").and(predicate::str::contains("importance-weighted mean")));
    // The same jobs, the same results: Slurm only changed where they ran.
    let (a, b) = (records(&local), records(&remote));
    assert_eq!(a.len(), 2);
    for ((ka, ra), (kb, rb)) in a.iter().zip(&b) {
        assert_eq!(ka, kb);
        for field in ["eval_returns", "score", "train_steps", "train_episodes", "status"] {
            assert_eq!(ra[field], rb[field], "{ka}: {field}");
        }
    }
    assert!(remote.join("slurm/array-1-0.out").exists());
    // Finished: a third submission has nothing to do and prints the table.
    famjoco()
        .args(JOBS)
        .args(["--executor", "slurm", "--out"])
        .arg(&remote)
        .assert()
        .success()
        .stdout(predicate::str::contains("importance-weighted mean"));
    assert_eq!(std::fs::read_to_string(remote.join("slurm/arrays.jsonl")).unwrap().lines().count(), 1);
}

#[test]
fn slurm_errors_are_clear_and_leave_no_array_behind() {
    if !cluster("slurm errors") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("res");
    famjoco()
        .args(JOBS)
        .args(["--executor", "slurm", "--slurm-partition", "nope", "--out"])
        .arg(&out)
        .assert()
        .code(2)
        .stderr(predicate::str::contains("--slurm-partition nope: no such partition (sinfo lists: "));
    assert!(!out.exists(), "nothing written before the check");
    famjoco()
        .args(JOBS)
        .args(["--executor", "slurm", "--out"])
        .arg(&out)
        .env("PATH", "/nonexistent")
        .assert()
        .code(2)
        .stderr(predicate::str::contains("--executor slurm: no `sbatch` on PATH"));
    famjoco()
        .args(JOBS)
        .args(["--executor", "slurm", "--slurm-arg=--no-such-sbatch-option", "--out"])
        .arg(&out)
        .assert()
        .code(2)
        .stderr(predicate::str::contains("sbatch rejected").and(predicate::str::contains("no-such-sbatch-option")));
    let left: Vec<_> = std::fs::read_dir(out.join("slurm")).map(|d| d.flatten().map(|e| e.file_name()).collect()).unwrap_or_default();
    assert!(left.is_empty(), "a rejected array leaves nothing: {left:?}");
}

/// A night on Slurm: the entry's jobs as an array, the night waits for it and records
/// the same estimate as a local night of the same suite.
#[test]
fn a_nightly_suite_runs_on_slurm_with_the_estimates_of_a_local_night() {
    if !cluster("nightly on slurm") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    famjoco().args(["select", "cartpole", "--budget", "1", "--method", "m3", "--out"]).arg(dir.path().join("cp-1.toml")).assert().success();
    let suite = dir.path().join("suite.toml");
    std::fs::write(
        &suite,
        "name = \"t\"\n[[entry]]\nname = \"cp\"\nfamily = \"cartpole\"\nselection = \"cp-1.toml\"\nmethods = [\"ppo\"]\nseeds = 2\n\
         steps = 2048\neval_episodes = 2\nmin_effect = 0.05\nset = [\"ppo.n_steps=512\"]\n",
    )
    .unwrap();
    let night = |h: &Path, extra: &[&str]| {
        famjoco()
            .args(["nightly", suite.to_str().unwrap(), "--history", h.to_str().unwrap(), "--night", "2026-12-01"])
            .args(extra)
            .timeout(std::time::Duration::from_secs(300))
            .assert()
            .success();
        let text = std::fs::read_to_string(h.join("history.jsonl")).unwrap();
        let r: serde_json::Value = serde_json::from_str(text.lines().next().unwrap()).unwrap();
        r["methods"]["ppo"].clone()
    };
    let (local, remote) = (night(&dir.path().join("hl"), &[]), night(&dir.path().join("hs"), &["--executor", "slurm"]));
    for f in ["estimate", "ci_low", "ci_high", "seed_estimates", "jobs"] {
        assert_eq!(local[f], remote[f], "{f}");
    }
    assert!(dir.path().join("hs/nights/2026-12-01/cp/slurm/array-1.sbatch").exists());
}

/// One SAC job on pendulum5's point 0 of about `steps` env-steps, in `out`.
fn sac_job(out: &Path, steps: u64) -> Vec<String> {
    let mut v: Vec<String> =
        ["run", "pendulum5", "--points", "0", "--methods", "sac", "--eval-episodes", "2", "--rerun", "off"].map(String::from).to_vec();
    v.extend([
        "--steps".into(),
        steps.to_string(),
        "--set".into(),
        "sac.hidden=[64, 64]".into(),
        "--set".into(),
        "sac.learning_starts=500".into(),
    ]);
    v.extend(["--out".into(), out.display().to_string()]);
    v
}

/// The same job run locally in one go, alongside (the reference).
fn in_background(args: &[String]) -> std::process::Child {
    std::process::Command::new(assert_cmd::cargo::cargo_bin("famjoco"))
        .args(args)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap()
}

/// The fields a stop and resume must not change.
fn result_of(r: &serde_json::Value) -> Vec<serde_json::Value> {
    ["status", "score", "eval_returns", "train_curve", "train_steps", "train_episodes", "updates", "policy_digest"]
        .iter()
        .map(|k| r[*k].clone())
        .collect()
}

fn wait(out: &Path, secs: u64) {
    famjoco()
        .args(["status", out.to_str().unwrap(), "--wait", "--poll", "1"])
        .timeout(std::time::Duration::from_secs(secs))
        .assert()
        .success()
        .stdout(predicate::str::contains("jobs: 1 done").or(predicate::str::contains("jobs: 2 done")));
}

#[test]
fn a_task_that_reaches_its_time_limit_checkpoints_requeues_itself_and_ends_with_the_uninterrupted_record() {
    if !cluster("slurm time limit") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let (local, remote) = (dir.path().join("local"), dir.path().join("slurm"));
    // 45–80 s of training on one core (≈ 375–650 env-steps/s here): Slurm signals the task
    // about 30 s into its 1-minute limit, so it is cut once or twice.
    let steps = 30_000;
    let mut reference = in_background(&sac_job(&local, steps));
    famjoco()
        .args(sac_job(&remote, steps))
        .args(["--executor", "slurm", "--slurm-time", "00:01:00", "--slurm-signal-lead", "20", "--checkpoint-every", "off"])
        .assert()
        .success();
    let script = std::fs::read_to_string(remote.join("slurm/array-1.sbatch")).unwrap();
    assert!(script.contains("#SBATCH --signal=B:USR1@20\n") && script.contains("scontrol requeue"), "{script}");
    // A requeued task waits for its job credential to expire (the test cluster sets
    // cred_expire=10; Slurm's default is 120 s) before it starts again.
    wait(&remote, 600);
    assert!(reference.wait().unwrap().success());
    let (a, b) = (records(&local), records(&remote));
    assert_eq!(result_of(&a[0].1), result_of(&b[0].1), "the resumed job's record is the uninterrupted one's");
    let resumed = b[0].1["resumed_at"].as_array().cloned().unwrap_or_default();
    assert!(!resumed.is_empty(), "the time limit must have cut the job: {}", b[0].1);
    let log = std::fs::read_to_string(remote.join("slurm/array-1-0.out")).unwrap();
    assert!(log.contains("famjoco: checkpointed; requeueing"), "{log}");
    assert!(log.contains("resuming from"), "{log}");
}

#[test]
fn killing_slurmd_mid_run_loses_nothing() {
    if !cluster("slurm kill slurmd") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let (local, remote) = (dir.path().join("local"), dir.path().join("slurm"));
    let steps = 20_000;
    let mut reference = in_background(&sac_job(&local, steps));
    famjoco().args(sac_job(&remote, steps)).args(["--executor", "slurm", "--checkpoint-every", "1000"]).assert().success();
    // Once the task trains (its first checkpoint is written), the node daemon dies for 5 s.
    let ck = remote.join("jobs/p0000-sac-s0/checkpoint.ckpt");
    let t0 = std::time::Instant::now();
    while !ck.exists() {
        assert!(t0.elapsed().as_secs() < 300, "the task never checkpointed");
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/slurm-test-cluster.sh");
    assert!(std::process::Command::new("bash").args([script, "restart-slurmd", "5"]).status().unwrap().success());
    assert!(!remote.join("records/p0000-sac-s0.json").exists(), "the job must outlast the daemon's absence");
    wait(&remote, 600);
    assert!(reference.wait().unwrap().success());
    let (a, b) = (records(&local), records(&remote));
    assert_eq!(result_of(&a[0].1), result_of(&b[0].1));
    assert!(!ck.exists(), "the checkpoint goes once the record exists");
}

#[test]
fn a_cancelled_task_saves_a_checkpoint_stays_stopped_and_a_resubmission_resumes_it() {
    if !cluster("slurm scancel") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let (local, remote) = (dir.path().join("local"), dir.path().join("slurm"));
    let steps = 20_000;
    let mut reference = in_background(&sac_job(&local, steps));
    let submit = || famjoco().args(sac_job(&remote, steps)).args(["--executor", "slurm", "--checkpoint-every", "1000"]).assert().success();
    submit();
    let ck = remote.join("jobs/p0000-sac-s0/checkpoint.ckpt");
    let t0 = std::time::Instant::now();
    while !ck.exists() {
        assert!(t0.elapsed().as_secs() < 300, "the task never checkpointed");
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    let arrays = std::fs::read_to_string(remote.join("slurm/arrays.jsonl")).unwrap();
    let id = serde_json::from_str::<serde_json::Value>(arrays.lines().next().unwrap()).unwrap()["id"].as_str().unwrap().to_string();
    assert!(std::process::Command::new("scancel").arg(&id).status().unwrap().success());
    // Gone from the queue, not requeued; unfinished, with its checkpoint.
    let t0 = std::time::Instant::now();
    loop {
        let o = std::process::Command::new("squeue").args(["-h", "-j", &id]).output().unwrap();
        if String::from_utf8_lossy(&o.stdout).trim().is_empty() {
            break;
        }
        assert!(t0.elapsed().as_secs() < 60, "the cancelled task is still queued");
        std::thread::sleep(std::time::Duration::from_millis(200));
    }
    std::thread::sleep(std::time::Duration::from_secs(3));
    let q = std::process::Command::new("squeue").args(["-h", "-j", &id]).output().unwrap();
    assert!(String::from_utf8_lossy(&q.stdout).trim().is_empty(), "a cancelled task must not requeue itself");
    let log = std::fs::read_to_string(remote.join("slurm/array-1-0.out")).unwrap();
    assert!(log.contains("checkpointed at env-step") && !log.contains("requeueing"), "{log}");
    famjoco().args(["status", remote.to_str().unwrap()]).assert().success().stdout(predicate::str::contains("1 checkpointed"));
    submit();
    wait(&remote, 600);
    assert!(reference.wait().unwrap().success());
    let (a, b) = (records(&local), records(&remote));
    assert_eq!(result_of(&a[0].1), result_of(&b[0].1));
    assert_eq!(b[0].1["resumed_at"].as_array().map(|v| v.len()), Some(1), "{}", b[0].1);
}

#[test]
fn an_external_method_runs_as_an_array_with_the_records_of_a_local_run() {
    if !cluster("slurm external method") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let (local, remote) = (dir.path().join("local"), dir.path().join("slurm"));
    let methods = fixture("external/methods.toml").display().to_string();
    let cartpole = fixture("cartpole_classic.toml").display().to_string();
    let args = ["run", "--family-file", &cartpole, "--methods", "heuristic,dqn", "--method-file", &methods, "--steps", "500"];
    let rest = ["--set", "dqn.learning_starts=100", "--eval-episodes", "2", "--rerun", "off", "--out"];
    famjoco().args(args).args(rest).arg(&local).assert().success();
    famjoco()
        .args(args)
        .args(["--executor", "slurm", "--slurm-time", "00:10:00"])
        .args(rest)
        .arg(&remote)
        .assert()
        .success()
        .stdout(predicate::str::contains("2 job(s) queued on Slurm (2 submitted now"));
    famjoco()
        .args(["status", remote.to_str().unwrap(), "--wait", "--poll", "1"])
        .timeout(std::time::Duration::from_secs(300))
        .assert()
        .success()
        .stdout(predicate::str::contains("2 jobs: 2 done"));
    let (a, b) = (records(&local), records(&remote));
    assert_eq!(a.iter().map(|r| r.0.as_str()).collect::<Vec<_>>(), ["p0000-dqn-s0.json", "p0000-heuristic-s0.json"]);
    for ((ka, ra), (_, rb)) in a.iter().zip(&b) {
        for field in ["eval_returns", "score", "status", "policy_digest"] {
            assert_eq!(ra[field], rb[field], "{ka}: {field}");
        }
    }
    assert_eq!(b[1].1["command"]["exit_status"], 0);
}
