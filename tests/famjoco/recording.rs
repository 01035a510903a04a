//! Recordings read back with rerun's own decoder: entity paths, scalar counts, the
//! static context, and geom poses against what `mjData` gives when the saved policy is
//! re-run; `replay` and `family-view`, and their errors.
use crate::common::*;
use famjoco::agents::policy::Policy;
use famjoco::evaluate::run_episodes;
use famjoco::family::Family;
use famjoco::point_model::{compile_base, compile_point};
use famjoco::run::job::eval_seed;
use re_chunk::Chunk;
use re_log_encoding::rrd::DecoderApp;
use re_log_types::{LogMsg, StoreKind, TimelineName};
use std::collections::BTreeSet;

/// A recording's data chunks, and its blueprint's (the layout it opens on).
struct Rrd(Vec<Chunk>, Vec<Chunk>);

impl Rrd {
    fn read(path: &Path) -> Rrd {
        let f = std::io::BufReader::new(std::fs::File::open(path).unwrap());
        let (mut chunks, mut blueprint) = (Vec::new(), Vec::new());
        for msg in DecoderApp::decode_lazy(f) {
            if let LogMsg::ArrowMsg(store, m) = msg.unwrap() {
                let c = Chunk::from_arrow_msg(&m).unwrap();
                match store.kind() {
                    StoreKind::Blueprint => blueprint.push(c),
                    _ => chunks.push(c),
                }
            }
        }
        Rrd(chunks, blueprint)
    }
    /// The names of the blueprint's views.
    fn views(&self) -> BTreeSet<String> {
        let mut names = BTreeSet::new();
        for c in self.1.iter().filter(|c| c.entity_path().to_string().trim_start_matches('/').starts_with("view/")) {
            if let Some(desc) = c.component_descriptors().find(|d| d.component.as_str().ends_with("display_name")) {
                for s in c.iter_slices::<String>(desc.component) {
                    names.extend(s.iter().map(|x| x.to_string()));
                }
            }
        }
        names
    }
    /// The blueprint's views as (display name, space origin).
    fn view_origins(&self) -> Vec<(String, String)> {
        let strings = |c: &Chunk, field: &str| -> Vec<String> {
            let Some(desc) = c.component_descriptors().find(|d| d.component.as_str().ends_with(field)) else { return Vec::new() };
            c.iter_slices::<String>(desc.component).flat_map(|s| s.iter().map(|x| x.to_string()).collect::<Vec<_>>()).collect()
        };
        let views = self.1.iter().filter(|c| c.entity_path().to_string().trim_start_matches('/').starts_with("view/"));
        views.filter_map(|c| Some((strings(c, "display_name").pop()?, strings(c, "space_origin").pop()?))).collect()
    }
    /// The names of the blueprint's containers (tab titles).
    fn containers(&self) -> BTreeSet<String> {
        let mut names = BTreeSet::new();
        for c in self.1.iter().filter(|c| c.entity_path().to_string().trim_start_matches('/').starts_with("container/")) {
            if let Some(desc) = c.component_descriptors().find(|d| d.component.as_str().ends_with("display_name")) {
                for s in c.iter_slices::<String>(desc.component) {
                    names.extend(s.iter().map(|x| x.to_string()));
                }
            }
        }
        names
    }
    /// The blueprint's view properties of archetype `name` (`EyeControls3D`, `TimeAxis`):
    /// per property entity, its string components `field` (e.g. `tracking_entity`).
    fn view_property(&self, name: &str, field: &str) -> Vec<Vec<String>> {
        let mut out = Vec::new();
        for c in self.1.iter().filter(|c| c.entity_path().to_string().ends_with(&format!("/{name}"))) {
            let mut vals = Vec::new();
            if let Some(desc) = c.component_descriptors().find(|d| d.component.as_str().ends_with(field)) {
                for s in c.iter_slices::<String>(desc.component) {
                    vals.extend(s.iter().map(|x| x.to_string()));
                }
            }
            out.push(vals);
        }
        out
    }
    /// The time panel's timeline (if set) and state (rerun's `PanelState`: 1 hidden,
    /// 2 collapsed, 3 expanded; if set).
    fn time_panel(&self) -> (Option<String>, Option<u8>) {
        let (mut timeline, mut state) = (None, None);
        for c in self.1.iter().filter(|c| c.entity_path().to_string().trim_start_matches('/') == "time_panel") {
            for d in c.component_descriptors() {
                if d.component.as_str().ends_with(":timeline") {
                    timeline = c.iter_slices::<String>(d.component).flat_map(|s| s.first().map(|x| x.to_string())).last();
                } else if d.component.as_str().ends_with(":state") {
                    state = c.iter_slices::<u8>(d.component).flat_map(|s| s.first().copied()).last();
                }
            }
        }
        (timeline, state)
    }
    /// Whether the view named `name` shows its legend (`None`: the viewer decides).
    fn legend_visible(&self, name: &str) -> Option<bool> {
        let named = |c: &&Chunk| {
            c.component_descriptors()
                .filter(|d| d.component.as_str().ends_with("display_name"))
                .any(|d| c.iter_slices::<String>(d.component).any(|s| s.iter().any(|x| x.to_string() == name)))
        };
        let view = self.1.iter().find(named)?.entity_path().to_string();
        let legend = self.1.iter().find(|c| c.entity_path().to_string() == format!("{view}/PlotLegend"))?;
        let d = legend.component_descriptors().find(|d| d.component.as_str().ends_with(":visible"))?;
        legend.iter_slices::<bool>(d.component).flat_map(|b| b.iter().next()).last()
    }
    /// The labels of a static `Points2D` (or any entity's `labels` strings).
    fn labels(&self, entity: &str) -> Vec<String> {
        let mut out = Vec::new();
        for c in self.of(entity) {
            // `:labels`, not `show_labels`.
            if let Some(desc) = c.component_descriptors().find(|d| d.component.as_str().ends_with(":labels")) {
                for s in c.iter_slices::<String>(desc.component) {
                    out.extend(s.iter().map(|x| x.to_string()));
                }
            }
        }
        out
    }
    /// Every scalar sample in the recording, on any timeline.
    fn scalar_count(&self) -> usize {
        self.0
            .iter()
            .filter_map(|c| c.component_descriptors().find(|d| d.component.as_str().ends_with("scalars")).map(|d| (c, d)))
            .map(|(c, d)| c.iter_slices::<f64>(d.component).map(|s| s.len()).sum::<usize>())
            .sum()
    }
    fn entities(&self) -> BTreeSet<String> {
        self.0.iter().map(|c| c.entity_path().to_string().trim_start_matches('/').to_string()).collect()
    }
    fn of<'a>(&'a self, entity: &'a str) -> impl Iterator<Item = &'a Chunk> + 'a {
        self.0.iter().filter(move |c| c.entity_path().to_string().trim_start_matches('/') == entity)
    }
    fn scalars(&self, entity: &str, timeline: &'static str) -> Vec<(i64, f64)> {
        let mut out = Vec::new();
        for c in self.of(entity) {
            let Some(desc) = c.component_descriptors().find(|d| d.component.as_str().ends_with("scalars")) else { continue };
            let times: Vec<i64> = c.iter_indices(&TimelineName::from(timeline)).map(|(t, _)| t.as_i64()).collect();
            for (t, v) in times.iter().zip(c.iter_slices::<f64>(desc.component)) {
                out.extend(v.iter().map(|x| (*t, *x)));
            }
        }
        out.sort_by_key(|(t, _)| *t);
        out
    }
    /// Every famjoco timeline the entity's samples are on (static data is on none;
    /// rerun's own wall-clock `log_time` is on every sample and left out).
    fn timelines(&self, entity: &str) -> BTreeSet<String> {
        let ours = |t: &String| t != "log_time" && t != "log_tick";
        self.of(entity).flat_map(|c| c.timelines().keys().map(|t| t.to_string()).filter(ours).collect::<Vec<_>>()).collect()
    }
    /// The entity's text as the viewer shows it: the last one logged (static data is
    /// overwritten by a later static log).
    fn text(&self, entity: &str) -> String {
        let mut last = None;
        for c in self.of(entity) {
            if let Some(desc) = c.component_descriptors().find(|d| d.component.as_str().ends_with("text")) {
                for s in c.iter_slices::<String>(desc.component) {
                    last = s.first().map(|x| x.to_string()).or(last);
                }
            }
        }
        last.unwrap_or_else(|| panic!("no text at {entity}"))
    }
    fn translations(&self, entity: &str, timeline: &'static str) -> Vec<(i64, [f32; 3])> {
        let mut out = Vec::new();
        for c in self.of(entity) {
            let Some(desc) = c.component_descriptors().find(|d| d.component.as_str().ends_with("translation")) else { continue };
            let times: Vec<i64> = c.iter_indices(&TimelineName::from(timeline)).map(|(t, _)| t.as_i64()).collect();
            for (t, v) in times.iter().zip(c.iter_slices::<[f32; 3]>(desc.component)) {
                out.extend(v.iter().map(|x| (*t, *x)));
            }
        }
        out.sort_by_key(|(t, _)| *t);
        out
    }
}

