//! The inner loops of the cpu backend's tracking search: every candidate of
//! the innermost sensor for a fixed prefix of the others, by the
//! determinant lemma ([`LemmaKernel`], fused for up to four objects) or by
//! accumulating and factoring the packed 4×4 information ([`FactorKernel`]).
//! See [`super::tracking`] for the mathematics.

use crate::backend::cpu::packed::Sym4;
use crate::backend::{SearchSpace, TopK};
use crate::tracking::problem::Problem;

/// The objects' prior information in shifted form: `shift = min_i ln det P_i⁻¹`
/// and `weight_i = exp(shift − ln det P_i⁻¹) ∈ (0, 1]`, so that
/// `1/E_all = e^−shift Σ_i weight_i / det(I + W_i)` never overflows.
pub(super) struct Prior {
    pub(super) shift: f64,
    pub(super) weight: Vec<f64>,
}

impl Prior {
    pub(super) fn new(problem: &Problem) -> Prior {
        let shift = problem.objects().iter().map(|o| o.ln_det_info).fold(f64::INFINITY, f64::min);
        Prior { shift, weight: problem.objects().iter().map(|o| (shift - o.ln_det_info).exp()).collect() }
    }
}

/// Packed 4×4 `A_ij = Hᵀ H / R` of eq. 22 (zero when invisible; `p Hᵀ H / R`
/// under SPEC 1.8).
#[inline]
pub(super) fn information(problem: &Problem, j: usize, c: usize, i: usize) -> Sym4 {
    let (g, weight) = problem.entry(j, c, i).info;
    if weight == 0.0 { Sym4::ZERO } else { Sym4::ZERO.add_outer(&[g[0], g[1], 0.0, 0.0], weight) }
}

/// How the values a kernel writes relate to the score `I`.
#[derive(Debug, Clone, Copy)]
pub(super) enum Proxy {
    /// The value is the score.
    Score,
    /// `score = base + ln(value)` (monotone).
    LnPlus(f64),
}

impl Proxy {
    #[inline(always)]
    pub(super) fn score(self, v: f64) -> f64 {
        match self {
            Proxy::Score => v,
            Proxy::LnPlus(b) => b + v.ln(),
        }
    }
    #[inline(always)]
    pub(super) fn threshold(self, score: f64) -> f64 {
        match self {
            Proxy::Score => score,
            Proxy::LnPlus(b) => (score - b).exp(),
        }
    }
}

/// One inner loop: all candidates of the innermost sensor for a fixed prefix.
pub(super) trait InnerKernel: Sync {
    /// Writes one value per inner candidate into `out` and says how it maps to
    /// the score. `outer` holds the candidates of the outer sensors; `scratch`
    /// is the kernel's own reusable buffer.
    fn fill(&self, outer: &[u32], out: &mut [f64], scratch: &mut Vec<f64>) -> Proxy;

    /// Scores every inner candidate after `outer` and offers to `top` those
    /// that reach `need` (a score below which nothing is kept; −∞ for none).
    /// `base_key` is the first inner candidate's key; `buf` has one slot per
    /// inner candidate. By default [`Self::fill`], then a filter.
    #[inline]
    fn offer(&self, outer: &[u32], base_key: u64, top: &mut TopK, need: f64, buf: &mut [f64], scratch: &mut Vec<f64>) {
        offer_filtered(self, outer, base_key, top, need, buf, scratch)
    }

    /// An upper bound on the score of every inner candidate after `outer`,
    /// where the kernel has one (used to visit promising prefixes first).
    fn bound(&self, _outer: &[u32]) -> Option<f64> {
        None
    }

    /// Builds what the offer will need (run beside the prefix bounds).
    fn warm(&self) {}
}

/// [`InnerKernel::offer`] by [`InnerKernel::fill`] (a division per
/// placement), then a filter on the proxy's threshold.
#[inline]
fn offer_filtered<K: InnerKernel + ?Sized>(
    kernel: &K,
    outer: &[u32],
    base_key: u64,
    top: &mut TopK,
    need: f64,
    buf: &mut [f64],
    scratch: &mut Vec<f64>,
) {
    let proxy = kernel.fill(outer, buf, scratch);
    let thr = if need == f64::NEG_INFINITY { f64::NEG_INFINITY } else { proxy.threshold(need) };
    for (k, &v) in buf.iter().enumerate() {
        if v >= thr {
            top.offer(proxy.score(v), base_key + k as u64);
        }
    }
}

/// Per-search constants shared by both kernels.
pub(super) struct Common<'a> {
    pub(super) problem: &'a Problem,
    /// Innermost sensor and its allowed candidates.
    pub(super) inner_sensor: usize,
    /// The sensor of each outer position.
    pub(super) outer_sensors: Vec<usize>,
    pub(super) inner: &'a [u32],
    /// The weight of `E_a` ([`crate::ScoreConfig::assoc_weight`]).
    pub(super) lambda: f64,
    /// Log-space score (log and constrained forms) rather than the paper's.
    pub(super) log: bool,
    /// `−1/D_j` per inner candidate (0 with one object).
    pub(super) ea: Vec<f64>,
    pub(super) with_assoc: bool,
}

