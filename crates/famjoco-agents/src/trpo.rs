//! Trust Region Policy Optimization (Schulman et al. 2015), top to bottom:
//! hyper-parameters, networks, the update, the training loop. Follows
//! Stable-Baselines3-contrib's `TRPO`: the natural-gradient direction by conjugate
//! gradient on Fisher-vector products (double backpropagation of the mean KL), a
//! step scaled to the KL bound with a backtracking line search that must improve the
//! surrogate and respect the bound, and a separately trained value function. GAE and
//! the observation / reward normalization are PPO's.

use super::actor_critic::{advantages, finish, standardize, ActorCritic};
use super::nets::{finite, Adam, FlatParams};
use super::normalize::{ObsNorm, RewardNorm};
use super::param::{self, ParamError};
use super::registry::{Actions, Algorithm};
use super::rollout::{Collector, OnPolicy, Rollout};
use super::training::{Driver, Loop};
use super::{AgentError, Trained};
use famjoco_sim::tasks::Env;
use rand::seq::SliceRandom;
use serde::{Deserialize, Serialize};
use tch::{Kind, Tensor};

/// TRPO hyper-parameters. Defaults are SB3-contrib's `TRPO` for MuJoCo (15
/// conjugate-gradient iterations: its `cg_max_steps`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    /// Hidden layer sizes of the policy and of the value network.
    pub hidden: Vec<i64>,
    /// Environment steps per rollout and environment (one policy step per rollout).
    pub n_steps: usize,
    /// Environments stepped in lockstep per rollout (SB3's `n_envs`; a rollout is
    /// `n_steps · n_envs` steps, counted against the budget).
    #[serde(skip_serializing_if = "crate::param::is_one")]
    pub n_envs: usize,
    pub gamma: f64,
    pub gae_lambda: f64,
    /// KL bound δ of each policy step, on the KL averaged over samples and action
    /// dimensions (SB3-contrib's convention; see `ActorCritic::mean_kl`), or summed over
    /// the dimensions with `kl_form = "sum"`.
    pub target_kl: f64,
    /// Which KL `target_kl` bounds and the Fisher matrix is the Hessian of: `mean` over
    /// action dimensions (SB3-contrib, the default) or their `sum` (the paper's KL of the
    /// joint Gaussian). On d action dimensions, `sum` with d·δ and d·λ (`cg_damping`)
    /// takes exactly the steps of `mean` with δ and λ; a categorical policy has one.
    /// (Left out of saved settings at the default, so earlier results resume.)
    #[serde(skip_serializing_if = "KlForm::is_mean")]
    pub kl_form: KlForm,
    /// Conjugate-gradient iterations and the damping added to the Fisher matrix.
    pub cg_iters: usize,
    pub cg_damping: f64,
    /// Line search: step shrink factor and number of tries.
    pub line_search_shrink: f64,
    pub line_search_max_iter: usize,
    /// Value function: Adam learning rate, epochs per rollout, minibatch size.
    pub vf_lr: f64,
    pub vf_epochs: usize,
    pub vf_batch_size: usize,
    pub normalize_advantage: bool,
    pub norm_obs: bool,
    pub norm_reward: bool,
    pub clip_obs: f64,
    pub clip_reward: f64,
    pub log_std_init: f64,
}

/// See [`Config::kl_form`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum KlForm {
    Mean,
    Sum,
}

impl KlForm {
    fn is_mean(&self) -> bool {
        *self == KlForm::Mean
    }
}

impl Default for Config {
    fn default() -> Self {
        Config {
            hidden: vec![64, 64],
            n_steps: 2048,
            n_envs: 1,
            gamma: 0.99,
            gae_lambda: 0.95,
            target_kl: 0.01,
            kl_form: KlForm::Mean,
            cg_iters: 15,
            cg_damping: 0.1,
            line_search_shrink: 0.8,
            line_search_max_iter: 10,
            vf_lr: 1e-3,
            vf_epochs: 10,
            vf_batch_size: 128,
            normalize_advantage: true,
            norm_obs: true,
            norm_reward: true,
            clip_obs: 10.0,
            clip_reward: 10.0,
            log_std_init: 0.0,
        }
    }
}

/// Trust Region Policy Optimization, as the registry lists it.
pub struct Trpo;

