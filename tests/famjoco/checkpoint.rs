//! Mid-job checkpoints through the binary: a run stopped with SIGTERM (its jobs save a
//! checkpoint and exit "checkpointed"), or killed outright with SIGKILL, and run again,
//! ends with the records of the uninterrupted run; checkpoints go once records exist.
use crate::common::*;
use std::io::Read;
use std::time::{Duration, Instant};

const JOB: &str = "p0000-sac-s0";

/// One SAC job on pendulum5's point 0, long enough to stop in the middle.
fn args(out: &Path, every: &str) -> Vec<String> {
    [
        "run",
        "pendulum5",
        "--points",
        "0",
        "--methods",
        "sac",
        "--steps",
        "4000",
        "--eval-episodes",
        "2",
        "--set",
        "sac.hidden=[32, 32]",
        "--set",
        "sac.learning_starts=300",
        "--set",
        "sac.batch_size=64",
        "--checkpoint-every",
        every,
        "--out",
        out.to_str().unwrap(),
    ]
    .map(String::from)
    .to_vec()
}

fn checkpoint(out: &Path) -> PathBuf {
    out.join("jobs").join(JOB).join("checkpoint.ckpt")
}

/// The env-step a checkpoint file was saved at (from its header).
fn saved_step(path: &Path) -> Option<u64> {
    let mut f = std::fs::File::open(path).ok()?;
    let mut magic = [0u8; 21];
    f.read_exact(&mut magic).ok()?;
    let mut n = [0u8; 8];
    f.read_exact(&mut n).ok()?;
    let mut h = vec![0u8; u64::from_le_bytes(n) as usize];
    f.read_exact(&mut h).ok()?;
    serde_json::from_slice::<serde_json::Value>(&h).ok()?["step"].as_u64()
}

fn record(out: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(out.join("records").join(format!("{JOB}.json"))).unwrap()).unwrap()
}

/// What must not change when a job is stopped and resumed.
fn result_of(r: &serde_json::Value) -> Vec<serde_json::Value> {
    [
        "status",
        "score",
        "score_raw",
        "mean_return",
        "eval_returns",
        "train_curve",
        "metrics",
        "train_steps",
        "train_episodes",
        "updates",
        "policy_digest",
        "warnings_train",
    ]
    .iter()
    .map(|k| r[*k].clone())
    .collect()
}

fn start(args: &[String]) -> std::process::Child {
    std::process::Command::new(assert_cmd::cargo::cargo_bin("famjoco"))
        .args(args)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap()
}