impl<'a> Common<'a> {
    /// `outer_sensors[p]` is the sensor of the space's position `p`, the last
    /// position is the inner sensor (identity order: `None`).
    pub(super) fn new(problem: &'a Problem, space: &'a SearchSpace, order: Option<&[usize]>) -> Common<'a> {
        let m = space.sensors.len();
        let outer_sensors: Vec<usize> = order.map_or_else(|| (0..m - 1).collect(), |o| o[..m - 1].to_vec());
        let inner_sensor = order.map_or(m - 1, |o| o[m - 1]);
        let inner = &space.sensors[m - 1][..];
        let with_assoc = problem.n_objects() > 1;
        let table = problem.sensor(inner_sensor);
        let ea = inner.iter().map(|&c| if with_assoc { -table.inv_d[c as usize] } else { 0.0 }).collect();
        let cfg = &problem.scenario().score;
        Common {
            problem,
            outer_sensors,
            inner_sensor,
            inner,
            lambda: cfg.assoc_weight(),
            log: cfg.log_space(),
            ea,
            with_assoc,
        }
    }

    /// `E_a` of the outer sensors.
    #[inline]
    fn prefix_assoc(&self, outer: &[u32]) -> f64 {
        if !self.with_assoc {
            return 0.0;
        }
        -self.outer_sensors.iter().zip(outer).map(|(&j, &c)| self.problem.sensor(j).inv_d[c as usize]).sum::<f64>()
    }
}

/// The determinant-lemma kernel (see the module docs).
pub(super) struct LemmaKernel<'a> {
    pub(super) c: Common<'a>,
    /// `[(i·3 + t)·len + k]`: packed `w wᵀ` of inner candidate `k`, object `i`.
    pub(super) white: std::borrow::Cow<'a, [f64]>,
    pub(super) prior: Prior,
    /// Log form: `exp(λ (ea_k − max ea))` when its range is safe.
    pub(super) exp_ea: Option<(Vec<f64>, f64)>,
    /// Whether `Π_i det(I + W_i)` is sure to stay finite, so the fused
    /// single-division loop may be used.
    pub(super) product_safe: bool,
    /// `λ ea_k` per inner candidate (the paper form's margin).
    lam_ea: Vec<f64>,
    /// The division-free offer's comparison, when the fused loop applies.
    margin: Option<Margin>,
    /// Candidates per block of [`Blocks`].
    block_size: usize,
    /// Boxes over blocks of inner candidates (see [`Blocks`]), when the
    /// fused loop applies; built on first use.
    blocks: std::sync::OnceLock<Blocks>,
    /// [`LemmaKernel::root`].
    root: std::sync::OnceLock<Vec<f64>>,
}

/// Upper bounds over blocks of [`INNER_BLOCK`] inner candidates, so that the
/// division-free offer skips a block none of whose placements can reach
/// `need`. The candidates are reordered so that a block's are alike (a k-d
/// split of their packed `w wᵀ`, [`Blocks::order`]); row `b` holds, per
/// object `i`, the box `[max a₀, min a₁, max a₁, max a₂]` of the packed
/// `w wᵀ = (a₀, a₁, a₂)` over the block, then the block's largest
/// association factor (`λ ea_k` in the paper form, `exp(λ (ea_k − hi))` in
/// the log form). A last row boxes every candidate.
///
/// Why it bounds (eq. 19 in the form of the determinant lemma): for the
/// prefix's `M₀ = I + W₀`, `d_i(k) = det M₀ + c₀ a₀ + c₁ a₁ + c₂ a₂` with
/// `c₀ = m₁₁ ≥ 1`, `c₂ = m₀₀ ≥ 1` and `c₁ = −2 m₀₁` of either sign, so each
/// term is at most its box corner (`max a₁` if `c₁ ≥ 0`, else `min a₁`);
/// `E_all ∝ 1 / Σ_i wt_i / d_i` increases in every `d_i`, and the score
/// increases in `E_all` and in the association factor.
struct Blocks {
    /// Candidates per block (the last block may be shorter).
    size: usize,
    /// Blocks: `⌈len / size⌉`.
    n_blocks: usize,
    /// `4 N + 1` values per block, then the root row.
    rows: Vec<f64>,
    /// The blocks' rows by column: `[t · n_blocks + b]`.
    cols: Vec<f64>,
    /// `perm[q]`: the inner candidate at block position `q`.
    perm: Vec<u32>,
    /// The kernel's `white`, `factor` and `ea` in block order.
    white: Vec<f64>,
    factor: Vec<f64>,
    ea: Vec<f64>,
}

/// A block (or a prefix) is skipped only when its corner misses `need` by
/// more than this much of the magnitudes its score is made of: far beyond
/// the few ulps by which the corner's and a candidate's rounding may differ.
const BLOCK_SLACK: f64 = 1e-9;

/// Inner candidates per block of [`Blocks`]: a multiple of the vector width,
/// small enough that a block's box stays tight, large enough that its bound
/// (`≈ 4 N` operations) costs little against its sweep (`≈ 32 · 5.5 N`) and
/// the k-d order stays shallow. Measured against 8, 16 and 64 on the shipped
/// scenarios: 8 and 16 are slower (the deeper order), 64 is the same.
pub(super) const INNER_BLOCK: usize = 32;

