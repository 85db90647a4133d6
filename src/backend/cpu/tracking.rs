//! The fast CPU backend: f64, multi-threaded (rayon), built on the stage-1
//! table of [`Problem`] so that a placement costs only additions and one
//! small determinant per object.
//!
//! Two kernels compute `ln det J_i` with `J_i = P_i⁻¹ + Σ_j A_ij` (eq. 23, 27):
//!
//! * [`Kernel::Lemma`] (default). A camera's information `A_ij` is rank one
//!   and lives in the position block, so with `P_pp = L Lᵀ` and
//!   `w_ij = Lᵀ ∂h/∂o / √R`, Sylvester's identity gives
//!   `det J_i = det P_i⁻¹ · det(I₂ + Σ_j w_ij w_ijᵀ)`.
//!   With every sensor but the innermost fixed to `M₀ = I₂ + Σ w wᵀ`, the
//!   matrix determinant lemma makes the innermost candidate's determinant
//!   `det M₀ + wᵀ adj(M₀) w`: three multiply-adds on the packed `w wᵀ`.
//!   A 3-D table's objects (SPEC 4 with k = 3, [`Problem::wide`]) take the
//!   same loop with the mixed expansion of `det(M₀ + W)` for 3 × 3
//!   matrices in place of the lemma (`inner::WideKernel`).
//! * [`Kernel::Factor`], the generic accumulate-and-factor path: add the
//!   packed 4×4 `A_ij` to the prior information and take a 4×4 Cholesky.
//!   It assumes nothing about rank; tests check the two against each other
//!   and against the faer reference.
//!
//! Exhaustive search streams: the placements are enumerated as a mixed-radix
//! number, the outer sensors in parallel chunks and the innermost sensor as a
//! vectorised loop; each thread keeps its own top-k, merged at the end.

use super::inner::{FactorKernel, Hits, InnerKernel, LemmaKernel, information, offer_decided, wide_kernel};
use super::placement::Arith;
use super::sweeps::LemmaSweeps;
use super::{Cpu, Kernel};
use crate::error::Result;
use crate::model::packed::Sym4;
use crate::progress::Progress;
use crate::tracking::problem::Problem;
use crate::tracking::score::{Scores, scores, with_gain};
use crate::tracking::scorer::{Backend, Batch, Best, Columns, Leaves, Ranked, SearchSpace, check_best_args};
use crate::tracking::sweeps::Sweeps;
use crate::tracking::topk::SharedMax;
use crate::tracking::topk::TopK;
use rayon::prelude::*;

/// Searches smaller than this run on the calling thread (thread hand-off
/// would cost more than the work).
const PARALLEL_MIN_PLACEMENTS: u64 = 1 << 16;
/// Outer prefixes per parallel work item.
const OUTER_CHUNK: u64 = 16;

/// Scores of one placement by accumulating packed 4×4 information (or a
/// reduced table's order-k sum) and factoring it (the generic path).
pub(super) fn factor_scores(problem: &Problem, placement: &[u32]) -> Scores {
    let n = problem.n_objects();
    // No allocation for the common small N.
    let mut stack = [0.0; 16];
    let mut heap = Vec::new();
    let ln_det = if n <= stack.len() {
        &mut stack[..n]
    } else {
        heap.resize(n, 0.0);
        &mut heap[..]
    };
    for (i, out) in ln_det.iter_mut().enumerate() {
        if problem.wide() {
            let size = problem.packed();
            let mut sum = [0.0; 21];
            let fixed = placement.iter().copied().enumerate();
            super::inner::wide_sum(problem, i, fixed, &mut sum[..size]);
            *out = super::inner::wide_ln_det(problem, i, &sum[..size]);
            continue;
        }
        let mut j_i = Sym4::from_matrix(&problem.objects()[i].info);
        for (j, &c) in placement.iter().enumerate() {
            j_i = j_i.add(&information(problem, j, c as usize, i));
        }
        // A valid prior makes J_i positive definite (SPEC 1.4).
        *out = j_i.ln_det().unwrap_or(f64::NEG_INFINITY);
    }
    let inv_d = placement.iter().enumerate().map(|(j, &c)| problem.sensor(j).inv_d[c as usize]);
    let s = scores(ln_det, inv_d, 0.0, problem.score());
    Scores { score: with_gain(s.ln_e_all, problem.gain_of(placement), problem.score()), ..s }
}

