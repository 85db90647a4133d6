//! The kernel of a table reduced to `k > 3` dimensions (SPEC 4, an object
//! whose entries span four to six whitened dimensions, such as a planar
//! radar's range, bearing and range rate on `[x, vx, y, vy]`;
//! [`Problem::dims`]): every inner candidate that its block's bound lets
//! through scored by the placement arithmetic itself.
//!
//! With the outer sensors fixed to the packed sum `S₀ = Σ_outer W` per
//! object, a candidate's `d_i = det(I + S₀ + W)` is taken by the `L D Lᵀ`
//! pivots of [`crate::model::packed::det_spd`] (`k (k + 1) / 2` additions,
//! then about `k³ / 3` multiply-adds and `k (k − 1) / 2` divisions), runs
//! of [`BLOCK`] candidates side by side, and `r = 1 / Σ_i wt_i / d_i` by
//! [`Arith::ratio`]. Past three dimensions no expansion of `det(M₀ + W)` is
//! affine in a few terms of `W` (the 3 × 3 kernel's is,
//! [`super::WideKernel`]), but it has an upper bound whose factors are:
//! with `M₀ = I + S₀ = L Lᵀ` and `X = L⁻¹ W L⁻ᵀ ⪰ 0`,
//! `det(M₀ + W) = det M₀ · det(I + X) ≤ det M₀ · Π_r (1 + X_rr)`
//! (Hadamard's inequality for the positive definite `I + X`), and each
//! `X_rr = u_rᵀ W u_r` (`u_r` row `r` of `L⁻¹`) is linear in `W`. Over a
//! block of candidates each factor is at most its value at the corner of
//! the box of their packed `W` ([`TermBox`]), so a block whose corners'
//! score misses the screen's floor (by more than the rounding of either)
//! is skipped whole, and the box of every candidate bounds a prefix.
//! (Hadamard's product is at most the arithmetic-geometric mean bound
//! `(1 + tr X / k)^k`, many times less for the low-rank entries of a
//! sensor of fewer components than dimensions.)

use super::term_box::TermBox;
use super::*;
use crate::backend::cpu::placement::Arith;
use crate::model::packed::{cholesky_packed, det_spd, lower_inverse, order_of, packed_index};

/// Candidates per block of the screen (and per run of the scoring loop).
const BLOCK: usize = 32;

/// A block is skipped only when its corner misses the floor by more than
/// this much of the magnitudes its score is made of, or twice the
/// problem's rounding `delta` where that is more (as the 3 × 3 kernel's).
const BLOCK_SLACK: f64 = 1e-9;

/// The order-`k` kernel, `P = k (k + 1) / 2` packed values per object
/// (see the module docs).
pub(crate) struct PivotKernel<'a, const P: usize> {
    pub(crate) c: InnerSpace<'a>,
    /// `[(i · P + t) · len + k]`: packed value `t` of the `W` of inner
    /// candidate `k` and object `i` (structure of arrays: a run's values
    /// of one `t` are contiguous).
    terms: Vec<f64>,
    /// The placement arithmetic that decides ([`Arith::of`]).
    arith: Arith,
    /// The boxes of [`BLOCK`] consecutive candidates, and of all of them,
    /// built on first use (a greedy stage's one prefix needs neither).
    blocks: std::sync::OnceLock<Vec<TermBox<P>>>,
    root: std::sync::OnceLock<TermBox<P>>,
    /// [`BLOCK_SLACK`] or twice the rounding's `delta`.
    block_slack: f64,
}

/// A prefix's side: per object `S₀` and, for the bounds, `det M₀` and the
/// coefficients of each `X_rr = u_rᵀ W u_r` in `W`'s packed values
/// (off-diagonal entries doubled), `k` of them per object.
struct Prefix<const P: usize> {
    sum: Vec<[f64; P]>,
    det: Vec<f64>,
    rows: Vec<[f64; P]>,
}

