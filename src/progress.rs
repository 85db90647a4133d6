//! Progress of long work, reported as it goes: the searches of both
//! applications advance it, and the command line draws it as a bar.

/// Progress of a long search, in placements evaluated.
pub trait Progress: Sync {
    /// `n` more placements have been evaluated.
    fn advance(&self, n: u64);

    /// An anytime search's standing: the best score found so far and a
    /// certified upper bound on every score. By default ignored.
    fn standing(&self, _incumbent: f64, _bound: f64) {}
}

/// A [`Progress`] that ignores everything.
pub struct NoProgress;

impl Progress for NoProgress {
    fn advance(&self, _: u64) {}
}