/// Scores every innermost candidate after the outer sensors `outer` and
/// offers to `top` those that can enter it and reach `floor` (a score every
/// placement worth keeping reaches; −∞ for none), decided by the kernel's
/// [`InnerKernel::score`]. `base_key` is the key of the first inner
/// candidate. Returns the candidates scored.
#[inline]
#[allow(clippy::too_many_arguments)]
fn offer_inner<K: InnerKernel + ?Sized>(
    kernel: &K,
    outer: &[u32],
    base_key: u64,
    top: &mut TopK,
    top_k: usize,
    floor: f64,
    scratch: &mut Scratch,
) -> u64 {
    let need = if top.len() < top_k { floor } else { top.threshold().max(floor) };
    offer_decided(kernel, outer, base_key, top, need, &mut scratch.hits, &mut scratch.buf, &mut scratch.kernel)
}

/// The reusable buffers of one thread's inner loops.
struct Scratch {
    /// One slot per inner candidate.
    buf: Vec<f64>,
    /// The kernel's own.
    kernel: Vec<f64>,
    hits: Hits,
    /// Placements scored so far ([`Best::scored`]).
    scored: u64,
}

impl Scratch {
    fn new(inner_len: usize) -> Scratch {
        Scratch { buf: vec![0.0; inner_len], kernel: Vec::new(), hits: Hits::default(), scored: 0 }
    }
}

/// The streaming exhaustive enumeration shared by both kernels: its top k,
/// and the placements it scored (each once: the seed's are not counted
/// again when their prefixes are visited).
fn enumerate<K: InnerKernel + ?Sized>(
    kernel: &K,
    space: &SearchSpace,
    top_k: usize,
    total: u64,
    progress: &dyn Progress,
) -> (TopK, u64) {
    if total < PARALLEL_MIN_PLACEMENTS {
        return enumerate_with(kernel, space, top_k, total, progress, SEED_SORT);
    }
    // The seed's and the enumeration's parallel parts from one entry into
    // the pool (from outside it, each would wait on a hand-off of its own).
    rayon::scope(|_| enumerate_with(kernel, space, top_k, total, progress, SEED_SORT))
}

