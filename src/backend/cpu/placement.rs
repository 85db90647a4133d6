//! The f64 scores of a placement, written once for every cpu path that
//! reports them: the searches' rescoring, greedy's stages ([`super::sweeps`])
//! and batch scoring ([`super::batch`]). Each does the same additions in the
//! same order, so a placement has one score to the bit, whichever path
//! computed it.
//!
//! In the whitened 2×2 form of eq. 23 (see [`super::tracking`]), with `W_i`
//! the sum of the placement's `w_ij w_ijᵀ` in sensor order and
//! `d_i = det(I + W_i)` (a reduced table's `k × k`, by its pivots), the shifted estimate term is
//! `r = e^−shift E_all = 1 / Σ_i weight_i / d_i`. Up to four objects whose
//! gains keep `Π_i d_i` below `e^600` ([`super::inner::product_safe`]) it is
//! one running fraction, `r = Π_i d_i / Σ_i weight_i Π_{l≠i} d_l`: one
//! division per placement. Then `ln E_all = shift + ln r` and
//! `I = e^shift · r + Σ_j g_j` (paper form) or `ln E_all + Σ_j g_j`.

use super::inner::{Prior, product_safe};
use crate::tracking::problem::Problem;
use crate::tracking::score::Scores;

/// The value an empty f64 sum starts from (what `Iterator::sum` folds
/// from), so that every running sum adds exactly as the others do.
pub(super) fn empty_sum() -> f64 {
    std::iter::empty::<f64>().sum()
}

/// A problem's constants of the placement arithmetic (module docs).
pub(super) struct Arith {
    pub(super) weight: Vec<f64>,
    pub(super) shift: f64,
    /// `e^shift`.
    scale: f64,
    /// The log or constrained form (scores in log space).
    pub(super) log: bool,
    /// More than one object (`E_a` is then `−Σ 1/D_j`, else 0).
    assoc: bool,
    /// `r` as one running fraction.
    pub(super) fused: bool,
    /// Packed values per object: 3 (2 × 2), or a reduced table's
    /// `k (k + 1) / 2` ([`Problem::wide`]).
    pub(super) packed: usize,
}

impl Arith {
    pub(super) fn new(problem: &Problem) -> Arith {
        let prior = Prior::new(problem);
        Arith {
            scale: prior.shift.exp(),
            shift: prior.shift,
            weight: prior.weight,
            log: problem.score().log_space(),
            assoc: problem.n_objects() > 1,
            fused: product_safe(problem),
            packed: problem.packed(),
        }
    }

    /// `d_i = det(I + W_i)` of the packed sum `w = (w₀₀, w₀₁, w₁₁)`.
    #[inline(always)]
    pub(super) fn det(w: &[f64; 3]) -> f64 {
        (1.0 + w[0]) * (1.0 + w[2]) - w[1] * w[1]
    }

    /// `d_i = det(I + W_i)` of `P` packed values: a 2 × 2 (`P = 3`,
    /// [`Self::det`]) or a reduced table's `k × k` (`P = k (k + 1) / 2`,
    /// [`crate::model::packed::det_spd_plus_identity`]).
    #[inline(always)]
    pub(super) fn det_of<const P: usize>(w: &[f64]) -> f64 {
        if P == 3 {
            Arith::det(&[w[0], w[1], w[2]])
        } else {
            let w: &[f64; P] = w[..P].try_into().expect("P packed values");
            crate::model::packed::det_spd_plus_identity(w)
        }
    }

    /// `r` of the `n` objects' `d_i` (in object order; `n` the object
    /// count, a compile-time constant where the caller's loop has one).
    #[inline(always)]
    pub(super) fn ratio(&self, n: usize, d: impl Fn(usize) -> f64) -> f64 {
        if self.fused { self.ratio_as::<true>(n, d) } else { self.ratio_as::<false>(n, d) }
    }

    /// [`Self::ratio`] with `fused` a compile-time constant (for loops that
    /// decide it once, outside).
    #[inline(always)]
    pub(super) fn ratio_as<const FUSED: bool>(&self, n: usize, d: impl Fn(usize) -> f64) -> f64 {
        let weight = &self.weight[..n];
        if FUSED {
            let (mut num, mut den) = (weight[0], d(0));
            for (i, &wt) in weight.iter().enumerate().skip(1) {
                let d = d(i);
                num = num * d + wt * den;
                den *= d;
            }
            den / num
        } else {
            let mut inv = 0.0;
            for (i, &wt) in weight.iter().enumerate() {
                inv += wt / d(i);
            }
            1.0 / inv
        }
    }

