//! On-policy rollout storage and generalized advantage estimation, shared by PPO and
//! TRPO. An episode end is either a termination (no bootstrap: the next value is 0) or
//! a truncation by the time limit (bootstrap from the value of the true final state).

use super::actor_critic::ActorCritic;
use super::checkpoint::{Checkpoint, CheckpointError};
use super::nets::rows;
use super::nets::Adam;
use super::normalize::{ObsNorm, RewardNorm};
use super::policy::Policy;
use super::training::{check_obs, Loop, Observer, Resumable};
use super::AgentError;
use famjoco_sim::rng::SeededRng;
use famjoco_sim::tasks::Env;
use rand::Rng;
use rand_distr::StandardNormal;
use tch::{Device, Tensor};

/// How the rollout collector samples an action from the host policy's output.
#[derive(Debug, Clone)]
pub enum Sampler {
    /// output + std·ε, stored unclipped (the environment clips).
    Gaussian { std: Vec<f32> },
    /// An index drawn from softmax(output).
    Categorical,
}

/// One rollout of `n` steps (observations as the agent saw them, i.e. normalized).
pub struct Rollout {
    pub od: usize,
    pub ad: usize,
    pub obs: Vec<f32>,
    pub act: Vec<f32>,
    pub rew: Vec<f32>,
    /// The episode ended after this step (terminated or truncated).
    pub end: Vec<bool>,
    pub terminated: Vec<bool>,
    /// Observations to bootstrap from: the final observation of every truncated step,
    /// and the observation after the rollout's last step when its episode goes on.
    pub boot: Vec<(usize, Vec<f32>)>,
}

impl Rollout {
    pub fn new(n: usize, od: usize, ad: usize) -> Rollout {
        Rollout {
            od,
            ad,
            obs: Vec::with_capacity(n * od),
            act: Vec::with_capacity(n * ad),
            rew: Vec::with_capacity(n),
            end: Vec::with_capacity(n),
            terminated: Vec::with_capacity(n),
            boot: Vec::new(),
        }
    }

    pub fn len(&self) -> usize {
        self.rew.len()
    }
    pub fn is_empty(&self) -> bool {
        self.rew.is_empty()
    }

    pub fn push(&mut self, obs: &[f32], act: &[f32], rew: f32, terminated: bool, truncated: bool) {
        self.obs.extend_from_slice(obs);
        self.act.extend_from_slice(act);
        self.rew.push(rew);
        self.end.push(terminated || truncated);
        self.terminated.push(terminated);
    }

    pub fn obs_tensor(&self, device: Device) -> Tensor {
        rows(&self.obs, self.od, device)
    }
    pub fn act_tensor(&self, device: Device) -> Tensor {
        rows(&self.act, self.ad, device)
    }

    pub fn boot_tensor(&self, device: Device) -> Tensor {
        let flat: Vec<f32> = self.boot.iter().flat_map(|(_, o)| o.iter().copied()).collect();
        rows(&flat, self.od, device)
    }

    /// The value of the state after each step: the next step's value inside an episode,
    /// 0 after a termination, V(final observation) after a truncation or at the end of
    /// the rollout. `values` holds V(obs_t); `boot_values` the values of `self.boot`.
    pub fn next_values(&self, values: &[f32], boot_values: &[f32]) -> Vec<f32> {
        let n = self.len();
        let mut next = vec![0f32; n];
        for t in 0..n {
            if !self.end[t] && t + 1 < n {
                next[t] = values[t + 1];
            }
        }
        for ((t, _), v) in self.boot.iter().zip(boot_values) {
            if !self.terminated[*t] {
                next[*t] = *v;
            }
        }
        next
    }
}