impl Algorithm for Trpo {
    const NAME: &'static str = "trpo";
    const ABOUT: &'static str = "Trust Region Policy Optimization (Stable-Baselines3-contrib's TRPO for MuJoCo)";
    const ACTIONS: Actions = Actions::Both;
    type Config = Config;
    fn train(c: &Config, env: &mut Env, driver: &mut Driver<'_>) -> Result<Trained, AgentError> {
        train(c, env, driver)
    }
}

impl super::registry::Config for Config {
    fn validate(&self) -> Result<(), ParamError> {
        param::hidden(&self.hidden)?;
        param::finite("log_std_init", self.log_std_init)?;
        param::count("n_steps", self.n_steps, 2, param::MAX_ROLLOUT)?;
        param::count("n_envs", self.n_envs, 1, param::MAX_ENVS)?;
        param::count("cg_iters", self.cg_iters, 1, param::MAX_COUNT)?;
        param::count("line_search_max_iter", self.line_search_max_iter, 1, param::MAX_COUNT)?;
        param::count("vf_batch_size", self.vf_batch_size, 1, param::MAX_BATCH)?;
        param::count("vf_epochs", self.vf_epochs, 0, param::MAX_COUNT)?;
        param::positive("target_kl", self.target_kl)?;
        param::non_negative("cg_damping", self.cg_damping)?;
        param::positive("vf_lr", self.vf_lr)?;
        param::open_unit_interval("line_search_shrink", self.line_search_shrink)
    }
}

// ---------------------------------------------------------------- the natural-gradient step

/// Solve A x = b for symmetric positive-definite A given only x ↦ A x, by at most
/// `iters` conjugate-gradient iterations (stops early once the residual vanishes).
pub fn conjugate_gradient(avp: impl Fn(&Tensor) -> Tensor, b: &Tensor, iters: usize) -> Tensor {
    let mut x = b.zeros_like();
    let mut r = b.shallow_clone();
    let mut p = b.shallow_clone();
    let mut rr = r.dot(&r).double_value(&[]);
    for _ in 0..iters {
        if rr < 1e-10 {
            break;
        }
        let ap = avp(&p);
        let alpha = rr / p.dot(&ap).double_value(&[]);
        x = &x + &p * alpha;
        r = &r - &ap * alpha;
        let rr_new = r.dot(&r).double_value(&[]);
        p = &r + &p * (rr_new / rr);
        rr = rr_new;
    }
    x
}

/// Backtracking line search: try step fractions 1, s, s², … (`shrink` = s) and accept
/// the first whose (surrogate improvement, KL) from `try_step` improves the surrogate
/// with KL ≤ `max_kl`. `None` when no fraction does (the policy is then left as it was).
pub fn line_search(max_kl: f64, shrink: f64, max_iter: usize, mut try_step: impl FnMut(f64) -> (f64, f64)) -> Option<(f64, f64, f64)> {
    let mut frac = 1.0;
    for _ in 0..max_iter {
        let (improve, kl) = try_step(frac);
        if kl.is_finite() && improve.is_finite() && kl <= max_kl && improve > 0.0 {
            return Some((frac, improve, kl));
        }
        frac *= shrink;
    }
    None
}

/// The policy's parameters (mean network and log std) as one flat vector.
struct Flat(FlatParams);

impl Flat {
    fn get(&self) -> Tensor {
        self.0.flat.detach().copy()
    }
    fn set(&self, x: &Tensor) {
        tch::no_grad(|| {
            self.0.flat.shallow_clone().copy_(x);
        });
    }
    fn grad(&self, y: &Tensor, create_graph: bool) -> Tensor {
        self.0.grad(y, true, create_graph)
    }
}

struct StepStats {
    improve: f64,
    kl: f64,
    /// The KL at the full natural step (before the line search): δ to second order.
    full_kl: f64,
    accepted: bool,
}