    /// [`Self::ratio`] of many placements at once (`r.len()` of them), object
    /// by object over contiguous lanes so that it vectorises: `d(i, q)` is
    /// object `i`'s `d_i` of placement `q`; `num` is scratch of `r`'s length.
    /// Each lane's operations are [`Self::ratio`]'s, in its order.
    #[inline(always)]
    pub(super) fn ratio_lanes(&self, n: usize, d: impl Fn(usize, usize) -> f64, r: &mut [f64], num: &mut [f64]) {
        let weight = &self.weight[..n];
        let num = &mut num[..r.len()];
        if self.fused {
            for (q, (den, nu)) in r.iter_mut().zip(num.iter_mut()).enumerate() {
                (*nu, *den) = (weight[0], d(0, q));
            }
            for (i, &wt) in weight.iter().enumerate().skip(1) {
                for (q, (den, nu)) in r.iter_mut().zip(num.iter_mut()).enumerate() {
                    let d = d(i, q);
                    *nu = *nu * d + wt * *den;
                    *den *= d;
                }
            }
            r.iter_mut().zip(num.iter()).for_each(|(den, &nu)| *den /= nu);
        } else {
            r.fill(0.0);
            for (i, &wt) in weight.iter().enumerate() {
                for (q, inv) in r.iter_mut().enumerate() {
                    *inv += wt / d(i, q);
                }
            }
            r.iter_mut().for_each(|inv| *inv = 1.0 / *inv);
        }
    }

    /// The score of `r` and the placement's `Σ_j g_j`.
    #[inline(always)]
    pub(super) fn score(&self, r: f64, gain: f64) -> f64 {
        if self.log { self.ln_e_all(r) + gain } else { self.scale * r + gain }
    }

    /// `ln E_all` of `r`.
    #[inline(always)]
    pub(super) fn ln_e_all(&self, r: f64) -> f64 {
        self.shift + r.ln()
    }

    /// `E_a` of the placement's `Σ_j 1/D_j`.
    #[inline(always)]
    pub(super) fn e_assoc(&self, inv_d: f64) -> f64 {
        if self.assoc { -inv_d } else { 0.0 }
    }

    /// The three scores of `r`, `Σ_j g_j` and `Σ_j 1/D_j`.
    #[inline(always)]
    pub(super) fn scores(&self, r: f64, gain: f64, inv_d: f64) -> Scores {
        Scores { score: self.score(r, gain), ln_e_all: self.ln_e_all(r), e_assoc: self.e_assoc(inv_d) }
    }

    /// The scores of `placement` (sensors `0..len`, indices in range).
    pub(super) fn of(&self, problem: &Problem, placement: &[u32]) -> Scores {
        match self.packed {
            3 => self.of_as::<3>(problem, placement),
            6 => self.of_as::<6>(problem, placement),
            10 => self.of_as::<10>(problem, placement),
            15 => self.of_as::<15>(problem, placement),
            _ => self.of_as::<21>(problem, placement),
        }
    }

    /// [`Self::of`] with `P` packed values per object ([`Arith::packed`]).
    fn of_as<const P: usize>(&self, problem: &Problem, placement: &[u32]) -> Scores {
        let n = self.weight.len();
        let mut stack = [[0.0; P]; 8];
        let mut heap = Vec::new();
        let w: &mut [[f64; P]] = if n <= stack.len() {
            &mut stack[..n]
        } else {
            heap.resize(n, [0.0; P]);
            &mut heap
        };
        let (mut gain, mut inv_d) = (empty_sum(), empty_sum());
        for (j, &c) in placement.iter().enumerate() {
            add_row(problem.sensor(j).row(c as usize), w, &mut gain, &mut inv_d);
        }
        self.scores(self.ratio(w.len(), |i| Arith::det_of::<P>(&w[i])), gain, inv_d)
    }
}

/// Adds one candidate's stage-1 row (`[g, 1/D, w_0, …]`,
/// [`crate::tracking::stage1::SensorTable::rows`], `P` values per object)
/// to a placement's running sums: every path adds a placement's sensors
/// this way, in sensor order.
#[inline(always)]
pub(super) fn add_row<const P: usize>(row: &[f64], w: &mut [[f64; P]], gain: &mut f64, inv_d: &mut f64) {
    *gain += row[0];
    *inv_d += row[1];
    for (i, wi) in w.iter_mut().enumerate() {
        let e = &row[2 + P * i..2 + P * (i + 1)];
        for (a, &b) in wi.iter_mut().zip(e) {
            *a += b;
        }
    }
}
