//! Model-based oracle controllers: proof that a point MDP is solvable.
//!
//! A family may only ship points that are solvable (SPEC). An oracle is a controller
//! written for the task from the compiled model's own physical parameters (masses,
//! lengths, gravity, actuator limits), not learned: where it reaches the task's goal
//! on a point, the point is solvable; its score is a reference for what is reachable.
//!
//! - pendulum: energy pumping (torque along θ̇ in proportion to the energy missing to
//!   the upright state) into a PD catch near the top, with gains from the linearized
//!   pendulum. Swings up every point of `pendulum` and `pendulum5`.
//! - cartpole: LQR on the linearized classic equations (discretized as the task
//!   steps), applied as bang-bang (the sign of the LQR force picks push right / left),
//!   refined by a short exhaustive look-ahead over both actions on the classic
//!   equations. Some points are beyond any controller: see [`cartpole_unsolvable`].
//! - swimmer, half_cheetah: an open-loop travelling-wave gait (their goal is to move
//!   forward; the gait shows that forward motion is reachable on every point).

use crate::mujoco::Obj;
use crate::tasks::{ActionSpace, Env, EpisodeStats, TaskError};
use famjoco_family::TaskKind;

/// A controller for one point's environment.
pub enum Oracle {
    Pendulum(Pendulum),
    Cartpole(Cartpole),
    Gait(Gait),
}

impl Oracle {
    /// The oracle for `env`'s task, with the parameters of `env`'s compiled model.
    pub fn new(env: &Env) -> Result<Oracle, TaskError> {
        let m = env.data().model();
        let missing = |what: &str| TaskError { task: env.kind().name(), msg: format!("the oracle needs {what}") };
        let body_mass = |name: &str| m.id(Obj::Body, name).map(|b| m.body_mass()[b]).ok_or_else(|| missing(&format!("a body `{name}`")));
        let half_length =
            |name: &str| m.id(Obj::Geom, name).map(|g| m.geom_size()[3 * g + 1]).ok_or_else(|| missing(&format!("a geom `{name}`")));
        let g = -m.gravity()[2];
        let high = env.action_bounds().1;
        match env.kind() {
            TaskKind::Pendulum => {
                let (mass, l) = (body_mass("pole")?, 2.0 * half_length("pole")?);
                Ok(Oracle::Pendulum(Pendulum::new(mass, l, g, high[0])))
            }
            TaskKind::Cartpole | TaskKind::CartpoleContinuous => {
                let force = m.actuator_gear()[0] * high[0];
                let p = CartpoleParams {
                    cart: body_mass("cart")?,
                    pole: body_mass("pole")?,
                    half_length: half_length("pole")?,
                    g,
                    force,
                    dt: m.timestep() * env.frame_skip() as f64,
                };
                Ok(Oracle::Cartpole(Cartpole::new(p, env.action_space())))
            }
            TaskKind::Swimmer => Ok(Oracle::Gait(Gait::swimmer(m.timestep() * env.frame_skip() as f64))),
            TaskKind::HalfCheetah => Ok(Oracle::Gait(Gait::half_cheetah(m.timestep() * env.frame_skip() as f64))),
            TaskKind::External => Err(missing("a simulated task")),
        }
    }

    /// Start of an episode.
    pub fn reset(&mut self) {
        if let Oracle::Gait(g) = self {
            g.t = 0;
        }
    }

    /// The action for an observation.
    pub fn act(&mut self, obs: &[f32], action: &mut [f32]) {
        match self {
            Oracle::Pendulum(p) => action[0] = p.torque(obs) as f32,
            Oracle::Cartpole(c) => action[0] = c.act(obs) as f32,
            Oracle::Gait(g) => g.act(action),
        }
    }
}

/// Run `episodes` episodes of `env` under its oracle.
pub fn run_oracle(env: &mut Env, episodes: usize) -> Result<Vec<EpisodeStats>, TaskError> {
    let mut oracle = Oracle::new(env)?;
    Ok(run_with(env, &mut oracle, episodes))
}

