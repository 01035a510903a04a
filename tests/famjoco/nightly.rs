//! `famjoco nightly` and `famjoco nightly-report` driven as a user would: a small suite
//! on the discrete cart-pole, a killed night rerun, planted regressions against the real
//! night, and suites that must be refused before anything runs.
use crate::common::*;

/// A suite of one entry: cart-pole PPO on one selected point, 2 seeds, 4 096 steps.
fn suite(dir: &Path, extra: &str) -> std::path::PathBuf {
    famjoco().args(["select", "cartpole", "--budget", "1", "--method", "m3", "--out"]).arg(dir.join("cp-1.toml")).assert().success();
    let path = dir.join("suite.toml");
    std::fs::write(
        &path,
        format!(
            "name = \"test\"\nbaseline_nights = 3\n\n[[entry]]\nname = \"cp\"\nfamily = \"cartpole\"\nselection = \"cp-1.toml\"\n\
             methods = [\"ppo\"]\nseeds = 2\nsteps = 4096\neval_episodes = 2\nmin_effect = 0.05\nset = [\"ppo.n_steps=512\"]\n{extra}"
        ),
    )
    .unwrap();
    path
}

fn history(dir: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(dir.join("history.jsonl")).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect()
}

#[test]
fn a_night_is_recorded_once_with_its_provenance_even_when_killed_and_rerun() {
    let dir = tempfile::tempdir().unwrap();
    let s = suite(dir.path(), "");
    let h = dir.path().join("hist");
    // Kill the night once its first job has a record.
    let mut child = std::process::Command::new(assert_cmd::cargo::cargo_bin("famjoco"))
        .args(["nightly", s.to_str().unwrap(), "--history", h.to_str().unwrap(), "--night", "2026-12-01", "--workers", "1"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let records = h.join("nights/2026-12-01/cp/records");
    let t0 = std::time::Instant::now();
    while std::fs::read_dir(&records).map(|d| d.count()).unwrap_or(0) < 1 {
        assert!(t0.elapsed().as_secs() < 120, "no job finished");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(!h.join("history.jsonl").exists(), "a killed night writes no history record");
    // Rerun: only the missing job trains; one record.
    famjoco()
        .args(["nightly", s.to_str().unwrap(), "--history", h.to_str().unwrap(), "--night", "2026-12-01", "--workers", "1"])
        .assert()
        .success()
        .stderr(predicate::str::contains("1 already finished, 1 to run"))
        .stdout(predicate::str::contains("cp ppo: ").and(predicate::str::contains("no regression")));
    // The same night again: nothing to train, still one record.
    famjoco().args(["nightly", s.to_str().unwrap(), "--history", h.to_str().unwrap(), "--night", "2026-12-01"]).assert().success();
    let recs = history(&h);
    assert_eq!(recs.len(), 1, "{recs:#?}");
    let r = &recs[0];
    assert_eq!((r["night"].as_str(), r["entry"].as_str(), r["complete"].as_bool()), (Some("2026-12-01"), Some("cp"), Some(true)));
    let p = &r["provenance"];
    assert_eq!(p["mujoco"], "2.2.2");
    assert!(p["cores"].as_u64().unwrap() >= 1 && !p["cpu"].as_str().unwrap().is_empty());
    assert!(p["libtorch"].as_str().unwrap().starts_with("2."), "{p}");
    let m = &r["methods"]["ppo"];
    assert_eq!(m["jobs"], 2);
    assert_eq!(m["seed_estimates"].as_array().unwrap().len(), 2);
    let (lo, est, hi) = (m["ci_low"].as_f64().unwrap(), m["estimate"].as_f64().unwrap(), m["ci_high"].as_f64().unwrap());
    assert!(lo <= est && est <= hi, "{m}");
    assert!(m["steps_per_second"].as_f64().unwrap() > 100.0, "{m}");
    // The report: trend charts and the summary.
    for f in ["report/README.md", "report/summary.json", "report/charts/cp-ppo-score.svg", "report/charts/cp-ppo-throughput.png"] {
        assert!(h.join(f).is_file(), "{f}");
    }
}

/// Earlier nights with a much better score and twice the throughput, on this machine and
/// with these settings: tonight is a score and a throughput regression, exit 1, listed.
#[test]
fn a_planted_regression_against_the_real_night_exits_1_and_is_listed() {
    let dir = tempfile::tempdir().unwrap();
    let s = suite(dir.path(), "");
    let h = dir.path().join("hist");
    let run = |night: &str| famjoco().args(["nightly", s.to_str().unwrap(), "--history", h.to_str().unwrap(), "--night", night]).assert();
    run("2026-12-10").success();
    let tonight = history(&h).remove(0);
    let mut lines = String::new();
    for d in 1..=4 {
        let mut r = tonight.clone();
        r["night"] = format!("2026-12-0{d}").into();
        let m = &mut r["methods"]["ppo"];
        let est = m["estimate"].as_f64().unwrap();
        let hi = est + 0.5;
        m["estimate"] = hi.into();
        m["ci_low"] = (hi - 0.01).into();
        m["ci_high"] = (hi + 0.01).into();
        m["steps_per_second"] = (m["steps_per_second"].as_f64().unwrap() * 2.0).into();
        lines += &format!("{r}\n");
    }
    lines += &format!("{tonight}\n");
    std::fs::write(h.join("history.jsonl"), lines).unwrap();
    run("2026-12-10")
        .code(1)
        .stderr(predicate::str::contains("2 regression(s) flagged on night 2026-12-10"))
        .stderr(predicate::str::contains("cp ppo Score: estimate"))
        .stderr(predicate::str::contains("cp ppo Throughput:").and(predicate::str::contains("ratio 0.5")));
    assert_eq!(history(&h).len(), 5, "the rerun night replaced its record");
    let out = dir.path().join("rep");
    famjoco()
        .args(["nightly-report", h.to_str().unwrap(), "--out", out.to_str().unwrap()])
        .assert()
        .success()
        .stdout(predicate::str::contains("1 series over 5 records, 1 flagged night(s)"));
    let md = std::fs::read_to_string(out.join("README.md")).unwrap();
    assert!(md.contains("2 regression(s) flagged on it") && md.contains("**score regression**, **throughput regression**"), "{md}");
    let summary: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["latest_night"], "2026-12-10");
    assert_eq!(summary["regressions_latest"].as_array().unwrap().len(), 2);
}

#[test]
fn a_bad_suite_is_refused_before_anything_runs() {
    let dir = tempfile::tempdir().unwrap();
    let h = dir.path().join("hist");
    let refuse = |extra: &str, edit: &dyn Fn(String) -> String, msg: &str| {
        let s = suite(dir.path(), extra);
        std::fs::write(&s, edit(std::fs::read_to_string(&s).unwrap())).unwrap();
        famjoco()
            .args(["nightly", s.to_str().unwrap(), "--history", h.to_str().unwrap()])
            .assert()
            .code(2)
            .stderr(predicate::str::contains(msg));
        assert!(!h.exists(), "nothing written for: {msg}");
    };
    let same = |t: String| t;
    refuse("", &|t| t.replace("family = \"cartpole\"", "family = \"cartpol\""), "entry `cp`: unknown family `cartpol`");
    refuse("", &|t| t.replace("[\"ppo\"]", "[\"ppo\", \"a2c\"]"), "entry `cp`: unknown method `a2c`");
    refuse("", &|t| t.replace("cp-1.toml", "nope.toml"), "nope.toml: cannot read: No such file or directory");
    refuse(
        "",
        &|t| t.replace("[\"ppo\"]", "[\"sac\"]").replace("[\"ppo.n_steps=512\"]", "[]"),
        "entry `cp`: method `sac` needs continuous actions; task `cartpole` has 2 discrete actions",
    );
    refuse("colour = 1\n", &same, "unknown field `colour`");
    refuse(
        "",
        &|t| t.replace("ppo.n_steps=512", "ppo.n_stepz=512"),
        "entry `cp`: --set ppo.n_stepz=512: ppo hyper-parameters: unknown field `n_stepz`",
    );
    refuse("", &|t| t.replace("family = \"cartpole\"", "family = \"pendulum5\""), "selection is for family `cartpole`, not `pendulum5`");
    // An entry's preset is checked like `--preset` (the Zoo has no Pendulum DQN, and
    // its cart-pole PPO overridden by the entry's `set` still resolves).
    refuse("preset = \"sb4\"\n", &same, "entry `cp`: --preset sb4: unknown preset (known: famjoco, sb3, zoo)");
    refuse(
        "preset = \"zoo\"\n",
        &|t| t.replace("ppo.n_steps=512", "ppo.n_envs=0"),
        "entry `cp`: --set ppo.n_envs=0: ppo hyper-parameters: n_envs = 0: must lie in [1, 256]",
    );
}

/// The shipped suites pass `--check`; every scheduling example in `contrib/` runs the
/// shipped suite with a history, on a well-formed schedule.
#[test]
fn shipped_suites_check_and_the_scheduling_examples_are_well_formed() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    for suite in ["suites/nightly.toml", "suites/nightly-cluster.toml"] {
        famjoco()
            .args(["nightly", root.join(suite).to_str().unwrap(), "--history", "/nonexistent/never-written", "--check"])
            .assert()
            .success()
            .stdout(predicate::str::contains("all checked"));
    }
    let read = |p: &str| std::fs::read_to_string(root.join(p)).unwrap();
    let runs_suite = |text: &str, suite: &str| text.contains(&format!("scripts/famjoco nightly {suite} --history "));
    // cron and scrontab: five time fields, then the command.
    for (file, suite) in [
        ("contrib/cron/famjoco-nightly.crontab", "suites/nightly.toml"),
        ("contrib/slurm/famjoco-nightly.scrontab", "suites/nightly-cluster.toml"),
    ] {
        let text = read(file);
        let line = text.lines().find(|l| !l.starts_with('#') && l.contains("famjoco nightly")).expect(file);
        let fields: Vec<&str> = line.split_whitespace().collect();
        let ranges = [(0, 59), (0, 23), (1, 31), (1, 12), (0, 7)];
        for (f, (lo, hi)) in fields[..5].iter().zip(ranges) {
            assert!(*f == "*" || f.parse::<u32>().is_ok_and(|v| v >= lo && v <= hi), "{file}: time field `{f}`");
        }
        assert!(runs_suite(line, suite), "{file}: {line}");
    }
    assert!(read("contrib/slurm/famjoco-nightly.scrontab").lines().any(|l| l.starts_with("#SCRON --time=")));
    // systemd: the service runs the suite once; the timer names it and a calendar time.
    let service = read("contrib/systemd/famjoco-nightly.service");
    assert!(service.contains("Type=oneshot") && runs_suite(&service, "suites/nightly.toml"), "{service}");
    let timer = read("contrib/systemd/famjoco-nightly.timer");
    assert!(timer.contains("OnCalendar=*-*-* 02:30:00") && timer.contains("Unit=famjoco-nightly.service"), "{timer}");
    if let Ok(out) = std::process::Command::new("systemd-analyze").args(["calendar", "*-*-* 02:30:00"]).output() {
        assert!(out.status.success(), "systemd-analyze rejects the timer's calendar");
    }
    // GitHub Actions: a nightly schedule and the small suite.
    let wf = read("contrib/github/nightly.yml");
    assert!(wf.contains("- cron: \"30 2 * * *\"") && runs_suite(&wf, "suites/nightly.toml"), "{wf}");
}

/// A history famjoco cannot read or write is the machine's problem, not the user's
/// input: exit status 1, naming the file.
#[test]
fn a_history_that_cannot_be_read_or_written_exits_1() {
    let dir = tempfile::tempdir().unwrap();
    let h = dir.path().join("hist");
    // Its file cannot be read (a directory where the file should be).
    std::fs::create_dir_all(h.join("history.jsonl")).unwrap();
    let out = dir.path().join("rep");
    famjoco()
        .args(["nightly-report", h.to_str().unwrap(), "--out", out.to_str().unwrap()])
        .assert()
        .code(1)
        .stderr(predicate::str::contains(h.join("history.jsonl").to_str().unwrap()));
    // The report cannot be written (a read-only filesystem, even for root).
    let good = dir.path().join("good");
    let s = suite(dir.path(), "");
    famjoco().args(["nightly", s.to_str().unwrap(), "--history", good.to_str().unwrap(), "--night", "2026-12-02"]).assert().success();
    famjoco()
        .args(["nightly-report", good.to_str().unwrap(), "--out", "/proc/famjoco-report"])
        .assert()
        .code(1)
        .stderr(predicate::str::contains("/proc/famjoco-report"));
}

/// A night's name and label name directories under the history: never a path.
#[test]
fn night_names_and_labels_are_not_paths() {
    let dir = tempfile::tempdir().unwrap();
    let s = suite(dir.path(), "");
    let h = dir.path().join("hist");
    for args in [["--night", "../../x"], ["--night", ""], ["--label", "../../../y"], ["--label", "a/b"]] {
        famjoco()
            .args(["nightly", s.to_str().unwrap(), "--history", h.to_str().unwrap()])
            .args(args)
            .assert()
            .code(2)
            .stderr(predicate::str::contains(format!("{} {:?}: must be 1-64 ASCII letters", args[0], args[1])));
    }
    assert!(!h.exists() && !dir.path().join("x").exists(), "nothing written");
}

/// A suite entry may name a methods file: its external methods are trended like the
/// built-ins (here the Perl-policy heuristic of `tests/fixtures/external/`).
#[test]
fn a_suite_entry_trends_an_external_method_from_its_methods_file() {
    let dir = tempfile::tempdir().unwrap();
    let s = suite(dir.path(), "");
    let methods = fixture("external/methods.toml").display().to_string();
    let text = std::fs::read_to_string(&s)
        .unwrap()
        .replace("methods = [\"ppo\"]", &format!("methods = [\"heuristic\", \"ppo\"]\nmethod_file = {methods:?}"));
    std::fs::write(&s, text).unwrap();
    let h = dir.path().join("hist");
    famjoco()
        .args(["nightly", s.to_str().unwrap(), "--history", h.to_str().unwrap(), "--night", "2026-12-01"])
        .assert()
        .success()
        .stdout(predicate::str::contains("cp heuristic: ").and(predicate::str::contains("cp ppo: ")));
    let recs = history(&h);
    assert_eq!(recs[0]["methods"]["heuristic"]["jobs"], 2, "{:#?}", recs[0]);
    // An unknown name lists the file's methods; a missing file is named.
    let bad = std::fs::read_to_string(&s).unwrap().replace("[\"heuristic\",", "[\"heuristik\",");
    std::fs::write(&s, bad).unwrap();
    famjoco().args(["nightly", s.to_str().unwrap(), "--history", h.to_str().unwrap(), "--check"]).assert().code(2).stderr(
        predicate::str::contains(format!(
            "entry `cp`: unknown method `heuristik` (known: sac, td3, ppo, trpo, dqn, ars, heuristic, tiny-rs (from {methods}))"
        )),
    );
}
