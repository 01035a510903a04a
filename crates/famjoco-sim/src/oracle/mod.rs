//! Model-based oracle controllers: proof that a point MDP is solvable.
//!
//! A family may only ship points that are solvable (methodology §8). An oracle is a controller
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

mod cartpole;
mod gait;
mod pendulum;

#[cfg(test)]
use cartpole::lqr_gain;
pub use cartpole::{cartpole_unsolvable, Cartpole, CartpoleParams};
pub use gait::Gait;
pub use pendulum::Pendulum;

use crate::evaluate::{episode, Actor};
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
                    explicit: env.integrator() == famjoco_family::KinematicsIntegrator::Euler,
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

/// Every episode starts its controller's clock with the episode.
impl Actor for Oracle {
    fn start(&mut self, _env: &Env) {
        self.reset();
    }
    fn act(&mut self, obs: &[f32], action: &mut [f32]) -> bool {
        Oracle::act(self, obs, action);
        true
    }
}

/// Run `episodes` episodes of `env` under its oracle.
pub fn run_oracle(env: &mut Env, episodes: usize) -> Result<Vec<EpisodeStats>, TaskError> {
    let mut oracle = Oracle::new(env)?;
    Ok(run_with(env, &mut oracle, episodes))
}

fn run_with(env: &mut Env, oracle: &mut Oracle, episodes: usize) -> Vec<EpisodeStats> {
    (0..episodes).map(|_| episode(env, oracle).expect("the oracle never stops early")).collect()
}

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
        // Under either integrator (Gym's explicit Euler: the oracle's model and the
        // first bound change with it).
        for (integrator, documented) in [(KinematicsIntegrator::SemiImplicitEuler, 51), (KinematicsIntegrator::Euler, EULER_FLAGGED)] {
            let mut f = Family::shipped("cartpole").unwrap();
            f.kinematics_integrator = integrator;
            let base = compile_base(&f).unwrap();
            let nominal = &f.points[f.special.nominal.as_ref().unwrap().id];
            let o = score_point(&f, &compile_point(&f, &base, nominal).unwrap(), ORACLE_EPISODES, 0).unwrap();
            assert_eq!(o.solved, ORACLE_EPISODES, "{}: {o:?}", integrator.name());
            assert!(o.unsolvable.is_none());
            // Every point the bounds call unsolvable fails under the oracle too (these
            // episodes end within a few steps, so all of them are cheap to check).
            let mut flagged = 0;
            for p in &f.points {
                let pm = compile_point(&f, &base, p).unwrap();
                let env = pm.env(&f, 0).unwrap();
                let Oracle::Cartpole(c) = Oracle::new(&env).unwrap() else { panic!("cartpole oracle") };
                assert_eq!(c.p.explicit, integrator == KinematicsIntegrator::Euler);
                if cartpole_unsolvable(&c.p).is_some() {
                    flagged += 1;
                    let o = score_point(&f, &pm, ORACLE_EPISODES, 0).unwrap();
                    assert_eq!(o.solved, 0, "{}: point {} flagged unsolvable but balanced: {o:?}", integrator.name(), p.id);
                    assert!(o.score < 0.05, "point {}: {o:?}", p.id);
                }
            }
            assert_eq!(flagged, documented, "{}: the documented count (docs/src/families.md, families/cartpole.toml)", integrator.name());
        }
    }

    /// Points `cartpole_unsolvable` flags under explicit Euler.
    const EULER_FLAGGED: usize = 51;

    #[test]
    fn unsolvability_bounds_by_hand() {
        // A 0.1 m pole on a 0.1 kg cart pushed with 50 N: one push turns the pole by
        // more than 12° whatever the start.
        let light = CartpoleParams { cart: 0.1, pole: 0.01, half_length: 0.05, g: 9.8, force: 50.0, dt: 0.02, explicit: false };
        assert!(cartpole_unsolvable(&light).unwrap() > THETA_BAND);
        // The classic cart-pole is not flagged.
        let classic = CartpoleParams { cart: 1.0, pole: 0.1, half_length: 0.5, g: 9.8, force: 10.0, dt: 0.02, explicit: false };
        assert!(cartpole_unsolvable(&classic).is_none());
    }

    use famjoco_family::KinematicsIntegrator;

    const THETA_BAND: f64 = crate::tasks::cartpole::THETA_LIMIT;

    #[test]
    fn lqr_gain_stabilizes_the_linearized_cartpole() {
        // Closed loop under the continuous LQR force: the state decays.
        let p = CartpoleParams { cart: 1.0, pole: 0.1, half_length: 0.5, g: 9.8, force: 10.0, dt: 0.02, explicit: false };
        let k = lqr_gain(&p, [1.0, 0.1, 10.0, 0.1], 0.1);
        let mut s = [0.1, 0.0, 0.05, 0.0];
        for _ in 0..1000 {
            let u = -(k.iter().zip(&s).map(|(k, x)| k * x).sum::<f64>());
            s = p.step(s, u);
        }
        assert!(s.iter().all(|x| x.abs() < 1e-3), "{s:?}");
    }
}
