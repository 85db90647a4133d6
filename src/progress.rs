//! Progress of long work, reported as it goes: the searches of both
//! applications advance it, and the command line draws it as a bar.

/// Progress of a long search, in placements evaluated.
pub trait Progress: Sync {
    /// `n` more placements have been evaluated. Long work that evaluates
    /// none (building a problem's tables) calls `advance(0)` every few
    /// milliseconds, so that a hook which stops work (Python's Ctrl-C) is
    /// reached promptly.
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

/// A [`Progress`] that passes on only the checks of another: every
/// `advance` reaches `0` as `advance(0)`, and standings are dropped. For
/// work nested in a larger unit of progress (a search inside one step of a
/// closed loop, a table build before a search), so that an interrupting
/// hook still sees it often without the outer count being disturbed.
pub struct ChecksOnly<'a>(pub &'a dyn Progress);

impl Progress for ChecksOnly<'_> {
    fn advance(&self, _: u64) {
        self.0.advance(0);
    }
}
