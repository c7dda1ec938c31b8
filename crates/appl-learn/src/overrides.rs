//! Hyperparameter files (`--hyper FILE`): a TOML file names only the fields it changes, and
//! they replace the defaults' fields one by one (nested tables merge field by field), so a file
//! written for one version keeps meaning the same as fields are added.

use serde::Serialize;
use serde::de::DeserializeOwned;

/// Why a hyperparameter file cannot be applied.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OverrideError {
    #[error("invalid TOML: {0}")]
    Toml(String),
    /// The dotted path of a field the defaults do not have.
    #[error("unknown field `{0}`")]
    UnknownField(String),
    /// The merged table does not make a `T` (a value of the wrong type).
    #[error("{0}")]
    Invalid(String),
}

/// `base` with the fields `text` (TOML) sets replaced.
pub fn apply<T: Serialize + DeserializeOwned>(base: &T, text: &str) -> Result<T, OverrideError> {
    let overrides: toml::Table = toml::from_str(text).map_err(|e| OverrideError::Toml(e.to_string()))?;
    let mut merged = toml::Table::try_from(base).map_err(|e| OverrideError::Invalid(e.to_string()))?;
    merge(&mut merged, overrides, "")?;
    merged.try_into().map_err(|e: toml::de::Error| OverrideError::Invalid(e.to_string()))
}

fn merge(into: &mut toml::Table, from: toml::Table, at: &str) -> Result<(), OverrideError> {
    for (k, v) in from {
        let name = if at.is_empty() { k.clone() } else { format!("{at}.{k}") };
        match (into.get_mut(&k), v) {
            (None, _) => return Err(OverrideError::UnknownField(name)),
            (Some(toml::Value::Table(t)), toml::Value::Table(v)) => merge(t, v, &name)?,
            (Some(slot), v) => *slot = v,
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Serialize, Deserialize, Debug, PartialEq)]
    struct Inner {
        a: f64,
        b: u32,
    }
    #[derive(Serialize, Deserialize, Debug, PartialEq)]
    struct Outer {
        lr: f64,
        inner: Inner,
    }

    #[test]
    fn fields_merge_one_by_one_and_unknown_or_mistyped_ones_are_named() {
        let base = Outer { lr: 1e-3, inner: Inner { a: 0.5, b: 7 } };
        let got = apply(&base, "[inner]\nb = 9\n").unwrap();
        assert_eq!(got, Outer { lr: 1e-3, inner: Inner { a: 0.5, b: 9 } });
        assert_eq!(apply(&base, "[inner]\nc = 1\n"), Err(OverrideError::UnknownField("inner.c".into())));
        assert!(matches!(apply(&base, "lr = \"fast\"\n"), Err(OverrideError::Invalid(_))));
        assert!(matches!(apply(&base, "lr = \n"), Err(OverrideError::Toml(_))));
    }
}