/// [`enumerate`], visiting the prefixes highest bound first when there are
/// at most `seed_sort` of them (tests force either order).
fn enumerate_with<K: InnerKernel + ?Sized>(
    kernel: &K,
    space: &SearchSpace,
    top_k: usize,
    total: u64,
    progress: &dyn Progress,
    seed_sort: u64,
) -> (TopK, u64) {
    let m = space.sensors.len();
    let inner_len = space.sensors[m - 1].len();
    let outer_space = SearchSpace { sensors: space.sensors[..m - 1].to_vec() };
    let n_outer = total / inner_len as u64;
    let seed = seed(kernel, &outer_space, n_outer, inner_len, top_k, seed_sort);
    // Any thread's k-th best is a floor for every thread (the global k-th
    // best is at least it).
    let shared = SharedMax::new(seed.floor);
    // The prefixes to visit: the seed's order, or all of them.
    let n_visit = seed.order.as_ref().map_or(n_outer, |o| o.len() as u64);
    // (What the seed's order leaves out is done with.)
    progress.advance((n_outer - n_visit) * inner_len as u64);
    let run = |range: std::ops::Range<u64>, top: &mut TopK, scratch: &mut Scratch| {
        let mut outer = vec![0u32; m - 1];
        for pos in range {
            let okey = seed.order.as_ref().map_or(pos, |o| o[pos as usize]);
            if let Some(bounds) = &seed.bounds {
                let floor = shared.get();
                let need = if top.len() < top_k { floor } else { top.threshold().max(floor) };
                if bounds[okey as usize] < need {
                    // In the seed's order every later bound is lower still
                    // (and `need` only rises).
                    if seed.order.is_some() {
                        break;
                    }
                    continue;
                }
            }
            outer_space.decode_into(okey, &mut outer);
            let scored = offer_inner(kernel, &outer, okey * inner_len as u64, top, top_k, shared.get(), scratch);
            if !seed.seeded.contains(&okey) {
                scratch.scored += scored;
            }
            if top.len() == top_k {
                shared.raise(top.threshold());
            }
        }
    };
    let fresh = || (TopK::new(top_k), Scratch::new(inner_len));
    if total < PARALLEL_MIN_PLACEMENTS {
        let (mut top, mut scratch) = fresh();
        run(0..n_visit, &mut top, &mut scratch);
        progress.advance(n_visit * inner_len as u64);
        return (top, seed.scored + scratch.scored);
    }
    let chunks = n_visit.div_ceil(OUTER_CHUNK);
    let (top, scored) = (0..chunks)
        .into_par_iter()
        .fold(fresh, |(mut top, mut scratch), ch| {
            let lo = ch * OUTER_CHUNK;
            let hi = (lo + OUTER_CHUNK).min(n_visit);
            run(lo..hi, &mut top, &mut scratch);
            progress.advance((hi - lo) * inner_len as u64);
            (top, scratch)
        })
        .map(|(top, scratch)| (top, scratch.scored))
        .reduce(|| (TopK::new(top_k), 0), |(a, x), (b, y)| (a.merge(b), x + y));
    (top, seed.scored + scored)
}

/// Prefixes whose bounds [`seed`] computes at most.
const SEED_SCAN: u64 = 1 << 20;
/// Prefixes [`seed`] sorts by their bound at most.
const SEED_SORT: u64 = 1 << 14;
/// Prefixes [`seed`] scores.
const SEED_PREFIXES: usize = 4;

/// Where [`enumerate`] starts (with at most [`SEED_SORT`] prefixes sorted).
struct Seed {
    /// The k-th best score over the [`SEED_PREFIXES`] prefixes with the
    /// highest bounds, so that the division-free offer and its block bounds
    /// have a high `need` from the first prefix on. Every one of the true
    /// top k scores at least the k-th best of any k placements, so the
    /// enumeration under this floor still finds them all (ties at it
    /// included: the offer keeps `score ≥ need`). −∞ with fewer than `k`
    /// placements among the seeds.
    floor: f64,
    /// With at most [`SEED_SORT`] prefixes, those to visit and their order:
    /// the prefixes whose bound reaches `floor`, highest bound first, so
    /// that the threshold rises early and the rest fail their bounds (and
    /// the walk stops at the first that does). The keys stay the prefixes'
    /// own, so the result does not depend on the order.
    order: Option<Vec<u64>>,
    /// Every prefix's [`InnerKernel::bound`], by prefix key: a prefix whose
    /// bound is below `need` is skipped before its inner loop is set up.
    bounds: Option<Vec<f64>>,
    /// The prefixes the seed scored, and the placements it scored.
    seeded: Vec<u64>,
    scored: u64,
}

