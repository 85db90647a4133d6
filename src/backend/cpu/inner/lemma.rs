//! The determinant-lemma kernel: per object `det(I + W₀ + w wᵀ) = det M₀ +
//! wᵀ adj(M₀) w` (plus `det W` for a table's rank-two entries, SPEC 4), fused for up to four objects into one running fraction
//! with one division per placement, or none (the division-free offer, with
//! block bounds).

use super::blocks::{Blocks, LogBands, box_row};
use super::fused::FusedPrefix;
use super::*;
use crate::backend::cpu::placement::Arith;

/// The determinant-lemma kernel (see the module docs).
pub(crate) struct LemmaKernel<'a> {
    pub(crate) c: InnerSpace<'a>,
    /// `[(i·3 + t)·len + k]`: packed `w wᵀ` of inner candidate `k`, object `i`.
    pub(crate) white: std::borrow::Cow<'a, [f64]>,
    pub(crate) prior: Prior,
    /// Log form: the candidates in bands of `λ ea_k` ([`LogBands`]).
    pub(crate) bands: Option<LogBands>,
    /// Whether `Π_i det(I + W_i)` is sure to stay finite, so the fused
    /// single-division loop may be used.
    pub(crate) product_safe: bool,
    /// `λ ea_k` per inner candidate (the paper form's margin).
    pub(crate) lam_ea: Vec<f64>,
    /// The division-free offer's comparison, when the fused loop applies.
    pub(crate) margin: Option<CrossMultiplied>,
    /// An upper bound on `ln(den/num)` over every placement:
    /// `r = 1 / Σ_i weight_i / d_i ≤ d_i / weight_i` for each `i`, so
    /// `ln r ≤ min_i (ln gain bound_i − ln weight_i)` (the log form's bands
    /// test it before they take a prefix's corner).
    pub(crate) ln_r_max: f64,
    /// Candidates per block of [`Blocks`].
    pub(crate) block_size: usize,
    /// A block or prefix is skipped only when its corner misses by more
    /// than this much of the magnitudes its score is made of:
    /// `max(BLOCK_SLACK, 2·delta)` of [`Problem::rounding`].
    pub(crate) block_slack: f64,
    /// The placement arithmetic that decides ([`Arith::of`]).
    pub(crate) arith: Arith,
    /// Boxes over blocks of inner candidates (see [`Blocks`]), one set per
    /// band (the paper form: one band), when the fused loop applies; built
    /// on first use.
    pub(crate) blocks: std::sync::OnceLock<Vec<std::sync::OnceLock<Blocks>>>,
    /// [`LemmaKernel::root`].
    pub(crate) root: std::sync::OnceLock<Vec<f64>>,
}

/// A block (or a prefix) is skipped only when its corner misses `need` by
/// more than this much of the magnitudes its score is made of, or by twice
/// [`Problem::rounding`]'s `delta` where that is more: far beyond the
/// rounding by which the corner's and a candidate's scores may differ.
const BLOCK_SLACK: f64 = 1e-9;

/// Inner candidates per block of [`Blocks`]: a multiple of the vector width,
/// small enough that a block's box stays tight, large enough that its bound
/// (`≈ 4 N` operations) costs little against its sweep (`≈ 32 · 5.5 N`) and
/// the k-d order stays shallow. Measured against 8, 16 and 64 on the shipped
/// scenarios: 8 and 16 are slower (the deeper order), 64 is the same.
pub(crate) const INNER_BLOCK: usize = 32;