/// Wait until the job has saved a checkpoint past `step`.
fn wait_for_checkpoint(out: &Path, step: u64) -> u64 {
    let t0 = Instant::now();
    loop {
        if let Some(s) = saved_step(&checkpoint(out)).filter(|&s| s >= step) {
            return s;
        }
        assert!(t0.elapsed() < Duration::from_secs(300), "no checkpoint past env-step {step} appeared");
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn uninterrupted(dir: &Path) -> serde_json::Value {
    let out = dir.join("once");
    famjoco().args(args(&out, "off")).assert().success();
    let r = record(&out);
    assert_eq!(r["checkpoints"], 0);
    assert!(!checkpoint(&out).exists());
    r
}

#[test]
fn a_run_stopped_with_sigterm_checkpoints_its_job_and_resumes_to_the_uninterrupted_record() {
    let dir = tempfile::tempdir().unwrap();
    let want = uninterrupted(dir.path());
    let out = dir.path().join("stopped");
    let a = args(&out, "500");
    let mut run = start(&a);
    wait_for_checkpoint(&out, 1000);
    // While it trains, `status` sees the live job (it holds its job's lock) and the run.
    famjoco().args(["status", out.to_str().unwrap()]).assert().success().stdout(
        predicate::str::contains("1 jobs: 0 done, 0 failed or unstable, 1 running, 0 pending on Slurm, 0 checkpointed")
            .and(predicate::str::contains("a `famjoco run` holds the directory now"))
            .and(predicate::str::contains(format!("running: {JOB}, last checkpoint"))),
    );
    // A second process of the same job is refused before it writes anything.
    let spec = out.join("jobs").join(JOB).join("spec.json");
    famjoco().args(["job", spec.to_str().unwrap()]).assert().failure().stderr(predicate::str::contains(format!(
        "job {JOB}: another process is running it (it holds {})",
        out.join("jobs").join(JOB).join("job.lock").display()
    )));
    assert!(!out.join("records").join(format!("{JOB}.json")).exists(), "the refused process wrote a record");
    rustix::process::kill_process(rustix::process::Pid::from_child(&run), rustix::process::Signal::TERM).unwrap();
    let status = run.wait().unwrap();
    let mut err = String::new();
    run.stderr.take().unwrap().read_to_string(&mut err).unwrap();
    assert_eq!(status.code(), Some(1), "{err}");
    assert!(err.contains("the running jobs save checkpoints"), "{err}");
    assert!(err.contains(&format!("1 job(s) did not finish ({JOB} checkpointed at env-step")), "{err}");
    let step = saved_step(&checkpoint(&out)).unwrap();
    assert!(step > 1000 && step < 4000, "stopped at {step}");
    assert!(!out.join("records").join(format!("{JOB}.json")).exists(), "a stopped job has no record");
    // `status` counts it.
    famjoco()
        .args(["status", out.to_str().unwrap()])
        .assert()
        .success()
        .stdout(predicate::str::contains(
            "1 jobs: 0 done, 0 failed or unstable, 0 running, 0 pending on Slurm, 1 checkpointed (unfinished, resume from their checkpoint), 0 not started",
        ));

    famjoco().args(&a).assert().success();
    let got = record(&out);
    assert_eq!(result_of(&got), result_of(&want));
    assert_eq!(got["resumed_at"], serde_json::json!([step]));
    assert!(got["checkpoints"].as_u64().unwrap() >= 3, "{}", got["checkpoints"]);
    assert!(!checkpoint(&out).exists(), "the checkpoint is removed once the record exists");
    // One left beside a record (its job died between the two) goes with the next run.
    std::fs::write(checkpoint(&out), b"stale").unwrap();
    famjoco().args(&a).assert().success();
    assert!(!checkpoint(&out).exists(), "a checkpoint beside a record is removed");
    let log = std::fs::read_to_string(out.join("jobs").join(JOB).join("job.log")).unwrap();
    assert!(log.contains(&format!("famjoco job {JOB}: resuming from {} at env-step {step}", checkpoint(&out).display())), "{log}");
}

#[test]
fn a_run_killed_with_sigkill_resumes_its_job_from_the_last_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let want = uninterrupted(dir.path());
    let out = dir.path().join("killed");
    let a = args(&out, "700");
    let mut run = start(&a);
    let step = wait_for_checkpoint(&out, 1400);
    run.kill().unwrap(); // SIGKILL: the job dies with its run (no checkpoint on the way out)
    run.wait().unwrap();
    std::thread::sleep(Duration::from_millis(500));
    let last = saved_step(&checkpoint(&out)).unwrap();
    assert!(last >= step && last < 4000, "{last}");
    famjoco().args(&a).assert().success();
    let got = record(&out);
    assert_eq!(result_of(&got), result_of(&want));
    assert_eq!(got["resumed_at"], serde_json::json!([last]), "resumed from the last checkpoint, not from 0");
}

#[test]
fn a_job_process_asked_to_stop_exits_checkpointed_and_a_damaged_checkpoint_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("res");
    // Plan the job (0 steps to train would be no job; train it, then redo from its spec).
    famjoco().args(args(&out, "off")).assert().success();
    let spec = out.join("jobs").join(JOB).join("spec.json");
    std::fs::remove_file(out.join("records").join(format!("{JOB}.json"))).unwrap();
    let job = std::process::Command::new(assert_cmd::cargo::cargo_bin("famjoco"))
        .arg("job")
        .arg(&spec)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Signal it once it holds its job lock (its handlers are installed before it loads;
    // a fixed sleep lost that race on a loaded machine: SIGUSR1's default kills).
    let lock = out.join("jobs").join(JOB).join("job.lock");
    let t0 = Instant::now();
    while !std::fs::File::open(&lock).is_ok_and(|f| f.try_lock_shared().is_err()) {
        assert!(t0.elapsed() < Duration::from_secs(120), "the job never took {}", lock.display());
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(300));
    rustix::process::kill_process(rustix::process::Pid::from_child(&job), rustix::process::Signal::USR1).unwrap();
    let o = job.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(75), "{err}");
    assert!(err.contains("famjoco: stopped after a checkpoint at env-step"), "{err}");
    assert!(String::from_utf8_lossy(&o.stdout).contains("checkpointed "));
    assert!(!out.join("records").join(format!("{JOB}.json")).exists(), "no failure record for a checkpointed job");
    // A damaged checkpoint: an error naming the file and what to do.
    let ck = checkpoint(&out);
    let mut bytes = std::fs::read(&ck).unwrap();
    let k = bytes.len() / 2;
    bytes[k] ^= 0xff;
    std::fs::write(&ck, &bytes).unwrap();
    famjoco().arg("job").arg(&spec).assert().code(2).stderr(predicate::str::contains(format!(
        "checkpoint {}: damaged: checksum mismatch; delete it to restart this job from env-step 0",
        ck.display()
    )));
    // Another job's checkpoint where seed 1's belongs: set aside, not resumed from, and
    // said by the run and by `status` (not only in the job's log).
    bytes[k] ^= 0xff;
    std::fs::write(&ck, &bytes).unwrap();
    let other = out.join("jobs").join("p0000-sac-s1");
    std::fs::create_dir_all(&other).unwrap();
    std::fs::write(other.join("checkpoint.ckpt"), &bytes).unwrap();
    let stale = other.join("checkpoint.ckpt.stale");
    let note = format!(
        "note: 1 checkpoint(s) saved with other settings were set aside (their jobs restarted from env-step 0); delete them when they are not needed:\n  {}\n",
        stale.display()
    );
    let mut a = args(&out, "off");
    // (--retry-failed: the damaged checkpoint above left seed 0 a `failed` record.)
    a.extend(["--seeds", "2", "--retry-failed"].map(String::from));
    famjoco().args(&a).assert().success().stdout(predicate::str::contains(note.as_str()));
    assert!(stale.is_file() && !other.join("checkpoint.ckpt").exists());
    let r1: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("records").join("p0000-sac-s1.json")).unwrap()).unwrap();
    assert_eq!(r1["resumed_at"], serde_json::Value::Null, "seed 1 trained from env-step 0");
    famjoco().args(["status", out.to_str().unwrap()]).assert().success().stdout(predicate::str::contains(note.as_str()));
}