/// The [`Seed`] of an enumeration, from every prefix's
/// [`InnerKernel::bound`] when the kernel has one and there are
/// `2..=`[`SEED_SCAN`] prefixes (else none: floor −∞, natural order).
fn seed<K: InnerKernel + ?Sized>(
    kernel: &K,
    outer_space: &SearchSpace,
    n_outer: u64,
    inner_len: usize,
    top_k: usize,
    seed_sort: u64,
) -> Seed {
    let none = Seed { floor: f64::NEG_INFINITY, order: None, bounds: None, seeded: Vec::new(), scored: 0 };
    if !(2..=SEED_SCAN).contains(&n_outer) {
        return none;
    }
    let m = outer_space.sensors.len();
    // The offer's blocks are built beside the bounds (which need only the
    // box of all candidates).
    let ((), bounds) = rayon::join(
        || kernel.warm(),
        || -> Option<Vec<f64>> {
            (0..n_outer as usize)
                .into_par_iter()
                .with_min_len(1024)
                .map_init(
                    || vec![0u32; m],
                    |outer, okey| {
                        outer_space.decode_into(okey as u64, outer);
                        kernel.bound(outer)
                    },
                )
                .collect()
        },
    );
    let Some(bounds) = bounds else { return none };
    let mut keyed: Vec<(f64, u64)> = bounds.iter().zip(0..).map(|(&b, k)| (b, k)).collect();
    let by_bound = |a: &(f64, u64), b: &(f64, u64)| b.0.total_cmp(&a.0);
    let s = SEED_PREFIXES.min(keyed.len());
    keyed.select_nth_unstable_by(s - 1, by_bound);
    let (mut top, mut scratch, mut outer) = (TopK::new(top_k), Scratch::new(inner_len), vec![0u32; m]);
    let seeded: Vec<u64> = keyed[..s].iter().map(|&(_, okey)| okey).collect();
    let mut scored = 0;
    for &okey in &seeded {
        outer_space.decode_into(okey, &mut outer);
        scored +=
            offer_inner(kernel, &outer, okey * inner_len as u64, &mut top, top_k, f64::NEG_INFINITY, &mut scratch);
    }
    let floor = if top.len() < top_k { f64::NEG_INFINITY } else { top.threshold() };
    // Only a prefix whose bound reaches the floor can hold a placement the
    // enumeration keeps: those are sorted (typically under half of them).
    let order = (n_outer <= seed_sort).then(|| {
        keyed.retain(|&(b, _)| b >= floor);
        keyed.sort_unstable_by(by_bound);
        keyed.into_iter().map(|(_, k)| k).collect()
    });
    Seed { floor, order, bounds: Some(bounds), seeded, scored }
}

/// The cpu backend's [`Leaves`]: the lemma kernel's loop over the last
/// sensor, in f64.
pub struct CpuLeaves<'a> {
    kernel: Box<dyn InnerKernel + 'a>,
    space: SearchSpace,
    top_k: usize,
}

impl<'a> CpuLeaves<'a> {
    /// The last sensor's loop over all its candidates.
    pub fn new(problem: &'a Problem, space: &'a SearchSpace, top_k: usize) -> CpuLeaves<'a> {
        let kernel: Box<dyn InnerKernel + 'a> = if problem.wide() {
            wide_kernel(problem, space, None)
        } else {
            Box::new(LemmaKernel::new(problem, space, None))
        };
        CpuLeaves { kernel, space: space.clone(), top_k }
    }
}

impl Leaves for CpuLeaves<'_> {
    fn len(&self) -> usize {
        self.kernel.space().inner.len()
    }

    fn offer(&self, outer: &[u32], outer_key: u64, top: &mut TopK, floor: f64, buf: &mut Vec<f64>) -> u64 {
        buf.resize(self.len(), 0.0);
        let key = outer_key * self.len() as u64;
        let need = if top.len() < self.top_k { floor } else { top.threshold().max(floor) };
        offer_decided(&*self.kernel, outer, key, top, need, &mut Hits::default(), buf, &mut Vec::new())
    }

    fn ranked(&self, top: &TopK) -> Vec<Ranked> {
        ranked(&self.space, top, Cpu::default().scorer(self.kernel.space().problem))
    }
}

/// The one sensor of `space` with several candidates, when every other has
/// exactly one and it is not the last (then a key is its candidate's position).
fn single_free_inner(space: &SearchSpace) -> Option<usize> {
    let m = space.sensors.len();
    let mut free = (0..m).filter(|&j| space.sensors[j].len() > 1);
    match (free.next(), free.next()) {
        (Some(j), None) if j + 1 < m => Some(j),
        _ => None,
    }
}