impl<'a> LemmaKernel<'a> {
    pub(crate) fn new(problem: &'a Problem, space: &'a SearchSpace, order: Option<&[usize]>) -> LemmaKernel<'a> {
        let c = InnerSpace::new(problem, space, order);
        let (n, len) = (problem.n_objects(), c.inner.len());
        let table = problem.sensor(c.inner_sensor);
        // The full candidate list (sorted and distinct, so of full length)
        // borrows the problem's own table.
        let white = if len == table.candidates.len() {
            std::borrow::Cow::Borrowed(&table.white_soa[..])
        } else {
            let mut white = vec![0.0; n * 3 * len];
            for (k, &cand) in c.inner.iter().enumerate() {
                for i in 0..n {
                    let w = problem.entry(c.inner_sensor, cand as usize, i).white;
                    for t in 0..3 {
                        white[(i * 3 + t) * len + k] = w[t];
                    }
                }
            }
            std::borrow::Cow::Owned(white)
        };
        let product_safe = product_safe(problem);
        let prior = Prior::new(problem);
        let lam_ea: Vec<f64> = c.ea.iter().map(|&v| c.lambda * v).collect();
        let bands = c.log.then(|| LogBands::new(&lam_ea));
        let ln_r_max =
            (0..n).map(|i| problem.ln_gain_upper_bound(i) - prior.weight[i].ln()).fold(f64::INFINITY, f64::min);
        let delta = problem.rounding().delta;
        // (Past a relative rounding of 10⁻³ the screens let everything
        // through: every candidate is divided and decided.)
        let margin = match (product_safe && delta <= 1e-3, c.log) {
            (false, _) => None,
            (true, false) => {
                Some(prior.shift.exp()).filter(|s| s.is_finite()).map(|scale| CrossMultiplied::Paper { scale })
            }
            (true, true) => Some(CrossMultiplied::Log),
        };
        LemmaKernel {
            c,
            white,
            prior,
            bands,
            product_safe,
            lam_ea,
            margin,
            ln_r_max,
            block_size: INNER_BLOCK,
            block_slack: BLOCK_SLACK.max(2.0 * delta),
            arith: Arith::new(problem),
            blocks: std::sync::OnceLock::new(),
            root: std::sync::OnceLock::new(),
        }
    }

    /// The association factor the blocks box: `λ ea_k` (paper form) or
    /// `exp(λ ea_k − r)` of its band (log form); `None` without the fused offer.
    fn factor(&self) -> Option<&[f64]> {
        Some(match self.margin.as_ref()? {
            CrossMultiplied::Paper { .. } => &self.lam_ea[..],
            CrossMultiplied::Log => &self.bands.as_ref()?.e[..],
        })
    }

    /// The bands of the fused offer (each band's [`Blocks`] built on first
    /// use, [`Self::band`]: a prefix stops at the first band whose bound
    /// misses, so at a large λ most bands are never built). `None` without
    /// the fused offer.
    fn blocks(&self) -> Option<&[std::sync::OnceLock<Blocks>]> {
        self.factor()?;
        let count = self.bands.as_ref().map_or(1, |b| b.members.len());
        Some(self.blocks.get_or_init(|| (0..count).map(|_| std::sync::OnceLock::new()).collect()))
    }

    /// Band `q`'s `r` (0 in the paper form's one band).
    fn band_r(&self, q: usize) -> f64 {
        self.bands.as_ref().map_or(0.0, |b| b.members[q].0)
    }

    /// Band `q`'s [`Blocks`] ([`Self::blocks`]), built on first use.
    fn band(&self, q: usize) -> &Blocks {
        let (n, len) = (self.c.problem.n_objects(), self.c.inner.len());
        let factor = self.factor().expect("bands exist with the margin");
        self.blocks().expect("bands exist with the margin")[q].get_or_init(|| {
            let all: Vec<u32>;
            let members = match &self.bands {
                Some(bands) => &bands.members[q].1[..],
                None => {
                    all = (0..len as u32).collect();
                    &all[..]
                }
            };
            Blocks::of_members(members, &self.white, n, len, factor, &self.c.ea, self.block_size)
        })
    }

    /// The [`Blocks`] row of every candidate (the same as the blocks' own
    /// root row, which the order does not change), built on first use and
    /// without the blocks, so that prefix bounds need not wait for them.
    fn root(&self) -> Option<&[f64]> {
        let factor = self.factor()?;
        let (n, len) = (self.c.problem.n_objects(), self.c.inner.len());
        Some(self.root.get_or_init(|| {
            let mut row = Vec::with_capacity(4 * n + 1);
            box_row(&self.white, n, len, factor, 0..len, &mut row);
            row
        }))
    }

    /// Sets the candidates per block (tests force it small).
    #[cfg(test)]
    pub(crate) fn set_block_size(&mut self, size: usize) {
        self.block_size = size;
        self.blocks = std::sync::OnceLock::new();
    }

    /// [`LemmaKernel::new`] with `size` candidates per block (tests).
    #[cfg(test)]
    pub(crate) fn with_block_size(problem: &'a Problem, space: &'a SearchSpace, size: usize) -> LemmaKernel<'a> {
        let mut kernel = LemmaKernel::new(problem, space, None);
        kernel.set_block_size(size);
        kernel
    }

    /// `det(I + W_i)` of the outer sensors as `(det M₀, adj coefficients)`.
    #[inline(always)]
    fn prefix(&self, outer: &[u32], i: usize) -> (f64, [f64; 3]) {
        let p = self.c.problem;
        let mut w = [0.0; 3];
        for (&j, &c) in self.c.outer_sensors.iter().zip(outer) {
            let e = p.entry(j, c as usize, i).white;
            w = [w[0] + e[0], w[1] + e[1], w[2] + e[2]];
        }
        let (m00, m01, m11) = (1.0 + w[0], w[1], 1.0 + w[2]);
        (m00 * m11 - m01 * m01, [m11, -2.0 * m01, m00])
    }

    /// The prefix's part of the fused loop for `N` objects: per object the
    /// outer sensors' `det M₀` and adjugate, its prior weight and the inner
    /// candidates' packed `w wᵀ`.
    #[inline(always)]
    fn prepare<'s, const N: usize, const R2: bool>(
        &self,
        outer: &[u32],
        len: usize,
        white: &'s [f64],
    ) -> FusedPrefix<'s, N, R2> {
        let mut f = FusedPrefix { det0: [0.0; N], coef: [[0.0; 3]; N], wt: [0.0; N], a: [[&[]; 3]; N] };
        for i in 0..N {
            (f.det0[i], f.coef[i]) = self.prefix(outer, i);
            f.wt[i] = self.prior.weight[i];
        }
        f.point(white, len);
        f
    }

    /// The fused loop for `N` objects: `out[k] = Π_i d_i / Σ_i wt_i Π_{l≠i} d_l
    /// = e^shift / E_all⁻¹`, one division per placement, everything in registers.
    #[inline(always)]
    pub(crate) fn fused<const N: usize, const R2: bool>(&self, outer: &[u32], out: &mut [f64]) {
        let f = self.prepare::<N, R2>(outer, out.len(), &self.white);
        for (k, o) in out.iter_mut().enumerate() {
            let (den, num) = f.parts(k);
            *o = den / num;
        }
    }

    /// The division-free screen for `N` objects (see [`CrossMultiplied`]): one pass
    /// computes the sign of `score − floor` by cross-multiplication and
    /// counts the candidates that reach it; only those (after the top-k
    /// filled, a few per thousand prefixes) are divided and become hits.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn screen_fused<const N: usize, const R2: bool>(
        &self,
        margin: &CrossMultiplied,
        outer: &[u32],
        floor: f64,
        hits: &mut Vec<(f64, u32)>,
        buf: &mut [f64],
        screen: &mut Vec<f64>,
    ) -> u64 {
        let n_bands = self.blocks().expect("blocks exist with the margin").len();
        let first = self.band(0);
        let mut f = self.prepare::<N, R2>(outer, first.perm.len(), &first.white);
        let ea0 = self.c.prefix_assoc(outer);
        let lam = self.c.lambda;
        // `floor` is already below the score to be decided by the rounding
        // of every arithmetic ([`Problem::rounding`]). The cross-multiplied
        // margins round differently from `score(k)`, by a few ulps of the
        // same magnitudes, so they compare against `floor` lowered once more
        // by that slack (at least 88 ulps of them), and `score(k) ≥ floor`
        // decides. A block is skipped only when its corner's margin is below
        // −`block_slack` of the magnitudes it is made of (the candidate's
        // terms are no larger than the corner's: `den`, `num` increase in
        // every `d_i`).
        let slack = self.block_slack;
        let floor_m = self.c.problem.rounding().lowered(floor);
        match *margin {
            CrossMultiplied::Paper { scale } => {
                // scale·den/num + λ(ea0 + ea_k) ≥ floor ⇔ scale·den + (λ ea_k + λ ea0 − floor)·num ≥ 0 (num > 0).
                let off = lam * ea0 - floor_m;
                let size = (lam * ea0).abs() + floor_m.abs();
                let blocks = first;
                // (In block order, as everything the sweep reads.)
                let (lam_ea, ea) = (&blocks.factor[..], &blocks.ea[..]);
                f.sweep(
                    &mut buf[..blocks.perm.len()],
                    screen,
                    blocks,
                    |fa, den, num| scale * den + (fa + off) * num + slack * (scale * den + (fa.abs() + size) * num),
                    |k, den, num| scale * den + (lam_ea[k] + off) * num,
                    |k, den, num| scale * (den / num) + lam * (ea0 + ea[k]),
                    floor,
                    hits,
                )
            }
            CrossMultiplied::Log => {
                // In band q: b + ln(den/num · e_k) ≥ need ⇔ den·e_k − e^(need − b)·num ≥ 0 with
                // b = shift + λ ea0 + r_q; den < e^600 (`product_safe`), so an overflowing
                // e^(need − b) rightly lets nothing through. Past the first band, every
                // band's scores are at most b + ln(den/num) at any placement: first
                // against the problem's bound on it, then against the root box's corner
                // (taken once, when needed); the bands come highest r first, so the
                // first whose bound misses ends the prefix.
                let mut corner = None;
                let mut scored = 0;
                let misses = |b: f64, l: f64| b + l + slack * (b.abs() + l.abs()) < floor_m;
                for q in 0..n_bands {
                    let b = self.prior.shift + (lam * ea0 + self.band_r(q));
                    if q > 0 {
                        if misses(b, self.ln_r_max) {
                            break;
                        }
                        let c = *corner.get_or_insert_with(|| {
                            let (den, num) = f.upper(self.root().expect("the root row exists with the margin"));
                            (den / num).ln()
                        });
                        if misses(b, c) {
                            break;
                        }
                    }
                    let blocks = self.band(q);
                    let thr = if floor_m == f64::NEG_INFINITY { 0.0 } else { (floor_m - b).exp() };
                    let len = blocks.perm.len();
                    f.point(&blocks.white, len);
                    let e = &blocks.factor[..];
                    scored += f.sweep(
                        &mut buf[..len],
                        screen,
                        blocks,
                        |fa, den, num| den * fa - thr * num + slack * (den * fa + thr * num),
                        |k, den, num| den * e[k] - thr * num,
                        |k, den, num| b + (den / num * e[k]).ln(),
                        floor,
                        hits,
                    );
                }
                scored
            }
        }
    }

    /// An upper bound on the score of every inner candidate after `outer`:
    /// the score at the corner of the [`Blocks`] root box, raised by 10⁻⁹ of
    /// the magnitudes it is made of (as the blocks' own test, so that it is
    /// a bound after rounding too: a prefix whose bound is below `need` has
    /// no placement that reaches it).
    #[inline(always)]
    fn root_bound<const N: usize, const R2: bool>(&self, outer: &[u32]) -> f64 {
        let (Some(margin), Some(root)) = (&self.margin, self.root()) else { return f64::INFINITY };
        let f = self.prepare::<N, R2>(outer, self.c.inner.len(), &self.white);
        let (den, num) = f.upper(root);
        let ea0 = self.c.lambda * self.c.prefix_assoc(outer);
        let terms = match *margin {
            CrossMultiplied::Paper { scale } => [scale * (den / num), ea0, root[4 * N]],
            CrossMultiplied::Log => {
                let top = self.bands.as_ref().expect("the log form has bands").top();
                [self.prior.shift, ea0 + top, (den / num * root[4 * N]).ln()]
            }
        };
        let size = terms.iter().map(|t| t.abs()).sum::<f64>();
        terms.iter().sum::<f64>() + self.block_slack * size
    }

    /// The general loop: `out[k] = 1 / Σ_i wt_i / d_i`, one division per
    /// object (with rank-two entries `d_i` adds `det W`, see
    /// [`FusedPrefix`]'s module docs).
    #[inline(always)]
    pub(crate) fn general(&self, outer: &[u32], out: &mut [f64]) {
        let len = out.len();
        let rank_two = self.c.problem.rank_two();
        out.fill(0.0);
        for i in 0..self.c.problem.n_objects() {
            let (det0, [c0, c1, c2]) = self.prefix(outer, i);
            let wt = self.prior.weight[i];
            let base = i * 3 * len;
            let a0 = &self.white[base..base + len];
            let a1 = &self.white[base + len..base + 2 * len];
            let a2 = &self.white[base + 2 * len..base + 3 * len];
            if rank_two {
                for k in 0..len {
                    let det = det0 + c0 * a0[k] + c1 * a1[k] + c2 * a2[k] + (a0[k] * a2[k] - a1[k] * a1[k]);
                    out[k] += wt / det;
                }
            } else {
                for k in 0..len {
                    let det = det0 + c0 * a0[k] + c1 * a1[k] + c2 * a2[k];
                    out[k] += wt / det;
                }
            }
        }
        for o in out.iter_mut() {
            *o = 1.0 / *o;
        }
    }
}

