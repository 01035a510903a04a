//! Mid-training checkpoints: everything a training loop carries from one step to the
//! next — networks, target networks, optimizer moments, temperature, normalization
//! statistics, the replay buffer, every generator's position, the counters, the
//! environment's state — so that a job stopped at a checkpoint and resumed produces the
//! same record as the job run without a stop.
//!
//! Each algorithm saves and loads its own parts (its file says which); this module is
//! the container and its file format:
//!
//! ```text
//! FAMJOCO-CHECKPOINT 1\n         magic line
//! u64 LE                          header length H
//! H bytes of JSON                 method, env-steps done, fields, blob table
//! blobs                           f32 / f64 / u8 arrays, little-endian, in table order
//! u64 LE                          checksum of everything before it
//! ```
//!
//! Floats never go through JSON (text would not bring every bit back): they are blobs.

use super::nets::Adam;
use super::normalize::RunningMeanStd;
use super::AgentError;
use famjoco_sim::rng::{RngState, SeededRng};
use famjoco_sim::tasks::{Env, EnvState};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::{BufReader, BufWriter, Read, Write};
use std::path::Path;
use tch::{nn, Kind, Tensor};

const MAGIC: &[u8] = b"FAMJOCO-CHECKPOINT 1\n";

#[derive(Debug, Clone, PartialEq)]
pub enum Blob {
    F32(Vec<f32>),
    F64(Vec<f64>),
    U8(Vec<u8>),
}

impl Blob {
    fn kind(&self) -> &'static str {
        match self {
            Blob::F32(_) => "f32",
            Blob::F64(_) => "f64",
            Blob::U8(_) => "u8",
        }
    }
    fn len(&self) -> usize {
        match self {
            Blob::F32(v) => v.len(),
            Blob::F64(v) => v.len(),
            Blob::U8(v) => v.len(),
        }
    }
}

/// A training loop's state at a boundary where it can stop and resume.
#[derive(Debug, Clone, PartialEq)]
pub struct Checkpoint {
    pub method: String,
    /// Environment steps done.
    pub step: u64,
    /// Small state: counters, flags, generator positions (integers and text only).
    fields: BTreeMap<String, serde_json::Value>,
    blobs: BTreeMap<String, Blob>,
}

#[derive(Serialize, Deserialize)]
struct Header {
    method: String,
    step: u64,
    fields: BTreeMap<String, serde_json::Value>,
    /// (name, kind, length in elements), in file order.
    blobs: Vec<(String, String, u64)>,
}

/// A damaged or mismatched checkpoint, or a failed write.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("{0}")]
    Io(#[from] std::io::Error),
    #[error("not a famjoco checkpoint (no magic line)")]
    Magic,
    #[error("damaged: {0}")]
    Damaged(String),
    #[error("{0} is missing")]
    Missing(String),
    #[error("{name}: {msg}")]
    Mismatch { name: String, msg: String },
}

/// Sum-and-rotate over 8-byte words (a damaged or cut file fails it; fast enough for
/// a 100 MB replay buffer).
#[derive(Default)]
struct Checksum {
    h: u64,
    tail: Vec<u8>,
}

impl Checksum {
    fn add(&mut self, mut b: &[u8]) {
        if !self.tail.is_empty() {
            let k = (8 - self.tail.len()).min(b.len());
            self.tail.extend_from_slice(&b[..k]);
            b = &b[k..];
            if self.tail.len() == 8 {
                let w = u64::from_le_bytes(self.tail[..].try_into().unwrap());
                self.word(w);
                self.tail.clear();
            }
        }
        let mut chunks = b.chunks_exact(8);
        for c in &mut chunks {
            self.word(u64::from_le_bytes(c.try_into().unwrap()));
        }
        self.tail.extend_from_slice(chunks.remainder());
    }
    fn word(&mut self, w: u64) {
        self.h = (self.h.rotate_left(5) ^ w).wrapping_mul(0x9e37_79b9_7f4a_7c15);
    }
    fn finish(mut self) -> u64 {
        let mut last = [0u8; 8];
        last[..self.tail.len()].copy_from_slice(&self.tail);
        let n = self.tail.len() as u64;
        self.word(u64::from_le_bytes(last) ^ (n << 56));
        self.h
    }
}

/// A writer that feeds the checksum.
struct Summed<W: Write> {
    w: W,
    sum: Checksum,
}

