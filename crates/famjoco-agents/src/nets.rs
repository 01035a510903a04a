//! Network pieces every algorithm shares: MLPs, polyak averaging, finiteness checks,
//! and moving rows between Rust slices and tensors.

use super::AgentError;
use famjoco_sim::rng::SeededRng;
use rand::Rng;
use tch::nn::{self, Init, Module};
use tch::{Device, Kind, Tensor};

/// Hidden-layer activation (the host policy's own enum, so its file codes are one).
pub use famjoco_sim::policy::Act;

/// `act` applied to a tensor.
fn activate(act: Act, x: &Tensor) -> Tensor {
    match act {
        Act::Relu => x.relu(),
        Act::Tanh => x.tanh(),
    }
}

/// Weight initialization of an MLP.
#[derive(Debug, Clone, Copy)]
pub enum MlpInit {
    /// tch's `Linear` default: weights Kaiming-uniform U(±√(6/fan_in)), biases
    /// U(±1/√fan_in). Not PyTorch's `nn.Linear` default (what SB3 and CleanRL use), whose
    /// weights are U(±1/√fan_in), 2.45× narrower: SAC and TD3 now start from
    /// [`MlpInit::Torch`] (`init = "tch"` keeps this one). Measured on the classic
    /// pendulum (15 000 steps, seeds 0, 1, 2): TD3 −198.9 / −135.1 / −124.5 with PyTorch's
    /// against −215.4 / −135.2 / −124.6 with this; SAC −197.0 / −134.4 / −117.8 against
    /// −196.7 / −134.0 / −117.3.
    TchDefault,
    /// PyTorch's `nn.Linear` default (`kaiming_uniform_(a = √5)`): weights and biases
    /// U(±1/√fan_in). What CleanRL's and SB3's DQN networks start from.
    Torch,
    /// Orthogonal weights with gain √2 on hidden layers and `out_gain` on the output,
    /// zero biases (SB3 / CleanRL on-policy networks).
    Orthogonal { out_gain: f64 },
}

/// The initialization a SAC or TD3 network starts from, as a hyper-parameter
/// (`sac.init`, `td3.init`): `tch` = [`MlpInit::TchDefault`], `torch` =
/// [`MlpInit::Torch`] (what SB3 and CleanRL start from).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LinearInit {
    Tch,
    Torch,
}

