//! [`Metric`]: a number, or the reason why there is none.

use serde::{Serialize, Serializer, ser::SerializeMap};

use crate::error::AnalysisError;

/// One reported quantity: either its value or the reason it is unavailable.
///
/// Serialises as the bare value, or as
/// `{"status":"unavailable","reason":"..."}` — never as NaN.
#[derive(Debug, Clone, PartialEq)]
pub enum Metric<T> {
    /// The quantity was measured.
    Value(T),
    /// The quantity could not be measured; the string says why.
    Unavailable(String),
}

impl<T> Metric<T> {
    /// The value, if there is one.
    pub fn value(&self) -> Option<&T> {
        match self {
            Metric::Value(v) => Some(v),
            Metric::Unavailable(_) => None,
        }
    }

    /// The reason, if unavailable.
    pub fn reason(&self) -> Option<&str> {
        match self {
            Metric::Value(_) => None,
            Metric::Unavailable(r) => Some(r),
        }
    }

    /// Unavailable with a reason.
    pub fn unavailable(reason: impl Into<String>) -> Self {
        Metric::Unavailable(reason.into())
    }
}

impl Metric<f64> {
    /// The value as `Option<f64>` (copied).
    pub fn get(&self) -> Option<f64> {
        self.value().copied()
    }

    /// A value, but only if it is finite; otherwise unavailable with `why`.
    pub fn finite(v: f64, why: &str) -> Self {
        if v.is_finite() {
            Metric::Value(v)
        } else {
            Metric::Unavailable(format!("{why} (computed value not finite)"))
        }
    }
}

impl<T> From<Result<T, AnalysisError>> for Metric<T> {
    fn from(r: Result<T, AnalysisError>) -> Self {
        match r {
            Ok(v) => Metric::Value(v),
            Err(e) => Metric::Unavailable(e.to_string()),
        }
    }
}

impl<T: Serialize> Serialize for Metric<T> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Metric::Value(v) => v.serialize(s),
            Metric::Unavailable(reason) => {
                let mut m = s.serialize_map(Some(2))?;
                m.serialize_entry("status", "unavailable")?;
                m.serialize_entry("reason", reason)?;
                m.end()
            }
        }
    }
}