impl<W: Write> Summed<W> {
    fn put(&mut self, b: &[u8]) -> std::io::Result<()> {
        self.sum.add(b);
        self.w.write_all(b)
    }
}

/// A checkpoint file being read: every read is summed and bounded by the bytes the
/// file still has, so a damaged length (a header claiming a 10¹³-float blob) is
/// refused before anything is allocated — a damaged file, not an abort.
struct Reader<R> {
    r: R,
    sum: Checksum,
    left: u64,
}

impl<R: Read> Reader<R> {
    /// The next `count` items of `width` bytes each.
    fn take(&mut self, count: u64, width: u64) -> Result<Vec<u8>, CheckpointError> {
        let n = count
            .checked_mul(width)
            .filter(|&n| n <= self.left)
            .ok_or_else(|| CheckpointError::Damaged(format!("the file ends early ({count} × {width} bytes wanted, {} left)", self.left)))?;
        let mut buf = vec![0u8; n as usize];
        self.r.read_exact(&mut buf).map_err(|_| CheckpointError::Damaged("the file ends early".into()))?;
        self.sum.add(&buf);
        self.left -= n;
        Ok(buf)
    }
}

impl Checkpoint {
    pub fn new(method: &str, step: u64) -> Checkpoint {
        Checkpoint { method: method.to_string(), step, fields: BTreeMap::new(), blobs: BTreeMap::new() }
    }

    // ------------------------------------------------------------ fields and blobs

    /// A small value: integers, flags, text (no floats: use [`Checkpoint::put_f64s`]).
    pub fn put<T: Serialize>(&mut self, name: &str, v: &T) {
        self.fields.insert(name.into(), serde_json::to_value(v).expect("checkpoint fields serialize"));
    }

    pub fn get<T: DeserializeOwned>(&self, name: &str) -> Result<T, CheckpointError> {
        let v = self.fields.get(name).ok_or_else(|| CheckpointError::Missing(name.into()))?;
        serde_json::from_value(v.clone()).map_err(|e| CheckpointError::Mismatch { name: name.into(), msg: e.to_string() })
    }

    pub fn put_blob(&mut self, name: &str, b: Blob) {
        self.blobs.insert(name.into(), b);
    }

    fn blob(&self, name: &str) -> Result<&Blob, CheckpointError> {
        self.blobs.get(name).ok_or_else(|| CheckpointError::Missing(name.into()))
    }

    fn mismatch<T>(name: &str, msg: String) -> Result<T, CheckpointError> {
        Err(CheckpointError::Mismatch { name: name.into(), msg })
    }

    pub fn put_f64s(&mut self, name: &str, v: &[f64]) {
        self.put_blob(name, Blob::F64(v.to_vec()));
    }

    pub fn f64s(&self, name: &str) -> Result<Vec<f64>, CheckpointError> {
        match self.blob(name)? {
            Blob::F64(v) => Ok(v.clone()),
            b => Self::mismatch(name, format!("{} values, expected f64", b.kind())),
        }
    }

    pub fn put_f32s(&mut self, name: &str, v: &[f32]) {
        self.put_blob(name, Blob::F32(v.to_vec()));
    }

    pub fn f32s(&self, name: &str) -> Result<&[f32], CheckpointError> {
        match self.blob(name)? {
            Blob::F32(v) => Ok(v),
            b => Self::mismatch(name, format!("{} values, expected f32", b.kind())),
        }
    }

    pub fn bytes(&self, name: &str) -> Result<&[u8], CheckpointError> {
        match self.blob(name)? {
            Blob::U8(v) => Ok(v),
            b => Self::mismatch(name, format!("{} values, expected bytes", b.kind())),
        }
    }

    // ------------------------------------------------------------ the shared parts

    /// A tensor's values (f32; it lives on any device).
    pub fn put_tensor(&mut self, name: &str, t: &Tensor) {
        let v = Vec::<f32>::try_from(t.detach().to_device(tch::Device::Cpu).to_kind(Kind::Float).flatten(0, -1))
            .expect("a float tensor converts to host values");
        self.put_f32s(name, &v);
    }

