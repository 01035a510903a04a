//! A job stopped at checkpoints and resumed (each time in a fresh environment, as a
//! new process would be) trains exactly as the job run in one go: the same networks,
//! targets and statistics bit for bit, the same episodes, updates, returns and logged
//! scalars — for every method.

use famjoco_agents::checkpoint::{Boundary, Checkpoint};
use famjoco_agents::registry::set_value;
use famjoco_agents::{AgentError, Hyper, Observer, TrainSpec, Trained};
use famjoco_family::Family;
use famjoco_sim::tasks::Env;
use std::path::PathBuf;
use std::sync::Arc;

/// Everything an observer sees, as bits.
#[derive(Default)]
struct Log {
    events: Vec<(u64, String, u64)>,
}

/// Asks for a checkpoint (and a stop) at the first boundary at or after each step of
/// `stop_at`, a checkpoint without a stop at each of `save_at`.
struct Stopper<'a> {
    log: &'a mut Log,
    save_at: Vec<u64>,
    stop_at: Vec<u64>,
    path: PathBuf,
    saves: usize,
}

impl Observer for Stopper<'_> {
    fn episode(&mut self, step: u64, ret: f64, len: usize) {
        self.log.events.push((step, format!("episode {len}"), ret.to_bits()));
    }
    fn scalars(&mut self, step: u64, values: &[(&'static str, f64)]) {
        for (k, v) in values {
            self.log.events.push((step, k.to_string(), v.to_bits()));
        }
    }
    fn boundary(&mut self, step: u64) -> Boundary {
        if self.stop_at.first().is_some_and(|&s| step >= s) {
            self.stop_at.remove(0);
            return Boundary::SaveAndStop;
        }
        if self.save_at.first().is_some_and(|&s| step >= s) {
            self.save_at.remove(0);
            return Boundary::Save;
        }
        Boundary::Continue
    }
    fn checkpoint(&mut self, ck: Checkpoint) -> Result<(), AgentError> {
        ck.write(&self.path).map_err(|e| AgentError::Resume(e.to_string()))?;
        self.saves += 1;
        Ok(())
    }
}

/// The shipped family's base model with short episodes (so stops fall inside and
/// between episodes).
fn env(family: &str, episode_steps: usize, seed: u64) -> Env {
    let f = Family::shipped(family).unwrap();
    let m = famjoco_sim::point_model::compile_base(&f).unwrap();
    Env::new(f.task, Arc::new(m), f.frame_skip, episode_steps, seed).unwrap()
}

fn bits(t: &Trained) -> Vec<(String, Vec<u32>)> {
    let mut v: Vec<(String, Vec<u32>)> = t
        .state
        .iter()
        .map(|(k, x)| {
            let f: Vec<f32> = Vec::try_from(x.to_kind(tch::Kind::Float).flatten(0, -1)).unwrap();
            (k.clone(), f.iter().map(|x| x.to_bits()).collect())
        })
        .collect();
    for (i, l) in t.policy.layers.iter().enumerate() {
        v.push((format!("policy/{i}/w"), l.w.iter().map(|x| x.to_bits()).collect()));
        v.push((format!("policy/{i}/b"), l.b.iter().map(|x| x.to_bits()).collect()));
    }
    v
}

/// The job process's numerics, here: one torch thread (a job's default, `--threads 1`)
/// and MKL on its reproducible AVX2 branch (what `famjoco` pins before training). With
/// two threads and MKL free to dispatch, a bit-for-bit comparison of two trainings in
/// one loaded test process failed on a CI machine (PPO's `log_std`), though a job never
/// trains that way. The thread count is per calling thread (OpenMP, MKL), so every test
/// sets it; the variables are set once, before any test touches libtorch.
fn pin_numerics() {
    static PIN: std::sync::Once = std::sync::Once::new();
    PIN.call_once(|| {
        for (k, v) in [("MKL_CBWR", "AVX2"), ("ATEN_CPU_CAPABILITY", "avx2"), ("DNNL_MAX_CPU_ISA", "AVX2")] {
            std::env::set_var(k, v);
        }
    });
    tch::set_num_threads(1);
}

/// Train in one go, then with periodic saves and stops; compare.
fn check(method: &str, sets: &[(&str, &str)], family: &str, episode_steps: usize, steps: u64, save_at: &[u64], stop_at: &[u64]) {
    let sets: Vec<(String, toml::Value, String)> = sets.iter().map(|(k, v)| (k.to_string(), set_value(v), v.to_string())).collect();
    pin_numerics();
    let hyper = Hyper::resolve(method, None, &sets).unwrap();
    let spec = TrainSpec { steps, seed: 3, device: tch::Device::Cpu };

    let mut once = Log::default();
    let whole = {
        let mut e = env(family, episode_steps, 77);
        let mut obs = Stopper { log: &mut once, save_at: vec![], stop_at: vec![], path: PathBuf::new(), saves: 0 };
        hyper.train(&mut e, spec, None, &mut obs).unwrap()
    };

    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("job.ckpt");
    let mut pieces = Log::default();
    let (mut from, mut stops, mut saves) = (None::<Checkpoint>, 0, 0);
    let resumed = loop {
        // The job's environment; resumed, one with another seed: whatever matters comes
        // from the checkpoint.
        let mut e = env(family, episode_steps, if stops == 0 { 77 } else { 1000 + stops });
        let done = from.as_ref().map_or(0, |c| c.step);
        let mut obs = Stopper {
            log: &mut pieces,
            save_at: save_at.iter().copied().filter(|&s| s > done).collect(),
            stop_at: stop_at.iter().copied().filter(|&s| s > done).collect(),
            path: path.clone(),
            saves: 0,
        };
        let r = hyper.train(&mut e, spec, from.take(), &mut obs);
        saves += obs.saves;
        match r {
            Ok(t) => break t,
            Err(AgentError::Checkpointed { step }) => {
                let ck = Checkpoint::read(&path).unwrap();
                assert_eq!(ck.step, step);
                assert!(step > done, "{method}: a stop must make progress");
                from = Some(ck);
                stops += 1;
            }
            Err(e) => panic!("{method}: {e}"),
        }
    };
    assert_eq!(stops as usize, stop_at.len(), "{method}: every stop was taken");
    assert_eq!(saves, save_at.len() + stop_at.len(), "{method}: every checkpoint was written");
    assert_eq!((resumed.episodes, resumed.env_steps, resumed.updates), (whole.episodes, whole.env_steps, whole.updates), "{method}");
    assert!(
        whole.updates > 0 && whole.episodes > 2,
        "{method}: the test must train ({} updates, {} episodes)",
        whole.updates,
        whole.episodes
    );
    let (a, b) = (bits(&whole), bits(&resumed));
    assert_eq!(a.len(), b.len());
    for ((ka, va), (kb, vb)) in a.iter().zip(&b) {
        assert_eq!(ka, kb);
        assert!(va == vb, "{method}: `{ka}` differs after resuming");
    }
    assert_eq!(once.events.len(), pieces.events.len(), "{method}: observed events");
    assert!(once.events == pieces.events, "{method}: the observed returns and scalars differ after resuming");
}

#[test]
fn sac_resumed_equals_uninterrupted() {
    let s = [("hidden", "[32, 32]"), ("learning_starts", "100"), ("batch_size", "32"), ("buffer_size", "250"), ("log_every", "20")];
    // The buffer (250 rows) wraps before the second stop.
    check("sac", &s, "pendulum", 70, 600, &[130], &[211, 377]);
}

#[test]
fn td3_resumed_equals_uninterrupted() {
    let s = [("hidden", "[32, 32]"), ("learning_starts", "100"), ("batch_size", "32"), ("buffer_size", "250"), ("log_every", "20")];
    check("td3", &s, "pendulum", 70, 600, &[130], &[211, 377]);
}

#[test]
fn dqn_resumed_equals_uninterrupted() {
    let s =
        [("hidden", "[32]"), ("learning_starts", "100"), ("batch_size", "32"), ("buffer_size", "300"), ("target_network_frequency", "50")];
    check("dqn", &s, "cartpole", 60, 900, &[150], &[333, 701]);
    // SB3's form: several gradient steps per training, Huber loss, clipped gradients.
    let s = [
        ("hidden", "[32]"),
        ("learning_starts", "100"),
        ("train_frequency", "16"),
        ("gradient_steps", "4"),
        ("loss", "huber"),
        ("max_grad_norm", "10"),
    ];
    check("dqn", &s, "cartpole", 60, 900, &[150], &[333]);
}

#[test]
fn ppo_resumed_equals_uninterrupted() {
    let s = [("hidden", "[16]"), ("n_steps", "128"), ("batch_size", "32"), ("n_epochs", "2")];
    check("ppo", &s, "pendulum", 50, 900, &[200], &[300, 650]);
    // Discrete actions (categorical head), annealed learning rate.
    let s = [("hidden", "[16]"), ("n_steps", "128"), ("batch_size", "32"), ("n_epochs", "2"), ("anneal_lr", "true")];
    check("ppo", &s, "cartpole", 60, 900, &[], &[300]);
    // Three environments in lockstep (the extra two and their running returns come from
    // the checkpoint), SB3's linear schedules, a budget that ends mid-round.
    let s = [
        ("hidden", "[16]"),
        ("n_steps", "64"),
        ("n_envs", "3"),
        ("batch_size", "32"),
        ("n_epochs", "2"),
        ("linear_lr", "true"),
        ("linear_clip_range", "true"),
    ];
    check("ppo", &s, "pendulum", 50, 901, &[150], &[300, 650]);
}

#[test]
fn trpo_resumed_equals_uninterrupted() {
    let s = [("hidden", "[16]"), ("n_steps", "128"), ("vf_batch_size", "32"), ("vf_epochs", "2")];
    check("trpo", &s, "pendulum", 50, 900, &[200], &[300, 650]);
    let s = [("hidden", "[16]"), ("n_steps", "64"), ("n_envs", "2"), ("vf_batch_size", "32"), ("vf_epochs", "2")];
    check("trpo", &s, "cartpole", 60, 900, &[], &[333]);
}

#[test]
fn ars_resumed_equals_uninterrupted() {
    check("ars", &[("n_directions", "4"), ("deltas_used", "2")], "cartpole", 60, 4000, &[900], &[1500, 2600]);
    check("ars", &[("n_directions", "4"), ("deltas_used", "4"), ("normalize_states", "false")], "cartpole", 60, 3000, &[], &[1500]);
}

#[test]
fn a_checkpoint_of_another_method_is_refused() {
    pin_numerics();
    let mut e = env("pendulum", 50, 0);
    let ck = Checkpoint::new("td3", 10);
    let spec = TrainSpec { steps: 100, seed: 0, device: tch::Device::Cpu };
    let err = Hyper::defaults("sac").unwrap().train(&mut e, spec, Some(ck), &mut famjoco_agents::Quiet).err().unwrap();
    assert_eq!(err.to_string(), "cannot resume from the checkpoint: method: saved by td3, resumed as sac");
}
