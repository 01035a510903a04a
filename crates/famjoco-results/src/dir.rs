//! A results directory held by a run: adopting or creating it (never a directory of
//! someone else's files), the run lock, the family copy, the sweep of interrupted
//! writes, and writing specs and records. It survives being killed at any moment:
//! every file is written atomically, and a rerun of the same command resumes where it
//! stopped.

use crate::lock;
use crate::{JobRecord, JobSpec, Layout, ResultsError};
use famjoco_atomic::write as write_atomic;
use famjoco_family::Family;
use std::fs::File;
use std::path::{Path, PathBuf};

/// A results directory held by this run (the run lock is released on drop).
pub struct ResultsDir {
    layout: Layout,
    _lock: File,
}

impl ResultsDir {
    /// Make or reopen `out` for `family`: refuse a directory that is not famjoco's, one
    /// another run holds, one of another family, or — unless `live_ok` (a batch
    /// system's tasks may be running) — one with live jobs of an earlier run; then copy
    /// the family (and selection) in, and sweep interrupted writes (not while jobs may
    /// be writing them).
    pub fn open(out: &Path, family: &Family, selection: Option<&str>, live_ok: bool) -> Result<ResultsDir, ResultsError> {
        let layout = Layout::new(out);
        adopt(&layout)?;
        real_dir(&layout.records_dir())?;
        real_dir(&layout.jobs_dir())?;
        let lock = lock::hold_run_lock(&layout)?;
        let quiet = match lock::no_live_jobs(&layout) {
            Err(e) if !live_ok => return Err(e),
            r => r.is_ok(),
        };
        let marker = format!("famjoco results directory (famjoco {})\n", env!("CARGO_PKG_VERSION"));
        write_atomic(&layout.marker(), marker.as_bytes()).map_err(|e| ResultsError::io(out, e))?;
        copy_family(&layout, family)?;
        if let Some(sel) = selection {
            write_atomic(&layout.selection_file(), sel.as_bytes()).map_err(|e| ResultsError::io(out, e))?;
        }
        if quiet {
            sweep(&layout);
        }
        Ok(ResultsDir { layout, _lock: lock })
    }

    pub fn layout(&self) -> &Layout {
        &self.layout
    }

    /// Save a job's spec in its (real) job directory, where the job process reads it.
    pub fn write_spec(&self, spec: &JobSpec) -> Result<PathBuf, ResultsError> {
        let key = spec.key();
        let dir = self.layout.job_dir(&key);
        real_dir(&dir)?;
        let mut bytes = serde_json::to_vec_pretty(spec).expect("specs serialize");
        bytes.push(b'\n');
        let path = self.layout.job_spec(&key);
        write_atomic(&path, &bytes).map_err(|e| ResultsError::io(&dir, e))?;
        Ok(path)
    }
}

/// Write a record atomically (a record exists exactly when its job finished).
pub fn write_record(path: &Path, rec: &JobRecord) -> Result<(), ResultsError> {
    let mut bytes = serde_json::to_vec_pretty(rec).expect("records serialize");
    bytes.push(b'\n');
    write_atomic(path, &bytes).map_err(|e| ResultsError::io(path, e))
}

/// The family a results directory recorded (its `family.toml`).
pub fn recorded_family(layout: &Layout) -> Result<Family, ResultsError> {
    let f = layout.family_file();
    if !f.exists() {
        return Err(ResultsError::NoFamily(layout.root().display().to_string()));
    }
    Ok(Family::from_file(&f)?)
}

/// `out` may be new, empty, or famjoco's; never a directory of someone else's files.
fn adopt(layout: &Layout) -> Result<(), ResultsError> {
    let out = layout.root();
    match std::fs::read_dir(out) {
        Ok(mut entries) => {
            if entries.next().is_some() && !layout.is_results_dir() {
                return Err(ResultsError::NotFamjoco(out.display().to_string()));
            }
            Ok(())
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => std::fs::create_dir_all(out).map_err(|e| ResultsError::io(out, e)),
        Err(e) if e.kind() == std::io::ErrorKind::NotADirectory => Err(ResultsError::NotADirectory(out.display().to_string())),
        Err(e) => Err(ResultsError::io(out, e)),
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
fn family_text(f: &Family) -> (String, String) {
    let base = model_copy_name(&f.model);
    if base == f.model {
        return (f.text.clone(), base);
    }
    let mut t: toml::Table = toml::from_str(&f.text).expect("a loaded family file is TOML");
    t.insert("model".into(), toml::Value::String(base.clone()));
    (toml::to_string(&t).expect("a TOML table serializes"), base)
}

/// Copy the family (and its model) in, or check that the copy there is the same.
fn copy_family(layout: &Layout, family: &Family) -> Result<(), ResultsError> {
    let (text, model_name) = family_text(family);
    let fam_path = layout.family_file();
    if fam_path.exists() {
        let old = std::fs::read_to_string(&fam_path).map_err(|e| ResultsError::io(&fam_path, e))?;
        if old != text {
            let name = Family::parse(&old, &fam_path.display().to_string(), Some(layout.root()))
                .map(|f| f.name)
                .unwrap_or_else(|_| "unreadable".into());
            return Err(ResultsError::OtherFamily { path: fam_path.display().to_string(), name });
        }
        return Ok(());
    }
    let root = layout.root();
    write_atomic(&root.join(&model_name), family.model_xml.as_bytes()).map_err(|e| ResultsError::io(root, e))?;
    write_atomic(&fam_path, text.as_bytes()).map_err(|e| ResultsError::io(&fam_path, e))
}

/// A directory famjoco writes into must be a real directory inside the results, not a
/// link that would take the writes (or the sweep) elsewhere.
fn real_dir(dir: &Path) -> Result<(), ResultsError> {
    match std::fs::symlink_metadata(dir) {
        Ok(m) if m.file_type().is_symlink() => Err(ResultsError::Link(dir.display().to_string())),
        Ok(m) if !m.is_dir() => Err(ResultsError::NotDir(dir.display().to_string())),
        Ok(_) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => std::fs::create_dir(dir).map_err(|e| ResultsError::io(dir, e)),
        Err(e) => Err(ResultsError::io(dir, e)),
    }
}

/// Remove the temporary files of writes a kill interrupted: only names famjoco makes
/// ([`famjoco_atomic::is_temp_name`]), only regular files, in `records/` and in each
/// real job directory; symbolic links are never followed or removed.
fn sweep(layout: &Layout) {
    let mut dirs = vec![layout.records_dir()];
    for e in std::fs::read_dir(layout.jobs_dir()).into_iter().flatten().flatten() {
        if e.file_type().is_ok_and(|t| t.is_dir()) {
            dirs.push(e.path());
        }
    }
    for dir in dirs {
        for e in std::fs::read_dir(&dir).into_iter().flatten().flatten() {
            let temp = e.file_name().to_str().is_some_and(famjoco_atomic::is_temp_name);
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
