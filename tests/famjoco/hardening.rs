//! Hostile and clumsy input, through the binary: killed runs leave no job behind, `--out`
//! never touches what famjoco did not write, and every bad input is a clean error
//! (status 2 and a message naming the file, field and value), never a panic, a NaN or a
//! silent wrong result.
use crate::common::*;
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// A shipped family file with edits, written to `dir`; returns its path.
fn edited(dir: &Path, family: &str, edits: &[(&str, &str)]) -> String {
    let mut text = std::fs::read_to_string(repo(&format!("families/{family}.toml"))).unwrap();
    for (from, to) in edits {
        assert!(text.contains(from), "fixture edit `{from}` not found");
        text = text.replacen(from, to, 1);
    }
    let p = dir.join(format!("{family}.toml"));
    std::fs::write(&p, text).unwrap();
    p.display().to_string()
}

/// Every file under `root` (not following links): relative path → bytes, or the
/// link's target for a symbolic link.
fn tree(root: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            let rel = p.strip_prefix(root).unwrap().display().to_string();
            let t = e.file_type().unwrap();
            if t.is_symlink() {
                out.insert(rel, std::fs::read_link(&p).unwrap().display().to_string().into_bytes());
            } else if t.is_dir() {
                out.insert(rel + "/", Vec::new());
                stack.push(p);
            } else {
                out.insert(rel, std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

/// The arguments of a small, fast run (PPO, 256 env-steps) of pendulum5 into `out`.
fn tiny_run(out: &Path, points: &str) -> Vec<String> {
    [
        "run",
        "pendulum5",
        "--methods",
        "ppo",
        "--points",
        points,
        "--steps",
        "256",
        "--set",
        "ppo.n_steps=128",
        "--eval-episodes",
        "1",
        "--rerun",
        "off",
        "--out",
    ]
    .iter()
    .map(|s| s.to_string())
    .chain([out.display().to_string()])
    .collect()
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

// ----- 1. no job outlives its run -------------------------------------------------

/// Pids of live `famjoco job` processes whose spec lies under `out`.
fn job_processes(out: &Path) -> Vec<u32> {
    let needle = out.display().to_string();
    let mut pids = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else { continue };
        let Ok(cmd) = std::fs::read(e.path().join("cmdline")) else { continue };
        let args: Vec<String> = cmd.split(|b| *b == 0).map(|a| String::from_utf8_lossy(a).to_string()).collect();
        let zombie = std::fs::read_to_string(e.path().join("stat"))
            .is_ok_and(|s| s.rsplit(')').next().is_some_and(|r| r.trim_start().starts_with('Z')));
        if !zombie && args.len() >= 3 && args[1] == "job" && args[2].starts_with(&needle) {
            pids.push(pid);
        }
    }
    pids
}

/// Start a run of two long PPO jobs, wait until both job processes train, kill the run
/// with `signal`, and assert that within 2 s no job process of the directory is alive.
fn kill_run_while_jobs_train(out: &Path, signal: &str) -> Vec<String> {
    let args: Vec<String> = [
        "run",
        "pendulum5",
        "--methods",
        "ppo",
        "--points",
        "0,1",
        "--steps",
        "60000",
        "--eval-episodes",
        "1",
        "--workers",
        "2",
        "--rerun",
        "off",
        "--out",
    ]
    .iter()
    .map(|s| s.to_string())
    .chain([out.display().to_string()])
    .collect();
    let bin = assert_cmd::cargo::cargo_bin("famjoco");
    let mut run = std::process::Command::new(&bin)
        .args(&args)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while job_processes(out).len() < 2 {
        assert!(t0.elapsed() < Duration::from_secs(60), "the job processes did not start");
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(1500)); // well into training
    assert!(std::fs::read_dir(out.join("records")).unwrap().next().is_none(), "60 000 PPO steps finished within 1.5 s?");
    let st = std::process::Command::new("kill").args([signal, &run.id().to_string()]).status().unwrap();
    assert!(st.success());
    run.wait().unwrap();
    let killed = Instant::now();
    while !job_processes(out).is_empty() {
        assert!(killed.elapsed() < Duration::from_secs(2), "job processes {:?} outlived their run ({signal}) by 2 s", job_processes(out));
        std::thread::sleep(Duration::from_millis(20));
    }
    args
}

#[test]
fn sigkill_of_the_run_kills_its_jobs_and_the_resume_writes_one_record_per_job() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("res");
    let args = kill_run_while_jobs_train(&out, "-KILL");
    // Nothing appears later either: no orphan finishes behind the resume's back.
    std::thread::sleep(Duration::from_millis(500));
    assert!(std::fs::read_dir(out.join("records")).unwrap().next().is_none(), "an orphan wrote a record");
    famjoco().args(&args).assert().success();
    let recs: Vec<String> =
        std::fs::read_dir(out.join("records")).unwrap().flatten().map(|e| e.file_name().to_string_lossy().to_string()).collect();
    let mut sorted = recs.clone();
    sorted.sort();
    assert_eq!(sorted, vec!["p0000-ppo-s0.json", "p0001-ppo-s0.json"], "exactly one record per job, no temporary files");
    for r in &recs {
        assert_eq!(json(&out.join("records").join(r))["status"], "ok");
    }
}

#[test]
fn sigterm_of_the_run_kills_its_jobs() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("res");
    kill_run_while_jobs_train(&out, "-TERM");
}

/// Records of `out` (file names, sorted).
fn record_names(out: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(out.join("records"))
        .map(|d| d.flatten().map(|e| e.file_name().to_string_lossy().to_string()).collect())
        .unwrap_or_default();
    v.sort();
    v
}

#[test]
fn a_stop_between_jobs_exits_1_saying_which_jobs_did_not_finish() {
    // SIGTERM the moment the first record appears: its worker is between that job and
    // the next. The run must not pass for complete (it did, with a mean over the one
    // finished point, 4 of 4 times): status 1, the stop said, the rest listed.
    for attempt in 0..3 {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("res");
        let mut args = tiny_run(&out, "all");
        args.extend(["--workers", "1"].map(String::from));
        let run = std::process::Command::new(assert_cmd::cargo::cargo_bin("famjoco"))
            .args(&args)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let t0 = Instant::now();
        while record_names(&out).iter().all(|n| !n.ends_with(".json")) {
            assert!(t0.elapsed() < Duration::from_secs(120), "no job finished");
            std::thread::sleep(Duration::from_millis(1));
        }
        rustix::process::kill_process(rustix::process::Pid::from_child(&run), rustix::process::Signal::TERM).unwrap();
        let o = run.wait_with_output().unwrap();
        let (out_text, err) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
        let done = record_names(&out).len();
        assert!(done < 5, "attempt {attempt}: every job finished after the stop ({done} records)\n{err}");
        assert_eq!(o.status.code(), Some(1), "attempt {attempt}: {err}");
        assert!(err.contains("famjoco run: stopping"), "attempt {attempt}: {err}");
        assert!(err.contains(&format!("{} job(s) did not finish (", 5 - done)), "attempt {attempt}: {err}");
        assert!(!out_text.contains("NaN"), "{out_text}");
        assert!(out_text.contains(&format!("({done}/5 points)")), "the mean says it is partial: {out_text}");
    }
}

#[test]
fn a_resume_is_refused_while_jobs_of_an_earlier_run_are_alive() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("res");
    let args = tiny_run(&out, "0");
    famjoco().args(&args).assert().success();
    // A live job holds the directory's job lock (shared), as an orphan would.
    let lock = std::fs::File::open(out.join(".jobs.lock")).unwrap();
    lock.lock_shared().unwrap();
    famjoco().args(&args).assert().code(2).stderr(predicate::str::contains("job processes of an earlier run are still alive"));
    drop(lock);
    famjoco().args(&args).assert().success();
}