impl<'a, const P: usize> PivotKernel<'a, P> {
    pub(crate) fn new(problem: &'a Problem, space: &'a SearchSpace, order: Option<&[usize]>) -> PivotKernel<'a, P> {
        let c = InnerSpace::new(problem, space, order);
        let (n, len) = (problem.n_objects(), c.inner.len());
        let mut terms = vec![0.0; n * P * len];
        for (k, &cand) in c.inner.iter().enumerate() {
            for i in 0..n {
                for (t, &v) in problem.wide_entry(c.inner_sensor, cand as usize, i).iter().enumerate() {
                    terms[(i * P + t) * len + k] = v;
                }
            }
        }
        let block_slack = BLOCK_SLACK.max(2.0 * problem.rounding().delta);
        let (blocks, root) = (std::sync::OnceLock::new(), std::sync::OnceLock::new());
        PivotKernel { c, terms, arith: Arith::new(problem), blocks, root, block_slack }
    }

    /// The blocks' boxes, built on first use.
    fn blocks(&self) -> &[TermBox<P>] {
        let (n, len) = (self.c.problem.n_objects(), self.c.inner.len());
        self.blocks.get_or_init(|| TermBox::blocks(&self.terms, &self.c.ea, n, len, BLOCK))
    }

    /// The box of every candidate, built on first use.
    fn root(&self) -> &TermBox<P> {
        let (n, len) = (self.c.problem.n_objects(), self.c.inner.len());
        self.root.get_or_init(|| TermBox::of(&self.terms, &self.c.ea, n, len, 0..len))
    }

    /// `S₀ = Σ_outer W` of every object after `outer`, in sensor order
    /// (from zero, as the placement arithmetic adds them), with the
    /// bounds' `det M₀` and `M₀⁻¹` when `bounds`.
    fn prefix(&self, outer: &[u32], bounds: bool) -> Prefix<P> {
        let p = self.c.problem;
        let n = p.n_objects();
        let mut sum = vec![[0.0; P]; n];
        for (&j, &c) in self.c.outer_sensors.iter().zip(outer) {
            for (i, s) in sum.iter_mut().enumerate() {
                s.iter_mut().zip(p.wide_entry(j, c as usize, i)).for_each(|(a, &b)| *a += b);
            }
        }
        let k = order_of(P);
        let (mut det, mut rows) = (Vec::new(), Vec::new());
        if bounds {
            for s in &sum {
                let mut m = *s;
                (0..k).for_each(|r| m[packed_index(r, r)] += 1.0);
                det.push(det_spd(&m));
                // (M₀ ⪰ I: the factor exists; NaN where a sum is not finite,
                // which lets every block through.)
                let mut l = [0.0; 21];
                let inv = match cholesky_packed(&m, &mut l) {
                    Some(()) => lower_inverse(&l, k),
                    None => [f64::NAN; 21],
                };
                for r in 0..k {
                    let u = |q: usize| if q <= r { inv[packed_index(r, q)] } else { 0.0 };
                    let mut b = [0.0; P];
                    for a in 0..k {
                        for c in 0..=a {
                            b[packed_index(a, c)] = if a == c { u(a) * u(a) } else { 2.0 * u(a) * u(c) };
                        }
                    }
                    rows.push(b);
                }
            }
        }
        Prefix { sum, det, rows }
    }

    /// `out[q] = r` of inner candidates `base..base + out.len()` (at most
    /// [`BLOCK`]): per object each candidate's `det(I + S₀ + W)` by its
    /// pivots across the run, then the placement arithmetic's fraction.
    #[inline(always)]
    fn run(&self, prefix: &Prefix<P>, base: usize, out: &mut [f64], d: &mut [[f64; BLOCK]]) {
        let (len, lanes) = (self.c.inner.len(), out.len());
        for (i, (d, s)) in d.iter_mut().zip(&prefix.sum).enumerate() {
            for (q, d) in d[..lanes].iter_mut().enumerate() {
                let m: [f64; P] = std::array::from_fn(|t| s[t] + self.terms[(i * P + t) * len + base + q]);
                *d = Arith::det_of::<P>(&m);
            }
        }
        for (q, o) in out.iter_mut().enumerate() {
            *o = self.arith.ratio(d.len(), |i| d[i][q]);
        }
    }

    /// The score of `r` and an inner candidate's gain after a prefix of
    /// gains `ea0`.
    #[inline(always)]
    fn score_of(&self, r: f64, ea: f64, ea0: f64) -> f64 {
        self.arith.score(r, ea0 + self.c.lambda * ea)
    }

    /// An upper bound on the score of every candidate of `bx` after the
    /// prefix (module docs), raised by the block slack of its magnitudes.
    fn corner(&self, prefix: &Prefix<P>, bx: &TermBox<P>, ea0: f64) -> f64 {
        let k = order_of(P);
        let d = |i: usize| {
            let rows = &prefix.rows[i * k..(i + 1) * k];
            prefix.det[i] * rows.iter().map(|b| 1.0 + bx.max_linear(i, b).max(0.0)).product::<f64>()
        };
        let r = self.arith.ratio(prefix.det.len(), d);
        let s = self.score_of(r, bx.ea_max, ea0);
        let size = s.abs() + self.arith.shift.abs() + ea0.abs() + bx.ea_max.abs();
        if s.is_nan() { f64::INFINITY } else { s + self.block_slack * size }
    }
}

