//! The size and cost of a mid-training checkpoint of the largest job famjoco runs: SAC
//! on half_cheetah with a full 1M-transition replay buffer, against the naive layout
//! (every field of every transition as f32) measured in the same run, and the time
//! spent checkpointing as a fraction of training at the default interval.
//!
//! `cargo bench --bench checkpoint` (FAMJOCO_BENCH_REPLAY_ROWS, default 1 000 000). The
//! checkpoint is the state of a real SAC run (networks, targets, optimizers, the
//! temperature, every generator, the environment), its replay buffer then filled to the
//! full size with transitions of random actions on the nominal point.

use famjoco::agents::buffer::Replay;
use famjoco::agents::checkpoint::{Boundary, Checkpoint};
use famjoco::agents::{self, AgentError, Hyper, Observer, TrainSpec};
use famjoco::family::Family;
use famjoco::point_model::{compile_base, compile_point};
use rand::{Rng, SeedableRng};
use std::time::Instant;

/// Keeps the checkpoint asked for at `at`, and times the learning phase.
struct Grab {
    at: u64,
    ck: Option<Checkpoint>,
    learning_from: u64,
    started: Option<Instant>,
}

impl Observer for Grab {
    fn steps(&mut self, done: u64) {
        if done == self.learning_from {
            self.started = Some(Instant::now());
        }
    }
    fn boundary(&mut self, step: u64) -> Boundary {
        if step == self.at {
            Boundary::Save
        } else {
            Boundary::Continue
        }
    }
    fn checkpoint(&mut self, ck: Checkpoint) -> Result<(), AgentError> {
        self.ck = Some(ck);
        Ok(())
    }
}

fn main() {
    let rows: usize = std::env::var("FAMJOCO_BENCH_REPLAY_ROWS").ok().and_then(|v| v.parse().ok()).unwrap_or(1_000_000);
    let f = Family::shipped("half_cheetah").unwrap();
    let base = compile_base(&f).unwrap();
    let pm = compile_point(&f, &base, f.point("nominal").unwrap()).unwrap();
    let (learning_starts, timed) = (1000u64, 1000u64);
    let c = agents::sac::Config { learning_starts, buffer_size: rows, ..Default::default() };
    let total = learning_starts + timed + 1;
    let mut grab = Grab { at: total - 1, ck: None, learning_from: learning_starts + 1, started: None };
    let mut env = pm.env(&f, 0).unwrap();
    let spec = TrainSpec { steps: total, seed: 0, device: tch::Device::Cpu };
    Hyper::Sac(c).train(&mut env, spec, None, &mut grab).unwrap();
    let sac_rate = (timed - 1) as f64 / grab.started.unwrap().elapsed().as_secs_f64();
    let mut ck = grab.ck.take().unwrap();

    // Fill the buffer to its capacity: 1000-step episodes of uniform random actions.
    let t0 = Instant::now();
    let (od, ad) = (env.obs_dim(), env.act_dim());
    let mut replay = Replay::new(rows, od, ad);
    let mut rng = rand::rngs::StdRng::seed_from_u64(1);
    let (mut obs, mut next, mut act) = (vec![0f32; od], vec![0f32; od], vec![0f32; ad]);
    env.reset(&mut obs);
    for _ in 0..rows {
        act.iter_mut().for_each(|a| *a = rng.gen_range(-1.0..1.0));
        let s = env.step(&act, &mut next);
        replay.push(&obs, &act, s.reward as f32, &next, s.terminated);
        if s.terminated || s.truncated {
            env.reset(&mut obs);
        } else {
            std::mem::swap(&mut obs, &mut next);
        }
    }
    eprintln!("filled {rows} transitions in {:.1} s", t0.elapsed().as_secs_f64());
    replay.save(&mut ck, "replay");
    ck.put_env(&env);

    let dir = tempfile::tempdir_in(std::env::var("CARGO_TARGET_DIR").unwrap_or_else(|_| "/var/tmp".into())).unwrap();
    let path = dir.path().join("sac.ckpt");
    let t = Instant::now();
    ck.write(&path).unwrap();
    let write_s = t.elapsed().as_secs_f64();
    let size = std::fs::metadata(&path).unwrap().len() as f64;
    let t = Instant::now();
    let back = Checkpoint::read(&path).unwrap();
    let read_s = t.elapsed().as_secs_f64();
    assert!(back == ck, "the checkpoint reads back as written");
    let t = Instant::now();
    let loaded = Replay::load(&back, "replay", rows, od, ad).unwrap();
    let load_s = t.elapsed().as_secs_f64();
    assert_eq!(loaded.len(), rows);

    // Baseline: every field of every transition as f32 (obs, next, act, reward, done).
    let naive = (rows * (2 * od + ad + 2) * 4) as f64;
    println!("SAC half_cheetah checkpoint, {rows} transitions in the replay buffer:");
    println!(
        "  file {:.1} MB ({:.1} bytes/transition); naive replay layout {:.1} MB: ratio {:.2}",
        size / 1e6,
        size / rows as f64,
        naive / 1e6,
        size / naive
    );
    println!("  write {write_s:.2} s ({:.0} MB/s), read {read_s:.2} s, rebuild the buffer {load_s:.2} s", size / 1e6 / write_s);
    let interval = 300.0;
    println!(
        "  SAC trains at {sac_rate:.0} env-steps/s here: at the default interval (5 min = {:.0} env-steps) checkpointing takes {:.2} % of training",
        sac_rate * interval,
        100.0 * write_s / interval
    );
    println!(
        "  at --checkpoint-every 10000 env-steps ({:.0} s of training): {:.2} %",
        10000.0 / sac_rate,
        100.0 * write_s / (10000.0 / sac_rate)
    );
}