// ----- 2. `--out` never touches what famjoco did not write -------------------------

#[test]
fn a_foreign_non_empty_out_directory_is_refused_and_left_byte_identical() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("mine");
    std::fs::create_dir_all(out.join("records")).unwrap();
    std::fs::create_dir_all(out.join("jobs/p0000-ppo-s0")).unwrap();
    std::fs::write(out.join("pendulum.xml"), "<mujoco>my own model</mujoco>").unwrap();
    std::fs::write(out.join("records/.notes.tmp"), "mine").unwrap();
    std::fs::write(out.join("jobs/p0000-ppo-s0/.draft.tmp7"), "mine too").unwrap();
    let before = tree(&out);
    let o = out.display().to_string();
    famjoco()
        .args(tiny_run(&out, "0"))
        .assert()
        .code(2)
        .stderr(predicate::str::contains(format!("{o}: exists, is not empty and is not a famjoco results directory")));
    assert_eq!(tree(&out), before);
    // An empty directory is fine.
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    famjoco().args(tiny_run(&empty, "0")).assert().success();
}

#[test]
fn the_sweep_removes_only_famjocos_temporary_files_and_never_follows_links() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("res");
    let args = tiny_run(&out, "0");
    famjoco().args(&args).assert().success();
    // Outside the results directory: files a sweep through a link would delete.
    let outside = dir.path().join("outside");
    std::fs::create_dir(&outside).unwrap();
    std::fs::write(outside.join(".spec.json.famjoco-tmp.123"), "not famjoco's").unwrap();
    std::fs::write(outside.join(".x.tmp1"), "not famjoco's").unwrap();
    std::os::unix::fs::symlink(&outside, out.join("jobs/elsewhere")).unwrap();
    std::os::unix::fs::symlink(outside.join(".x.tmp1"), out.join("records/.link.famjoco-tmp.5")).unwrap();
    // Inside: a user's dot-file, and a real leftover of an interrupted write.
    std::fs::write(out.join("records/.notes.tmp"), "mine").unwrap();
    std::fs::write(out.join("records/.p0003-ppo-s0.json.famjoco-tmp.999"), "{").unwrap();
    let outside_before = tree(&outside);
    famjoco().args(&args).assert().success();
    assert_eq!(tree(&outside), outside_before, "the sweep left the results directory");
    assert!(out.join("records/.notes.tmp").exists(), "a file famjoco did not name was deleted");
    assert!(out.join("records/.link.famjoco-tmp.5").symlink_metadata().is_ok(), "a link was removed or followed");
    assert!(!out.join("records/.p0003-ppo-s0.json.famjoco-tmp.999").exists(), "famjoco's own leftover stayed");
    // A job directory that is a link out of the results directory is refused.
    std::os::unix::fs::symlink(&outside, out.join("jobs/p0001-ppo-s0")).unwrap();
    famjoco().args(tiny_run(&out, "0,1")).assert().code(2).stderr(predicate::str::contains("jobs/p0001-ppo-s0: is a symbolic link"));
    assert_eq!(tree(&outside), outside_before);
}