const STEPS: u64 = 4096;
const ROLLOUT: u64 = 1024;

/// One PPO job on pendulum5's point 0, recorded (the default), 2 evaluation episodes.
fn run_one(out: &Path) -> serde_json::Value {
    famjoco()
        .args([
            "run",
            "pendulum5",
            "--points",
            "0",
            "--methods",
            "ppo",
            "--steps",
            &STEPS.to_string(),
            "--set",
            &format!("ppo.n_steps={ROLLOUT}"),
            "--eval-episodes",
            "2",
            "--out",
        ])
        .arg(out)
        .assert()
        .success();
    serde_json::from_slice(&std::fs::read(out.join("records/p0000-ppo-s0.json")).unwrap()).unwrap()
}

#[test]
fn a_job_recording_holds_curves_context_and_the_moving_model() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("res");
    let r = run_one(&out);
    assert_eq!(r["recording"], "jobs/p0000-ppo-s0/recording.rrd");
    let rrd = Rrd::read(&out.join("jobs/p0000-ppo-s0/recording.rrd"));
    let ents = rrd.entities();
    for e in [
        "info/summary",
        "info/context",
        "train/episode_return",
        "train/loss/policy",
        "train/loss/value",
        "train/approx_kl",
        "train/steps_per_second",
        "eval/return",
        "eval/score",
        "eval/score_raw",
        "eval/reward",
        "world/geoms/0_pivot",
        "world/geoms/1_pole",
    ] {
        assert!(ents.contains(e), "{e} missing from {ents:?}");
    }
    // Each series is on its own timeline only: training and the final evaluation's
    // scalars on `env_step`, the evaluation rollout on `eval_frame`.
    let on = |t: &str| BTreeSet::from([t.to_string()]);
    for e in ["train/episode_return", "train/loss/policy", "train/steps_per_second", "eval/return", "eval/score"] {
        assert_eq!(rrd.timelines(e), on("env_step"), "{e}");
    }
    assert_eq!(rrd.timelines("eval/reward"), on("eval_frame"));
    // The geoms: every evaluation frame, and the start pose once at the end of training
    // (so the training timeline shows the body), each sample on one timeline only.
    let pole_train = rrd.translations("world/geoms/1_pole", "env_step");
    assert_eq!(pole_train.len(), 1);
    assert_eq!(pole_train[0], (STEPS as i64, rrd.translations("world/geoms/1_pole", "eval_frame")[0].1));
    for c in rrd.of("world/geoms/1_pole") {
        let ours: Vec<_> = c.timelines().keys().filter(|t| t.as_str() != "log_time" && t.as_str() != "log_tick").collect();
        assert!(ours.len() <= 1, "a pose sample on several timelines: {ours:?}");
    }
    layout_has_a_tab_per_timeline_and_no_empty_plot(&rrd);
    // The followed body is the pendulum's pole, whose frame is the pivot: it stays put.
    let follow = rrd.translations("world/follow", "eval_frame");
    assert_eq!(follow.len(), 201);
    assert!(follow.iter().all(|(_, p)| p.iter().all(|v| v.abs() < 1e-6)), "{:?}", &follow[..3]);
    let result = rrd.text("info/result");
    assert!(result.contains(&format!("score {:.4}", r["score"].as_f64().unwrap())), "{result}");
    // One sample per training episode, per rollout, per 1 000 steps, per evaluation step.
    assert_eq!(rrd.scalars("train/episode_return", "env_step").len() as u64, r["train_episodes"].as_u64().unwrap());
    assert_eq!(rrd.scalars("train/loss/policy", "env_step").len() as u64, STEPS / ROLLOUT);
    assert_eq!(rrd.scalars("train/steps_per_second", "env_step").len() as u64, STEPS / 1000);
    assert_eq!(rrd.scalars("eval/reward", "eval_frame").len(), 200);
    let score = rrd.scalars("eval/score", "env_step");
    assert_eq!(score.len(), 1);
    assert_eq!(score[0], (STEPS as i64, r["score"].as_f64().unwrap()));
    // The static context is the point's.
    let ctx: serde_json::Value = serde_json::from_str(&rrd.text("info/context")).unwrap();
    let f = Family::shipped("pendulum5").unwrap();
    assert_eq!(ctx["family"], "pendulum5");
    assert_eq!(ctx["point"], 0);
    assert_eq!(ctx["method"], "ppo");
    for (feat, v) in f.features.iter().zip(&f.points[0].context) {
        assert_eq!(ctx["context"][&feat.name].as_f64().unwrap(), *v, "{}", feat.name);
    }
    run_view_overlays_the_job(&out, &rrd, &r);
    frames_are_where_the_saved_policy_puts_the_pole(&out, &rrd, &f);
}