// Runtime CPU dispatch of the hot loops (no `target-cpu` at build time, so
// a binary or wheel runs on any x86-64 and a dependent crate gets the same
// speed): each is compiled for AVX-512, AVX2 + FMA and the baseline, and the
// first call picks the best the CPU has. The loop bodies are
// `#[inline(always)]` so that each clone vectorises with its own features.

/// [`LemmaKernel::screen_fused`], dispatched.
#[multiversion::multiversion(targets(
    "x86_64+avx+avx2+avx512f+avx512vl+avx512dq+avx512bw+avx512cd+fma+bmi1+bmi2+lzcnt+popcnt",
    "x86_64+avx+avx2+fma+bmi1+bmi2+lzcnt+popcnt"
))]
#[allow(clippy::too_many_arguments)]
fn screen_fused<const N: usize, const R2: bool>(
    kernel: &LemmaKernel<'_>,
    margin: &CrossMultiplied,
    outer: &[u32],
    floor: f64,
    hits: &mut Vec<(f64, u32)>,
    buf: &mut [f64],
    screen: &mut Vec<f64>,
) -> u64 {
    kernel.screen_fused::<N, R2>(margin, outer, floor, hits, buf, screen)
}

/// [`LemmaKernel::fused`], dispatched.
#[multiversion::multiversion(targets(
    "x86_64+avx+avx2+avx512f+avx512vl+avx512dq+avx512bw+avx512cd+fma+bmi1+bmi2+lzcnt+popcnt",
    "x86_64+avx+avx2+fma+bmi1+bmi2+lzcnt+popcnt"
))]
fn fused<const N: usize, const R2: bool>(kernel: &LemmaKernel<'_>, outer: &[u32], out: &mut [f64]) {
    kernel.fused::<N, R2>(outer, out)
}