#[test]
fn a_model_named_like_famjocos_files_does_not_overwrite_them() {
    let dir = tempfile::tempdir().unwrap();
    let fam = dir.path().join("fam");
    std::fs::create_dir(&fam).unwrap();
    std::fs::copy(repo("models/pendulum.xml"), fam.join("family.toml")).unwrap();
    let text = std::fs::read_to_string(repo("tests/fixtures/tiny_pendulum.toml"))
        .unwrap()
        .replace("model = \"pendulum.xml\"", "model = \"family.toml\"");
    std::fs::write(fam.join("f.toml"), text).unwrap();
    let out = dir.path().join("res");
    famjoco()
        .args([
            "run",
            "--family-file",
            fam.join("f.toml").to_str().unwrap(),
            "--methods",
            "ppo",
            "--steps",
            "128",
            "--set",
            "ppo.n_steps=128",
            "--eval-episodes",
            "1",
            "--rerun",
            "off",
            "--out",
            out.to_str().unwrap(),
        ])
        .assert()
        .success();
    let copy = std::fs::read_to_string(out.join("family.toml")).unwrap();
    assert!(copy.contains("name = \"tiny_pendulum\"") && copy.contains("model = \"model.xml\""), "{copy}");
    assert_eq!(std::fs::read(out.join("model.xml")).unwrap(), std::fs::read(repo("models/pendulum.xml")).unwrap());
    famjoco().args(["aggregate", out.to_str().unwrap(), "--reps", "10"]).assert().success();
}

// ----- 3, 5, 6, 7, 9: family files ----------------------------------------------------

#[test]
fn a_family_name_is_a_safe_identifier() {
    let d = tempfile::tempdir().unwrap();
    for name in ["../../x", "/tmp/abs", "a/b", ".hidden", ""] {
        let p = edited(d.path(), "pendulum5", &[("name = \"pendulum5\"", &format!("name = {name:?}"))]);
        fails_with(&["show", "--family-file", &p], &format!("pendulum5.toml: field `name` = {name:?}: "));
    }
    // Non-ASCII letters are refused, and the message says ASCII (it said "letters").
    let p = edited(d.path(), "pendulum5", &[("name = \"pendulum5\"", "name = \"pendülum\"")]);
    fails_with(
        &["show", "--family-file", &p],
        "field `name` = \"pendülum\": must be 1-64 characters of ASCII letters, ASCII digits, `_`, `-` and `.`, starting with an ASCII letter or digit",
    );
}

