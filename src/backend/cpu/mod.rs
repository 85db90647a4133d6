//! The fast CPU backend: f64, multi-threaded (rayon).
//!
//! * [`tracking`] — placements of the tracking application, on the stage-1
//!   table (exhaustive, batch, and the leaves of exact search);
//! * [`tactile`] — contact subsets of the tactile application (eq. 60);
//! * `placement` — the f64 scores of one placement, the arithmetic every path reports;
//! * `batch` — batch scoring on the stage-1 rows, the columns asked for only;
//! * `sweeps` — greedy stages and coordinate-ascent moves on running sums;
//! * `inner` — the inner loops of tracking search (lemma and factor kernels).

mod batch;
mod inner;
mod placement;
mod sweeps;
pub mod tactile;
pub mod tracking;

/// Which determinant kernel the CPU backend uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Kernel {
    /// Whitened 2×2 form with the determinant lemma (fast).
    #[default]
    Lemma,
    /// Packed 4×4 accumulate-and-Cholesky (generic).
    Factor,
}

/// The fast CPU backend.
#[derive(Debug, Clone, Copy, Default)]
pub struct Cpu {
    /// The determinant kernel.
    pub kernel: Kernel,
}
