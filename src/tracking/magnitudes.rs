//! What bounds the magnitudes of a problem's scores: the largest trace of
//! any placement's whitened information per object, the gain bound it
//! gives (`det(I_k + W) ≤ (1 + tr W / k)^k`), and the rounding by which two
//! of the project's f64 arithmetics may differ on one placement.

use crate::model::motion::Predicted;
#[cfg(doc)]
use crate::tracking::problem::Problem;
use crate::tracking::stage1::SensorTable;

/// See [`Problem::ln_gain_upper_bound`].
/// `det(I_k + W) ≤ (1 + tr W / k)^k` (the arithmetic-geometric mean of
/// the eigenvalues), `k` = 2, or a reduced table's 3 to 6.
pub(super) fn ln_gain_bound(sensors: &[SensorTable], n: usize, i: usize) -> f64 {
    let k = dimensions(sensors) as f64;
    k * (1.0 + trace_bound(sensors, n, i) / k).ln()
}

/// The whitened dimensions of every object's information: 2, or a reduced
/// table's 3 to 6 ([`SensorTable::packed`]).
pub(super) fn dimensions(sensors: &[SensorTable]) -> usize {
    sensors.iter().map(|t| crate::model::packed::order_of(t.packed)).max().unwrap_or(2)
}

/// `Σ_j max_c tr(W_ij)`, a bound on `tr W_i` of every placement.
fn trace_bound(sensors: &[SensorTable], n: usize, i: usize) -> f64 {
    sensors
        .iter()
        .map(|t| {
            if t.wide.is_empty() {
                t.entries.chunks(n).map(|e| e[i].white[0] + e[i].white[2]).fold(0.0, f64::max)
            } else {
                let p = t.packed;
                t.wide
                    .chunks(n * p)
                    .map(|e| crate::model::packed::trace_packed(&e[i * p..(i + 1) * p]))
                    .fold(0.0, f64::max)
            }
        })
        .sum()
}

/// The most by which two f64 evaluations of one placement's score may
/// differ: the cpu's lemma loops (`det M₀ + wᵀ adj(M₀) w`), its one
/// placement arithmetic (the sums in sensor order, then `det(I + W)`), the
/// block corners, and the reference's 4×4 Cholesky compute the same
/// function with different roundings.
///
/// Each computes `d_i = det(I + W_i)` from sums of `M` non-negative (or,
/// off the diagonal, Cauchy–Schwarz-bounded) terms and a few products, so
/// its error is at most about `(M + 8) ε (1 + W₀₀)(1 + W₁₁)`, and
/// `d_i ≥ 1 + W₀₀ + W₁₁` (as `W₀₁² ≤ W₀₀ W₁₁`), which makes the relative
/// error at most `(M + 8) ε (1 + tr W_i)`; a Cholesky factor's is of the
/// same order (its condition number is at most `1 + tr W_i`). `r = 1 / Σ_i
/// weight_i / d_i` (or its running fraction) adds `O(N ε)` relative, and
/// the score's additions `O(M ε)` of the magnitudes added. With
/// `tr W_i ≤ Σ_j max_c |w_ij(c)|²` this gives one relative `delta` per
/// problem, [`ROUNDING_ULPS`] times the sum of those counts, and the slack
/// of [`Rounding::slack`] around a score.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rounding {
    /// The relative error bound on `r` (and on each gain sum).
    pub delta: f64,
    /// `Σ_j max_c |g_j(c)|`: the largest magnitude of any placement's gain
    /// sum, or of any part of it.
    pub gain: f64,
    /// The log-space forms: `|shift|` of `ln E_all = shift + ln r`, the
    /// largest of the objects' `|ln det P_i⁻¹|`; `None` in the paper form.
    pub log_shift: Option<f64>,
}

/// The safety factor of [`Rounding`] over its operation counts.
pub const ROUNDING_ULPS: f64 = 8.0;

impl Rounding {
    pub(super) fn new(sensors: &[SensorTable], n: usize, objects: &[Predicted], log: bool) -> Rounding {
        let tr = (0..n).map(|i| trace_bound(sensors, n, i)).fold(0.0, f64::max);
        let ops = (sensors.len() + n + 8) as f64;
        // A 3-D table's screens expand `det(M + W)` by cofactors (every
        // term up to `(1 + tr)³` against a determinant of at least
        // `1 + tr`), one power of `(1 + tr)` more than the 2 × 2 lemma.
        // Past three dimensions every arithmetic takes `det(I + W)` by
        // the pivots of a factorisation (L D Lᵀ, Cholesky), whose relative
        // error is about `k² (k + 1) ε κ` with `κ ≤ 1 + tr` (backward error
        // `γ_{k+1} |L| |D| |Lᵀ|`, entries at most `1 + tr`, against
        // eigenvalues of at least 1): `k³` of them.
        let size = match dimensions(sensors) {
            2 => 1.0 + tr,
            3 => (1.0 + tr) * (1.0 + tr),
            k => (k * k * k) as f64 * (1.0 + tr),
        };
        let delta = ROUNDING_ULPS * ops * f64::EPSILON * size;
        let gain = sensors.iter().map(|t| t.gain.iter().fold(0.0, |m: f64, g| m.max(g.abs()))).sum();
        let log_shift = log.then(|| objects.iter().map(|o| o.ln_det_info.abs()).fold(0.0, f64::max));
        Rounding { delta, gain, log_shift }
    }

    /// How far from `score` another f64 evaluation of a placement scoring
    /// `score` may lie: `delta · (|score| + 2 Σ_j max |g_j|)` in the paper
    /// form (the error of `e^shift r` is relative to `|score − gain|`),
    /// `delta · (1 + |score| + 2 Σ_j max |g_j| + 2 |shift|)` in the log forms
    /// (`ln r` errs by `delta` absolutely, the additions relatively). Not
    /// finite (a screen then lets everything through) where `delta` is not.
    #[inline]
    pub fn slack(&self, score: f64) -> f64 {
        let size = score.abs() + 2.0 * self.gain;
        let size = match self.log_shift {
            Some(shift) => 1.0 + size + 2.0 * shift,
            None => size,
        };
        let s = self.delta * size;
        if s.is_nan() { f64::INFINITY } else { s }
    }

    /// `score − slack(score)`: a screen at this value lets through every
    /// placement whose score in any of the project's arithmetics reaches
    /// `score` (−∞ for −∞, and where the slack is not finite).
    #[inline]
    pub fn lowered(&self, score: f64) -> f64 {
        let s = score - self.slack(score);
        if s.is_nan() { f64::NEG_INFINITY } else { s }
    }
}
