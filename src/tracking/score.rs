//! The placement scores of SPEC 1.4: estimate terms (eq. 17, 19), the
//! association term (eq. 13–16) and their combination (eq. 20, 28, 30).
//!
//! These scalar definitions are shared by every backend; the backends differ
//! in how they obtain `ln det J_i` (see [`crate::backend`]).

use crate::scenario::{AssociationNoise, ScoreConfig};
use serde::Serialize;

/// The three numbers that describe a placement.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Scores {
    /// `I(s)`, the maximised score (eq. 20, or its log form).
    pub score: f64,
    /// `ln E_all` (eq. 19), `E_all = 1 / Σ_i 1/det J_i`.
    pub ln_e_all: f64,
    /// `E_a = −Σ_j 1/D_j` (eq. 16); 0 with a single object.
    pub e_assoc: f64,
}

/// `ln E_all = −ln Σ_i exp(−ln E_i)` computed with the usual max-shift, so it
/// stays finite for determinants far outside the f64 range (eq. 19, SPEC 1.4).
///
/// ```
/// let ln_e = [2f64.ln(), 6f64.ln()];
/// // E_all = 1/(1/2 + 1/6) = 1.5
/// assert!((activesense::tracking::score::ln_e_all(&ln_e) - 1.5f64.ln()).abs() < 1e-15);
/// ```
pub fn ln_e_all(ln_e: &[f64]) -> f64 {
    let m = ln_e.iter().fold(f64::INFINITY, |m, &v| m.min(v));
    let s: f64 = ln_e.iter().map(|&v| (m - v).exp()).sum();
    m - s.ln()
}

/// Variance `S_ij` of the predicted measurement used by the association
/// distance (eq. 14, SPEC 1.4): `H P Hᵀ + R` ("innovation") or `H P Hᵀ`.
#[inline]
pub fn association_variance(hph: f64, r: f64, noise: AssociationNoise) -> f64 {
    match noise {
        AssociationNoise::Innovation => hph + r,
        AssociationNoise::Prediction => hph,
    }
}

/// `1/D_j` for one sensor (eq. 15–16): `D_j` is the smallest
/// `(h_a − h_b)² / (S_a + S_b)` over pairs of objects visible to the sensor,
/// `d_floor` if fewer than two are visible, and never below `d_floor`.
/// `visible` holds `(h, S)` of each visible object.
///
/// ```
/// use activesense::tracking::score::inverse_min_distance;
/// assert_eq!(inverse_min_distance(&[(0.0, 0.5)], 1e-3), 1e3);           // one object seen
/// assert_eq!(inverse_min_distance(&[(0.0, 0.5), (2.0, 0.5)], 1e-3), 0.25); // D = 4/1
/// ```
pub fn inverse_min_distance(visible: &[(f64, f64)], d_floor: f64) -> f64 {
    floored_inverse(min_distance(visible), d_floor)
}

/// `D_j` without the floor (SPEC 1.7): the smallest `(h_a − h_b)² / (S_a + S_b)`
/// over pairs of `visible` objects, `+∞` with fewer than two.
pub fn min_distance(visible: &[(f64, f64)]) -> f64 {
    let mut d = f64::INFINITY;
    for (a, &(ha, sa)) in visible.iter().enumerate() {
        for &(hb, sb) in &visible[a + 1..] {
            let dh = ha - hb;
            d = d.min(dh * dh / (sa + sb));
        }
    }
    d
}

/// `1/D_j` of eq. 16 from the unfloored `d` of [`min_distance`]: fewer than
/// two visible (`d = ∞`) or too close, the floor.
#[inline]
pub fn floored_inverse(d: f64, d_floor: f64) -> f64 {
    if d.is_finite() { 1.0 / d.max(d_floor) } else { 1.0 / d_floor }
}