/// The layout a job opens on: a tab per timeline, each plot's title naming its timeline,
/// and every plot's entity holding data on that timeline (no empty, badged view).
fn layout_has_a_tab_per_timeline_and_no_empty_plot(rrd: &Rrd) {
    let tabs = rrd.containers();
    assert!(tabs.contains("training (timeline env_step)") && tabs.contains("final evaluation (timeline eval_frame)"), "{tabs:?}");
    let views = rrd.views();
    for v in [
        "returns: training episodes, final evaluation (env_step)",
        "loss/policy (env_step)",
        "loss/value (env_step)",
        "approx_kl (env_step)",
        "steps_per_second (env_step)",
        "context",
        "final score",
        "final evaluation episode (eval_frame)",
        "reward per frame (eval_frame)",
    ] {
        assert!(views.contains(v), "view `{v}` missing from the blueprint's {views:?}");
    }
    layout_has_a_tab_per_timeline_and_no_empty_plot_or_missing_one(rrd);
}

/// Tabs per timeline; every plot's entity has data on the timeline its title names.
fn layout_has_a_tab_per_timeline_and_no_empty_plot_or_missing_one(rrd: &Rrd) {
    let tabs = rrd.containers();
    assert!(tabs.contains("training (timeline env_step)") && tabs.contains("final evaluation (timeline eval_frame)"), "{tabs:?}");
    let mut plots = 0;
    for (name, origin) in rrd.view_origins() {
        let Some(tl) = ["env_step", "eval_frame"].into_iter().find(|t| name.ends_with(&format!("({t})"))) else { continue };
        plots += 1;
        let entity = origin.trim_start_matches('/');
        if !entity.is_empty() && entity != "world" {
            assert!(!rrd.scalars(entity, tl).is_empty(), "view `{name}` plots `{origin}`, which has no data on {tl}");
        }
    }
    // The final evaluation is drawn as a marker, not a one-sample line.
    assert!(rrd.of("eval/return").any(|c| c.component_descriptors().any(|d| d.component.as_str().ends_with("markers"))));
    // The 3D view's camera tracks the followed body; every plot has its time axis.
    assert_eq!(rrd.view_property("EyeControls3D", "tracking_entity"), vec![vec!["/world/follow".to_string()]]);
    let axes = rrd.1.iter().filter(|c| c.entity_path().to_string().ends_with("/TimeAxis")).count();
    assert_eq!(axes, plots - 1, "one time axis per plot (the 3D view has none)");
}

