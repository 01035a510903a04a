//! Replay buffer for the off-policy methods. Each transition keeps the true next
//! observation and whether the episode *terminated*; a time-limit truncation is stored
//! as not terminated, so the critic target bootstraps from the next state.

use super::checkpoint::{Blob, Checkpoint, CheckpointError};
use super::nets::rows;
use super::training::{check_obs, Loop, Observer, Resumable};
use super::AgentError;
use famjoco_sim::rng::SeededRng;
use famjoco_sim::tasks::Env;
use rand::Rng;
use tch::{Device, Tensor};

pub struct Replay {
    cap: usize,
    len: usize,
    pos: usize,
    od: usize,
    ad: usize,
    obs: Vec<f32>,
    next: Vec<f32>,
    act: Vec<f32>,
    rew: Vec<f32>,
    term: Vec<f32>,
}

/// What an off-policy method (SAC, TD3, DQN) carries from one env-step to the next:
/// its agent (networks, targets, optimizers), its replay buffer and its loop. A
/// checkpoint saves all three.
pub struct OffPolicy<A> {
    pub agent: A,
    pub replay: Replay,
    pub lp: Loop,
}

impl<A: Resumable> Resumable for OffPolicy<A> {
    fn save(&self, ck: &mut Checkpoint) {
        self.agent.save(ck);
        self.replay.save(ck, "replay");
        self.lp.save(ck);
    }
    fn load(&mut self, ck: &Checkpoint) -> Result<(), CheckpointError> {
        self.agent.load(ck)?;
        self.replay.load_from(ck, "replay")?;
        self.lp.load(ck)
    }
}

/// A sampled minibatch: `obs [B, od]`, `act [B, ad]`, `rew [B, 1]`, `next [B, od]`,
/// `term [B, 1]` (1.0 where the episode terminated).
pub struct Batch {
    pub obs: Tensor,
    pub act: Tensor,
    pub rew: Tensor,
    pub next: Tensor,
    pub term: Tensor,
}

impl Replay {
    /// Storage grows as transitions arrive, up to `cap` (no 1e6-row allocation for a
    /// short run).
    pub fn new(cap: usize, od: usize, ad: usize) -> Replay {
        Replay { cap, len: 0, pos: 0, od, ad, obs: Vec::new(), next: Vec::new(), act: Vec::new(), rew: Vec::new(), term: Vec::new() }
    }

    pub fn len(&self) -> usize {
        self.len
    }
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    pub fn push(&mut self, obs: &[f32], act: &[f32], rew: f32, next: &[f32], terminated: bool) {
        let t = if terminated { 1.0 } else { 0.0 };
        if self.len < self.cap {
            self.obs.extend_from_slice(obs);
            self.next.extend_from_slice(next);
            self.act.extend_from_slice(act);
            self.rew.push(rew);
            self.term.push(t);
            self.len += 1;
        } else {
            let (o, a) = (self.pos * self.od, self.pos * self.ad);
            self.obs[o..o + self.od].copy_from_slice(obs);
            self.next[o..o + self.od].copy_from_slice(next);
            self.act[a..a + self.ad].copy_from_slice(act);
            self.rew[self.pos] = rew;
            self.term[self.pos] = t;
        }
        self.pos = (self.pos + 1) % self.cap;
    }

    /// One env-step of an off-policy method (SAC, TD3, DQN): `action` to the
    /// environment, the transition (with `stored`, the action as the agent keeps it)
    /// into the buffer, a finished episode reported and the environment reset, and the
    /// loop's observation moved on. `next` is scratch space of the observation's size.
    pub fn collect(
        &mut self,
        env: &mut Env,
        lp: &mut Loop,
        next: &mut Vec<f32>,
        (action, stored): (&[f32], &[f32]),
        step: u64,
        observer: &mut dyn Observer,
    ) -> Result<(), AgentError> {
        let s = env.step(action, next);
        check_obs(next, step + 1)?;
        self.push(&lp.obs, stored, s.reward as f32, next, s.terminated);
        if s.terminated || s.truncated {
            let ep = env.episode();
            observer.episode(step + 1, ep.ret, ep.steps);
            lp.episodes += 1;
            env.reset(&mut lp.obs);
        } else {
            std::mem::swap(&mut lp.obs, next);
        }
        Ok(())
    }

