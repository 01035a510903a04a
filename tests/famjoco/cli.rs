//! The binary end to end: listings, MJCF output, rollouts, and pinned error messages.
use crate::common::*;

/// A shipped family file with one edit, written to a temp dir; returns its path.
fn edited(dir: &tempfile::TempDir, family: &str, from: &str, to: &str) -> String {
    let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("families").join(format!("{family}.toml"))).unwrap();
    assert!(text.contains(from), "fixture edit `{from}` not found");
    let p = dir.path().join(format!("{family}.toml"));
    std::fs::write(&p, text.replacen(from, to, 1)).unwrap();
    p.display().to_string()
}

#[test]
fn families_lists_the_five_with_point_counts() {
    let out = stdout(&["families"]);
    for (name, n) in [("pendulum ", 180), ("half_cheetah", 120), ("cartpole", 576), ("swimmer5", 5), ("pendulum5", 5)] {
        let line = out.lines().find(|l| l.starts_with(name)).unwrap_or_else(|| panic!("{name} missing:\n{out}"));
        assert_eq!(line.split_whitespace().nth(2).unwrap(), n.to_string(), "{line}");
    }
}

#[test]
fn show_json_has_features_special_points_and_score() {
    let v: serde_json::Value = serde_json::from_str(&stdout(&["show", "pendulum5", "--json"])).unwrap();
    assert_eq!(v["points"], 5);
    assert_eq!(v["features"][1]["name"], "length");
    assert_eq!(v["special"]["generic"]["id"], 2);
    assert_eq!(v["special"]["generic"]["context"]["length"], 5.25);
    assert_eq!(v["special"]["simplified"]["id"], 0);
    assert_eq!(v["score"]["direction"], "lower");
    let v: serde_json::Value = serde_json::from_str(&stdout(&["show", "half_cheetah", "--json"])).unwrap();
    // The thesis's point MDP, the Brax half-cheetah, is point 62 (a member).
    assert_eq!(v["special"]["nominal"]["id"], 62);
    assert_eq!(v["special"]["nominal"]["context"]["gravity"], -9.8);
    assert_eq!(v["special"]["nominal"]["context"]["friction"], 0.6);
    assert_eq!(v["special"]["nominal"]["declared"]["friction"], 0.6);
}

#[test]
fn points_csv_one_row_per_point() {
    let out = stdout(&["points", "cartpole", "--csv", "--no-oracle"]);
    let mut rows = csv::Reader::from_reader(out.as_bytes());
    let head = rows.headers().unwrap().clone();
    assert_eq!(
        head.iter().collect::<Vec<_>>(),
        ["id", "pole_length", "cart_mass", "pole_mass", "force_magnifier", "gravity", "importance", "special"]
    );
    let recs: Vec<_> = rows.records().map(|r| r.unwrap()).collect();
    assert_eq!(recs.len(), 576);
    assert_eq!(&recs[575][0], "575");
    assert_eq!(&recs[1][5], "9.8", "gravity varies fastest");
    let total: f64 = recs.iter().map(|r| r[6].parse::<f64>().unwrap()).sum();
    assert!((total - 1.0).abs() < 1e-9);
}

#[test]
fn points_prints_the_derived_limits_and_the_oracle_score_of_every_point() {
    let out = stdout(&["points", "pendulum5"]);
    let head = out.lines().next().unwrap();
    assert!(head.contains("torque_limit (N m)") && head.contains("max_speed (rad/s)") && head.contains("oracle score"), "{out}");
    assert!(out.contains("oracle (3 episodes per point, seed 0): 5 of 5 points solved in every episode"), "{out}");
    let csv = stdout(&["points", "pendulum5", "--csv"]);
    let mut rows = csv::Reader::from_reader(csv.as_bytes());
    let head = rows.headers().unwrap().clone();
    let col = |name: &str| head.iter().position(|h| h == name).unwrap();
    let recs: Vec<_> = rows.records().map(|r| r.unwrap()).collect();
    let scores: Vec<f64> = recs.iter().map(|r| r[col("oracle_score")].parse().unwrap()).collect();
    for r in &recs {
        assert_eq!(&r[col("oracle_solved")], "3/3", "{r:?}");
    }
    assert!(scores.iter().all(|s| *s > 0.0 && *s < 1.0), "{scores:?}");
    // Point 4 (3 kg, 10 m): torque 2·3·10² = 600 N·m.
    assert_eq!(&recs[4][col("torque_limit")], "600");
    // The oracle is a policy of `rollout` too, and swings the classic pendulum up.
    let text = stdout(&["rollout", "pendulum5", "--point", "nominal", "--policy", "oracle", "--episodes", "2"]);
    assert!(!text.contains("swing_up_steps=200.000"), "{text}");
}