impl<'a> LemmaKernel<'a> {
    pub(super) fn new(problem: &'a Problem, space: &'a SearchSpace, order: Option<&[usize]>) -> LemmaKernel<'a> {
        let c = Common::new(problem, space, order);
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
        let exp_ea = if c.log {
            let hi = c.ea.iter().fold(f64::NEG_INFINITY, |m, &v| m.max(v));
            let lo = c.ea.iter().fold(f64::INFINITY, |m, &v| m.min(v));
            // exp(λ (lo − hi)) must stay far from underflow for the proxy to be exact.
            (c.lambda * (hi - lo) < 600.0)
                .then(|| (c.ea.iter().map(|&v| (c.lambda * (v - hi)).exp()).collect::<Vec<f64>>(), hi))
        } else {
            None
        };
        let product_safe =
            n <= MAX_FUSED_OBJECTS && (0..n).map(|i| problem.ln_gain_upper_bound(i)).sum::<f64>() < 600.0;
        let prior = Prior::new(problem);
        let lam_ea: Vec<f64> = c.ea.iter().map(|&v| c.lambda * v).collect();
        let margin = match (product_safe, c.log, &exp_ea) {
            (false, _, _) => None,
            (true, false, _) => Some(prior.shift.exp()).filter(|s| s.is_finite()).map(|scale| Margin::Paper { scale }),
            (true, true, Some((_, hi))) => Some(Margin::Log { hi: *hi }),
            (true, true, None) => None,
        };
        LemmaKernel {
            c,
            white,
            prior,
            exp_ea,
            product_safe,
            lam_ea,
            margin,
            block_size: INNER_BLOCK,
            blocks: std::sync::OnceLock::new(),
            root: std::sync::OnceLock::new(),
        }
    }

    /// The association factor the blocks box: `λ ea_k` (paper form) or
    /// `exp(λ (ea_k − hi))` (log form); `None` without the fused offer.
    fn factor(&self) -> Option<&[f64]> {
        Some(match self.margin.as_ref()? {
            Margin::Paper { .. } => &self.lam_ea[..],
            Margin::Log { .. } => &self.exp_ea.as_ref()?.0[..],
        })
    }

    /// The [`Blocks`] of the fused offer, built on first use (a greedy stage,
    /// whose offers all start from an empty top-k, never builds them).
    /// `None` without the fused offer.
    fn blocks(&self) -> Option<&Blocks> {
        let factor = self.factor()?;
        let (n, len) = (self.c.problem.n_objects(), self.c.inner.len());
        let root = self.root()?;
        Some(self.blocks.get_or_init(|| Blocks::new(&self.white, n, len, factor, &self.c.ea, self.block_size, root)))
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
    fn set_block_size(&mut self, size: usize) {
        self.block_size = size;
        self.blocks = std::sync::OnceLock::new();
    }

    /// [`LemmaKernel::new`] with `size` candidates per block (tests).
    #[cfg(test)]
    pub(super) fn with_block_size(problem: &'a Problem, space: &'a SearchSpace, size: usize) -> LemmaKernel<'a> {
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
    fn prepare<'s, const N: usize>(&self, outer: &[u32], len: usize, white: &'s [f64]) -> Fused<'s, N> {
        let mut f = Fused { det0: [0.0; N], coef: [[0.0; 3]; N], wt: [0.0; N], a: [[&[]; 3]; N] };
        for i in 0..N {
            (f.det0[i], f.coef[i]) = self.prefix(outer, i);
            f.wt[i] = self.prior.weight[i];
            let base = i * 3 * len;
            for t in 0..3 {
                f.a[i][t] = &white[base + t * len..base + (t + 1) * len];
            }
        }
        f
    }

    /// The fused loop for `N` objects: `out[k] = Π_i d_i / Σ_i wt_i Π_{l≠i} d_l
    /// = e^shift / E_all⁻¹`, one division per placement, everything in registers.
    #[inline(always)]
    pub(super) fn fused<const N: usize>(&self, outer: &[u32], out: &mut [f64]) {
        let f = self.prepare::<N>(outer, out.len(), &self.white);
        for (k, o) in out.iter_mut().enumerate() {
            let (den, num) = f.parts(k);
            *o = den / num;
        }
    }

    /// The division-free offer for `N` objects (see [`Margin`]): one pass
    /// computes the sign of `score − need` by cross-multiplication and
    /// counts the candidates that reach it; only those (after the top-k
    /// filled, a few per thousand prefixes) are divided and offered.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn offer_fused<const N: usize>(
        &self,
        margin: &Margin,
        outer: &[u32],
        key: u64,
        top: &mut TopK,
        need: f64,
        buf: &mut [f64],
        screen: &mut Vec<f64>,
    ) {
        let blocks = self.blocks().expect("blocks exist with the margin");
        let f = self.prepare::<N>(outer, buf.len(), &blocks.white);
        let ea0 = self.c.prefix_assoc(outer);
        let lam = self.c.lambda;
        // The cross-multiplied comparison rounds differently from the score:
        // let through what is within 10⁻¹² of `need`, then decide exactly.
        let need_s = need - 1e-12 * need.abs();
        // A block is skipped only when its corner's margin is below −10⁻⁹ of
        // the magnitudes it is made of: far beyond the few ulps by which the
        // corner's and a candidate's rounding may differ (the candidate's
        // terms are no larger than the corner's: `den`, `num` increase in
        // every `d_i`).
        let len = buf.len();
        match *margin {
            Margin::Paper { scale } => {
                // scale·den/num + λ(ea0 + ea_k) ≥ need ⇔ scale·den + (λ ea_k + λ ea0 − need)·num ≥ 0 (num > 0).
                let off = lam * ea0 - need_s;
                let size = (lam * ea0).abs() + need.abs();
                // (In block order, as everything the sweep reads.)
                let (lam_ea, ea) = (&blocks.factor[..len], &blocks.ea[..len]);
                f.sweep(
                    buf,
                    screen,
                    blocks,
                    |fa, den, num| {
                        scale * den + (fa + off) * num + BLOCK_SLACK * (scale * den + (fa.abs() + size) * num)
                    },
                    |k, den, num| scale * den + (lam_ea[k] + off) * num,
                    |k, den, num| scale * (den / num) + lam * (ea0 + ea[k]),
                    need,
                    key,
                    top,
                );
            }
            Margin::Log { hi, .. } => {
                // b + ln(den/num · e_k) ≥ need ⇔ den·e_k − e^(need − b)·num ≥ 0; den < e^600
                // (`product_safe`), so an overflowing e^(need − b) rightly lets nothing through.
                let b = self.prior.shift + lam * (ea0 + hi);
                let thr = if need == f64::NEG_INFINITY { f64::NEG_INFINITY } else { (need_s - b).exp() };
                let e = &blocks.factor[..len];
                f.sweep(
                    buf,
                    screen,
                    blocks,
                    |fa, den, num| den * fa - thr * num + BLOCK_SLACK * (den * fa + thr * num),
                    |k, den, num| den * e[k] - thr * num,
                    |k, den, num| b + (den / num * e[k]).ln(),
                    need,
                    key,
                    top,
                );
            }
        }
    }

    /// An upper bound on the score of every inner candidate after `outer`:
    /// the score at the corner of the [`Blocks`] root box, raised by 10⁻⁹ of
    /// the magnitudes it is made of (as the blocks' own test, so that it is
    /// a bound after rounding too: a prefix whose bound is below `need` has
    /// no placement that reaches it).
    #[inline(always)]
    fn root_bound<const N: usize>(&self, outer: &[u32]) -> f64 {
        let (Some(margin), Some(root)) = (&self.margin, self.root()) else { return f64::INFINITY };
        let f = self.prepare::<N>(outer, self.c.inner.len(), &self.white);
        let (den, num) = f.upper(root);
        let ea0 = self.c.lambda * self.c.prefix_assoc(outer);
        let terms = match *margin {
            Margin::Paper { scale } => [scale * (den / num), ea0, root[4 * N]],
            Margin::Log { hi, .. } => [self.prior.shift, ea0 + self.c.lambda * hi, (den / num * root[4 * N]).ln()],
        };
        let size = terms.iter().map(|t| t.abs()).sum::<f64>();
        terms.iter().sum::<f64>() + BLOCK_SLACK * size
    }

    /// The general loop: `out[k] = 1 / Σ_i wt_i / d_i`, one division per object.
    #[inline(always)]
    pub(super) fn general(&self, outer: &[u32], out: &mut [f64]) {
        let len = out.len();
        out.fill(0.0);
        for i in 0..self.c.problem.n_objects() {
            let (det0, [c0, c1, c2]) = self.prefix(outer, i);
            let wt = self.prior.weight[i];
            let base = i * 3 * len;
            let a0 = &self.white[base..base + len];
            let a1 = &self.white[base + len..base + 2 * len];
            let a2 = &self.white[base + 2 * len..base + 3 * len];
            for k in 0..len {
                let det = det0 + c0 * a0[k] + c1 * a1[k] + c2 * a2[k];
                out[k] += wt / det;
            }
        }
        for o in out.iter_mut() {
            *o = 1.0 / *o;
        }
    }
}

