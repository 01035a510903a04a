//! Aggregation through the binary: tables, selections, reports, charts, bad input.
use crate::common::*;

/// pendulum5 scores (raw swing-up steps, lower is better) for 3 methods x 3 seeds.
/// On the nominal point td3 < sac < ppo; on the family sac is best.
const P5: &str = "point,method,seed,score
0,sac,0,40\n0,sac,1,50\n0,sac,2,60
1,sac,0,80\n1,sac,1,90\n1,sac,2,100
2,sac,0,100\n2,sac,1,110\n2,sac,2,120
3,sac,0,120\n3,sac,1,130\n3,sac,2,140
4,sac,0,200\n4,sac,1,200\n4,sac,2,200
0,td3,0,20\n0,td3,1,30\n0,td3,2,40
1,td3,0,200\n1,td3,1,200\n1,td3,2,200
2,td3,0,150\n2,td3,1,160\n2,td3,2,170
3,td3,0,200\n3,td3,1,190\n3,td3,2,180
4,td3,0,200\n4,td3,1,200\n4,td3,2,200
0,ppo,0,60\n0,ppo,1,70\n0,ppo,2,80
1,ppo,0,200\n1,ppo,1,200\n1,ppo,2,200
2,ppo,0,200\n2,ppo,1,200\n2,ppo,2,200
3,ppo,0,200\n3,ppo,1,200\n3,ppo,2,200
4,ppo,0,200\n4,ppo,1,200\n4,ppo,2,200
";

fn write(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.display().to_string()
}

fn json(args: &[&str]) -> serde_json::Value {
    let out = famjoco().args(args).assert().success().get_output().stdout.clone();
    serde_json::from_slice(&out).unwrap()
}

#[test]
fn aggregate_known_answer_and_ranking_change() {
    let d = tempfile::tempdir().unwrap();
    let t = write(d.path(), "p5.csv", P5);
    let v = json(&["aggregate", &t, "--family", "pendulum5", "--format", "json"]);
    let m = &v["methods"];
    // sac: point means 50, 90, 110, 130, 200 -> normalized /200, uniform p.
    let sac = (50.0 + 90.0 + 110.0 + 130.0 + 200.0) / 5.0 / 200.0;
    assert!((m[0]["overall"].as_f64().unwrap() - sac).abs() < 1e-12);
    assert!(m[0]["ci_low"].as_f64().unwrap() <= sac && sac <= m[0]["ci_high"].as_f64().unwrap());
    assert_eq!(m[0]["failure_mass"], 0.2);
    assert_eq!(m[2]["failure_mass"], 0.8);
    assert!((m[0]["weighted_median"].as_f64().unwrap() - 0.55).abs() < 1e-12);
    assert_eq!(v["family_ranks"], serde_json::json!([1.0, 2.0, 3.0]));
    let nominal = &v["special"][0];
    assert_eq!(nominal["kind"], "nominal");
    assert_eq!(nominal["ranks"], serde_json::json!([2.0, 1.0, 3.0]));
    assert!((nominal["kendall_tau"].as_f64().unwrap() - 1.0 / 3.0).abs() < 1e-12);
    assert!((nominal["gaps"][0].as_f64().unwrap() - (0.25 - sac)).abs() < 1e-12);
    assert_eq!(v["dominance"], serde_json::json!([["sac", "ppo"], ["td3", "ppo"]]));
    // The Markdown says where the ranking changes.
    famjoco()
        .args(["aggregate", &t, "--family", "pendulum5"])
        .assert()
        .success()
        .stdout(predicate::str::contains("nominal point ranking vs family ranking: Kendall's tau = 0.333 — **the ranking changes**"));
}