fn policy_step(
    c: &Config,
    ac: &ActorCritic,
    flat: &Flat,
    obs: &Tensor,
    act: &Tensor,
    adv: &Tensor,
    step: u64,
) -> Result<StepStats, AgentError> {
    // The KL is averaged over samples and action dimensions, as SB3-contrib computes it
    // (`kl_divergence(...).mean()` over a per-dimension `Normal`); the paper bounds the
    // KL summed over dimensions: on a d-dimensional action space SB3-contrib's (and so
    // famjoco's) `target_kl` and `cg_damping` equal the paper's form at d × those values.
    let (old, old_logp) = tch::no_grad(|| {
        let out = ac.pi.forward(obs);
        let lp = ac.log_prob(&out, act);
        (ac.snapshot(&out), lp)
    });
    let surrogate = |out: &Tensor| -> Tensor { ((ac.log_prob(out, act) - &old_logp).exp() * adv).mean(Kind::Float) };
    let dims = match c.kl_form {
        KlForm::Mean => 1.0,
        KlForm::Sum => ac.kl_dims() as f64,
    };
    let kl_of = |out: &Tensor| ac.mean_kl(&old, out) * dims;
    let mean = ac.pi.forward(obs);
    let l0 = surrogate(&mean);
    let l0_v = finite("surrogate", step, &l0)?;
    let g = flat.grad(&l0, false);
    // Fisher-vector products: the Hessian of the KL at the old policy.
    let kl = kl_of(&mean);
    let grad_kl = flat.grad(&kl, true);
    let fvp = |v: &Tensor| -> Tensor { flat.grad(&grad_kl.dot(v), false) + v * c.cg_damping };
    let dir = conjugate_gradient(fvp, &g, c.cg_iters);
    let shs = dir.dot(&fvp(&dir)).double_value(&[]);
    if !(shs.is_finite() && shs > 0.0) {
        return Err(AgentError::Diverged(format!("the Fisher quadratic form is {shs} at step {step}")));
    }
    let full = &dir * (2.0 * c.target_kl / shs).sqrt();
    let start = flat.get();
    flat.set(&(&start + &full));
    let full_kl = tch::no_grad(|| kl_of(&ac.pi.forward(obs)).double_value(&[]));
    let found = line_search(c.target_kl, c.line_search_shrink, c.line_search_max_iter, |frac| {
        flat.set(&(&start + &full * frac));
        tch::no_grad(|| {
            let m = ac.pi.forward(obs);
            let improve = surrogate(&m).double_value(&[]) - l0_v;
            (improve, kl_of(&m).double_value(&[]))
        })
    });
    match found {
        Some((frac, improve, kl)) => {
            flat.set(&(&start + &full * frac));
            Ok(StepStats { improve, kl, full_kl, accepted: true })
        }
        None => {
            flat.set(&start);
            Ok(StepStats { improve: 0.0, kl: 0.0, full_kl, accepted: false })
        }
    }
}

// ---------------------------------------------------------------- training loop


/// Value regression on the returns, in shuffled minibatches: the mean loss.
fn fit_value(c: &Config, s: &mut OnPolicy, obs: &Tensor, ret: &Tensor, step: u64) -> Result<f64, AgentError> {
    let n = obs.size()[0];
    let mut idx: Vec<i64> = (0..n).collect();
    let (mut sum, mut count) = (0.0, 0.0f64);
    for _ in 0..c.vf_epochs {
        idx.shuffle(&mut s.lp.rng);
        for chunk in idx.chunks(c.vf_batch_size) {
            let i = Tensor::from_slice(chunk).to_device(obs.device());
            let loss = s.ac.vf.forward(&obs.index_select(0, &i)).mse_loss(&ret.index_select(0, &i), tch::Reduction::Mean);
            s.opt.minimize(&loss, false, None);
            sum += finite("value loss", step, &loss)?;
            count += 1.0;
        }
    }
    Ok(sum / count.max(1.0))
}

/// One rollout's update: the natural-gradient policy step, then the value fit.
fn update(c: &Config, s: &mut OnPolicy, flat: &Flat, r: &Rollout, done: u64) -> Result<Vec<(&'static str, f64)>, AgentError> {
    let dev = flat.0.flat.device();
    let (obs, act) = (r.obs_tensor(dev), r.act_tensor(dev));
    let (mut adv, ret) = advantages(&s.ac, r, &obs, c.gamma, c.gae_lambda);
    if c.normalize_advantage {
        adv = standardize(&adv);
    }
    let st = policy_step(c, &s.ac, flat, &obs, &act, &adv, done)?;
    let vf_loss = fit_value(c, s, &obs, &ret, done)?;
    let mut scalars = vec![
        ("loss/value", vf_loss),
        ("surrogate_improvement", st.improve),
        ("approx_kl", st.kl),
        ("full_step_kl", st.full_kl),
        ("step_accepted", if st.accepted { 1.0 } else { 0.0 }),
    ];
    scalars.extend(s.ac.mean_std().map(|v| ("std", v)));
    Ok(scalars)
}