/// Object counts with a fused, register-resident inner loop.
pub(super) const MAX_FUSED_OBJECTS: usize = 4;

// Runtime CPU dispatch of the hot loops (no `target-cpu` at build time, so
// a binary or wheel runs on any x86-64 and a dependent crate gets the same
// speed): each is compiled for AVX-512, AVX2 + FMA and the baseline, and the
// first call picks the best the CPU has. The loop bodies are
// `#[inline(always)]` so that each clone vectorises with its own features.

/// [`LemmaKernel::offer_fused`], dispatched.
#[multiversion::multiversion(targets(
    "x86_64+avx+avx2+avx512f+avx512vl+avx512dq+avx512bw+avx512cd+fma+bmi1+bmi2+lzcnt+popcnt",
    "x86_64+avx+avx2+fma+bmi1+bmi2+lzcnt+popcnt"
))]
#[allow(clippy::too_many_arguments)]
fn offer_fused<const N: usize>(
    kernel: &LemmaKernel<'_>,
    margin: &Margin,
    outer: &[u32],
    key: u64,
    top: &mut TopK,
    need: f64,
    buf: &mut [f64],
    screen: &mut Vec<f64>,
) {
    kernel.offer_fused::<N>(margin, outer, key, top, need, buf, screen)
}

/// [`LemmaKernel::fused`], dispatched.
#[multiversion::multiversion(targets(
    "x86_64+avx+avx2+avx512f+avx512vl+avx512dq+avx512bw+avx512cd+fma+bmi1+bmi2+lzcnt+popcnt",
    "x86_64+avx+avx2+fma+bmi1+bmi2+lzcnt+popcnt"
))]
fn fused<const N: usize>(kernel: &LemmaKernel<'_>, outer: &[u32], out: &mut [f64]) {
    kernel.fused::<N>(outer, out)
}

/// [`LemmaKernel::general`], dispatched.
#[multiversion::multiversion(targets(
    "x86_64+avx+avx2+avx512f+avx512vl+avx512dq+avx512bw+avx512cd+fma+bmi1+bmi2+lzcnt+popcnt",
    "x86_64+avx+avx2+fma+bmi1+bmi2+lzcnt+popcnt"
))]
fn general(kernel: &LemmaKernel<'_>, outer: &[u32], out: &mut [f64]) {
    kernel.general(outer, out)
}

