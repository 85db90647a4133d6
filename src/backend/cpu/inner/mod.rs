//! The inner loops of the cpu backend's tracking search: every candidate of
//! the innermost sensor for a fixed prefix of the others, by the
//! determinant lemma ([`LemmaKernel`], fused for up to four objects), a
//! reduced table's mixed expansion (k = 3, [`WideKernel`]) or pivots
//! (k > 3, [`PivotKernel`]), or by accumulating and factoring the packed
//! information ([`FactorKernel`]). See [`super::tracking`] for the
//! mathematics.

mod blocks;
mod factor;
mod fused;
mod lemma;
mod pivots;
mod term_box;
mod wide;

pub(super) use self::offer as offer_decided;
pub(super) use factor::{FactorKernel, wide_ln_det, wide_sum};
#[cfg(test)]
pub(super) use lemma::INNER_BLOCK;
pub(super) use lemma::LemmaKernel;
pub(super) use pivots::PivotKernel;
pub(super) use wide::WideKernel;

use crate::model::packed::Sym4;
use crate::tracking::problem::Problem;
use crate::tracking::scorer::SearchSpace;
use crate::tracking::topk::TopK;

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
/// under SPEC 1.8) of a problem of k ≤ 2 whitened dimensions.
#[inline]
pub(super) fn information(problem: &Problem, j: usize, c: usize, i: usize) -> Sym4 {
    let mut a = Sym4::ZERO;
    // Packed lower triangle, row-major: (0,0), (1,0), (1,1) are 0, 1, 2.
    a.0[..3].copy_from_slice(&problem.entry(j, c, i).info);
    a
}

/// The lemma choice's kernel of a table reduced to `k ≥ 3` dimensions
/// ([`Problem::wide`]): the mixed expansion for k = 3, the pivots past it.
pub(super) fn wide_kernel<'a>(
    problem: &'a Problem,
    space: &'a SearchSpace,
    order: Option<&[usize]>,
) -> Box<dyn InnerKernel + 'a> {
    match problem.dims() {
        3 => Box::new(WideKernel::new(problem, space, order)),
        4 => Box::new(PivotKernel::<10>::new(problem, space, order)),
        5 => Box::new(PivotKernel::<15>::new(problem, space, order)),
        _ => Box::new(PivotKernel::<21>::new(problem, space, order)),
    }
}

/// How the values a kernel writes relate to the score `I`.
#[derive(Debug, Clone, Copy)]
pub(super) enum KernelValue {
    /// The value is the score.
    Score,
    /// `score = base + ln(value)` (monotone).
    LnPlus(f64),
}

impl KernelValue {
    #[inline(always)]
    pub(super) fn score(self, v: f64) -> f64 {
        match self {
            KernelValue::Score => v,
            KernelValue::LnPlus(b) => b + v.ln(),
        }
    }
    #[inline(always)]
    pub(super) fn threshold(self, score: f64) -> f64 {
        match self {
            KernelValue::Score => score,
            KernelValue::LnPlus(b) => (score - b).exp(),
        }
    }
}

/// One inner loop: all candidates of the innermost sensor for a fixed prefix.
///
/// A kernel screens in its own arithmetic and the placement arithmetic
/// decides ([`offer`]): a search's top-k holds the very scores that
/// [`InnerKernel::score`] (and so batch scoring) gives its placements, ties
/// and order included, however the screen rounds.
pub(super) trait InnerKernel: Sync {
    /// What the kernel searches.
    fn space(&self) -> &InnerSpace<'_>;

    /// The score that decides: the backend's own score of `placement`
    /// (every sensor of the space, in sensor order).
    fn score(&self, placement: &[u32]) -> f64;

    /// Writes one value per inner candidate into `out` and says how it maps to
    /// the score. `outer` holds the candidates of the outer sensors; `scratch`
    /// is the kernel's own reusable buffer.
    fn fill(&self, outer: &[u32], out: &mut [f64], scratch: &mut Vec<f64>) -> KernelValue;

    /// Pushes to `hits` `(score in the kernel's arithmetic, position)` of
    /// every inner candidate after `outer` whose score reaches `floor` in
    /// that arithmetic (−∞: every candidate), and returns how many
    /// candidates it scored (the rest a bound ruled out). `buf` has one slot
    /// per inner candidate. By default [`Self::fill`], then a filter.
    #[inline]
    fn screen(
        &self,
        outer: &[u32],
        floor: f64,
        hits: &mut Vec<(f64, u32)>,
        buf: &mut [f64],
        scratch: &mut Vec<f64>,
    ) -> u64 {
        screen_filtered(self, outer, floor, hits, buf, scratch)
    }

