//! The pendulum's oracle: energy pumping (torque along θ̇ in proportion to the energy
//! missing to the upright state) into a PD catch near the top, with gains from the
//! linearized pendulum. Swings up every point of `pendulum` and `pendulum5`.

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
    pub(super) fn torque(&self, obs: &[f32]) -> f64 {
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
