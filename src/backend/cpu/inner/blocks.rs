//! Boxes over blocks of alike inner candidates (a k-d order), which let the
//! division-free offer skip a block none of whose placements can reach the
//! top-k.

use crate::tracking::bound::{median_split, widest_feature};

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
pub(crate) struct Blocks {
    /// Candidates per block (the last block may be shorter).
    pub(crate) size: usize,
    /// Blocks: `⌈len / size⌉`.
    pub(crate) n_blocks: usize,
    /// `4 N + 1` values per block, then the root row.
    pub(crate) rows: Vec<f64>,
    /// The blocks' rows by column: `[t · n_blocks + b]`.
    pub(crate) cols: Vec<f64>,
    /// `perm[q]`: the inner candidate at block position `q`.
    pub(crate) perm: Vec<u32>,
    /// The kernel's `white`, `factor` and `ea` in block order.
    pub(crate) white: Vec<f64>,
    pub(crate) factor: Vec<f64>,
    pub(crate) ea: Vec<f64>,
}

/// Whether [`Blocks::order`] splits a cell of `len` candidates in parallel.
fn ids_len_parallel(len: usize) -> bool {
    len >= 256
}

/// The largest of `v` by eight independent lanes, so that the comparisons
/// do not wait on one another (a plain fold is one dependent chain of
/// NaN-aware `max`; the values are finite).
#[inline]
pub(crate) fn max_of(v: &[f64]) -> f64 {
    lanes(v, f64::NEG_INFINITY, |a, x| if x > a { x } else { a })
}

