//! `famjoco calibrate`: measure a family's normalization anchors on famjoco's own
//! model and write them, with their provenance, into the family file.
//!
//! Anchors are per family (methodology §9 allows per family or per point; the family file says
//! which): one `low` and one `high` for every point, both measured at one point (the
//! nominal by default). So "0" means "the random policy's level at the nominal point"
//! and "1" "the reference method's level at the nominal point"; other points are
//! scored on the same scale, which keeps scores comparable across points (a per-point
//! random baseline would rescale every point differently).
//!
//! - `--anchor low`: the uniform random policy, `episodes` episodes from each of
//!   `seeds` environment seeds; the value is the mean raw score, its interval
//!   1.96·sd/√n over the episodes.
//! - `--anchor high`: `method` trained for `steps` env-steps with its default
//!   hyper-parameters on `seeds` seeds through `famjoco run` (resumable, in `--out`),
//!   each evaluated over `episodes` deterministic episodes; the value is the mean over
//!   seeds, its interval Student-t over the seeds.

use crate::evaluate::{run_episodes, RandomPolicy};
use crate::family::{Anchor, Family, Normalization};
use crate::point_model::{compile_base, compile_point};
use crate::results::Method;
use crate::Error;
use std::path::{Path, PathBuf};

/// Which anchor to measure.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Which {
    Low,
    High,
}

/// What to measure, parsed.
pub struct Request<'a> {
    pub family: &'a Family,
    /// The family file to write (None: print only).
    pub write: Option<&'a Path>,
    pub which: Which,
    pub point: &'a str,
    pub episodes: usize,
    pub seeds: u64,
    pub method: Method,
    pub steps: u64,
    pub out: PathBuf,
    /// The command line that reproduces this measurement.
    pub command: String,
}

/// Measure one anchor.
pub fn measure(r: &Request) -> Result<Anchor, Error> {
    let f = r.family;
    if f.score.direction != crate::family::Direction::Higher
        || !matches!(f.score.normalization, Normalization::Linear { .. } | Normalization::None)
    {
        return Err(Error::Usage(format!(
            "{}: calibrate measures linear anchors of a higher-is-better score; this family's score `{}` is {} with a {} normalization (its anchors are definitions)",
            f.source,
            f.score.metric,
            f.score.direction.word(),
            match f.score.normalization {
                Normalization::Ratio { .. } => "ratio",
                _ => "linear",
            }
        )));
    }
    let point = f.point(r.point)?.id;
    check_samples(r)?;
    let seeds: Vec<u64> = (0..r.seeds).collect();
    let (value, ci95, steps, policy, numerics) = match r.which {
        Which::Low => {
            let base = compile_base(f)?;
            let pm = compile_point(f, &base, &f.points[point])?;
            let mut raw = Vec::new();
            for &s in &seeds {
                let mut env = pm.env(f, s)?;
                let mut random = RandomPolicy::new(&env, s);
                let eps = run_episodes(&mut env, r.episodes, |_, a| random.act(a));
                raw.extend(eps.iter().map(|e| e.metric(&f.score.metric).unwrap_or(f64::NAN)));
            }
            let (m, sd) = mean_sd(&raw);
            (m, 1.96 * sd / (raw.len() as f64).sqrt(), None, "random".to_string(), None)
        }
        Which::High => {
            let args = crate::run::RunArgs {
                methods: vec![r.method.clone()],
                points: crate::run::Points::Some(vec![crate::run::PointRef::Id(point)]),
                seeds: r.seeds,
                steps: r.steps,
                eval_episodes: r.episodes,
                rerun: crate::recording::Mode::Off,
                ..crate::run::RunArgs::new(f.clone(), r.out.clone())
            };
            let workers = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
            let outcome = crate::run::run(&args, &crate::run::Local { workers })?;
            if let Some(problems) = outcome.problems() {
                return Err(Error::Incomplete(problems));
            }
            let raw: Vec<f64> = outcome.records.iter().filter_map(|rec| rec.score_raw).collect();
            if raw.len() != seeds.len() {
                return Err(Error::Incomplete(format!("{} of {} calibration jobs have a score", raw.len(), seeds.len())));
            }
            let (m, sd) = mean_sd(&raw);
            let numerics = outcome.records.iter().find_map(|rec| rec.provenance.as_ref()).map(anchor_numerics);
            (m, t975(raw.len()) * sd / (raw.len() as f64).sqrt(), Some(r.steps), r.method.to_string(), numerics)
        }
    };
    if !value.is_finite() {
        return Err(Error::Incomplete(format!("the measured anchor is {value}")));
    }
    Ok(Anchor {
        value: round_sig(value, 6),
        ci95: round_sig(ci95, 3),
        policy,
        point,
        episodes: r.episodes,
        seeds,
        steps,
        command: r.command.clone(),
        famjoco: crate::version_string(),
        date: crate::results::record::today(),
        numerics,
        training: if r.which == Which::High { crate::methods::training_version(r.method.as_str()) } else { None },
    })
}