fn run_with(env: &mut Env, oracle: &mut Oracle, episodes: usize) -> Vec<EpisodeStats> {
    let mut obs = vec![0.0f32; env.obs_dim()];
    let mut act = vec![0.0f32; env.act_dim()];
    let mut out = Vec::with_capacity(episodes);
    for _ in 0..episodes {
        env.reset(&mut obs);
        oracle.reset();
        loop {
            oracle.act(&obs, &mut act);
            let s = env.step(&act, &mut obs);
            if s.terminated || s.truncated {
                break;
            }
        }
        out.push(env.episode());
    }
    out
}

// ---------------------------------------------------------------------------------
// Pendulum
// ---------------------------------------------------------------------------------

/// Energy pumping into a PD catch, for a uniform pole of mass m and length l.
pub struct Pendulum {
    /// m l² / 3: inertia about the hinge.
    inertia: f64,
    /// m g l / 2: the potential energy from horizontal to upright.
    e_scale: f64,
    /// 3 g / (2 l): θ̈ = ω² sin θ + u / I.
    w2: f64,
    u_max: f64,
}

/// Half-width (rad) of the catch region around upright.
const CATCH: f64 = 0.6;
/// Gain of the energy pump: full torque while the missing energy exceeds 1/κ of m g l / 2.
const PUMP_GAIN: f64 = 2.0;

impl Pendulum {
    pub fn new(mass: f64, length: f64, g: f64, u_max: f64) -> Pendulum {
        Pendulum { inertia: mass * length * length / 3.0, e_scale: mass * g * length / 2.0, w2: 1.5 * g / length, u_max }
    }
    fn torque(&self, obs: &[f32]) -> f64 {
        let th = (obs[1] as f64).atan2(obs[0] as f64);
        let thd = obs[2] as f64;
        let u = if th.abs() < CATCH {
            // PD on the linearized pendulum, both closed-loop poles at −wc (critically
            // damped); wc at least twice the natural frequency, at most what one control
            // step of 0.05 s resolves.
            let wc = (2.0 * self.w2.sqrt()).clamp(3.0, 8.0);
            -self.inertia * ((self.w2 + wc * wc) * th + 2.0 * wc * thd)
        } else {
            // Energy 0 = upright at rest; push along θ̇ while energy is missing, against
            // it when there is too much.
            let e = 0.5 * self.inertia * thd * thd + self.e_scale * (th.cos() - 1.0);
            let dir = if thd >= 0.0 { 1.0 } else { -1.0 };
            self.u_max * (PUMP_GAIN * -e / self.e_scale).clamp(-1.0, 1.0) * dir
        };
        u.clamp(-self.u_max, self.u_max)
    }
}

// ---------------------------------------------------------------------------------
// Cart-pole
// ---------------------------------------------------------------------------------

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
}

impl CartpoleParams {
    /// One semi-implicit Euler step of the classic equations under force `f`.
    pub fn step(&self, s: [f64; 4], f: f64) -> [f64; 4] {
        let [x, xd, th, thd] = s;
        let mt = self.cart + self.pole;
        let pml = self.pole * self.half_length;
        let (sin, cos) = th.sin_cos();
        let temp = (f + pml * thd * thd * sin) / mt;
        let tha = (self.g * sin - cos * temp) / (self.half_length * (4.0 / 3.0 - self.pole * cos * cos / mt));
        let xa = temp - pml * tha * cos / mt;
        let xd = xd + self.dt * xa;
        let thd = thd + self.dt * tha;
        [x + self.dt * xd, xd, th + self.dt * thd, thd]
    }
}

fn fallen(s: &[f64; 4]) -> bool {
    !(s[0].abs() <= crate::tasks::cartpole::X_LIMIT && s[2].abs() <= crate::tasks::cartpole::THETA_LIMIT)
}