impl<const P: usize> InnerKernel for PivotKernel<'_, P> {
    fn space(&self) -> &InnerSpace<'_> {
        &self.c
    }

    fn score(&self, placement: &[u32]) -> f64 {
        self.arith.of(self.c.problem, placement).score
    }

    fn fill(&self, outer: &[u32], out: &mut [f64], _scratch: &mut Vec<f64>) -> KernelValue {
        let prefix = self.prefix(outer, false);
        let ea0 = self.c.prefix_assoc(outer);
        let mut d = vec![[0.0; BLOCK]; prefix.sum.len()];
        for (b, o) in out.chunks_mut(BLOCK).enumerate() {
            self.run(&prefix, b * BLOCK, o, &mut d);
            for (q, o) in o.iter_mut().enumerate() {
                *o = self.score_of(*o, self.c.ea[b * BLOCK + q], ea0);
            }
        }
        KernelValue::Score
    }

    /// The blocks whose corner reaches `floor` (module docs), then their
    /// candidates' scores filtered at `floor` lowered by the rounding.
    fn screen(
        &self,
        outer: &[u32],
        floor: f64,
        hits: &mut Vec<(f64, u32)>,
        buf: &mut [f64],
        scratch: &mut Vec<f64>,
    ) -> u64 {
        if floor == f64::NEG_INFINITY {
            return screen_filtered(self, outer, floor, hits, buf, scratch);
        }
        let prefix = self.prefix(outer, true);
        let ea0 = self.c.prefix_assoc(outer);
        let floor_m = self.c.problem.rounding().lowered(floor);
        let (mut d, mut scored) = (vec![[0.0; BLOCK]; prefix.sum.len()], 0);
        for (b, bx) in self.blocks().iter().enumerate() {
            if self.corner(&prefix, bx, ea0) < floor_m {
                continue;
            }
            let (lo, hi) = (b * BLOCK, ((b + 1) * BLOCK).min(buf.len()));
            scored += (hi - lo) as u64;
            self.run(&prefix, lo, &mut buf[lo..hi], &mut d);
            for k in lo..hi {
                let s = self.score_of(buf[k], self.c.ea[k], ea0);
                if s >= floor_m || s.is_nan() {
                    hits.push((s, k as u32));
                }
            }
        }
        scored
    }

    fn bound(&self, outer: &[u32]) -> Option<f64> {
        Some(self.corner(&self.prefix(outer, true), self.root(), self.c.prefix_assoc(outer)))
    }

    fn warm(&self) {
        self.blocks();
    }
}