#[test]
fn show_prints_derived_features_special_sources_and_anchor_provenance() {
    let out = stdout(&["show", "pendulum"]);
    // The thesis's random MDP: drawn once per family from its importance, by name.
    let p5 = stdout(&["show", "pendulum5"]);
    assert!(
        p5.contains("  random: point 1 (mass=1.5, length=4)\n    source: the thesis's random MDP (§3.1): drawn from the importance"),
        "{p5}"
    );
    assert!(stdout(&["rollout", "pendulum5", "--point", "random", "--policy", "zero", "--episodes", "1"]).starts_with("pendulum5 point 1 "));
    // The reward in units of the point's limits, said where the limits are.
    assert!(out.contains("reward per step: -(theta^2 + 0.1 (8 theta_dot / max_speed)^2 + 0.001 (2 u / torque_limit)^2)"), "{out}");
    assert!(out.contains("  torque_limit [N m] = 2 * max(1, mass * length^2) — control range [-v, v] of actuator `torque`"), "{out}");
    assert!(out.contains("    source: the classic Pendulum (Gymnasium Pendulum-v1: m = 1, l = 1, g = 10)"), "{out}");
    assert!(out.contains("    source: the importance-weighted parametric mean of the family's points (methodology §1)"), "{out}");
    assert!(out.contains("  anchors (per family):\n    baseline = the episode length (200 control steps)"), "{out}");
    let hc = stdout(&["show", "half_cheetah"]);
    assert!(
        hc.contains("    low = -286.152 ± 14.5 (95 %): random policy, point 62, 2 seed(s) × 50 episodes; famjoco 0.1.0 (commit "),
        "{hc}"
    );
    assert!(
        hc.contains("    high = 4235.9 ± 2420 (95 %): ppo policy, trained 1000000 env-steps per seed, point 62, 3 seed(s) × 10 episodes"),
        "{hc}"
    );
}