#[test]
fn a_family_of_a_billion_points_is_refused_before_anything_is_allocated() {
    let d = tempfile::tempdir().unwrap();
    let p = edited(
        d.path(),
        "pendulum",
        &[
            ("values = [0.4, 1, 1.5, 2, 3, 4]", "range = { min = 0.1, max = 4, num = 1000 }"),
            ("values = [0.5, 1, 2, 4, 7, 10]", "range = { min = 0.5, max = 10, num = 1000 }"),
            ("values = [2, 5, 10, 12, 15]", "range = { min = 2, max = 15, num = 1000 }"),
        ],
    );
    let t0 = Instant::now();
    fails_with(
        &["show", "--family-file", &p],
        "pendulum.toml: the grid of mass (1000) × length (1000) × gravity (1000) has more than 100000 points",
    );
    fails_with(&["points", "--family-file", &p], "has more than 100000 points (the most a family may have)");
    assert!(t0.elapsed() < Duration::from_secs(10));
    let p = edited(d.path(), "pendulum", &[("values = [0.4, 1, 1.5, 2, 3, 4]", "range = { min = 0.1, max = 4, num = 1000000000000 }")]);
    fails_with(&["show", "--family-file", &p], "has more than 100000 points");
}

#[test]
fn an_empty_or_missing_model_file_is_named() {
    let d = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(repo("tests/fixtures/tiny_pendulum.toml")).unwrap();
    std::fs::write(d.path().join("empty.xml"), "").unwrap();
    let f = d.path().join("f.toml");
    std::fs::write(&f, text.replace("model = \"pendulum.xml\"", "model = \"empty.xml\"")).unwrap();
    fails_with(
        &["check", "--family-file", f.to_str().unwrap()],
        &format!("f.toml: field `model` = \"empty.xml\": {} is empty", d.path().join("empty.xml").display()),
    );
    // A path with directories must exist: no silent fall-back to the shipped model.
    std::fs::write(&f, text.replace("model = \"pendulum.xml\"", "model = \"models/pendulum.xml\"")).unwrap();
    fails_with(
        &["check", "--family-file", f.to_str().unwrap()],
        &format!("f.toml: field `model` = \"models/pendulum.xml\": {} does not exist", d.path().join("models/pendulum.xml").display()),
    );
}

#[test]
fn special_points_must_be_finite() {
    let d = tempfile::tempdir().unwrap();
    for v in ["nan", "inf", "-inf"] {
        let p =
            edited(d.path(), "pendulum5", &[("nominal = { mass = 1, length = 1 }", &format!("nominal = {{ mass = {v}, length = 1 }}"))]);
        fails_with(&["show", "--family-file", &p], &format!("special.nominal.mass = {}: must be a finite number", v.replace("nan", "NaN")));
    }
}

#[test]
fn physically_invalid_contexts_are_refused_per_target() {
    let d = tempfile::tempdir().unwrap();
    let cases: &[(&str, &str, &str, &str)] = &[
        (
            "half_cheetah",
            "values = [0.1, 0.3, 0.6, 1.0]",
            "values = [-0.1, 0.3]",
            "features[2] (`friction`).values: -0.1 is not physical: a friction coefficient must be >= 0",
        ),
        (
            "pendulum",
            "values = [2, 5, 10, 12, 15]",
            "values = [2, 1e300]",
            "features[2] (`gravity`).values: 1e300 is not physical: a gravity magnitude must be within [0, 1000] m/s²",
        ),
        (
            "half_cheetah",
            "values = [-2, -5, -9.8, -12, -15]",
            "values = [-2, -5000]",
            "features[0] (`gravity`).values: -5000 is not physical: gravity z must be within [-1000, 1000] m/s²",
        ),
        (
            "pendulum",
            "values = [0.4, 1, 1.5, 2, 3, 4]",
            "values = [-1, 1]",
            "features[0] (`mass`).values: -1 is not physical: a mass must be > 0",
        ),
        (
            "pendulum",
            "values = [0.4, 1, 1.5, 2, 3, 4]",
            "values = [0, 1]",
            "features[0] (`mass`).values: 0 is not physical: a mass must be > 0",
        ),
        (
            "swimmer5",
            "[0.05, 0.05, 0.05],",
            "[0.0, 0.05, 0.05],",
            "points.contexts[3][0] (`radius1`): 0 is not physical: a radius must be > 0",
        ),
        (
            "cartpole",
            "values = [1, 50, 100]",
            "values = [0, 50]",
            "features[3] (`force_magnifier`).values: 0 is not physical: a gear must be non-zero",
        ),
        (
            "pendulum",
            r#"formula = "2 * max(1, mass * length^2)""#,
            r#"formula = "2 * max(1, mass * lenght^2)""#,
            "derived[0] (`torque_limit`).formula = \"2 * max(1, mass * lenght^2)\": unknown name `lenght` (the family's features: mass, length, gravity)",
        ),
        (
            "pendulum",
            r#"formula = "2 * max(1, mass * length^2)""#,
            r#"formula = "2 * (mass - 1)""#,
            "derived[0] (`torque_limit`) at point 0 ([0.4, 0.5, 2.0]): -1.2 is not physical: a control limit must be > 0",
        ),
        (
            "pendulum",
            r#"formula = "8 * max(1, sqrt(gravity / 10 / length))""#,
            r#"formula = "8 / (gravity - 2)""#,
            "derived[1] (`max_speed`).formula = \"8 / (gravity - 2)\" is inf at point 0 ([0.4, 0.5, 2.0])",
        ),
        (
            "pendulum5",
            "source = { nominal =",
            "source = { typical = \"x\", nominal =",
            "special.source.typical: not a special point (nominal, generic, simplified)",
        ),
    ];
    for (fam, from, to, msg) in cases {
        let p = edited(d.path(), fam, &[(from, to)]);
        fails_with(&["show", "--family-file", &p], &format!("{fam}.toml: {msg}"));
    }
}