impl Collector {
    /// The collector's state between rollouts: the current observation (raw and
    /// normalized), the normalization statistics, the running discounted return, the
    /// episode count.
    pub fn save(&self, ck: &mut Checkpoint) {
        ck.put_f32s("collector/cur", &self.cur);
        ck.put_f32s("collector/raw", &self.raw);
        ck.put("collector/episodes", &self.episodes);
        if let Some(n) = &self.obs_norm {
            ck.put_rms("collector/obs_norm", &n.rms);
        }
        if let Some(n) = &self.rew_norm {
            ck.put_rms("collector/reward_norm", &n.rms);
            ck.put_f64s("collector/reward_norm/ret", &[n.ret]);
        }
    }

    pub fn load(&mut self, ck: &Checkpoint) -> Result<(), CheckpointError> {
        let (cur, raw) = (ck.f32s("collector/cur")?, ck.f32s("collector/raw")?);
        if cur.len() != self.cur.len() || raw.len() != self.raw.len() {
            return Err(CheckpointError::Mismatch { name: "collector".into(), msg: format!("{} observation values saved", cur.len()) });
        }
        self.cur.copy_from_slice(cur);
        self.raw.copy_from_slice(raw);
        self.episodes = ck.get("collector/episodes")?;
        if let Some(n) = &mut self.obs_norm {
            ck.load_rms("collector/obs_norm", &mut n.rms)?;
        }
        if let Some(n) = &mut self.rew_norm {
            ck.load_rms("collector/reward_norm", &mut n.rms)?;
            n.ret = ck.f64s("collector/reward_norm/ret")?[0];
        }
        Ok(())
    }
}

/// Collects rollouts with a diagonal-Gaussian policy whose mean network runs on the
/// host (the weights are fixed during a rollout, so no torch call per step), keeping the
/// environment's episode and the normalization statistics across rollouts.
/// What an on-policy method (PPO, TRPO) carries from one rollout to the next: its actor
/// and critic, its optimizer (PPO's for both; TRPO's for the value function, the policy
/// stepping by its trust region), its collector (normalizers, episode state) and its
/// loop. A checkpoint saves them all.
pub struct OnPolicy {
    pub ac: ActorCritic,
    pub opt: Adam,
    pub col: Collector,
    pub lp: Loop,
}

impl Resumable for OnPolicy {
    fn save(&self, ck: &mut Checkpoint) {
        ck.put_store("actor_critic", &self.ac.vs);
        ck.put_adam("opt", &self.opt);
        self.col.save(ck);
        self.lp.save(ck);
    }
    fn load(&mut self, ck: &Checkpoint) -> Result<(), CheckpointError> {
        ck.load_store("actor_critic", &self.ac.vs)?;
        ck.load_adam("opt", &mut self.opt)?;
        self.col.load(ck)?;
        self.lp.load(ck)
    }
}

pub struct Collector {
    /// The current observation, normalized.
    cur: Vec<f32>,
    raw: Vec<f32>,
    pub obs_norm: Option<ObsNorm>,
    pub rew_norm: Option<RewardNorm>,
    pub episodes: usize,
}

impl Collector {
    pub fn new(env: &mut Env, obs_norm: Option<ObsNorm>, rew_norm: Option<RewardNorm>) -> Collector {
        let od = env.obs_dim();
        let mut c = Collector { cur: vec![0.0; od], raw: vec![0.0; od], obs_norm, rew_norm, episodes: 0 };
        env.reset(&mut c.raw);
        c.observe_new();
        c
    }

    /// Normalize a freshly observed `raw` into `cur`, updating the statistics.
    fn observe_new(&mut self) {
        match &mut self.obs_norm {
            Some(n) => n.update_normalize(&self.raw, &mut self.cur),
            None => self.cur.copy_from_slice(&self.raw),
        }
    }