    /// An upper bound on the score of every inner candidate after `outer`,
    /// where the kernel has one (used to visit promising prefixes first).
    fn bound(&self, _outer: &[u32]) -> Option<f64> {
        None
    }

    /// Builds what the offer will need (run beside the prefix bounds).
    fn warm(&self) {}
}

/// [`InnerKernel::screen`] by [`InnerKernel::fill`] (a division per
/// placement), then a filter on the proxy's threshold.
#[inline]
fn screen_filtered<K: InnerKernel + ?Sized>(
    kernel: &K,
    outer: &[u32],
    floor: f64,
    hits: &mut Vec<(f64, u32)>,
    buf: &mut [f64],
    scratch: &mut Vec<f64>,
) -> u64 {
    let proxy = kernel.fill(outer, buf, scratch);
    // (The proxy's own threshold rounds too: one slack lower.)
    let lower = kernel.space().problem.rounding().lowered(floor);
    let thr = if lower == f64::NEG_INFINITY { f64::NEG_INFINITY } else { proxy.threshold(lower) };
    for (k, &v) in buf.iter().enumerate() {
        if v >= thr || v.is_nan() {
            hits.push((proxy.score(v), k as u32));
        }
    }
    buf.len() as u64
}

/// Reused buffers of [`offer`].
#[derive(Default)]
pub(super) struct Hits {
    list: Vec<(f64, u32)>,
    placement: Vec<u32>,
}

/// Scores every inner candidate after `outer` and offers to `top` those
/// that reach `need` (−∞ for none), under the scores of
/// [`InnerKernel::score`]: the kernel screens at `need` lowered by
/// [`Problem::rounding`], which lets through every candidate whose decided
/// score reaches `need`, and each hit is then scored by
/// [`InnerKernel::score`] and offered. While `top` is not full, of more
/// hits than it keeps only those within three slacks of the `k`-th best
/// screen score are scored (one outside is below all `k` of those by the
/// decided scores too). `base_key` is the first inner candidate's key.
/// Returns the candidates the screen scored ([`InnerKernel::screen`]).
#[allow(clippy::too_many_arguments)]
pub(super) fn offer<K: InnerKernel + ?Sized>(
    kernel: &K,
    outer: &[u32],
    base_key: u64,
    top: &mut TopK,
    need: f64,
    hits: &mut Hits,
    buf: &mut [f64],
    scratch: &mut Vec<f64>,
) -> u64 {
    let space = kernel.space();
    let rounding = space.problem.rounding();
    hits.list.clear();
    let scored = kernel.screen(outer, rounding.lowered(need), &mut hits.list, buf, scratch);
    let k = top.capacity();
    if top.len() < k && hits.list.len() > k && rounding.delta <= 1e-3 {
        hits.list.select_nth_unstable_by(k - 1, |a, b| b.0.total_cmp(&a.0));
        let p = hits.list[k - 1].0;
        let cut = p - 3.0 * rounding.slack(p);
        if !cut.is_nan() {
            hits.list.retain(|h| h.0 >= cut);
        }
    }
    let placement = &mut hits.placement;
    placement.resize(space.outer_sensors.len() + 1, 0);
    for (&j, &c) in space.outer_sensors.iter().zip(outer) {
        placement[j] = c;
    }
    for &(_, pos) in &hits.list {
        placement[space.inner_sensor] = space.inner[pos as usize];
        let s = kernel.score(placement);
        if s >= need {
            top.offer(s, base_key + pos as u64);
        }
    }
    scored
}

/// Per-search constants shared by both kernels.
pub(super) struct InnerSpace<'a> {
    pub(super) problem: &'a Problem,
    /// Innermost sensor and its allowed candidates.
    pub(super) inner_sensor: usize,
    /// The sensor of each outer position.
    pub(super) outer_sensors: Vec<usize>,
    pub(super) inner: &'a [u32],
    /// The weight of [`InnerSpace::ea`]: 1, since the gains `g_j(c)` carry
    /// λ and μ already (kept as a field so that the kernels read as the
    /// score `base + λ·ea` they evaluate).
    pub(super) lambda: f64,
    /// Log-space score (log and constrained forms) rather than the paper's.
    pub(super) log: bool,
    /// The gain `g_j(c) = λ(−1/D_j) + μ v_j` per inner candidate
    /// ([`crate::tracking::problem::SensorTable::gain`]).
    pub(super) ea: Vec<f64>,
    /// Whether any gain can be non-zero ([`Problem::has_gain`]).
    pub(super) with_assoc: bool,
}

