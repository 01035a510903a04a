//! The one reader of job records, and its one policy for a record that cannot be used.
//!
//! A record is read only under its own job's name (`records/KEY.json`), and must parse
//! as a record of that very job. Records are written atomically, so a file that breaks
//! either rule was made or changed outside famjoco. Three ways, one error each
//! ([`RecordError`]):
//! - **damaged**: it does not parse (a cut or edited file);
//! - **misplaced**: it parses but holds another job's record (a copy under another
//!   name, `p0000-sac-s0 (copy).json`): counting it would count a seed twice;
//! - **foreign**: neither a record nor named as one.
//!
//! The policy, the same for every reader: such a file is never a result and never
//! silently skipped. `famjoco run`, `aggregate`, `report`, `replay`, `nightly` and the
//! run's recording stop with the error, which names the file and the way out (delete a
//! damaged record to redo its job, or `--retry-failed`, which redoes it; move a
//! misplaced or foreign file out of `records/`). `famjoco status`, whose purpose is to
//! look, lists them as damaged and counts their jobs as neither done nor to start.
//! A job process that exits leaving a damaged record is reported with this same error.

use crate::layout::{parse_key, Layout};
use crate::record::JobRecord;
use crate::spec::JobSpec;
use crate::ResultsError;
use std::path::{Path, PathBuf};

/// A record file that cannot be used (see the module's policy).
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("{path}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: not a job record ({detail}); records are written atomically, so it was damaged after famjoco wrote it: delete it to have the next `famjoco run` redo that job, or rerun with --retry-failed")]
    Damaged { path: String, detail: String },
    #[error("{path}: holds the record of job {key}, whose file is records/{key}.json: a stray copy? move it out of records/ (one record per job)")]
    Misplaced { path: String, key: String },
    #[error("{path}: is neither a job record nor named as one (records/KEY.json): move it out of records/")]
    Foreign { path: String },
}

impl RecordError {
    /// Whether the error is in the user's input (exit status 2): a file changed from
    /// outside is; failing to read one (I/O) is not.
    pub fn is_usage(&self) -> bool {
        !matches!(self, RecordError::Io { .. })
    }
    /// The file the error is about.
    pub fn path(&self) -> &str {
        match self {
            RecordError::Io { path, .. }
            | RecordError::Damaged { path, .. }
            | RecordError::Misplaced { path, .. }
            | RecordError::Foreign { path } => path,
        }
    }
    /// Whether the file is a damaged record of its own job (what `--retry-failed` may redo).
    pub fn is_damaged(&self) -> bool {
        matches!(self, RecordError::Damaged { .. })
    }
}

/// Read the record file at `path`, checked against its own name.
pub fn read_file(path: &Path) -> Result<JobRecord, RecordError> {
    let shown = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| RecordError::Io { path: shown.clone(), source })?;
    let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or("");
    let named = parse_key(stem).is_some();
    let r: JobRecord = match serde_json::from_str(&text) {
        Ok(r) => r,
        Err(e) if named => return Err(RecordError::Damaged { path: shown, detail: e.to_string() }),
        Err(_) => return Err(RecordError::Foreign { path: shown }),
    };
    let key = r.key();
    if stem != key {
        return Err(RecordError::Misplaced { path: shown, key });
    }
    Ok(r)
}

/// The record of job `key`, if it finished.
pub fn read(layout: &Layout, key: &str) -> Result<Option<JobRecord>, RecordError> {
    let p = layout.record(key);
    match std::fs::metadata(&p) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(source) => Err(RecordError::Io { path: p.display().to_string(), source }),
        Ok(_) => read_file(&p).map(Some),
    }
}

/// Every record of a results directory, and every record file that cannot be used.
#[derive(Debug, Default)]
pub struct Scan {
    /// Sorted by (point, method, seed).
    pub records: Vec<JobRecord>,
    pub problems: Vec<RecordError>,
}

impl Scan {
    /// The first problem as an error, for the readers that stop on one.
    pub fn checked(self) -> Result<Vec<JobRecord>, RecordError> {
        match self.problems.into_iter().next() {
            Some(e) => Err(e),
            None => Ok(self.records),
        }
    }
}

/// Read every record file of `layout` (none when there is no `records/` yet).
pub fn scan(layout: &Layout) -> Result<Scan, RecordError> {
    let dir = layout.records_dir();
    let files = match layout.record_files() {
        Ok(f) => f,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Scan::default()),
        Err(source) => return Err(RecordError::Io { path: dir.display().to_string(), source }),
    };
    let mut scan = Scan::default();
    for p in files {
        match read_file(&p) {
            Ok(r) => scan.records.push(r),
            Err(e @ RecordError::Io { .. }) => return Err(e),
            Err(e) => scan.problems.push(e),
        }
    }
    scan.records.sort_by(|a, b| (a.point, &a.method, a.seed).cmp(&(b.point, &b.method, b.seed)));
    Ok(scan)
}

/// The spec of every job a run planned in `layout` (`jobs/KEY/spec.json`), sorted.
pub fn specs(layout: &Layout) -> Result<Vec<JobSpec>, ResultsError> {
    let keys = match layout.job_keys() {
        Ok(k) => k,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(ResultsError::io(&layout.jobs_dir(), e)),
    };
    let mut out = Vec::new();
    for key in keys {
        if let Some(s) = spec(&layout.job_spec(&key))? {
            out.push(s);
        }
    }
    out.sort_by(|a, b| (a.point, &a.method, a.seed).cmp(&(b.point, &b.method, b.seed)));
    Ok(out)
}

/// The spec at `path`, if there is one.
pub fn spec(path: &Path) -> Result<Option<JobSpec>, ResultsError> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(ResultsError::io(path, e)),
    };
    let bad = |msg: String| ResultsError::Spec { path: path.display().to_string(), msg };
    let spec: JobSpec = serde_json::from_str(&text).map_err(|e| bad(e.to_string()))?;
    spec.settings.check().map_err(bad)?;
    Ok(Some(spec))
}

/// Job `key`'s record and the path of its saved policy, checked: the record is the
/// job's (by the one reader), and the policy file is the one the job saved (its digest
/// is in the record). What `famjoco replay` and the Python package load.
pub fn job_policy(layout: &Layout, key: &str) -> Result<(JobRecord, PathBuf), ResultsError> {
    let Some(r) = read(layout, key)? else {
        let (path, dir) = (layout.record(key).display().to_string(), layout.root().display().to_string());
        return Err(ResultsError::NoJob { path, dir });
    };
    if let Some(ext) = &r.settings.external {
        return Err(ResultsError::ExternalPolicy { key: key.into(), form: ext.policy.name() });
    }
    let policy = layout.job_policy(key);
    if r.policy.is_none() || !policy.exists() {
        return Err(ResultsError::NoModel { key: key.into(), path: policy.display().to_string(), status: r.status.to_string() });
    }
    if let Some(want) = &r.policy_digest {
        let got = crate::record::file_digest(&policy).map_err(|e| ResultsError::io(&policy, e))?;
        if &got != want {
            let (path, want) = (policy.display().to_string(), want.clone());
            return Err(ResultsError::ForeignPolicy { path, key: key.into(), got, want });
        }
    }
    Ok((r, policy))
}
