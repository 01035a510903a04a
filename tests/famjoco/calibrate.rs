//! `famjoco calibrate`: anchors measured on the model, written with their provenance,
//! and used by everything that scores afterwards.
use crate::common::*;

/// A copy of the shipped half_cheetah family in `dir` (its model resolves to the shipped one).
fn copy_half_cheetah(dir: &Path) -> String {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("families/half_cheetah.toml");
    let p = dir.join("hc.toml");
    std::fs::copy(src, &p).unwrap();
    p.display().to_string()
}

fn num_after(text: &str, key: &str) -> f64 {
    let at = text.find(key).unwrap_or_else(|| panic!("`{key}` in\n{text}")) + key.len();
    text[at..].split(|c: char| !(c.is_ascii_digit() || c == '.' || c == '-' || c == 'e')).next().unwrap().parse().unwrap()
}

#[test]
fn calibrated_anchors_are_written_with_provenance_and_used_by_run_and_aggregate() {
    let d = tempfile::tempdir().unwrap();
    let fam = copy_half_cheetah(d.path());
    let before = std::fs::read_to_string(&fam).unwrap();
    let out = stdout(&["calibrate", "--family-file", &fam, "--anchor", "low", "--episodes", "2", "--seeds", "2", "--write"]);
    assert!(out.contains("low anchor = ") && out.contains("random policy, point 62, 2 seed(s) × 2 episodes"), "{out}");
    let calib = d.path().join("calib");
    let out = stdout(&[
        "calibrate",
        "--family-file",
        &fam,
        "--anchor",
        "high",
        "--method",
        "ppo",
        "--steps",
        "512",
        "--episodes",
        "1",
        "--seeds",
        "2",
        "--out",
        calib.to_str().unwrap(),
        "--write",
    ]);
    assert!(
        out.contains("high anchor = ") && out.contains("ppo policy, trained 512 env-steps per seed, point 62, 2 seed(s) × 1 episodes"),
        "{out}"
    );
    let after = std::fs::read_to_string(&fam).unwrap();
    // Comments and everything outside [score] survive the edit.
    assert!(after.starts_with(before.lines().next().unwrap()), "{after}");
    assert!(after.contains("[[features]]") && after.contains("torso_mass"));
    assert!(after.contains("[score.anchors]") && after.contains("scope = \"family\""), "{after}");
    assert!(after.contains("command = \"famjoco calibrate --family-file"), "{after}");
    let low = num_after(&after, "normalization = { kind = \"linear\", low = ");
    let high = num_after(&after, ", high = ");
    assert!(low < 0.0 && high != low, "{low} {high}");
    // `show` prints the provenance.
    let show = stdout(&["show", "--family-file", &fam]);
    assert!(show.contains("anchors (per family):") && show.contains("random policy, point 62, 2 seed(s) × 2 episodes"), "{show}");
    assert!(show.contains("ppo policy, trained 512 env-steps per seed,"), "{show}");
    anchors_record_their_training_and_warn_when_it_changed(&fam, &after, &show);
    // A run with the calibrated file scores on the new anchors, and aggregate reads them
    // (one selected point, so the run is small and the estimate is that point's score).
    let sel = d.path().join("sel.toml");
    let sel_s = sel.to_str().unwrap();
    famjoco()
        .args(["select", "--family-file", &fam, "--budget", "1", "--seeds-per-point", "1", "--method", "m1", "--seed", "0", "--out", sel_s])
        .assert()
        .success();
    let res = d.path().join("res");
    let r = res.to_str().unwrap();
    let args = [
        "run",
        "--family-file",
        &fam,
        "--selection",
        sel_s,
        "--methods",
        "ppo",
        "--steps",
        "256",
        "--eval-episodes",
        "1",
        "--rerun",
        "off",
        "--out",
        r,
    ];
    famjoco().args(args).assert().success();
    let rec = std::fs::read_dir(res.join("records"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|x| x == "json"))
        .unwrap();
    let rec: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(rec).unwrap()).unwrap();
    let raw = rec["score_raw"].as_f64().unwrap();
    let want = (raw - low) / (high - low);
    assert!((rec["score"].as_f64().unwrap() - want).abs() < 1e-9, "{rec}");
    let agg = stdout(&["aggregate", r, "--selection", sel_s, "--format", "json"]);
    let v: serde_json::Value = serde_json::from_str(&agg).unwrap();
    let est = v.pointer("/methods/0/overall").and_then(|x| x.as_f64()).unwrap_or_else(|| panic!("{agg}"));
    assert!((est - want).abs() < 1e-9, "aggregate estimate {est} vs (raw - low) / (high - low) = {want}");
}
/// The high anchor records the training it was measured with (the golden test's policy
/// digest for PPO); while it is today's, nothing warns; once PPO's training is another,
/// `show` and `check` say the anchor is stale. Leaves the family file as it found it.
fn anchors_record_their_training_and_warn_when_it_changed(fam: &str, after: &str, show: &str) {
    let golden: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(fixture("golden_numerics.json")).unwrap()).unwrap();
    let training = format!("golden {}", golden["jobs"]["ppo"]["policy_digest"].as_str().unwrap());
    assert!(after.contains(&format!("training = \"{training}\"")), "{after}");
    assert!(!show.contains("warning"), "{show}");
    famjoco().args(["check", "--family-file", fam]).assert().success().stderr("");
    // … and once PPO's training is another, `show` and `check` say the anchor is stale.
    std::fs::write(fam, after.replace(&training, "golden 0000000000000000")).unwrap();
    let stale = "the high anchor (ppo ";
    let said = "was measured with ppo training golden 0000000000000000; this famjoco's ppo is ";
    let show = stdout(&["show", "--family-file", fam]);
    assert!(show.contains(stale) && show.contains(said) && show.contains(&training), "{show}");
    famjoco().args(["check", "--family-file", fam]).assert().success().stderr(predicate::str::contains(said));
    std::fs::write(fam, after).unwrap();
}