/// [`LemmaKernel::general`], dispatched.
#[multiversion::multiversion(targets(
    "x86_64+avx+avx2+avx512f+avx512vl+avx512dq+avx512bw+avx512cd+fma+bmi1+bmi2+lzcnt+popcnt",
    "x86_64+avx+avx2+fma+bmi1+bmi2+lzcnt+popcnt"
))]
fn general(kernel: &LemmaKernel<'_>, outer: &[u32], out: &mut [f64]) {
    kernel.general(outer, out)
}

/// How the fused offer decides `score ≥ need` without dividing: the score is
/// a monotone function of `den / num` with `num > 0`, so the comparison is a
/// cross-multiplication.
pub(crate) enum CrossMultiplied {
    /// Paper form: `score = scale · den/num + λ E_a` (`scale = e^shift`, finite).
    Paper { scale: f64 },
    /// Log form, in the bands of [`LogBands`]: `score = b + ln(den/num · e_k)`
    /// with `b = shift + λ ea₀ + r` of the candidate's band.
    Log,
}

impl InnerKernel for LemmaKernel<'_> {
    fn space(&self) -> &InnerSpace<'_> {
        &self.c
    }

    fn score(&self, placement: &[u32]) -> f64 {
        self.arith.of(self.c.problem, placement).score
    }

    #[inline]
    fn screen(
        &self,
        outer: &[u32],
        floor: f64,
        hits: &mut Vec<(f64, u32)>,
        buf: &mut [f64],
        scratch: &mut Vec<f64>,
    ) -> u64 {
        // With nothing to compare against yet (the top-k not full) every
        // candidate is a hit: divide them all, vectorised.
        let Some(margin) = self.margin.as_ref().filter(|_| floor != f64::NEG_INFINITY) else {
            return screen_filtered(self, outer, floor, hits, buf, scratch);
        };
        match (self.c.problem.rank_two(), self.c.problem.n_objects()) {
            (false, 1) => screen_fused::<1, false>(self, margin, outer, floor, hits, buf, scratch),
            (false, 2) => screen_fused::<2, false>(self, margin, outer, floor, hits, buf, scratch),
            (false, 3) => screen_fused::<3, false>(self, margin, outer, floor, hits, buf, scratch),
            (false, _) => screen_fused::<4, false>(self, margin, outer, floor, hits, buf, scratch),
            (true, 1) => screen_fused::<1, true>(self, margin, outer, floor, hits, buf, scratch),
            (true, 2) => screen_fused::<2, true>(self, margin, outer, floor, hits, buf, scratch),
            (true, 3) => screen_fused::<3, true>(self, margin, outer, floor, hits, buf, scratch),
            (true, _) => screen_fused::<4, true>(self, margin, outer, floor, hits, buf, scratch),
        }
    }

    fn warm(&self) {
        self.blocks();
    }

    fn bound(&self, outer: &[u32]) -> Option<f64> {
        self.margin.as_ref()?;
        Some(match (self.c.problem.rank_two(), self.c.problem.n_objects()) {
            (false, 1) => self.root_bound::<1, false>(outer),
            (false, 2) => self.root_bound::<2, false>(outer),
            (false, 3) => self.root_bound::<3, false>(outer),
            (false, _) => self.root_bound::<4, false>(outer),
            (true, 1) => self.root_bound::<1, true>(outer),
            (true, 2) => self.root_bound::<2, true>(outer),
            (true, 3) => self.root_bound::<3, true>(outer),
            (true, _) => self.root_bound::<4, true>(outer),
        })
    }

    fn fill(&self, outer: &[u32], out: &mut [f64], _: &mut Vec<f64>) -> KernelValue {
        // out[k] = E_all · e^−shift, the shifted estimate term of eq. 19.
        match (self.product_safe, self.c.problem.rank_two(), self.c.problem.n_objects()) {
            (true, false, 1) => fused::<1, false>(self, outer, out),
            (true, false, 2) => fused::<2, false>(self, outer, out),
            (true, false, 3) => fused::<3, false>(self, outer, out),
            (true, false, 4) => fused::<4, false>(self, outer, out),
            (true, true, 1) => fused::<1, true>(self, outer, out),
            (true, true, 2) => fused::<2, true>(self, outer, out),
            (true, true, 3) => fused::<3, true>(self, outer, out),
            (true, true, 4) => fused::<4, true>(self, outer, out),
            _ => general(self, outer, out),
        }
        finish(&self.c, &self.prior, self.bands.as_ref(), outer, out)
    }
}