    /// `n` transitions drawn uniformly with replacement.
    pub fn sample(&self, n: usize, rng: &mut SeededRng, device: Device) -> Batch {
        let (od, ad) = (self.od, self.ad);
        let mut obs = Vec::with_capacity(n * od);
        let mut next = Vec::with_capacity(n * od);
        let mut act = Vec::with_capacity(n * ad);
        let mut rew = Vec::with_capacity(n);
        let mut term = Vec::with_capacity(n);
        for _ in 0..n {
            let i = rng.gen_range(0..self.len);
            obs.extend_from_slice(&self.obs[i * od..(i + 1) * od]);
            next.extend_from_slice(&self.next[i * od..(i + 1) * od]);
            act.extend_from_slice(&self.act[i * ad..(i + 1) * ad]);
            rew.push(self.rew[i]);
            term.push(self.term[i]);
        }
        Batch {
            obs: rows(&obs, od, device),
            act: rows(&act, ad, device),
            rew: rows(&rew, 1, device),
            next: rows(&next, od, device),
            term: rows(&term, 1, device),
        }
    }
}

// ---------------------------------------------------------------- checkpoints

impl Replay {
    /// Save the filled rows compactly: a row's next observation is the following row's
    /// observation except where an episode ended (and for the newest row), so only those
    /// next observations are stored, with their row numbers; terminations are one byte.
    /// For SAC on half_cheetah that is 24.25 instead of 41 floats per transition.
    pub fn save(&self, ck: &mut Checkpoint, name: &str) {
        let od = self.od;
        let mut rows = Vec::new();
        let mut next = Vec::new();
        for i in 0..self.len {
            let j = (i + 1) % self.cap;
            let newest = (i + 1) % self.cap == self.pos;
            let follows = j < self.len && !newest && bits_eq(&self.next[i * od..(i + 1) * od], &self.obs[j * od..(j + 1) * od]);
            if !follows {
                rows.push(i as u64);
                next.extend_from_slice(&self.next[i * od..(i + 1) * od]);
            }
        }
        ck.put(&format!("{name}/shape"), &(self.cap, self.len, self.pos, self.od, self.ad));
        ck.put(&format!("{name}/next_rows"), &rows);
        ck.put_f32s(&format!("{name}/next"), &next);
        ck.put_f32s(&format!("{name}/obs"), &self.obs);
        ck.put_f32s(&format!("{name}/act"), &self.act);
        ck.put_f32s(&format!("{name}/rew"), &self.rew);
        ck.put_blob(&format!("{name}/term"), Blob::U8(self.term.iter().map(|&t| t as u8).collect()));
    }

    /// A buffer saved by [`Replay::save`], which must have this capacity and row sizes.
    pub fn load(ck: &Checkpoint, name: &str, cap: usize, od: usize, ad: usize) -> Result<Replay, CheckpointError> {
        let (scap, len, pos, sod, sad): (usize, usize, usize, usize, usize) = ck.get(&format!("{name}/shape"))?;
        if (scap, sod, sad) != (cap, od, ad) || len > cap || pos >= cap.max(1) {
            return Err(CheckpointError::Mismatch {
                name: name.into(),
                msg: format!("saved capacity {scap} × ({sod} obs, {sad} act), expected {cap} × ({od}, {ad})"),
            });
        }
        let obs = ck.f32s(&format!("{name}/obs"))?.to_vec();
        let act = ck.f32s(&format!("{name}/act"))?.to_vec();
        let rew = ck.f32s(&format!("{name}/rew"))?.to_vec();
        let term: Vec<f32> = ck.bytes(&format!("{name}/term"))?.iter().map(|&t| t as f32).collect();
        let rows: Vec<u64> = ck.get(&format!("{name}/next_rows"))?;
        let stored = ck.f32s(&format!("{name}/next"))?;
        if obs.len() != len * od || act.len() != len * ad || rew.len() != len || term.len() != len || stored.len() != rows.len() * od {
            return Err(CheckpointError::Mismatch { name: name.into(), msg: "array lengths do not match the saved shape".into() });
        }
        let mut next = vec![0f32; len * od];
        let mut explicit = rows.iter().zip(stored.chunks(od.max(1))).peekable();
        for i in 0..len {
            let dst = &mut next[i * od..(i + 1) * od];
            match explicit.peek() {
                Some((&r, src)) if r as usize == i => {
                    dst.copy_from_slice(src);
                    explicit.next();
                }
                _ => {
                    let j = (i + 1) % cap;
                    dst.copy_from_slice(&obs[j * od..(j + 1) * od]);
                }
            }
        }
        Ok(Replay { cap, len, pos, od, ad, obs, next, act, rew, term })
    }
}