/// The fused loop's per-prefix constants for `N` objects.
struct Fused<'s, const N: usize> {
    det0: [f64; N],
    coef: [[f64; 3]; N],
    wt: [f64; N],
    a: [[&'s [f64]; 3]; N],
}

impl<const N: usize> Fused<'_, N> {
    /// `(den, num) = (Π_i d_i, Σ_i wt_i Π_{l≠i} d_l)` of inner candidate `k`,
    /// with `d_i = det M₀ + wᵀ adj(M₀) w` (determinant lemma): `den / num =
    /// e^shift · E_all`, and `num > 0` because every `d_i ≥ 1` and `wt_i > 0`.
    #[inline(always)]
    fn parts(&self, k: usize) -> (f64, f64) {
        self.fraction(|i| {
            let (a, c) = (&self.a[i], &self.coef[i]);
            self.det0[i] + c[0] * a[0][k] + c[1] * a[1][k] + c[2] * a[2][k]
        })
    }

    /// [`Self::parts`] at the corner of a [`Blocks`] row's box: every `d_i`
    /// at its largest over the block, so `den / num` at least any of its
    /// candidates'.
    #[inline(always)]
    fn upper(&self, row: &[f64]) -> (f64, f64) {
        self.fraction(|i| {
            let (b, c) = (&row[4 * i..4 * i + 4], &self.coef[i]);
            let a1 = if c[1] >= 0.0 { b[2] } else { b[1] };
            self.det0[i] + c[0] * b[0] + c[1] * a1 + c[2] * b[3]
        })
    }

    /// The running fraction `(Π_i d_i, Σ_i wt_i Π_{l≠i} d_l)` of the `d_i`.
    #[inline(always)]
    fn fraction(&self, d: impl Fn(usize) -> f64) -> (f64, f64) {
        // Object 0 opens the running fraction as `wt_0 / d_0`.
        let (mut num, mut den) = (self.wt[0], d(0));
        for i in 1..N {
            let d = d(i);
            num = num * d + self.wt[i] * den;
            den *= d;
        }
        (den, num)
    }

    /// The prefix's [`Fused`] at the blocks' box corners: per object the
    /// columns `max a₀`, `max a₁` or `min a₁` (by the sign of `c₁`) and
    /// `max a₂` of every block, so that `corner.parts(b)` is
    /// [`Self::upper`] of block `b`.
    #[inline(always)]
    fn corner<'b>(&self, blocks: &'b Blocks) -> Fused<'b, N> {
        let mut c = Fused { det0: self.det0, coef: self.coef, wt: self.wt, a: [[&[]; 3]; N] };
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
    /// whose sign is that of `score − need`, counting the non-negative ones;
    /// then, only if there are any, their exact `score(k, den, num)`
    /// offered to `top` when it reaches `need`.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn sweep(
        &self,
        buf: &mut [f64],
        screen: &mut Vec<f64>,
        blocks: &Blocks,
        reach: impl Fn(f64, f64, f64) -> f64,
        margin: impl Fn(usize, f64, f64) -> f64,
        score: impl Fn(usize, f64, f64) -> f64,
        need: f64,
        key: u64,
        top: &mut TopK,
    ) {
        let len = buf.len();
        let root = blocks.root(N);
        let (den, num) = self.upper(root);
        if !(reach(root[4 * N], den, num) >= 0.0) {
            return;
        }
        let corner = self.corner(blocks);
        let factor = blocks.col(4 * N);
        screen.clear();
        screen.resize(blocks.n_blocks, 0.0);
        for (b, m) in screen.iter_mut().enumerate() {
            let (den, num) = corner.parts(b);
            *m = reach(factor[b], den, num);
        }
        // (A NaN margin, from an overflowing threshold, skips the block:
        // nothing reaches such a `need`.) Most blocks are skipped, so the
        // loop over them is the test alone.
        for b in (0..blocks.n_blocks).filter(|&b| screen[b] >= 0.0) {
            let lo = b * blocks.size;
            let hi = (lo + blocks.size).min(len);
            let mut hits = 0usize;
            for (k, m) in buf[lo..hi].iter_mut().enumerate() {
                let (den, num) = self.parts(lo + k);
                *m = margin(lo + k, den, num);
                hits += (*m >= 0.0) as usize;
            }
            if hits == 0 {
                continue;
            }
            for k in (lo..hi).filter(|&k| buf[k] >= 0.0) {
                let (den, num) = self.parts(k);
                let s = score(k, den, num);
                if s >= need {
                    top.offer(s, key + blocks.perm[k] as u64);
                }
            }
        }
    }
}

/// Whether [`Blocks::order`] splits a cell of `len` candidates in parallel.
fn ids_len_parallel(len: usize) -> bool {
    len >= 256
}

/// The largest of `v` by eight independent lanes, so that the comparisons
/// do not wait on one another (a plain fold is one dependent chain of
/// NaN-aware `max`; the values are finite).
#[inline]
fn max_of(v: &[f64]) -> f64 {
    lanes(v, f64::NEG_INFINITY, |a, x| if x > a { x } else { a })
}

/// The smallest of `v` (see [`max_of`]).
#[inline]
fn min_of(v: &[f64]) -> f64 {
    lanes(v, f64::INFINITY, |a, x| if x < a { x } else { a })
}

#[inline(always)]
fn lanes(v: &[f64], init: f64, pick: impl Fn(f64, f64) -> f64) -> f64 {
    let mut acc = [init; 8];
    let mut chunks = v.chunks_exact(8);
    for c in &mut chunks {
        for (a, &x) in acc.iter_mut().zip(c) {
            *a = pick(*a, x);
        }
    }
    chunks.remainder().iter().chain(&acc).fold(init, |a, &x| pick(a, x))
}

