//! Arguments shared by several subcommands, and the value parsers that check flags
//! when they are parsed (a bad value exits with status 2 before anything runs).

use crate::aggregate::select::{SelMethod, SelectionFile};
use crate::aggregate::{self, ScoreTable};
use crate::family::Family;
use crate::results::limits::{self, Limit};
use crate::Error;
use clap::builder::TypedValueParser;
use clap::Args;
use std::path::PathBuf;

/// A shipped family by name, or a family file.
#[derive(Args, Clone)]
pub struct FamilyArg {
    /// Shipped family name (see `famjoco families`).
    family: Option<String>,
    /// A family TOML file of your own (instead of a shipped name).
    #[arg(long, value_name = "PATH")]
    family_file: Option<PathBuf>,
}

impl FamilyArg {
    pub fn load(&self) -> Result<Family, Error> {
        if self.family.is_none() && self.family_file.is_none() {
            return Err(Error::Usage("name a family (see `famjoco families`) or give --family-file PATH".into()));
        }
        Ok(Family::load(self.family.as_deref(), self.family_file.as_deref())?)
    }
    /// The family file given with --family-file, if any.
    pub fn file(&self) -> Option<&std::path::Path> {
        self.family_file.as_deref()
    }
    /// The arguments as typed: `half_cheetah` or `--family-file PATH`.
    pub fn as_args(&self) -> String {
        match (&self.family, &self.family_file) {
            (_, Some(p)) => format!("--family-file {}", p.display()),
            (Some(n), None) => n.clone(),
            (None, None) => String::new(),
        }
    }
}

/// Where scores come from: a results dir or a CSV table, and its family.
#[derive(Args, Clone)]
pub struct TableArgs {
    /// A `famjoco run` results directory, or a CSV score table
    /// (columns: point, method, seed, score[, importance][, one column per feature]).
    results: PathBuf,
    /// The shipped family the scores belong to (a results dir records its own).
    #[arg(long)]
    family: Option<String>,
    /// A family file the scores belong to.
    #[arg(long, value_name = "PATH")]
    family_file: Option<PathBuf>,
    /// Estimate from a selection (written by `famjoco select`) instead of the full family.
    #[arg(long, value_name = "FILE")]
    pub selection: Option<PathBuf>,
    /// Only these methods, in this order (comma-separated).
    #[arg(long, value_delimiter = ',')]
    methods: Option<Vec<String>>,
    /// Seed of the bootstrap.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

/// A score table and what its estimate is of (the full family or a selection).
pub struct Loaded {
    pub table: ScoreTable,
    pub estimate: String,
}

impl TableArgs {
    pub fn load(&self) -> Result<Loaded, Error> {
        let recorded = crate::results::Layout::new(&self.results).family_file();
        let family = if self.family.is_some() || self.family_file.is_some() {
            Family::load(self.family.as_deref(), self.family_file.as_deref())?
        } else if self.results.is_dir() && recorded.exists() {
            Family::from_file(&recorded)?
        } else {
            return Err(Error::Usage(format!(
                "{}: name the family of these scores with --family NAME or --family-file PATH",
                self.results.display()
            )));
        };
        let mut table = aggregate::load(family, &self.results)?;
        if let Some(m) = &self.methods {
            table.restrict(m)?;
        }
        let mut estimate = "full family".to_string();
        if let Some(path) = &self.selection {
            let sel = SelectionFile::load(path, &table.family)?;
            estimate = table.use_selection(&sel, path);
        }
        Ok(Loaded { table, estimate })
    }
}

impl TableArgs {
    /// The provenance groups of a results directory's records (none for a CSV table).
    pub fn records_provenance(&self) -> Result<Vec<crate::results::provenance::Group>, Error> {
        if !self.results.is_dir() {
            return Ok(Vec::new());
        }
        let records = crate::results::read::scan(&crate::results::Layout::new(&self.results))?.records;
        Ok(crate::results::provenance::groups(&records))
    }
}

/// The command line's counts, each bounded ([`crate::results::limits`] has the run's;
/// these are the analyses'): a typo is refused up front, not a loop that never ends.
const REPS: Limit = Limit { what: "--reps", max: 1_000_000 };
const RESTARTS: Limit = Limit { what: "--restarts", max: 10_000 };
const POLL: Limit = Limit { what: "--poll", max: 86_400 };
const NIGHTS: Limit = Limit { what: "--baseline-nights", max: 100_000 };
const BUDGET: Limit = Limit { what: "--budgets", max: crate::family::MAX_POINTS as u64 };

fn usize_of(l: Limit, s: &str) -> Result<usize, String> {
    l.parse(s).map(|n| n as usize)
}
pub fn seeds(s: &str) -> Result<u64, String> {
    limits::SEEDS.parse(s)
}
pub fn seeds_usize(s: &str) -> Result<usize, String> {
    usize_of(limits::SEEDS, s)
}
pub fn steps(s: &str) -> Result<u64, String> {
    limits::STEPS.parse(s)
}
pub fn episodes(s: &str) -> Result<usize, String> {
    usize_of(limits::EVAL_EPISODES, s)
}
pub fn workers(s: &str) -> Result<usize, String> {
    usize_of(limits::WORKERS, s)
}
pub fn threads(s: &str) -> Result<usize, String> {
    usize_of(limits::THREADS, s)
}
pub fn reps(s: &str) -> Result<usize, String> {
    usize_of(REPS, s)
}
pub fn restarts(s: &str) -> Result<usize, String> {
    usize_of(RESTARTS, s)
}
pub fn poll(s: &str) -> Result<usize, String> {
    usize_of(POLL, s)
}
pub fn nights(s: &str) -> Result<usize, String> {
    usize_of(NIGHTS, s)
}
pub fn budget(s: &str) -> Result<usize, String> {
    usize_of(BUDGET, s)
}

/// An interval level: a finite number strictly between 0 and 1 (0.95 = 95 %).
pub fn level(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(l) if l.is_finite() && l > 0.0 && l < 1.0 => Ok(l),
        Ok(l) => Err(format!("{l} is not an interval level: give a number strictly between 0 and 1, e.g. 0.95")),
        Err(_) => Err(format!("`{s}` is not a number")),
    }
}

