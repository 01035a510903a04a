//! The results directory of `famjoco run`, owned in one place: what lies where
//! ([`Layout`]), what a job is asked ([`JobSpec`]) and what it leaves ([`JobRecord`]),
//! how it ended ([`JobStatus`]), the locks that keep two processes apart ([`lock`]),
//! the one reader of records with its one policy for a damaged record ([`read`]), and
//! the directory itself — adopting, copying the family in, sweeping interrupted writes
//! ([`ResultsDir`]).
//!
//! Pure data and files: no torch, no MuJoCo, so the aggregation reads results with
//! this crate alone. Every writer here writes atomically (`famjoco-atomic`).

pub mod dir;
pub mod external;
pub mod layout;
pub mod limits;
pub mod lock;
pub mod method;
pub mod provenance;
pub mod read;
pub mod record;
pub mod spec;

pub use dir::{write_record, ResultsDir};
pub use layout::{job_key, Layout};
pub use method::Method;
pub use provenance::{Numerics, NumericsRecord, Provenance};
pub use read::{RecordError, Scan};
pub use record::{JobRecord, JobStatus};
pub use spec::{CheckpointEvery, Device, JobSpec, RecordingMode, SeedScheme, Settings};

/// What can go wrong with a results directory: the user's (exit status 2: a directory
/// that is not famjoco's, held by another run, of another family, a link where a
/// directory must be, a damaged record) or the machine's (I/O: exit status 1).
#[derive(Debug, thiserror::Error)]
pub enum ResultsError {
    /// Reading or writing a file of the directory.
    #[error("{path}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{0}: exists, is not empty and is not a famjoco results directory; choose a new or empty --out (famjoco never writes among files it did not make)")]
    NotFamjoco(String),
    #[error("{0}: --out exists and is not a directory")]
    NotADirectory(String),
    #[error("{0}: is a symbolic link; famjoco writes only inside its results directory: remove the link")]
    Link(String),
    #[error("{0}: exists and is not a directory")]
    NotDir(String),
    #[error("{0}: another famjoco run is using this results directory")]
    RunHeld(String),
    #[error("{dir}: job processes of an earlier run are still alive (they hold {lock}); wait for them to stop, or stop them, then resume")]
    LiveJobs { dir: String, lock: String },
    #[error("job {key}: another process is running it (it holds {lock}); wait for it to stop, or stop it, then resume")]
    JobHeld { key: String, lock: String },
    #[error("{path}: this results directory holds another family file (`{name}`): resume with the same family, or choose another --out")]
    OtherFamily { path: String, name: String },
    #[error("{0}: not a famjoco run results directory (no family.toml)")]
    NoFamily(String),
    #[error(transparent)]
    Record(#[from] RecordError),
    #[error(transparent)]
    Family(#[from] famjoco_family::FamilyError),
    /// A spec file that does not parse (damaged from outside: specs are written atomically).
    #[error("{path}: {msg}")]
    Spec { path: String, msg: String },
    #[error("{path}: no such job in {dir} (was it run? `famjoco run` writes one record per finished job)")]
    NoJob { path: String, dir: String },
    #[error("job {key} has no saved model ({path} is missing; the job's status is `{status}`)")]
    NoModel { key: String, path: String, status: String },
    #[error("{path}: is not the policy job {key} saved (digest {got}, the record says {want}): was it copied from another job? restore it, or retrain the job")]
    ForeignPolicy { path: String, key: String, got: String, want: String },
    /// An external method's job: what its command left is not a policy famjoco saved.
    #[error("job {key} is an external method's (its policy is a {form} its command left, not one famjoco saved): `famjoco replay` evaluates it again")]
    ExternalPolicy { key: String, form: &'static str },
}

impl ResultsError {
    pub fn io(path: &std::path::Path, source: std::io::Error) -> ResultsError {
        ResultsError::Io { path: path.display().to_string(), source }
    }

    /// Whether the error is in the user's input (exit status 2); I/O never is.
    pub fn is_usage(&self) -> bool {
        match self {
            ResultsError::Io { .. } => false,
            ResultsError::Record(e) => e.is_usage(),
            _ => true,
        }
    }
}
