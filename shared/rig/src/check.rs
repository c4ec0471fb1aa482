//! The checks every rig and scenario value goes through: each refusal names the file, the
//! dotted key and the value as written.

use crate::RigError;
use nalgebra::Vector3;
use std::fmt::Display;
use std::path::Path;

/// The largest coordinate, length or distance a rig may state, m: beyond it a value is a typo
/// (or hostile), not a walker, and the math would only produce absurd figures from it.
pub const MAX_DISTANCE_M: f64 = 1_000.0;

/// A number as a person would write it: `1e300`, not three hundred digits.
pub(crate) struct Num(pub f64);

impl Display for Num {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let a = self.0.abs();
        if a.is_finite() && a != 0.0 && !(1e-4..1e15).contains(&a) {
            write!(f, "{:e}", self.0)
        } else {
            write!(f, "{}", self.0)
        }
    }
}

/// The file being checked.
pub(crate) struct Ctx<'a> {
    pub file: &'a Path,
}

impl Ctx<'_> {
    pub fn err(
        &self,
        key: impl Into<String>,
        value: impl Display,
        problem: impl Into<String>,
    ) -> RigError {
        RigError::Invalid {
            file: self.file.to_path_buf(),
            key: key.into(),
            value: value.to_string(),
            problem: problem.into(),
        }
    }

    pub fn positive(&self, key: &str, v: f64) -> Result<f64, RigError> {
        if v.is_finite() && v > 0.0 {
            Ok(v)
        } else {
            Err(self.err(key, Num(v), "must be a finite number > 0"))
        }
    }

    pub fn non_negative(&self, key: &str, v: f64) -> Result<f64, RigError> {
        if v.is_finite() && v >= 0.0 {
            Ok(v)
        } else {
            Err(self.err(key, Num(v), "must be a finite number >= 0"))
        }
    }

    /// A finite value within `[lo, hi]`.
    pub fn within(&self, key: &str, v: f64, lo: f64, hi: f64) -> Result<f64, RigError> {
        if v.is_finite() && (lo..=hi).contains(&v) {
            Ok(v)
        } else {
            Err(self.err(
                key,
                Num(v),
                format!("must be a finite number in [{lo}, {hi}]"),
            ))
        }
    }

    /// A length or distance: finite, > 0, at most [`MAX_DISTANCE_M`].
    pub fn distance(&self, key: &str, v: f64) -> Result<f64, RigError> {
        let v = self.positive(key, v)?;
        if v > MAX_DISTANCE_M {
            return Err(self.err(key, Num(v), format!("must be at most {MAX_DISTANCE_M} m")));
        }
        Ok(v)
    }

    /// A coordinate: finite, |v| at most [`MAX_DISTANCE_M`].
    pub fn coordinate(&self, key: &str, v: f64) -> Result<f64, RigError> {
        self.within(key, v, -MAX_DISTANCE_M, MAX_DISTANCE_M)
    }

    /// Exactly `N` values, each a coordinate.
    pub fn coords<const N: usize>(&self, key: &str, v: &[f64]) -> Result<[f64; N], RigError> {
        if v.len() != N {
            return Err(self.err(
                key,
                format!("{v:?}"),
                format!("needs exactly {N} values, got {}", v.len()),
            ));
        }
        let mut out = [0.0; N];
        for (i, x) in v.iter().enumerate() {
            out[i] = self.coordinate(&format!("{key}[{i}]"), *x)?;
        }
        Ok(out)
    }

    pub fn vec3(&self, key: &str, v: &[f64]) -> Result<Vector3<f64>, RigError> {
        let [x, y, z] = self.coords::<3>(key, v)?;
        Ok(Vector3::new(x, y, z))
    }

    pub fn angle(&self, key: &str, deg: f64, limit: f64) -> Result<f64, RigError> {
        if deg.is_finite() && deg.abs() < limit {
            Ok(deg.to_radians())
        } else {
            Err(self.err(
                key,
                Num(deg),
                format!("must be a finite angle with |angle| < {limit} deg"),
            ))
        }
    }
}
