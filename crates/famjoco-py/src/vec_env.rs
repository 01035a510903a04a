//! Several point MDPs (and several environments per point) stepped together in Rust:
//! the Python class `famjoco.FamjocoVecEnv` is its Gymnasium `VectorEnv` face. Members
//! may have different contexts; they share the task's observation and action shapes.
//! Steps run with the GIL released; the members are split into shares, one stepped by
//! the calling thread and the others by worker threads that own theirs for the
//! vector's life (a thread started per step would cost about as much as 2-3
//! half-cheetah steps on this machine: measured, 2 members ran at half speed).

use crate::env::check_action_of;
use crate::family::Family;
use crate::SimulationError;
use famjoco_sim::tasks::{ActionSpace, Env as TaskEnv};
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;
use std::sync::mpsc::{channel, Receiver, Sender};
use std::sync::Arc;

/// One member: its environment, its point, and whether its episode ended at the last
/// step (Gymnasium's next-step autoreset: the next step resets it instead).
struct Member {
    env: TaskEnv,
    point: usize,
    ended: bool,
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

/// The step outputs of consecutive members.
#[derive(Clone, Default)]
struct Outputs {
    obs: Vec<f32>,
    rew: Vec<f64>,
    term: Vec<bool>,
    trunc: Vec<bool>,
}

/// Consecutive members, `offset..offset + len` of the vector, and their outputs.
struct Share {
    members: Vec<Member>,
    offset: usize,
    out: Outputs,
}

impl Share {
    fn new(members: Vec<Member>, offset: usize, od: usize) -> Share {
        let n = members.len();
        let out = Outputs { obs: vec![0.0; n * od], rew: vec![0.0; n], term: vec![false; n], trunc: vec![false; n] };
        Share { members, offset, out }
    }

    fn od(&self) -> usize {
        self.out.obs.len() / self.members.len()
    }

    /// Step with the whole vector's `actions` (this share's rows of them).
    fn step(&mut self, actions: &[f32], ad: usize) -> Result<String, String> {
        let od = self.od();
        let o = &mut self.out;
        for (k, m) in self.members.iter_mut().enumerate() {
            let row = &actions[(self.offset + k) * ad..(self.offset + k + 1) * ad];
            step_member(m, row, &mut o.obs[k * od..(k + 1) * od], (&mut o.rew[k], &mut o.term[k], &mut o.trunc[k]))
                .map_err(|e| format!("point {}: {e}", m.point))?;
        }
        Ok(String::new())
    }

    /// Reset every member, re-seeding member k with `member_seed(seed, k)` when given.
    fn reset(&mut self, seed: Option<u64>) -> Result<String, String> {
        let od = self.od();
        for (k, m) in self.members.iter_mut().enumerate() {
            if let Some(s) = seed {
                m.env = m.env.fork(member_seed(s, self.offset + k)).map_err(|e| e.to_string())?;
            }
            m.env.try_reset(&mut self.out.obs[k * od..(k + 1) * od]).map_err(|e| e.to_string())?;
            m.ended = false;
        }
        Ok(String::new())
    }

    fn episode(&self, k: usize) -> Result<String, String> {
        Ok(serde_json::json!({ "episode": self.members[k].env.episode() }).to_string())
    }

    /// The commands that read a member and change nothing.
    fn run_ref(&self, cmd: Cmd) -> Result<String, String> {
        match cmd {
            Cmd::Episode(k) => self.episode(k),
            Cmd::Physics(k) => Ok(crate::env::physics_json(self.members[k].env.data().model())),
            Cmd::Step(..) | Cmd::Reset(_) => unreachable!("a step or reset goes to every share"),
        }
    }

