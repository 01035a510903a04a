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

/// One rollout of `n` steps (observations as the agent saw them, i.e. normalized): with
/// several environments, one contiguous segment per environment (as SB3 flattens its
/// `(n_steps, n_envs)` buffer env by env).
pub struct Rollout {
    pub od: usize,
    pub ad: usize,
    pub obs: Vec<f32>,
    pub act: Vec<f32>,
    pub rew: Vec<f32>,
    /// The episode ended after this step (terminated or truncated).
    pub end: Vec<bool>,
    pub terminated: Vec<bool>,
    /// The last step of its environment's segment: what follows is another
    /// environment's (or nothing), never this one's next state.
    pub last: Vec<bool>,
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
            last: Vec::with_capacity(n),
            boot: Vec::new(),
        }
    }

    /// The environments' segments, one after the other.
    pub fn concat(parts: Vec<Rollout>) -> Rollout {
        let (od, ad) = (parts[0].od, parts[0].ad);
        let mut r = Rollout::new(parts.iter().map(Rollout::len).sum(), od, ad);
        for p in parts {
            let offset = r.len();
            r.boot.extend(p.boot.into_iter().map(|(t, o)| (t + offset, o)));
            r.obs.extend(p.obs);
            r.act.extend(p.act);
            r.rew.extend(p.rew);
            r.end.extend(p.end);
            r.terminated.extend(p.terminated);
            r.last.extend(p.last);
        }
        r
    }

    /// Mark the last step as its segment's last.
    pub fn seal(&mut self) {
        if let Some(l) = self.last.last_mut() {
            *l = true;
        }
    }

    /// Where the sum of discounted TD errors restarts: an episode's end or a segment's.
    pub fn cuts(&self) -> Vec<bool> {
        self.end.iter().zip(&self.last).map(|(e, l)| *e || *l).collect()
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
        self.last.push(false);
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
    /// the segment. `values` holds V(obs_t); `boot_values` the values of `self.boot`.
    pub fn next_values(&self, values: &[f32], boot_values: &[f32]) -> Vec<f32> {
        let n = self.len();
        let mut next = vec![0f32; n];
        for t in 0..n {
            if !self.end[t] && !self.last[t] {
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

/// What an on-policy method (PPO, TRPO) carries from one rollout to the next: its actor
/// and critic, its optimizer (PPO's for both; TRPO's for the value function, the policy
/// stepping by its trust region), its collector (environments beyond the job's,
/// normalizers, episode state) and its loop. A checkpoint saves them all.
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

/// One environment's place in the collector: its current observation (raw, and
/// normalized as the agent sees it) and its running discounted return (for the reward
/// normalization).
struct Slot {
    cur: Vec<f32>,
    raw: Vec<f32>,
    ret: f64,
}

/// Collects rollouts from `n_envs` environments stepped in lockstep (SB3's vectorized
/// environments): the job's own and `n_envs − 1` more of the same point model, seeded
/// from the job's seed. The policy's output runs on the host (the weights are fixed
/// during a rollout, so no torch call per step); the normalization statistics are
/// shared by every environment (`VecNormalize`), the episodes run on across rollouts.
pub struct Collector {
    slots: Vec<Slot>,
    /// Environments 1.. (the job's own, environment 0, is passed to every call).
    extra: Vec<Env>,
    pub obs_norm: Option<ObsNorm>,
    pub rew_norm: Option<RewardNorm>,
    pub episodes: usize,
}

/// The seed of the collector's environment `k` ≥ 1 (SplitMix64 of the job's seed and k).
fn env_seed(seed: u64, k: usize) -> u64 {
    let mut z = seed.wrapping_add((k as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl Collector {
    pub fn new(
        env: &mut Env,
        n_envs: usize,
        seed: u64,
        obs_norm: Option<ObsNorm>,
        rew_norm: Option<RewardNorm>,
    ) -> Result<Collector, AgentError> {
        let od = env.obs_dim();
        let extra = (1..n_envs).map(|k| env.fork(env_seed(seed, k))).collect::<Result<Vec<_>, _>>()?;
        let slots = (0..n_envs).map(|_| Slot { cur: vec![0.0; od], raw: vec![0.0; od], ret: 0.0 }).collect();
        let mut c = Collector { slots, extra, obs_norm, rew_norm, episodes: 0 };
        env.reset(&mut c.slots[0].raw);
        c.observe_new(0);
        for k in 1..n_envs {
            c.extra[k - 1].reset(&mut c.slots[k].raw);
            c.observe_new(k);
        }
        Ok(c)
    }

    /// Normalize environment `k`'s freshly observed raw observation, updating the
    /// statistics.
    fn observe_new(&mut self, k: usize) {
        let s = &mut self.slots[k];
        match &mut self.obs_norm {
            Some(n) => n.update_normalize(&s.raw, &mut s.cur),
            None => s.cur.copy_from_slice(&s.raw),
        }
    }

    /// The collector's state between rollouts: every environment's observation (raw
    /// and normalized), the extra environments themselves, the normalization statistics
    /// and running returns, the episode count. (With one environment the keys are the
    /// ones written before several existed, so earlier checkpoints resume.)
    pub fn save(&self, ck: &mut Checkpoint) {
        let cat = |f: fn(&Slot) -> &Vec<f32>| self.slots.iter().flat_map(|s| f(s).iter().copied()).collect::<Vec<f32>>();
        ck.put_f32s("collector/cur", &cat(|s| &s.cur));
        ck.put_f32s("collector/raw", &cat(|s| &s.raw));
        ck.put("collector/episodes", &self.episodes);
        for (k, e) in self.extra.iter().enumerate() {
            ck.put_env_named(&format!("collector/env{}", k + 1), e);
        }
        if let Some(n) = &self.obs_norm {
            ck.put_rms("collector/obs_norm", &n.rms);
        }
        if let Some(n) = &self.rew_norm {
            ck.put_rms("collector/reward_norm", &n.rms);
            ck.put_f64s("collector/reward_norm/ret", &self.slots.iter().map(|s| s.ret).collect::<Vec<_>>());
        }
    }

    pub fn load(&mut self, ck: &Checkpoint) -> Result<(), CheckpointError> {
        let (cur, raw) = (ck.f32s("collector/cur")?, ck.f32s("collector/raw")?);
        let od = self.slots[0].cur.len();
        if cur.len() != od * self.slots.len() || raw.len() != cur.len() {
            let msg = format!("{} observation values saved, {} environments of {od} expected", cur.len(), self.slots.len());
            return Err(CheckpointError::Mismatch { name: "collector".into(), msg });
        }
        for (k, s) in self.slots.iter_mut().enumerate() {
            s.cur.copy_from_slice(&cur[k * od..(k + 1) * od]);
            s.raw.copy_from_slice(&raw[k * od..(k + 1) * od]);
        }
        self.episodes = ck.get("collector/episodes")?;
        for (k, e) in self.extra.iter_mut().enumerate() {
            ck.load_env_named(&format!("collector/env{}", k + 1), e)?;
        }
        if let Some(n) = &mut self.obs_norm {
            ck.load_rms("collector/obs_norm", &mut n.rms)?;
        }
        if let Some(n) = &mut self.rew_norm {
            ck.load_rms("collector/reward_norm", &mut n.rms)?;
            let rets = ck.f64s("collector/reward_norm/ret")?;
            if rets.len() != self.slots.len() {
                return Err(CheckpointError::Mismatch {
                    name: "collector/reward_norm/ret".into(),
                    msg: format!("{} returns saved", rets.len()),
                });
            }
            self.slots.iter_mut().zip(rets).for_each(|(s, r)| s.ret = r);
        }
        Ok(())
    }

    /// `n` steps over all environments in lockstep rounds (environment 0, 1, … in each
    /// round; a last partial round steps the first ones), actions sampled from the
    /// policy's output: mean(obs) + std·ε (stored unclipped, clipped by the
    /// environment), or an index drawn from softmax(logits). `step0` is the number of
    /// environment steps (of all environments) before this rollout.
    #[allow(clippy::too_many_arguments)]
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
        let (od, ad, k) = (env.obs_dim(), env.act_dim(), self.slots.len());
        let mut parts: Vec<Rollout> = (0..k).map(|e| Rollout::new(n / k + usize::from(e < n % k), od, ad)).collect();
        let mut act = vec![0f32; ad];
        // The extra environments step through `step_one(&mut self, …)`: held apart
        // meanwhile (and put back whatever happens).
        let mut extra = std::mem::take(&mut self.extra);
        let res = (0..n).try_for_each(|t| {
            let e = t % k;
            let m = mean.forward(&self.slots[e].cur);
            match sampler {
                Sampler::Gaussian { std } => {
                    for j in 0..ad {
                        let z: f32 = rng.sample(StandardNormal);
                        act[j] = m[j] + std[j] * z;
                    }
                }
                Sampler::Categorical => act[0] = sample_categorical(m.as_slice(), rng) as f32,
            }
            let envk = if e == 0 { &mut *env } else { &mut extra[e - 1] };
            self.step_one(envk, e, &act, &mut parts[e], step0 + t as u64 + 1, observer)
        });
        self.extra = extra;
        res?;
        for (e, p) in parts.iter_mut().enumerate() {
            if !p.is_empty() {
                if !p.end[p.len() - 1] {
                    p.boot.push((p.len() - 1, self.slots[e].cur.clone()));
                }
                p.seal();
            }
        }
        Ok(Rollout::concat(parts))
    }

    /// Step environment `e` (`env`) with `act`, record the step into its segment, and
    /// reset it at an episode's end.
    fn step_one(
        &mut self,
        env: &mut Env,
        e: usize,
        act: &[f32],
        r: &mut Rollout,
        step: u64,
        observer: &mut dyn Observer,
    ) -> Result<(), AgentError> {
        let slot = &mut self.slots[e];
        let s = env.step(act, &mut slot.raw);
        check_obs(&slot.raw, step)?;
        let end = s.terminated || s.truncated;
        let rew = match &mut self.rew_norm {
            Some(rn) => rn.normalize(&mut slot.ret, s.reward, end),
            None => s.reward,
        } as f32;
        r.push(&slot.cur, act, rew, s.terminated, s.truncated);
        if end {
            if s.truncated {
                let mut fin = vec![0f32; slot.raw.len()];
                match &self.obs_norm {
                    Some(on) => on.normalize(&slot.raw, &mut fin),
                    None => fin.copy_from_slice(&slot.raw),
                }
                r.boot.push((r.len() - 1, fin));
            }
            let ep = env.episode();
            observer.episode(step, ep.ret, ep.steps);
            self.episodes += 1;
            env.reset(&mut slot.raw);
        }
        self.observe_new(e);
        observer.steps(step);
        Ok(())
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
        let mut col = Collector::new(&mut env, 1, 0, Some(norm), None).unwrap();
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
    fn several_environments_fill_one_segment_each_and_bootstrap_each_from_its_own_state() {
        // Three environments, 4-step episodes, 10 steps: rounds of three, the last round
        // steps environment 0 only (segments of 4, 3, 3 steps).
        let mut env = pendulum(4, 11);
        let mut col = Collector::new(&mut env, 3, 9, None, None).unwrap();
        let ac = ActorCritic::new(tch::Device::Cpu, 3, env.action_space(), &[8], 0.0);
        let mut rng = SeededRng::seed_from_u64(3);
        let r = col.collect(&mut env, &ac.host_policy(&[-2.0], &[2.0]), &ac.sampler(), 10, 0, &mut rng, &mut NoObserver).unwrap();
        assert_eq!(r.len(), 10);
        let lasts: Vec<usize> = (0..10).filter(|&t| r.last[t]).collect();
        assert_eq!(lasts, vec![3, 6, 9], "segment ends");
        // Environment 0's 4 steps are one whole episode (truncated at its end); the
        // others' 3 steps end mid-episode: each bootstraps from its own next state.
        assert_eq!((r.end[3], r.end[6], r.end[9]), (true, false, false));
        assert_eq!(r.boot.iter().map(|(t, _)| *t).collect::<Vec<_>>(), vec![3, 6, 9]);
        // GAE never carries across a segment: the cut flags include every segment end.
        let cuts = r.cuts();
        assert!(cuts[6] && cuts[9] && !cuts[5]);
        // The environments differ (their own seeds): their first observations too.
        assert_ne!(r.obs[0..3], r.obs[4 * 3..5 * 3]);
        assert_ne!(r.obs[4 * 3..5 * 3], r.obs[7 * 3..8 * 3]);
        // A continuing segment's next value is the next step's, never the next segment's.
        let values: Vec<f32> = (0..10).map(|t| t as f32).collect();
        let next = r.next_values(&values, &[100.0, 200.0, 300.0]);
        assert_eq!(next[4], 5.0);
        assert_eq!((next[6], next[9]), (200.0, 300.0));
    }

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
        r.seal();
        let values = [1.0, 2.0, 3.0, 2.0, 5.0];
        let next = r.next_values(&values, &[10.0, 4.0]);
        assert_eq!(next, vec![2.0, 10.0, 2.0, 0.0, 4.0]);
        let (g, l) = (0.5f32, 0.8f32);
        let (adv, ret) = gae(&r.rew, &values, &next, &r.cuts(), g, l);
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
