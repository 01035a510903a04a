//! Hyper-parameter checks, one error variant per rule (as linfa's parameter errors):
//! every message names the parameter, its value and the rule. A method's `Config` is
//! only trained after its `validate` passed ([`crate::Hyper::resolve`] checks it).
//!
//! Every count and size has an upper bound as well as a lower one: a typo such as
//! `batch_size=1000000000000` or `hidden=[100000000]` is refused before the job starts,
//! not discovered as an allocation abort after hours of training (and again on every
//! rerun). The bounds are far above any published setting of these methods.

/// The most layers, and the widest layer, of a method's networks (a 4096² layer is
/// 64 MB of weights, 256 MB with Adam's moments and its gradient).
pub const MAX_LAYERS: usize = 8;
pub const MAX_WIDTH: i64 = 4096;
/// Transitions in one minibatch, and stored in a replay buffer (10⁷: 16 GB for
/// half_cheetah's 42 floats a transition would be 1.7 GB).
pub const MAX_BATCH: u64 = 1 << 16;
pub const MAX_BUFFER: u64 = 10_000_000;
/// Env-steps of one rollout (PPO, TRPO).
pub const MAX_ROLLOUT: u64 = 1 << 20;
/// Environments one on-policy job steps in lockstep (each is a MuJoCo data block).
pub const MAX_ENVS: u64 = 256;
/// Any other count of a method: epochs, iterations, frequencies, directions.
pub const MAX_COUNT: u64 = 1_000_000;

/// A hyper-parameter outside its range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamError {
    #[error("{name} = {value}: must be > 0")]
    NotPositive { name: &'static str, value: f64 },
    #[error("{name} = {value}: must be finite")]
    NotFinite { name: &'static str, value: f64 },
    #[error("{name} = {value}: must be >= 0")]
    Negative { name: &'static str, value: f64 },
    #[error("{name} = {value}: must lie in [0, 1]")]
    NotInUnitInterval { name: &'static str, value: f64 },
    #[error("{name} = {value}: must lie strictly between 0 and 1")]
    NotInOpenUnitInterval { name: &'static str, value: f64 },
    #[error("{name} = {value}: must lie in [{min}, {max}]")]
    OutOfRange { name: &'static str, value: u64, min: u64, max: u64 },
    #[error("hidden = {0:?}: give 1-{MAX_LAYERS} layer sizes, each in [1, {MAX_WIDTH}]")]
    Hidden(Vec<i64>),
    #[error("{small} = {small_value} must be less than {large} = {large_value}")]
    NotBelow { small: &'static str, small_value: f64, large: &'static str, large_value: f64 },
    #[error("{small} = {small_value} must be at most {large} = {large_value}")]
    Exceeds { small: &'static str, small_value: u64, large: &'static str, large_value: u64 },
    #[error("{a} and {b} are two learning-rate schedules: set at most one")]
    Conflict { a: &'static str, b: &'static str },
}

/// Serialized only when not 1 (for counts added later: records from before them keep
/// their settings).
pub fn is_one<T: TryInto<u64> + Copy>(n: &T) -> bool {
    (*n).try_into().is_ok_and(|v| v == 1)
}

pub fn positive(name: &'static str, value: f64) -> Result<(), ParamError> {
    if value > 0.0 && value.is_finite() {
        Ok(())
    } else {
        Err(ParamError::NotPositive { name, value })
    }
}

pub fn non_negative(name: &'static str, value: f64) -> Result<(), ParamError> {
    if value >= 0.0 && value.is_finite() {
        Ok(())
    } else {
        Err(ParamError::Negative { name, value })
    }
}

pub fn unit_interval(name: &'static str, value: f64) -> Result<(), ParamError> {
    if (0.0..=1.0).contains(&value) {
        Ok(())
    } else {
        Err(ParamError::NotInUnitInterval { name, value })
    }
}

pub fn open_unit_interval(name: &'static str, value: f64) -> Result<(), ParamError> {
    if value > 0.0 && value < 1.0 {
        Ok(())
    } else {
        Err(ParamError::NotInOpenUnitInterval { name, value })
    }
}

/// A count within `[min, max]`.
pub fn count(name: &'static str, value: impl TryInto<u64>, min: u64, max: u64) -> Result<(), ParamError> {
    let value = value.try_into().unwrap_or(u64::MAX);
    if (min..=max).contains(&value) {
        Ok(())
    } else {
        Err(ParamError::OutOfRange { name, value, min, max })
    }
}

/// `small < large` (both finite: the single-value rules check that first).
pub fn below(small: (&'static str, f64), large: (&'static str, f64)) -> Result<(), ParamError> {
    if small.1 < large.1 {
        Ok(())
    } else {
        Err(ParamError::NotBelow { small: small.0, small_value: small.1, large: large.0, large_value: large.1 })
    }
}

/// A finite value (a bound such as `log_std_min` may be negative).
pub fn finite(name: &'static str, value: f64) -> Result<(), ParamError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(ParamError::NotFinite { name, value })
    }
}

pub fn hidden(sizes: &[i64]) -> Result<(), ParamError> {
    if sizes.is_empty() || sizes.len() > MAX_LAYERS || sizes.iter().any(|&h| !(1..=MAX_WIDTH).contains(&h)) {
        Err(ParamError::Hidden(sizes.to_vec()))
    } else {
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_rule_names_the_parameter_and_value() {
        assert_eq!(positive("lr", 0.0).unwrap_err().to_string(), "lr = 0: must be > 0");
        assert!(positive("lr", f64::NAN).is_err() && positive("lr", f64::INFINITY).is_err() && positive("lr", 1e-4).is_ok());
        assert_eq!(non_negative("alpha", -1.0).unwrap_err().to_string(), "alpha = -1: must be >= 0");
        assert_eq!(unit_interval("gamma", 1.5).unwrap_err().to_string(), "gamma = 1.5: must lie in [0, 1]");
        assert!(unit_interval("gamma", 1.0).is_ok() && unit_interval("gamma", f64::NAN).is_err());
        assert!(open_unit_interval("shrink", 1.0).is_err() && open_unit_interval("shrink", 0.8).is_ok());
        assert_eq!(count("n_steps", 1usize, 2, MAX_ROLLOUT).unwrap_err().to_string(), "n_steps = 1: must lie in [2, 1048576]");
        assert_eq!(
            count("batch_size", 1_000_000_000_000u64, 1, MAX_BATCH).unwrap_err().to_string(),
            "batch_size = 1000000000000: must lie in [1, 65536]"
        );
        assert!(count("batch_size", usize::MAX, 1, MAX_BATCH).is_err() && count("batch_size", 256usize, 1, MAX_BATCH).is_ok());
        assert_eq!(hidden(&[64, 0]).unwrap_err().to_string(), "hidden = [64, 0]: give 1-8 layer sizes, each in [1, 4096]");
        assert!(hidden(&[100_000_000]).is_err() && hidden(&[64; 9]).is_err());
        assert!(hidden(&[]).is_err() && hidden(&[256, 256]).is_ok() && hidden(&[4096; 8]).is_ok());
        assert_eq!(
            below(("log_std_min", 2.0), ("log_std_max", -20.0)).unwrap_err().to_string(),
            "log_std_min = 2 must be less than log_std_max = -20"
        );
        assert!(below(("a", -20.0), ("b", 2.0)).is_ok() && below(("a", 1.0), ("b", 1.0)).is_err());
        assert!(finite("log_std_min", f64::NEG_INFINITY).is_err() && finite("log_std_min", -20.0).is_ok());
    }
}
