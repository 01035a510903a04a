//! The trained, deterministic policy: an MLP evaluated with nalgebra on the host (no
//! torch in the inner loop of rollouts and evaluation), optional frozen observation
//! normalization, and the map from network output to the environment's action units.
//! It lives here, beside the evaluation, and not with the agents, so that whatever
//! evaluates without libtorch (the Python package, `famjoco replay`) reads the policy a
//! job saved with the same code that wrote it.
//!
//! Saved per job as safetensors (`policy.safetensors`): `l{i}.weight` `[out, in]`,
//! `l{i}.bias`, `action.low`, `action.high`, optional `obs.mean`/`obs.var`, and `meta`
//! = [hidden activation code, output code, observation clip], all `F32`. Written with
//! the `safetensors` crate, the one tch writes with, so the bytes (and the digests in
//! job records) are those of the files earlier famjoco versions wrote through tch.

use nalgebra::{DMatrix, DVector};
use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use std::collections::HashMap;
use std::path::Path;

use crate::tasks::ActionSpace;

/// A saved policy that cannot be written or read, naming the file.
#[derive(Debug, thiserror::Error)]
#[error("saved policy {file}: {msg}")]
pub struct PolicyError {
    pub file: String,
    pub msg: String,
}

/// The hidden layers' activation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Act {
    Relu,
    Tanh,
}

impl Act {
    /// The number the policy file stores for it.
    pub fn code(self) -> i64 {
        match self {
            Act::Relu => 0,
            Act::Tanh => 1,
        }
    }
    pub fn from_code(c: i64) -> Option<Act> {
        match c {
            0 => Some(Act::Relu),
            1 => Some(Act::Tanh),
            _ => None,
        }
    }
}

/// How the last layer's output becomes an action.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Output {
    /// tanh into [−1, 1], then affinely onto [low, high] (SAC, TD3).
    TanhScaled,
    /// The Gaussian mean in action units, clipped to [low, high] (PPO, TRPO).
    Clipped,
    /// Logits of a discrete action: the action is the index of the largest (PPO, TRPO
    /// on a discrete task; the environment takes the index as its one action number).
    Argmax,
}

#[derive(Debug, Clone)]
pub struct Layer {
    pub w: DMatrix<f32>,
    pub b: DVector<f32>,
}

#[derive(Debug, Clone)]
pub struct Policy {
    pub layers: Vec<Layer>,
    pub hidden: Act,
    pub output: Output,
    pub low: Vec<f32>,
    pub high: Vec<f32>,
    /// Frozen (mean, var) and clip of the observation normalization.
    pub obs_norm: Option<(Vec<f32>, Vec<f32>, f32)>,
}

impl Policy {
    /// From an MLP's exported layers, each (row-major weights, biases, outputs, inputs).
    pub fn from_export(ex: Vec<(Vec<f32>, Vec<f32>, usize, usize)>, hidden: Act, output: Output, low: &[f64], high: &[f64]) -> Policy {
        let layers =
            ex.into_iter().map(|(w, b, out, inp)| Layer { w: DMatrix::from_row_slice(out, inp, &w), b: DVector::from_vec(b) }).collect();
        Policy {
            layers,
            hidden,
            output,
            low: low.iter().map(|&v| v as f32).collect(),
            high: high.iter().map(|&v| v as f32).collect(),
            obs_norm: None,
        }
    }

    pub fn obs_dim(&self) -> usize {
        self.layers[0].w.ncols()
    }
    /// The network's outputs: the action's numbers, or a discrete policy's logits (one
    /// per choice).
    pub fn out_dim(&self) -> usize {
        self.layers.last().unwrap().w.nrows()
    }

    /// Whether this policy acts in a task of `obs_dim` observations and `space`
    /// actions; else what differs, in words.
    pub fn fits(&self, obs_dim: usize, space: ActionSpace) -> Result<(), String> {
        let (got, want) = match (self.output, space) {
            (Output::Argmax, ActionSpace::Discrete { n }) => ((self.obs_dim(), self.out_dim()), (obs_dim, n)),
            (Output::Argmax, ActionSpace::Continuous { .. }) => {
                return Err("the policy chooses among discrete actions, the task's actions are continuous".into())
            }
            (_, ActionSpace::Discrete { .. }) => return Err("the policy's actions are continuous, the task's are discrete".into()),
            (_, ActionSpace::Continuous { dim }) => ((self.obs_dim(), self.out_dim()), (obs_dim, dim)),
        };
        let what = if self.output == Output::Argmax { "choices" } else { "action numbers" };
        match got == want {
            true => Ok(()),
            false => {
                Err(format!("the policy takes {} observations and gives {} {what}, the task has {} and {}", got.0, got.1, want.0, want.1))
            }
        }
    }