#[test]
fn a_context_whose_physics_blows_up_is_marked_unstable_never_scored() {
    // A hinge spring of 1e9 N·m/rad under the explicit Euler integrator: MuJoCo
    // accepts the model, then resets the simulation (bad qacc) to its initial state,
    // which on the pendulum is upright: a silent, nearly perfect score.
    let d = tempfile::tempdir().unwrap();
    let stiff = std::fs::read_to_string(repo("models/pendulum.xml"))
        .unwrap()
        .replace(r#"<joint name="hinge" type="hinge""#, r#"<joint name="hinge" type="hinge" stiffness="1e9""#)
        // No velocity clip: the task's clip would otherwise tame the blow-up.
        .replace(r#"<numeric name="max_speed" data="8"/>"#, r#"<numeric name="max_speed" data="1e30"/>"#);
    std::fs::write(d.path().join("stiff.xml"), stiff).unwrap();
    let fam = d.path().join("f.toml");
    std::fs::write(
        &fam,
        std::fs::read_to_string(repo("tests/fixtures/tiny_pendulum.toml"))
            .unwrap()
            .replace("model = \"pendulum.xml\"", "model = \"stiff.xml\""),
    )
    .unwrap();
    let fam = fam.to_str().unwrap();
    let o = famjoco()
        .args(["rollout", "--family-file", fam, "--point", "0", "--policy", "random", "--episodes", "1"])
        .assert()
        .success()
        .get_output()
        .stdout
        .clone();
    let o = String::from_utf8(o).unwrap();
    assert!(o.contains("bad_qacc") && o.contains("INVALID: MuJoCo reset the simulation"), "{o}");
    let out = d.path().join("res");
    famjoco()
        .args([
            "run",
            "--family-file",
            fam,
            "--points",
            "0",
            "--methods",
            "ppo",
            "--steps",
            "128",
            "--set",
            "ppo.n_steps=128",
            "--eval-episodes",
            "1",
            "--rerun",
            "off",
            "--out",
            out.to_str().unwrap(),
        ])
        .assert()
        .code(1)
        .stdout(predicate::str::contains("unstable"))
        .stderr(predicate::str::contains("p0000-ppo-s0: MuJoCo reset the simulation"));
    let r = json(&out.join("records/p0000-ppo-s0.json"));
    assert_eq!(r["status"], "unstable");
    assert!(r["score"].is_null() && r["score_raw"].is_null(), "{r}");
}

// ----- 4, 7: aggregation input -------------------------------------------------------

fn csv(dir: &Path, text: &str) -> String {
    let p = dir.join("scores.csv");
    std::fs::write(&p, text).unwrap();
    p.display().to_string()
}

#[test]
fn bootstrap_options_are_validated_when_parsed() {
    let d = tempfile::tempdir().unwrap();
    let t = csv(d.path(), "point,method,seed,score\n0,a,0,-100\n1,a,0,-200\n");
    let fam = repo("tests/fixtures/tiny_pendulum.toml").display().to_string();
    let base = ["--family-file", fam.as_str()];
    for (cmd, flag, value, msg) in [
        ("aggregate", "--reps", "0", "must be at least 1"),
        ("aggregate", "--level", "1.5", "1.5 is not an interval level"),
        ("aggregate", "--level", "nan", "NaN is not an interval level"),
        ("aggregate", "--level", "0", "0 is not an interval level"),
        ("aggregate", "--level", "1", "1 is not an interval level"),
        ("report", "--reps", "0", "must be at least 1"),
        ("report", "--sensitivity-reps", "0", "must be at least 1"),
        ("profile", "--reps", "0", "must be at least 1"),
        ("sensitivity", "--reps", "0", "must be at least 1"),
        ("sensitivity", "--restarts", "0", "must be at least 1"),
    ] {
        let mut args = vec![cmd, t.as_str()];
        args.extend(base);
        args.extend([flag, value]);
        if cmd == "report" {
            args.extend(["--out", "/nonexistent-famjoco-report"]);
        }
        famjoco()
            .args(&args)
            .assert()
            .code(2)
            .stdout("")
            .stderr(predicate::str::contains(format!("invalid value '{value}' for '{flag}")).and(predicate::str::contains(msg)));
    }
}

#[test]
fn every_count_and_size_is_bounded_before_anything_runs() {
    // Each of these aborted on allocation after training (and again on every rerun),
    // panicked, looped forever or wrote job directories until the disk was full.
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("res");
    let o = out.to_str().unwrap();
    let run = |extra: &[&str]| {
        let mut a = vec!["run", "pendulum5", "--methods", "sac", "--points", "0", "--out", o];
        a.extend(extra);
        a.iter().map(|s| s.to_string()).collect::<Vec<_>>()
    };
    for (extra, msg) in [
        (&["--eval-episodes", "10000000000000"][..], "invalid value '10000000000000' for '--eval-episodes <EVAL_EPISODES>': at most 10000"),
        (&["--seeds", "1000000000000000000"], "invalid value '1000000000000000000' for '--seeds <SEEDS>': at most 10000"),
        (&["--steps", "100000000000"], "invalid value '100000000000' for '--steps <STEPS>': at most 10000000000"),
        (&["--threads", "100000"], "invalid value '100000' for '--threads <THREADS>': at most 1024"),
        (&["--checkpoint-every", "18446744073709551615s"], "more than ten years"),
        (
            &["--set", "sac.batch_size=1000000000000"],
            "--set sac.batch_size=1000000000000: sac hyper-parameters: batch_size = 1000000000000: must lie in [1, 65536]",
        ),
        (&["--set", "sac.buffer_size=100000000000"], "buffer_size = 100000000000: must lie in [1, 10000000]"),
        (&["--set", "sac.hidden=[100000000]"], "sac hyper-parameters: hidden = [100000000]: give 1-8 layer sizes, each in [1, 4096]"),
        (
            &["--set", "sac.log_std_min=2", "--set", "sac.log_std_max=-20"],
            "sac hyper-parameters: log_std_min = 2 must be less than log_std_max = -20",
        ),
    ] {
        let args = run(extra);
        famjoco().args(&args).assert().code(2).stdout("").stderr(predicate::str::contains(msg));
        assert!(!out.exists(), "{extra:?}: wrote {}", out.display());
    }
    let mut ppo = run(&["--set", "ppo.n_steps=100000000"]);
    ppo[3] = "ppo".into();
    famjoco().args(&ppo).assert().code(2).stderr(predicate::str::contains("n_steps = 100000000: must lie in [2, 1048576]"));
    // Jobs in all: points × methods × seeds.
    let d2 = tempfile::tempdir().unwrap();
    let grid = edited(d2.path(), "half_cheetah", &[]);
    famjoco()
        .args(["run", "--family-file", &grid, "--methods", "sac,td3,ppo", "--seeds", "10000", "--out", o])
        .assert()
        .code(2)
        .stderr(predicate::str::contains("points × methods × seeds = 3600000: at most 1000000"));
    // A family's episode length.
    let long = edited(d2.path(), "pendulum5", &[("episode_steps = 200", "episode_steps = 1000000000000")]);
    fails_with(&["show", "--family-file", &long], "field `episode_steps` = 1000000000000: must lie in [1, 1000000]");
}

#[test]
fn csv_tables_refuse_nan_features_and_duplicate_columns() {
    let d = tempfile::tempdir().unwrap();
    let fam = repo("tests/fixtures/tiny_pendulum.toml").display().to_string();
    let t = csv(d.path(), "point,method,seed,score,mass\n0,a,0,-100,NaN\n1,a,0,-200,2\n");
    fails_with(&["aggregate", &t, "--family-file", &fam], "scores.csv: row 2: mass `NaN` is not a finite number");
    let t = csv(d.path(), "point,method,seed,score,score\n0,a,0,-100,-5\n1,a,0,-200,-6\n");
    fails_with(&["aggregate", &t, "--family-file", &fam], "scores.csv: column `score` appears twice in the header (columns 4 and 5)");
}

// ----- 8: exit codes ---------------------------------------------------------------

#[test]
fn a_rerun_over_failed_records_exits_1_listing_them() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("res");
    let args = tiny_run(&out, "0,1");
    famjoco().args(&args).assert().success();
    let rp = out.join("records/p0001-ppo-s0.json");
    let mut r = json(&rp);
    r["status"] = "failed".into();
    r["reason"] = "exit status 3: MuJoCo engine error".into();
    std::fs::write(&rp, serde_json::to_vec_pretty(&r).unwrap()).unwrap();
    famjoco().args(&args).assert().code(1).stdout(predicate::str::contains("failed")).stderr(
        predicate::str::contains("1 job(s) failed")
            .and(predicate::str::contains("p0001-ppo-s0: exit status 3: MuJoCo engine error (an earlier run)")),
    );
    let mut retry = args.clone();
    retry.push("--retry-failed".into());
    famjoco().args(&retry).assert().success();
    assert_eq!(json(&rp)["status"], "ok");
}

#[test]
fn a_missing_hyper_file_is_a_usage_error() {
    fails_with(
        &["run", "pendulum5", "--hyper", "/nonexistent/hyper.toml", "--out", "/nonexistent-famjoco-out"],
        "--hyper /nonexistent/hyper.toml: cannot read the hyper-parameter file",
    );
}

#[test]
fn a_closed_stdout_ends_quietly_with_status_0() {
    for args in
        [&["points", "cartpole", "--no-oracle"][..], &["points", "cartpole", "--csv", "--no-oracle"], &["show", "cartpole", "--json"]]
    {
        let bin = assert_cmd::cargo::cargo_bin("famjoco");
        // `true` exits without reading, long before famjoco (which loads libtorch) writes.
        let cmd = format!("{} {} | true; echo \"${{PIPESTATUS[0]}}\"", bin.display(), args.join(" "));
        let o = std::process::Command::new("bash").args(["-c", &cmd]).output().unwrap();
        assert_eq!(String::from_utf8_lossy(&o.stdout).trim(), "0", "{args:?}");
        assert_eq!(String::from_utf8_lossy(&o.stderr), "", "{args:?}");
    }
}

// ----- 10: results directories ------------------------------------------------------

#[test]
fn a_stray_copy_of_a_record_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("res");
    famjoco().args(tiny_run(&out, "all")).assert().success();
    std::fs::copy(out.join("records/p0000-ppo-s0.json"), out.join("records/p0000-ppo-s0 (copy).json")).unwrap();
    let msg = "p0000-ppo-s0 (copy).json: holds the record of job p0000-ppo-s0, whose file is records/p0000-ppo-s0.json";
    fails_with(&["aggregate", out.to_str().unwrap()], msg);
    // `run` reads records with the same reader and the same policy: it refuses too.
    famjoco().args(tiny_run(&out, "all")).assert().code(2).stderr(predicate::str::contains(msg));
    std::fs::remove_file(out.join("records/p0000-ppo-s0 (copy).json")).unwrap();
    // A record copied under another job's name is refused, not taken for that job's.
    std::fs::copy(out.join("records/p0000-ppo-s0.json"), out.join("records/p0001-ppo-s0.json")).unwrap();
    let msg = "p0001-ppo-s0.json: holds the record of job p0000-ppo-s0, whose file is records/p0000-ppo-s0.json";
    fails_with(&["aggregate", out.to_str().unwrap()], msg);
    famjoco().args(tiny_run(&out, "all")).assert().code(2).stderr(predicate::str::contains(msg));
}