fn train(c: &Config, env: &mut Env, d: &mut Driver<'_>) -> Result<Trained, AgentError> {
    let (spec, od) = (d.spec, env.obs_dim());
    let (low, high): (Vec<f64>, Vec<f64>) = {
        let (l, h) = env.action_bounds();
        (l.to_vec(), h.to_vec())
    };
    let ac = ActorCritic::new(spec.device, od as i64, env.action_space(), &c.hidden, c.log_std_init);
    let flat = Flat(FlatParams::new(ac.policy_params()));
    // The value network has its own optimizer; the policy moves only by the natural step.
    let vf_opt = Adam::new(FlatParams::new(ac.vf.params()), c.vf_lr);
    let (on, rn) = (c.norm_obs.then(|| ObsNorm::new(od, c.clip_obs)), c.norm_reward.then(|| RewardNorm::new(c.gamma, c.clip_reward)));
    let col = Collector::new(env, c.n_envs, spec.seed, on, rn)?;
    let mut s = OnPolicy { ac, opt: vf_opt, col, lp: Loop::new(spec.seed ^ 0x7790, 0) };
    let mut done = d.start(&mut s, env)?;
    while done < spec.steps {
        d.boundary(done, &s, env)?;
        // The last rollout is cut to what is left of the budget (one step at least:
        // `standardize` leaves a one-sample batch as it is, as SB3 does).
        let n = (c.n_steps * c.n_envs).min((spec.steps - done) as usize);
        let host = s.ac.host_policy(&low, &high);
        let r = s.col.collect(env, &host, &s.ac.sampler(), n, done, &mut s.lp.rng, d.observer())?;
        done += n as u64;
        let scalars = update(c, &mut s, &flat, &r, done)?;
        s.lp.updates += 1;
        d.observer().scalars(done, &scalars);
    }
    let (policy, state) = finish(&s.ac, &s.col, &low, &high);
    Ok(Trained { policy, state, episodes: s.col.episodes, env_steps: done, updates: s.lp.updates })
}

#[cfg(test)]
mod tests {
    use super::*;
    use famjoco_sim::rng::SeededRng;
    use rand::SeedableRng;
    use crate::actor_critic::gaussian_kl;
    use crate::nets;
    use rand::Rng;

    #[test]
    fn conjugate_gradient_solves_a_known_spd_system() {
        // A = [[4, 1], [1, 3]], b = [1, 2]: x = [1/11, 7/11], exact in 2 iterations.
        let a = Tensor::from_slice(&[4.0f64, 1.0, 1.0, 3.0]).view([2, 2]);
        let b = Tensor::from_slice(&[1.0f64, 2.0]);
        let x = conjugate_gradient(|v| a.mv(v), &b, 10);
        assert!((x.double_value(&[0]) - 1.0 / 11.0).abs() < 1e-10);
        assert!((x.double_value(&[1]) - 7.0 / 11.0).abs() < 1e-10);
        // 3×3, a fixed number of iterations < n does not solve it exactly, n does.
        let a3 = Tensor::from_slice(&[6.0f64, 2.0, 1.0, 2.0, 5.0, 2.0, 1.0, 2.0, 4.0]).view([3, 3]);
        let b3 = Tensor::from_slice(&[1.0f64, -1.0, 2.0]);
        let x3 = conjugate_gradient(|v| a3.mv(v), &b3, 3);
        let resid = (a3.mv(&x3) - &b3).abs().max().double_value(&[]);
        assert!(resid < 1e-10, "residual {resid}");
    }

