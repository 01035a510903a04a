//! Atomic file writes, the one way famjoco writes a file that others read: the bytes go
//! to a temporary file in the same directory, which is fsynced, renamed over the
//! destination, and the directory is fsynced, so a reader (or a crash) sees the old
//! file or the new one, never half of one.
//!
//! Temporary files carry a name only famjoco makes (`.NAME.famjoco-tmp.PID`), so that
//! sweeping the leftovers of a killed write ([`is_temp_name`]) can never touch a file
//! famjoco did not write.

use std::path::{Path, PathBuf};

const MARK: &str = ".famjoco-tmp.";

/// The temporary file a write of `path` goes through: `.NAME.famjoco-tmp.PID` beside it.
pub fn temp_path(path: &Path) -> PathBuf {
    let dir = parent(path);
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("out");
    dir.join(format!(".{name}{MARK}{}", std::process::id()))
}

/// Whether a file name is one of famjoco's temporary files (exactly the
/// [`temp_path`] pattern: a dot, a name, the mark, a process id).
pub fn is_temp_name(name: &str) -> bool {
    let Some(rest) = name.strip_prefix('.') else { return false };
    match rest.rfind(MARK) {
        Some(i) if i > 0 => {
            let pid = &rest[i + MARK.len()..];
            !pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit())
        }
        _ => false,
    }
}

fn parent(path: &Path) -> &Path {
    path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."))
}

/// Make a finished temporary file durable and move it over `path`.
pub fn commit(tmp: &Path, path: &Path) -> std::io::Result<()> {
    std::fs::File::open(tmp)?.sync_all()?;
    std::fs::rename(tmp, path)?;
    // The rename itself is durable only once the directory is synced.
    std::fs::File::open(parent(path))?.sync_all()
}

/// Write `bytes` to `path` atomically (creating the directory if needed).
pub fn write(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    write_with(path, |tmp| std::fs::write(tmp, bytes))
}

/// Like [`write`], for writers that need a path: `fill(tmp)` writes the temporary file.
/// On any error the temporary file is removed and `path` is untouched.
pub fn write_with<E: From<std::io::Error>>(path: &Path, fill: impl FnOnce(&Path) -> Result<(), E>) -> Result<(), E> {
    std::fs::create_dir_all(parent(path))?;
    let tmp = temp_path(path);
    let done = fill(&tmp).and_then(|_| commit(&tmp, path).map_err(E::from));
    if done.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    done
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn temp_names_are_recognised_exactly() {
        let t = temp_path(Path::new("/x/records/p0001-sac-s0.json"));
        let name = t.file_name().unwrap().to_str().unwrap();
        assert!(is_temp_name(name), "{name}");
        for other in
            [".notes.tmp", ".a.tmp1", ".x.famjoco-tmp.", ".x.famjoco-tmp.12a", "x.famjoco-tmp.1", ".famjoco-tmp.1", "p0001-sac-s0.json"]
        {
            assert!(!is_temp_name(other), "{other}");
        }
    }

    #[test]
    fn a_failed_write_leaves_the_old_file_and_no_temp() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("a.json");
        write(&p, b"old").unwrap();
        let r: Result<(), std::io::Error> = write_with(&p, |tmp| {
            std::fs::write(tmp, b"half")?;
            Err(std::io::Error::other("disk full"))
        });
        assert!(r.is_err());
        assert_eq!(std::fs::read(&p).unwrap(), b"old");
        assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 1);
    }
}