#[test]
fn a_damaged_record_says_how_to_recover_and_retry_failed_redoes_it() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("res");
    let args = tiny_run(&out, "all");
    famjoco().args(&args).assert().success();
    let rp = out.join("records/p0002-ppo-s0.json");
    let bytes = std::fs::read(&rp).unwrap();
    std::fs::write(&rp, &bytes[..bytes.len() / 2]).unwrap();
    let hint = "delete it to have the next `famjoco run` redo that job, or rerun with --retry-failed";
    fails_with(&["aggregate", out.to_str().unwrap()], hint);
    // `status` lists it as damaged, not as a job a rerun would start (a rerun refuses it).
    famjoco().args(["status", out.to_str().unwrap()]).assert().success().stdout(
        predicate::str::contains("4 done, 0 failed or unstable, 0 running, 0 pending on Slurm, 0 checkpointed (unfinished, resume from their checkpoint), 0 not started")
            .and(predicate::str::contains("; 1 damaged record file(s), counted neither done nor to start (a run stops on them):"))
            .and(predicate::str::contains("p0002-ppo-s0.json: not a job record")),
    );
    famjoco()
        .args(&args)
        .assert()
        .code(2)
        .stderr(predicate::str::contains("p0002-ppo-s0.json: not a job record").and(predicate::str::contains(hint)));
    let mut retry = args.clone();
    retry.push("--retry-failed".into());
    famjoco().args(&retry).assert().success();
    assert_eq!(json(&rp)["status"], "ok");
    famjoco().args(["aggregate", out.to_str().unwrap(), "--reps", "10"]).assert().success();
}

