//! Environment stepping cost against bare MuJoCo, measured in the same run.
//!
//! For each task (on its family's nominal point) this times
//!   raw:   `frame_skip` × `mj_step` per control step, writing the same controls;
//!   task:  `Env::step` (clip, ctrl, frame skip, reward terms, warnings, observation);
//!   reset: `Env::reset` (mj_resetData + seeded start-state noise + observation).
//! and prints steps/s, the ratio task/raw (target ≥ 0.9) and reset cost in env steps
//! (target < 1). Best of several interleaved rounds, so both sides see the same machine.
//!
//! Run: `cargo bench --bench env_step` (release build).
use famjoco::family::Family;
use famjoco::mujoco::Data;
use famjoco::point_model::{compile_base, compile_point};
use rand::{Rng, SeedableRng};
use std::hint::black_box;
use std::time::Instant;

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let steps: usize = if quick { 2_000 } else { 20_000 };
    let rounds = if quick { 2 } else { 5 };
    println!("{:<13} {:>14} {:>14} {:>8} {:>14} {:>12}", "task", "raw steps/s", "task steps/s", "ratio", "resets/s", "reset/step");
    let mut ok = true;
    for name in ["pendulum", "half_cheetah", "swimmer5", "cartpole"] {
        let f = Family::shipped(name).unwrap();
        let base = compile_base(&f).unwrap();
        let p = f.point("nominal").unwrap().clone();
        let pm = compile_point(&f, &base, &p).unwrap();
        let mut env = pm.env(&f, 1).unwrap();
        let nu = env.act_dim();
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        let actions: Vec<f32> = (0..steps * nu).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let actions64: Vec<f64> = actions.iter().map(|a| *a as f64).collect();
        let mut obs = vec![0f32; env.obs_dim()];
        let mut data = Data::new(pm.model.clone()).unwrap();
        let (mut raw_best, mut task_best, mut reset_best) = (f64::MAX, f64::MAX, f64::MAX);
        for _ in 0..rounds {
            // raw MuJoCo: the same control sequence, episodes of the same length
            data.reset();
            let t = Instant::now();
            for k in 0..steps {
                if k % f.episode_steps == 0 {
                    data.reset();
                }
                data.ctrl_mut().copy_from_slice(&actions64[k * nu..(k + 1) * nu]);
                for _ in 0..f.frame_skip {
                    data.step();
                }
            }
            black_box(data.qpos()[0]);
            raw_best = raw_best.min(t.elapsed().as_secs_f64() / steps as f64);

            // the task
            env.reset(&mut obs);
            let t = Instant::now();
            for k in 0..steps {
                let s = env.step(&actions[k * nu..(k + 1) * nu], &mut obs);
                if s.terminated || s.truncated {
                    env.reset(&mut obs);
                }
            }
            black_box(&obs);
            task_best = task_best.min(t.elapsed().as_secs_f64() / steps as f64);

            let n = steps / 4;
            let t = Instant::now();
            for _ in 0..n {
                env.reset(&mut obs);
            }
            black_box(&obs);
            reset_best = reset_best.min(t.elapsed().as_secs_f64() / n as f64);
        }
        let ratio = raw_best / task_best;
        let reset_per_step = reset_best / task_best;
        ok &= ratio >= 0.9 && reset_per_step < 1.0;
        println!(
            "{:<13} {:>14.0} {:>14.0} {:>8.3} {:>14.0} {:>12.3}",
            f.task.name(),
            1.0 / raw_best,
            1.0 / task_best,
            ratio,
            1.0 / reset_best,
            reset_per_step
        );
    }
    println!("targets (ratio >= 0.9, reset/step < 1): {}", if ok { "met" } else { "NOT met" });
}