/// `I(s)` from `ln E_all` and `E_a` (eq. 20): `E_all + λ E_a` ("paper"),
/// `ln E_all + λ E_a` ("log") or `ln E_all` ("constrained", SPEC 1.7, whose
/// feasible set the searches enforce).
#[inline]
pub fn combine(ln_e_all: f64, e_assoc: f64, config: &ScoreConfig) -> f64 {
    let lambda = config.assoc_weight();
    if config.log_space() { ln_e_all + lambda * e_assoc } else { ln_e_all.exp() + lambda * e_assoc }
}

/// `I(s)` from `ln E_all` and the placement's additive part `Σ_j g_j(c_j)`
/// ([`crate::tracking::problem::SensorTable::gain`]: `λ E_a` plus the search
/// term): `E_all + gain` (paper form) or `ln E_all + gain`.
#[inline]
pub fn with_gain(ln_e_all: f64, gain: f64, config: &ScoreConfig) -> f64 {
    if config.log_space() { ln_e_all + gain } else { ln_e_all.exp() + gain }
}

/// All three scores from the per-object `ln det J_i`, the per-sensor `1/D_j`
/// and the search value `V(s)` of the placement (docs/design/reacquisition.md):
/// `I = combine(ln E_all, E_a) + μ V`. With one object the association term
/// is absent (paper Section III-A).
pub fn scores(ln_det: &[f64], inv_d: impl Iterator<Item = f64>, search: f64, config: &ScoreConfig) -> Scores {
    let ln_e_all = ln_e_all(ln_det);
    let e_assoc = if ln_det.len() > 1 { -inv_d.sum::<f64>() } else { 0.0 };
    let score = combine(ln_e_all, e_assoc, config) + if search != 0.0 { config.search_weight * search } else { 0.0 };
    Scores { score, ln_e_all, e_assoc }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::ScoreForm;

    #[test]
    fn log_space_matches_direct_determinants() {
        // Direct f64 evaluation of eq. 19 where it does not overflow.
        let dets = [3.5e4, 1.2e6, 7.0e2];
        let direct = 1.0 / dets.iter().map(|d| 1.0 / d).sum::<f64>();
        let ln: Vec<f64> = dets.iter().map(|d: &f64| d.ln()).collect();
        assert!((ln_e_all(&ln) - direct.ln()).abs() < 1e-14);
        // Far outside the f64 range it stays finite and exact.
        let huge = [1000.0, 1000.0 + 2f64.ln()];
        assert!((ln_e_all(&huge) - (1000.0 + (2.0f64 / 3.0).ln())).abs() < 1e-12);
    }

    #[test]
    fn association_floor_and_pairs() {
        // Same image coordinate: D = 0 raised to the floor.
        assert_eq!(inverse_min_distance(&[(0.3, 1.0), (0.3, 1.0)], 0.01), 100.0);
        // Minimum over three pairs: (0,1) D=1/2, (1,2) D=4/2, (0,2) D=9/2.
        let v = [(0.0, 1.0), (1.0, 1.0), (3.0, 1.0)];
        assert!((inverse_min_distance(&v, 1e-3) - 2.0).abs() < 1e-15);
        assert_eq!(inverse_min_distance(&[], 0.5), 2.0);
    }

    #[test]
    fn forms_and_single_object() {
        let mut cfg = ScoreConfig { lambda: 2.0, ..ScoreConfig::default() };
        let s = scores(&[1.0, 1.0], [0.5, 0.25].into_iter(), 0.0, &cfg);
        assert!((s.ln_e_all - (1.0 - 2f64.ln())).abs() < 1e-15);
        assert_eq!(s.e_assoc, -0.75);
        assert!((s.score - ((1.0 - 2f64.ln()).exp() - 1.5)).abs() < 1e-15);
        cfg.form = ScoreForm::Log;
        let s = scores(&[1.0, 1.0], [0.5].into_iter(), 0.0, &cfg);
        assert!((s.score - (1.0 - 2f64.ln() - 1.0)).abs() < 1e-15);
        let one = scores(&[4.0], [1000.0].into_iter(), 0.0, &cfg);
        assert_eq!((one.e_assoc, one.score), (0.0, 4.0));
    }
}
