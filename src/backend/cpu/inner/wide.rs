//! The 3 × 3 kernel of a 3-D table (SPEC 4, an object whose entries span
//! three whitened dimensions, [`Problem::wide`]): the lemma kernel's inner
//! loop with the mixed expansion in place of the determinant lemma.
//!
//! With the outer sensors fixed to `M₀ = I₃ + Σ_outer W` per object, every
//! inner candidate's `d_i = det(M₀ + W)` is, for symmetric 3 × 3 matrices,
//! exactly `det M₀ + tr(adj(M₀) W) + tr(M₀ adj(W)) + det W`
//! ([`crate::model::packed::mixed_coefficients`]): an affine function
//! `det M₀ + Σ_t a_t x_t` of the candidate's 13 terms `x = [W, adj W,
//! det W]`, computed once per problem. A candidate costs 13 multiply-adds
//! per object, vectorised across runs of candidates, then the running
//! fraction of the placement arithmetic ([`Arith::ratio_as`]).
//!
//! Over a block of candidates each term is at most `a_t · max x_t`
//! (`a_t ≥ 0`) or `a_t · min x_t`, so the block's box of terms bounds
//! every `d_i` of it, and `r = 1 / Σ_i wt_i / d_i` increases in each: a
//! block whose corner's score misses the screen's floor (by more than the
//! rounding of either) is skipped whole, and the box of every candidate
//! bounds a prefix. The screen's threshold is lowered by the problem's
//! rounding (whose `delta` counts the cofactors' cancellation,
//! [`Problem::rounding`]) and the placement arithmetic decides.

use super::blocks::LogBands;
use super::*;
use crate::backend::cpu::placement::Arith;
use crate::model::packed::{Packed3, as_packed3, det3_spd, mixed_coefficients, mixed_terms};

/// Terms per candidate and object of the mixed expansion.
const TERMS: usize = 13;

/// Candidates per block of the screen (and per run of the fused loop): a
/// multiple of the vector width, as the lemma kernel's.
const BLOCK: usize = 32;

/// A block is skipped only when its corner misses the floor by more than
/// this much of the magnitudes its score is made of, or twice the
/// problem's rounding `delta` where that is more (as the lemma kernel's).
const BLOCK_SLACK: f64 = 1e-9;

/// The box of one block's mixed terms.
type TermBox = super::term_box::TermBox<TERMS>;

/// The 3 × 3 kernel (see the module docs).
pub(crate) struct WideKernel<'a> {
    pub(crate) c: InnerSpace<'a>,
    /// `[(i·13 + t)·len + k]`: term `t` of [`mixed_terms`] of inner
    /// candidate `k`, object `i`.
    terms: Vec<f64>,
    prior: Prior,
    /// The log forms: the candidates in bands of `λ ea_k` ([`LogBands`]).
    bands: Option<LogBands>,
    /// The placement arithmetic that decides ([`Arith::of`]).
    arith: Arith,
    /// The boxes of [`BLOCK`] consecutive candidates, and of all of them,
    /// built on first use (a greedy stage's one prefix needs neither).
    blocks: std::sync::OnceLock<Vec<TermBox>>,
    root: std::sync::OnceLock<TermBox>,
    /// [`BLOCK_SLACK`] or twice the rounding's `delta`.
    block_slack: f64,
    /// `λ ea_k` per inner candidate.
    lam_ea: Vec<f64>,
}

/// A prefix's side of the expansion: per object `det M₀` and the
/// coefficients `a`.
type Coefficients = Vec<(f64, [f64; TERMS])>;