#[test]
fn calibrate_refuses_what_it_cannot_measure_or_write() {
    famjoco().args(["calibrate", "pendulum5", "--anchor", "low"]).assert().code(2).stderr(predicate::str::contains(
        "calibrate measures linear anchors of a higher-is-better score; this family's score `swing_up_steps` is lower is better",
    ));
    famjoco().args(["calibrate", "half_cheetah", "--anchor", "low", "--write"]).assert().code(2).stderr(predicate::str::contains(
        "--write needs --family-file PATH (the file to record the anchor in; the shipped one is families/half_cheetah.toml in a checkout)",
    ));
    // One sample gives no interval (it wrote `ci95 = nan`): refused before anything runs.
    let d = tempfile::tempdir().unwrap();
    let fam = copy_half_cheetah(d.path());
    let before = std::fs::read(&fam).unwrap();
    fails_with(
        &["calibrate", "--family-file", &fam, "--anchor", "high", "--seeds", "1", "--steps", "64", "--write"],
        "--seeds 1: the high anchor is the mean over trained seeds and its 95 % interval needs at least 2 (give --seeds 2 or more)",
    );
    fails_with(
        &["calibrate", "--family-file", &fam, "--anchor", "low", "--seeds", "1", "--episodes", "1", "--write"],
        "--seeds 1 × --episodes 1: the low anchor's 95 % interval needs at least 2 episodes in all",
    );
    assert_eq!(std::fs::read(&fam).unwrap(), before);
}

#[test]
fn without_write_calibrate_prints_the_anchor_and_leaves_the_family_file_alone() {
    // It rewrote the file's normalization and anchors although `--write` was not given.
    let d = tempfile::tempdir().unwrap();
    let fam = copy_half_cheetah(d.path());
    let before = std::fs::read(&fam).unwrap();
    let out = stdout(&["calibrate", "--family-file", &fam, "--anchor", "low", "--episodes", "2", "--seeds", "1"]);
    assert!(out.contains("half_cheetah: low anchor = ") && !out.contains("written to"), "{out}");
    assert_eq!(std::fs::read(&fam).unwrap(), before, "the family file changed without --write");
}
