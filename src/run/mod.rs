//! `famjoco run`: train and evaluate every selected (point, method, seed) job of a
//! family, in parallel worker processes, into a results directory that survives being
//! killed at any moment and resumes where it stopped.
//!
//! Layout of a results directory `OUT`:
//! - `family.toml` (+ its model file): the family, so the directory is self-contained;
//! - `records/p0007-sac-s0.json`: one record per finished job, written atomically by
//!   the job as its last act (see [`record`]);
//! - `jobs/p0007-sac-s0/`: the job's spec, saved policy, full network state, log;
//! - `selection.toml` when the run used `--selection`.
//!
//! A rerun of the same command skips jobs with a record and redoes the others.

pub mod job;
pub mod record;
pub mod replay;

use crate::agents::{AgentError, Hyper, Method};
use crate::aggregate::select::SelectionFile;
use crate::atomic::write as write_atomic;
use crate::family::{Family, TaskKind};
use crate::point_model::{compile_base, compile_point};
use record::{job_dir, job_key, record_path, JobRecord, JobSpec, JobStatus, Settings};
use std::collections::{BTreeMap, VecDeque};
use std::io::{BufRead, BufReader, Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::Instant;

#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// Bad flags, files or settings (exit status 2).
    #[error("{0}")]
    Usage(String),
    #[error("{path}: {err}")]
    Io { path: String, err: std::io::Error },
    #[error(transparent)]
    Family(#[from] crate::family::FamilyError),
    #[error(transparent)]
    Point(#[from] crate::point_model::PointError),
    #[error(transparent)]
    Task(#[from] crate::tasks::TaskError),
    #[error(transparent)]
    Agent(#[from] AgentError),
    #[error(transparent)]
    Selection(#[from] crate::aggregate::select::SelectionError),
    #[error(transparent)]
    Recording(#[from] crate::recording::RecordingError),
    /// Some jobs did not finish or failed; everything else is saved.
    #[error("{0}")]
    Incomplete(String),
}

impl RunError {
    pub fn io(path: &Path, err: std::io::Error) -> RunError {
        RunError::Io { path: path.display().to_string(), err }
    }
    /// Whether the error is the user's input (exit status 2).
    pub fn is_usage(&self) -> bool {
        match self {
            RunError::Usage(_) | RunError::Family(_) | RunError::Point(_) | RunError::Task(_) | RunError::Selection(_) => true,
            RunError::Agent(a) => matches!(a, AgentError::UnknownMethod(_) | AgentError::Config { .. }),
            _ => false,
        }
    }
}

/// Which points to run.
#[derive(Debug, Clone)]
pub enum Points {
    /// `all`, or a comma list of ids and special names.
    Ids(String),
    /// A selection file written by `famjoco select`.
    Selection(PathBuf),
}

/// Everything `famjoco run` was asked.
#[derive(Debug, Clone)]
pub struct RunArgs {
    pub family: Family,
    pub methods: Vec<String>,
    pub points: Points,
    pub seeds: u64,
    pub steps: u64,
    pub eval_episodes: usize,
    pub workers: usize,
    pub threads: usize,
    pub out: PathBuf,
    pub device: String,
    pub hyper_file: Option<PathBuf>,
    pub sets: Vec<String>,
    pub retry_failed: bool,
    /// Per-job rerun recording: `save`, `spawn` or `off`.
    pub rerun: String,
}

struct Job {
    point: usize,
    method: Method,
    seed: u64,
    settings: Settings,
    key: String,
}

/// Resolve the point list.
/// The points to run, and for a selection its text (copied into the results) and weights.
type Resolved = (Vec<usize>, Option<(String, Vec<(usize, f64)>)>);

fn resolve_points(f: &Family, p: &Points) -> Result<Resolved, RunError> {
    match p {
        Points::Ids(s) if s.trim() == "all" => Ok(((0..f.points.len()).collect(), None)),
        Points::Ids(s) => {
            let mut ids = Vec::new();
            for tok in s.split(',').map(str::trim).filter(|t| !t.is_empty()) {
                let id = f.point(tok)?.id;
                if !ids.contains(&id) {
                    ids.push(id);
                }
            }
            if ids.is_empty() {
                return Err(RunError::Usage("--points: give `all`, point ids or nominal/generic/simplified".into()));
            }
            Ok((ids, None))
        }
        Points::Selection(path) => {
            let weights: Vec<(usize, f64)> = SelectionFile::load(path, f)?.chosen().into_iter().map(|c| (c.id, c.weight)).collect();
            let mut ids: Vec<usize> = weights.iter().map(|w| w.0).collect();
            ids.sort_unstable();
            ids.dedup();
            let text = std::fs::read_to_string(path).map_err(|e| RunError::io(path, e))?;
            Ok((ids, Some((text, weights))))
        }
    }
}

/// Hyper-parameters per method: defaults < `--hyper FILE` tables < `--set m.key=value`.
fn resolve_hyper(methods: &[Method], file: Option<&Path>, sets: &[String]) -> Result<BTreeMap<Method, Hyper>, RunError> {
    let table: Option<(String, toml::Table)> = match file {
        None => None,
        Some(p) => {
            let text = std::fs::read_to_string(p).map_err(|e| RunError::Usage(format!("--hyper {}: cannot read the hyper-parameter file: {e}", p.display())))?;
            let t: toml::Table = toml::from_str(&text).map_err(|e| RunError::Usage(format!("{}: {}", p.display(), e.message())))?;
            for k in t.keys() {
                if Method::parse(k).is_err() {
                    return Err(RunError::Usage(format!("{}: unknown method table [{k}] (known: sac, td3, ppo, trpo)", p.display())));
                }
            }
            Some((p.display().to_string(), t))
        }
    };
    let mut per: BTreeMap<Method, Vec<(String, String)>> = BTreeMap::new();
    for s in sets {
        let (lhs, value) = s.split_once('=').ok_or_else(|| RunError::Usage(format!("--set {s}: expected METHOD.KEY=VALUE")))?;
        let (m, key) = lhs.split_once('.').ok_or_else(|| RunError::Usage(format!("--set {s}: expected METHOD.KEY=VALUE")))?;
        let m = Method::parse(m)?;
        if !methods.contains(&m) {
            return Err(RunError::Usage(format!("--set {s}: {m} is not among --methods")));
        }
        per.entry(m).or_default().push((key.trim().to_string(), value.trim().to_string()));
    }
    let mut out = BTreeMap::new();
    for &m in methods {
        let sub = match &table {
            Some((name, t)) => match t.get(m.name()) {
                Some(toml::Value::Table(tt)) => Some((name.as_str(), tt)),
                Some(_) => return Err(RunError::Usage(format!("{name}: [{m}] must be a table"))),
                None => None,
            },
            None => None,
        };
        let h = Hyper::resolve(m, sub, per.get(&m).map(|v| v.as_slice()).unwrap_or(&[]))?;
        out.insert(m, h);
    }
    Ok(out)
}

/// Names famjoco writes at the top of a results directory; a model copy may not take one.
const RESERVED: &[&str] = &["family.toml", "selection.toml", "records", "jobs", MARKER, ".lock", JOBS_LOCK, "run.rrd", "slurm"];

/// The file that marks a directory as famjoco's: `--out` adopts only such a directory
/// (or an empty or new one), never a directory of someone else's files.
const MARKER: &str = ".famjoco-results";

/// Every job process of a results directory holds a shared lock on this file while it
/// lives, so a run can tell that jobs of an earlier run are still alive.
pub const JOBS_LOCK: &str = ".jobs.lock";

/// The name of the model copy in a results directory: the model's base name when it is
/// an `.xml` name famjoco does not use itself, else `model.xml`.
fn model_copy_name(model: &str) -> String {
    let base = Path::new(model).file_name().and_then(|n| n.to_str()).unwrap_or("");
    if base.to_ascii_lowercase().ends_with(".xml") && !base.starts_with('.') && !RESERVED.contains(&base) {
        base.to_string()
    } else {
        "model.xml".to_string()
    }
}

/// The family file as recorded in a results directory: its text, with `model` pointing
/// at the copy of the model next to it.
fn recorded_family(f: &Family) -> Result<(String, String), RunError> {
    let base = model_copy_name(&f.model);
    if base == f.model {
        return Ok((f.text.clone(), base));
    }
    let mut t: toml::Table = toml::from_str(&f.text).map_err(|e| RunError::Usage(e.to_string()))?;
    t.insert("model".into(), toml::Value::String(base.clone()));
    Ok((toml::to_string(&t).map_err(|e| RunError::Usage(e.to_string()))?, base))
}

/// Is `out` a results directory famjoco made? Its marker, or (directories made before
/// the marker existed) a family copy, a records directory and the run lock together.
fn is_results_dir(out: &Path) -> bool {
    out.join(MARKER).is_file() || (out.join("family.toml").is_file() && out.join("records").is_dir() && out.join(".lock").is_file())
}

/// A directory famjoco writes into must be a real directory inside `out`, not a link
/// that would take the writes (or the sweep) elsewhere.
fn real_dir(dir: &Path) -> Result<(), RunError> {
    match std::fs::symlink_metadata(dir) {
        Ok(m) if m.file_type().is_symlink() => Err(RunError::Usage(format!(
            "{}: is a symbolic link; famjoco writes only inside its results directory: remove the link",
            dir.display()
        ))),
        Ok(m) if !m.is_dir() => Err(RunError::Usage(format!("{}: exists and is not a directory", dir.display()))),
        Ok(_) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => std::fs::create_dir(dir).map_err(|e| RunError::io(dir, e)),
        Err(e) => Err(RunError::io(dir, e)),
    }
}

/// Remove the temporary files of writes a kill interrupted: only names famjoco makes
/// ([`crate::atomic::is_temp_name`]), only regular files, in `records/` and in each real
/// job directory; symbolic links are never followed or removed.
fn sweep(out: &Path) {
    let mut dirs = vec![out.join("records")];
    for e in std::fs::read_dir(out.join("jobs")).into_iter().flatten().flatten() {
        if e.file_type().is_ok_and(|t| t.is_dir()) {
            dirs.push(e.path());
        }
    }
    for dir in dirs {
        for e in std::fs::read_dir(&dir).into_iter().flatten().flatten() {
            let temp = e.file_name().to_str().is_some_and(crate::atomic::is_temp_name);
            if temp && e.file_type().is_ok_and(|t| t.is_file()) {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
}

/// `OUT/.jobs.lock`, opened (created if needed) for locking, with its path.
pub(crate) fn jobs_lock_file(out: &Path) -> Result<(std::fs::File, PathBuf), RunError> {
    let p = out.join(JOBS_LOCK);
    let f = std::fs::OpenOptions::new().create(true).truncate(false).write(true).open(&p).map_err(|e| RunError::io(&p, e))?;
    Ok((f, p))
}

/// Refuse to start while job processes of an earlier run of `out` are alive (they hold
/// [`JOBS_LOCK`] shared): a resume must not race an orphan for the same record.
fn no_live_jobs(out: &Path) -> Result<(), RunError> {
    let (f, p) = jobs_lock_file(out)?;
    match f.try_lock() {
        Ok(()) => Ok(()), // released when `f` drops, before any job starts
        Err(_) => Err(RunError::Usage(format!(
            "{}: job processes of an earlier run are still alive (they hold {}); wait for them to stop, or stop them, then resume",
            out.display(),
            p.display()
        ))),
    }
}

/// Make or reopen the results directory; returns the lock that keeps a second run out.
fn prepare_out(a: &RunArgs, selection: Option<&str>) -> Result<std::fs::File, RunError> {
    let out = &a.out;
    match std::fs::read_dir(out) {
        Ok(mut entries) => {
            if entries.next().is_some() && !is_results_dir(out) {
                return Err(RunError::Usage(format!(
                    "{}: exists, is not empty and is not a famjoco results directory; choose a new or empty --out (famjoco never writes among files it did not make)",
                    out.display()
                )));
            }
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => std::fs::create_dir_all(out).map_err(|e| RunError::io(out, e))?,
        Err(e) if e.kind() == std::io::ErrorKind::NotADirectory => return Err(RunError::Usage(format!("{}: --out exists and is not a directory", out.display()))),
        Err(e) => return Err(RunError::io(out, e)),
    }
    real_dir(&out.join("records"))?;
    real_dir(&out.join("jobs"))?;
    let lock_path = out.join(".lock");
    let lock = std::fs::OpenOptions::new().create(true).truncate(false).write(true).open(&lock_path).map_err(|e| RunError::io(&lock_path, e))?;
    if lock.try_lock().is_err() {
        return Err(RunError::Usage(format!("{}: another famjoco run is using this results directory", out.display())));
    }
    no_live_jobs(out)?;
    write_atomic(&out.join(MARKER), format!("famjoco results directory (famjoco {})\n", env!("CARGO_PKG_VERSION")).as_bytes()).map_err(|e| RunError::io(out, e))?;
    let (text, model_name) = recorded_family(&a.family)?;
    let fam_path = out.join("family.toml");
    if fam_path.exists() {
        let old = std::fs::read_to_string(&fam_path).map_err(|e| RunError::io(&fam_path, e))?;
        if old != text {
            return Err(RunError::Usage(format!(
                "{}: this results directory holds another family file (`{}`): resume with the same family, or choose another --out",
                fam_path.display(),
                Family::parse(&old, &fam_path.display().to_string(), Some(out)).map(|f| f.name).unwrap_or_else(|_| "unreadable".into())
            )));
        }
    } else {
        write_atomic(&out.join(&model_name), a.family.model_xml.as_bytes()).map_err(|e| RunError::io(out, e))?;
        write_atomic(&fam_path, text.as_bytes()).map_err(|e| RunError::io(&fam_path, e))?;
    }
    if let Some(sel) = selection {
        write_atomic(&out.join("selection.toml"), sel.as_bytes()).map_err(|e| RunError::io(out, e))?;
    }
    sweep(out);
    Ok(lock)
}

/// What a finished run reports.
pub struct Summary {
    pub records: Vec<JobRecord>,
    pub points: Vec<usize>,
    pub methods: Vec<Method>,
    pub weights: Option<Vec<(usize, f64)>>,
}

pub fn run(a: &RunArgs) -> Result<Summary, RunError> {
    let f = &a.family;
    if f.task == TaskKind::External {
        return Err(RunError::Usage(format!("family `{}` is external (scores come from elsewhere): there is nothing to train", f.name)));
    }
    if a.seeds == 0 || a.steps == 0 || a.eval_episodes == 0 || a.workers == 0 || a.threads == 0 {
        return Err(RunError::Usage("--seeds, --steps, --eval-episodes, --workers and --threads must be at least 1".into()));
    }
    if crate::recording::Mode::parse(&a.rerun).is_none() {
        return Err(RunError::Usage(format!("--rerun {}: expected save, spawn or off", a.rerun)));
    }
    if a.rerun == "spawn" && !crate::recording::viewer_on_path() {
        return Err(RunError::Usage(format!(
            "--rerun spawn: no `rerun` viewer on PATH; install the one matching these recordings (`pip install rerun-sdk=={}`) or use --rerun save",
            crate::recording::RERUN_VERSION
        )));
    }
    let mut methods = Vec::new();
    for m in &a.methods {
        let m = Method::parse(m)?;
        if !methods.contains(&m) {
            methods.push(m);
        }
    }
    if methods.is_empty() {
        return Err(RunError::Usage("--methods: name at least one of sac, td3, ppo, trpo".into()));
    }
    job::device(&a.device)?;
    let hyper = resolve_hyper(&methods, a.hyper_file.as_deref(), &a.sets)?;
    let (points, selection) = resolve_points(f, &a.points)?;
    let (selection_text, weights) = match selection {
        Some((text, w)) => (Some(text), Some(w)),
        None => (None, None),
    };

    // A context MuJoCo rejects fails here, before any training.
    let base = compile_base(f)?;
    for &p in &points {
        compile_point(f, &base, &f.points[p])?;
    }

    let _lock = prepare_out(a, selection_text.as_deref())?;
    let fam_file = a.out.join("family.toml");

    // Jobs, and what is already finished.
    let mut todo = VecDeque::new();
    let mut records = Vec::new();
    let mut total = 0usize;
    for &p in &points {
        for &m in &methods {
            for seed in 0..a.seeds {
                total += 1;
                let key = job_key(p, m.name(), seed);
                let rp = record_path(&a.out, &key);
                let settings = Settings { steps: a.steps, eval_episodes: a.eval_episodes, hyper: hyper[&m].to_json() };
                if rp.exists() {
                    let text = std::fs::read_to_string(&rp).map_err(|e| RunError::io(&rp, e))?;
                    match serde_json::from_str::<JobRecord>(&text) {
                        Ok(r) => {
                            if r.settings != settings {
                                return Err(RunError::Usage(format!(
                                    "{}: this job finished with other settings than this run asks for ({}): resume with the same flags, or choose another --out",
                                    rp.display(),
                                    settings_diff(&r.settings, &settings)
                                )));
                            }
                            if !(a.retry_failed && r.status != JobStatus::Ok) {
                                records.push(r);
                                continue;
                            }
                        }
                        // A damaged record is redone only when asked: it may be the
                        // only trace of a long job.
                        Err(_) if a.retry_failed => {}
                        Err(e) => return Err(RunError::Usage(format!("{}: {}", rp.display(), crate::aggregate::damaged_record(&e)))),
                    }
                }
                let dir = job_dir(&a.out, &key);
                real_dir(&dir)?;
                let spec = JobSpec {
                    family_file: fam_file.clone(),
                    point: p,
                    method: m.name().into(),
                    seed,
                    settings: settings.clone(),
                    device: a.device.clone(),
                    threads: a.threads,
                    rerun: a.rerun.clone(),
                    record: rp,
                    dir: dir.clone(),
                };
                let mut bytes = serde_json::to_vec_pretty(&spec).expect("spec serializes");
                bytes.push(b'\n');
                write_atomic(&dir.join("spec.json"), &bytes).map_err(|e| RunError::io(&dir, e))?;
                todo.push_back(Job { point: p, method: m, seed, settings, key });
            }
        }
    }

    // Jobs that failed in an earlier run (and are not redone now) still make the run
    // incomplete: the exit status says so every time, not only the first.
    let earlier_failed: Vec<String> =
        records.iter().filter(|r| r.status.needs_attention()).map(|r| format!("{}: {} (an earlier run)", job_key(r.point, &r.method, r.seed), r.reason.clone().unwrap_or_default())).collect();
    let already = records.len();
    let n_todo = todo.len();
    if n_todo > 0 {
        eprintln!(
            "famjoco run: {} — {} jobs ({} points × {} methods × {} seeds), {} already finished, {} to run on {} worker(s) × {} torch thread(s), {} env-steps each → {}",
            f.name,
            total,
            points.len(),
            methods.len(),
            a.seeds,
            already,
            n_todo,
            a.workers.min(n_todo),
            a.threads,
            a.steps,
            a.out.display()
        );
    }
    let finished = run_jobs(a, todo, total, already)?;
    let mut unfinished = Vec::new();
    let mut failed = earlier_failed;
    for (key, r) in finished {
        match r {
            Some(r) => {
                if r.status.needs_attention() {
                    failed.push(format!("{key}: {}", r.reason.clone().unwrap_or_default()));
                }
                records.push(r);
            }
            None => unfinished.push(key),
        }
    }
    records.sort_by(|x, y| (x.point, &x.method, x.seed).cmp(&(y.point, &y.method, y.seed)));
    let summary = Summary { records, points, methods, weights };
    if !unfinished.is_empty() || !failed.is_empty() {
        let mut msg = String::new();
        if !failed.is_empty() {
            msg += &format!("{} job(s) failed or ran on unstable physics (records kept; `--retry-failed` redoes them):\n  {}\n", failed.len(), failed.join("\n  "));
        }
        if !unfinished.is_empty() {
            msg += &format!("{} job(s) did not finish ({}): rerun the same command to redo them\n", unfinished.len(), unfinished.join(", "));
        }
        print_table(&a.family, &summary, &mut std::io::stdout().lock()).ok();
        return Err(RunError::Incomplete(msg.trim_end().to_string()));
    }
    Ok(summary)
}

/// What differs between a recorded job's settings and the asked ones, key by key:
/// `steps 1024 → 2048; hyper.lr 0.0003 → 0.001`.
fn settings_diff(old: &Settings, new: &Settings) -> String {
    let mut d = Vec::new();
    if old.steps != new.steps {
        d.push(format!("steps {} → {}", old.steps, new.steps));
    }
    if old.eval_episodes != new.eval_episodes {
        d.push(format!("eval episodes {} → {}", old.eval_episodes, new.eval_episodes));
    }
    let none = serde_json::Value::String("(absent)".into());
    match (old.hyper.as_object(), new.hyper.as_object()) {
        (Some(o), Some(n)) => {
            let keys: std::collections::BTreeSet<&String> = o.keys().chain(n.keys()).collect();
            for k in keys {
                let (a, b) = (o.get(k).unwrap_or(&none), n.get(k).unwrap_or(&none));
                if a != b {
                    d.push(format!("hyper.{k} {a} → {b}"));
                }
            }
        }
        _ if old.hyper != new.hyper => d.push(format!("hyper {} → {}", old.hyper, new.hyper)),
        _ => {}
    }
    format!("recorded → asked: {}", d.join("; "))
}

/// Run the jobs on `a.workers` worker threads, each driving one job process at a time.
/// Returns each job's record, or `None` when its process was killed.
fn run_jobs(a: &RunArgs, todo: VecDeque<Job>, total: usize, already: usize) -> Result<Vec<(String, Option<JobRecord>)>, RunError> {
    if todo.is_empty() {
        return Ok(Vec::new());
    }
    let exe = std::env::current_exe().map_err(|e| RunError::Usage(format!("cannot find the famjoco executable: {e}")))?;
    let n = todo.len();
    let bar = indicatif::ProgressBar::new(n as u64 * a.steps);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{msg} [{bar:30}] {human_pos}/{human_len} env-steps ({per_sec}, ETA {eta})")
            .expect("static template")
            .progress_chars("=> "),
    );
    let done = AtomicU64::new(0);
    bar.set_message(format!("jobs {already}/{total}"));
    let queue = Mutex::new(todo);
    let results = Mutex::new(Vec::new());
    let t0 = Instant::now();
    std::thread::scope(|s| {
        for _ in 0..a.workers.min(n) {
            s.spawn(|| loop {
                let Some(job) = queue.lock().unwrap().pop_front() else { break };
                let r = run_one(a, &exe, &job, &bar);
                let k = done.fetch_add(1, Ordering::SeqCst) + 1;
                bar.set_message(format!("jobs {}/{total}", already as u64 + k));
                let line = match &r {
                    Some(r) => describe_record(r),
                    None => "killed before it finished (no record; a rerun redoes it)".into(),
                };
                bar.suspend(|| eprintln!("[{}/{}] {}: {} ({:.0} s into the run)", already as u64 + k, total, job.key, line, t0.elapsed().as_secs_f64()));
                results.lock().unwrap().push((job.key.clone(), r));
            });
        }
    });
    bar.finish_and_clear();
    Ok(results.into_inner().unwrap())
}

fn describe_record(r: &JobRecord) -> String {
    match r.status {
        JobStatus::Ok => format!(
            "ok, score {:.4} (return {:.1}) in {:.0} s, {:.0} env-steps/s",
            r.score.unwrap_or(f64::NAN),
            r.mean_return.unwrap_or(f64::NAN),
            r.wall_seconds,
            r.steps_per_second
        ),
        s => format!("{s}: {}", r.reason.clone().unwrap_or_default()),
    }
}

/// One job process: progress from its stdout, its stderr kept in the job's log.
fn run_one(a: &RunArgs, exe: &Path, job: &Job, bar: &indicatif::ProgressBar) -> Option<JobRecord> {
    let dir = job_dir(&a.out, &job.key);
    let rp = record_path(&a.out, &job.key);
    let _ = std::fs::remove_file(&rp); // only reached for unfinished or retried jobs
    let spawned = Command::new(exe)
        .arg("job")
        .arg(dir.join("spec.json"))
        .env(job::RUN_PID_ENV, std::process::id().to_string())
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn();
    let mut child = match spawned {
        Ok(c) => c,
        Err(e) => return Some(failed_record(a, job, format!("cannot start the job process: {e}"))),
    };
    let _stdin = child.stdin.take(); // held open: closing it tells the job we are gone
    let mut err = child.stderr.take().unwrap();
    let stderr_reader = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = err.read_to_string(&mut s);
        s
    });
    let mut reported = 0u64;
    for line in BufReader::new(child.stdout.take().unwrap()).lines().map_while(Result::ok) {
        if let Some(v) = line.strip_prefix("progress ").and_then(|v| v.trim().parse::<u64>().ok()) {
            if v > reported {
                bar.inc(v - reported);
                reported = v;
            }
        }
    }
    let status = child.wait();
    let stderr = stderr_reader.join().unwrap_or_default();
    let _ = std::fs::write(dir.join("job.log"), &stderr);
    bar.inc(a.steps.saturating_sub(reported));
    match status {
        Ok(st) if st.success() => match std::fs::read_to_string(&rp).ok().and_then(|t| serde_json::from_str::<JobRecord>(&t).ok()) {
            Some(r) => Some(r),
            None => Some(failed_record(a, job, "the job exited without writing its record".into())),
        },
        Ok(st) => match st.code() {
            Some(code) => {
                let last = stderr.lines().rev().find(|l| !l.trim().is_empty()).unwrap_or("no message").trim().to_string();
                let r = failed_record(a, job, format!("exit status {code}: {last}"));
                Some(r)
            }
            None => None, // killed by a signal: unfinished, not failed
        },
        Err(e) => Some(failed_record(a, job, format!("cannot wait for the job process: {e}"))),
    }
}

/// Record a job whose process failed (an engine error, a crash), so the run's results
/// say what happened; `--retry-failed` redoes it.
fn failed_record(a: &RunArgs, job: &Job, reason: String) -> JobRecord {
    let f = &a.family;
    let mut r = JobRecord::blank(f, job.point, job.method.name(), job.seed, job.settings.clone(), &a.device, a.threads);
    r.status = JobStatus::Failed;
    r.reason = Some(reason);
    r.finished_at = record::now();
    let _ = job::write_record(&record_path(&a.out, &job.key), &r);
    r
}

/// Scores per point (rows) and method (columns): the mean normalized score over the
/// seeds that finished `ok`, then the importance-weighted mean per method.
pub fn print_table(f: &Family, s: &Summary, out: &mut impl Write) -> std::io::Result<()> {
    let feats: Vec<&str> = f.features.iter().map(|x| x.name.as_str()).collect();
    writeln!(out, "\n{} — score: {} ({}; normalized)", f.name, f.score.metric, f.score.direction.word())?;
    write!(out, "{:>6}  {:<28}", "point", feats.join(", "))?;
    for m in &s.methods {
        write!(out, " {:>24}", m.name())?;
    }
    writeln!(out)?;
    let mut per_method: Vec<Vec<(usize, f64)>> = vec![Vec::new(); s.methods.len()];
    for &p in &s.points {
        let ctx: Vec<String> = f.points[p].context.iter().map(|v| format!("{v}")).collect();
        write!(out, "{:>6}  {:<28}", p, ctx.join(", "))?;
        for (mi, m) in s.methods.iter().enumerate() {
            let rs: Vec<&JobRecord> = s.records.iter().filter(|r| r.point == p && r.method == m.name()).collect();
            let ok: Vec<&JobRecord> = rs.iter().copied().filter(|r| r.status == JobStatus::Ok).collect();
            let cell = if ok.is_empty() {
                match rs.first() {
                    Some(r) => r.status.to_string(),
                    None => "-".into(),
                }
            } else {
                let sc = ok.iter().map(|r| r.score.unwrap_or(f64::NAN)).sum::<f64>() / ok.len() as f64;
                let ret = ok.iter().map(|r| r.mean_return.unwrap_or(f64::NAN)).sum::<f64>() / ok.len() as f64;
                per_method[mi].push((p, sc));
                let bad = rs.len() - ok.len();
                format!("{sc:.3} (R {ret:.0}){}", if bad > 0 { format!(" +{bad}!") } else { String::new() })
            };
            write!(out, " {cell:>24}")?;
        }
        writeln!(out)?;
    }
    let label = match &s.weights {
        Some(_) => "selection estimate of E_R",
        None if s.points.len() == f.points.len() => "E_R (importance-weighted)",
        None => "importance-weighted mean over these points",
    };
    write!(out, "{:>6}  {:<28}", "", label)?;
    for pm in &per_method {
        let w = |p: usize| match &s.weights {
            Some(ws) => ws.iter().filter(|(id, _)| *id == p).map(|(_, w)| w).sum::<f64>(),
            None => f.points[p].importance,
        };
        let tw: f64 = pm.iter().map(|(p, _)| w(*p)).sum();
        let v = if tw > 0.0 { pm.iter().map(|(p, x)| w(*p) * x).sum::<f64>() / tw } else { f64::NAN };
        write!(out, " {:>24}", format!("{v:.3}"))?;
    }
    writeln!(out)?;
    writeln!(out, "(cells: mean normalized score over ok seeds, R = mean evaluation return; +n! = n seeds diverged or failed)")?;
    Ok(())
}
