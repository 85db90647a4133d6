//! Contact selection (eq. 60) on the reference backend: every subset's
//! `ln det(J + Σ A_s)` by faer's Cholesky, one at a time.

use crate::backend::reference::Reference;
use crate::error::{Error, Result};
use crate::progress::Progress;
use crate::tactile::problem::ContactProblem;
use crate::tactile::problem::{free_sites, ln_det_reference};
use crate::tactile::scorer::SubsetScorer;

/// Calls `f` on every `k`-subset of `items` in lexicographic order.
fn for_each_subset(items: &[usize], k: usize, f: &mut dyn FnMut(&[usize])) {
    fn rec(items: &[usize], k: usize, start: usize, cur: &mut Vec<usize>, f: &mut dyn FnMut(&[usize])) {
        if cur.len() == k {
            f(cur);
            return;
        }
        for i in start..=items.len() - (k - cur.len()) {
            cur.push(items[i]);
            rec(items, k, i + 1, cur, f);
            cur.pop();
        }
    }
    rec(items, k, 0, &mut Vec::with_capacity(k), f);
}

impl SubsetScorer for Reference {
    fn name(&self) -> &'static str {
        "reference"
    }

    fn best_subset_with(
        &self,
        problem: &ContactProblem,
        base: &[usize],
        k: usize,
        progress: &dyn Progress,
    ) -> Result<(Vec<usize>, u64)> {
        let free = free_sites(problem, base, k)?;
        let mut best = (f64::NEG_INFINITY, Vec::new());
        let mut count = 0u64;
        let mut all = base.to_vec();
        for_each_subset(&free, k, &mut |s| {
            all.truncate(base.len());
            all.extend_from_slice(s);
            let v = ln_det_reference(problem, &all);
            count += 1;
            if count.is_multiple_of(4096) {
                progress.advance(4096);
            }
            if v > best.0 {
                best = (v, s.to_vec());
            }
        });
        progress.advance(count % 4096);
        if best.1.is_empty() {
            return Err(Error::Numerical(format!(
                "no subset of {k} of the {} free sites has a finite ln det",
                free.len()
            )));
        }
        Ok((best.1, count))
    }
}
