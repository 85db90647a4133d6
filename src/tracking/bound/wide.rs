//! The exact-against-the-child bound of a 3-D table's last sensor (SPEC 4
//! with k = 3, [`Problem::wide`]), the counterpart of the 2 × 2 hulls.
//!
//! With the child's `M' = M⁰ + W_j(c)` fixed, a last-sensor candidate's
//! `det(M' + W)` is the affine function `det M' + Σ_t a_t x_t` of its 13
//! terms `x = [W, adj W, det W]` (the mixed expansion,
//! [`crate::model::packed::mixed_coefficients`]). Over a set of candidates
//! each term is at most `a_t · max x_t` (`a_t ≥ 0`) or `a_t · min x_t`, so
//! the box of the set's terms bounds every one of its determinants against
//! `M'` itself: the last sensor is charged for what the sensor just fixed
//! already measures, which the gains against the parent's `M⁰` are not.
//! The candidates are grouped by the objects they see, as the hulls are.

use super::*;
use crate::model::packed::{as_packed3, det3_spd, mixed_coefficients, mixed_terms};

/// Terms of the mixed expansion per candidate and object.
const TERMS: usize = 13;

/// The last sensor's candidates that see the same objects: per object the
/// box of their mixed terms, and their largest `e`.
#[derive(Debug, Clone)]
pub(super) struct WideGroup {
    lo: Vec<[f64; TERMS]>,
    hi: Vec<[f64; TERMS]>,
    e_max: f64,
}

/// Sensor `j`'s allowed candidates by visibility pattern ([`patterns`]),
/// each group's boxes of terms.
pub(super) fn wide_groups(problem: &Problem, j: usize, e: &[f64]) -> Vec<WideGroup> {
    let n = problem.n_objects();
    patterns(problem, j)
        .into_iter()
        .map(|list| {
            let (mut lo, mut hi) = (vec![[f64::INFINITY; TERMS]; n], vec![[f64::NEG_INFINITY; TERMS]; n]);
            for &c in &list {
                for i in 0..n {
                    let x = mixed_terms(as_packed3(problem.wide_entry(j, c as usize, i)));
                    for t in 0..TERMS {
                        lo[i][t] = lo[i][t].min(x[t]);
                        hi[i][t] = hi[i][t].max(x[t]);
                    }
                }
            }
            WideGroup { lo, hi, e_max: list.iter().map(|&c| e[c as usize]).fold(f64::NEG_INFINITY, f64::max) }
        })
        .collect()
}

impl Bounder<'_> {
    /// The bound of the child `node` + (sensor `node.depth` = `c`) whose one
    /// free sensor is the last, by the last sensor's boxes of terms against
    /// the child's `M'` (module docs); `ln_e` the child's `ln E_i`,
    /// `e_fixed` its fixed association terms, `scratch` `n` values.
    pub(super) fn wide_last_bound(&self, node: &Node, c: u32, ln_e: &[f64], e_fixed: f64, scratch: &mut [f64]) -> f64 {
        let p = self.problem;
        let n = p.n_objects();
        let mut best = f64::NEG_INFINITY;
        let mut coef = Vec::with_capacity(n);
        for i in 0..n {
            let mut m = *as_packed3(self.node_wide(node, i));
            m.iter_mut().zip(self.wide_entry(node.depth, c, i)).for_each(|(a, b)| *a += b);
            coef.push((det3_spd(&m), mixed_coefficients(&m)));
        }
        for group in &self.wide_last {
            for (i, (det, a)) in coef.iter().enumerate() {
                let (lo, hi) = (&group.lo[i], &group.hi[i]);
                let grow: f64 = (0..TERMS).map(|t| (a[t] * lo[t]).max(a[t] * hi[t])).sum();
                scratch[i] = ln_e[i] + (1.0 + grow / det).max(1.0).ln();
            }
            let e = if self.with_gain { e_fixed + group.e_max } else { 0.0 };
            best = best.max(self.score(scratch, e));
        }
        best
    }
}