/// One warning per trained anchor whose method's training differs from this binary's
/// (or was not recorded): such an anchor no longer says what "1" means today, and
/// every normalized score on it drifts silently. The random policy trains nothing.
pub fn stale_anchors(f: &Family) -> Vec<String> {
    let Some(a) = &f.score.anchors else { return Vec::new() };
    let named = [("low", &a.low), ("high", &a.high)];
    let trained = named.into_iter().filter_map(|(n, x)| x.as_ref().filter(|x| x.policy != "random").map(|x| (n, x)));
    trained
        .filter_map(|(name, x)| {
            let now = crate::methods::training_version(&x.policy);
            if x.training.is_some() && x.training == now {
                return None;
            }
            let then = x.training.clone().unwrap_or_else(|| "not recorded (measured before famjoco recorded it)".into());
            let now = now.unwrap_or_else(|| "unknown".into());
            Some(format!(
                "{}: the {name} anchor ({} {}) was measured with {} training {then}; this famjoco's {} is {now}: \
                 normalized scores may have drifted; re-measure with `{}`",
                f.source, x.policy, x.value, x.policy, x.policy, x.command
            ))
        })
        .collect()
}

/// How an anchor's jobs computed: `reproducible`, or the mode with the machine.
fn anchor_numerics(p: &crate::results::Provenance) -> String {
    match &p.numerics {
        Some(n) if n.mode == crate::results::Numerics::Reproducible && n.honoured => "reproducible".into(),
        Some(n) => format!("{} on {}", n.mode.name(), p.cpu),
        None => format!("unrecorded, on {}", p.cpu),
    }
}

/// An anchor is written with its 95 % interval, which one sample does not give (it
/// would be `ci95 = nan`): refused before anything is measured.
fn check_samples(r: &Request) -> Result<(), Error> {
    match r.which {
        Which::High if r.seeds < 2 => Err(Error::Usage(format!(
            "--seeds {}: the high anchor is the mean over trained seeds and its 95 % interval needs at least 2 (give --seeds 2 or more)",
            r.seeds
        ))),
        Which::Low if (r.seeds as usize).saturating_mul(r.episodes) < 2 => Err(Error::Usage(format!(
            "--seeds {} × --episodes {}: the low anchor's 95 % interval needs at least 2 episodes in all",
            r.seeds, r.episodes
        ))),
        _ => Ok(()),
    }
}

