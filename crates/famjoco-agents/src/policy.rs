//! The trained, deterministic policy: an MLP evaluated with nalgebra on the host (no
//! torch in the inner loop of rollouts and evaluation), optional frozen observation
//! normalization, and the map from network output to the environment's action units.
//!
//! Saved per job as safetensors (`policy.safetensors`): `l{i}.weight` `[out, in]`,
//! `l{i}.bias`, `action.low`, `action.high`, optional `obs.mean`/`obs.var`, and `meta`
//! = [hidden activation code, output code, observation clip].

use super::nets::Act;
use super::AgentError;
use famjoco_sim::tasks::ActionSpace;
use nalgebra::{DMatrix, DVector};
use std::path::Path;
use tch::Tensor;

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
    /// From `Mlp::export` rows.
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

    pub fn save(&self, path: &Path) -> Result<(), AgentError> {
        let mut named: Vec<(String, Tensor)> = Vec::new();
        for (i, l) in self.layers.iter().enumerate() {
            // nalgebra is column-major: transpose to write `[out, in]` row-major.
            let w: Vec<f32> = l.w.transpose().as_slice().to_vec();
            named.push((format!("l{i}.weight"), Tensor::from_slice(&w).view([l.w.nrows() as i64, l.w.ncols() as i64])));
            named.push((format!("l{i}.bias"), Tensor::from_slice(l.b.as_slice())));
        }
        named.push(("action.low".into(), Tensor::from_slice(&self.low)));
        named.push(("action.high".into(), Tensor::from_slice(&self.high)));
        let out_code = match self.output {
            Output::TanhScaled => 0.0,
            Output::Clipped => 1.0,
            Output::Argmax => 2.0,
        };
        let mut clip = 0.0;
        if let Some((m, v, c)) = &self.obs_norm {
            named.push(("obs.mean".into(), Tensor::from_slice(m)));
            named.push(("obs.var".into(), Tensor::from_slice(v)));
            clip = *c;
        }
        named.push(("meta".into(), Tensor::from_slice(&[self.hidden.code() as f32, out_code, clip])));
        famjoco_atomic::write_with(path, |tmp| Tensor::write_safetensors(&named, tmp).map_err(|e| std::io::Error::other(e.to_string())))
            .map_err(|e| AgentError::Policy { file: path.display().to_string(), msg: e.to_string() })
    }

    pub fn load(path: &Path) -> Result<Policy, AgentError> {
        let file = path.display().to_string();
        let bad = |msg: String| AgentError::Policy { file: file.clone(), msg };
        if !path.exists() {
            return Err(bad("no such file (was the job trained with this famjoco, and did it finish?)".into()));
        }
        let tensors = Tensor::read_safetensors(path).map_err(|e| bad(e.to_string()))?;
        let get = |name: &str| -> Option<Vec<f32>> { tensors.iter().find(|(n, _)| n == name).map(|(_, t)| super::nets::to_vec(t)) };
        let meta = get("meta").ok_or_else(|| bad("missing `meta`".into()))?;
        if meta.len() != 3 {
            return Err(bad("`meta` must hold 3 values".into()));
        }
        let hidden = Act::from_code(meta[0] as i64).ok_or_else(|| bad(format!("unknown activation code {}", meta[0])))?;
        let output = match meta[1] as i64 {
            0 => Output::TanhScaled,
            1 => Output::Clipped,
            2 => Output::Argmax,
            c => return Err(bad(format!("unknown output code {c}"))),
        };
        let mut layers = Vec::new();
        while let Some((_, w)) = tensors.iter().find(|(n, _)| *n == format!("l{}.weight", layers.len())) {
            let (out, inp) = w.size2().map_err(|e| bad(e.to_string()))?;
            let b = get(&format!("l{}.bias", layers.len())).ok_or_else(|| bad(format!("missing l{}.bias", layers.len())))?;
            if b.len() != out as usize {
                return Err(bad(format!("l{}.bias has {} values for {out} outputs", layers.len(), b.len())));
            }
            let wv = super::nets::to_vec(w);
            layers.push(Layer { w: DMatrix::from_row_slice(out as usize, inp as usize, &wv), b: DVector::from_vec(b) });
        }
        if layers.is_empty() {
            return Err(bad("no layers".into()));
        }
        for k in 1..layers.len() {
            if layers[k].w.ncols() != layers[k - 1].w.nrows() {
                return Err(bad(format!(
                    "layer {k} takes {} inputs but layer {} gives {}",
                    layers[k].w.ncols(),
                    k - 1,
                    layers[k - 1].w.nrows()
                )));
            }
        }
        let low = get("action.low").ok_or_else(|| bad("missing action.low".into()))?;
        let high = get("action.high").ok_or_else(|| bad("missing action.high".into()))?;
        let obs_norm = match (get("obs.mean"), get("obs.var")) {
            (Some(m), Some(v)) => Some((m, v, meta[2])),
            (None, None) => None,
            _ => return Err(bad("obs.mean and obs.var come together".into())),
        };
        let p = Policy { layers, hidden, output, low, high, obs_norm };
        if p.low.len() != p.out_dim() || p.high.len() != p.out_dim() {
            return Err(bad("action bounds do not match the output size".into()));
        }
        Ok(p)
    }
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

