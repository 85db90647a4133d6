//! The tactile application's scorer contract: the best `k`-subset of
//! contact sites (eq. 60), which every backend implements and
//! [`crate::tactile::select`] is written once on top of.

use crate::error::Result;
use crate::progress::{NoProgress, Progress};
use crate::tactile::problem::ContactProblem;

/// A backend that scores sets of contact sites.
pub trait SubsetScorer: Sync {
    /// Short name.
    fn name(&self) -> &'static str;

    /// The best `k`-subset of the sites not in `base`, each scored together
    /// with `base`: `max ln det(J + Σ_{base} A + Σ_{S} A)`. Ties go to the
    /// lexicographically smallest subset (f64); an f32 backend may return any
    /// subset within SPEC 3's tolerance. Returns the subset (increasing) and
    /// the number of subsets scored.
    fn best_subset(&self, problem: &ContactProblem, base: &[usize], k: usize) -> Result<(Vec<usize>, u64)> {
        self.best_subset_with(problem, base, k, &NoProgress)
    }

    /// [`SubsetScorer::best_subset`], advancing `progress` by the subsets
    /// scored as they are scored (a long exhaustive selection shows a bar).
    fn best_subset_with(
        &self,
        problem: &ContactProblem,
        base: &[usize],
        k: usize,
        progress: &dyn Progress,
    ) -> Result<(Vec<usize>, u64)>;
}