impl<'a> InnerSpace<'a> {
    /// `outer_sensors[p]` is the sensor of the space's position `p`, the last
    /// position is the inner sensor (identity order: `None`).
    pub(super) fn new(problem: &'a Problem, space: &'a SearchSpace, order: Option<&[usize]>) -> InnerSpace<'a> {
        let m = space.sensors.len();
        let outer_sensors: Vec<usize> = order.map_or_else(|| (0..m - 1).collect(), |o| o[..m - 1].to_vec());
        let inner_sensor = order.map_or(m - 1, |o| o[m - 1]);
        let inner = &space.sensors[m - 1][..];
        let with_assoc = problem.has_gain();
        let table = problem.sensor(inner_sensor);
        let ea = inner.iter().map(|&c| if with_assoc { table.gain[c as usize] } else { 0.0 }).collect();
        let cfg = problem.score();
        InnerSpace { problem, outer_sensors, inner_sensor, inner, lambda: 1.0, log: cfg.log_space(), ea, with_assoc }
    }

    /// The gains of the outer sensors.
    #[inline]
    fn prefix_assoc(&self, outer: &[u32]) -> f64 {
        if !self.with_assoc {
            return 0.0;
        }
        self.outer_sensors.iter().zip(outer).map(|(&j, &c)| self.problem.sensor(j).gain[c as usize]).sum::<f64>()
    }
}

/// The last step of a kernel's [`InnerKernel::fill`]: `out[k]` holds `r =
/// e^−shift E_all` of each inner candidate after `outer` (eq. 19), which
/// becomes the paper form's score, or in the log forms a value whose
/// logarithm plus the returned base is the score (one band of the
/// association terms, [`LogBands`]) or the score itself (several).
#[inline]
pub(super) fn finish(
    c: &InnerSpace<'_>,
    prior: &Prior,
    bands: Option<&blocks::LogBands>,
    outer: &[u32],
    out: &mut [f64],
) -> KernelValue {
    let ea0 = c.prefix_assoc(outer);
    let lam = c.lambda;
    match bands {
        None => {
            let scale = prior.shift.exp();
            for (o, &ea) in out.iter_mut().zip(&c.ea) {
                *o = scale * *o + lam * (ea0 + ea);
            }
            KernelValue::Score
        }
        Some(bands) if bands.members.len() == 1 => {
            for (o, &e) in out.iter_mut().zip(&bands.e) {
                *o *= e;
            }
            KernelValue::LnPlus(prior.shift + (lam * ea0 + bands.top()))
        }
        Some(bands) => {
            // The offer's score of each band (b + ln(den/num · e_k)).
            for ((o, &e), &r) in out.iter_mut().zip(&bands.e).zip(&bands.r) {
                *o = prior.shift + (lam * ea0 + r) + (*o * e).ln();
            }
            KernelValue::Score
        }
    }
}

/// Object counts with a fused, register-resident inner loop.
pub(super) const MAX_FUSED_OBJECTS: usize = 4;

/// Whether `Π_i det(I + W_i)` is sure to stay finite over every placement
/// (at most [`MAX_FUSED_OBJECTS`] objects, their gains' bounds summing under
/// 600 in the log), so that `E_all` may be one running fraction.
pub(in crate::backend::cpu) fn product_safe(problem: &Problem) -> bool {
    let n = problem.n_objects();
    n <= MAX_FUSED_OBJECTS && (0..n).map(|i| problem.ln_gain_upper_bound(i)).sum::<f64>() < 600.0
}

#[cfg(test)]
mod tests {
    use super::blocks::{max_of, min_of};
    use super::*;
    use crate::generate::{RandomSpec, random_scenario};
    use crate::scenario::ScoreForm;

