//! The cpu backend's [`Sweeps`] (greedy stages and coordinate-ascent moves,
//! eq. 24–31) on running sums of the held sensors, so that a stage costs
//! its candidates only and greedy search is linear in the sensors.
//!
//! The held placement's per-object whitened sums `Σ_j w_ij` (eq. 23 in the
//! whitened 2×2 form of [`super::tracking`]), its gains and its `Σ 1/D_j`
//! are kept in sensor order, the order in which the batch score adds them:
//! a greedy stage's score of candidate `c` is the held sums plus `c`'s
//! terms, the same additions in the same order, so every stage score is
//! the batch score of its placement to the bit.
//!
//! A move of sensor `j` inside the placement takes `j`'s terms out of the
//! sums to rank its candidates; the subtraction rounds differently from a
//! sum without `j`, so the best candidate found that way is rescored from
//! scratch (one pass over the sensors) and accepted only when that f64
//! score beats the held one, as [`crate::tracking::sweeps::SpaceSweeps`]
//! accepts its backend's rescored best. Candidates that tie the held one
//! in the ranking are not rescored, so a sweep costs `O(K)` per sensor
//! and one pass per proposed move.

use super::placement::{Arith, add_row, empty_sum};
use crate::error::Result;
use crate::progress::Progress;
use crate::tracking::problem::Problem;
use crate::tracking::score::Scores;
use crate::tracking::stage1::SensorTable;
use crate::tracking::sweeps::Sweeps;
use crate::tracking::topk::TopK;

/// [`Sweeps`] on running sums (see the module docs), `P` packed values per
/// object: 3 (the 2 × 2 `w wᵀ`), or a reduced table's `k (k + 1) / 2`
/// ([`Problem::wide`]).
pub(super) struct LemmaSweeps<'a, const P: usize> {
    problem: &'a Problem,
    arith: Arith,
    placement: Vec<u32>,
    /// `Σ_j w_ij` of the held sensors, per object, in sensor order.
    white: Vec<[f64; P]>,
    /// `Σ_j g_j(c_j)` and `Σ_j 1/D_j` of the held sensors, in sensor order.
    gain: f64,
    inv_d: f64,
    /// Per candidate of the sensor swept: `r` ([`super::placement`]), and scratch.
    r: Vec<f64>,
    num: Vec<f64>,
    evaluated: u64,
}

impl<'a, const P: usize> LemmaSweeps<'a, P> {
    pub(super) fn new(problem: &'a Problem, placement: &[u32]) -> LemmaSweeps<'a, P> {
        let mut s = LemmaSweeps {
            problem,
            arith: Arith::new(problem),
            placement: placement.to_vec(),
            white: vec![[0.0; P]; problem.n_objects()],
            gain: empty_sum(),
            inv_d: empty_sum(),
            r: Vec::new(),
            num: Vec::new(),
            evaluated: 0,
        };
        s.resum();
        s
    }

    /// The sums of the held placement, from scratch in sensor order.
    fn resum(&mut self) {
        let p = self.problem;
        self.white.iter_mut().for_each(|w| *w = [0.0; P]);
        (self.gain, self.inv_d) = (empty_sum(), empty_sum());
        for (j, &c) in self.placement.iter().enumerate() {
            add_row(p.sensor(j).row(c as usize), &mut self.white, &mut self.gain, &mut self.inv_d);
        }
    }

    /// `r` of candidate `c` of sensor `j` on top of the per-object sums `base`.
    #[inline]
    fn r_with(&self, base: &[[f64; P]], j: usize, c: u32) -> f64 {
        r_of(&self.arith, base, self.problem.sensor(j).row(c as usize))
    }
}

/// `r` of `base_i + w_i` with `w_i` the objects' terms of one stage-1 row
/// (the batch score's additions: each sum, then the objects in order).
#[inline(always)]
fn r_of<const P: usize>(arith: &Arith, base: &[[f64; P]], row: &[f64]) -> f64 {
    arith.ratio(base.len(), |i| {
        let (b, e) = (&base[i], &row[2 + P * i..2 + P * (i + 1)]);
        let sum: [f64; P] = std::array::from_fn(|t| b[t] + e[t]);
        Arith::det_of::<P>(&sum)
    })
}

/// [`r_of`] of every allowed candidate of a stage into `r`. With every
/// candidate allowed, object by object over the structure-of-arrays table
/// (`white_soa`, contiguous: the divisions vectorise), each candidate's
/// fraction (or sum) still taken over the objects in order; otherwise row by
/// row. Dispatched at run time for AVX-512, AVX2 + FMA or the baseline.
#[multiversion::multiversion(targets(
    "x86_64+avx+avx2+avx512f+avx512vl+avx512dq+avx512bw+avx512cd+fma+bmi1+bmi2+lzcnt+popcnt",
    "x86_64+avx+avx2+fma+bmi1+bmi2+lzcnt+popcnt"
))]
fn stage_r<const P: usize>(
    arith: &Arith,
    base: &[[f64; P]],
    table: &SensorTable,
    allowed: &[u32],
    r: &mut Vec<f64>,
    num: &mut Vec<f64>,
) {
    let k = table.candidates.len();
    r.clear();
    if allowed.len() != k || P != 3 {
        r.extend(allowed.iter().map(|&c| r_of(arith, base, table.row(c as usize))));
        return;
    }
    // (Sorted and distinct, so the identity.)
    r.resize(k, 0.0);
    num.resize(k, 0.0);
    let col = |i: usize, t: usize| &table.white_soa[(i * 3 + t) * k..(i * 3 + t + 1) * k];
    let d = |i: usize, q: usize| {
        let b = &base[i];
        Arith::det_of::<3>(&[b[0] + col(i, 0)[q], b[1] + col(i, 1)[q], b[2] + col(i, 2)[q]])
    };
    arith.ratio_lanes(base.len(), d, r, num);
}