/// The action box of SAC and TD3: actions live in [−1, 1] inside the agent (replay,
/// critics) and are mapped affinely onto the actuators' control range to step.
pub struct UnitBox {
    pub low: Vec<f64>,
    pub high: Vec<f64>,
    lowf: Vec<f32>,
    highf: Vec<f32>,
}

impl UnitBox {
    pub fn of(env: &famjoco_sim::tasks::Env) -> UnitBox {
        let (l, h) = env.action_bounds();
        let f32s = |v: &[f64]| v.iter().map(|&x| x as f32).collect();
        UnitBox { low: l.to_vec(), high: h.to_vec(), lowf: f32s(l), highf: f32s(h) }
    }
    /// A uniform random action in [−1, 1] (the warm-up before learning starts).
    pub fn random(rng: &mut famjoco_sim::rng::SeededRng, unit: &mut [f32]) {
        use rand::Rng;
        unit.iter_mut().for_each(|u| *u = rng.gen_range(-1.0..1.0));
    }
    /// The agent's action in [−1, 1] in the environment's units.
    pub fn to_env(&self, unit: &[f32], action: &mut [f32]) {
        for (k, a) in action.iter_mut().enumerate() {
            *a = scale_unit(unit[k], self.lowf[k], self.highf[k]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nets::{Mlp, MlpInit};
    use tch::{nn, Device};

    #[test]
    fn host_forward_matches_torch_and_survives_a_save() {
        let vs = nn::VarStore::new(Device::Cpu);
        let m = Mlp::new(&vs.root(), &[3, 5, 2], Act::Tanh, false, MlpInit::TchDefault);
        let mut p = Policy::from_export(m.export(), Act::Tanh, Output::Clipped, &[-1.0, -2.0], &[1.0, 2.0]);
        p.obs_norm = Some((vec![0.1, 0.2, 0.3], vec![4.0, 1.0, 0.25], 5.0));
        let x = [0.3f32, -0.7, 1.1];
        let want = crate::nets::to_vec(&m.forward(&Tensor::from_slice(&x).view([1, 3])));
        let got = p.forward(&x);
        for k in 0..2 {
            assert!((got[k] - want[k]).abs() < 1e-5);
        }
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("policy.safetensors");
        p.save(&path).unwrap();
        let q = Policy::load(&path).unwrap();
        let (mut a, mut b) = ([0f32; 2], [0f32; 2]);
        p.act(&x, &mut a);
        q.act(&x, &mut b);
        assert_eq!(a, b);
        assert_eq!(q.obs_norm, p.obs_norm);
        assert!(Policy::load(&dir.path().join("none")).unwrap_err().to_string().contains("no such file"));
    }

    #[test]
    fn a_discrete_policy_fits_its_task_by_its_choices_not_its_logits() {
        // replay compared a cart-pole policy's 2 logits with the task's 1 action number.
        let vs = nn::VarStore::new(Device::Cpu);
        let m = Mlp::new(&vs.root(), &[4, 8, 2], Act::Tanh, false, MlpInit::TchDefault);
        let (low, high) = index_bounds(2);
        let d = Policy::from_export(m.export(), Act::Tanh, Output::Argmax, &low, &high);
        assert_eq!(d.fits(4, ActionSpace::Discrete { n: 2 }), Ok(()));
        assert_eq!(
            d.fits(4, ActionSpace::Discrete { n: 3 }),
            Err("the policy takes 4 observations and gives 2 choices, the task has 4 and 3".into())
        );
        assert!(d.fits(4, ActionSpace::Continuous { dim: 2 }).is_err());
        let c = Policy::from_export(m.export(), Act::Tanh, Output::Clipped, &[-1.0, -1.0], &[1.0, 1.0]);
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