    /// Asserts that [`offer`] of every inner candidate after `outer` (the
    /// space's first sensor; positions in the allowed lists, which the
    /// constrained form's may shorten) keeps exactly what scoring each by
    /// the kernel's decided arithmetic and filtering by `need` keeps: same
    /// entries, same f64 scores, ties at `need` included, at `need` −∞,
    /// exact ties with the best, the fourth and the 5 % quantile, and the
    /// median, for k = 1, 3, 40. Returns the cases checked.
    fn assert_offer_is_filter(
        kernel: &dyn InnerKernel,
        space: &SearchSpace,
        outer: u32,
        buf: &mut [f64],
        what: &str,
    ) -> usize {
        let len = space.sensors[1].len();
        let all: Vec<f64> = space.sensors[1].iter().map(|&c| kernel.score(&[outer, c])).collect();
        let mut sorted = all.clone();
        sorted.sort_by(|a, b| b.total_cmp(a));
        let mut checked = 0;
        for need in [f64::NEG_INFINITY, sorted[0], sorted[3.min(len - 1)], sorted[len / 20], sorted[len / 2]] {
            for top_k in [1, 3, 40] {
                let mut want = TopK::new(top_k);
                for (c, &v) in all.iter().enumerate() {
                    if v >= need {
                        want.offer(v, 5000 + c as u64);
                    }
                }
                let mut got = TopK::new(top_k);
                offer(kernel, &[outer], 5000, &mut got, need, &mut Hits::default(), buf, &mut Vec::new());
                assert_eq!(got.sorted(), want.sorted(), "{what}, need {need}, k {top_k}");
                checked += 1;
            }
        }
        checked
    }

    /// The division-free offer, with its block bounds, keeps exactly what
    /// scoring every candidate by the placement arithmetic and filtering by
    /// `need` keeps: same entries, same f64 scores, ties at `need` included,
    /// for 1–4 objects, the paper, log and constrained forms, several k and
    /// block sizes.
    #[test]
    fn division_free_offer_equals_divide_then_filter() {
        let seed = crate::generate::test_seed("division_free_offer_equals_divide_then_filter");
        let (mut checked, mut banded) = (0, 0);
        for objects in 1..=4 {
            for s_i in 0..12u64 {
                let form = [ScoreForm::Paper, ScoreForm::Log, ScoreForm::Constrained][(s_i % 3) as usize];
                let mut s = random_scenario(
                    seed.wrapping_add(s_i * 31 + objects as u64),
                    &RandomSpec { sensors: 2, objects, max_pitches: 2, form },
                );
                if form == ScoreForm::Log {
                    // Up to λ·E_a ranges of 10¹² (λ 10⁶, d_floor 10⁻⁶): many bands.
                    s.score.lambda = [1e-3, 1.0, 1e3, 1e6][(s_i / 3 % 4) as usize];
                    s.score.d_floor = [1e-3, 1e-6][(s_i / 3 % 2) as usize];
                }
                // The scenario's problem, and two radars' (entries of rank two,
                // SPEC 4) in the same form: 27 × 27 and 9 × 9 stations.
                let scenario = Problem::new(&s).unwrap();
                let radar = crate::placement::stations::radar_tables(seed ^ s_i, 2, objects, [27, 9][s_i as usize % 2])
                    .and_then(|t| {
                        let score = crate::placement::TableScore {
                            form,
                            lambda: s.score.lambda,
                            d_floor: s.score.d_floor,
                            ..*t.score()
                        };
                        t.with_score(score)
                    })
                    .and_then(Problem::from_tables)
                    .unwrap();
                assert!(radar.rank_two() && !scenario.rank_two());
                for p in [scenario, radar] {
                    let space = SearchSpace::full(&p);
                    let mut k = LemmaKernel::new(&p, &space, None);
                    // Blocks of the shipped size, of one, of a size that is not a
                    // multiple of the vector width, and of more than all candidates.
                    k.set_block_size([INNER_BLOCK, 1, 5, 4096][(s_i % 4) as usize]);
                    assert!(k.margin.is_some(), "{form:?}, λ {}: no division-free offer", s.score.lambda);
                    banded += k.bands.as_ref().is_some_and(|b| b.members.len() > 1) as usize;
                    let len = space.sensors[1].len();
                    let mut buf = vec![0.0; len];
                    let outers = space.sensors[0].len() as u32;
                    for outer in [0u32, (s_i as u32 * 97) % outers, outers - 1] {
                        let outer = [space.sensors[0][outer as usize % space.sensors[0].len()]];
                        let what = format!("{objects} objects, {form:?}");
                        checked += assert_offer_is_filter(&k, &space, outer[0], &mut buf, &what);
                    }
                }
            }
        }
        assert_eq!(checked, 2 * 4 * 12 * 3 * 5 * 3);
        assert!(banded >= 2, "only {banded} cases with several bands");
    }