    #[test]
    fn line_search_takes_the_largest_fraction_inside_the_trust_region() {
        // A 1-D Gaussian mean moved by frac·s: KL = (frac·s)²/2, surrogate gain = frac·s.
        let s = 0.3;
        let (frac, _, kl) = line_search(0.01, 0.8, 10, |f| (f * s, (f * s).powi(2) / 2.0)).unwrap();
        // Need frac ≤ √0.02 / 0.3 = 0.4714: 0.8^4 = 0.4096 is the first accepted fraction.
        assert!((frac - 0.8f64.powi(4)).abs() < 1e-12, "{frac}");
        assert!(kl <= 0.01);
        // A step that never improves the surrogate is rejected.
        assert!(line_search(0.01, 0.8, 10, |f| (-f, 0.0)).is_none());
        // The KL bound binds even when the surrogate improves.
        assert!(line_search(0.01, 0.5, 3, |_| (1.0, 0.02)).is_none());
    }

    #[test]
    fn kl_of_identical_policies_is_zero_and_matches_the_formula() {
        let m = Tensor::from_slice(&[0.0f32, 1.0]).view([1, 2]);
        let ls = Tensor::from_slice(&[0.0f32, 0.5]);
        assert!(gaussian_kl(&m, &ls, &m, &ls).double_value(&[]).abs() < 1e-7);
        // KL(N(0,1) ‖ N(1, e²)) = 1 + (1 + 1)/(2e²) − ½ (one dimension).
        let m0 = Tensor::from_slice(&[0.0f32]).view([1, 1]);
        let m1 = Tensor::from_slice(&[1.0f32]).view([1, 1]);
        let want = 1.0 + 2.0 / (2.0 * 1f64.exp().powi(2)) - 0.5;
        let got = gaussian_kl(&m0, &Tensor::from_slice(&[0.0f32]), &m1, &Tensor::from_slice(&[1.0f32])).double_value(&[]);
        assert!((got - want).abs() < 1e-5, "{got} vs {want}");
        // Two dimensions, one unchanged: the mean over dimensions is half the one KL
        // (SB3-contrib's `.mean()`), not the sum the paper bounds.
        let m0 = Tensor::from_slice(&[0.0f32, 0.0]).view([1, 2]);
        let m1 = Tensor::from_slice(&[1.0f32, 0.0]).view([1, 2]);
        let (ls0, ls1) = (Tensor::from_slice(&[0.0f32, 0.3]), Tensor::from_slice(&[1.0f32, 0.3]));
        let got = gaussian_kl(&m0, &ls0, &m1, &ls1).double_value(&[]);
        assert!((got - want / 2.0).abs() < 1e-5, "{got} vs {}", want / 2.0);
    }

    /// Standard-normal numbers from a seeded host generator: libtorch's global generator
    /// is shared with the tests running in parallel, so it would not repeat.
    fn normal(rng: &mut SeededRng, shape: &[i64]) -> Tensor {
        let n: i64 = shape.iter().product();
        let v: Vec<f32> = (0..n).map(|_| rng.sample(rand_distr::StandardNormal)).collect();
        Tensor::from_slice(&v).view(shape)
    }

    /// A linear-Gaussian policy (no hidden layer) with seeded weights, on a seeded batch.
    fn linear_gaussian(od: i64, ad: usize, rng: &mut SeededRng) -> (ActorCritic, Flat, Tensor) {
        let ac = ActorCritic::new(tch::Device::Cpu, od, famjoco_sim::tasks::ActionSpace::Continuous { dim: ad }, &[], -0.3);
        let flat = Flat(FlatParams::new(ac.policy_params()));
        let n = flat.0.numel();
        let w = normal(rng, &[n]) * 0.3;
        // The log std (the last `ad` entries) at −0.3, the mean's weights random.
        let w = Tensor::cat(&[w.narrow(0, 0, n - ad as i64), Tensor::full([ad as i64], -0.3, (Kind::Float, tch::Device::Cpu))], 0);
        flat.set(&w);
        let obs = normal(rng, &[16, od]);
        (ac, flat, obs)
    }