impl<'a> WideKernel<'a> {
    pub(crate) fn new(problem: &'a Problem, space: &'a SearchSpace, order: Option<&[usize]>) -> WideKernel<'a> {
        let c = InnerSpace::new(problem, space, order);
        let (n, len) = (problem.n_objects(), c.inner.len());
        let table = problem.sensor(c.inner_sensor);
        let mut terms = vec![0.0; n * TERMS * len];
        for (k, &cand) in c.inner.iter().enumerate() {
            for i in 0..n {
                let x = mixed_terms(as_packed3(table.wide_entry(cand as usize, i, n)));
                for (t, &v) in x.iter().enumerate() {
                    terms[(i * TERMS + t) * len + k] = v;
                }
            }
        }
        let lam_ea: Vec<f64> = c.ea.iter().map(|&v| c.lambda * v).collect();
        let bands = c.log.then(|| LogBands::new(&lam_ea));
        let (blocks, root) = (std::sync::OnceLock::new(), std::sync::OnceLock::new());
        let block_slack = BLOCK_SLACK.max(2.0 * problem.rounding().delta);
        let (prior, arith) = (Prior::new(problem), Arith::new(problem));
        WideKernel { c, terms, prior, bands, arith, blocks, root, block_slack, lam_ea }
    }

    /// The blocks' boxes ([`Self::blocks`]), built on first use.
    fn blocks(&self) -> &[TermBox] {
        let (n, len) = (self.c.problem.n_objects(), self.c.inner.len());
        self.blocks.get_or_init(|| TermBox::blocks(&self.terms, &self.lam_ea, n, len, BLOCK))
    }

    /// The box of every candidate, built on first use.
    fn root(&self) -> &TermBox {
        let (n, len) = (self.c.problem.n_objects(), self.c.inner.len());
        self.root.get_or_init(|| TermBox::of(&self.terms, &self.lam_ea, n, len, 0..len))
    }

    /// `M₀ = I₃ + Σ_outer W` of object `i`, in sensor order.
    #[inline(always)]
    fn prefix(&self, outer: &[u32], i: usize) -> Packed3 {
        let p = self.c.problem;
        let mut m = [1.0, 0.0, 1.0, 0.0, 0.0, 1.0];
        for (&j, &c) in self.c.outer_sensors.iter().zip(outer) {
            for (a, &b) in m.iter_mut().zip(p.wide_entry(j, c as usize, i)) {
                *a += b;
            }
        }
        m
    }

    /// Every object's `(det M₀, a)` after `outer` (`det M₀` by its pivots,
    /// the stable one: `M₀ ⪰ I`).
    fn coefficients(&self, outer: &[u32]) -> Coefficients {
        (0..self.c.problem.n_objects())
            .map(|i| {
                let m = self.prefix(outer, i);
                (det3_spd(&m), mixed_coefficients(&m))
            })
            .collect()
    }

    /// `d[i·len + k] = det(M₀ᵢ + W_ik)` of every object and inner candidate
    /// after `outer`, by the mixed expansion.
    #[inline(always)]
    fn dets(&self, coef: &Coefficients, d: &mut [f64], len: usize) {
        for i in 0..coef.len() {
            self.accumulate(coef, i, 0, &mut d[i * len..(i + 1) * len]);
        }
    }

    /// `d[q] = det(M₀ᵢ + W)` of object `i` and inner candidates
    /// `base..base + d.len()`: `det M₀` plus the terms, one vectorised
    /// multiply-add per term over the contiguous candidates.
    #[inline(always)]
    fn accumulate(&self, coef: &Coefficients, i: usize, base: usize, d: &mut [f64]) {
        let (len, lanes) = (self.c.inner.len(), d.len());
        let (det0, a) = &coef[i];
        d.fill(*det0);
        for (t, &a) in a.iter().enumerate() {
            let at = (i * TERMS + t) * len + base;
            for (x, &v) in d.iter_mut().zip(&self.terms[at..at + lanes]) {
                *x += a * v;
            }
        }
    }

    /// `out[q] = r` of inner candidates `base..base + out.len()` (at most
    /// [`BLOCK`]) for `N` objects, the product safe: each object's `d_i` of
    /// the run accumulated term by term on the stack (contiguous, one
    /// vectorised multiply-add per term), then the running fraction of
    /// [`Arith::ratio_as`] in its order, one division per candidate.
    #[inline(always)]
    fn run<const N: usize>(&self, coef: &Coefficients, base: usize, out: &mut [f64]) {
        let lanes = out.len();
        let mut d = [[0.0; BLOCK]; N];
        for (i, d) in d.iter_mut().enumerate() {
            self.accumulate(coef, i, base, &mut d[..lanes]);
        }
        let wt = &self.prior.weight;
        for (q, o) in out.iter_mut().enumerate() {
            let (mut num, mut den) = (wt[0], d[0][q]);
            for i in 1..N {
                num = num * d[i][q] + wt[i] * den;
                den *= d[i][q];
            }
            *o = den / num;
        }
    }

    /// `r` of every inner candidate after the prefix of `coef` into `out`
    /// (`scratch` for more than four objects).
    #[inline(always)]
    fn ratios(&self, coef: &Coefficients, out: &mut [f64], scratch: &mut Vec<f64>) {
        let (n, len) = (coef.len(), out.len());
        match (self.arith.fused, n) {
            (true, 1) => runs::<1>(self, coef, out),
            (true, 2) => runs::<2>(self, coef, out),
            (true, 3) => runs::<3>(self, coef, out),
            (true, 4) => runs::<4>(self, coef, out),
            _ => {
                scratch.resize((n + 1) * len, 0.0);
                let (d, num) = scratch.split_at_mut(n * len);
                dets(self, coef, d, len);
                self.arith.ratio_lanes(n, |i, q| d[i * len + q], out, num);
            }
        }
    }

    /// The score of `r` and an inner candidate's `λ ea_k` after a prefix of
    /// gains `ea0` (eq. 20, as [`finish`] gives it).
    #[inline(always)]
    fn score_of(&self, r: f64, lam_ea: f64, ea0: f64) -> f64 {
        let g = self.c.lambda * ea0 + lam_ea;
        if self.c.log { self.prior.shift + r.ln() + g } else { self.prior.shift.exp() * r + g }
    }

    /// An upper bound on the score of every candidate of `bx` after the
    /// prefix of `coef`: the score at the box's corner, raised by the
    /// block slack of its magnitudes.
    fn corner(&self, coef: &Coefficients, bx: &TermBox, ea0: f64) -> f64 {
        let d = |i: usize| {
            let (det0, a) = &coef[i];
            det0 + bx.max_linear(i, a)
        };
        let r = self.arith.ratio(coef.len(), d);
        let s = self.score_of(r, bx.ea_max, ea0);
        let size = s.abs() + self.prior.shift.abs() + (self.c.lambda * ea0).abs() + bx.ea_max.abs();
        if s.is_nan() { f64::INFINITY } else { s + self.block_slack * size }
    }
}

