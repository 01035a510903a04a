//! The cart-pole's oracle: LQR on the linearized classic equations (discretized as the
//! task steps), applied as bang-bang (the sign of the LQR force picks push right /
//! left), refined by a short exhaustive look-ahead over both actions on the classic
//! equations; and the proof that some points are beyond any controller
//! ([`cartpole_unsolvable`]).

use crate::tasks::ActionSpace;

/// The classic cart-pole's physical parameters.
#[derive(Debug, Clone, Copy)]
pub struct CartpoleParams {
    pub cart: f64,
    pub pole: f64,
    /// The pole's half-length (the classic's `length`).
    pub half_length: f64,
    pub g: f64,
    /// Force of a full push (N).
    pub force: f64,
    /// Control step (s).
    pub dt: f64,
    /// Explicit Euler (Gym's default `kinematics_integrator = "euler"`): positions move
    /// with the velocities from before the step.
    pub explicit: bool,
}

impl CartpoleParams {
    /// One step of the classic equations under force `f`, semi-implicit or explicit
    /// Euler as the task integrates.
    pub fn step(&self, s: [f64; 4], f: f64) -> [f64; 4] {
        let [x, xd, th, thd] = s;
        let mt = self.cart + self.pole;
        let pml = self.pole * self.half_length;
        let (sin, cos) = th.sin_cos();
        let temp = (f + pml * thd * thd * sin) / mt;
        let tha = (self.g * sin - cos * temp) / (self.half_length * (4.0 / 3.0 - self.pole * cos * cos / mt));
        let xa = temp - pml * tha * cos / mt;
        let (xd1, thd1) = (xd + self.dt * xa, thd + self.dt * tha);
        if self.explicit {
            return [x + self.dt * xd, xd1, th + self.dt * thd, thd1];
        }
        [x + self.dt * xd1, xd1, th + self.dt * thd1, thd1]
    }
}

fn fallen(s: &[f64; 4]) -> bool {
    !(s[0].abs() <= crate::tasks::cartpole::X_LIMIT && s[2].abs() <= crate::tasks::cartpole::THETA_LIMIT)
}

/// Bang-bang LQR with a look-ahead.
pub struct Cartpole {
    pub(super) p: CartpoleParams,
    k: [f64; 4],
    discrete: bool,
}

/// Look-ahead depth in control steps (2^depth action sequences per step).
const LOOKAHEAD: u32 = 6;

impl Cartpole {
    pub fn new(p: CartpoleParams, space: ActionSpace) -> Cartpole {
        let k = lqr_gain(&p, [1.0, 0.1, 10.0, 0.1], 0.1);
        Cartpole { p, k, discrete: matches!(space, ActionSpace::Discrete { .. }) }
    }

    /// The bang-bang LQR's choice: push right when the LQR force is positive.
    fn push(&self, s: &[f64; 4]) -> bool {
        -(self.k.iter().zip(s).map(|(k, x)| k * x).sum::<f64>()) > 0.0
    }

    /// The most steps any action sequence survives from `s`: every sequence searched to
    /// `depth`, then the bang-bang LQR rolled on for `2·LOOKAHEAD` steps.
    fn survival(&self, s: [f64; 4], depth: u32) -> u32 {
        if fallen(&s) {
            return 0;
        }
        if depth == 0 {
            let mut z = s;
            for k in 0..2 * LOOKAHEAD {
                z = self.p.step(z, if self.push(&z) { self.p.force } else { -self.p.force });
                if fallen(&z) {
                    return k;
                }
            }
            return 2 * LOOKAHEAD;
        }
        1 + [self.p.force, -self.p.force].into_iter().map(|f| self.survival(self.p.step(s, f), depth - 1)).max().unwrap_or(0)
    }

    /// 1 = push right, 0 = push left (discrete); ±1 continuous.
    pub(super) fn act(&self, obs: &[f32]) -> f64 {
        let s = [obs[0] as f64, obs[1] as f64, obs[2] as f64, obs[3] as f64];
        // The LQR's choice, unless the look-ahead finds that it falls sooner than the other.
        let right = self.survival(self.p.step(s, self.p.force), LOOKAHEAD - 1);
        let left = self.survival(self.p.step(s, -self.p.force), LOOKAHEAD - 1);
        let go_right = if right == left { self.push(&s) } else { right > left };
        match (self.discrete, go_right) {
            (true, true) => 1.0,
            (true, false) => 0.0,
            (false, true) => 1.0,
            (false, false) => -1.0,
        }
    }
}