/// The family file's text with `anchor` in place: `score.normalization` becomes linear
/// with the new value on its side (the other side kept), and `score.anchors.<which>`
/// records the provenance. Comments and layout elsewhere are kept. The result is
/// parsed as a family before it is returned.
pub fn rewrite(f: &Family, text: &str, which: Which, anchor: &Anchor, dir: Option<&Path>) -> Result<String, Error> {
    let bad = |msg: String| Error::Usage(format!("{}: {msg}", f.source));
    let mut doc: toml_edit::DocumentMut = text.parse().map_err(|e| bad(format!("cannot edit the family file: {e}")))?;
    let (mut low, mut high) = match f.score.normalization {
        Normalization::Linear { low, high } => (low, high),
        _ => (f64::NAN, f64::NAN),
    };
    match which {
        Which::Low => low = anchor.value,
        Which::High => high = anchor.value,
    }
    if !(low.is_finite() && high.is_finite()) {
        return Err(bad(format!(
            "score.normalization is not linear yet: calibrate the other anchor too (`--anchor {}`) before writing",
            if which == Which::Low { "high" } else { "low" }
        )));
    }
    let score = doc.get_mut("score").and_then(|s| s.as_table_like_mut()).ok_or_else(|| bad("no [score] table".into()))?;
    let mut norm = toml_edit::InlineTable::new();
    norm.insert("kind", "linear".into());
    norm.insert("low", low.into());
    norm.insert("high", high.into());
    score.insert("normalization", toml_edit::value(norm));
    let anchors = score
        .entry("anchors")
        .or_insert(toml_edit::Item::Table(toml_edit::Table::new()))
        .as_table_like_mut()
        .ok_or_else(|| bad("score.anchors is not a table".into()))?;
    anchors.insert("scope", toml_edit::value("family"));
    anchors.remove("definition");
    let mut t = toml_edit::InlineTable::new();
    t.insert("value", anchor.value.into());
    t.insert("ci95", anchor.ci95.into());
    t.insert("policy", anchor.policy.as_str().into());
    t.insert("point", (anchor.point as i64).into());
    t.insert("episodes", (anchor.episodes as i64).into());
    t.insert("seeds", toml_edit::Value::Array(anchor.seeds.iter().map(|&s| s as i64).collect()));
    if let Some(s) = anchor.steps {
        t.insert("steps", (s as i64).into());
    }
    t.insert("command", anchor.command.as_str().into());
    t.insert("famjoco", anchor.famjoco.as_str().into());
    t.insert("date", anchor.date.as_str().into());
    if let Some(n) = &anchor.numerics {
        t.insert("numerics", n.as_str().into());
    }
    if let Some(v) = &anchor.training {
        t.insert("training", v.as_str().into());
    }
    anchors.insert(if which == Which::Low { "low" } else { "high" }, toml_edit::value(t));
    let out = doc.to_string();
    Family::parse(&out, &f.source, dir)?;
    Ok(out)
}

fn mean_sd(x: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let m = x.iter().sum::<f64>() / n;
    let var = if x.len() > 1 { x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (n - 1.0) } else { 0.0 };
    (m, var.sqrt())
}

/// The 97.5 % quantile of Student's t with n − 1 degrees of freedom (n samples).
fn t975(n: usize) -> f64 {
    const T: [f64; 10] = [f64::NAN, 12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262];
    match n.saturating_sub(1) {
        0 => f64::NAN,
        d if d < T.len() => T[d],
        d if d < 30 => 2.045 + (2.262 - 2.045) * (29 - d) as f64 / 20.0,
        _ => 1.96,
    }
}

fn round_sig(v: f64, digits: i32) -> f64 {
    if v == 0.0 || !v.is_finite() {
        return v;
    }
    let scale = 10f64.powi(digits - 1 - v.abs().log10().floor() as i32);
    (v * scale).round() / scale
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn student_t_and_rounding() {
        assert_eq!(t975(3), 4.303);
        assert!(t975(1).is_nan());
        assert_eq!(t975(100), 1.96);
        assert_eq!(round_sig(-286.123456789, 6), -286.123);
        assert_eq!(round_sig(0.0123456, 3), 0.0123);
        let (m, sd) = mean_sd(&[1.0, 2.0, 3.0]);
        assert_eq!((m, sd), (2.0, 1.0));
    }
}