    /// Copy saved values into `t` (same number of elements), without recording a gradient.
    pub fn load_tensor(&self, name: &str, t: &Tensor) -> Result<(), CheckpointError> {
        let v = self.f32s(name)?;
        if v.len() != t.numel() {
            return Self::mismatch(name, format!("{} values saved, the tensor has {}", v.len(), t.numel()));
        }
        let src = Tensor::from_slice(v).to_kind(t.kind()).to_device(t.device()).view(t.size().as_slice());
        tch::no_grad(|| t.shallow_clone().copy_(&src));
        Ok(())
    }

    /// Every variable of a store, by name under `prefix/`.
    pub fn put_store(&mut self, prefix: &str, vs: &nn::VarStore) {
        let vars = vs.variables();
        let mut names: Vec<&String> = vars.keys().collect();
        names.sort();
        self.put(&format!("{prefix}/variables"), &names);
        for n in names {
            self.put_tensor(&format!("{prefix}/{n}"), &vars[n]);
        }
    }

    pub fn load_store(&self, prefix: &str, vs: &nn::VarStore) -> Result<(), CheckpointError> {
        let vars = vs.variables();
        let saved: Vec<String> = self.get(&format!("{prefix}/variables"))?;
        let mut have: Vec<&String> = vars.keys().collect();
        have.sort();
        if saved.iter().collect::<Vec<_>>() != have {
            return Self::mismatch(prefix, format!("saved variables {saved:?}, the network has {have:?}"));
        }
        for (n, t) in &vars {
            self.load_tensor(&format!("{prefix}/{n}"), t)?;
        }
        Ok(())
    }

    pub fn put_adam(&mut self, name: &str, opt: &Adam) {
        let (m, v, t, lr) = opt.moments();
        self.put_tensor(&format!("{name}/m"), m);
        self.put_tensor(&format!("{name}/v"), v);
        self.put(&format!("{name}/t"), &t);
        self.put_f64s(&format!("{name}/lr"), &[lr]);
    }

    /// The optimizer's moments, step count and learning rate (its parameters are loaded
    /// with their networks).
    pub fn load_adam(&self, name: &str, opt: &mut Adam) -> Result<(), CheckpointError> {
        let (m, v, _, _) = opt.moments();
        self.load_tensor(&format!("{name}/m"), m)?;
        self.load_tensor(&format!("{name}/v"), v)?;
        let t: i32 = self.get(&format!("{name}/t"))?;
        let lr = self.f64s(&format!("{name}/lr"))?;
        opt.set_progress(t, lr[0]);
        Ok(())
    }

    pub fn put_rng(&mut self, name: &str, rng: &SeededRng) {
        self.put(name, &RngState::of(rng));
    }

    pub fn rng(&self, name: &str) -> Result<SeededRng, CheckpointError> {
        let s: RngState = self.get(name)?;
        s.rng().ok_or_else(|| CheckpointError::Mismatch { name: name.into(), msg: "not a generator position".into() })
    }

    pub fn put_rms(&mut self, name: &str, r: &RunningMeanStd) {
        self.put_f64s(&format!("{name}/mean"), &r.mean);
        self.put_f64s(&format!("{name}/var"), &r.var);
        self.put_f64s(&format!("{name}/count"), &[r.count]);
    }

    pub fn load_rms(&self, name: &str, r: &mut RunningMeanStd) -> Result<(), CheckpointError> {
        let (mean, var) = (self.f64s(&format!("{name}/mean"))?, self.f64s(&format!("{name}/var"))?);
        if mean.len() != r.mean.len() || var.len() != r.var.len() {
            return Self::mismatch(name, format!("{} dimensions saved, expected {}", mean.len(), r.mean.len()));
        }
        (r.mean, r.var, r.count) = (mean, var, self.f64s(&format!("{name}/count"))?[0]);
        Ok(())
    }

    /// The job's environment.
    pub fn put_env(&mut self, env: &Env) {
        self.put_env_named("env", env);
    }

    pub fn load_env(&self, env: &mut Env) -> Result<(), CheckpointError> {
        self.load_env_named("env", env)
    }

    /// An environment under `name` (a method's own, beyond the job's).
    pub fn put_env_named(&mut self, name: &str, env: &Env) {
        let mut s = env.save_state();
        self.put_blob(&format!("{name}/mujoco"), Blob::U8(std::mem::take(&mut s.mujoco)));
        self.put(&format!("{name}/state"), &s);
    }