    /// The raw network output for an (already normalized) input.
    pub fn forward(&self, x: &[f32]) -> DVector<f32> {
        let mut h = DVector::from_column_slice(x);
        let n = self.layers.len();
        for (i, l) in self.layers.iter().enumerate() {
            let mut y = l.b.clone();
            y.gemv(1.0, &l.w, &h, 1.0);
            if i + 1 < n {
                match self.hidden {
                    Act::Relu => y.apply(|v| *v = v.max(0.0)),
                    Act::Tanh => y.apply(|v| *v = v.tanh()),
                }
            }
            h = y;
        }
        h
    }

    /// Normalize a raw observation with the frozen statistics.
    pub fn normalize(&self, obs: &[f32], out: &mut [f32]) {
        match &self.obs_norm {
            None => out.copy_from_slice(obs),
            Some((mean, var, clip)) => {
                for k in 0..obs.len() {
                    out[k] = ((obs[k] - mean[k]) / (var[k] + 1e-8).sqrt()).clamp(-clip, *clip);
                }
            }
        }
    }

    /// The deterministic action for a raw observation, in the environment's units.
    pub fn act(&self, obs: &[f32], action: &mut [f32]) {
        let mut x = vec![0f32; obs.len()];
        self.normalize(obs, &mut x);
        let y = self.forward(&x);
        if self.output == Output::Argmax {
            action[0] = argmax(y.as_slice()) as f32;
            return;
        }
        for k in 0..action.len() {
            action[k] = match self.output {
                Output::TanhScaled => scale_unit(y[k].tanh(), self.low[k], self.high[k]),
                Output::Clipped => y[k].clamp(self.low[k], self.high[k]),
                Output::Argmax => unreachable!("handled above"),
            };
        }
    }

    pub fn save(&self, path: &Path) -> Result<(), PolicyError> {
        let mut named: Vec<(String, Vec<usize>, Vec<f32>)> = Vec::new();
        for (i, l) in self.layers.iter().enumerate() {
            // nalgebra is column-major: transpose to write `[out, in]` row-major.
            named.push((format!("l{i}.weight"), vec![l.w.nrows(), l.w.ncols()], l.w.transpose().as_slice().to_vec()));
            named.push((format!("l{i}.bias"), vec![l.b.len()], l.b.as_slice().to_vec()));
        }
        named.push(("action.low".into(), vec![self.low.len()], self.low.clone()));
        named.push(("action.high".into(), vec![self.high.len()], self.high.clone()));
        let mut clip = 0.0;
        if let Some((m, v, c)) = &self.obs_norm {
            named.push(("obs.mean".into(), vec![m.len()], m.clone()));
            named.push(("obs.var".into(), vec![v.len()], v.clone()));
            clip = *c;
        }
        named.push(("meta".into(), vec![3], vec![self.hidden.code() as f32, self.output.code(), clip]));
        let bytes = encode(&named).map_err(|msg| PolicyError { file: path.display().to_string(), msg })?;
        famjoco_atomic::write_with(path, |tmp| std::fs::write(tmp, &bytes))
            .map_err(|e| PolicyError { file: path.display().to_string(), msg: e.to_string() })
    }

    pub fn load(path: &Path) -> Result<Policy, PolicyError> {
        let bad = |msg: String| PolicyError { file: path.display().to_string(), msg };
        if !path.exists() {
            return Err(bad("no such file (was the job trained with this famjoco, and did it finish?)".into()));
        }
        let bytes = std::fs::read(path).map_err(|e| bad(e.to_string()))?;
        let tensors = decode(&bytes).map_err(bad)?;
        Policy::from_tensors(&tensors).map_err(bad)
    }