impl<const P: usize> Sweeps for LemmaSweeps<'_, P> {
    fn placement(&self) -> &[u32] {
        &self.placement
    }

    fn extend(&mut self, top_k: usize, progress: &dyn Progress) -> Result<Vec<(u32, Scores)>> {
        let (p, j) = (self.problem, self.placement.len());
        let allowed = p.allowed(j);
        let table = p.sensor(j);
        let (mut r, mut num) = (std::mem::take(&mut self.r), std::mem::take(&mut self.num));
        stage_r(&self.arith, &self.white, table, allowed, &mut r, &mut num);
        // The stage's scores in one pass (`num` is free again), then the
        // top-k offered only what reaches its threshold: a compare per
        // candidate, where offering each one kept the score's round trip
        // through the list in the loop's dependency chain.
        num.clear();
        num.extend(allowed.iter().zip(&r).map(|(&c, &v)| self.arith.score(v, self.gain + table.gain[c as usize])));
        let mut top = TopK::new(top_k);
        let mut floor = top.threshold();
        for (pos, &s) in num.iter().enumerate() {
            // (NaN fails the test, and the list would refuse it.)
            if s >= floor {
                top.offer(s, pos as u64);
                floor = top.threshold();
            }
        }
        let out = top
            .sorted()
            .iter()
            .map(|&(_, pos)| {
                let c = allowed[pos as usize] as usize;
                (c as u32, self.arith.scores(r[pos as usize], self.gain + table.gain[c], self.inv_d + table.inv_d[c]))
            })
            .collect();
        (self.r, self.num) = (r, num);
        self.evaluated += allowed.len() as u64;
        progress.advance(allowed.len() as u64);
        Ok(out)
    }

    fn push(&mut self, c: u32) {
        let j = self.placement.len();
        add_row(self.problem.sensor(j).row(c as usize), &mut self.white, &mut self.gain, &mut self.inv_d);
        self.placement.push(c);
    }

    fn improve(&mut self, j: usize, current: f64, progress: &dyn Progress) -> Result<Option<(u32, Scores)>> {
        let p = self.problem;
        let (allowed, table, held) = (p.allowed(j), p.sensor(j), self.placement[j]);
        // The sums without sensor j (rounded: used to rank only).
        let row = table.row(held as usize);
        let others: Vec<[f64; P]> =
            self.white.iter().enumerate().map(|(i, w)| std::array::from_fn(|t| w[t] - row[2 + P * i + t])).collect();
        let gain = self.gain - table.gain[held as usize];
        let rank = |c: u32| self.arith.score(self.r_with(&others, j, c), gain + table.gain[c as usize]);
        let mut best: Option<(f64, u32)> = None;
        for &c in allowed {
            let s = rank(c);
            if !s.is_nan() && best.is_none_or(|(b, _)| s > b) {
                best = Some((s, c));
            }
        }
        let proposed = best.filter(|&(s, c)| c != held && s > rank(held));
        self.evaluated += allowed.len() as u64;
        progress.advance(allowed.len() as u64);
        let Some((_, c)) = proposed else { return Ok(None) };
        self.placement[j] = c;
        let exact = self.arith.of(p, &self.placement);
        self.placement[j] = held;
        Ok((exact.score > current).then_some((c, exact)))
    }

    fn set(&mut self, j: usize, c: u32) {
        self.placement[j] = c;
        self.resum();
    }

    fn evaluated(&self) -> u64 {
        self.evaluated
    }
}
