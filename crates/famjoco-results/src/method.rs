//! A method's name as results store it: part of every job key (`p0007-sac-s0`) and
//! file name, so a safe identifier and never a path. Which names exist (the built-in
//! algorithms, a methods file's external ones) is the method registry's business, not
//! the results directory's: a record of any method reads back.

use serde::{Deserialize, Serialize};
use std::fmt;

/// The longest method name.
pub const MAX_LEN: usize = 40;

/// A method name: 1–40 characters of ASCII lowercase letters, digits, `_` and `-`,
/// starting with a letter.
#[derive(Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct Method(String);

impl Method {
    /// `name` as a method name, or why it cannot be one.
    pub fn new(name: &str) -> Result<Method, String> {
        let ok = |c: char| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_' || c == '-';
        if name.is_empty() || name.len() > MAX_LEN || !name.chars().all(ok) || !name.starts_with(|c: char| c.is_ascii_lowercase()) {
            return Err(format!(
                "`{name}` is not a method name: 1-{MAX_LEN} characters of ASCII lowercase letters, digits, `_` and `-`, starting with a letter (it names job files)"
            ));
        }
        Ok(Method(name.to_string()))
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl TryFrom<String> for Method {
    type Error = String;
    fn try_from(s: String) -> Result<Method, String> {
        Method::new(&s)
    }
}

impl From<Method> for String {
    fn from(m: Method) -> String {
        m.0
    }
}

// Ordered and hashed as its string: maps keyed by method are looked up by name.
impl std::borrow::Borrow<str> for Method {
    fn borrow(&self) -> &str {
        &self.0
    }
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl fmt::Debug for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:?}", self.0)
    }
}

impl PartialEq<str> for Method {
    fn eq(&self, other: &str) -> bool {
        self.0 == other
    }
}

impl PartialEq<&str> for Method {
    fn eq(&self, other: &&str) -> bool {
        self.0 == *other
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_safe_identifiers() {
        for ok in ["sac", "sb3-ppo", "my_sac2"] {
            assert_eq!(Method::new(ok).unwrap().as_str(), ok);
        }
        for bad in ["", "SAC", "2sac", "../x", "a b", &"x".repeat(41)] {
            assert!(Method::new(bad).is_err(), "{bad}");
        }
        let json = serde_json::to_string(&Method::new("td3").unwrap()).unwrap();
        assert_eq!(json, "\"td3\"");
        assert!(serde_json::from_str::<Method>("\"../etc\"").is_err());
    }
}
