//! Compile every point of every shipped family and check, field by field and
//! independently of `point_model::verify`, that the compiled model carries the context
//! and that what the context does not name is unchanged from the base model.
use famjoco::family::Family;
use famjoco::mujoco::{load_xml, Model, Obj};
use famjoco::point_model::{compile_base, mjcf_for};
use std::f64::consts::PI;

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * (1.0 + a.abs().max(b.abs()))
}

fn body(m: &Model, n: &str) -> usize {
    m.id(Obj::Body, n).unwrap()
}
fn geom(m: &Model, n: &str) -> usize {
    m.id(Obj::Geom, n).unwrap()
}

/// Mass of a density-1000 capsule of radius r and length l (MuJoCo's formula).
fn capsule_mass(r: f64, l: f64) -> f64 {
    1000.0 * (PI * r * r * l + 4.0 / 3.0 * PI * r * r * r)
}

fn each_point(name: &str, mut check: impl FnMut(&Model, &Model, &[f64])) {
    let f = Family::shipped(name).unwrap();
    let base = compile_base(&f).unwrap();
    for p in &f.points {
        let xml = mjcf_for(&f, &p.context).unwrap();
        let m = load_xml(&xml).unwrap_or_else(|e| panic!("{name} point {}: {e}", p.id));
        check(&base, &m, &p.context);
        // The library's own verification must agree.
        famjoco::point_model::compile_point(&f, &base, p).unwrap();
    }
}

#[test]
fn pendulum_every_point() {
    for fam in ["pendulum", "pendulum5"] {
        let mut n = 0;
        each_point(fam, |base, m, c| {
            let (mass, len) = (c[0], c[1]);
            let g = if fam == "pendulum" { c[2] } else { 10.0 };
            assert_eq!(m.gravity(), [0.0, 0.0, -g]);
            assert!(close(m.body_mass()[body(m, "pole")], mass));
            assert!(close(2.0 * m.geom_size()[3 * geom(m, "pole") + 1], len));
            assert_eq!(m.geom_size()[3 * geom(m, "pole")], base.geom_size()[3 * geom(base, "pole")]);
            assert_eq!(m.actuator_gear()[0], 1.0);
            // The derived limits: 2·max(1, m l²) N·m and 8·max(1, √((g/10)/l)) rad/s.
            let torque = 2.0 * (mass * len * len).max(1.0);
            assert!(close(m.actuator_ctrlrange()[1], torque) && close(m.actuator_ctrlrange()[0], -torque));
            let speed = m.numeric(m.id(Obj::Numeric, "max_speed").unwrap())[0];
            assert!(close(speed, 8.0 * ((g / 10.0) / len).sqrt().max(1.0)), "max_speed {speed}");
            // A uniform thin rod about its end: I = m l^2 / 3 (+ the cylinder's m r²/4).
            let iy = m.body_inertia()[3 * body(m, "pole") + 1];
            let com = len / 2.0;
            assert!(((iy + mass * com * com) / (mass * len * len / 3.0) - 1.0).abs() < 1e-3);
            n += 1;
        });
        assert!(n == 180 || n == 5);
    }
}

#[test]
fn half_cheetah_every_point() {
    let mut n = 0;
    each_point("half_cheetah", |base, m, c| {
        let (g, torso, mu) = (c[0], c[1], c[2]);
        assert_eq!(m.gravity(), [0.0, 0.0, g]);
        assert!(close(m.body_mass()[body(m, "torso")], torso));
        for gi in 0..m.ngeom() {
            assert_eq!(m.geom_friction()[3 * gi], mu, "geom {gi}");
            assert_eq!(m.geom_friction()[3 * gi + 1], 0.1);
            assert_eq!(&m.geom_size()[3 * gi..3 * gi + 3], &base.geom_size()[3 * gi..3 * gi + 3]);
        }
        for b in ["bthigh", "bshin", "bfoot", "fthigh", "fshin", "ffoot"] {
            assert_eq!(m.body_mass()[body(m, b)], base.body_mass()[body(base, b)], "{b}");
        }
        // The torso's inertia scales with its mass (same geometry).
        let t = body(m, "torso");
        let ratio = torso / base.body_mass()[t];
        for k in 0..3 {
            assert!(close(m.body_inertia()[3 * t + k], base.body_inertia()[3 * t + k] * ratio));
        }
        assert_eq!(m.actuator_gear().iter().step_by(6).copied().collect::<Vec<_>>(), vec![120., 90., 60., 120., 60., 30.]);
        n += 1;
    });
    assert_eq!(n, 120);
}

#[test]
fn cartpole_every_point() {
    let mut n = 0;
    each_point("cartpole", |base, m, c| {
        let (half, cart, pole, force, g) = (c[0], c[1], c[2], c[3], c[4]);
        assert_eq!(m.gravity(), [0.0, 0.0, -g]);
        assert!(close(m.geom_size()[3 * geom(m, "pole") + 1], half), "capsule half-length = CartPole length");
        assert!(close(m.body_mass()[body(m, "cart")], cart));
        assert!(close(m.body_mass()[body(m, "pole")], pole));
        assert_eq!(m.actuator_gear()[0], force);
        assert_eq!(
            m.geom_size()[3 * geom(m, "cart")..3 * geom(m, "cart") + 3],
            base.geom_size()[3 * geom(base, "cart")..3 * geom(base, "cart") + 3]
        );
        assert_eq!(m.geom_friction(), base.geom_friction());
        n += 1;
    });
    assert_eq!(n, 576);
}

#[test]
fn swimmer_every_point() {
    let mut n = 0;
    each_point("swimmer5", |base, m, c| {
        for (k, seg, b) in [(0, "seg1", "torso"), (1, "seg2", "mid"), (2, "seg3", "back")] {
            let g = geom(m, seg);
            assert_eq!(m.geom_size()[3 * g], c[k]);
            assert_eq!(m.geom_size()[3 * g + 1], 0.5, "segments stay 1 m long");
            // Mass follows the radius through the density.
            assert!(close(m.body_mass()[body(m, b)], capsule_mass(c[k], 1.0)), "{seg}");
        }
        assert_eq!(m.gravity(), base.gravity());
        assert_eq!(m.actuator_gear()[0], 150.0);
        n += 1;
    });
    assert_eq!(n, 5);
}