/// The run's recording overlays the job's curves under method / point / seed, and has
/// its final score per point and the family view.
fn run_view_overlays_the_job(out: &Path, rrd: &Rrd, r: &serde_json::Value) {
    let run = Rrd::read(&out.join("run.rrd"));
    assert_eq!(run.scalars("returns/ppo/p0000/s0/train", "env_step"), rrd.scalars("train/episode_return", "env_step"));
    assert_eq!(run.scalars("returns/ppo/p0000/s0/eval", "env_step"), rrd.scalars("eval/return", "env_step"));
    assert_eq!(run.scalars("losses/ppo/policy/p0000/s0", "env_step"), rrd.scalars("train/loss/policy", "env_step"));
    assert_eq!(run.scalars("statistics/ppo/approx_kl/p0000/s0", "env_step"), rrd.scalars("train/approx_kl", "env_step"));
    // The scores by point: one shared-scale plot, each point labelled with its score.
    let label = format!("ppo p0: {:.3}", r["score"].as_f64().unwrap());
    assert!(run.labels("by_point/ppo").iter().any(|l| l.starts_with(&label)), "{:?}", run.labels("by_point/ppo"));
    assert!(run.entities().contains("family/ppo/panel0/points"), "{:?}", run.entities());
    let views = run.views();
    assert!(
        views.contains("ppo: returns, binned training episodes and final evaluation (env_step)")
            && views.contains("ppo: approx_kl (env_step)")
            && views.contains("ppo: policy (env_step)")
            && views.iter().any(|v| v.starts_with("final normalized score per point, all methods on one scale")),
        "{views:?}"
    );
    // Overlays have no legend (the points table is the legend); a job's plots keep theirs.
    assert_eq!(run.legend_visible("ppo: returns, binned training episodes and final evaluation (env_step)"), Some(false));
    assert_eq!(run.legend_visible("ppo: approx_kl (env_step)"), Some(false));
    assert_eq!(rrd.legend_visible("approx_kl (env_step)"), None);
}