#[test]
fn selection_with_k_at_least_family_size_gives_e_r_exactly() {
    let d = tempfile::tempdir().unwrap();
    let t = write(d.path(), "p5.csv", P5);
    let full = json(&["aggregate", &t, "--family", "pendulum5", "--format", "json"]);
    for m in ["m1", "m2", "m3"] {
        let sel = d.path().join(format!("{m}.toml"));
        famjoco()
            .args([
                "select",
                "pendulum5",
                "--budget",
                "15",
                "--seeds-per-point",
                "3",
                "--method",
                m,
                "--seed",
                "4",
                "--out",
                sel.to_str().unwrap(),
            ])
            .assert()
            .success()
            .stdout(predicate::str::contains("5 of 5 points (K = 5)"));
        let v = json(&["aggregate", &t, "--family", "pendulum5", "--selection", sel.to_str().unwrap(), "--format", "json"]);
        for k in 0..3 {
            assert_eq!(v["methods"][k]["overall"], full["methods"][k]["overall"], "{m}");
        }
    }
}

#[test]
fn a_budgeted_selection_is_published_and_consumed() {
    let d = tempfile::tempdir().unwrap();
    let t = write(d.path(), "p5.csv", P5);
    let sel = d.path().join("sel.toml");
    famjoco()
        .args(["select", "pendulum5", "--budget", "7", "--seeds-per-point", "3", "--method", "m3", "--out", sel.to_str().unwrap()])
        .assert()
        .success();
    let text = std::fs::read_to_string(&sel).unwrap();
    let parsed: toml::Value = toml::from_str(&text).unwrap();
    let pts = parsed["points"].as_array().unwrap();
    assert_eq!(pts.len(), 2, "K = floor(7 / 3)");
    let w: f64 = pts.iter().map(|p| p["weight"].as_float().unwrap()).sum();
    assert!((w - 1.0).abs() < 1e-12);
    let est = json(&["aggregate", &t, "--family", "pendulum5", "--selection", sel.to_str().unwrap(), "--format", "json"]);
    assert!(est["estimate"].as_str().unwrap().starts_with("selection M3 of 2 points"));
    // Estimate = sum of weight x point score.
    let means = [0.25, 0.45, 0.55, 0.65, 1.0];
    let want: f64 = pts.iter().map(|p| p["weight"].as_float().unwrap() * means[p["id"].as_integer().unwrap() as usize]).sum();
    assert!((est["methods"][0]["overall"].as_f64().unwrap() - want).abs() < 1e-12);
}

#[test]
fn report_writes_markdown_and_valid_charts() {
    let d = tempfile::tempdir().unwrap();
    let t = write(d.path(), "p5.csv", P5);
    let out = d.path().join("report");
    famjoco()
        .args(["report", &t, "--family", "pendulum5", "--out", out.to_str().unwrap(), "--reps", "200", "--sensitivity-reps", "10"])
        .assert()
        .success();
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    for needle in
        ["# famjoco report — family `pendulum5`", "![performance profile](profile.svg)", "![sensitivity](sensitivity.svg)", "| sac |"]
    {
        assert!(md.contains(needle), "{needle}");
    }
    for chart in ["profile", "histogram", "sensitivity"] {
        let svg = std::fs::read_to_string(out.join(format!("{chart}.svg"))).unwrap();
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"), "{chart}.svg");
        assert!(svg.len() > 5_000, "{chart}.svg is only {} bytes", svg.len());
        assert!(svg.contains("lower is better"), "{chart}.svg labels the direction");
        let png = std::fs::read(out.join(format!("{chart}.png"))).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "{chart}.png");
        let (w, h) = (u32::from_be_bytes(png[16..20].try_into().unwrap()), u32::from_be_bytes(png[20..24].try_into().unwrap()));
        assert!(w >= 800 && h >= 500, "{chart}.png is {w}x{h}");
        assert!(png.len() > 20_000, "{chart}.png has content");
    }
    // Each point's contribution c_i = p_i · s_i, summing per method to its E_R.
    assert!(md.contains("## Where E_R comes from") && md.contains("| method | E_R = Σ cᵢ |"), "{md}");
    let headline: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("headline.json")).unwrap()).unwrap();
    let rows = std::fs::read_to_string(out.join("contributions.csv")).unwrap();
    for m in headline["methods"].as_array().unwrap() {
        let name = m["method"].as_str().unwrap();
        let mine: Vec<f64> =
            rows.lines().filter(|l| l.starts_with(&format!("{name},"))).map(|l| l.rsplit(',').next().unwrap().parse().unwrap()).collect();
        assert_eq!(mine.len(), 5, "{rows}");
        assert!((mine.iter().sum::<f64>() - m["overall"].as_f64().unwrap()).abs() < 1e-12, "{name}: {rows}");
    }
    assert!(std::fs::read_dir(&out).unwrap().all(|e| !e.unwrap().file_name().to_string_lossy().starts_with('.')), "no temp files left");
}