/// Decodes and rescores the keys of `top`.
fn ranked(space: &SearchSpace, top: &TopK, score: impl Fn(&[u32]) -> Scores) -> Vec<Ranked> {
    top.sorted()
        .iter()
        .map(|&(_, key)| {
            let placement = space.decode(key);
            Ranked { scores: score(&placement), placement }
        })
        .collect()
}

impl Cpu {
    /// A CPU backend with the given kernel.
    pub fn with_kernel(kernel: Kernel) -> Cpu {
        Cpu { kernel }
    }

    /// The f64 scores of one placement with the chosen kernel.
    pub fn score(&self, problem: &Problem, placement: &[u32]) -> Scores {
        match self.kernel {
            Kernel::Lemma => Arith::new(problem).of(problem, placement),
            Kernel::Factor => factor_scores(problem, placement),
        }
    }

    fn scorer<'a>(&self, problem: &'a Problem) -> impl Fn(&[u32]) -> Scores + Sync + 'a {
        let kernel = self.kernel;
        let arith = Arith::new(problem);
        move |placement| match kernel {
            Kernel::Lemma => arith.of(problem, placement),
            Kernel::Factor => factor_scores(problem, placement),
        }
    }
}

impl Backend for Cpu {
    fn name(&self) -> &'static str {
        "cpu"
    }

    fn describe(&self) -> String {
        let kernel = match self.kernel {
            Kernel::Lemma => "determinant lemma",
            Kernel::Factor => "4×4 Cholesky",
        };
        format!("cpu (f64, {kernel}, {} threads)", rayon::current_num_threads())
    }

    fn score_batch(&self, problem: &Problem, batch: Batch<'_>) -> Result<Vec<Scores>> {
        if self.kernel == Kernel::Lemma {
            return super::batch::scores(problem, batch);
        }
        batch.validate(problem)?;
        let score = self.scorer(problem);
        Ok((0..batch.len()).into_par_iter().with_min_len(4096).map(|k| score(batch.get(k))).collect())
    }

    fn score_into(&self, problem: &Problem, batch: Batch<'_>, mut out: Columns<'_>) -> Result<()> {
        if self.kernel == Kernel::Lemma {
            return super::batch::score_into(problem, batch, out);
        }
        out.check(batch.len())?;
        out.fill(&self.score_batch(problem, batch)?);
        Ok(())
    }

    fn best(&self, problem: &Problem, space: &SearchSpace, top_k: usize, progress: &dyn Progress) -> Result<Best> {
        let total = check_best_args(problem, space, top_k)?;
        if let Some(j) = single_free_inner(space).filter(|_| self.kernel == Kernel::Lemma) {
            // One free sensor that is not the innermost (coordinate ascent):
            // make it the inner loop. With every other sensor fixed, the keys
            // of both orders are the free candidate's position.
            let m = space.sensors.len();
            let order: Vec<usize> = (0..m).filter(|&l| l != j).chain(std::iter::once(j)).collect();
            let permuted = SearchSpace { sensors: order.iter().map(|&l| space.sensors[l].clone()).collect() };
            let (top, scored) = if problem.wide() {
                enumerate(&*wide_kernel(problem, &permuted, Some(&order)), &permuted, top_k, total, progress)
            } else {
                enumerate(&LemmaKernel::new(problem, &permuted, Some(&order)), &permuted, top_k, total, progress)
            };
            return Ok(Best { ranked: ranked(space, &top, self.scorer(problem)), evaluated: total, scored });
        }
        let (top, scored) = match self.kernel {
            Kernel::Lemma if problem.wide() => {
                enumerate(&*wide_kernel(problem, space, None), space, top_k, total, progress)
            }
            Kernel::Lemma => enumerate(&LemmaKernel::new(problem, space, None), space, top_k, total, progress),
            Kernel::Factor => enumerate(&FactorKernel::new(problem, space), space, top_k, total, progress),
        };
        Ok(Best { ranked: ranked(space, &top, self.scorer(problem)), evaluated: total, scored })
    }

    fn leaves<'a>(&'a self, problem: &'a Problem, space: &'a SearchSpace, top_k: usize) -> Box<dyn Leaves + 'a> {
        Box::new(CpuLeaves::new(problem, space, top_k))
    }

    fn bounds_blocks(&self) -> bool {
        self.kernel == Kernel::Lemma
    }

    fn sweeps<'a>(&'a self, problem: &'a Problem, placement: &[u32]) -> Option<Box<dyn Sweeps + 'a>> {
        (self.kernel == Kernel::Lemma).then(|| lemma_sweeps(problem, placement))
    }
}