/// The smallest of `v` (see [`max_of`]).
#[inline]
pub(crate) fn min_of(v: &[f64]) -> f64 {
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
pub(crate) fn box_row(
    white: &[f64],
    n: usize,
    len: usize,
    factor: &[f64],
    range: std::ops::Range<usize>,
    rows: &mut Vec<f64>,
) {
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
    pub(crate) fn new(
        white: &[f64],
        n: usize,
        len: usize,
        factor: &[f64],
        ea: &[f64],
        size: usize,
        root: &[f64],
    ) -> Blocks {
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
    /// range ([`widest_feature`], [`median_split`]: the box tree's split),
    /// and recurse. `rows_of[k · F + f]` is feature `f` of candidate
    /// `k`, `F = 3 N` for `N` objects. `O(len log len)`, once per kernel.
    pub(crate) fn order(keyed: &mut [(f64, u32)], rows_of: &[f64], objects: usize, size: usize) {
        match objects {
            1 => Blocks::order_by::<3>(keyed, rows_of, size),
            2 => Blocks::order_by::<6>(keyed, rows_of, size),
            3 => Blocks::order_by::<9>(keyed, rows_of, size),
            4 => Blocks::order_by::<12>(keyed, rows_of, size),
            _ => unreachable!("blocks exist for the fused loop's objects only"),
        }
    }

    /// [`Blocks::order`] with `F` features (in registers).
    pub(crate) fn order_by<const F: usize>(keyed: &mut [(f64, u32)], rows_of: &[f64], size: usize) {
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
        let widest = widest_feature(&lo, &hi, None);
        for e in keyed.iter_mut() {
            e.0 = row(e.1)[widest];
        }
        // Halved at a multiple of `size`, so that every run of `size` is one cell.
        let mid = keyed.len().div_ceil(size).div_ceil(2) * size;
        let (left, right) = median_split(keyed, mid);
        if ids_len_parallel(mid) {
            rayon::join(|| Blocks::order_by::<F>(left, rows_of, size), || Blocks::order_by::<F>(right, rows_of, size));
        } else {
            Blocks::order_by::<F>(left, rows_of, size);
            Blocks::order_by::<F>(right, rows_of, size);
        }
    }

    /// Column `t` of the blocks' rows.
    #[inline(always)]
    pub(crate) fn col(&self, t: usize) -> &[f64] {
        &self.cols[t * self.n_blocks..(t + 1) * self.n_blocks]
    }

    /// The row of the box over every candidate.
    #[inline(always)]
    pub(crate) fn root(&self, n: usize) -> &[f64] {
        &self.rows[self.rows.len() - (4 * n + 1)..]
    }
}

/// The widest range of `λ ea_k` one band of [`LogBands`] spans, so that
/// every factor `e_k = exp(λ ea_k − r)` of the band lies in `[e⁻⁶⁰⁰, 1]`,
/// far inside the f64 range (with `den < e⁶⁰⁰`, `den · e_k` stays finite
/// and normal).
pub(crate) const LOG_BAND_SPAN: f64 = 600.0;

/// The log form's inner candidates in bands of their association term
/// `λ ea_k` (ea_k: the gain `g_j(c)`), each spanning at most
/// [`LOG_BAND_SPAN`] below its largest `r`. The score
/// `shift + λ ea₀ + λ ea_k + ln(den/num)` is then compared without a
/// logarithm per candidate as `den · e_k ≥ num · e^(need − b)` with
/// `b = shift + λ ea₀ + r` of the band, one exponential per band and
/// prefix, at any λ and any range of `ea` (one band when the range is
/// under 600, as the paper scenarios' are). Bands are kept highest `r`
/// first, so that a prefix stops at the first band whose bound misses.
pub(crate) struct LogBands {
    /// Per inner candidate (in the kernel's order): its band's `r` and its
    /// factor `e_k = exp(λ ea_k − r)`.
    pub(crate) r: Vec<f64>,
    pub(crate) e: Vec<f64>,
    /// The bands, highest `r` first: `(r, inner positions)`.
    pub(crate) members: Vec<(f64, Vec<u32>)>,
}

impl LogBands {
    /// The bands of the association terms `lam_ea[k] = λ ea_k`.
    pub(crate) fn new(lam_ea: &[f64]) -> LogBands {
        let mut order: Vec<u32> = (0..lam_ea.len() as u32).collect();
        order.sort_by(|&a, &b| lam_ea[b as usize].total_cmp(&lam_ea[a as usize]).then(a.cmp(&b)));
        let mut members: Vec<(f64, Vec<u32>)> = Vec::new();
        for k in order {
            let v = lam_ea[k as usize];
            match members.last_mut() {
                Some((top, list)) if *top - v <= LOG_BAND_SPAN => list.push(k),
                _ => members.push((v, vec![k])),
            }
        }
        let (mut r, mut e) = (vec![0.0; lam_ea.len()], vec![0.0; lam_ea.len()]);
        for (top, list) in &members {
            for &k in list {
                r[k as usize] = *top;
                e[k as usize] = (lam_ea[k as usize] - top).exp();
            }
        }
        // Each band's positions in their natural order (the blocks reorder them).
        for (_, list) in &mut members {
            list.sort_unstable();
        }
        LogBands { r, e, members }
    }

    /// The largest `r` (of the first band).
    pub(crate) fn top(&self) -> f64 {
        self.members.first().map_or(0.0, |b| b.0)
    }
}

impl Blocks {
    /// The blocks of the candidates `members` (inner positions: a band of
    /// [`LogBands`], or every candidate) of `white` (`[(i·3 + t)·len + k]`,
    /// `n` objects) with `factor` and `ea` per inner position, their `perm`
    /// naming inner positions.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn of_members(
        members: &[u32],
        white: &[f64],
        n: usize,
        len: usize,
        factor: &[f64],
        ea: &[f64],
        size: usize,
    ) -> Blocks {
        let b = members.len();
        let mut sub = Vec::with_capacity(3 * n * b);
        for f in 0..3 * n {
            sub.extend(members.iter().map(|&k| white[f * len + k as usize]));
        }
        let pick = |v: &[f64]| members.iter().map(|&k| v[k as usize]).collect::<Vec<f64>>();
        let (factor, ea) = (pick(factor), pick(ea));
        let mut root = Vec::with_capacity(4 * n + 1);
        box_row(&sub, n, b, &factor, 0..b, &mut root);
        let mut blocks = Blocks::new(&sub, n, b, &factor, &ea, size, &root);
        for q in &mut blocks.perm {
            *q = members[*q as usize];
        }
        blocks
    }
}
