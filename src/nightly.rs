//! `famjoco nightly SUITE --history DIR`: run a published benchmark suite through the
//! same job machinery as `famjoco run`, append the night to the history with its
//! provenance, write the report, and exit 1 on a regression.
//!
//! A suite file (`suites/nightly.toml`) names entries; each is a family, a
//! published selection (a `famjoco select` file next to the suite, so every night
//! trains the same points), methods, seeds, steps, evaluation episodes, `--set`
//! overrides and the regression rule (`min_effect`, and the suite's or the entry's
//! `throughput_threshold` and `baseline_nights`). Everything is checked — families,
//! methods, selections, overrides, every point's model — before anything runs.
//!
//! A night's jobs live in `DIR/nights/<night>/<entry>/` (a results directory): a killed
//! night rerun with the same `--night` redoes only what is missing, and its history
//! record replaces the earlier one (see `famjoco_aggregate::nightly`).

use crate::aggregate::nightly::{analyze, flags_of, write_report, History, MethodNight, NightRecord, Provenance, Rule};
use crate::aggregate::select::SelectionFile;
use crate::aggregate::{stats, ScoreTable};
use crate::family::Family;
use crate::recording::Mode;
use crate::results::Method;
use crate::run::{Local, Points, RunArgs};
use crate::Error;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Bootstrap repetitions for a night's interval.
const REPS: usize = 2000;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SuiteFile {
    name: String,
    #[serde(default)]
    description: String,
    /// K: a night is compared with the median of the last K good nights.
    #[serde(default = "default_k")]
    baseline_nights: usize,
    /// A throughput below this fraction of the baseline is a regression.
    #[serde(default = "default_threshold")]
    throughput_threshold: f64,
    entry: Vec<EntryFile>,
}

fn default_k() -> usize {
    7
}
fn default_threshold() -> f64 {
    0.9
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct EntryFile {
    name: String,
    /// A shipped family name, or `family_file` (relative to the suite).
    family: Option<String>,
    family_file: Option<PathBuf>,
    /// A `famjoco select` file, relative to the suite.
    selection: PathBuf,
    methods: Vec<String>,
    /// A methods file declaring external methods (`famjoco run --method-file`),
    /// relative to the suite.
    method_file: Option<PathBuf>,
    seeds: u64,
    steps: u64,
    eval_episodes: usize,
    /// The smallest drop of the normalized estimate that is a regression.
    min_effect: f64,
    #[serde(default)]
    set: Vec<String>,
    /// The hyper-parameter preset (`famjoco run --preset`).
    preset: Option<String>,
    baseline_nights: Option<usize>,
    throughput_threshold: Option<f64>,
}

/// One checked entry of a suite.
pub struct Entry {
    pub name: String,
    pub family: Family,
    pub selection: PathBuf,
    pub methods: Vec<Method>,
    /// The methods it can name: the built-ins and its methods file's.
    pub registry: crate::methods::Methods,
    pub seeds: u64,
    pub steps: u64,
    pub eval_episodes: usize,
    /// The entry's `set` overrides, parsed.
    pub overrides: Vec<crate::run::Override>,
    pub preset: String,
    pub rule: Rule,
    /// Of everything that defines the entry's jobs.
    pub settings_hash: String,
}

pub struct Suite {
    pub name: String,
    pub description: String,
    pub entries: Vec<Entry>,
}

/// Read and check a suite file: every entry's family, methods, selection and
/// overrides, and every selected point's model (through `famjoco run`'s planner).
pub fn load_suite(path: &Path) -> Result<Suite, Error> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let s: SuiteFile = toml::from_str(&text).map_err(|e| Error::Usage(format!("{file}: {}", e.message())))?;
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    if s.entry.is_empty() {
        return Err(Error::Usage(format!("{file}: no [[entry]]")));
    }
    let mut entries: Vec<Entry> = Vec::new();
    for e in s.entry {
        let at = |msg: String| Error::Usage(format!("{file}: entry `{}`: {msg}", e.name));
        if entries.iter().any(|x| x.name == e.name) {
            return Err(at("a second entry of this name".into()));
        }
        if e.name.is_empty() || !e.name.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_') {
            return Err(at("names are letters, digits, `-` and `_` (they name directories)".into()));
        }
        let family_file = e.family_file.as_ref().map(|p| dir.join(p));
        let family = match (&e.family, &family_file) {
            (Some(_), Some(_)) | (None, None) => return Err(at("give one of `family` (a shipped name) or `family_file`".into())),
            (name, file) => Family::load(name.as_deref(), file.as_deref()).map_err(|x| at(x.to_string()))?,
        };
        let (methods, registry) = entry_methods(&e, dir).map_err(at)?;
        let selection = dir.join(&e.selection);
        SelectionFile::load(&selection, &family).map_err(|x| at(x.to_string()))?;
        if e.seeds < 1 || e.steps < 1 || e.eval_episodes < 1 {
            return Err(at("`seeds`, `steps` and `eval_episodes` must be at least 1".into()));
        }
        if !(e.min_effect >= 0.0 && e.min_effect.is_finite()) {
            return Err(at(format!("`min_effect` must be a non-negative number, not {}", e.min_effect)));
        }
        let rule = Rule {
            min_effect: e.min_effect,
            throughput_threshold: e.throughput_threshold.unwrap_or(s.throughput_threshold),
            baseline_nights: e.baseline_nights.unwrap_or(s.baseline_nights),
        };
        if !(rule.throughput_threshold > 0.0 && rule.throughput_threshold <= 1.0) || rule.baseline_nights < 1 {
            return Err(at("`throughput_threshold` must be in (0, 1] and `baseline_nights` at least 1".into()));
        }
        let selection_text = std::fs::read_to_string(&selection).map_err(|x| Error::io(&selection, x))?;
        let family_json = serde_json::to_string(&family).unwrap_or_default();
        let settings_hash = crate::results::record::fnv_hex(
            format!(
                "{family_json}\n{selection_text}\n{:?}\n{}\n{}\n{}\n{:?}{}",
                e.methods,
                e.seeds,
                e.steps,
                e.eval_episodes,
                e.set,
                // Only a named preset or a methods file enters the hash: earlier
                // suites keep theirs.
                e.preset.as_deref().map(|p| format!("\npreset {p}")).unwrap_or_default() + &registry.describe_external(&methods)
            )
            .as_bytes(),
        );
        let entry = Entry {
            name: e.name.clone(),
            family,
            selection,
            methods,
            registry,
            seeds: e.seeds,
            steps: e.steps,
            eval_episodes: e.eval_episodes,
            overrides: e.set.iter().map(|s| s.parse().map_err(|m: String| at(format!("set: {m}")))).collect::<Result<_, _>>()?,
            preset: e.preset.clone().unwrap_or_else(|| crate::agents::preset::DEFAULT.to_string()),
            rule,
            settings_hash,
        };
        // The planner checks the overrides, each method against the task's action
        // space, and compiles every selected point, writing nothing.
        crate::run::Plan::new(&entry.run_args(Path::new("unused"), Mode::Off, crate::results::Numerics::Reproducible))
            .map_err(|x| at(x.to_string()))?;
        entries.push(entry);
    }
    Ok(Suite { name: s.name, description: s.description, entries })
}