/// Appends the [`Blocks`] row of candidates `range` of `white`
/// (`[(i·3 + t)·len + k]`, `n` objects) and `factor`.
fn box_row(white: &[f64], n: usize, len: usize, factor: &[f64], range: std::ops::Range<usize>, rows: &mut Vec<f64>) {
    for i in 0..n {
        let a = |t: usize| &white[(i * 3 + t) * len + range.start..(i * 3 + t) * len + range.end];
        rows.extend([max_of(a(0)), min_of(a(1)), max_of(a(1)), max_of(a(2))]);
    }
    rows.push(max_of(&factor[range]));
}

impl Blocks {
    /// The blocks of `white` (`[(i·3 + t)·len + k]`, `n` objects) with the
    /// association factor `factor[k]` and `ea[k]`, `size` candidates each;
    /// `root` is the row of every candidate ([`box_row`] over all of them,
    /// which the order does not change).
    #[allow(clippy::too_many_arguments)]
    fn new(white: &[f64], n: usize, len: usize, factor: &[f64], ea: &[f64], size: usize, root: &[f64]) -> Blocks {
        let features = 3 * n;
        // Each candidate's features side by side, so that a k-d cell's
        // ranges are one pass over its candidates.
        let mut rows_of = vec![0.0; len * features];
        for f in 0..features {
            for (k, &v) in white[f * len..(f + 1) * len].iter().enumerate() {
                rows_of[k * features + f] = v;
            }
        }
        let mut keyed: Vec<(f64, u32)> = (0..len as u32).map(|k| (0.0, k)).collect();
        Blocks::order(&mut keyed, &rows_of, n, size);
        let perm: Vec<u32> = keyed.iter().map(|&(_, k)| k).collect();
        let mut blocked = Vec::with_capacity(features * len);
        for f in 0..features {
            blocked.extend(perm.iter().map(|&k| white[f * len + k as usize]));
        }
        let factor: Vec<f64> = perm.iter().map(|&k| factor[k as usize]).collect();
        let ea = perm.iter().map(|&k| ea[k as usize]).collect();
        let stride = 4 * n + 1;
        let n_blocks = len.div_ceil(size);
        let mut rows = Vec::with_capacity((n_blocks + 1) * stride);
        for lo in (0..len).step_by(size) {
            box_row(&blocked, n, len, &factor, lo..(lo + size).min(len), &mut rows);
        }
        // The root row: the box of every candidate, appended last.
        rows.extend_from_slice(root);
        let mut cols = Vec::with_capacity(stride * n_blocks);
        for t in 0..stride {
            cols.extend((0..n_blocks).map(|b| rows[b * stride + t]));
        }
        Blocks { size, n_blocks, rows, cols, perm, white: blocked, factor, ea }
    }

    /// Orders `keyed` (whose `.1` are candidate ids; `.0` is scratch) so
    /// that each run of `size` is a cell of a k-d split: halve (at a
    /// multiple of `size`) by the median of the feature with the widest
    /// range, and recurse. `rows_of[k · F + f]` is feature `f` of candidate
    /// `k`, `F = 3 N` for `N` objects. `O(len log len)`, once per kernel.
    fn order(keyed: &mut [(f64, u32)], rows_of: &[f64], objects: usize, size: usize) {
        match objects {
            1 => Blocks::order_by::<3>(keyed, rows_of, size),
            2 => Blocks::order_by::<6>(keyed, rows_of, size),
            3 => Blocks::order_by::<9>(keyed, rows_of, size),
            4 => Blocks::order_by::<12>(keyed, rows_of, size),
            _ => unreachable!("blocks exist for the fused loop's objects only"),
        }
    }

    /// [`Blocks::order`] with `F` features (in registers).
    fn order_by<const F: usize>(keyed: &mut [(f64, u32)], rows_of: &[f64], size: usize) {
        if keyed.len() <= size {
            return;
        }
        let row = |k: u32| -> &[f64; F] { rows_of[k as usize * F..(k as usize + 1) * F].try_into().unwrap() };
        // Every feature's range in one pass (independent comparisons).
        let (mut lo, mut hi) = ([f64::INFINITY; F], [f64::NEG_INFINITY; F]);
        for &(_, k) in keyed.iter() {
            for (f, &v) in row(k).iter().enumerate() {
                lo[f] = if v < lo[f] { v } else { lo[f] };
                hi[f] = if v > hi[f] { v } else { hi[f] };
            }
        }
        let widest = (1..F).fold(0, |w, f| if hi[f] - lo[f] > hi[w] - lo[w] { f } else { w });
        for e in keyed.iter_mut() {
            e.0 = row(e.1)[widest];
        }
        let mid = keyed.len().div_ceil(size).div_ceil(2) * size;
        keyed.select_nth_unstable_by(mid, |a, b| a.0.total_cmp(&b.0));
        let (left, right) = keyed.split_at_mut(mid);
        if ids_len_parallel(mid) {
            rayon::join(|| Blocks::order_by::<F>(left, rows_of, size), || Blocks::order_by::<F>(right, rows_of, size));
        } else {
            Blocks::order_by::<F>(left, rows_of, size);
            Blocks::order_by::<F>(right, rows_of, size);
        }
    }

    /// Column `t` of the blocks' rows.
    #[inline(always)]
    fn col(&self, t: usize) -> &[f64] {
        &self.cols[t * self.n_blocks..(t + 1) * self.n_blocks]
    }