#[test]
fn a_refused_resume_names_the_settings_that_differ() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("res");
    let args = tiny_run(&out, "0");
    famjoco().args(&args).assert().success();
    let mut other = args.clone();
    let i = other.iter().position(|a| a == "ppo.n_steps=128").unwrap();
    other[i] = "ppo.n_steps=256".into();
    other.extend(["--set".into(), "ppo.lr=0.001".into()]);
    famjoco().args(&other).assert().code(2).stderr(predicate::str::contains(
        "this job finished with other settings than this run asks for (recorded → asked: hyper.lr 0.0003 → 0.001; hyper.n_steps 128 → 256)",
    ));
}

/// A record written before a hyper-parameter existed (here: without
/// `normalize_advantage`, as if it had been added since with the old behaviour as its
/// default) is the same job: the run resumes past it instead of refusing.
#[test]
fn a_record_from_before_a_hyper_parameter_existed_still_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("res");
    let args = tiny_run(&out, "0");
    famjoco().args(&args).assert().success();
    let rec = out.join("records/p0000-ppo-s0.json");
    let mut r = json(&rec);
    assert_eq!(r["settings"]["hyper"]["normalize_advantage"], true, "{r}");
    r["settings"]["hyper"].as_object_mut().unwrap().remove("normalize_advantage");
    std::fs::write(&rec, serde_json::to_string_pretty(&r).unwrap()).unwrap();
    famjoco().args(&args).assert().success();
    // Not re-run: the record is the one written before.
    assert_eq!(json(&rec), r);
}