/// Frame k of the recorded (last) evaluation episode is where mjData puts the pole when
/// the saved policy is run again from the evaluation seed.
fn frames_are_where_the_saved_policy_puts_the_pole(out: &Path, rrd: &Rrd, f: &Family) {
    let policy = Policy::load(&out.join("jobs/p0000-ppo-s0/policy.safetensors")).unwrap();
    let base = compile_base(f).unwrap();
    let pm = compile_point(f, &base, &f.points[0]).unwrap();
    let mut env = pm.env(f, eval_seed(0)).unwrap();
    run_episodes(&mut env, 1, |o, a| policy.act(o, a));
    let (mut obs, mut act) = (vec![0f32; 3], vec![0f32; 1]);
    env.reset(&mut obs);
    let poses = rrd.translations("world/geoms/1_pole", "eval_frame");
    assert_eq!(poses.len(), 201, "frames 0..=200");
    // Frame 0 is the state after the reset, with its forward kinematics: the pole's
    // centre is half its length from the pivot, not at the origin.
    let p0 = poses[0].1;
    let r0 = (p0[0] * p0[0] + p0[1] * p0[1] + p0[2] * p0[2]).sqrt() as f64;
    let half = f.points[0].context[f.features.iter().position(|x| x.name == "length").unwrap()] / 2.0;
    assert!((r0 - half).abs() < 1e-4, "frame 0 pole centre {p0:?} at {r0} m from the pivot, want {half}");
    for (k, &(t, got)) in poses.iter().enumerate().take(61) {
        if k > 0 {
            policy.act(&obs, &mut act);
            env.step(&act, &mut obs);
        }
        if k % 20 == 0 {
            let want = &env.data().geom_xpos()[3..6];
            assert_eq!(t, k as i64);
            for d in 0..3 {
                assert!((got[d] as f64 - want[d]).abs() < 1e-5, "frame {k}: {got:?} vs {want:?}");
            }
        }
    }
    // The pole swings: its pose is not constant.
    assert_ne!(poses[0].1, poses[100].1);
}