    pub fn load_env_named(&self, name: &str, env: &mut Env) -> Result<(), CheckpointError> {
        let mut s: EnvState = self.get(&format!("{name}/state"))?;
        s.mujoco = self.bytes(&format!("{name}/mujoco"))?.to_vec();
        env.restore_state(&s).map_err(|e| CheckpointError::Mismatch { name: name.into(), msg: e.to_string() })
    }

    // ------------------------------------------------------------ the file

    /// Write the checkpoint to `path` atomically (never half a file under the name).
    pub fn write(&self, path: &Path) -> Result<(), CheckpointError> {
        famjoco_atomic::write_with(path, |tmp| -> std::io::Result<()> {
            let f = std::fs::File::create(tmp)?;
            let mut w = Summed { w: BufWriter::with_capacity(1 << 20, f), sum: Checksum::default() };
            let header = Header {
                method: self.method.clone(),
                step: self.step,
                fields: self.fields.clone(),
                blobs: self.blobs.iter().map(|(k, b)| (k.clone(), b.kind().to_string(), b.len() as u64)).collect(),
            };
            let h = serde_json::to_vec(&header).map_err(std::io::Error::other)?;
            w.put(MAGIC)?;
            w.put(&(h.len() as u64).to_le_bytes())?;
            w.put(&h)?;
            let mut buf = Vec::with_capacity(1 << 16);
            for b in self.blobs.values() {
                // In pieces, so a 100 MB buffer is not copied whole.
                match b {
                    Blob::U8(v) => w.put(v)?,
                    Blob::F32(v) => {
                        for c in v.chunks(1 << 14) {
                            buf.clear();
                            c.iter().for_each(|x| buf.extend_from_slice(&x.to_le_bytes()));
                            w.put(&buf)?;
                        }
                    }
                    Blob::F64(v) => {
                        for c in v.chunks(1 << 13) {
                            buf.clear();
                            c.iter().for_each(|x| buf.extend_from_slice(&x.to_le_bytes()));
                            w.put(&buf)?;
                        }
                    }
                }
            }
            let sum = std::mem::take(&mut w.sum).finish();
            w.w.write_all(&sum.to_le_bytes())?;
            // write_with syncs the file before renaming it into place.
            w.w.into_inner().map_err(|e| e.into_error())?;
            Ok(())
        })?;
        Ok(())
    }

    pub fn read(path: &Path) -> Result<Checkpoint, CheckpointError> {
        let file = std::fs::File::open(path)?;
        let left = file.metadata()?.len();
        let mut r = Reader { r: BufReader::with_capacity(1 << 20, file), sum: Checksum::default(), left };
        if r.take(MAGIC.len() as u64, 1).ok().as_deref() != Some(MAGIC) {
            return Err(CheckpointError::Magic);
        }
        let n = u64::from_le_bytes(r.take(8, 1)?.try_into().unwrap());
        let h: Header = serde_json::from_slice(&r.take(n, 1)?).map_err(|e| CheckpointError::Damaged(format!("header: {e}")))?;
        let mut blobs = BTreeMap::new();
        for (name, kind, len) in h.blobs {
            let blob = match kind.as_str() {
                "u8" => Blob::U8(r.take(len, 1)?),
                "f32" => Blob::F32(r.take(len, 4)?.chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().unwrap())).collect()),
                "f64" => Blob::F64(r.take(len, 8)?.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap())).collect()),
                k => return Err(CheckpointError::Damaged(format!("blob `{name}` of unknown kind `{k}`"))),
            };
            blobs.insert(name, blob);
        }
        let (mut r, sum) = (r.r, r.sum);
        let mut stored = [0u8; 8];
        r.read_exact(&mut stored).map_err(|_| CheckpointError::Damaged("the file ends early".into()))?;
        if u64::from_le_bytes(stored) != sum.finish() {
            return Err(CheckpointError::Damaged("checksum mismatch".into()));
        }
        if r.read(&mut [0u8; 1])? != 0 {
            return Err(CheckpointError::Damaged("bytes after the checksum".into()));
        }
        Ok(Checkpoint { method: h.method, step: h.step, fields: h.fields, blobs })
    }
}

/// What the observer wants at a boundary (see [`super::Observer::boundary`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Boundary {
    Continue,
    /// Save a checkpoint, then go on.
    Save,
    /// Save a checkpoint, then stop (a signal asked the job to end).
    SaveAndStop,
}

