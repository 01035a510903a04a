//! The one owner of a results directory on disk (its layout is
//! [`crate::aggregate::results::Layout`]): adopting or creating it, the run lock and
//! the jobs lock, the family copy, the sweep of interrupted writes, and reading and
//! writing records and specs. It survives being killed at any moment: every file is
//! written atomically, and a rerun of the same command resumes where it stopped.

use super::record::{JobRecord, JobSpec};
use crate::aggregate::results::Layout;
use crate::atomic::write as write_atomic;
use crate::family::Family;
use crate::Error;
use std::fs::File;
use std::path::{Path, PathBuf};

/// A results directory held by this run (the run lock is released on drop).
pub struct ResultsDir {
    layout: Layout,
    _lock: File,
}

impl ResultsDir {
    /// Make or reopen `out` for `family`: refuse a directory that is not famjoco's, one
    /// another run holds, one with live jobs of an earlier run, or one of another
    /// family; then copy the family (and selection), and sweep interrupted writes.
    pub fn open(out: &Path, family: &Family, selection: Option<&str>) -> Result<ResultsDir, Error> {
        ResultsDir::open_with(out, family, selection, false)
    }

    /// As [`ResultsDir::open`]; with `live_ok`, job processes still running (a batch
    /// system's, which hold the jobs lock) do not stop the run, and the sweep of
    /// temporary files is skipped while they do (they may be writing them).
    pub fn open_with(out: &Path, family: &Family, selection: Option<&str>, live_ok: bool) -> Result<ResultsDir, Error> {
        let layout = Layout::new(out);
        adopt(&layout)?;
        real_dir(&layout.records_dir())?;
        real_dir(&layout.jobs_dir())?;
        let lock_path = layout.run_lock();
        let lock = open_lock(&lock_path)?;
        if lock.try_lock().is_err() {
            return Err(Error::Usage(format!("{}: another famjoco run is using this results directory", out.display())));
        }
        let quiet = match no_live_jobs(&layout) {
            Err(e) if !live_ok => return Err(e),
            r => r.is_ok(),
        };
        let marker = format!("famjoco results directory (famjoco {})\n", env!("CARGO_PKG_VERSION"));
        write_atomic(&layout.marker(), marker.as_bytes()).map_err(|e| Error::io(out, e))?;
        copy_family(&layout, family)?;
        if let Some(sel) = selection {
            write_atomic(&layout.selection_file(), sel.as_bytes()).map_err(|e| Error::io(out, e))?;
        }
        if quiet {
            sweep(&layout);
        }
        Ok(ResultsDir { layout, _lock: lock })
    }

    pub fn layout(&self) -> &Layout {
        &self.layout
    }

    /// The record of job `key`, if it finished: `Ok(None)` when there is none,
    /// `Err(text)` when the file does not parse (damage from outside).
    pub fn record(&self, key: &str) -> Result<Option<Result<JobRecord, serde_json::Error>>, Error> {
        let rp = self.layout.record(key);
        if !rp.exists() {
            return Ok(None);
        }
        let text = std::fs::read_to_string(&rp).map_err(|e| Error::io(&rp, e))?;
        Ok(Some(serde_json::from_str(&text)))
    }

    /// Save a job's spec in its (real) job directory, where the job process reads it.
    pub fn write_spec(&self, spec: &JobSpec) -> Result<PathBuf, Error> {
        let key = spec.key();
        let dir = self.layout.job_dir(&key);
        real_dir(&dir)?;
        let mut bytes = serde_json::to_vec_pretty(spec).expect("specs serialize");
        bytes.push(b'\n');
        let path = self.layout.job_spec(&key);
        write_atomic(&path, &bytes).map_err(|e| Error::io(&dir, e))?;
        Ok(path)
    }
}

/// Write a record atomically (a record exists exactly when its job finished).
pub fn write_record(path: &Path, rec: &JobRecord) -> Result<(), Error> {
    let mut bytes = serde_json::to_vec_pretty(rec).expect("records serialize");
    bytes.push(b'\n');
    write_atomic(path, &bytes).map_err(|e| Error::io(path, e))
}