    fn run(&mut self, cmd: Cmd) -> Result<String, String> {
        match cmd {
            Cmd::Step(a, ad) => self.step(&a, ad),
            Cmd::Reset(seed) => self.reset(seed),
            Cmd::Episode(_) | Cmd::Physics(_) => self.run_ref(cmd),
        }
    }
}

/// What the vector asks of a share.
enum Cmd {
    Step(Arc<Vec<f32>>, usize),
    Reset(Option<u64>),
    Episode(usize),
    Physics(usize),
}

/// A thread owning one share for the vector's life; it ends when the vector is dropped
/// (its command channel closes).
struct Worker {
    tx: Sender<Cmd>,
    rx: Receiver<(Result<String, String>, Outputs)>,
    offset: usize,
    len: usize,
}

impl Worker {
    fn start(mut share: Share) -> Worker {
        let (tx, cmds) = channel::<Cmd>();
        let (done, rx) = channel();
        let (offset, len) = (share.offset, share.members.len());
        std::thread::spawn(move || {
            while let Ok(cmd) = cmds.recv() {
                let r = share.run(cmd);
                if done.send((r, share.out.clone())).is_err() {
                    break;
                }
            }
        });
        Worker { tx, rx, offset, len }
    }
}

#[pyclass(module = "famjoco._famjoco", unsendable)]
pub struct VecEnv {
    local: Share,
    workers: Vec<Worker>,
    points: Vec<usize>,
    seeds: Vec<u64>,
    bounds: (Vec<Vec<f64>>, Vec<Vec<f64>>),
    task: (famjoco_family::TaskKind, ActionSpace),
    dims: (usize, usize),
    all: Outputs,
}

impl VecEnv {
    /// Ask member `k`'s share (this thread's, or its worker's) for `cmd` of it.
    fn ask(&self, k: usize, cmd: impl Fn(usize) -> Cmd) -> PyResult<String> {
        if k >= self.points.len() {
            return Err(pyo3::exceptions::PyIndexError::new_err(format!("no member {k}")));
        }
        let r = match self.workers.iter().find(|w| (w.offset..w.offset + w.len).contains(&k)) {
            None => self.local.run_ref(cmd(k)),
            Some(w) => {
                let stopped = || SimulationError::new_err("a worker thread of this vector environment has stopped");
                w.tx.send(cmd(k - w.offset)).map_err(|_| stopped())?;
                w.rx.recv().map_err(|_| stopped())?.0
            }
        };
        r.map_err(SimulationError::new_err)
    }

    /// `cmd` on every share (the calling thread runs its own while the workers run
    /// theirs), the outputs gathered; the first error, if any.
    fn on_all(&mut self, cmd: impl Fn() -> Cmd) -> Result<(), String> {
        for w in &self.workers {
            w.tx.send(cmd()).map_err(|_| "a worker thread of this vector environment has stopped".to_string())?;
        }
        let mut first = self.local.run(cmd()).map(|_| ());
        let od = self.dims.0;
        let mut place = |offset: usize, o: &Outputs| {
            let n = o.rew.len();
            self.all.obs[offset * od..(offset + n) * od].copy_from_slice(&o.obs);
            self.all.rew[offset..offset + n].copy_from_slice(&o.rew);
            self.all.term[offset..offset + n].copy_from_slice(&o.term);
            self.all.trunc[offset..offset + n].copy_from_slice(&o.trunc);
        };
        place(0, &self.local.out);
        for w in &self.workers {
            let (r, o) = w.rx.recv().map_err(|_| "a worker thread of this vector environment has stopped".to_string())?;
            place(w.offset, &o);
            first = first.and(r.map(|_| ()));
        }
        first
    }
}

/// The members of `points` × `per_point`, member k seeded with `member_seed(seed, k)`.
fn make_members(family: &Family, points: &[String], per_point: usize, seed: u64) -> PyResult<Vec<Member>> {
    let mut members = Vec::with_capacity(points.len() * per_point);
    for p in points {
        let (id, pm) = family.compile(p)?;
        for _ in 0..per_point {
            let env = pm.env(&family.f, member_seed(seed, members.len())).map_err(|e| SimulationError::new_err(e.to_string()))?;
            members.push(Member { env, point: id, ended: false });
        }
    }
    Ok(members)
}

#[pymethods]
impl VecEnv {
    /// `points` (ids or special names) of `family`, `per_point` environments each, in
    /// that order; member k is seeded from `seed` and k. `threads`: 0 is one per core
    /// for the MuJoCo-heavy tasks (half_cheetah, swimmer) and one for the light ones,
    /// whose steps (1-2 µs) are shorter than handing work to a thread (measured on 2
    /// cores: 4 half-cheetahs 1.61× faster on 2 threads, 16: 1.86×; 8 pendulums 0.43×,
    /// 32: 0.98×); at most one per member.
    #[new]
    #[pyo3(signature = (family, points, per_point=1, seed=0, threads=0))]
    fn new(family: &Family, points: Vec<String>, per_point: usize, seed: u64, threads: usize) -> PyResult<VecEnv> {
        if points.is_empty() || per_point == 0 {
            let msg = "a vector environment needs at least one point and one environment per point";
            return Err(pyo3::exceptions::PyValueError::new_err(msg));
        }
        let mut members = make_members(family, &points, per_point, seed)?;
        let n = members.len();
        let heavy = matches!(family.f.task, famjoco_family::TaskKind::HalfCheetah | famjoco_family::TaskKind::Swimmer);
        let cores = std::thread::available_parallelism().map_or(1, |c| c.get());
        let auto = if heavy { cores } else { 1 };
        let threads = if threads > 0 { threads } else { auto }.min(n);
        let first = &members[0].env;
        let (od, ad, task) = (first.obs_dim(), first.act_dim(), (first.kind(), first.action_space()));
        let points = members.iter().map(|m| m.point).collect();
        let seeds = (0..n).map(|k| member_seed(seed, k)).collect();
        let bounds = members.iter().map(|m| (m.env.action_bounds().0.to_vec(), m.env.action_bounds().1.to_vec())).unzip();
        // Shares of consecutive members, as even as they go; the first stays here.
        let size = n.div_ceil(threads);
        let mut shares = Vec::new();
        while !members.is_empty() {
            let rest = members.split_off(size.min(members.len()));
            shares.push(Share::new(std::mem::replace(&mut members, rest), shares.len() * size, od));
        }
        let local = shares.remove(0);
        let workers = shares.into_iter().map(Worker::start).collect();
        let all = Outputs { obs: vec![0.0; n * od], rew: vec![0.0; n], term: vec![false; n], trunc: vec![false; n] };
        Ok(VecEnv { local, workers, points, seeds, bounds, task, dims: (od, ad), all })
    }

