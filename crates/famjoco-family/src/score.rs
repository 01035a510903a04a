//! How a point's evaluation becomes its score: the metric, its direction, the
//! normalization and its anchors' provenance, the failure threshold (methodology §1, §9).

use serde::{Deserialize, Serialize};

/// How a point's evaluation becomes its score.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Score {
    /// A task metric (see `TaskKind::metrics`).
    pub metric: String,
    pub direction: Direction,
    pub normalization: Normalization,
    /// A normalized score at least as bad as this is a failure.
    pub failure: f64,
    #[serde(default)]
    pub description: String,
    /// Where the normalization's numbers come from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub anchors: Option<Anchors>,
}

/// The provenance of a family's normalization anchors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Anchors {
    /// `family`: one pair of anchors for every point (measured at `point`).
    pub scope: AnchorScope,
    /// For a normalization that is a definition (a ratio to the episode length): what
    /// it is.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub definition: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub low: Option<Anchor>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub high: Option<Anchor>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AnchorScope {
    Family,
}

/// One measured anchor: a policy's mean raw score at one point, with how it was measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Anchor {
    pub value: f64,
    /// Half-width of the 95 % interval of the mean.
    pub ci95: f64,
    /// `random`, or the training method (`ppo`, `sac`, …).
    pub policy: String,
    pub point: usize,
    /// Evaluation episodes per seed.
    pub episodes: usize,
    pub seeds: Vec<u64>,
    /// Training env-steps per seed (a trained policy only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub steps: Option<u64>,
    /// The command that reproduces the measurement.
    pub command: String,
    /// famjoco version (and commit) that measured it.
    pub famjoco: String,
    /// UTC date of the measurement.
    pub date: String,
    /// The numeric mode of a trained policy's jobs (`reproducible`, or `native` with the
    /// machine: see the book's reproducibility chapter); absent for the random policy,
    /// which runs no numeric library.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub numerics: Option<String>,
    /// The training version of a trained policy's method (`golden <digest>`: the policy
    /// digest famjoco's golden numerics test pinned for it when the anchor was
    /// measured); absent for the random policy, and for anchors measured before
    /// famjoco recorded it. `show` and `check` warn when today's differs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub training: Option<String>,
}

/// Relative tolerance for comparing normalized scores (failure threshold, ties in
/// rankings): differences below it are floating-point noise of averaging, not results.
pub const SCORE_TOLERANCE: f64 = 1e-9;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    Higher,
    Lower,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Normalization {
    /// s = raw.
    None,
    /// s = (raw − low) / (high − low).
    Linear { low: f64, high: f64 },
    /// s = raw / baseline.
    Ratio { baseline: f64 },
}

impl Direction {
    /// "higher is better" / "lower is better".
    pub fn word(self) -> &'static str {
        match self {
            Direction::Higher => "higher is better",
            Direction::Lower => "lower is better",
        }
    }
}

impl Normalization {
    pub fn apply(&self, raw: f64) -> f64 {
        match *self {
            Normalization::None => raw,
            Normalization::Linear { low, high } => (raw - low) / (high - low),
            Normalization::Ratio { baseline } => raw / baseline,
        }
    }
}

impl Score {
    /// Is a normalized score a failure (at least as bad as the threshold)? A score
    /// within [`SCORE_TOLERANCE`] of the threshold counts as at it: the mean of three
    /// seeds at 0.2 is 0.20000000000000004, and it fails like two seeds at 0.2 do.
    pub fn is_failure(&self, s: f64) -> bool {
        let tol = SCORE_TOLERANCE * (1.0 + self.failure.abs());
        match self.direction {
            Direction::Higher => s <= self.failure + tol,
            Direction::Lower => s >= self.failure - tol,
        }
    }
}
