//! Network pieces every algorithm shares: MLPs, polyak averaging, finiteness checks,
//! and moving rows between Rust slices and tensors.

use super::AgentError;
use tch::nn::{self, Init, Module};
use tch::{Device, Kind, Tensor};

/// Hidden-layer activation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Act {
    Relu,
    Tanh,
}

impl Act {
    pub fn apply(self, x: &Tensor) -> Tensor {
        match self {
            Act::Relu => x.relu(),
            Act::Tanh => x.tanh(),
        }
    }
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

/// Weight initialization of an MLP.
#[derive(Debug, Clone, Copy)]
pub enum MlpInit {
    /// PyTorch's default (Kaiming-uniform weights, uniform biases), as SB3 uses for SAC/TD3.
    Torch,
    /// Orthogonal weights with gain √2 on hidden layers and `out_gain` on the output,
    /// zero biases (SB3 / CleanRL on-policy networks).
    Orthogonal { out_gain: f64 },
}

/// A multi-layer perceptron: `sizes[0]` inputs, `sizes.last()` outputs, `act` between
/// layers (and after the last one when `act_last`).
#[derive(Debug)]
pub struct Mlp {
    pub layers: Vec<nn::Linear>,
    pub act: Act,
    pub act_last: bool,
}

impl Mlp {
    pub fn new(p: &nn::Path, sizes: &[i64], act: Act, act_last: bool, init: MlpInit) -> Mlp {
        let n = sizes.len() - 1;
        let layers = (0..n)
            .map(|i| {
                let cfg = match init {
                    MlpInit::Torch => nn::LinearConfig::default(),
                    MlpInit::Orthogonal { out_gain } => {
                        let gain = if i + 1 == n { out_gain } else { std::f64::consts::SQRT_2 };
                        nn::LinearConfig { ws_init: Init::Orthogonal { gain }, bs_init: Some(Init::Const(0.0)), bias: true }
                    }
                };
                nn::linear(p / format!("l{i}"), sizes[i], sizes[i + 1], cfg)
            })
            .collect();
        Mlp { layers, act, act_last }
    }

    pub fn forward(&self, x: &Tensor) -> Tensor {
        let n = self.layers.len();
        let mut h = self.layers[0].forward(x);
        for (i, l) in self.layers.iter().enumerate().skip(1) {
            h = l.forward(&self.act.apply(&h));
            if i + 1 == n && self.act_last {
                h = self.act.apply(&h);
            }
        }
        if n == 1 && self.act_last {
            h = self.act.apply(&h);
        }
        h
    }

