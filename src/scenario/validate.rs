//! Validation shared by the scenario and model files: parsing with field
//! paths, and the checks of single values and covariances.

use crate::error::{Error, Result};

/// The representable range of a scenario: the whitened information
/// `|w|² = σ⁻² ∂h/∂o P_pp ∂h/∂oᵀ` (eq. 22 in the prior's own units: how many
/// times more precisely, squared, one camera locates an object than its prior
/// does) is at most this for every object and candidate. Inside it every
/// backend factors `I + W` with room to spare (f64 rounds its pivots at
/// `ε · |w|² ≈ 2·10⁻⁴` of 1 at the edge, and f32's Cauchy–Binet form has no
/// cancellation at all); beyond it a determinant of eq. 17 overflows or loses
/// every digit, so such input is rejected up front with the object and sensor
/// named.
pub const MAX_WHITENED_INFORMATION: f64 = 1e12;

/// Parses one JSON document of a scenario or model file: errors carry the
/// field path (under `prefix`, when the document sits inside another), and
/// anything after the document (a second document, stray text) is an error
/// too, rather than silently ignored.
pub(crate) fn parse_json<T: serde::de::DeserializeOwned>(text: &str, prefix: &str) -> Result<T> {
    let de = &mut serde_json::Deserializer::from_str(text);
    let value = serde_path_to_error::deserialize(&mut *de).map_err(|e| {
        let path = e.path().to_string();
        let field = if prefix.is_empty() { path } else { format!("{prefix}.{path}") };
        let (path, inner) = (e.path().clone(), e.into_inner().to_string());
        let message = enum_type_message(text, &path, &inner).unwrap_or(inner);
        Error::Parse { field: crate::error::shortened(field), message: crate::error::shortened(message) }
    })?;
    de.end().map_err(|e| Error::Parse {
        field: if prefix.is_empty() { "(document)".into() } else { prefix.to_string() },
        message: format!("content after the end of the JSON document ({e})"),
    })?;
    Ok(value)
}

/// serde_json reports a field of names (an enum: `score.form`) given a value
/// that is neither a string nor an object as "expected value at line …",
/// the words of a syntax error. When the text is valid JSON, this says what
/// the field holds and what it takes instead.
fn enum_type_message(text: &str, path: &serde_path_to_error::Path, message: &str) -> Option<String> {
    use serde_path_to_error::Segment;
    if !message.starts_with("expected value") {
        return None;
    }
    let root: serde_json::Value = serde_json::from_str(text).ok()?;
    let mut v = &root;
    for segment in path.iter() {
        v = match segment {
            Segment::Seq { index } => v.get(*index)?,
            Segment::Map { key } => v.get(key.as_str())?,
            _ => return None,
        };
    }
    let got = match v {
        serde_json::Value::Null => "null".to_string(),
        serde_json::Value::Bool(b) => format!("the boolean {b}"),
        serde_json::Value::Number(n) => format!("the number {n}"),
        serde_json::Value::Array(_) => "an array".to_string(),
        serde_json::Value::String(_) | serde_json::Value::Object(_) => return None,
    };
    Some(format!("expected a string (one of the names this field takes), got {got}"))
}

pub(crate) fn finite(field: &str, v: f64) -> Result<()> {
    if v.is_finite() { Ok(()) } else { Err(Error::invalid(field, format!("must be finite, got {v}"))) }
}

pub(crate) fn finite_all(field: &str, vs: &[f64]) -> Result<()> {
    match vs.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(k) => Err(Error::invalid(format!("{field}[{k}]"), format!("must be finite, got {}", vs[k]))),
    }
}

pub(crate) fn positive(field: &str, v: f64) -> Result<()> {
    finite(field, v)?;
    if v > 0.0 { Ok(()) } else { Err(Error::invalid(field, format!("must be positive, got {v}"))) }
}

pub(crate) fn non_negative(field: &str, v: f64) -> Result<()> {
    finite(field, v)?;
    if v >= 0.0 { Ok(()) } else { Err(Error::invalid(field, format!("must not be negative, got {v}"))) }
}

/// Symmetric (to 1e-9 relative) and positive definite (Cholesky succeeds).
pub(crate) fn covariance<const N: usize>(field: &str, p: &[[f64; N]; N]) -> Result<()> {
    for (r, row) in p.iter().enumerate() {
        finite_all(&format!("{field}[{r}]"), row)?;
    }
    square_covariance(field, N, p.as_flattened())
}

/// [`covariance`] of an `n × n` matrix in row-major order (`p.len() = n²`,
/// which the caller has checked), every entry finite.
pub(crate) fn square_covariance(field: &str, n: usize, p: &[f64]) -> Result<()> {
    if let Some(k) = p.iter().position(|v| !v.is_finite()) {
        return Err(Error::invalid(format!("{field}[{}][{}]", k / n, k % n), format!("must be finite, got {}", p[k])));
    }
    let scale = p.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    for r in 0..n {
        for c in 0..r {
            let (a, b) = (p[r * n + c], p[c * n + r]);
            if (a - b).abs() > 1e-9 * scale {
                return Err(Error::invalid(field, format!("not symmetric ([{r}][{c}] = {a} but [{c}][{r}] = {b})")));
            }
        }
    }
    if nalgebra::DMatrix::from_row_slice(n, n, p).cholesky().is_none() {
        return Err(Error::invalid(field, "not positive definite"));
    }
    Ok(())
}