/// pendulum5 (lower is better) with an importance column: point 4 weighs nothing and
/// has no score, point 3 weighs nothing and has one, seeds are missing here and there.
const ZERO_P: &str = "point,method,seed,score,importance
0,sac,0,20,0.4\n0,sac,1,30,0.4\n0,sac,2,25,0.4\n1,sac,0,200,0.3\n1,sac,1,180,0.3\n2,sac,0,90,0.3\n2,sac,1,200,0.3
0,td3,0,40,0.4\n0,td3,1,35,0.4\n1,td3,0,200,0.3\n1,td3,1,200,0.3\n1,td3,2,200,0.3\n2,td3,0,60,0.3
3,sac,0,5000,0\n3,td3,0,-1000,0
";

#[test]
fn report_charts_cover_only_scored_points_that_carry_importance() {
    let d = tempfile::tempdir().unwrap();
    let t = write(d.path(), "z.csv", ZERO_P);
    let out = d.path().join("report");
    famjoco()
        .args(["report", &t, "--family", "pendulum5", "--out", out.to_str().unwrap(), "--reps", "100", "--sensitivity-reps", "10"])
        .assert()
        .success();
    let hist = std::fs::read_to_string(out.join("histogram.svg")).unwrap();
    assert!(hist.contains("importance mass") && hist.contains("failure threshold 1"), "bars by mass, threshold marked");
    // Point 3's scores (25 and -5 normalized) carry no importance: the τ axis and the
    // histograms span the weighted points only (normalized scores within [0.1, 1]).
    let prof = std::fs::read_to_string(out.join("profile.svg")).unwrap();
    for far in [">25<", ">-5<", ">20<", ">10<"] {
        assert!(!prof.contains(far) && !hist.contains(far), "an axis reaches {far}");
    }
    let sens = std::fs::read_to_string(out.join("sensitivity.svg")).unwrap();
    assert!(sens.contains("estimate vs E_R") && sens.contains("mean absolute error") && sens.contains("number of points K"));
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("M2's ratio estimator") && md.contains("is biased"), "non-uniform importance: the report says M2 is biased");
    // Sensitivity uses the scored points only: point 4 (p = 0, no score) is in no
    // selection, so the full budget is the 4 scored points and is exact.
    let v = json(&["sensitivity", &t, "--family", "pendulum5", "--budgets", "4", "--reps", "5", "--format", "json"]);
    for r in v.as_array().unwrap() {
        assert!(r["abs_error"].as_f64().unwrap() < 1e-12, "{r}");
    }
}

#[test]
fn sensitivity_full_budget_is_exact() {
    let d = tempfile::tempdir().unwrap();
    let t = write(d.path(), "p5.csv", P5);
    let v = json(&["sensitivity", &t, "--family", "pendulum5", "--budgets", "2,5", "--reps", "30", "--format", "json"]);
    let rows = v.as_array().unwrap();
    assert_eq!(rows.len(), 2 * 4 * 4 * 3, "budgets × weightings × selections (M1, M2, M3, M2U) × methods");
    for r in rows.iter().filter(|r| r["budget"] == 5) {
        assert!(r["abs_error"].as_f64().unwrap() < 1e-12, "{r}");
    }
    assert!(rows.iter().any(|r| r["budget"] == 2 && r["abs_error"].as_f64().unwrap() > 0.0));
}