    /// `n` steps with actions sampled from the policy's output: mean(obs) + std·ε
    /// (stored unclipped, clipped by the environment), or an index drawn from
    /// softmax(logits). `step0` is the number of environment steps before this rollout.
    pub fn collect(
        &mut self,
        env: &mut Env,
        mean: &Policy,
        sampler: &Sampler,
        n: usize,
        step0: u64,
        rng: &mut SeededRng,
        observer: &mut dyn Observer,
    ) -> Result<Rollout, AgentError> {
        let (od, ad) = (env.obs_dim(), env.act_dim());
        let mut r = Rollout::new(n, od, ad);
        let mut act = vec![0f32; ad];
        for t in 0..n {
            let m = mean.forward(&self.cur);
            match sampler {
                Sampler::Gaussian { std } => {
                    for k in 0..ad {
                        let e: f32 = rng.sample(StandardNormal);
                        act[k] = m[k] + std[k] * e;
                    }
                }
                Sampler::Categorical => act[0] = sample_categorical(m.as_slice(), rng) as f32,
            }
            let s = env.step(&act, &mut self.raw);
            let step = step0 + t as u64 + 1;
            check_obs(&self.raw, step)?;
            let end = s.terminated || s.truncated;
            let rew = match &mut self.rew_norm {
                Some(rn) => rn.normalize(s.reward, end),
                None => s.reward,
            } as f32;
            r.push(&self.cur, &act, rew, s.terminated, s.truncated);
            if end {
                if s.truncated {
                    let mut fin = vec![0f32; od];
                    match &self.obs_norm {
                        Some(on) => on.normalize(&self.raw, &mut fin),
                        None => fin.copy_from_slice(&self.raw),
                    }
                    r.boot.push((t, fin));
                }
                let ep = env.episode();
                observer.episode(step, ep.ret, ep.steps);
                self.episodes += 1;
                env.reset(&mut self.raw);
            }
            self.observe_new();
            observer.steps(step);
        }
        if !r.end[n - 1] {
            r.boot.push((n - 1, self.cur.clone()));
        }
        Ok(r)
    }
}

/// An index drawn from softmax(logits).
pub fn sample_categorical(logits: &[f32], rng: &mut SeededRng) -> usize {
    let top = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let w: Vec<f64> = logits.iter().map(|&l| ((l - top) as f64).exp()).collect();
    let mut u = rng.gen::<f64>() * w.iter().sum::<f64>();
    for (i, x) in w.iter().enumerate() {
        if u < *x {
            return i;
        }
        u -= x;
    }
    w.len() - 1
}

