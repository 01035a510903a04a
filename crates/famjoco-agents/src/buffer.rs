//! Replay buffer for the off-policy methods. Each transition keeps the true next
//! observation and whether the episode *terminated*; a time-limit truncation is stored
//! as not terminated, so the critic target bootstraps from the next state.

use super::nets::rows;
use rand::rngs::StdRng;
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

    /// `n` transitions drawn uniformly with replacement.
    pub fn sample(&self, n: usize, rng: &mut StdRng, device: Device) -> Batch {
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
        let b = r.sample(64, &mut StdRng::seed_from_u64(0), Device::Cpu);
        let obs = crate::nets::to_vec(&b.obs);
        let term = crate::nets::to_vec(&b.term);
        let next = crate::nets::to_vec(&b.next);
        assert!(obs.iter().all(|&o| o == 2.0 || o == 3.0));
        for k in 0..64 {
            assert_eq!(term[k] == 1.0, obs[k] == 2.0);
            assert_eq!(next[k], obs[k] + 1.0);
        }
    }
}
