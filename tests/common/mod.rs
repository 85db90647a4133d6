//! Shared helpers of the integration tests.
#![allow(dead_code)]

use activesense::Scores;

/// SPEC 3 tolerance on `ln E_all`, applied here to the f64 fast path, which
/// must do far better than the f32 bound: `|Δ| ≤ tol · max(1, |ref|)`.
pub const LN_TOL: f64 = 1e-9;

/// A seed for this run: `ACTIVESENSE_TEST_SEED` if set (to replay a
/// failure), otherwise fresh from the clock. Printed so a failure names it.
pub fn fresh_seed(test: &str) -> u64 {
    let seed = std::env::var("ACTIVESENSE_TEST_SEED").ok().and_then(|s| s.parse().ok()).unwrap_or_else(|| {
        std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_nanos() as u64
    });
    eprintln!("{test}: seed {seed} (replay with ACTIVESENSE_TEST_SEED={seed})");
    seed
}

/// Asserts that `got` agrees with the reference `want`.
pub fn assert_scores_close(got: &Scores, want: &Scores, what: &str) {
    let tol = LN_TOL * want.ln_e_all.abs().max(1.0);
    assert!(
        (got.ln_e_all - want.ln_e_all).abs() <= tol,
        "{what}: ln_e_all {} vs reference {}",
        got.ln_e_all,
        want.ln_e_all
    );
    let ea_tol = 1e-12 * want.e_assoc.abs().max(1e-300);
    assert!(
        (got.e_assoc - want.e_assoc).abs() <= ea_tol,
        "{what}: e_assoc {} vs reference {}",
        got.e_assoc,
        want.e_assoc
    );
    assert!(got.score.is_finite(), "{what}: non-finite score {}", got.score);
    assert!(
        (got.score - want.score).abs() <= LN_TOL * want.score.abs().max(1.0),
        "{what}: score {} vs reference {}",
        got.score,
        want.score
    );
}

/// Whether `got` is within the tie tolerance of the optimum `best` (both
/// reference scores): SPEC 1.5 lets a backend return any such placement.
pub fn within_tie(got: f64, best: f64) -> bool {
    got >= best - LN_TOL * best.abs().max(1.0)
}