#[test]
fn replay_and_family_view_record_without_retraining() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("res");
    let r = run_one(&out);
    let o = out.to_str().unwrap();
    let file = dir.path().join("replay.rrd");
    famjoco().args(["replay", o, "--point", "0", "--method", "ppo", "--out", file.to_str().unwrap()]).assert().success().stdout(
        predicate::str::contains("p0000-ppo-s0: returns [".to_string())
            .and(predicate::str::contains(format!("{:.4}", r["score"].as_f64().unwrap()))),
    );
    // By default the replay records the episode the job recorded (the last of its
    // evaluation episodes), frame for frame, and carries its return and score.
    let rrd = Rrd::read(&file);
    let job = Rrd::read(&out.join("jobs/p0000-ppo-s0/recording.rrd"));
    let frames = rrd.translations("world/geoms/1_pole", "eval_frame");
    assert_eq!(frames.len(), 201);
    assert_eq!(frames, job.translations("world/geoms/1_pole", "eval_frame"));
    let steps = STEPS as i64;
    assert_eq!(rrd.scalars("eval/score", "env_step"), vec![(steps, r["score"].as_f64().unwrap())]);
    assert_eq!(rrd.scalars("eval/return", "env_step"), vec![(steps, r["mean_return"].as_f64().unwrap())]);
    // The same policy from the same seed: the replay's score is the recorded one.
    let view = dir.path().join("family.rrd");
    famjoco()
        .args(["family-view", o, "--x", "mass", "--y", "length", "--out", view.to_str().unwrap()])
        .assert()
        .success()
        .stdout(predicate::str::contains("ppo: 1 points"));
    let rrd = Rrd::read(&view);
    assert!(rrd.entities().contains("family/ppo/panel0/points"), "{:?}", rrd.entities());
    assert!(rrd.views().contains("ppo"), "one panel per method: {:?}", rrd.views());
    // Each panel shows the same fixed scene rectangle (rerun fitted each to its own
    // points: panels of one grid at different scales, corner points on the edge).
    assert_eq!(rrd.1.iter().filter(|c| c.entity_path().to_string().ends_with("/VisualBounds2D")).count(), 1);
    // Static data only: no time panel (it would say the recording has no timeline).
    assert_eq!(rrd.time_panel(), (None, Some(1)));
    // The replay opens on its own layout: the episode in 3D, tracked.
    let replay = Rrd::read(&file);
    assert!(replay.views().contains("episode"), "{:?}", replay.views());
    assert_eq!(replay.time_panel(), (Some("eval_frame".to_string()), None));
    assert_eq!(replay.view_property("EyeControls3D", "tracking_entity"), vec![vec!["/world/follow".to_string()]]);

    // A fixed policy's episode, recorded the same way: the oracle swings the pole up.
    let roll = dir.path().join("oracle.rrd");
    famjoco()
        .args(["rollout", "pendulum5", "--point", "0", "--policy", "oracle", "--episodes", "2", "--record", roll.to_str().unwrap()])
        .assert()
        .success()
        .stdout(predicate::str::contains("recording: ").and(predicate::str::contains("episode 1: return")));
    let rrd = Rrd::read(&roll);
    assert_eq!(rrd.translations("world/geoms/1_pole", "eval_frame").len(), 201);
    assert!(rrd.text("info/result").contains("**oracle policy**, last of 2 episodes"), "{}", rrd.text("info/result"));

    let fails = |args: &[&str], msg: &str| {
        famjoco().args(args).assert().code(2).stdout("").stderr(predicate::str::contains(msg));
    };
    let f = file.to_str().unwrap();
    fails(&["replay", o, "--point", "0", "--method", "a2c", "--out", f], "unknown method `a2c` (known: sac, td3, ppo, trpo, dqn, ars)");
    fails(&["replay", o, "--point", "3", "--method", "ppo", "--out", f], "p0003-ppo-s0.json: no such job in");
    std::fs::remove_file(out.join("jobs/p0000-ppo-s0/policy.safetensors")).unwrap();
    fails(&["replay", o, "--point", "0", "--method", "ppo", "--out", f], "job p0000-ppo-s0 has no saved model");
    fails(
        &["family-view", o, "--x", "mass", "--y", "gravity", "--out", f],
        "unknown feature `gravity` (family `pendulum5` has: mass, length)",
    );
    fails(&["replay", dir.path().to_str().unwrap(), "--point", "0", "--method", "ppo", "--out", f], "not a famjoco run results directory");
    fails(
        &["run", "pendulum5", "--rerun", "always"],
        "invalid value 'always' for '--rerun <RERUN>'\n  [possible values: save, spawn, off]",
    );
    famjoco()
        .args(["run", "pendulum5", "--rerun", "spawn"])
        .env("PATH", "/nonexistent")
        .assert()
        .code(2)
        .stderr(predicate::str::contains("--rerun spawn: no `rerun` viewer on PATH"));
}