    /// The policy from a file's named tensors, every shape checked.
    fn from_tensors(tensors: &Tensors) -> Result<Policy, String> {
        let get = |name: &str| tensors.get(name).map(|(_, v)| v.clone());
        let meta = get("meta").ok_or("missing `meta`")?;
        if meta.len() != 3 {
            return Err("`meta` must hold 3 values".into());
        }
        let hidden = Act::from_code(meta[0] as i64).ok_or_else(|| format!("unknown activation code {}", meta[0]))?;
        let output = Output::from_code(meta[1] as i64).ok_or_else(|| format!("unknown output code {}", meta[1] as i64))?;
        let mut layers = Vec::new();
        while let Some((shape, wv)) = tensors.get(&format!("l{}.weight", layers.len())) {
            let i = layers.len();
            let &[out, inp] = shape.as_slice() else { return Err(format!("l{i}.weight has shape {shape:?}, not [out, in]")) };
            let b = get(&format!("l{i}.bias")).ok_or_else(|| format!("missing l{i}.bias"))?;
            if b.len() != out {
                return Err(format!("l{i}.bias has {} values for {out} outputs", b.len()));
            }
            layers.push(Layer { w: DMatrix::from_row_slice(out, inp, wv), b: DVector::from_vec(b) });
        }
        if layers.is_empty() {
            return Err("no layers".into());
        }
        for k in 1..layers.len() {
            if layers[k].w.ncols() != layers[k - 1].w.nrows() {
                let (takes, gives) = (layers[k].w.ncols(), layers[k - 1].w.nrows());
                return Err(format!("layer {k} takes {takes} inputs but layer {} gives {gives}", k - 1));
            }
        }
        let low = get("action.low").ok_or("missing action.low")?;
        let high = get("action.high").ok_or("missing action.high")?;
        let obs_norm = match (get("obs.mean"), get("obs.var")) {
            (Some(m), Some(v)) if m.len() == layers[0].w.ncols() && v.len() == m.len() => Some((m, v, meta[2])),
            (Some(_), Some(_)) => return Err("obs.mean and obs.var must have one value per observation".into()),
            (None, None) => None,
            _ => return Err("obs.mean and obs.var come together".into()),
        };
        let p = Policy { layers, hidden, output, low, high, obs_norm };
        if p.low.len() != p.out_dim() || p.high.len() != p.out_dim() {
            return Err("action bounds do not match the output size".into());
        }
        Ok(p)
    }
}

impl Output {
    /// The number the policy file stores for it.
    fn code(self) -> f32 {
        match self {
            Output::TanhScaled => 0.0,
            Output::Clipped => 1.0,
            Output::Argmax => 2.0,
        }
    }
    fn from_code(c: i64) -> Option<Output> {
        match c {
            0 => Some(Output::TanhScaled),
            1 => Some(Output::Clipped),
            2 => Some(Output::Argmax),
            _ => None,
        }
    }
}

/// A file's `F32` tensors by name: (shape, row-major values).
type Tensors = HashMap<String, (Vec<usize>, Vec<f32>)>;

/// safetensors bytes of `F32` tensors (name, shape, row-major values).
fn encode(named: &[(String, Vec<usize>, Vec<f32>)]) -> Result<Vec<u8>, String> {
    let raw: Vec<Vec<u8>> = named.iter().map(|(_, _, v)| v.iter().flat_map(|x| x.to_le_bytes()).collect()).collect();
    let mut views = Vec::with_capacity(named.len());
    for ((name, shape, _), data) in named.iter().zip(&raw) {
        views.push((name.clone(), TensorView::new(Dtype::F32, shape.clone(), data).map_err(|e| format!("{e:?}"))?));
    }
    safetensors::serialize(views, &None).map_err(|e| format!("{e:?}"))
}

/// A safetensors file's tensors by name; every one must be `F32`.
fn decode(bytes: &[u8]) -> Result<Tensors, String> {
    let st = SafeTensors::deserialize(bytes).map_err(|e| format!("not a safetensors file ({e:?})"))?;
    let mut out = HashMap::new();
    for (name, view) in st.tensors() {
        if view.dtype() != Dtype::F32 {
            return Err(format!("tensor `{name}` is {:?}, not F32", view.dtype()));
        }
        let values = view.data().chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
        out.insert(name, (view.shape().to_vec(), values));
    }
    Ok(out)
}

/// The bounds an [`Output::Argmax`] policy carries: one pair per logit, the index
/// range 0 … n−1 (the saved file's shape check wants as many bounds as outputs).
pub fn index_bounds(n: usize) -> (Vec<f64>, Vec<f64>) {
    (vec![0.0; n], vec![(n - 1) as f64; n])
}

/// Index of the largest value (the first of ties).
pub fn argmax(v: &[f32]) -> usize {
    let mut best = 0;
    for (i, x) in v.iter().enumerate() {
        if *x > v[best] {
            best = i;
        }
    }
    best
}

