//! A branch-and-bound node (the fixed sensors' `M⁰_i` and `ln E_i`), its
//! children, and the gains of one more sensor against it: for 2 × 2
//! matrices by the determinant lemma (plus `det W` for rank-two entries),
//! for a table reduced to `k ≥ 3` dimensions by the pivots of `M⁰ + W`
//! (see the module docs of [`super`], fact 1).

use super::Bounder;
use crate::model::packed::{det_spd, packed_index, packed_len};
#[cfg(doc)]
use crate::tracking::problem::Problem;

/// The fixed sensors of a branch-and-bound node.
#[derive(Debug, Clone)]
pub struct Node {
    /// Packed `M⁰_i = I + Σ_fixed W_ij`, `[m00, m01, m11]`, per object
    /// (the identity, unused, for a 3-D table).
    pub m: Vec<[f64; 3]>,
    /// A reduced table's packed `k × k` `M⁰_i` of every object, one after
    /// the other (`N · k (k + 1) / 2` values, [`Problem::wide`]; empty
    /// otherwise).
    pub wide: Vec<f64>,
    /// `ln det J_i` of the fixed sensors: `ln det P_i⁻¹ + ln det M⁰_i`.
    pub ln_e: Vec<f64>,
    /// `Σ_fixed e_j` (`e_j = −1/D_j`; 0 with one object).
    pub e_assoc: f64,
    /// Number of fixed sensors (sensors `0..depth`).
    pub depth: usize,
}

/// `ln(det(M + W) / det M)` for packed `M` and packed `W` (for 2 × 2
/// matrices `det(M + W) = det M + tr(adj(M) W) + det W`, and `det W = 0`
/// for `W = w wᵀ`, the determinant lemma; `rank_two`: [`Problem::rank_two`]).
#[inline(always)]
pub(super) fn gain(m: &[f64; 3], det: f64, w: &[f64; 3], rank_two: bool) -> f64 {
    let lin = m[2] * w[0] - 2.0 * m[1] * w[1] + m[0] * w[2];
    let lin = if rank_two { lin + det2(w).max(0.0) } else { lin };
    (1.0 + lin / det).ln()
}

#[inline(always)]
pub(super) fn det2(m: &[f64; 3]) -> f64 {
    m[0] * m[2] - m[1] * m[1]
}

/// [`gain`] of a table reduced to `k ≥ 3` dimensions: `ln(det(M + W) /
/// det M)` for packed `k × k` `M` (`det` its determinant) and `W`, by the
/// stable pivots of [`det_spd`] (`M + W ⪰ M ≻ 0`). Submodularity (fact 1)
/// holds in any dimension, so the Lagrangian and Pareto relaxations take
/// these gains as they take the 2 × 2 ones.
#[inline(always)]
fn gain_wide(m: &[f64], det: f64, w: &[f64]) -> f64 {
    let mut sum = [0.0; 21];
    let sum = &mut sum[..m.len()];
    sum.iter_mut().zip(m).zip(w).for_each(|((s, &a), &b)| *s = a + b);
    (det_spd(sum) / det).ln().max(0.0)
}

impl<'a> Bounder<'a> {
    /// A reduced table's packed `k × k` entry of sensor `j`, candidate `c`,
    /// object `i`.
    #[inline(always)]
    pub(super) fn wide_entry(&self, j: usize, c: u32, i: usize) -> &'a [f64] {
        self.problem.wide_entry(j, c as usize, i)
    }

    /// A reduced table's packed `M⁰_i` of object `i` of `node`.
    #[inline(always)]
    pub(super) fn node_wide<'n>(&self, node: &'n Node, i: usize) -> &'n [f64] {
        let p = self.problem.packed();
        &node.wide[i * p..(i + 1) * p]
    }

    /// The gain of sensor `j` at candidate `c` for object `i` against the
    /// node's `M⁰` (`det` its determinant), in either algebra.
    #[inline(always)]
    pub(super) fn node_gain(&self, node: &Node, det: f64, j: usize, c: u32, i: usize) -> f64 {
        if self.problem.wide() {
            gain_wide(self.node_wide(node, i), det, self.wide_entry(j, c, i))
        } else {
            gain(&node.m[i], det, &self.problem.entry(j, c as usize, i).white, self.problem.rank_two())
        }
    }

    /// `det M⁰_i` of object `i` of `node`, in either algebra.
    #[inline(always)]
    pub(super) fn node_det(&self, node: &Node, i: usize) -> f64 {
        if self.problem.wide() { det_spd(self.node_wide(node, i)) } else { det2(&node.m[i]) }
    }

    /// `det M⁰_i` of every object of `node`, in either algebra.
    pub(super) fn node_dets(&self, node: &Node) -> Vec<f64> {
        (0..self.problem.n_objects()).map(|i| self.node_det(node, i)).collect()
    }

    /// The node with no sensor fixed.
    pub fn root(&self) -> Node {
        let n = self.problem.n_objects();
        let mut wide = Vec::new();
        if self.problem.wide() {
            let k = self.problem.dims();
            wide = vec![0.0; n * packed_len(k)];
            for m in wide.chunks_mut(packed_len(k)) {
                (0..k).for_each(|r| m[packed_index(r, r)] = 1.0);
            }
        }
        Node {
            m: vec![[1.0, 0.0, 1.0]; n],
            wide,
            ln_e: self.problem.objects().iter().map(|o| o.ln_det_info).collect(),
            e_assoc: 0.0,
            depth: 0,
        }
    }

    /// `node` with sensor `node.depth` fixed to candidate `c`.
    pub fn child(&self, node: &Node, c: u32) -> Node {
        let j = node.depth;
        let mut out = node.clone();
        if self.problem.wide() {
            let p = self.problem.packed();
            for (i, (m, ln_e)) in out.wide.chunks_mut(p).zip(out.ln_e.iter_mut()).enumerate() {
                let w = self.wide_entry(j, c, i);
                *ln_e += gain_wide(m, det_spd(m), w);
                m.iter_mut().zip(w).for_each(|(a, b)| *a += b);
            }
            out.e_assoc += self.e[j][c as usize];
            out.depth += 1;
            return out;
        }
        for (i, (m, ln_e)) in out.m.iter_mut().zip(out.ln_e.iter_mut()).enumerate() {
            let w = self.problem.entry(j, c as usize, i).white;
            let det = det2(m);
            *ln_e += gain(m, det, &w, self.problem.rank_two());
            *m = [m[0] + w[0], m[1] + w[1], m[2] + w[2]];
        }
        out.e_assoc += self.e[j][c as usize];
        out.depth += 1;
        out
    }
}