// ----- bad tables -------------------------------------------------------------

#[test]
fn bad_tables_give_clear_errors() {
    let d = tempfile::tempdir().unwrap();
    let p = |name: &str, text: &str| write(d.path(), name, text);
    let t = p("unknown.csv", "point,method,seed,score\n0,sac,0,1\n9,sac,0,2\n");
    fails_with(&["aggregate", &t, "--family", "pendulum5"], "unknown.csv: row 3: unknown point id `9` (family `pendulum5` has ids 0..=4)");
    let t = p("nan.csv", "point,method,seed,score\n0,sac,0,NaN\n");
    fails_with(&["aggregate", &t, "--family", "pendulum5"], "nan.csv: row 2: score `NaN` is not a finite number");
    let t = p("imp.csv", "point,method,seed,score,importance\n0,sac,0,1,0.5\n1,sac,0,1,0.3\n");
    fails_with(
        &["aggregate", &t, "--family", "pendulum5"],
        "imp.csv: the importance column sums to 0.8 over the family's points, must sum to 1",
    );
    let t = p("ok.csv", P5);
    fails_with(
        &["aggregate", &t, "--family", "pendulum5", "--methods", "sac,trpo"],
        "ok.csv: method `trpo` has no rows (the table has sac, td3, ppo)",
    );
    let t = p("missing.csv", "point,method,seed,score\n0,sac,0,1\n1,sac,0,1\n");
    fails_with(&["aggregate", &t, "--family", "pendulum5"], "missing.csv: method `sac` has no score for 3 of 5 points (ids 2, 3, 4)");
    let t = p("ctx.csv", "point,method,seed,score,mass\n0,sac,0,1,2.0\n");
    fails_with(&["aggregate", &t, "--family", "pendulum5"], "ctx.csv: row 2: mass = 2 but point 0 of family `pendulum5` has mass = 1");
    let t = p("cols.csv", "point,method,seed,value\n0,sac,0,1\n");
    fails_with(&["aggregate", &t, "--family", "pendulum5"], "cols.csv: missing column `score`");
    let t = p("dup.csv", "point,method,seed,score\n0,sac,0,1\n0,sac,0,2\n");
    fails_with(&["aggregate", &t, "--family", "pendulum5"], "dup.csv: row 3: repeats (point 0, method sac, seed 0) of row 2");
    fails_with(&["aggregate", &t], "name the family of these scores with --family NAME or --family-file PATH");
    fails_with(
        &["select", "pendulum5", "--budget", "2", "--seeds-per-point", "3", "--method", "m1", "--out", "/tmp/never.toml"],
        "leaves no point to train (K = 0)",
    );
}

#[test]
fn zero_importance_points_may_be_missing_and_missing_seeds_are_fine() {
    let d = tempfile::tempdir().unwrap();
    // Point 4 has importance 0 and no rows; point 1 has one seed, the others two.
    let t = write(
        d.path(),
        "z.csv",
        "point,method,seed,score,importance\n0,a,0,20,0.25\n0,a,1,40,0.25\n1,a,0,100,0.25\n2,a,0,200,0.25\n2,a,1,200,0.25\n3,a,0,0,0.25\n3,a,1,0,0.25\n",
    );
    let v = json(&["aggregate", &t, "--family", "pendulum5", "--format", "json"]);
    let want = 0.25 * (30.0 + 100.0 + 200.0 + 0.0) / 200.0;
    assert!((v["methods"][0]["overall"].as_f64().unwrap() - want).abs() < 1e-12);
    assert_eq!(v["methods"][0]["runs"], 7);
}