/// Bang-bang LQR with a look-ahead.
pub struct Cartpole {
    p: CartpoleParams,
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
    fn act(&self, obs: &[f32]) -> f64 {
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
fn lqr_gain(p: &CartpoleParams, q: [f64; 4], r: f64) -> [f64; 4] {
    let mt = p.cart + p.pole;
    let c = 4.0 / 3.0 - p.pole / mt;
    let l = p.half_length;
    // Continuous: ẍ = a_xθ θ + b_x F, θ̈ = a_θθ θ + b_θ F.
    let a_tt = p.g / (l * c);
    let a_xt = -(p.pole * l / mt) * a_tt;
    let b_t = -1.0 / (l * c * mt);
    let b_x = 1.0 / mt - (p.pole * l / mt) * b_t;
    let dt = p.dt;
    // Semi-implicit Euler: v' = v + dt·acc, pos' = pos + dt·v'.
    let mut a = [[0.0; 4]; 4];
    a[0] = [1.0, dt, dt * dt * a_xt, 0.0];
    a[1] = [0.0, 1.0, dt * a_xt, 0.0];
    a[2] = [0.0, 0.0, 1.0 + dt * dt * a_tt, dt];
    a[3] = [0.0, 0.0, dt * a_tt, 1.0];
    let b = [dt * dt * b_x, dt * b_x, dt * dt * b_t, dt * b_t];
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
/// 1. *It falls at the first step.* From any start state (|θ|, |θ̇| ≤ 0.05) one push
///    changes θ̇ by at least k₀ = dt·min|θ̈| over that set, so |θ₁| ≥ dt·(k₀ − 0.05) − 0.05;
///    when this exceeds 12°, every episode ends after one step.
/// 2. *It cannot stay for three steps.* If θ stays in the band |θ| ≤ b for three
///    consecutive states, the two velocities between them satisfy |θ̇| ≤ w = 2b/dt, so
///    one step changes θ̇ by at most 2w; but a push changes it by at least
///    k = dt·min|θ̈| over |θ| ≤ b, |θ̇| ≤ w. When k > 2w the pole leaves within three steps.
///
/// with min|θ̈| ≥ (F cos θ_max / m_t − g sin θ_max − m l θ̇_max² sin θ_max / m_t) / (4l/3).
/// Returns the first step's bound |θ₁| (rad) or the kick k (rad/s) that proves it.
pub fn cartpole_unsolvable(p: &CartpoleParams) -> Option<f64> {
    let mt = p.cart + p.pole;
    let l = p.half_length;
    let min_acc = |th: f64, thd: f64| (p.force * th.cos() / mt - p.g * th.sin() - p.pole * l * thd * thd * th.sin() / mt) / (4.0 * l / 3.0);
    let b = crate::tasks::cartpole::THETA_LIMIT;
    let start = 0.05;
    let first = p.dt * (p.dt * min_acc(start, start) - start) - start;
    if first > b {
        return Some(first);
    }
    let w = 2.0 * b / p.dt;
    let kick = p.dt * min_acc(b, w);
    (kick > 2.0 * w).then_some(kick)
}

// ---------------------------------------------------------------------------------
// Gaits
// ---------------------------------------------------------------------------------

/// An open-loop travelling wave: joint k gets amp[k]·sin(2π f t + phase[k]).
pub struct Gait {
    dt: f64,
    freq: f64,
    amp: Vec<f64>,
    phase: Vec<f64>,
    t: usize,
}

impl Gait {
    // The two gaits' parameters come from a random search over frequency, amplitudes
    // and phases (swimmer: 150 draws, the worst distance over all five points;
    // half-cheetah: 400 draws on 8 spread points, then a local search over the 29
    // points where that gait fell short, two seeds each, until every one ran forward),
    // rounded to two digits. They prove reachability, not optimality.

    /// Swimmer: a slow wave along the two joints (0.28 Hz).
    pub fn swimmer(dt: f64) -> Gait {
        Gait::new(dt, 0.284, vec![0.79, 0.36], vec![2.55, 1.69])
    }
    /// Half-cheetah: a 3.9 Hz gait, every joint at its own phase.
    pub fn half_cheetah(dt: f64) -> Gait {
        Gait::new(dt, 3.934, vec![0.9, 0.91, 0.85, 0.47, 0.84, 0.4], vec![2.6, 3.95, 2.36, 6.5, 4.57, 2.43])
    }
    /// A gait of frequency `freq` (Hz), amplitudes and phases per joint.
    pub fn new(dt: f64, freq: f64, amp: Vec<f64>, phase: Vec<f64>) -> Gait {
        Gait { dt, freq, amp, phase, t: 0 }
    }
    fn act(&mut self, action: &mut [f32]) {
        let t = self.t as f64 * self.dt;
        for (k, a) in action.iter_mut().enumerate() {
            *a = (self.amp[k] * (2.0 * std::f64::consts::PI * self.freq * t + self.phase[k]).sin()) as f32;
        }
        self.t += 1;
    }
}

// ---------------------------------------------------------------------------------
// Scores
// ---------------------------------------------------------------------------------

/// Did an episode reach the task's goal? pendulum: swung up and held to the end;
/// cartpole: balanced for the whole episode; swimmer: reached the goal distance;
/// half_cheetah: moved forward.
pub fn goal_reached(kind: TaskKind, ep: &EpisodeStats) -> bool {
    let m = |k: &str| ep.metric(k).unwrap_or(f64::NAN);
    match kind {
        TaskKind::Pendulum => m("swing_up_steps") < ep.steps as f64,
        TaskKind::Cartpole | TaskKind::CartpoleContinuous => m("balanced_fraction") >= 1.0,
        TaskKind::Swimmer => m("goal_steps") < ep.steps as f64,
        TaskKind::HalfCheetah => m("forward_velocity") > 0.0,
        TaskKind::External => false,
    }
}

/// The oracle on one point.
#[derive(Debug, Clone, serde::Serialize)]
pub struct OracleScore {
    /// The family's normalized score, averaged over the episodes.
    pub score: f64,
    /// Episodes that reached the goal, of `episodes`.
    pub solved: usize,
    pub episodes: usize,
    /// For a cart-pole point no controller can balance: the bound that proves it
    /// ([`cartpole_unsolvable`], rad/s of θ̇ change per step).
    pub unsolvable: Option<f64>,
}

impl OracleScore {
    /// "0.163", "0.163 (2/3 solved)", "0.021 (unsolvable)".
    pub fn label(&self) -> String {
        match (self.unsolvable, self.solved == self.episodes) {
            (Some(_), _) => format!("{:.3} (unsolvable)", self.score),
            (None, true) => format!("{:.3}", self.score),
            (None, false) => format!("{:.3} ({}/{} solved)", self.score, self.solved, self.episodes),
        }
    }
}

/// Episodes per point for the oracle column of `famjoco points` (and its tests).
pub const ORACLE_EPISODES: usize = 3;

/// Run the oracle for `episodes` episodes (seed `seed`) on a compiled point.
pub fn score_point(
    family: &famjoco_family::Family,
    pm: &crate::point_model::PointModel,
    episodes: usize,
    seed: u64,
) -> Result<OracleScore, TaskError> {
    let mut env = pm.env(family, seed)?;
    let mut oracle = Oracle::new(&env)?;
    let eps = run_with(&mut env, &mut oracle, episodes);
    let ev = crate::evaluate::summarize(family, &eps);
    let unsolvable = match (&oracle, env.action_space()) {
        (Oracle::Cartpole(c), ActionSpace::Discrete { .. }) => cartpole_unsolvable(&c.p),
        _ => None,
    };
    Ok(OracleScore { score: ev.score, solved: eps.iter().filter(|e| goal_reached(family.task, e)).count(), episodes, unsolvable })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::point_model::{compile_base, compile_point};
    use famjoco_family::Family;

    fn scores(name: &str, ids: impl Iterator<Item = usize>) -> Vec<(usize, OracleScore)> {
        let f = Family::shipped(name).unwrap();
        let base = compile_base(&f).unwrap();
        ids.map(|id| {
            let pm = compile_point(&f, &base, &f.points[id]).unwrap();
            (id, score_point(&f, &pm, ORACLE_EPISODES, 0).unwrap())
        })
        .collect()
    }

    #[test]
    fn the_oracle_swings_up_every_pendulum_point_and_the_points_differ() {
        for (name, n) in [("pendulum", 180), ("pendulum5", 5)] {
            let s = scores(name, 0..n);
            for (id, o) in &s {
                assert_eq!(o.solved, o.episodes, "{name} point {id}: {o:?}");
            }
            let (lo, hi) = s.iter().fold((1.0f64, 0.0f64), |(a, b), (_, o)| (a.min(o.score), b.max(o.score)));
            assert!(hi - lo > 0.03, "{name}: oracle scores {lo}..{hi} should spread");
        }
    }

    #[test]
    fn the_oracle_balances_the_nominal_cartpole_and_never_a_provably_unsolvable_one() {
        let f = Family::shipped("cartpole").unwrap();
        let nominal = f.special.nominal.as_ref().unwrap().id;
        let s = scores("cartpole", [nominal].into_iter());
        assert_eq!(s[0].1.solved, ORACLE_EPISODES, "{:?}", s[0]);
        assert!(s[0].1.unsolvable.is_none());
        // Every point the bounds call unsolvable fails under the oracle too (these
        // episodes end within a few steps, so all of them are cheap to check).
        let base = compile_base(&f).unwrap();
        let mut flagged = 0;
        for p in &f.points {
            let pm = compile_point(&f, &base, p).unwrap();
            let env = pm.env(&f, 0).unwrap();
            let Oracle::Cartpole(c) = Oracle::new(&env).unwrap() else { panic!("cartpole oracle") };
            if cartpole_unsolvable(&c.p).is_some() {
                flagged += 1;
                let o = score_point(&f, &pm, ORACLE_EPISODES, 0).unwrap();
                assert_eq!(o.solved, 0, "point {} flagged unsolvable but balanced: {o:?}", p.id);
                assert!(o.score < 0.05, "point {}: {o:?}", p.id);
            }
        }
        assert_eq!(flagged, 51, "the documented count (README, families/cartpole.toml)");
    }

    #[test]
    fn unsolvability_bounds_by_hand() {
        // A 0.1 m pole on a 0.1 kg cart pushed with 50 N: one push turns the pole by
        // more than 12° whatever the start.
        let light = CartpoleParams { cart: 0.1, pole: 0.01, half_length: 0.05, g: 9.8, force: 50.0, dt: 0.02 };
        assert!(cartpole_unsolvable(&light).unwrap() > THETA_BAND);
        // The classic cart-pole is not flagged.
        let classic = CartpoleParams { cart: 1.0, pole: 0.1, half_length: 0.5, g: 9.8, force: 10.0, dt: 0.02 };
        assert!(cartpole_unsolvable(&classic).is_none());
    }

    const THETA_BAND: f64 = crate::tasks::cartpole::THETA_LIMIT;

    #[test]
    fn lqr_gain_stabilizes_the_linearized_cartpole() {
        // Closed loop under the continuous LQR force: the state decays.
        let p = CartpoleParams { cart: 1.0, pole: 0.1, half_length: 0.5, g: 9.8, force: 10.0, dt: 0.02 };
        let k = lqr_gain(&p, [1.0, 0.1, 10.0, 0.1], 0.1);
        let mut s = [0.1, 0.0, 0.05, 0.0];
        for _ in 0..1000 {
            let u = -(k.iter().zip(&s).map(|(k, x)| k * x).sum::<f64>());
            s = p.step(s, u);
        }
        assert!(s.iter().all(|x| x.abs() < 1e-3), "{s:?}");
    }
}