/// An entry's methods, resolved against the built-ins and its methods file.
fn entry_methods(e: &EntryFile, dir: &Path) -> Result<(Vec<Method>, crate::methods::Methods), String> {
    let file = e.method_file.as_ref().map(|p| dir.join(p));
    let registry = crate::methods::Methods::load(file.as_deref()).map_err(|x| x.to_string())?;
    let methods = registry.resolve_all(&e.methods).map_err(|x| x.to_string())?;
    if methods.is_empty() {
        return Err("`methods` is empty".into());
    }
    Ok((methods, registry))
}

impl Entry {
    fn run_args(&self, out: &Path, rerun: Mode, numerics: crate::results::Numerics) -> RunArgs {
        RunArgs {
            methods: self.methods.clone(),
            registry: self.registry.clone(),
            points: Points::Selection(self.selection.clone()),
            seeds: self.seeds,
            steps: self.steps,
            eval_episodes: self.eval_episodes,
            overrides: self.overrides.clone(),
            preset: self.preset.clone(),
            rerun,
            numerics,
            ..RunArgs::new(self.family.clone(), out.to_path_buf())
        }
    }
}

/// What `famjoco nightly` was asked.
pub struct NightArgs {
    pub suite: PathBuf,
    pub history: PathBuf,
    /// The night's name (default: today's UTC date).
    pub night: String,
    pub label: Option<String>,
    pub workers: usize,
    pub rerun: Mode,
    /// The numeric modes of the night's jobs.
    pub numerics: crate::results::Numerics,
    /// Run the jobs as Slurm arrays (one per entry) instead of local workers, and wait
    /// for them.
    pub slurm: Option<crate::run::SlurmOptions>,
}

/// How often a night on Slurm checks its arrays.
const SLURM_POLL: std::time::Duration = std::time::Duration::from_secs(5);

/// What a night did.
pub struct Night {
    pub records: Vec<NightRecord>,
    pub report: PathBuf,
    pub flags: Vec<crate::aggregate::nightly::Flag>,
    pub incomplete: Vec<String>,
}

/// A night's or label's name names a directory under `--history/nights/`: a safe
/// identifier, never a path.
fn check_part(flag: &str, v: &str) -> Result<(), Error> {
    let ok = |c: char| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.');
    if v.is_empty() || v.len() > 64 || !v.chars().all(ok) || !v.starts_with(|c: char| c.is_ascii_alphanumeric()) {
        return Err(Error::Usage(format!(
            "{flag} {v:?}: must be 1-64 ASCII letters, digits, `_`, `-` and `.`, starting with a letter or digit (it names a directory under the history)"
        )));
    }
    Ok(())
}