/// The lemma kernel's [`Sweeps`] (greedy stages on running sums), which the
/// gpu backend lends past its own stages' size.
pub fn lemma_sweeps<'a>(problem: &'a Problem, placement: &[u32]) -> Box<dyn Sweeps + 'a> {
    match problem.packed() {
        3 => Box::new(LemmaSweeps::<3>::new(problem, placement)),
        6 => Box::new(LemmaSweeps::<6>::new(problem, placement)),
        10 => Box::new(LemmaSweeps::<10>::new(problem, placement)),
        15 => Box::new(LemmaSweeps::<15>::new(problem, placement)),
        _ => Box::new(LemmaSweeps::<21>::new(problem, placement)),
    }
}

#[cfg(test)]
mod tests {
    use super::super::inner::INNER_BLOCK;
    use super::*;
    use crate::generate::{RandomSpec, random_scenario, test_seed};
    use crate::progress::NoProgress;
    use crate::scenario::ScoreForm;

    /// The enumeration with its seeded floor, its shared floor, its prefix
    /// bounds and its block bounds, in the natural and the sorted prefix
    /// order and with blocks of 32 and of 3, keeps exactly the top-k of
    /// scoring every placement by the placement arithmetic (batch
    /// scoring's): the same keys and the same f64 scores, ties included.
    /// Two and three sensors, 1–4 objects, the three forms, k = 1, 3, 17.
    #[test]
    fn bounded_enumeration_keeps_the_exact_top_k() {
        let seed = test_seed("bounded_enumeration_keeps_the_exact_top_k");
        let mut checked = 0;
        for t in 0..32u64 {
            let form = [ScoreForm::Paper, ScoreForm::Log, ScoreForm::Constrained, ScoreForm::Log][(t % 4) as usize];
            let spec =
                RandomSpec { sensors: 2 + (t % 2) as usize, objects: 1 + (t / 2 % 4) as usize, max_pitches: 2, form };
            let mut s = random_scenario(seed.wrapping_add(t * 7919), &spec);
            if t % 4 == 3 {
                // The log form's bands: λ·E_a ranges up to 10¹².
                s.score.lambda = [1.0, 1e3, 1e6][(t / 4 % 3) as usize];
                s.score.d_floor = [1e-3, 1e-6][(t / 4 % 2) as usize];
            }
            let p = Problem::new(&s).unwrap();
            let space = SearchSpace::full(&p);
            let total = check_best_args(&p, &space, 1).unwrap();
            let m = space.sensors.len();
            let plain = LemmaKernel::new(&p, &space, None);
            for top_k in [1, 3, 17] {
                let mut want = TopK::new(top_k);
                let mut placement = vec![0u32; m];
                for key in 0..total {
                    space.decode_into(key, &mut placement);
                    want.offer(plain.score(&placement), key);
                }
                for (block, sort) in [(INNER_BLOCK, 0), (INNER_BLOCK, u64::MAX), (3, u64::MAX), (3, 0)] {
                    let kernel = LemmaKernel::with_block_size(&p, &space, block);
                    let (got, scored) = enumerate_with(&kernel, &space, top_k, total, &NoProgress, sort);
                    assert!(scored <= total, "{scored} of {total} scored");
                    assert_eq!(
                        got.sorted(),
                        want.sorted(),
                        "{form:?}, {} sensors, k {top_k}, blocks {block}, sort {sort}",
                        m
                    );
                    checked += 1;
                }
            }
        }
        assert_eq!(checked, 32 * 3 * 4);
    }
}