    /// Weights (`[out, in]`, row-major) and biases of every layer, copied to the host.
    pub fn export(&self) -> Vec<(Vec<f32>, Vec<f32>, usize, usize)> {
        self.layers
            .iter()
            .map(|l| {
                let (out, inp) = l.ws.size2().expect("2-D weight");
                let w = to_vec(&l.ws);
                let b = l.bs.as_ref().map(to_vec).unwrap_or_else(|| vec![0.0; out as usize]);
                (w, b, out as usize, inp as usize)
            })
            .collect()
    }
}

/// Log-density of `act` under a diagonal Gaussian N(mean, exp(log_std)²), summed over
/// the action dimensions: shape `[B, 1]`.
pub fn gaussian_log_prob(mean: &Tensor, log_std: &Tensor, act: &Tensor) -> Tensor {
    let z = (act - mean) / log_std.exp();
    (z.square() * -0.5 - log_std - 0.5 * (2.0 * std::f64::consts::PI).ln()).sum_dim_intlist(-1, true, Kind::Float)
}

/// Entropy of a diagonal Gaussian with these log standard deviations (summed).
pub fn gaussian_entropy(log_std: &Tensor) -> Tensor {
    (log_std + 0.5 + 0.5 * (2.0 * std::f64::consts::PI).ln()).sum(Kind::Float)
}

/// A tensor's values as `f32`, on the host.
pub fn to_vec(t: &Tensor) -> Vec<f32> {
    let t = t.detach().to_device(Device::Cpu).to_kind(Kind::Float).contiguous().flatten(0, -1);
    Vec::<f32>::try_from(&t).expect("float tensor")
}

/// `rows` (row-major, `d` columns) as an `[n, d]` float tensor on `device`.
pub fn rows(data: &[f32], d: usize, device: Device) -> Tensor {
    let t = Tensor::from_slice(data).view([(data.len() / d.max(1)) as i64, d as i64]);
    if device == Device::Cpu {
        t
    } else {
        t.to_device(device)
    }
}

/// Polyak averaging: every target variable becomes (1 − τ)·target + τ·source.
/// Variables are matched by name; the stores must have the same structure.
pub fn polyak(target: &nn::VarStore, source: &nn::VarStore, tau: f64) {
    let src = source.variables();
    tch::no_grad(|| {
        for (name, mut t) in target.variables() {
            let s = &src[&name];
            let _ = t.lerp_(s, tau);
        }
    });
}

/// A scalar tensor's value, or `Diverged` naming `what` and the step when it is NaN or inf.
pub fn finite(what: &str, step: u64, t: &Tensor) -> Result<f64, AgentError> {
    let v = t.double_value(&[]);
    if v.is_finite() {
        Ok(v)
    } else {
        Err(AgentError::Diverged(format!("{what} is {v} at step {step}")))
    }
}

/// Turn gradient tracking on or off for every variable of a store (freezing the
/// critic while the actor's loss backpropagates through it saves its weight gradients).
pub fn set_trainable(vs: &nn::VarStore, on: bool) {
    for v in vs.trainable_variables() {
        let _ = v.set_requires_grad(on);
    }
}

/// Every variable of a store under `prefix/`, for saving.
pub fn state(prefix: &str, vs: &nn::VarStore) -> Vec<(String, Tensor)> {
    let mut v: Vec<_> = vs.variables().into_iter().map(|(k, t)| (format!("{prefix}/{k}"), t.detach().to_device(Device::Cpu))).collect();
    v.sort_by(|a, b| a.0.cmp(&b.0));
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polyak_moves_targets_by_tau() {
        let src = nn::VarStore::new(Device::Cpu);
        let tgt = nn::VarStore::new(Device::Cpu);
        let _a = src.root().var("w", &[2], Init::Const(1.0));
        let b = tgt.root().var("w", &[2], Init::Const(3.0));
        polyak(&tgt, &src, 0.25);
        // 0.75 · 3 + 0.25 · 1 = 2.5
        assert_eq!(to_vec(&b), vec![2.5, 2.5]);
        polyak(&tgt, &src, 1.0);
        assert_eq!(to_vec(&b), vec![1.0, 1.0]);
    }

    #[test]
    fn finite_names_the_bad_value() {
        let e = finite("critic loss", 7, &Tensor::from(f32::NAN)).unwrap_err();
        assert_eq!(e.to_string(), "critic loss is NaN at step 7");
        assert_eq!(finite("x", 0, &Tensor::from(2.0f32)).unwrap(), 2.0);
    }

    #[test]
    fn gaussian_log_prob_and_entropy_by_hand() {
        let m = Tensor::from_slice(&[0.0f32, 1.0]).view([1, 2]);
        let ls = Tensor::from_slice(&[0.0f32, 2f32.ln()]);
        let a = Tensor::from_slice(&[1.0f32, 2.0]).view([1, 2]);
        // N(1; 0, 1) and N(2; 1, 4): −½·1 − ½ln2π  and  −½·¼ − ln2 − ½ln2π.
        let c = 0.5 * (2.0 * std::f64::consts::PI).ln();
        let want = (-0.5 - c) + (-0.125 - 2f64.ln() - c);
        assert!((gaussian_log_prob(&m, &ls, &a).double_value(&[0, 0]) - want).abs() < 1e-5);
        let h = (0.5 + c) + (2f64.ln() + 0.5 + c);
        assert!((gaussian_entropy(&ls).double_value(&[]) - h).abs() < 1e-5);
    }

    #[test]
    fn mlp_applies_activation_between_layers_only() {
        let vs = nn::VarStore::new(Device::Cpu);
        let m = Mlp::new(&vs.root(), &[3, 4, 2], Act::Relu, false, MlpInit::Torch);
        let x = Tensor::from_slice(&[0.5f32, -1.0, 2.0]).view([1, 3]);
        let by_hand = m.layers[1].forward(&m.layers[0].forward(&x).relu());
        assert!(m.forward(&x).allclose(&by_hand, 1e-6, 1e-6, false));
        let ex = m.export();
        assert_eq!((ex[0].2, ex[0].3), (4, 3));
        assert_eq!((ex[1].2, ex[1].3), (2, 4));
    }
}