    #[test]
    fn the_fisher_vector_product_is_the_analytic_fisher_of_a_linear_gaussian_policy() {
        let (od, ad) = (3i64, 2usize);
        let mut rng = SeededRng::seed_from_u64(5);
        let (ac, flat, obs) = linear_gaussian(od, ad, &mut rng);
        let out = ac.pi.forward(&obs);
        let old = tch::no_grad(|| ac.snapshot(&out));
        let kl = ac.mean_kl(&old, &out);
        let grad_kl = flat.grad(&kl, true);
        let v = normal(&mut rng, &[flat.0.numel()]);
        let fv = nets::to_vec(&flat.grad(&grad_kl.dot(&v), false));
        // Analytic: KL averaged over N samples and d dims. For the mean's weights W[k, j]
        // and bias b[k]: F = Σ_n x̃ x̃ᵀ / (N d σ_k²) with x̃ = (x, 1); for log σ_k: 2 / d.
        // Flat layout: W (row-major [ad, od]), b, log_std.
        let (n, d) = (16.0f64, ad as f64);
        let x: Vec<f32> = nets::to_vec(&obs);
        let sigma2: Vec<f64> = nets::to_vec(&old.1.as_ref().unwrap().exp()).iter().map(|s| (*s as f64).powi(2)).collect();
        let vv = nets::to_vec(&v);
        let (nw, nb) = (ad * od as usize, ad);
        let mut want = vec![0f64; vv.len()];
        for k in 0..ad {
            for r in 0..16 {
                let xt: Vec<f64> = (0..od as usize).map(|j| x[r * od as usize + j] as f64).chain([1.0]).collect();
                // (x̃ᵀ v_k) for this output's block of v.
                let vk: Vec<f64> = (0..od as usize).map(|j| vv[k * od as usize + j] as f64).chain([vv[nw + k] as f64]).collect();
                let dot: f64 = xt.iter().zip(&vk).map(|(a, b)| a * b).sum();
                for j in 0..od as usize {
                    want[k * od as usize + j] += xt[j] * dot / (n * d * sigma2[k]);
                }
                want[nw + k] += dot / (n * d * sigma2[k]);
            }
            want[nw + nb + k] = 2.0 / d * vv[nw + nb + k] as f64;
        }
        for (i, (a, b)) in fv.iter().zip(&want).enumerate() {
            assert!((*a as f64 - b).abs() < 1e-4 * (1.0 + b.abs()), "component {i}: FVP {a} vs analytic {b}");
        }
    }

    #[test]
    fn a_full_trpo_step_lands_on_the_trust_region_boundary() {
        // A small KL bound: the quadratic model is accurate, so the full natural step's
        // KL is ≈ δ (without damping: with it, the step solves (F + λI)s = g and lands
        // inside the boundary by ½λ|s|²); the line search then accepts a fraction of it
        // whose KL is at most δ.
        let mut rng = SeededRng::seed_from_u64(5);
        let (ac, flat, obs) = linear_gaussian(3, 2, &mut rng);
        let act = tch::no_grad(|| ac.pi.forward(&obs) + normal(&mut rng, &[16, 2]));
        let adv = normal(&mut rng, &[16, 1]);
        let c = Config { target_kl: 1e-4, cg_damping: 0.0, ..Config::default() };
        let st = policy_step(&c, &ac, &flat, &obs, &act, &adv, 1).unwrap();
        assert!((st.full_kl / 1e-4 - 1.0).abs() < 0.02, "KL at the full step {} vs δ = 1e-4", st.full_kl);
        assert!(st.accepted && st.kl <= 1e-4 && st.kl >= 0.8f64.powi(2) * 0.98e-4, "accepted KL {}", st.kl);
    }

