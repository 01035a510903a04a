//! The history store: `history.jsonl` in a history directory, one record per (night,
//! label, entry), rewritten atomically on every change.

use super::{io, HistoryError, NightRecord};
use std::path::{Path, PathBuf};

/// The history file inside a history directory.
pub const HISTORY_FILE: &str = "history.jsonl";

/// A history directory's records, in night order.
pub struct History {
    pub dir: PathBuf,
    pub records: Vec<NightRecord>,
}

impl History {
    pub fn path(dir: &Path) -> PathBuf {
        dir.join(HISTORY_FILE)
    }

    /// Read `dir`'s history (empty if it has none yet).
    pub fn load(dir: &Path) -> Result<History, HistoryError> {
        let path = History::path(dir);
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => String::new(),
            Err(e) => return Err(io(&path, e)),
        };
        let mut records = Vec::new();
        for (i, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
            let r: NightRecord = serde_json::from_str(line).map_err(|e| HistoryError::Bad {
                file: path.display().to_string(),
                msg: format!("line {}: not a night record: {e}", i + 1),
            })?;
            records.push(r);
        }
        let mut h = History { dir: dir.to_path_buf(), records };
        h.sort();
        Ok(h)
    }

    fn sort(&mut self) {
        self.records.sort_by(|a, b| (&a.night, &a.label, &a.entry).cmp(&(&b.night, &b.label, &b.entry)));
    }

    /// Add `r`, replacing the record of the same night, label and entry, and write
    /// the file atomically.
    pub fn upsert(&mut self, r: NightRecord) -> Result<(), HistoryError> {
        self.records.retain(|x| !(x.night == r.night && x.label == r.label && x.entry == r.entry));
        self.records.push(r);
        self.sort();
        let path = History::path(&self.dir);
        std::fs::create_dir_all(&self.dir).map_err(|e| io(&self.dir, e))?;
        let mut text = String::new();
        for r in &self.records {
            text += &serde_json::to_string(r).expect("night records serialize");
            text.push('\n');
        }
        famjoco_atomic::write(&path, text.as_bytes()).map_err(|e| io(&path, e))
    }
}
