//! The swimmer's and half-cheetah's oracle: an open-loop travelling-wave gait (their
//! goal is to move forward; the gait shows that forward motion is reachable on every
//! point).

/// An open-loop travelling wave: joint k gets amp[k]·sin(2π f t + phase[k]).
pub struct Gait {
    dt: f64,
    freq: f64,
    amp: Vec<f64>,
    phase: Vec<f64>,
    pub(super) t: usize,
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
    pub(super) fn act(&mut self, action: &mut [f32]) {
        let t = self.t as f64 * self.dt;
        for (k, a) in action.iter_mut().enumerate() {
            *a = (self.amp[k] * (2.0 * std::f64::consts::PI * self.freq * t + self.phase[k]).sin()) as f32;
        }
        self.t += 1;
    }
}