/// Scalars are sent as columns, one chunk per series: a job's file holds at most 100
/// bytes per logged scalar, everything else in it (poses, geometry, layout) counted
/// against the scalars too. SAC logging its losses at every update writes thousands.
#[test]
fn recordings_are_compact() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("res");
    famjoco()
        .args(["run", "pendulum5", "--points", "0", "--methods", "sac", "--steps", "1200", "--eval-episodes", "1"])
        .args(["--set", "sac.learning_starts=200", "--set", "sac.log_every=1", "--set", "sac.batch_size=32", "--out"])
        .arg(&out)
        .assert()
        .success();
    let file = out.join("jobs/p0000-sac-s0/recording.rrd");
    let rrd = Rrd::read(&file);
    let scalars = rrd.scalar_count();
    assert!(scalars >= 5000, "{scalars} scalars");
    let bytes = std::fs::metadata(&file).unwrap().len() as usize;
    let per = bytes as f64 / scalars as f64;
    eprintln!("{bytes} B for {scalars} scalars: {per:.1} B per scalar");
    assert!(per <= 100.0, "{bytes} B for {scalars} scalars: {per:.1} B per scalar");
}

/// A job stopped by a signal mid-training and resumed writes the recording of the job
/// run in one go: the checkpoint carries the samples not yet written.
#[test]
fn a_resumed_job_records_its_whole_training() {
    let dir = tempfile::tempdir().unwrap();
    let args = |out: &Path, every: &str| -> Vec<String> {
        let mut v: Vec<String> =
            ["run", "pendulum5", "--points", "0", "--methods", "sac", "--steps", "4000", "--eval-episodes", "1"].map(String::from).to_vec();
        v.extend(["--set", "sac.hidden=[32, 32]", "--set", "sac.learning_starts=300", "--set", "sac.log_every=100"].map(String::from));
        v.extend(["--checkpoint-every".into(), every.into(), "--out".into(), out.display().to_string()]);
        v
    };
    let (once, cut) = (dir.path().join("once"), dir.path().join("cut"));
    famjoco().args(args(&once, "off")).assert().success();
    let mut run = std::process::Command::new(assert_cmd::cargo::cargo_bin("famjoco"))
        .args(args(&cut, "400"))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let ck = cut.join("jobs/p0000-sac-s0/checkpoint.ckpt");
    let t0 = std::time::Instant::now();
    // The checkpoint's header (after the 21-byte magic line and its length) says its step.
    let saved_step = || -> Option<u64> {
        let b = std::fs::read(&ck).ok()?;
        let n = u64::from_le_bytes(b.get(21..29)?.try_into().ok()?) as usize;
        serde_json::from_slice::<serde_json::Value>(b.get(29..29 + n)?).ok()?["step"].as_u64()
    };
    while saved_step().is_none_or(|s| s < 1200) {
        assert!(t0.elapsed().as_secs() < 120, "no checkpoint past env-step 1200 appeared");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    rustix::process::kill_process(rustix::process::Pid::from_child(&run), rustix::process::Signal::TERM).unwrap();
    assert_eq!(run.wait().unwrap().code(), Some(1), "the run reports its checkpointed job as unfinished");
    famjoco().args(args(&cut, "400")).assert().success();
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(cut.join("records/p0000-sac-s0.json")).unwrap()).unwrap();
    assert_eq!(r["resumed_at"].as_array().map(|a| a.len()), Some(1), "{r}");
    let (a, b) = (Rrd::read(&once.join("jobs/p0000-sac-s0/recording.rrd")), Rrd::read(&cut.join("jobs/p0000-sac-s0/recording.rrd")));
    for e in ["train/episode_return", "train/loss/critic", "train/alpha", "eval/return"] {
        let (sa, sb) = (a.scalars(e, "env_step"), b.scalars(e, "env_step"));
        assert!(!sa.is_empty(), "{e}");
        assert_eq!(sa, sb, "{e}: the resumed job's recording differs");
    }
}