#[test]
fn user_family_file_works_like_a_shipped_one() {
    let f = fixture("tiny_pendulum.toml");
    let f = f.to_str().unwrap();
    let out = stdout(&["points", "--family-file", f, "--csv", "--no-oracle"]);
    // Point 1 is also the family's random MDP (drawn from its importance by name).
    assert!(out.contains("0,0.5,0.25,nominal\n1,2,0.75,random\n"), "{out}");
    let out = stdout(&["mjcf", "--family-file", f, "--point", "1"]);
    assert!(out.contains(r#"mass="2""#), "{out}");
    let out = stdout(&["rollout", "--family-file", f, "--point", "nominal", "--policy", "zero", "--episodes", "2", "--json"]);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["episodes"].as_array().unwrap().len(), 2);
    assert_eq!(v["episodes"][0]["steps"], 50);
}

#[test]
fn rollout_reports_terms_metrics_and_score() {
    let out = stdout(&["rollout", "cartpole", "--point", "nominal", "--policy", "zero", "--episodes", "3", "--seed", "4", "--json"]);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let e = &v["episodes"][0];
    assert_eq!(e["terminated"], true, "a zero force lets the pole fall");
    let steps = e["steps"].as_f64().unwrap();
    assert!(steps < 500.0);
    assert_eq!(e["terms"][0][0], "alive");
    assert_eq!(e["terms"][0][1].as_f64().unwrap(), steps);
    assert_eq!(e["metrics"][1][1].as_f64().unwrap(), (steps - 1.0) / 500.0);
    let s = &v["summary"];
    assert_eq!(s["failure"], true);
    // Same seed, same numbers.
    let again = stdout(&["rollout", "cartpole", "--point", "nominal", "--policy", "zero", "--episodes", "3", "--seed", "4", "--json"]);
    assert_eq!(out, again);
    let text = stdout(&["rollout", "pendulum5", "--point", "4", "--episodes", "1"]);
    assert!(text.contains("swing_up_steps=200.000"), "{text}");
    assert!(text.contains("[angle="), "{text}");
}

#[test]
fn mjcf_output_loads_in_another_mujoco_with_the_same_physics() {
    let py = std::env::var("FAMJOCO_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|_| Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python"));
    assert!(py.exists(), "{} missing: run the README's test command, which installs the PyPI mujoco", py.display());
    for (family, point) in [("half_cheetah", "7"), ("pendulum", "100"), ("cartpole", "300"), ("swimmer5", "2")] {
        let xml = stdout(&["mjcf", family, "--point", point]);
        let out = std::process::Command::new(&py)
            .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/other_mujoco.py"))
            .stdin(std::process::Stdio::piped())
            .stdout(std::process::Stdio::piped())
            .spawn()
            .and_then(|mut c| {
                use std::io::Write;
                c.stdin.take().unwrap().write_all(xml.as_bytes())?;
                c.wait_with_output()
            })
            .unwrap();
        assert!(out.status.success(), "{family}: {}", String::from_utf8_lossy(&out.stderr));
        let other: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert!(!other["version"].as_str().unwrap().starts_with("2.2"), "a different MuJoCo build is the point");
        let ours = famjoco::mujoco::load_xml(&xml).unwrap();
        let nums = |v: &serde_json::Value| -> Vec<f64> { v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect() };
        let near = |a: &[f64], b: &[f64]| a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-9 * (1.0 + x.abs()));
        assert!(near(&nums(&other["gravity"]), &ours.gravity()), "{family} gravity");
        assert!(near(&nums(&other["body_mass"]), ours.body_mass()), "{family} masses {other}");
        let fr: Vec<f64> = other["geom_friction"].as_array().unwrap().iter().flat_map(&nums).collect();
        assert!(near(&fr, ours.geom_friction()), "{family} friction");
        let sz: Vec<f64> = other["geom_size"].as_array().unwrap().iter().flat_map(&nums).collect();
        assert!(near(&sz, ours.geom_size()), "{family} sizes");
        let gear: Vec<f64> = ours.actuator_gear().iter().step_by(6).copied().collect();
        assert!(near(&nums(&other["actuator_gear"]), &gear), "{family} gears");
    }
}

// ----- bad input: clear message naming file, field and value; status 2; no output ---

#[test]
fn malformed_toml() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("broken.toml");
    std::fs::write(&p, "name = \"x\"\nmodel = [\n").unwrap();
    fails_with(&["show", "--family-file", p.to_str().unwrap()], "broken.toml: line 3: ``: invalid array; expected `]`");
}

