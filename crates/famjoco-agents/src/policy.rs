//! The trained policy as the agents hand it over: the host policy itself (its MLP, its
//! file format, its action mapping) lives in `famjoco_sim::policy`, torch-free, so that
//! evaluation outside the agents reads it; here is what training adds — the map from
//! torch's networks onto it, and SAC/TD3's unit action box.

pub use famjoco_sim::policy::{argmax, index_bounds, scale_unit, Layer, Output, Policy};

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
    use crate::nets::{Act, Mlp, MlpInit};
    use tch::{nn, Device, Tensor};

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
        // The file is what tch's own safetensors writer makes of the same tensors (the
        // digests of earlier records stay valid).
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("policy.safetensors");
        p.save(&path).unwrap();
        let (n, w) = (p.layers.len(), |i: usize| p.layers[i].w.transpose().as_slice().to_vec());
        let mut named: Vec<(String, Tensor)> = Vec::new();
        for i in 0..n {
            let (r, c) = (p.layers[i].w.nrows() as i64, p.layers[i].w.ncols() as i64);
            named.push((format!("l{i}.weight"), Tensor::from_slice(&w(i)).view([r, c])));
            named.push((format!("l{i}.bias"), Tensor::from_slice(p.layers[i].b.as_slice())));
        }
        let (mean, var, clip) = p.obs_norm.clone().unwrap();
        named.push(("action.low".into(), Tensor::from_slice(&p.low)));
        named.push(("action.high".into(), Tensor::from_slice(&p.high)));
        named.push(("obs.mean".into(), Tensor::from_slice(&mean)));
        named.push(("obs.var".into(), Tensor::from_slice(&var)));
        named.push(("meta".into(), Tensor::from_slice(&[Act::Tanh.code() as f32, 1.0, clip])));
        let torch_path = dir.path().join("tch.safetensors");
        Tensor::write_safetensors(&named, &torch_path).unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), std::fs::read(&torch_path).unwrap());
    }
}