impl Replay {
    /// Replace this buffer's contents with those saved by [`Replay::save`] (same
    /// capacity and row sizes).
    pub fn load_from(&mut self, ck: &Checkpoint, name: &str) -> Result<(), CheckpointError> {
        *self = Replay::load(ck, name, self.cap, self.od, self.ad)?;
        Ok(())
    }
}

fn bits_eq(a: &[f32], b: &[f32]) -> bool {
    a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn truncation_is_stored_as_not_terminated_and_old_rows_are_overwritten() {
        let mut r = Replay::new(2, 1, 1);
        r.push(&[1.0], &[0.1], 1.0, &[2.0], false); // truncated: bootstrap
        r.push(&[2.0], &[0.2], 2.0, &[3.0], true); // terminated
        r.push(&[3.0], &[0.3], 3.0, &[4.0], false); // overwrites the first row
        assert_eq!(r.len(), 2);
        let b = r.sample(64, &mut SeededRng::seed_from_u64(0), Device::Cpu);
        let obs = crate::nets::to_vec(&b.obs);
        let term = crate::nets::to_vec(&b.term);
        let next = crate::nets::to_vec(&b.next);
        assert!(obs.iter().all(|&o| o == 2.0 || o == 3.0));
        for k in 0..64 {
            assert_eq!(term[k] == 1.0, obs[k] == 2.0);
            assert_eq!(next[k], obs[k] + 1.0);
        }
    }

    fn same(a: &Replay, b: &Replay) {
        assert_eq!((a.cap, a.len, a.pos), (b.cap, b.len, b.pos));
        for (x, y) in [(&a.obs, &b.obs), (&a.next, &b.next), (&a.act, &b.act), (&a.rew, &b.rew), (&a.term, &b.term)] {
            assert!(bits_eq(x, y));
        }
    }

    #[test]
    fn a_saved_buffer_loads_back_exactly_and_stores_next_observations_only_at_episode_ends() {
        // Episodes of 5 steps (obs = a counter), one terminated, in a ring of 13 rows
        // that wraps: filled, half-filled, and exactly full.
        for pushes in [4usize, 13, 31] {
            let mut r = Replay::new(13, 2, 1);
            let mut x = 0.0f32;
            for k in 0..pushes {
                let end = k % 5 == 4;
                let next = if end { [100.0 + k as f32, -1.0] } else { [x + 1.0, x] };
                r.push(&[x, x - 1.0], &[k as f32], k as f32, &next, end && k % 10 == 4);
                x = if end { 1000.0 + k as f32 } else { x + 1.0 };
            }
            let mut ck = Checkpoint::new("sac", 0);
            r.save(&mut ck, "replay");
            let rows: Vec<u64> = ck.get("replay/next_rows").unwrap();
            // Episode ends among the rows, plus the newest row.
            let ends = (0..r.len).filter(|&i| r.rew[i] as usize % 5 == 4).count();
            let newest_is_end = r.rew[(r.pos + 13 - 1) % 13] as usize % 5 == 4;
            assert_eq!(rows.len(), ends + !newest_is_end as usize, "{pushes} pushes");
            same(&Replay::load(&ck, "replay", 13, 2, 1).unwrap(), &r);
            let e = Replay::load(&ck, "replay", 12, 2, 1).err().unwrap().to_string();
            assert_eq!(e, "replay: saved capacity 13 × (2 obs, 1 act), expected 12 × (2, 1)");
        }
    }
}