/// A whole job record (as `famjoco run` writes it) of SAC on pendulum5.
fn record(point: usize, seed: u64, status: &str, score_raw: Option<f64>, context: &[f64]) -> serde_json::Value {
    serde_json::json!({
        "point": point, "method": "sac", "seed": seed, "status": status, "score_raw": score_raw,
        "score": score_raw.map(|r| r / 200.0), "failure": score_raw.map(|r| r >= 200.0), "mean_return": score_raw.map(|_| -100.0),
        "family": "pendulum5", "context": context, "context_named": {"mass": context[0], "length": context[1]},
        "settings": {"steps": 1000, "eval_episodes": 1, "hyper": {}}, "train_steps": 1000, "train_episodes": 5, "updates": 10,
        "train_seconds": 1.0, "eval_seconds": 0.1, "wall_seconds": 1.1, "steps_per_second": 1000.0, "warnings_train": 0,
        "warnings_eval": 0, "device": "cpu", "threads": 1, "famjoco_version": "0.1.0", "finished_at": 0
    })
}

#[test]
fn results_directory_records_are_read_and_checked() {
    // The layout `famjoco run` writes: family.toml and one JSON record per job.
    let d = tempfile::tempdir().unwrap();
    let fam = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("families/pendulum5.toml")).unwrap();
    std::fs::write(d.path().join("family.toml"), fam).unwrap();
    let rec = d.path().join("records");
    std::fs::create_dir(&rec).unwrap();
    let ctx = [[1.0, 1.0], [1.5, 4.0], [1.875, 5.25], [2.0, 6.0], [3.0, 10.0]];
    for (i, c) in ctx.iter().enumerate() {
        for seed in 0..2 {
            let status = if i == 4 && seed == 1 { "diverged" } else { "ok" };
            let raw = (status == "ok").then(|| 20.0 * (i + 1) as f64 + seed as f64);
            std::fs::write(rec.join(format!("p{i:04}-sac-s{seed}.json")), record(i, seed, status, raw, c).to_string()).unwrap();
        }
    }
    let dir = d.path().to_str().unwrap();
    let v = json(&["aggregate", dir, "--format", "json"]);
    assert_eq!(v["family"], "pendulum5");
    assert_eq!(v["methods"][0]["runs"], 9, "the diverged job has no score");
    let want = (20.5 + 40.5 + 60.5 + 80.5 + 100.0) / 5.0 / 200.0;
    assert!((v["methods"][0]["overall"].as_f64().unwrap() - want).abs() < 1e-12);
    // A record whose context disagrees with the family is refused.
    std::fs::write(rec.join("p0000-sac-s0.json"), record(0, 0, "ok", Some(1.0), &[9.0, 9.0]).to_string()).unwrap();
    fails_with(
        &["aggregate", dir],
        "p0000-sac-s0.json: point 0 has context [9.0, 9.0] in the record but [1.0, 1.0] in the family: the family file changed",
    );
}

/// The thesis (§8.1) recommends random sampling over k-means on families of many
/// dimensions: `select --method m3` says so when K clusters are fewer than the corners
/// of the varying features, and stays quiet otherwise.
#[test]
fn m3_on_many_varying_features_warns_and_recommends_m1() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("sel.toml");
    let select = |family: &str, budget: &str, method: &str| {
        famjoco()
            .args(["select", family, "--budget", budget, "--method", method, "--seed", "0", "--out", out.to_str().unwrap()])
            .assert()
            .success()
    };
    select("cartpole", "10", "m3").stderr(predicate::str::contains(
        "famjoco select: warning: M3 with K = 10 on 5 varying features (pole_length, cart_mass, pole_mass, force_magnifier, gravity): \
         fewer clusters than their 2^5 = 32 corners, where the thesis (§8.1) finds k-means inefficient and recommends random sampling \
         with replacement (--method m1)",
    ));
    select("cartpole", "40", "m3").stderr("");
    select("cartpole", "10", "m1").stderr("");
    select("half_cheetah", "8", "m3").stderr("");
}