/// Run every entry of the suite for one night, record it, write the report.
pub fn nightly(a: &NightArgs) -> Result<Night, Error> {
    check_part("--night", &a.night)?;
    if let Some(l) = &a.label {
        check_part("--label", l)?;
    }
    let suite = load_suite(&a.suite)?;
    let night_dir = a.history.join("nights").join(match &a.label {
        Some(l) => format!("{}--{l}", a.night),
        None => a.night.clone(),
    });
    let mut history = History::load(&a.history)?;
    let prov = crate::numerics::provenance(Some(a.numerics));
    let mut records = Vec::new();
    let mut incomplete = Vec::new();
    for (i, e) in suite.entries.iter().enumerate() {
        eprintln!(
            "famjoco nightly: {} — entry {}/{} `{}` ({}, {} × {} seeds, {} env-steps)",
            suite.name,
            i + 1,
            suite.entries.len(),
            e.name,
            e.family.name,
            e.methods.iter().map(|m| m.as_str()).collect::<Vec<_>>().join(","),
            e.seeds,
            e.steps
        );
        let out = night_dir.join(&e.name);
        let t0 = Instant::now();
        let outcome = match &a.slurm {
            None => crate::run::run(&e.run_args(&out, a.rerun, a.numerics), &Local { workers: a.workers })?,
            Some(o) => {
                let slurm = crate::run::Slurm { options: o.clone(), family: e.family.name.clone() };
                slurm.check()?;
                crate::run::run(&e.run_args(&out, a.rerun, a.numerics), &slurm)?;
                // Wait for the array: the night's record needs every job's.
                loop {
                    let st = crate::run::status::Status::read(&out)?;
                    if st.queued.is_empty() {
                        break st.outcome()?;
                    }
                    std::thread::sleep(SLURM_POLL);
                }
            }
        };
        let wall = t0.elapsed().as_secs_f64();
        let record = night_record(a, e, &out, &outcome, wall, &prov)?;
        if !record.complete {
            incomplete.push(format!("{}: {}", e.name, outcome.problems().unwrap_or_default()));
        }
        history.upsert(record.clone())?;
        records.push(record);
    }
    let series = analyze(&history.records, None);
    let report = a.history.join("report");
    write_report(&series, &report, 14)?;
    let flags = flags_of(&series, &a.night, a.label.as_deref());
    Ok(Night { records, report, flags, incomplete })
}

/// The history record of one entry's night, from its results directory.
fn night_record(
    a: &NightArgs,
    e: &Entry,
    out: &Path,
    outcome: &crate::run::Outcome,
    wall: f64,
    prov: &Provenance,
) -> Result<NightRecord, Error> {
    let mut table = ScoreTable::from_results(e.family.clone(), out)?;
    let sel = SelectionFile::load(&e.selection, &e.family)?;
    table.use_selection(&sel, &e.selection);
    let mut methods = BTreeMap::new();
    let mut complete = outcome.problems().is_none();
    for m in &e.methods {
        let name = m.to_string();
        let mine: Vec<&crate::results::JobRecord> = outcome.records.iter().filter(|r| r.method == *m).collect();
        let ok: Vec<&&crate::results::JobRecord> = mine.iter().filter(|r| !r.status.needs_attention()).collect();
        let (steps, secs) = ok.iter().fold((0u64, 0f64), |(s, t), r| (s + r.train_steps, t + r.train_seconds));
        let Some(mi) = table.methods.iter().position(|x| *x == name) else {
            complete = false;
            continue;
        };
        let means = match table.complete_means(mi) {
            Ok(v) => v,
            Err(_) => {
                complete = false;
                continue;
            }
        };
        let p = &table.importance;
        let seeds = &table.scores[mi];
        let (ci_low, ci_high) = stats::bootstrap_ci(p, seeds, REPS, 0.95, 0);
        // Seed s alone: its score at every weighted point (where every point has one).
        let seed_estimates = (0..e.seeds as usize)
            .filter(|&s| (0..p.len()).all(|j| p[j] == 0.0 || seeds[j].len() > s))
            .map(|s| (0..p.len()).map(|j| if p[j] > 0.0 { p[j] * seeds[j][s] } else { 0.0 }).sum::<f64>())
            .collect();
        methods.insert(
            name,
            MethodNight {
                estimate: stats::overall(p, &means),
                ci_low,
                ci_high,
                seed_estimates,
                steps_per_second: if secs > 0.0 { steps as f64 / secs } else { 0.0 },
                jobs: mine.len(),
                failed: mine.len() - ok.len(),
            },
        );
    }
    Ok(NightRecord {
        night: a.night.clone(),
        label: a.label.clone(),
        entry: e.name.clone(),
        family: e.family.name.clone(),
        recorded_at: timestamp(),
        provenance: prov.clone(),
        settings_hash: e.settings_hash.clone(),
        rule: e.rule,
        complete,
        wall_seconds: wall,
        methods,
    })
}

/// Now, UTC, RFC 3339 to the second.
fn timestamp() -> String {
    let secs = crate::results::record::now();
    let t = secs % 86_400;
    format!("{}T{:02}:{:02}:{:02}Z", crate::results::record::today(), t / 3600, t % 3600 / 60, t % 60)
}