    /// The row of the box over every candidate.
    #[inline(always)]
    fn root(&self, n: usize) -> &[f64] {
        &self.rows[self.rows.len() - (4 * n + 1)..]
    }
}

/// How the fused offer decides `score ≥ need` without dividing: the score is
/// a monotone function of `den / num` with `num > 0`, so the comparison is a
/// cross-multiplication.
enum Margin {
    /// Paper form: `score = scale · den/num + λ E_a` (`scale = e^shift`, finite).
    Paper { scale: f64 },
    /// Log form with `exp(λ (ea_k − hi))` safe (`e_k`, the kernel's
    /// `exp_ea`): `score = b + ln(den/num · e_k)`.
    Log { hi: f64 },
}

impl InnerKernel for LemmaKernel<'_> {
    #[inline]
    fn offer(&self, outer: &[u32], key: u64, top: &mut TopK, need: f64, buf: &mut [f64], scratch: &mut Vec<f64>) {
        // With nothing to compare against yet (the top-k not full, as in every
        // greedy stage) every candidate enters: divide them all, vectorised.
        let Some(margin) = self.margin.as_ref().filter(|_| need != f64::NEG_INFINITY) else {
            return offer_filtered(self, outer, key, top, need, buf, scratch);
        };
        match self.c.problem.n_objects() {
            1 => offer_fused::<1>(self, margin, outer, key, top, need, buf, scratch),
            2 => offer_fused::<2>(self, margin, outer, key, top, need, buf, scratch),
            3 => offer_fused::<3>(self, margin, outer, key, top, need, buf, scratch),
            _ => offer_fused::<4>(self, margin, outer, key, top, need, buf, scratch),
        }
    }

    fn warm(&self) {
        self.blocks();
    }

    fn bound(&self, outer: &[u32]) -> Option<f64> {
        self.margin.as_ref()?;
        Some(match self.c.problem.n_objects() {
            1 => self.root_bound::<1>(outer),
            2 => self.root_bound::<2>(outer),
            3 => self.root_bound::<3>(outer),
            _ => self.root_bound::<4>(outer),
        })
    }

    fn fill(&self, outer: &[u32], out: &mut [f64], _: &mut Vec<f64>) -> Proxy {
        // out[k] = E_all · e^−shift, the shifted estimate term of eq. 19.
        match (self.product_safe, self.c.problem.n_objects()) {
            (true, 1) => fused::<1>(self, outer, out),
            (true, 2) => fused::<2>(self, outer, out),
            (true, 3) => fused::<3>(self, outer, out),
            (true, 4) => fused::<4>(self, outer, out),
            _ => general(self, outer, out),
        }
        let ea0 = self.c.prefix_assoc(outer);
        let lam = self.c.lambda;
        match (self.c.log, &self.exp_ea) {
            (false, _) => {
                let scale = self.prior.shift.exp();
                for (o, &ea) in out.iter_mut().zip(&self.c.ea) {
                    *o = scale * *o + lam * (ea0 + ea);
                }
                Proxy::Score
            }
            (true, Some((exp_ea, hi))) => {
                for (o, &e) in out.iter_mut().zip(exp_ea) {
                    *o *= e;
                }
                Proxy::LnPlus(self.prior.shift + lam * (ea0 + hi))
            }
            (true, None) => {
                for (o, &ea) in out.iter_mut().zip(&self.c.ea) {
                    *o = self.prior.shift + o.ln() + lam * (ea0 + ea);
                }
                Proxy::Score
            }
        }
    }
}

/// The generic accumulate-and-factor kernel.
pub(super) struct FactorKernel<'a> {
    pub(super) c: Common<'a>,
    /// `[i·len + k]`: packed `A_ij` of inner candidate `k`, object `i`.
    pub(super) info: Vec<Sym4>,
}

impl<'a> FactorKernel<'a> {
    pub(super) fn new(problem: &'a Problem, space: &'a SearchSpace) -> FactorKernel<'a> {
        let c = Common::new(problem, space, None);
        let len = c.inner.len();
        let mut info = vec![Sym4::ZERO; problem.n_objects() * len];
        for i in 0..problem.n_objects() {
            for (k, &cand) in c.inner.iter().enumerate() {
                info[i * len + k] = information(problem, c.inner_sensor, cand as usize, i);
            }
        }
        FactorKernel { c, info }
    }
}