/// Map u ∈ [−1, 1] onto [low, high].
pub fn scale_unit(u: f32, low: f32, high: f32) -> f32 {
    low + (u + 1.0) * 0.5 * (high - low)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small() -> Policy {
        let ex = vec![(vec![0.5, -1.0, 0.25, 2.0, 0.0, -0.5], vec![0.1, -0.2], 2, 3), (vec![1.0, -1.0, 0.5, 0.5], vec![0.0, 0.3], 2, 2)];
        let mut p = Policy::from_export(ex, Act::Tanh, Output::Clipped, &[-1.0, -2.0], &[1.0, 2.0]);
        p.obs_norm = Some((vec![0.1, 0.2, 0.3], vec![4.0, 1.0, 0.25], 5.0));
        p
    }

    #[test]
    fn the_forward_pass_is_the_mlp_written_out_and_survives_a_save() {
        let p = small();
        let x = [0.3f32, -0.7, 1.1];
        let h: Vec<f32> = (0..2).map(|o| (p.layers[0].b[o] + (0..3).map(|i| p.layers[0].w[(o, i)] * x[i]).sum::<f32>()).tanh()).collect();
        let want: Vec<f32> = (0..2).map(|o| p.layers[1].b[o] + (0..2).map(|i| p.layers[1].w[(o, i)] * h[i]).sum::<f32>()).collect();
        let got = p.forward(&x);
        assert!((0..2).all(|k| (got[k] - want[k]).abs() < 1e-6), "{got:?} vs {want:?}");
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("policy.safetensors");
        p.save(&path).unwrap();
        let q = Policy::load(&path).unwrap();
        let (mut a, mut b) = ([0f32; 2], [0f32; 2]);
        p.act(&x, &mut a);
        q.act(&x, &mut b);
        assert_eq!(a, b);
        assert_eq!(q.obs_norm, p.obs_norm);
        assert_eq!((q.hidden, q.output, q.low.clone(), q.high.clone()), (p.hidden, p.output, p.low.clone(), p.high.clone()));
        assert!(Policy::load(&dir.path().join("none")).unwrap_err().to_string().contains("no such file"));
    }

    #[test]
    fn damaged_or_foreign_files_are_refused_with_the_reason() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.safetensors");
        std::fs::write(&path, b"not a file of tensors").unwrap();
        let e = Policy::load(&path).unwrap_err().to_string();
        assert!(e.starts_with(&format!("saved policy {}: not a safetensors file", path.display())), "{e}");
        let mut named: Vec<(String, Vec<usize>, Vec<f32>)> = vec![("meta".into(), vec![3], vec![1.0, 1.0, 0.0])];
        std::fs::write(&path, encode(&named).unwrap()).unwrap();
        assert!(Policy::load(&path).unwrap_err().to_string().ends_with(": no layers"));
        named.push(("l0.weight".into(), vec![2, 3], vec![0.0; 6]));
        named.push(("l0.bias".into(), vec![3], vec![0.0; 3]));
        std::fs::write(&path, encode(&named).unwrap()).unwrap();
        assert!(Policy::load(&path).unwrap_err().to_string().ends_with(": l0.bias has 3 values for 2 outputs"));
        named[0].2[1] = 7.0;
        std::fs::write(&path, encode(&named).unwrap()).unwrap();
        assert!(Policy::load(&path).unwrap_err().to_string().ends_with(": unknown output code 7"));
    }

    #[test]
    fn a_discrete_policy_fits_its_task_by_its_choices_not_its_logits() {
        // replay compared a cart-pole policy's 2 logits with the task's 1 action number.
        let ex = vec![(vec![0.0; 32], vec![0.0; 8], 8, 4), (vec![0.0; 16], vec![0.0; 2], 2, 8)];
        let (low, high) = index_bounds(2);
        let d = Policy::from_export(ex.clone(), Act::Tanh, Output::Argmax, &low, &high);
        assert_eq!(d.fits(4, ActionSpace::Discrete { n: 2 }), Ok(()));
        assert_eq!(
            d.fits(4, ActionSpace::Discrete { n: 3 }),
            Err("the policy takes 4 observations and gives 2 choices, the task has 4 and 3".into())
        );
        assert!(d.fits(4, ActionSpace::Continuous { dim: 2 }).is_err());
        let c = Policy::from_export(ex, Act::Tanh, Output::Clipped, &[-1.0, -1.0], &[1.0, 1.0]);
        assert_eq!(c.fits(4, ActionSpace::Continuous { dim: 2 }), Ok(()));
        assert_eq!(
            c.fits(5, ActionSpace::Continuous { dim: 2 }),
            Err("the policy takes 4 observations and gives 2 action numbers, the task has 5 and 2".into())
        );
        assert!(c.fits(4, ActionSpace::Discrete { n: 2 }).is_err());
    }

    #[test]
    fn tanh_output_is_scaled_onto_the_bounds() {
        assert_eq!(scale_unit(-1.0, -2.0, 2.0), -2.0);
        assert_eq!(scale_unit(1.0, -2.0, 2.0), 2.0);
        assert_eq!(scale_unit(0.0, 0.0, 1.0), 0.5);
    }
}