/// Generalized advantage estimation. `next_values[t]` is the value of the state after
/// step t (see [`Rollout::next_values`]), `end[t]` whether an episode ended after step t.
/// Returns (advantages, returns = advantages + values).
pub fn gae(rew: &[f32], values: &[f32], next_values: &[f32], end: &[bool], gamma: f32, lambda: f32) -> (Vec<f32>, Vec<f32>) {
    let n = rew.len();
    let mut adv = vec![0f32; n];
    let mut running = 0f32;
    for t in (0..n).rev() {
        let delta = rew[t] + gamma * next_values[t] - values[t];
        // The sum of discounted TD errors restarts at every episode boundary.
        let carry = if end[t] { 0.0 } else { running };
        running = delta + gamma * lambda * carry;
        adv[t] = running;
    }
    let ret = adv.iter().zip(values).map(|(a, v)| a + v).collect();
    (adv, ret)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::actor_critic::ActorCritic;
    use rand::SeedableRng;

    /// The shipped pendulum's base model with `episode_steps`-step episodes.
    fn pendulum(episode_steps: usize, seed: u64) -> Env {
        let f = famjoco_family::Family::shipped("pendulum").unwrap();
        let m = famjoco_sim::point_model::compile_base(&f).unwrap();
        Env::new(famjoco_sim::TaskKind::Pendulum, std::sync::Arc::new(m), 1, episode_steps, seed).unwrap()
    }

    #[test]
    fn a_truncation_bootstraps_from_the_normalized_final_observation_not_the_reset_one() {
        // 3-step episodes, 7 steps: truncations after steps 2 and 5, the rollout ends
        // after step 6. Observation statistics pinned (a huge count) so normalizing is
        // (x − 0.5) / 2.
        let mut env = pendulum(3, 11);
        let mut norm = ObsNorm::new(3, 10.0);
        norm.rms = super::super::normalize::RunningMeanStd { mean: vec![0.5; 3], var: vec![4.0; 3], count: 1e15 };
        let mut col = Collector::new(&mut env, Some(norm), None);
        let ac = ActorCritic::new(tch::Device::Cpu, 3, env.action_space(), &[8], 0.0);
        let mut rng = SeededRng::seed_from_u64(3);
        let r = col.collect(&mut env, &ac.host_policy(&[-2.0], &[2.0]), &ac.sampler(), 7, 0, &mut rng, &mut NoObserver).unwrap();
        assert_eq!(r.boot.iter().map(|(t, _)| *t).collect::<Vec<_>>(), vec![2, 5, 6]);
        // Replay the same actions in a twin environment: its raw observations after steps
        // 3 and 6 are the final ones of the two truncated episodes.
        let mut twin = pendulum(3, 11);
        let mut raw = [0f32; 3];
        twin.reset(&mut raw);
        let mut finals = Vec::new();
        for t in 0..6 {
            twin.step(&r.act[t..t + 1], &mut raw);
            if t % 3 == 2 {
                finals.push(raw);
                twin.reset(&mut raw);
            }
        }
        for (k, (_, boot)) in r.boot.iter().take(2).enumerate() {
            let want: Vec<f32> = finals[k].iter().map(|x| (x - 0.5) / 2.0).collect();
            for (a, b) in boot.iter().zip(&want) {
                assert!((a - b).abs() < 1e-5, "episode {k}: bootstrap obs {boot:?}, normalized final obs {want:?}");
            }
        }
        // The next episode's first observation (what a wrong bootstrap would use) differs.
        assert!((r.obs[3 * 3] - r.boot[0].1[0]).abs() > 1e-3);
    }

    struct NoObserver;
    impl Observer for NoObserver {}

    #[test]
    fn gae_by_hand_with_a_truncation_and_a_termination() {
        // Steps 0,1: episode truncated after step 1 (bootstrap V(final) = 10).
        // Steps 2,3: terminated after step 3 (no bootstrap).
        // Step 4: rollout ends mid-episode (bootstrap V(next) = 4).
        let mut r = Rollout::new(5, 1, 1);
        for t in 0..5 {
            r.push(&[t as f32], &[0.0], 1.0, t == 3, t == 1);
        }
        r.boot = vec![(1, vec![0.0]), (4, vec![0.0])];
        let values = [1.0, 2.0, 3.0, 2.0, 5.0];
        let next = r.next_values(&values, &[10.0, 4.0]);
        assert_eq!(next, vec![2.0, 10.0, 2.0, 0.0, 4.0]);
        let (g, l) = (0.5f32, 0.8f32);
        let (adv, ret) = gae(&r.rew, &values, &next, &r.end, g, l);
        // δ_t = r + γ V' − V
        let d = [1.0 + 0.5 * 2.0 - 1.0, 1.0 + 0.5 * 10.0 - 2.0, 1.0 + 0.5 * 2.0 - 3.0, 1.0 - 2.0, 1.0 + 0.5 * 4.0 - 5.0];
        let want = [d[0] + g * l * d[1], d[1], d[2] + g * l * d[3], d[3], d[4]];
        for t in 0..5 {
            assert!((adv[t] - want[t]).abs() < 1e-6, "t={t}: {} vs {}", adv[t], want[t]);
            assert!((ret[t] - (want[t] + values[t])).abs() < 1e-6);
        }
    }

    #[test]
    fn lambda_one_gives_discounted_returns_to_go() {
        let rew = [1.0, 1.0, 1.0];
        let values = [0.0; 3];
        let (adv, _) = gae(&rew, &values, &[0.0; 3], &[false, false, true], 0.9, 1.0);
        assert!((adv[0] - (1.0 + 0.9 + 0.81)).abs() < 1e-6);
    }
}