#[test]
fn unknown_target_kind() {
    let d = tempfile::tempdir().unwrap();
    let p = edited(&d, "pendulum", r#"kind = "body_mass""#, r#"kind = "bodymass""#);
    fails_with(
        &["points", "--family-file", &p],
        "pendulum.toml: line 14: `target = { kind = \"bodymass\", body = \"pole\" }`: unknown variant `bodymass`, expected one of `gravity`, `body_mass`",
    );
}

#[test]
fn unknown_field() {
    let d = tempfile::tempdir().unwrap();
    let p = edited(&d, "swimmer5", "unit = \"m\"\n", "unit = \"m\"\ncolour = \"red\"\n");
    fails_with(&["show", "--family-file", &p], "swimmer5.toml: line 12: `colour = \"red\"`: unknown field `colour`");
}

#[test]
fn unknown_feature_in_special_point() {
    let d = tempfile::tempdir().unwrap();
    let p = edited(&d, "pendulum5", "nominal = { mass = 1,", "nominal = { mas = 1,");
    fails_with(&["show", "--family-file", &p], "pendulum5.toml: special.nominal.mas: unknown feature `mas`");
}

#[test]
fn unknown_body_in_target() {
    let d = tempfile::tempdir().unwrap();
    let p = edited(&d, "cartpole", r#"body = "cart""#, r#"body = "wagon""#);
    fails_with(
        &["mjcf", "--family-file", &p, "--point", "0"],
        "cartpole.toml: feature `cart_mass`: the base model has no body named `wagon`",
    );
}

#[test]
fn negative_mass_is_rejected_before_mujoco() {
    let d = tempfile::tempdir().unwrap();
    let p = edited(&d, "pendulum", "values = [0.4, 1, 1.5, 2, 3, 4]", "values = [-1, 1]");
    fails_with(
        &["mjcf", "--family-file", &p, "--point", "0"],
        "pendulum.toml: features[0] (`mass`).values: -1 is not physical: a mass must be > 0",
    );
}

#[test]
fn zero_radius_is_rejected_before_mujoco() {
    let d = tempfile::tempdir().unwrap();
    let p = edited(&d, "swimmer5", "[0.05, 0.05, 0.05],", "[0.0, 0.05, 0.05],");
    fails_with(
        &["check", "--family-file", &p],
        "swimmer5.toml: points.contexts[3][0] (`radius1`): 0 is not physical: a radius must be > 0",
    );
}

#[test]
fn a_context_mujoco_rejects_names_the_point_and_value() {
    // Positive, so the family accepts it, but below MuJoCo's mjMINVAL.
    let d = tempfile::tempdir().unwrap();
    let p = edited(&d, "pendulum", "values = [0.4, 1, 1.5, 2, 3, 4]", "values = [1e-30, 1]");
    fails_with(&["mjcf", "--family-file", &p, "--point", "0"], "pendulum.toml: point 0 (mass=0.000000000000000000000000000001, length=0.5, gravity=2): MuJoCo rejected the model: Error: mass and inertia of moving bodies must be larger than mjMINVAL");
}

#[test]
fn importance_must_sum_to_one() {
    let d = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(fixture("tiny_pendulum.toml")).unwrap().replace("[0.25, 0.75]", "[0.25, 0.5]");
    let p = d.path().join("w.toml");
    std::fs::write(&p, text).unwrap();
    fails_with(&["points", "--family-file", p.to_str().unwrap()], "w.toml: importance.weights sum to 0.75, must sum to 1");
}

#[test]
fn bad_score_metric() {
    let d = tempfile::tempdir().unwrap();
    let p = edited(&d, "cartpole", r#"metric = "balanced_fraction""#, r#"metric = "speed""#);
    fails_with(
        &["show", "--family-file", &p],
        "cartpole.toml: field `score.metric` = \"speed\": task `cartpole` reports return, balanced_fraction",
    );
}

#[test]
fn unknown_family_and_point() {
    fails_with(&["show", "nosuch"], "unknown family `nosuch` (shipped families: pendulum, half_cheetah, cartpole, swimmer5, pendulum5;");
    fails_with(
        &["mjcf", "pendulum", "--point", "180"],
        "families/pendulum.toml: no point with id `180` (family `pendulum` has ids 0..=179)",
    );
    fails_with(
        &["rollout", "half_cheetah", "--point", "simplified"],
        "no point with id `simplified` (family `half_cheetah` has ids 0..=119)",
    );
    fails_with(&["show", "--family-file", "/nonexistent/f.toml"], "/nonexistent/f.toml: cannot read the family file");
}

#[test]
fn the_cartpole_integrator_is_a_family_option_shown_by_show_and_refused_elsewhere() {
    let d = tempfile::tempdir().unwrap();
    let euler = edited(&d, "cartpole", "frame_skip = 1\n", "frame_skip = 1\nkinematics_integrator = \"euler\"\n");
    let out = stdout(&["show", "--family-file", &euler]);
    assert!(
        out.contains("kinematics integrator: euler (explicit: positions move with the velocities from before the step (Gym's default))"),
        "{out}"
    );
    let json: serde_json::Value = serde_json::from_str(&stdout(&["show", "--family-file", &euler, "--json"])).unwrap();
    assert_eq!(json["kinematics_integrator"], "euler");
    let shipped = stdout(&["show", "cartpole"]);
    assert!(shipped.contains("kinematics integrator: semi-implicit euler"), "{shipped}");
    let d2 = tempfile::tempdir().unwrap();
    let pendulum = edited(&d2, "pendulum5", "frame_skip = 1\n", "frame_skip = 1\nkinematics_integrator = \"euler\"\n");
    fails_with(
        &["show", "--family-file", &pendulum],
        "field `kinematics_integrator` = \"euler\": only the cart-pole tasks integrate their own equations (task `pendulum` is stepped by MuJoCo)",
    );
    let d3 = tempfile::tempdir().unwrap();
    let typo = edited(&d3, "cartpole", "frame_skip = 1\n", "frame_skip = 1\nkinematics_integrator = \"rk4\"\n");
    fails_with(&["show", "--family-file", &typo], "unknown variant `rk4`, expected `semi-implicit euler` or `euler`");
}
