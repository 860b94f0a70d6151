//! `TPDG__SECTION__KEY` environment variables as figment reads them, with numbers in exponent
//! notation read as numbers.
//!
//! Why: figment's environment provider reads a value as a float only when it contains a
//! decimal point, so `TPDG__DIVERT__SOLVER_TOL=1e-9` arrived as the string "1e-9" and the
//! config failed to load ("found string, expected f64"). Its lossy extraction does not help
//! (it needs the point too, and reads short decimals as f32). This wrapper re-types a string
//! as an f64 only where the shipped defaults hold a number at that key, so string fields (a
//! token that happens to read "1e5") are left as given.

use figment::providers::Env;
use figment::value::{Dict, Map, Num, Value};
use figment::{Error, Metadata, Profile, Provider};

/// The `TPDG__` environment provider with exponent-notation numbers re-typed (see the module
/// doc) against `defaults`, the shipped defaults' values.
pub(super) struct NumericEnv {
    /// The environment variables, split into sections at `__`.
    env: Env,
    /// The shipped defaults: a key whose default is a number gets its string re-typed.
    defaults: Dict,
}

impl NumericEnv {
    /// `TPDG__SECTION__KEY` variables, typed against `defaults`.
    pub(super) fn new(defaults: Dict) -> Self {
        NumericEnv {
            env: Env::prefixed("TPDG__").split("__"),
            defaults,
        }
    }
}

/// Re-types, in `dict`, each string whose key holds a number in `defaults` and that parses as
/// an f64 but not as an integer (integers figment already reads).
fn retype(dict: &mut Dict, defaults: &Dict) {
    for (key, value) in dict.iter_mut() {
        match (&mut *value, defaults.get(key)) {
            (Value::Dict(_, inner), Some(Value::Dict(_, d))) => retype(inner, d),
            (Value::String(tag, s), Some(Value::Num(..))) => {
                let (tag, s) = (*tag, s.trim());
                if s.parse::<i128>().is_err()
                    && let Ok(x) = s.parse::<f64>()
                {
                    *value = Value::Num(tag, Num::F64(x));
                }
            }
            _ => {}
        }
    }
}

impl Provider for NumericEnv {
    fn metadata(&self) -> Metadata {
        self.env.metadata()
    }

    fn data(&self) -> Result<Map<Profile, Dict>, Error> {
        let mut data = self.env.data()?;
        for dict in data.values_mut() {
            retype(dict, &self.defaults);
        }
        Ok(data)
    }
}

#[cfg(test)]
mod tests {
    use super::retype;
    use figment::value::{Dict, Num, Value};

    fn dict(pairs: Vec<(&str, Value)>) -> Dict {
        pairs.into_iter().map(|(k, v)| (k.to_string(), v)).collect()
    }

    #[test]
    fn exponent_strings_become_numbers_only_at_number_keys() {
        let defaults = dict(vec![(
            "divert",
            Value::from(dict(vec![
                ("solver_tol", Value::from(1e-6)),
                ("name", Value::from("x")),
            ])),
        )]);
        let mut env = dict(vec![(
            "divert",
            Value::from(dict(vec![
                ("solver_tol", Value::from("1e-9")),
                ("name", Value::from("1e5")),
            ])),
        )]);
        retype(&mut env, &defaults);
        let Some(Value::Dict(_, d)) = env.get("divert") else {
            panic!("{env:?}")
        };
        assert!(matches!(d["solver_tol"], Value::Num(_, Num::F64(x)) if x == 1e-9));
        assert!(matches!(&d["name"], Value::String(_, s) if s == "1e5"));
    }
}