#[test]
fn discrete_jobs_replay_to_their_recorded_score() {
    // `replay` compared a discrete policy's logits with the task's one action number
    // and refused every cart-pole job (PPO and DQN alike).
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("res");
    let o = out.to_str().unwrap();
    let cartpole = fixture("cartpole_classic.toml");
    famjoco()
        .args(["run", "--family-file", cartpole.to_str().unwrap(), "--points", "nominal", "--methods", "ppo,dqn", "--steps", "600"])
        .args(["--set", "ppo.n_steps=200", "--set", "dqn.learning_starts=200", "--eval-episodes", "2", "--out", o])
        .assert()
        .success();
    for m in ["ppo", "dqn"] {
        let rec: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join(format!("records/p0000-{m}-s0.json"))).unwrap()).unwrap();
        let file = dir.path().join(format!("{m}.rrd"));
        famjoco().args(["replay", o, "--point", "nominal", "--method", m, "--out", file.to_str().unwrap()]).assert().success().stdout(
            predicate::str::contains(format!(
                "score {:.4} (recorded at the end of training: {:.4})",
                rec["score"].as_f64().unwrap(),
                rec["score"].as_f64().unwrap()
            )),
        );
        let rrd = Rrd::read(&file);
        assert!(!rrd.translations("world/geoms/2_pole", "eval_frame").is_empty(), "{m}: the pole is recorded: {:?}", rrd.entities());
    }
}

#[test]
fn a_job_without_updates_says_so_instead_of_showing_empty_plots() {
    // DQN stopped before `learning_starts`: no loss and no statistic was logged.
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("res");
    let cartpole = fixture("cartpole_classic.toml");
    famjoco()
        .args(["run", "--family-file", cartpole.to_str().unwrap(), "--points", "nominal", "--methods", "dqn", "--steps", "600"])
        .args(["--set", "dqn.learning_starts=1000", "--eval-episodes", "1", "--out", out.to_str().unwrap()])
        .assert()
        .success();
    let rrd = Rrd::read(&out.join("jobs/p0000-dqn-s0/recording.rrd"));
    assert!(rrd.text("info/updates").contains("learning_starts"), "{}", rrd.text("info/updates"));
    let views = rrd.views();
    assert!(views.contains("updates"), "{views:?}");
    assert!(!views.iter().any(|v| v.starts_with("loss/")), "no empty loss plot: {views:?}");
    layout_has_a_tab_per_timeline_and_no_empty_plot_or_missing_one(&rrd);
}