    /// Reset every member (re-seeding them from `seed` when given); the observations.
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<u64>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        py.allow_threads(|| self.on_all(|| Cmd::Reset(seed))).map_err(SimulationError::new_err)?;
        if let Some(s) = seed {
            self.seeds = (0..self.points.len()).map(|k| member_seed(s, k)).collect();
        }
        PyArray1::from_slice(py, &self.all.obs).reshape([self.points.len(), self.dims.0])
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
        let (n, (od, ad)) = (self.points.len(), self.dims);
        if actions.shape() != [n, ad] {
            let msg = format!("actions of shape {:?}; this vector environment takes ({n}, {ad})", actions.shape());
            return Err(crate::PolicyError::new_err(msg));
        }
        let a = Arc::new(actions.as_slice()?.to_vec());
        for k in 0..n {
            check_action_of(self.task.0, self.task.1, &a[k * ad..(k + 1) * ad])
                .map_err(|e| crate::PolicyError::new_err(format!("member {k}: {}", e.value(py))))?;
        }
        py.allow_threads(|| self.on_all(|| Cmd::Step(a.clone(), ad))).map_err(SimulationError::new_err)?;
        Ok((
            PyArray1::from_slice(py, &self.all.obs).reshape([n, od])?,
            PyArray1::from_slice(py, &self.all.rew),
            PyArray1::from_slice(py, &self.all.term),
            PyArray1::from_slice(py, &self.all.trunc),
        ))
    }

    /// Member `k`'s episode so far (or just ended), as `Env.episode_json` gives it.
    fn episode_json(&self, k: usize) -> PyResult<String> {
        self.ask(k, Cmd::Episode)
    }

    /// Member `k`'s compiled model's physical parameters, as `Env.physics_json` gives
    /// them: read from the member's own MuJoCo model.
    fn physics_json(&self, k: usize) -> PyResult<String> {
        self.ask(k, Cmd::Physics)
    }

    /// Each member's point id.
    #[getter]
    fn points(&self) -> Vec<usize> {
        self.points.clone()
    }
    /// Each member's control range: (low rows, high rows).
    #[getter]
    fn action_bounds(&self) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
        self.bounds.clone()
    }
    /// Each member's seed: a single environment of its point reset with it
    /// (`FamjocoEnv.reset(seed=…)`) runs the member's episodes.
    #[getter]
    fn seeds(&self) -> Vec<u64> {
        self.seeds.clone()
    }
    /// The threads stepping the members (the calling one and the workers).
    #[getter]
    fn threads(&self) -> usize {
        1 + self.workers.len()
    }
    #[getter]
    fn obs_dim(&self) -> usize {
        self.dims.0
    }
    #[getter]
    fn discrete(&self) -> Option<usize> {
        match self.task.1 {
            ActionSpace::Discrete { n } => Some(n),
            ActionSpace::Continuous { .. } => None,
        }
    }
}