/// `--method` of `select`: one of the selection methods, by name.
pub fn sel_method() -> impl TypedValueParser<Value = SelMethod> {
    clap::builder::PossibleValuesParser::new(SelMethod::ALL.map(SelMethod::name))
        .map(|s| SelMethod::from_name(&s).expect("a possible value"))
}

/// `--rerun`: save, spawn or off.
pub fn recording_mode() -> impl TypedValueParser<Value = crate::recording::Mode> {
    use crate::recording::Mode;
    clap::builder::PossibleValuesParser::new(Mode::ALL.map(Mode::name)).map(|s| Mode::parse(&s).expect("a possible value"))
}

/// `--checkpoint-every`: env-steps, a time, or off.
pub fn checkpoint_every() -> impl TypedValueParser<Value = crate::results::CheckpointEvery> {
    clap::builder::NonEmptyStringValueParser::new().try_map(|s| crate::results::CheckpointEvery::parse(&s))
}

pub fn seed_scheme() -> impl TypedValueParser<Value = crate::results::SeedScheme> {
    use crate::results::SeedScheme;
    clap::builder::PossibleValuesParser::new(SeedScheme::ALL.map(SeedScheme::name))
        .map(|s| SeedScheme::from_name(&s).expect("a possible value"))
}

/// `--numerics`: reproducible or native.
pub fn numerics() -> impl TypedValueParser<Value = crate::results::Numerics> {
    use crate::results::Numerics;
    clap::builder::PossibleValuesParser::new(Numerics::ALL.map(Numerics::name)).map(|s| Numerics::from_name(&s).expect("a possible value"))
}