/// Check that a checkpoint is one of `method`'s, for the error naming what is wrong.
pub fn check_method(ck: &Checkpoint, method: &str) -> Result<(), CheckpointError> {
    if ck.method != method {
        return Err(CheckpointError::Mismatch { name: "method".into(), msg: format!("saved by {}, resumed as {method}", ck.method) });
    }
    Ok(())
}

impl From<CheckpointError> for AgentError {
    fn from(e: CheckpointError) -> AgentError {
        AgentError::Resume(e.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_checkpoint_comes_back_from_its_file_bit_for_bit() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.ckpt");
        let mut ck = Checkpoint::new("sac", 12345);
        ck.put("episodes", &7usize);
        ck.put_f64s("x", &[1.0 / 3.0, f64::MIN_POSITIVE, -0.0, f64::NAN]);
        ck.put_f32s("y", &(0..100_003).map(|i| (i as f32).sin()).collect::<Vec<_>>());
        ck.put_blob("z", Blob::U8(vec![1, 2, 3]));
        ck.write(&path).unwrap();
        let back = Checkpoint::read(&path).unwrap();
        assert_eq!(back.step, 12345);
        assert_eq!(back.get::<usize>("episodes").unwrap(), 7);
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&back.f64s("x").unwrap()), bits(&ck.f64s("x").unwrap()));
        assert_eq!(back.f32s("y").unwrap(), ck.f32s("y").unwrap());
        assert_eq!(back.bytes("z").unwrap(), &[1, 2, 3]);
        assert!(matches!(back.get::<u64>("nope"), Err(CheckpointError::Missing(_))));
    }

    #[test]
    fn a_damaged_or_cut_file_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.ckpt");
        let mut ck = Checkpoint::new("td3", 1);
        ck.put_f32s("w", &[0.5; 1000]);
        ck.write(&path).unwrap();
        let good = std::fs::read(&path).unwrap();
        let mut flipped = good.clone();
        let k = flipped.len() - 100;
        flipped[k] ^= 1;
        std::fs::write(&path, &flipped).unwrap();
        assert_eq!(Checkpoint::read(&path).unwrap_err().to_string(), "damaged: checksum mismatch");
        std::fs::write(&path, &good[..good.len() - 9]).unwrap();
        assert_eq!(Checkpoint::read(&path).unwrap_err().to_string(), "damaged: the file ends early (1000 × 4 bytes wanted, 3999 left)");
        std::fs::write(&path, &good[..good.len() - 4]).unwrap();
        assert_eq!(Checkpoint::read(&path).unwrap_err().to_string(), "damaged: the file ends early");
        std::fs::write(&path, b"hello").unwrap();
        assert_eq!(Checkpoint::read(&path).unwrap_err().to_string(), "not a famjoco checkpoint (no magic line)");
    }

    #[test]
    fn a_length_beyond_the_file_is_refused_before_it_is_allocated() {
        // A header claiming a 10¹³-float blob: refused as damaged, not an abort on allocation.
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.ckpt");
        for len in [10_000_000_000_000u64, u64::MAX] {
            let header = format!(r#"{{"method":"sac","step":1,"fields":{{}},"blobs":[["w","f32",{len}]]}}"#);
            let mut bytes = MAGIC.to_vec();
            bytes.extend((header.len() as u64).to_le_bytes());
            bytes.extend(header.as_bytes());
            bytes.extend([0u8; 64]);
            std::fs::write(&path, &bytes).unwrap();
            let msg = Checkpoint::read(&path).unwrap_err().to_string();
            assert_eq!(msg, format!("damaged: the file ends early ({len} × 4 bytes wanted, 64 left)"));
        }
        let mut bytes = MAGIC.to_vec();
        bytes.extend(u64::MAX.to_le_bytes());
        std::fs::write(&path, &bytes).unwrap();
        assert!(Checkpoint::read(&path).unwrap_err().to_string().starts_with("damaged: the file ends early"));
    }

    #[test]
    fn the_checksum_does_not_depend_on_how_the_bytes_are_split() {
        let data: Vec<u8> = (0..1000u32).map(|i| (i * 31 % 251) as u8).collect();
        let mut a = Checksum::default();
        a.add(&data);
        let mut b = Checksum::default();
        for c in data.chunks(7) {
            b.add(c);
        }
        assert_eq!(a.finish(), b.finish());
    }
}