    /// The reduced tables' kernels (the 3 × 3 mixed expansion of pan-tilt
    /// cameras, k = 3; the order-k pivots of Doppler radars, k = 4), with
    /// their block and prefix bounds, offer exactly what scoring every
    /// candidate by the placement arithmetic and filtering by `need` keeps:
    /// same entries, same f64 scores, ties at `need` included, for 1–5
    /// objects and the three forms.
    #[test]
    fn reduced_kernels_offer_what_divide_then_filter_keeps() {
        use crate::placement::stations::{doppler_tables, pan_tilt_tables};
        let seed = crate::generate::test_seed("reduced_kernels_offer_what_divide_then_filter_keeps");
        let mut checked = 0;
        for objects in 1..=5 {
            for (f, form) in [ScoreForm::Paper, ScoreForm::Log, ScoreForm::Constrained].into_iter().enumerate() {
                for (k, tables) in [
                    (3, pan_tilt_tables(seed ^ f as u64, 2, objects, 9)),
                    (4, doppler_tables(seed ^ f as u64, 2, objects, 9)),
                ] {
                    let t = tables.unwrap();
                    let t = t.clone().with_score(crate::placement::TableScore { form, ..*t.score() }).unwrap();
                    let p = Problem::from_tables(t).unwrap();
                    assert_eq!(p.dims(), k);
                    let space = SearchSpace::full(&p);
                    let kernel = wide_kernel(&p, &space, None);
                    let len = space.sensors[1].len();
                    let mut buf = vec![0.0; len];
                    let outers = &space.sensors[0];
                    for outer in [outers[0], outers[outers.len() / 2], outers[outers.len() - 1]] {
                        let best = space.sensors[1]
                            .iter()
                            .map(|&c| kernel.score(&[outer, c]))
                            .fold(f64::NEG_INFINITY, f64::max);
                        assert!(kernel.bound(&[outer]).is_none_or(|b| b >= best), "{k}: bound below the best");
                        let what = format!("seed {seed} k {k}, {objects} objects, {form:?}");
                        checked += assert_offer_is_filter(&*kernel, &space, outer, &mut buf, &what);
                    }
                }
            }
        }
        assert_eq!(checked, 5 * 3 * 2 * 3 * 5 * 3);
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
                let scenario = Problem::new(&s).unwrap();
                let radar = crate::placement::stations::radar_tables(seed, 2, objects, 13)
                    .and_then(Problem::from_tables)
                    .unwrap();
                for p in [scenario, radar] {
                    let space = SearchSpace::full(&p);
                    let k = LemmaKernel::new(&p, &space, None);
                    assert!(k.product_safe);
                    let len = space.sensors[1].len();
                    let (mut a, mut b) = (vec![0.0; len], vec![0.0; len]);
                    for outer in [0u32, 17, 124] {
                        let outer = [outer];
                        match (p.rank_two(), objects) {
                            (false, 1) => k.fused::<1, false>(&outer, &mut a),
                            (false, 2) => k.fused::<2, false>(&outer, &mut a),
                            (false, 3) => k.fused::<3, false>(&outer, &mut a),
                            (false, _) => k.fused::<4, false>(&outer, &mut a),
                            (true, 1) => k.fused::<1, true>(&outer, &mut a),
                            (true, 2) => k.fused::<2, true>(&outer, &mut a),
                            (true, 3) => k.fused::<3, true>(&outer, &mut a),
                            (true, _) => k.fused::<4, true>(&outer, &mut a),
                        }
                        k.general(&outer, &mut b);
                        for (q, (x, y)) in a.iter().zip(&b).enumerate() {
                            assert!((x - y).abs() <= 1e-13 * y.abs(), "{x} vs {y}");
                            // And both are the placement arithmetic's r (the score's
                            // e^-shift E_all), which the radar's rank two keeps.
                            let placement = [outer[0], space.sensors[1][q]];
                            let r = (k.arith.of(&p, &placement).ln_e_all - k.prior.shift).exp();
                            assert!((x - r).abs() <= 1e-12 * r.abs(), "{x} vs {r} at {placement:?}");
                        }
                    }
                }
            }
        }
    }
}
