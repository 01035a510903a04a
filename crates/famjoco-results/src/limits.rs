//! The largest count a run accepts for each of its sizes, in one place. A count beyond
//! these is a typo (`--seeds 1000000000000000000` would write a job directory per
//! seed until the disk is full; `--eval-episodes 10000000000000` aborts on allocation
//! after the training is done): each is refused up front, naming the option and the
//! bound. The bounds are far above any study's: 10 000 seeds, 10¹⁰ env-steps a job,
//! 10 000 evaluation episodes, a million jobs a run.

/// An upper bound on one count.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limit {
    /// The option or field it bounds, as the user writes it.
    pub what: &'static str,
    pub max: u64,
}

pub const SEEDS: Limit = Limit { what: "--seeds", max: 10_000 };
pub const STEPS: Limit = Limit { what: "--steps", max: 10_000_000_000 };
pub const EVAL_EPISODES: Limit = Limit { what: "--eval-episodes", max: 10_000 };
/// Jobs in one run: points × methods × seeds.
pub const JOBS: Limit = Limit { what: "points × methods × seeds", max: 1_000_000 };
/// Jobs in parallel, and torch threads per job.
pub const WORKERS: Limit = Limit { what: "--workers", max: 1024 };
pub const THREADS: Limit = Limit { what: "--threads", max: 1024 };

impl Limit {
    /// `value` if it is within 1..=max, else the message naming the bound.
    pub fn check(self, value: u64) -> Result<u64, String> {
        match value {
            0 => Err(format!("{} = 0: must be at least 1", self.what)),
            v if v > self.max => Err(format!("{} = {v}: at most {} (the most famjoco takes)", self.what, self.max)),
            v => Ok(v),
        }
    }

    /// Parse a command-line count and check it (for clap's value parsers, whose
    /// message names the option already).
    pub fn parse(self, s: &str) -> Result<u64, String> {
        match s.trim().parse::<u64>() {
            Ok(0) => Err("must be at least 1".into()),
            Ok(v) if v > self.max => Err(format!("at most {} (the most famjoco takes)", self.max)),
            Ok(v) => Ok(v),
            Err(_) => Err(format!("`{s}` is not a whole number")),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_count_beyond_its_bound_is_refused_naming_it() {
        assert_eq!(
            SEEDS.check(1_000_000_000_000_000_000),
            Err("--seeds = 1000000000000000000: at most 10000 (the most famjoco takes)".into())
        );
        assert_eq!(SEEDS.check(0), Err("--seeds = 0: must be at least 1".into()));
        assert_eq!(SEEDS.parse("1000000000000000000"), Err("at most 10000 (the most famjoco takes)".into()));
        assert_eq!(SEEDS.parse("0"), Err("must be at least 1".into()));
        assert_eq!(SEEDS.parse("x"), Err("`x` is not a whole number".into()));
        assert_eq!(SEEDS.parse("10000"), Ok(10_000));
        assert!(EVAL_EPISODES.check(10_000_000_000_000).is_err() && STEPS.check(1_000_000).is_ok());
    }
}