/// [`WideKernel::run`] over every block of the inner candidates,
/// dispatched at run time for AVX-512, AVX2 + FMA or the baseline (as the
/// lemma kernel's loops).
#[multiversion::multiversion(targets(
    "x86_64+avx+avx2+avx512f+avx512vl+avx512dq+avx512bw+avx512cd+fma+bmi1+bmi2+lzcnt+popcnt",
    "x86_64+avx+avx2+fma+bmi1+bmi2+lzcnt+popcnt"
))]
fn runs<const N: usize>(kernel: &WideKernel<'_>, coef: &Coefficients, out: &mut [f64]) {
    for (b, o) in out.chunks_mut(BLOCK).enumerate() {
        kernel.run::<N>(coef, b * BLOCK, o);
    }
}

/// [`WideKernel::run`] of the blocks `keep` into their places of `out`,
/// dispatched as [`runs`].
#[multiversion::multiversion(targets(
    "x86_64+avx+avx2+avx512f+avx512vl+avx512dq+avx512bw+avx512cd+fma+bmi1+bmi2+lzcnt+popcnt",
    "x86_64+avx+avx2+fma+bmi1+bmi2+lzcnt+popcnt"
))]
fn kept_runs<const N: usize>(kernel: &WideKernel<'_>, coef: &Coefficients, keep: &[usize], out: &mut [f64]) {
    let len = out.len();
    for &b in keep {
        let (lo, hi) = (b * BLOCK, ((b + 1) * BLOCK).min(len));
        kernel.run::<N>(coef, lo, &mut out[lo..hi]);
    }
}

/// [`WideKernel::dets`], dispatched as [`runs`].
#[multiversion::multiversion(targets(
    "x86_64+avx+avx2+avx512f+avx512vl+avx512dq+avx512bw+avx512cd+fma+bmi1+bmi2+lzcnt+popcnt",
    "x86_64+avx+avx2+fma+bmi1+bmi2+lzcnt+popcnt"
))]
fn dets(kernel: &WideKernel<'_>, coef: &Coefficients, d: &mut [f64], len: usize) {
    kernel.dets(coef, d, len)
}

impl InnerKernel for WideKernel<'_> {
    fn space(&self) -> &InnerSpace<'_> {
        &self.c
    }

    fn score(&self, placement: &[u32]) -> f64 {
        self.arith.of(self.c.problem, placement).score
    }

    fn fill(&self, outer: &[u32], out: &mut [f64], scratch: &mut Vec<f64>) -> KernelValue {
        // r = e^−shift E_all, the placement arithmetic's fraction.
        self.ratios(&self.coefficients(outer), out, scratch);
        finish(&self.c, &self.prior, self.bands.as_ref(), outer, out)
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
        if floor == f64::NEG_INFINITY || !self.arith.fused {
            return screen_filtered(self, outer, floor, hits, buf, scratch);
        }
        let coef = self.coefficients(outer);
        let ea0 = self.c.prefix_assoc(outer);
        let floor_m = self.c.problem.rounding().lowered(floor);
        let blocks = self.blocks();
        let keep: Vec<usize> = (0..blocks.len()).filter(|&b| self.corner(&coef, &blocks[b], ea0) >= floor_m).collect();
        if keep.is_empty() {
            return 0;
        }
        match coef.len() {
            1 => kept_runs::<1>(self, &coef, &keep, buf),
            2 => kept_runs::<2>(self, &coef, &keep, buf),
            3 => kept_runs::<3>(self, &coef, &keep, buf),
            _ => kept_runs::<4>(self, &coef, &keep, buf),
        }
        let (lam_ea, mut scored) = (&self.lam_ea, 0);
        for &b in &keep {
            let run = b * BLOCK..((b + 1) * BLOCK).min(buf.len());
            scored += run.len() as u64;
            for k in run {
                let s = self.score_of(buf[k], lam_ea[k], ea0);
                if s >= floor_m || s.is_nan() {
                    hits.push((s, k as u32));
                }
            }
        }
        scored
    }

    fn bound(&self, outer: &[u32]) -> Option<f64> {
        Some(self.corner(&self.coefficients(outer), self.root(), self.c.prefix_assoc(outer)))
    }

    fn warm(&self) {
        self.blocks();
    }
}
