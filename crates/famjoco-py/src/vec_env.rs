//! Several point MDPs (and several environments per point) stepped together in Rust:
//! the Python class `famjoco.FamjocoVecEnv` is its Gymnasium `VectorEnv` face. Members
//! may have different contexts; they share the task's observation and action shapes.
//! Steps run with the GIL released, the members spread over threads.

use crate::env::check_action;
use crate::family::Family;
use crate::SimulationError;
use famjoco_sim::tasks::Env as TaskEnv;
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;

/// One member: its environment, its point, and whether its episode ended at the last
/// step (Gymnasium's next-step autoreset: the next step resets it instead).
struct Member {
    env: TaskEnv,
    point: usize,
    ended: bool,
    /// The seed its generator was last seeded with.
    seed: u64,
}

#[pyclass(module = "famjoco._famjoco", unsendable)]
pub struct VecEnv {
    members: Vec<Member>,
    threads: usize,
    obs: Vec<f32>,
    rew: Vec<f64>,
    term: Vec<bool>,
    trunc: Vec<bool>,
}

/// Member `k`'s seed from the vector's seed (SplitMix64 of the seed and k).
fn member_seed(seed: u64, k: usize) -> u64 {
    let mut z = seed.wrapping_add((k as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// One member's step into its rows of the outputs (next-step autoreset), under the
/// engine-error guard.
fn step_member(m: &mut Member, action: &[f32], obs: &mut [f32], out: (&mut f64, &mut bool, &mut bool)) -> Result<(), String> {
    if m.ended {
        m.env.try_reset(obs).map_err(|e| e.to_string())?;
        m.ended = false;
        (*out.0, *out.1, *out.2) = (0.0, false, false);
        return Ok(());
    }
    let s = m.env.try_step(action, obs).map_err(|e| e.to_string())?;
    m.ended = s.terminated || s.truncated;
    (*out.0, *out.1, *out.2) = (s.reward, s.terminated, s.truncated);
    Ok(())
}

/// One thread's share of a step: consecutive members and their rows of the outputs.
struct Rows<'a> {
    members: &'a mut [Member],
    actions: &'a [f32],
    obs: &'a mut [f32],
    rew: &'a mut [f64],
    term: &'a mut [bool],
    trunc: &'a mut [bool],
}

impl Rows<'_> {
    fn step(self, ad: usize, od: usize) -> Result<(), String> {
        for (k, m) in self.members.iter_mut().enumerate() {
            let out = (&mut self.rew[k], &mut self.term[k], &mut self.trunc[k]);
            step_member(m, &self.actions[k * ad..(k + 1) * ad], &mut self.obs[k * od..(k + 1) * od], out)
                .map_err(|e| format!("point {}: {e}", m.point))?;
        }
        Ok(())
    }
}

impl VecEnv {
    /// Step every member with its row of `actions` (checked beforehand), on
    /// `self.threads` threads; the first member's engine error, if any.
    fn step_all(&mut self, actions: &[f32], ad: usize) -> Result<(), String> {
        let od = self.obs.len() / self.members.len();
        let chunk = self.members.len().div_ceil(self.threads.max(1));
        let mut rows = Vec::new();
        let mut outs = self.rew.chunks_mut(chunk).zip(self.term.chunks_mut(chunk)).zip(self.trunc.chunks_mut(chunk));
        for ((members, actions), obs) in self.members.chunks_mut(chunk).zip(actions.chunks(chunk * ad)).zip(self.obs.chunks_mut(chunk * od))
        {
            let ((rew, term), trunc) = outs.next().expect("as many output chunks as member chunks");
            rows.push(Rows { members, actions, obs, rew, term, trunc });
        }
        if self.threads <= 1 {
            return rows.into_iter().try_for_each(|r| r.step(ad, od));
        }
        // The calling thread steps the first share itself: one thread fewer to start.
        let mut rows = rows.into_iter();
        let first = rows.next().expect("at least one member");
        std::thread::scope(|s| {
            let handles: Vec<_> = rows.map(|r| s.spawn(move || r.step(ad, od))).collect();
            let mine = first.step(ad, od);
            handles.into_iter().map(|h| h.join().unwrap_or_else(|_| Err("a member's thread panicked".into()))).fold(mine, Result::and)
        })
    }
}

#[pymethods]
impl VecEnv {
    /// `points` (ids or special names) of `family`, `per_point` environments each, in
    /// that order; member k is seeded from `seed` and k. `threads`: 0 picks one per
    /// core for 16 or more members of a MuJoCo-heavy task (half_cheetah, swimmer), 1
    /// otherwise.
    #[new]
    #[pyo3(signature = (family, points, per_point=1, seed=0, threads=0))]
    fn new(family: &Family, points: Vec<String>, per_point: usize, seed: u64, threads: usize) -> PyResult<VecEnv> {
        if points.is_empty() || per_point == 0 {
            return Err(pyo3::exceptions::PyValueError::new_err(
                "a vector environment needs at least one point and one environment per point",
            ));
        }
        let mut members = Vec::with_capacity(points.len() * per_point);
        for p in &points {
            let (id, pm) = family.compile(p)?;
            for _ in 0..per_point {
                let s = member_seed(seed, members.len());
                let env = pm.env(&family.f, s).map_err(|e| SimulationError::new_err(e.to_string()))?;
                members.push(Member { env, point: id, ended: false, seed: s });
            }
        }
        // Threads start anew every step (scoped): measured here, a start costs about as
        // much as stepping 2-3 half-cheetahs, so they pay from about 16 members of a
        // MuJoCo-heavy task (32 half-cheetahs: 34 000 member-steps/s on 2 threads
        // against 22 500 on one; 8: 19 600 against 17 500; 2: 12 700 against 23 800).
        let heavy = matches!(family.f.task, famjoco_family::TaskKind::HalfCheetah | famjoco_family::TaskKind::Swimmer);
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let auto = if heavy && members.len() >= 16 { cores } else { 1 };
        let threads = if threads > 0 { threads } else { auto }.min(members.len());
        let (n, od) = (members.len(), members[0].env.obs_dim());
        Ok(VecEnv { members, threads, obs: vec![0.0; n * od], rew: vec![0.0; n], term: vec![false; n], trunc: vec![false; n] })
    }

    /// Reset every member (re-seeding them from `seed` when given); the observations.
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<u64>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let od = self.obs.len() / self.members.len();
        for (k, m) in self.members.iter_mut().enumerate() {
            if let Some(s) = seed {
                m.seed = member_seed(s, k);
                m.env = m.env.fork(m.seed).map_err(|e| SimulationError::new_err(e.to_string()))?;
            }
            m.env.try_reset(&mut self.obs[k * od..(k + 1) * od]).map_err(|e| SimulationError::new_err(e.to_string()))?;
            m.ended = false;
        }
        PyArray1::from_slice(py, &self.obs).reshape([self.members.len(), od])
    }

    /// One step of every member: (observations, rewards, terminated, truncated). A
    /// member whose episode ended at the previous step is reset instead (its action
    /// ignored, reward 0): Gymnasium's next-step autoreset.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<(Bound<'py, PyArray2<f32>>, Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<bool>>, Bound<'py, PyArray1<bool>>)> {
        let (n, ad) = (self.members.len(), self.members[0].env.act_dim());
        let a = actions.as_slice()?;
        if actions.shape() != [n, ad] {
            return Err(crate::PolicyError::new_err(format!(
                "actions of shape {:?}; this vector environment takes ({n}, {ad})",
                actions.shape()
            )));
        }
        for (k, m) in self.members.iter().enumerate() {
            check_action(&m.env, &a[k * ad..(k + 1) * ad])
                .map_err(|e| crate::PolicyError::new_err(format!("member {k}: {}", e.value(py))))?;
        }
        let a = a.to_vec();
        py.allow_threads(|| self.step_all(&a, ad)).map_err(SimulationError::new_err)?;
        let od = self.obs.len() / n;
        Ok((
            PyArray1::from_slice(py, &self.obs).reshape([n, od])?,
            PyArray1::from_slice(py, &self.rew),
            PyArray1::from_slice(py, &self.term),
            PyArray1::from_slice(py, &self.trunc),
        ))
    }

    /// Member `k`'s episode so far (or just ended), as `Env.episode_json` gives it.
    fn episode_json(&self, k: usize) -> PyResult<String> {
        let m = self.members.get(k).ok_or_else(|| pyo3::exceptions::PyIndexError::new_err(format!("no member {k}")))?;
        Ok(serde_json::json!({ "episode": m.env.episode() }).to_string())
    }

    /// Each member's point id.
    #[getter]
    fn points(&self) -> Vec<usize> {
        self.members.iter().map(|m| m.point).collect()
    }
    /// Each member's control range: (low rows, high rows).
    #[getter]
    fn action_bounds(&self) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
        self.members.iter().map(|m| (m.env.action_bounds().0.to_vec(), m.env.action_bounds().1.to_vec())).unzip()
    }
    /// Each member's seed: a single environment of its point reset with it
    /// (`FamjocoEnv.reset(seed=…)`) runs the member's episodes.
    #[getter]
    fn seeds(&self) -> Vec<u64> {
        self.members.iter().map(|m| m.seed).collect()
    }
    #[getter]
    fn threads(&self) -> usize {
        self.threads
    }
    #[getter]
    fn obs_dim(&self) -> usize {
        self.members[0].env.obs_dim()
    }
    #[getter]
    fn discrete(&self) -> Option<usize> {
        match self.members[0].env.action_space() {
            famjoco_sim::tasks::ActionSpace::Discrete { n } => Some(n),
            famjoco_sim::tasks::ActionSpace::Continuous { .. } => None,
        }
    }
}