/// `out` may be new, empty, or famjoco's; never a directory of someone else's files.
fn adopt(layout: &Layout) -> Result<(), Error> {
    let out = layout.root();
    match std::fs::read_dir(out) {
        Ok(mut entries) => {
            if entries.next().is_some() && !layout.is_results_dir() {
                return Err(Error::Usage(format!(
                    "{}: exists, is not empty and is not a famjoco results directory; choose a new or empty --out (famjoco never writes among files it did not make)",
                    out.display()
                )));
            }
            Ok(())
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => std::fs::create_dir_all(out).map_err(|e| Error::io(out, e)),
        Err(e) if e.kind() == std::io::ErrorKind::NotADirectory => {
            Err(Error::Usage(format!("{}: --out exists and is not a directory", out.display())))
        }
        Err(e) => Err(Error::io(out, e)),
    }
}

fn open_lock(path: &Path) -> Result<File, Error> {
    std::fs::OpenOptions::new().create(true).truncate(false).write(true).open(path).map_err(|e| Error::io(path, e))
}

/// Hold a shared lock on the directory's jobs lock for the life of a job process: a
/// later run refuses to start while any job of the directory is alive.
pub fn hold_jobs_lock(layout: &Layout) -> Result<File, Error> {
    let p = layout.jobs_lock();
    let f = open_lock(&p)?;
    f.lock_shared().map_err(|e| Error::io(&p, e))?;
    Ok(f)
}

/// Hold the job's own lock exclusively for the life of its process; a second process of
/// the same job (an orphan, a duplicate submission) is refused before it touches the
/// job's files.
pub fn hold_job_lock(layout: &Layout, key: &str) -> Result<File, Error> {
    let p = layout.job_lock(key);
    let f = open_lock(&p)?;
    match f.try_lock() {
        Ok(()) => Ok(f),
        Err(std::fs::TryLockError::WouldBlock) => Err(Error::Usage(format!(
            "job {key}: another process is running it (it holds {}); wait for it to stop, or stop it, then resume",
            p.display()
        ))),
        Err(std::fs::TryLockError::Error(e)) => Err(Error::io(&p, e)),
    }
}

/// Whether a live process holds the job's lock (opened read-only: asking writes nothing).
pub fn job_is_live(layout: &Layout, key: &str) -> bool {
    held_elsewhere(&layout.job_lock(key))
}

/// Whether a `famjoco run` holds the directory's run lock now.
pub fn run_is_live(layout: &Layout) -> bool {
    held_elsewhere(&layout.run_lock())
}

/// Whether another process holds the lock file `path` exclusively (a missing file is
/// not held).
fn held_elsewhere(path: &Path) -> bool {
    match File::open(path) {
        Ok(f) => matches!(f.try_lock_shared(), Err(std::fs::TryLockError::WouldBlock)),
        Err(_) => false,
    }
}

/// Refuse to start while job processes of an earlier run are alive (they hold the jobs
/// lock shared): a resume must not race an orphan for the same record.
fn no_live_jobs(layout: &Layout) -> Result<(), Error> {
    let p = layout.jobs_lock();
    match open_lock(&p)?.try_lock() {
        Ok(()) => Ok(()), // released when the file drops, before any job starts
        Err(_) => Err(Error::Usage(format!(
            "{}: job processes of an earlier run are still alive (they hold {}); wait for them to stop, or stop them, then resume",
            layout.root().display(),
            p.display()
        ))),
    }
}

/// The name of the model copy: the model's base name when it is an `.xml` name famjoco
/// does not use itself, else `model.xml`.
fn model_copy_name(model: &str) -> String {
    let base = Path::new(model).file_name().and_then(|n| n.to_str()).unwrap_or("");
    if base.to_ascii_lowercase().ends_with(".xml") && !base.starts_with('.') && !Layout::RESERVED.contains(&base) {
        base.to_string()
    } else {
        "model.xml".to_string()
    }
}

/// The family file as recorded: its text, with `model` pointing at the copy next to it.
fn recorded_family(f: &Family) -> (String, String) {
    let base = model_copy_name(&f.model);
    if base == f.model {
        return (f.text.clone(), base);
    }
    let mut t: toml::Table = toml::from_str(&f.text).expect("a loaded family file is TOML");
    t.insert("model".into(), toml::Value::String(base.clone()));
    (toml::to_string(&t).expect("a TOML table serializes"), base)
}

/// Copy the family (and its model) in, or check that the copy there is the same.
fn copy_family(layout: &Layout, family: &Family) -> Result<(), Error> {
    let (text, model_name) = recorded_family(family);
    let fam_path = layout.family_file();
    if fam_path.exists() {
        let old = std::fs::read_to_string(&fam_path).map_err(|e| Error::io(&fam_path, e))?;
        if old != text {
            let name = Family::parse(&old, &fam_path.display().to_string(), Some(layout.root()))
                .map(|f| f.name)
                .unwrap_or_else(|_| "unreadable".into());
            return Err(Error::Usage(format!(
                "{}: this results directory holds another family file (`{name}`): resume with the same family, or choose another --out",
                fam_path.display()
            )));
        }
        return Ok(());
    }
    let root = layout.root();
    write_atomic(&root.join(&model_name), family.model_xml.as_bytes()).map_err(|e| Error::io(root, e))?;
    write_atomic(&fam_path, text.as_bytes()).map_err(|e| Error::io(&fam_path, e))
}

/// A directory famjoco writes into must be a real directory inside the results, not a
/// link that would take the writes (or the sweep) elsewhere.
fn real_dir(dir: &Path) -> Result<(), Error> {
    match std::fs::symlink_metadata(dir) {
        Ok(m) if m.file_type().is_symlink() => Err(Error::Usage(format!(
            "{}: is a symbolic link; famjoco writes only inside its results directory: remove the link",
            dir.display()
        ))),
        Ok(m) if !m.is_dir() => Err(Error::Usage(format!("{}: exists and is not a directory", dir.display()))),
        Ok(_) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => std::fs::create_dir(dir).map_err(|e| Error::io(dir, e)),
        Err(e) => Err(Error::io(dir, e)),
    }
}

/// Remove the temporary files of writes a kill interrupted: only names famjoco makes
/// ([`crate::atomic::is_temp_name`]), only regular files, in `records/` and in each real
/// job directory; symbolic links are never followed or removed.
fn sweep(layout: &Layout) {
    let mut dirs = vec![layout.records_dir()];
    for e in std::fs::read_dir(layout.jobs_dir()).into_iter().flatten().flatten() {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_model_copy_never_takes_a_name_famjoco_uses() {
        assert_eq!(model_copy_name("models/pendulum.xml"), "pendulum.xml");
        assert_eq!(model_copy_name("family.toml"), "model.xml");
        assert_eq!(model_copy_name(".hidden.xml"), "model.xml");
        assert_eq!(model_copy_name("weird.txt"), "model.xml");
    }
}
