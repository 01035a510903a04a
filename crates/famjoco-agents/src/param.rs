//! Hyper-parameter checks, one error variant per rule (as linfa's parameter errors):
//! every message names the parameter, its value and the rule. A method's `Config` is
//! only trained after its `validate` passed ([`crate::Hyper::resolve`] checks it).

/// A hyper-parameter outside its range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamError {
    #[error("{name} = {value}: must be > 0")]
    NotPositive { name: &'static str, value: f64 },
    #[error("{name} = {value}: must be >= 0")]
    Negative { name: &'static str, value: f64 },
    #[error("{name} = {value}: must lie in [0, 1]")]
    NotInUnitInterval { name: &'static str, value: f64 },
    #[error("{name} = {value}: must lie strictly between 0 and 1")]
    NotInOpenUnitInterval { name: &'static str, value: f64 },
    #[error("{name} = {value}: must be at least {min}")]
    TooSmall { name: &'static str, value: u64, min: u64 },
    #[error("hidden = {0:?}: give at least one positive layer size")]
    Hidden(Vec<i64>),
    #[error("{small} = {small_value} must be at most {large} = {large_value}")]
    Exceeds { small: &'static str, small_value: u64, large: &'static str, large_value: u64 },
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

pub fn at_least(name: &'static str, value: impl TryInto<u64>, min: u64) -> Result<(), ParamError> {
    let value = value.try_into().unwrap_or(u64::MAX);
    if value >= min {
        Ok(())
    } else {
        Err(ParamError::TooSmall { name, value, min })
    }
}

pub fn hidden(sizes: &[i64]) -> Result<(), ParamError> {
    if sizes.is_empty() || sizes.iter().any(|&h| h < 1) {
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
        assert_eq!(at_least("n_steps", 1usize, 2).unwrap_err().to_string(), "n_steps = 1: must be at least 2");
        assert_eq!(hidden(&[64, 0]).unwrap_err().to_string(), "hidden = [64, 0]: give at least one positive layer size");
        assert!(hidden(&[]).is_err() && hidden(&[256, 256]).is_ok());
    }
}
