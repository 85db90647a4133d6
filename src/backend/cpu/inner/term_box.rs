//! The box of a block of inner candidates' terms: per object the smallest
//! and largest of each of the `T` terms a kernel's determinant is a function
//! of, and the block's largest gain. The 3 × 3 kernel ([`super::WideKernel`],
//! 13 terms of the mixed expansion) and the order-k one
//! ([`super::PivotKernel`], the `k (k + 1) / 2` packed values of `W`) bound
//! a block's scores by the corner of its box.

use super::blocks::{max_of, min_of};

/// The box of one block's terms (see the module docs).
#[derive(Debug, Clone)]
pub(crate) struct TermBox<const T: usize> {
    pub(crate) lo: Vec<[f64; T]>,
    pub(crate) hi: Vec<[f64; T]>,
    pub(crate) ea_max: f64,
}

impl<const T: usize> TermBox<T> {
    /// The box of inner candidates `range` (positions in the inner list)
    /// of `terms` in structure-of-arrays order (`terms[(i · T + t) · len +
    /// k]`: term `t` of candidate `k` for object `i`), `ea` the gains.
    pub(crate) fn of(terms: &[f64], ea: &[f64], n: usize, len: usize, range: std::ops::Range<usize>) -> TermBox<T> {
        let (mut lo, mut hi) = (vec![[0.0; T]; n], vec![[0.0; T]; n]);
        for i in 0..n {
            for t in 0..T {
                let col = &terms[(i * T + t) * len + range.start..(i * T + t) * len + range.end];
                (lo[i][t], hi[i][t]) = (min_of(col), max_of(col));
            }
        }
        TermBox { lo, hi, ea_max: max_of(&ea[range]) }
    }

    /// The largest of `Σ_t a_t x_t` over the box of object `i`: each term at
    /// whichever end its coefficient favours.
    #[inline]
    pub(crate) fn max_linear(&self, i: usize, a: &[f64; T]) -> f64 {
        let (lo, hi) = (&self.lo[i], &self.hi[i]);
        (0..T).map(|t| (a[t] * lo[t]).max(a[t] * hi[t])).sum()
    }

    /// The boxes of every run of `block` consecutive candidates.
    pub(crate) fn blocks(terms: &[f64], ea: &[f64], n: usize, len: usize, block: usize) -> Vec<TermBox<T>> {
        (0..len.div_ceil(block))
            .map(|b| TermBox::of(terms, ea, n, len, b * block..((b + 1) * block).min(len)))
            .collect()
    }
}