    #[test]
    fn the_natural_step_solves_the_damped_fisher_system() {
        // With observations of very different scales the Fisher matrix is badly
        // conditioned, so the natural direction (F + λI)⁻¹g is far from the gradient g
        // itself: the default 15 iterations solve the 10-parameter system (cos 1 − 2e-7);
        // 5 iterations leave cos 0.99975, one (the gradient's direction) 0.946.
        let mut rng = SeededRng::seed_from_u64(11);
        let (ac, flat, obs) = linear_gaussian(3, 2, &mut rng);
        let obs = obs * Tensor::from_slice(&[4.0f32, 1.0, 0.1]).view([1, 3]);
        let act = tch::no_grad(|| ac.pi.forward(&obs) + normal(&mut rng, &[16, 2]));
        let adv = normal(&mut rng, &[16, 1]);
        let c = Config::default();
        let before = flat.get();
        let st = policy_step(&c, &ac, &flat, &obs, &act, &adv, 1).unwrap();
        assert!(st.accepted, "the step was accepted");
        let step = flat.get() - &before;
        // g and (F + λI)·step at the old policy.
        flat.set(&before);
        let out = ac.pi.forward(&obs);
        let (old, old_logp) = tch::no_grad(|| (ac.snapshot(&out), ac.log_prob(&out, &act)));
        let g = flat.grad(&((ac.log_prob(&out, &act) - old_logp).exp() * &adv).mean(Kind::Float), false);
        let grad_kl = flat.grad(&ac.mean_kl(&old, &out), true);
        let fs = flat.grad(&grad_kl.dot(&step), false) + &step * c.cg_damping;
        let cos = |a: &Tensor, b: &Tensor| a.dot(b).double_value(&[]) / (a.norm().double_value(&[]) * b.norm().double_value(&[]));
        // The system is hard: the gradient is not itself a solution's direction.
        let fg = flat.grad(&grad_kl.dot(&g), false) + &g * c.cg_damping;
        assert!(cos(&fg, &g) < 0.99, "ill-conditioned: cos((F + λI)g, g) = {}", cos(&fg, &g));
        assert!(cos(&fs, &g) > 0.99999, "(F + λI)·step is parallel to g: cos = {}", cos(&fs, &g));
    }

    #[test]
    fn the_summed_kl_form_with_scaled_bound_and_damping_takes_the_mean_forms_step() {
        let d = 3usize;
        let step_of = |c: &Config| {
            let mut rng = SeededRng::seed_from_u64(9);
            let (ac, flat, obs) = linear_gaussian(4, d, &mut rng);
            let act = tch::no_grad(|| ac.pi.forward(&obs) + normal(&mut rng, &[16, d as i64]));
            let adv = normal(&mut rng, &[16, 1]);
            let before = nets::to_vec(&flat.get());
            let st = policy_step(c, &ac, &flat, &obs, &act, &adv, 1).unwrap();
            let after = nets::to_vec(&flat.get());
            (before.iter().zip(&after).map(|(a, b)| b - a).collect::<Vec<f32>>(), st.kl)
        };
        let mean = Config { target_kl: 0.01, cg_damping: 0.1, ..Config::default() };
        let sum = Config { target_kl: 0.03, cg_damping: 0.3, kl_form: KlForm::Sum, ..Config::default() };
        let (a, kl_a) = step_of(&mean);
        let (b, kl_b) = step_of(&sum);
        assert!(a.iter().any(|x| x.abs() > 1e-4), "the step moved the policy");
        for (i, (x, y)) in a.iter().zip(&b).enumerate() {
            assert!((x - y).abs() < 1e-5 * (1.0 + x.abs()), "parameter {i}: {x} vs {y}");
        }
        // The same step, its KL reported in each form: summed = d × mean.
        assert!((kl_b / kl_a - d as f64).abs() < 1e-3, "{kl_b} vs {d} × {kl_a}");
        // With the same δ, the summed form's trust region is d times smaller.
        let tight = Config { kl_form: KlForm::Sum, ..mean.clone() };
        let (c, _) = step_of(&tight);
        let norm = |v: &[f32]| v.iter().map(|x| (x * x) as f64).sum::<f64>().sqrt();
        assert!(norm(&c) < 0.75 * norm(&a), "{} vs {}", norm(&c), norm(&a));
    }

    #[test]
    fn categorical_kl_matches_the_formula() {
        use crate::actor_critic::categorical_kl;
        // p = (0.5, 0.5), q = softmax(0, ln 3) = (0.25, 0.75):
        // KL = 0.5 ln 2 + 0.5 ln(2/3).
        let l0 = Tensor::from_slice(&[0.0f32, 0.0, 0.0, 0.0]).view([2, 2]);
        let l1 = Tensor::from_slice(&[0.0f32, 3f32.ln(), 0.0, 0.0]).view([2, 2]);
        let want = (0.5 * 2f64.ln() + 0.5 * (2.0f64 / 3.0).ln()) / 2.0;
        let got = categorical_kl(&l0, &l1).double_value(&[]);
        assert!((got - want).abs() < 1e-6, "{got} vs {want}");
        assert!(categorical_kl(&l1, &l1).double_value(&[]).abs() < 1e-7);
    }
}
