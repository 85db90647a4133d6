//! The f64 reference backend: eq. 20 evaluated straight from the paper with
//! faer, one placement at a time. It is the oracle the fast paths are tested
//! against, so it shares nothing with them but the model and the scalar score
//! definitions: observations are recomputed from the arm and camera models
//! (not read from the stage-1 table), the prior information is inverted and
//! the posterior information `J_i = P_i⁻¹ + Σ_j Hᵀ R⁻¹ H` (eq. 6, 23, 27) is
//! factored as a full 4×4 matrix.

//!
//! * [`tracking`] — placements of the tracking application;
//! * [`tactile`] — contact subsets of the tactile application (eq. 60);
//! * [`tables`] — placement tables of any sensor (SPEC 4.2).

pub mod tables;
pub mod tactile;
pub mod tracking;

/// The f64 faer reference backend.
#[derive(Debug, Clone, Copy, Default)]
pub struct Reference;