impl LinearInit {
    pub fn mlp(self) -> MlpInit {
        match self {
            LinearInit::Tch => MlpInit::TchDefault,
            LinearInit::Torch => MlpInit::Torch,
        }
    }
    /// A single linear layer (`in_dim` → `out_dim`) with this initialization.
    pub fn linear(self, p: nn::Path, in_dim: i64, out_dim: i64) -> nn::Linear {
        let cfg = match self {
            LinearInit::Tch => nn::LinearConfig::default(),
            LinearInit::Torch => {
                let bound = 1.0 / (in_dim as f64).sqrt();
                let u = Init::Uniform { lo: -bound, up: bound };
                nn::LinearConfig { ws_init: u, bs_init: Some(u), bias: true }
            }
        };
        nn::linear(p, in_dim, out_dim, cfg)
    }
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
                    MlpInit::TchDefault => nn::LinearConfig::default(),
                    MlpInit::Torch => {
                        let bound = 1.0 / (sizes[i] as f64).sqrt();
                        let u = Init::Uniform { lo: -bound, up: bound };
                        nn::LinearConfig { ws_init: u, bs_init: Some(u), bias: true }
                    }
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
            h = l.forward(&activate(self.act, &h));
            if i + 1 == n && self.act_last {
                h = activate(self.act, &h);
            }
        }
        if n == 1 && self.act_last {
            h = activate(self.act, &h);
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

/// Twin Q networks Q1(s, a), Q2(s, a) for SAC's and TD3's clipped double-Q: ReLU MLPs
/// with the method's initialization, in one VarStore so a target copies and
/// polyak-averages the pair as a whole.
pub struct TwinQ {
    pub vs: nn::VarStore,
    q1: Mlp,
    q2: Mlp,
}

impl TwinQ {
    pub fn new(device: Device, od: i64, ad: i64, hidden: &[i64], init: MlpInit) -> TwinQ {
        let vs = nn::VarStore::new(device);
        let mut sizes = vec![od + ad];
        sizes.extend(hidden);
        sizes.push(1);
        let q1 = Mlp::new(&(vs.root() / "q1"), &sizes, Act::Relu, false, init);
        let q2 = Mlp::new(&(vs.root() / "q2"), &sizes, Act::Relu, false, init);
        TwinQ { vs, q1, q2 }
    }
    /// Both Q values of a batch.
    pub fn q(&self, obs: &Tensor, act: &Tensor) -> (Tensor, Tensor) {
        let x = Tensor::cat(&[obs, act], 1);
        (self.q1.forward(&x), self.q2.forward(&x))
    }
    /// Q1 alone (TD3's actor loss).
    pub fn q1(&self, obs: &Tensor, act: &Tensor) -> Tensor {
        self.q1.forward(&Tensor::cat(&[obs, act], 1))
    }
    pub fn params(&self) -> Vec<Tensor> {
        let mut p = self.q1.params();
        p.extend(self.q2.params());
        p
    }
}

/// A set of parameters re-homed into one contiguous buffer: every parameter's data
/// becomes a view of `flat`. Optimizer steps, gradient norms and polyak averaging are
/// then a handful of tensor operations in all, instead of a handful per layer (with
/// 64-unit networks the per-operation overhead, not arithmetic, bounds an update).
pub struct FlatParams {
    pub params: Vec<Tensor>,
    pub flat: Tensor,
}

impl FlatParams {
    pub fn new(params: Vec<Tensor>) -> FlatParams {
        let flat = tch::no_grad(|| Tensor::cat(&params.iter().map(|p| p.detach().flatten(0, -1)).collect::<Vec<_>>(), 0));
        let mut at = 0;
        for p in &params {
            let n = p.numel() as i64;
            let view = flat.narrow(0, at, n).view(p.size().as_slice());
            p.shallow_clone().set_data(&view);
            at += n;
        }
        FlatParams { params, flat }
    }

    /// ∂loss/∂params as one flat vector. Only these parameters' gradients are computed
    /// (a critic the loss passes through gets no weight gradients).
    pub fn grad(&self, loss: &Tensor, keep_graph: bool, create_graph: bool) -> Tensor {
        let g = Tensor::run_backward(&[loss], &self.params, keep_graph, create_graph);
        Tensor::cat(&g.iter().map(|t| t.flatten(0, -1)).collect::<Vec<_>>(), 0)
    }

    pub fn numel(&self) -> i64 {
        self.flat.numel() as i64
    }
}

/// The parameters of a linear layer, weight then bias.
pub fn linear_params(l: &nn::Linear) -> Vec<Tensor> {
    let mut v = vec![l.ws.shallow_clone()];
    if let Some(b) = &l.bs {
        v.push(b.shallow_clone());
    }
    v
}

impl Mlp {
    pub fn params(&self) -> Vec<Tensor> {
        self.layers.iter().flat_map(linear_params).collect()
    }
}

/// Adam (Kingma & Ba; PyTorch's update rule and defaults β = (0.9, 0.999), ε = 1e-8) on
/// a [`FlatParams`], with optional gradient-norm clipping.
pub struct Adam {
    pub p: FlatParams,
    m: Tensor,
    v: Tensor,
    t: i32,
    pub lr: f64,
    b1: f64,
    b2: f64,
    eps: f64,
}

impl Adam {
    pub fn new(p: FlatParams, lr: f64) -> Adam {
        let m = p.flat.zeros_like();
        let v = p.flat.zeros_like();
        Adam { p, m, v, t: 0, lr, b1: 0.9, b2: 0.999, eps: 1e-8 }
    }

    /// First and second moments, step count and learning rate (for checkpoints).
    pub fn moments(&self) -> (&Tensor, &Tensor, i32, f64) {
        (&self.m, &self.v, self.t, self.lr)
    }

    /// Continue at step count `t` with learning rate `lr` (the moments are loaded into
    /// [`Adam::moments`]' tensors).
    pub fn set_progress(&mut self, t: i32, lr: f64) {
        (self.t, self.lr) = (t, lr);
    }

    pub fn eps(mut self, eps: f64) -> Adam {
        self.eps = eps;
        self
    }

    /// One step along the gradient `g` (flat).
    pub fn step(&mut self, g: &Tensor) {
        self.t += 1;
        let bc1 = 1.0 - self.b1.powi(self.t);
        let bc2 = 1.0 - self.b2.powi(self.t);
        // p −= lr/bc1 · m / (√v/√bc2 + ε), rearranged as p += m / −(k1·√v + k2) so that
        // the whole step is 7 passes over the buffer with 2 temporaries.
        let k1 = bc1 / (self.lr * bc2.sqrt());
        let k2 = self.eps * bc1 / self.lr;
        tch::no_grad(|| {
            let _ = self.m.lerp_(g, 1.0 - self.b1);
            let _ = self.v.lerp_(&g.square(), 1.0 - self.b2);
            let mut denom = self.v.sqrt();
            let _ = denom.g_mul_scalar_(-k1).g_sub_scalar_(k2);
            let _ = self.p.flat.addcdiv_(&self.m, &denom);
        });
    }

    /// Backpropagate `loss` to the parameters, clip the gradient's norm to `max_norm`,
    /// step. Returns the gradient norm before clipping.
    pub fn minimize(&mut self, loss: &Tensor, keep_graph: bool, max_norm: Option<f64>) -> f64 {
        let mut g = self.p.grad(loss, keep_graph, false);
        let mut norm = f64::NAN;
        if let Some(max) = max_norm {
            norm = g.norm().double_value(&[]);
            let coef = max / (norm + 1e-6);
            if coef < 1.0 {
                g *= coef;
            }
        }
        self.step(&g);
        norm
    }
}

/// A tensor of standard-normal draws from a host generator (the algorithms' noise comes
/// from their own generator, whose position checkpoints save, not from libtorch's).
pub fn standard_normal(rng: &mut SeededRng, shape: &[i64], device: Device) -> Tensor {
    let n: i64 = shape.iter().product();
    let v: Vec<f32> = (0..n).map(|_| rng.sample(rand_distr::StandardNormal)).collect();
    Tensor::from_slice(&v).view(shape).to_device(device)
}

/// Polyak averaging of flat buffers with the same layout: target ← (1 − τ)·target + τ·source.
pub fn polyak_flat(target: &FlatParams, source: &FlatParams, tau: f64) {
    tch::no_grad(|| {
        let _ = target.flat.shallow_clone().lerp_(&source.flat, tau);
    });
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
    fn polyak_targets_close_the_gap_by_exactly_one_minus_tau_per_update() {
        let online = FlatParams::new(vec![Tensor::from_slice(&[1.0f64, -2.0, 4.0])]);
        let target = FlatParams::new(vec![Tensor::from_slice(&[0.0f64, 0.0, 0.0])]);
        let tau = 0.05;
        for _ in 0..10 {
            polyak_flat(&target, &online, tau);
        }
        // target − online = (1 − τ)^N · (target₀ − online), online frozen.
        let gap: Vec<f64> = Vec::<f64>::try_from(&(&target.flat - &online.flat)).unwrap();
        for (g, o) in gap.iter().zip([1.0, -2.0, 4.0]) {
            assert!((g - (1.0f64 - tau).powi(10) * -o).abs() < 1e-12, "{gap:?}");
        }
    }

    #[test]
    fn torch_init_draws_weights_and_biases_within_one_over_root_fan_in() {
        tch::manual_seed(0);
        let vs = nn::VarStore::new(Device::Cpu);
        let m = Mlp::new(&vs.root(), &[400, 300, 6], Act::Relu, false, MlpInit::Torch);
        for (l, fan_in) in m.layers.iter().zip([400.0f64, 300.0]) {
            let bound = 1.0 / fan_in.sqrt();
            for t in [&l.ws, l.bs.as_ref().unwrap()] {
                let (lo, hi) = (t.min().double_value(&[]), t.max().double_value(&[]));
                assert!(lo >= -bound && hi <= bound, "[{lo}, {hi}] vs ±{bound}");
            }
            // Uniform on ±b: the extremes come close to the bound, std = b/√3.
            let w = &l.ws;
            assert!(w.max().double_value(&[]) > 0.99 * bound);
            let sd = w.std(true).double_value(&[]);
            assert!((sd / (bound / 3f64.sqrt()) - 1.0).abs() < 0.02, "std {sd}");
        }
    }

    #[test]
    fn flat_adam_matches_torch_adam() {
        // Same start, same losses: the flat Adam and libtorch's Adam agree step by step.
        use tch::nn::OptimizerConfig;
        let make = || {
            let vs = nn::VarStore::new(Device::Cpu);
            let m = Mlp::new(&vs.root(), &[3, 4, 2], Act::Tanh, false, MlpInit::Orthogonal { out_gain: 1.0 });
            (vs, m)
        };
        let (vs_a, a) = make();
        let (mut vs_b, b) = make();
        vs_b.copy(&vs_a).unwrap();
        let mut ours = Adam::new(FlatParams::new(a.params()), 0.01);
        let mut theirs = nn::Adam::default().build(&vs_b, 0.01).unwrap();
        let x = Tensor::from_slice(&[0.5f32, -1.0, 2.0, 0.1, 0.2, 0.3]).view([2, 3]);
        for _ in 0..5 {
            let la = a.forward(&x).square().sum(Kind::Float);
            ours.minimize(&la, false, None);
            let lb = b.forward(&x).square().sum(Kind::Float);
            theirs.backward_step(&lb);
        }
        for (pa, pb) in a.params().iter().zip(b.params()) {
            assert!(pa.allclose(&pb, 1e-5, 1e-6, false), "{pa} vs {pb}");
        }
        // The parameters really live in the flat buffer.
        assert_eq!(ours.p.numel(), 4 * 3 + 4 + 2 * 4 + 2);
        let _ = ours.p.flat.shallow_clone().fill_(0.0);
        assert_eq!(to_vec(&a.layers[0].ws), vec![0.0; 12]);
    }

    #[test]
    fn gradient_norm_is_reported_before_clipping() {
        let vs = nn::VarStore::new(Device::Cpu);
        let w = vs.root().var("w", &[2], Init::Const(0.0));
        let mut opt = Adam::new(FlatParams::new(vec![w.shallow_clone()]), 0.1);
        let loss = (&w * Tensor::from_slice(&[30.0f32, 40.0])).sum(Kind::Float);
        let norm = opt.minimize(&loss, false, Some(0.5));
        assert!((norm - 50.0).abs() < 1e-4);
    }

    #[test]
    fn flat_polyak_moves_targets_by_tau() {
        let vs = nn::VarStore::new(Device::Cpu);
        let a = vs.root().var("a", &[2], Init::Const(1.0));
        let b = vs.root().var("b", &[2], Init::Const(3.0));
        let (fa, fb) = (FlatParams::new(vec![a.shallow_clone()]), FlatParams::new(vec![b.shallow_clone()]));
        polyak_flat(&fb, &fa, 0.25);
        assert_eq!(to_vec(&b), vec![2.5, 2.5]);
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
        let m = Mlp::new(&vs.root(), &[3, 4, 2], Act::Relu, false, MlpInit::TchDefault);
        let x = Tensor::from_slice(&[0.5f32, -1.0, 2.0]).view([1, 3]);
        let by_hand = m.layers[1].forward(&m.layers[0].forward(&x).relu());
        assert!(m.forward(&x).allclose(&by_hand, 1e-6, 1e-6, false));
        let ex = m.export();
        assert_eq!((ex[0].2, ex[0].3), (4, 3));
        assert_eq!((ex[1].2, ex[1].3), (2, 4));
    }
}