#[test]
fn replay_refuses_a_policy_swapped_in_from_another_job() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("res");
    famjoco().args(tiny_run(&out, "0,1")).assert().success();
    let jobs = out.join("jobs");
    std::fs::copy(jobs.join("p0001-ppo-s0/policy.safetensors"), jobs.join("p0000-ppo-s0/policy.safetensors")).unwrap();
    let rrd = dir.path().join("r.rrd");
    fails_with(
        &["replay", out.to_str().unwrap(), "--point", "0", "--method", "ppo", "--out", rrd.to_str().unwrap()],
        "p0000-ppo-s0/policy.safetensors: is not the policy job p0000-ppo-s0 saved",
    );
    famjoco().args(["replay", out.to_str().unwrap(), "--point", "1", "--method", "ppo", "--out", rrd.to_str().unwrap()]).assert().success();
}

#[test]
fn a_budget_smaller_than_a_rollout_is_trained_exactly() {
    // PPO and TRPO cut their last rollout to the budget; `--steps 1` recorded 2.
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("res");
    let o = out.to_str().unwrap();
    for steps in ["1", "3"] {
        famjoco()
            .args(["run", "pendulum5", "--methods", "ppo,trpo", "--points", "0", "--steps", steps, "--eval-episodes", "1"])
            .args(["--rerun", "off", "--out", o])
            .assert()
            .success();
        for m in ["ppo", "trpo"] {
            let r = json(&out.join(format!("records/p0000-{m}-s0.json")));
            assert_eq!(r["train_steps"].to_string(), steps, "{m}: {r}");
            assert_eq!(r["status"], "ok", "{m}: {r}");
        }
        std::fs::remove_dir_all(&out).unwrap();
    }
}

#[test]
fn an_engine_error_in_a_job_process_ends_it_with_the_message_and_status_3() {
    // The half-cheetah with a MuJoCo stack too small for its contacts: it compiles and
    // resets, then overflows once the feet touch the ground (the Python package raises
    // there instead: crates/famjoco-py/tests).
    let d = tempfile::tempdir().unwrap();
    let xml = std::fs::read_to_string(repo("models/half_cheetah.xml")).unwrap().replace(r#"nstack="6000""#, r#"nstack="400""#);
    std::fs::write(d.path().join("small_stack.xml"), xml).unwrap();
    let fam = edited(d.path(), "half_cheetah", &[(r#"model = "half_cheetah.xml""#, r#"model = "small_stack.xml""#)]);
    famjoco()
        .args(["rollout", "--family-file", &fam, "--point", "nominal", "--policy", "random", "--episodes", "1"])
        // MuJoCo writes every engine error to MUJOCO_LOG.TXT in the working directory.
        .current_dir(d.path())
        .assert()
        .code(3)
        .stderr(predicate::str::contains("error: MuJoCo engine error: Stack overflow"));
}