impl InnerKernel for FactorKernel<'_> {
    fn fill(&self, outer: &[u32], out: &mut [f64], ln_det: &mut Vec<f64>) -> Proxy {
        let p = self.c.problem;
        let len = out.len();
        let n = p.n_objects();
        // ln_det[i·len + k] = ln det J_i of inner candidate k.
        ln_det.resize(n * len, 0.0);
        for i in 0..n {
            let mut pre = Sym4::from_matrix(&p.objects()[i].info);
            for (&j, &c) in self.c.outer_sensors.iter().zip(outer) {
                pre = pre.add(&information(p, j, c as usize, i));
            }
            for k in 0..len {
                ln_det[i * len + k] = pre.add(&self.info[i * len + k]).ln_det().unwrap_or(f64::NEG_INFINITY);
            }
        }
        let ea0 = self.c.prefix_assoc(outer);
        let cfg = &p.scenario().score;
        let mut per = vec![0.0; n];
        for k in 0..len {
            for i in 0..n {
                per[i] = ln_det[i * len + k];
            }
            out[k] = crate::tracking::score::combine(crate::tracking::score::ln_e_all(&per), ea0 + self.c.ea[k], cfg);
        }
        Proxy::Score
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::generate::{RandomSpec, random_scenario};
    use crate::scenario::ScoreForm;

    /// The division-free offer, with its block bounds, keeps exactly what
    /// scoring every candidate (one division each) and filtering by `need`
    /// keeps: same entries, same f64 scores, ties at `need` included, for
    /// 1–4 objects, the paper, log and constrained forms, several k and
    /// block sizes.
    #[test]
    fn division_free_offer_equals_divide_then_filter() {
        let seed = crate::generate::test_seed("division_free_offer_equals_divide_then_filter");
        let mut checked = 0;
        for objects in 1..=4 {
            for s_i in 0..12u64 {
                let form = [ScoreForm::Paper, ScoreForm::Log, ScoreForm::Constrained][(s_i % 3) as usize];
                let mut s = random_scenario(
                    seed.wrapping_add(s_i * 31 + objects as u64),
                    &RandomSpec { sensors: 2, objects, max_pitches: 2, form },
                );
                if form == ScoreForm::Log {
                    s.score.lambda = [1e-3, 0.1, 1.0][(s_i / 3 % 3) as usize];
                }
                let p = Problem::new(&s).unwrap();
                let space = SearchSpace::full(&p);
                let mut k = LemmaKernel::new(&p, &space, None);
                // Blocks of the shipped size, of one, of a size that is not a
                // multiple of the vector width, and of more than all candidates.
                k.set_block_size([INNER_BLOCK, 1, 5, 4096][(s_i % 4) as usize]);
                // (A log form whose λ·E_a range overflows exp keeps the filtered offer.)
                if k.margin.is_none() {
                    assert!(form == ScoreForm::Log && s.score.lambda >= 0.1, "{form:?}, λ {}", s.score.lambda);
                    continue;
                }
                let len = space.sensors[1].len();
                let mut buf = vec![0.0; len];
                for outer in [0u32, (s_i as u32 * 97) % 729, 728] {
                    let outer = [space.sensors[0][outer as usize % space.sensors[0].len()]];
                    let proxy = k.fill(&outer, &mut buf, &mut Vec::new());
                    let all: Vec<f64> = buf.iter().map(|&v| proxy.score(v)).collect();
                    let mut sorted = all.clone();
                    sorted.sort_by(|a, b| b.total_cmp(a));
                    // −∞, exact ties with the best, the fourth and the 5 % quantile, and the median.
                    for need in
                        [f64::NEG_INFINITY, sorted[0], sorted[3.min(len - 1)], sorted[len / 20], sorted[len / 2]]
                    {
                        for top_k in [1, 3, 40] {
                            let mut want = TopK::new(top_k);
                            for (c, &v) in all.iter().enumerate() {
                                if v >= need {
                                    want.offer(v, 5000 + c as u64);
                                }
                            }
                            let mut got = TopK::new(top_k);
                            k.offer(&outer, 5000, &mut got, need, &mut buf, &mut Vec::new());
                            assert_eq!(
                                got.sorted(),
                                want.sorted(),
                                "{objects} objects, {form:?}, need {need}, k {top_k}"
                            );
                            checked += 1;
                        }
                    }
                }
            }
        }
        assert!(checked >= 4 * 9 * 3 * 5 * 3, "{checked} cases");
    }

    /// The lane folds of the block boxes are the plain extremes, for every
    /// length around the lane count and for values of either sign.
    #[test]
    fn lane_extremes_are_the_plain_extremes() {
        let mut x = crate::generate::test_seed("lane_extremes_are_the_plain_extremes") | 1;
        for len in 0..40 {
            let v: Vec<f64> = (0..len)
                .map(|_| {
                    x ^= x << 13;
                    x ^= x >> 7;
                    x ^= x << 17;
                    (x >> 11) as f64 / (1u64 << 53) as f64 * 200.0 - 100.0
                })
                .collect();
            assert_eq!(max_of(&v), v.iter().fold(f64::NEG_INFINITY, |m, &a| m.max(a)), "max of {v:?}");
            assert_eq!(min_of(&v), v.iter().fold(f64::INFINITY, |m, &a| m.min(a)), "min of {v:?}");
        }
    }

    /// The fused single-division loop and the general loop are the same function.
    #[test]
    fn fused_and_general_lemma_loops_agree() {
        for objects in 1..=4 {
            for seed in 0..20u64 {
                let form = if seed % 2 == 0 { ScoreForm::Paper } else { ScoreForm::Log };
                let s = random_scenario(
                    seed * 7 + objects as u64,
                    &RandomSpec { sensors: 2, objects, max_pitches: 2, form },
                );
                let p = Problem::new(&s).unwrap();
                let space = SearchSpace::full(&p);
                let k = LemmaKernel::new(&p, &space, None);
                assert!(k.product_safe);
                let len = space.sensors[1].len();
                let (mut a, mut b) = (vec![0.0; len], vec![0.0; len]);
                for outer in [0u32, 17, 124] {
                    let outer = [outer];
                    match objects {
                        1 => k.fused::<1>(&outer, &mut a),
                        2 => k.fused::<2>(&outer, &mut a),
                        3 => k.fused::<3>(&outer, &mut a),
                        _ => k.fused::<4>(&outer, &mut a),
                    }
                    k.general(&outer, &mut b);
                    for (x, y) in a.iter().zip(&b) {
                        assert!((x - y).abs() <= 1e-13 * y.abs(), "{x} vs {y}");
                    }
                }
            }
        }
    }
}
