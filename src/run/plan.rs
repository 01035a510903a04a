//! The plan made of what `famjoco run` was asked ([`super::RunArgs`]): the points,
//! methods, seeds and per-method settings, checked before anything is written. Every
//! executor runs the same plan.

use super::args::{PointRef, Points, RunArgs};
use super::hyper;
use crate::aggregate::select::SelectionFile;
use crate::family::{Family, TaskKind};
use crate::point_model::{compile_base, compile_point};
use crate::recording::Mode;
use crate::results::{CheckpointEvery, Device, JobSpec, Method, Numerics, ResultsDir, Settings};
use crate::Error;
use std::collections::BTreeMap;

/// Every count within [`crate::results::limits`] (a run made by `nightly` or
/// `calibrate` is checked here as the command line's are by its parsers).
fn check_counts(a: &RunArgs, points_x_methods: u64) -> Result<(), Error> {
    use crate::results::limits::{EVAL_EPISODES, JOBS, SEEDS, STEPS, THREADS};
    SEEDS.check(a.seeds).map_err(Error::Usage)?;
    STEPS.check(a.steps).map_err(Error::Usage)?;
    EVAL_EPISODES.check(a.eval_episodes as u64).map_err(Error::Usage)?;
    THREADS.check(a.threads as u64).map_err(Error::Usage)?;
    JOBS.check(points_x_methods.saturating_mul(a.seeds)).map(|_| ()).map_err(Error::Usage)
}

/// A `--selection` run: the file's text (copied into the results) and its weights.
#[derive(Debug, Clone)]
pub struct Selection {
    pub text: String,
    pub weights: Vec<(usize, f64)>,
}

/// The jobs of a run and the settings they run with.
pub struct Plan {
    pub family: Family,
    pub points: Vec<usize>,
    pub methods: Vec<Method>,
    pub seeds: u64,
    pub settings: BTreeMap<Method, Settings>,
    pub device: Device,
    pub threads: usize,
    pub rerun: Mode,
    pub selection: Option<Selection>,
    pub checkpoint_every: CheckpointEvery,
    pub numerics: Numerics,
}

impl Plan {
    /// Check the arguments and make the plan. A context MuJoCo rejects fails here,
    /// before any training.
    pub fn new(a: &RunArgs) -> Result<Plan, Error> {
        let f = &a.family;
        if f.task == TaskKind::External {
            return Err(Error::Usage(format!("family `{}` is external (scores come from elsewhere): there is nothing to train", f.name)));
        }
        check_recording(a.rerun)?;
        let mut methods: Vec<Method> = Vec::new();
        for m in &a.methods {
            if !methods.contains(m) {
                methods.push(m.clone());
            }
        }
        if methods.is_empty() {
            return Err(Error::Usage(format!("--methods: name at least one of {}", crate::methods::known())));
        }
        crate::agents::device::tch(a.device)?;
        let hyper = hyper::resolve(&methods, &a.registry, (&a.preset, f.task), a.hyper_file.as_deref(), &a.overrides)?;
        let (points, selection) = resolve_points(f, &a.points)?;
        check_points(f, &points, &methods, &a.registry)?;
        check_counts(a, points.len() as u64 * methods.len() as u64)?;
        let settings = hyper
            .into_iter()
            .map(|(m, hyper)| {
                let external = a.registry.external(&m).cloned();
                (m, Settings { steps: a.steps, eval_episodes: a.eval_episodes, hyper, seed_scheme: a.seed_scheme, external })
            })
            .collect();
        Ok(Plan {
            family: f.clone(),
            points,
            methods,
            seeds: a.seeds,
            settings,
            device: a.device,
            threads: a.threads,
            rerun: a.rerun,
            selection,
            checkpoint_every: a.checkpoint_every,
            numerics: a.numerics,
        })
    }

    /// Every job, in order (point, method, seed), as it would be started in `dir`.
    pub fn jobs<'a>(&'a self, dir: &'a ResultsDir) -> impl Iterator<Item = JobSpec> + 'a {
        let l = dir.layout();
        self.points.iter().flat_map(move |&point| {
            self.methods.iter().flat_map(move |method| {
                (0..self.seeds).map(move |seed| {
                    let key = crate::results::job_key(point, method.as_str(), seed);
                    JobSpec {
                        family_file: l.family_file(),
                        point,
                        method: method.clone(),
                        seed,
                        settings: self.settings[method].clone(),
                        device: self.device,
                        threads: self.threads,
                        rerun: self.rerun,
                        record: l.record(&key),
                        dir: l.job_dir(&key),
                        checkpoint_every: self.checkpoint_every,
                        numerics: self.numerics,
                    }
                })
            })
        })
    }

    pub fn total(&self) -> usize {
        self.points.len() * self.methods.len() * self.seeds as usize
    }

    pub fn steps(&self) -> u64 {
        self.settings.values().next().map_or(0, |s| s.steps)
    }
}

/// Compile and verify every point (a context MuJoCo rejects stops the run here), and
/// check each method against the task's action space (the same on every point).
fn check_points(f: &Family, points: &[usize], methods: &[Method], registry: &crate::methods::Methods) -> Result<(), Error> {
    let base = compile_base(f)?;
    for (k, &p) in points.iter().enumerate() {
        let pm = compile_point(f, &base, &f.points[p])?;
        if k == 0 {
            let space = pm.env(f, 0)?.action_space();
            for m in methods {
                match registry.external(m) {
                    Some(e) => crate::external::check_action_space(m, e, f.task, space)?,
                    None => crate::agents::check_action_space(m.as_str(), f.task, space)?,
                }
            }
        }
    }
    Ok(())
}

/// A recording the run can make: `spawn` needs the viewer on PATH, and a build without
/// the `rerun` feature makes none.
fn check_recording(mode: Mode) -> Result<(), Error> {
    if mode != Mode::Off && !cfg!(feature = "rerun") {
        return Err(crate::recording::RecordingError::NotBuilt(format!("--rerun {mode}")).into());
    }
    if mode == Mode::Spawn && !crate::recording::viewer_on_path() {
        return Err(Error::Usage(format!(
            "--rerun spawn: no `rerun` viewer on PATH; install the one matching these recordings (`pip install rerun-sdk=={}`) or use --rerun save",
            crate::recording::RERUN_VERSION
        )));
    }
    Ok(())
}

fn resolve_points(f: &Family, p: &Points) -> Result<(Vec<usize>, Option<Selection>), Error> {
    match p {
        Points::All => Ok(((0..f.points.len()).collect(), None)),
        Points::Some(refs) => {
            let mut ids = Vec::new();
            for r in refs {
                let id = match r {
                    PointRef::Id(n) => f.point(&n.to_string())?.id,
                    PointRef::Special(s) => f.point(s)?.id,
                };
                if !ids.contains(&id) {
                    ids.push(id);
                }
            }
            Ok((ids, None))
        }
        Points::Selection(path) => {
            let weights: Vec<(usize, f64)> = SelectionFile::load(path, f)?.chosen().into_iter().map(|c| (c.id, c.weight)).collect();
            let mut ids: Vec<usize> = weights.iter().map(|w| w.0).collect();
            ids.sort_unstable();
            ids.dedup();
            let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
            Ok((ids, Some(Selection { text, weights })))
        }
    }
}
