//! The fused loop's per-prefix state for `N` objects (the determinant
//! lemma's `det M₀` and adjugate per object, the prior weights, the inner
//! candidates' packed `w wᵀ`): one placement's running fraction, a block
//! corner's, and the division-free sweep over a band's blocks.
//!
//! `R2`: whether an inner candidate's packed `W = (a₀, a₁, a₂)` may have
//! rank two (a placement table's sensor of m > 1 components, SPEC 4). For
//! 2 × 2 matrices `det(M₀ + W) = det M₀ + tr(adj(M₀) W) + det W` exactly,
//! and `det W = a₀ a₂ − a₁²` vanishes for `W = w wᵀ`: the rank-one loops
//! (`R2 = false`, every camera) leave it out, so their arithmetic is the
//! lemma's alone. Over a box, `0 ≤ det W ≤ a₀ a₂ ≤ max a₀ · max a₂`
//! (`W ⪰ 0`), the corner's term.

use super::blocks::Blocks;

/// The fused loop's per-prefix constants for `N` objects.
pub(super) struct FusedPrefix<'s, const N: usize, const R2: bool> {
    pub(super) det0: [f64; N],
    pub(super) coef: [[f64; 3]; N],
    pub(super) wt: [f64; N],
    pub(super) a: [[&'s [f64]; 3]; N],
}

impl<'s, const N: usize, const R2: bool> FusedPrefix<'s, N, R2> {
    /// Points the inner candidates' packed `w wᵀ` at `white`
    /// (`[(i·3 + t)·len + k]`, `len` candidates: a band's).
    #[inline(always)]
    pub(super) fn point(&mut self, white: &'s [f64], len: usize) {
        for i in 0..N {
            let base = i * 3 * len;
            for t in 0..3 {
                self.a[i][t] = &white[base + t * len..base + (t + 1) * len];
            }
        }
    }

    /// `(den, num) = (Π_i d_i, Σ_i wt_i Π_{l≠i} d_l)` of inner candidate `k`,
    /// with `d_i = det M₀ + wᵀ adj(M₀) w` (determinant lemma): `den / num =
    /// e^shift · E_all`, and `num > 0` because every `d_i ≥ 1` and `wt_i > 0`.
    #[inline(always)]
    pub(super) fn parts(&self, k: usize) -> (f64, f64) {
        self.fraction(|i| self.d(i, k, |a0, a1, a2| a0 * a2 - a1 * a1))
    }

    /// [`Self::parts`] of a box corner ([`Self::corner`]'s columns): with
    /// rank-two entries `det W` is bounded by `max a₀ · max a₂` (module docs).
    #[inline(always)]
    fn corner_parts(&self, k: usize) -> (f64, f64) {
        self.fraction(|i| self.d(i, k, |a0, _, a2| a0 * a2))
    }

    /// `d_i = det M₀ + c · a` of candidate (or corner) `k`, plus
    /// `det_w(a₀, a₁, a₂)` with rank-two entries (`R2`).
    #[inline(always)]
    fn d(&self, i: usize, k: usize, det_w: impl Fn(f64, f64, f64) -> f64) -> f64 {
        let (a, c) = (&self.a[i], &self.coef[i]);
        let (a0, a1, a2) = (a[0][k], a[1][k], a[2][k]);
        let d = self.det0[i] + c[0] * a0 + c[1] * a1 + c[2] * a2;
        if R2 { d + det_w(a0, a1, a2) } else { d }
    }

    /// [`Self::parts`] at the corner of a [`Blocks`] row's box: every `d_i`
    /// at its largest over the block, so `den / num` at least any of its
    /// candidates'.
    #[inline(always)]
    pub(super) fn upper(&self, row: &[f64]) -> (f64, f64) {
        self.fraction(|i| {
            let (b, c) = (&row[4 * i..4 * i + 4], &self.coef[i]);
            let a1 = if c[1] >= 0.0 { b[2] } else { b[1] };
            let d = self.det0[i] + c[0] * b[0] + c[1] * a1 + c[2] * b[3];
            if R2 { d + b[0] * b[3] } else { d }
        })
    }

    /// The running fraction `(Π_i d_i, Σ_i wt_i Π_{l≠i} d_l)` of the `d_i`.
    #[inline(always)]
    pub(super) fn fraction(&self, d: impl Fn(usize) -> f64) -> (f64, f64) {
        // Object 0 opens the running fraction as `wt_0 / d_0`.
        let (mut num, mut den) = (self.wt[0], d(0));
        for i in 1..N {
            let d = d(i);
            num = num * d + self.wt[i] * den;
            den *= d;
        }
        (den, num)
    }

    /// The prefix's [`FusedPrefix`] at the blocks' box corners: per object the
    /// columns `max a₀`, `max a₁` or `min a₁` (by the sign of `c₁`) and
    /// `max a₂` of every block, so that `corner.corner_parts(b)` is
    /// [`Self::upper`] of block `b`.
    #[inline(always)]
    pub(super) fn corner<'b>(&self, blocks: &'b Blocks) -> FusedPrefix<'b, N, R2> {
        let mut c = FusedPrefix { det0: self.det0, coef: self.coef, wt: self.wt, a: [[&[]; 3]; N] };
        for i in 0..N {
            let a1 = if self.coef[i][1] >= 0.0 { 4 * i + 2 } else { 4 * i + 1 };
            c.a[i] = [blocks.col(4 * i), blocks.col(a1), blocks.col(4 * i + 3)];
        }
        c
    }

    /// The division-free offer with block bounds. First the box of every
    /// candidate, then one vectorised pass over the blocks' corners
    /// (`reach(factor, den, num) ≥ 0` when a block may reach `need`, into
    /// `screen`), then per block that may: `buf[k] = margin(k, den, num)`,
    /// whose sign is that of `score − floor`, counting the non-negative ones;
    /// then, only if there are any, their `score(k, den, num)` pushed to
    /// `hits` (with the candidate's position) when it reaches `floor`.
    /// Returns the candidates whose margin was computed (those of the
    /// blocks the box did not rule out).
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    pub(super) fn sweep(
        &self,
        buf: &mut [f64],
        screen: &mut Vec<f64>,
        blocks: &Blocks,
        reach: impl Fn(f64, f64, f64) -> f64,
        margin: impl Fn(usize, f64, f64) -> f64,
        score: impl Fn(usize, f64, f64) -> f64,
        floor: f64,
        hits: &mut Vec<(f64, u32)>,
    ) -> u64 {
        let len = buf.len();
        let root = blocks.root(N);
        let (den, num) = self.upper(root);
        if !(reach(root[4 * N], den, num) >= 0.0) {
            return 0;
        }
        let corner = self.corner(blocks);
        let factor = blocks.col(4 * N);
        screen.clear();
        screen.resize(blocks.n_blocks, 0.0);
        for (b, m) in screen.iter_mut().enumerate() {
            let (den, num) = corner.corner_parts(b);
            *m = reach(factor[b], den, num);
        }
        // (A NaN margin, from an overflowing threshold, skips the block:
        // nothing reaches such a `floor`.) Most blocks are skipped, so the
        // loop over them is the test alone.
        let mut scored = 0;
        for b in (0..blocks.n_blocks).filter(|&b| screen[b] >= 0.0) {
            let lo = b * blocks.size;
            let hi = (lo + blocks.size).min(len);
            scored += (hi - lo) as u64;
            let mut reached = 0usize;
            for (k, m) in buf[lo..hi].iter_mut().enumerate() {
                let (den, num) = self.parts(lo + k);
                *m = margin(lo + k, den, num);
                reached += (*m >= 0.0) as usize;
            }
            if reached == 0 {
                continue;
            }
            for k in (lo..hi).filter(|&k| buf[k] >= 0.0) {
                let (den, num) = self.parts(k);
                let s = score(k, den, num);
                if s >= floor {
                    hits.push((s, blocks.perm[k]));
                }
            }
        }
        scored
    }
}