/// The discrete-time LQR gain of the linearized cart-pole (force per unit state),
/// with state cost diag(q) and control cost r / F² (F the full push).
pub(super) fn lqr_gain(p: &CartpoleParams, q: [f64; 4], r: f64) -> [f64; 4] {
    let mt = p.cart + p.pole;
    let c = 4.0 / 3.0 - p.pole / mt;
    let l = p.half_length;
    // Continuous: ẍ = a_xθ θ + b_x F, θ̈ = a_θθ θ + b_θ F.
    let a_tt = p.g / (l * c);
    let a_xt = -(p.pole * l / mt) * a_tt;
    let b_t = -1.0 / (l * c * mt);
    let b_x = 1.0 / mt - (p.pole * l / mt) * b_t;
    let dt = p.dt;
    // Semi-implicit Euler: v' = v + dt·acc, pos' = pos + dt·v'; explicit: pos' = pos + dt·v.
    let e = if p.explicit { 0.0 } else { 1.0 };
    let mut a = [[0.0; 4]; 4];
    a[0] = [1.0, dt, e * dt * dt * a_xt, 0.0];
    a[1] = [0.0, 1.0, dt * a_xt, 0.0];
    a[2] = [0.0, 0.0, 1.0 + e * dt * dt * a_tt, dt];
    a[3] = [0.0, 0.0, dt * a_tt, 1.0];
    let b = [e * dt * dt * b_x, dt * b_x, e * dt * dt * b_t, dt * b_t];
    let r = r / (p.force * p.force);
    let mut pm = [[0.0; 4]; 4];
    for (i, qi) in q.iter().enumerate() {
        pm[i][i] = *qi;
    }
    type M4 = [[f64; 4]; 4];
    let mul = |x: &M4, y: &M4| -> M4 { std::array::from_fn(|i| std::array::from_fn(|j| (0..4).map(|n| x[i][n] * y[n][j]).sum())) };
    let tr = |x: &M4| -> M4 { std::array::from_fn(|i| std::array::from_fn(|j| x[j][i])) };
    let at = tr(&a);
    let mut k = [0.0; 4];
    // Riccati iteration P ← Q + AᵀPA − AᵀPb·K, K = bᵀPA / (r + bᵀPb), to convergence.
    for _ in 0..20_000 {
        let pb: [f64; 4] = std::array::from_fn(|i| (0..4).map(|j| pm[i][j] * b[j]).sum());
        let s = r + (0..4).map(|i| b[i] * pb[i]).sum::<f64>();
        let pa = mul(&pm, &a);
        let kn: [f64; 4] = std::array::from_fn(|j| (0..4).map(|i| b[i] * pa[i][j]).sum::<f64>() / s);
        let atpa = mul(&at, &pa);
        let atpb: [f64; 4] = std::array::from_fn(|i| (0..4).map(|n| at[i][n] * pb[n]).sum());
        let next: M4 = std::array::from_fn(|i| std::array::from_fn(|j| (if i == j { q[i] } else { 0.0 }) + atpa[i][j] - atpb[i] * kn[j]));
        let diff = (0..16).map(|n| (next[n / 4][n % 4] - pm[n / 4][n % 4]).abs()).fold(0.0, f64::max);
        let size = (0..16).map(|n| next[n / 4][n % 4].abs()).fold(0.0, f64::max);
        pm = next;
        k = kn;
        if diff <= 1e-12 * (1.0 + size) {
            break;
        }
    }
    k
}

/// Whether no controller can keep the pole within ±12° on this point (discrete
/// actions: full pushes only, so every step changes θ̇ by a large amount on a light,
/// short pole). Two sufficient conditions, each from the classic equations with every
/// term bounded over a set of states:
///
/// 1. *It falls at the first step* (semi-implicit) *or the second* (explicit Euler).
///    From any start state (|θ|, |θ̇| ≤ 0.05) one push changes θ̇ by at least
///    k₀ = dt·min|θ̈| over that set. Semi-implicit, θ₁ = θ₀ + dt·θ̇₁, so
///    |θ₁| ≥ dt·(k₀ − 0.05) − 0.05. Explicit, θ₁ = θ₀ + dt·θ̇₀ stays within
///    0.05·(1 + dt) (inside the band) and θ₂ = θ₀ + 2dt·θ̇₀ + dt²·θ̈₀, so
///    |θ₂| ≥ dt·k₀ − 0.05·(1 + 2dt). When the bound exceeds 12°, every episode ends
///    there.
/// 2. *It cannot stay for three steps.* If θ stays in the band |θ| ≤ b for three
///    consecutive states, the two velocities that moved it between them (the new ones
///    semi-implicit, the old ones explicit) satisfy |θ̇| ≤ w = 2b/dt, so one step
///    changes θ̇ by at most 2w; but a push changes it by at least k = dt·min|θ̈| over
///    |θ| ≤ b, |θ̇| ≤ w. When k > 2w the pole leaves within three steps — under either
///    integrator.
///
/// with min|θ̈| ≥ (F cos θ_max / m_t − g sin θ_max − m l θ̇_max² sin θ_max / m_t) / (4l/3).
/// Returns the first step's bound |θ₁| (rad) or the kick k (rad/s) that proves it.
pub fn cartpole_unsolvable(p: &CartpoleParams) -> Option<f64> {
    let mt = p.cart + p.pole;
    let l = p.half_length;
    let min_acc = |th: f64, thd: f64| (p.force * th.cos() / mt - p.g * th.sin() - p.pole * l * thd * thd * th.sin() / mt) / (4.0 * l / 3.0);
    let b = crate::tasks::cartpole::THETA_LIMIT;
    let start = 0.05;
    let k0 = p.dt * min_acc(start, start);
    let first = if p.explicit { p.dt * k0 - start * (1.0 + 2.0 * p.dt) } else { p.dt * (k0 - start) - start };
    if first > b {
        return Some(first);
    }
    let w = 2.0 * b / p.dt;
    let kick = p.dt * min_acc(b, w);
    (kick > 2.0 * w).then_some(kick)
}
