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

use super::inner::Prior;
use super::tracking::lemma_scores;
use crate::error::Result;
use crate::progress::Progress;
use crate::tracking::problem::Problem;
use crate::tracking::score::Scores;
use crate::tracking::sweeps::Sweeps;
use crate::tracking::topk::TopK;

/// [`Sweeps`] on running sums (see the module docs).
pub(super) struct LemmaSweeps<'a> {
    problem: &'a Problem,
    prior: Prior,
    /// `e^shift`, the paper form's numerator.
    scale: f64,
    /// Log-space score (log and constrained forms).
    log: bool,
    placement: Vec<u32>,
    /// `Σ_j w_ij` of the held sensors, per object, in sensor order.
    white: Vec<[f64; 3]>,
    /// `Σ_j g_j(c_j)` and `Σ_j 1/D_j` of the held sensors, in sensor order.
    gain: f64,
    inv_d: f64,
    /// Per candidate of the sensor swept: `Σ_i weight_i / det(I + W_i)`.
    inv: Vec<f64>,
    evaluated: u64,
}

/// The value an empty f64 sum starts from (what `Iterator::sum` folds
/// from), so that the running sums add exactly as the batch score's do.
fn empty_sum() -> f64 {
    std::iter::empty::<f64>().sum()
}

impl<'a> LemmaSweeps<'a> {
    pub(super) fn new(problem: &'a Problem, placement: &[u32]) -> LemmaSweeps<'a> {
        let prior = Prior::new(problem);
        let mut s = LemmaSweeps {
            problem,
            scale: prior.shift.exp(),
            prior,
            log: problem.scenario().score.log_space(),
            placement: placement.to_vec(),
            white: vec![[0.0; 3]; problem.n_objects()],
            gain: empty_sum(),
            inv_d: empty_sum(),
            inv: Vec::new(),
            evaluated: 0,
        };
        s.resum();
        s
    }

    /// The sums of the held placement, from scratch in sensor order.
    fn resum(&mut self) {
        let p = self.problem;
        self.white.iter_mut().for_each(|w| *w = [0.0; 3]);
        (self.gain, self.inv_d) = (empty_sum(), empty_sum());
        for (j, &c) in self.placement.iter().enumerate() {
            add_sensor(p, j, c, &mut self.white, &mut self.gain, &mut self.inv_d);
        }
    }

    /// `Σ_i weight_i / det(I + W_i + w_i(c))` for candidate `c` of sensor
    /// `j` on top of the per-object sums `base`.
    #[inline]
    fn inv_with(&self, base: &[[f64; 3]], j: usize, c: u32) -> f64 {
        let mut inv = 0.0;
        for (i, (b, wt)) in base.iter().zip(&self.prior.weight).enumerate() {
            let e = self.problem.entry(j, c as usize, i).white;
            let w = [b[0] + e[0], b[1] + e[1], b[2] + e[2]];
            inv += wt / ((1.0 + w[0]) * (1.0 + w[2]) - w[1] * w[1]);
        }
        inv
    }

    /// The score of `inv` and a placement's gain (as the batch score forms it).
    #[inline]
    fn score(&self, inv: f64, gain: f64) -> f64 {
        if self.log { self.prior.shift - inv.ln() + gain } else { self.scale / inv + gain }
    }

    /// The full scores of `inv`, a gain and a `Σ 1/D_j`.
    fn scores(&self, inv: f64, gain: f64, inv_d: f64) -> Scores {
        let e_assoc = if self.problem.n_objects() > 1 { -inv_d } else { 0.0 };
        Scores { score: self.score(inv, gain), ln_e_all: self.prior.shift - inv.ln(), e_assoc }
    }
}

/// Adds sensor `j` at candidate `c` to the running sums.
#[inline]
fn add_sensor(p: &Problem, j: usize, c: u32, white: &mut [[f64; 3]], gain: &mut f64, inv_d: &mut f64) {
    for (i, w) in white.iter_mut().enumerate() {
        let e = p.entry(j, c as usize, i).white;
        *w = [w[0] + e[0], w[1] + e[1], w[2] + e[2]];
    }
    let table = p.sensor(j);
    *gain += table.gain[c as usize];
    *inv_d += table.inv_d[c as usize];
}

impl Sweeps for LemmaSweeps<'_> {
    fn placement(&self) -> &[u32] {
        &self.placement
    }

    fn extend(&mut self, top_k: usize, progress: &dyn Progress) -> Result<Vec<(u32, Scores)>> {
        let (p, j) = (self.problem, self.placement.len());
        let allowed = p.allowed(j);
        let table = p.sensor(j);
        let mut inv = std::mem::take(&mut self.inv);
        inv.clear();
        let mut top = TopK::new(top_k);
        for (pos, &c) in allowed.iter().enumerate() {
            let v = self.inv_with(&self.white, j, c);
            inv.push(v);
            top.offer(self.score(v, self.gain + table.gain[c as usize]), pos as u64);
        }
        let out = top
            .sorted()
            .iter()
            .map(|&(_, pos)| {
                let c = allowed[pos as usize];
                let s = self.scores(
                    inv[pos as usize],
                    self.gain + table.gain[c as usize],
                    self.inv_d + table.inv_d[c as usize],
                );
                (c, s)
            })
            .collect();
        self.inv = inv;
        self.evaluated += allowed.len() as u64;
        progress.advance(allowed.len() as u64);
        Ok(out)
    }

    fn push(&mut self, c: u32) {
        let j = self.placement.len();
        add_sensor(self.problem, j, c, &mut self.white, &mut self.gain, &mut self.inv_d);
        self.placement.push(c);
    }

    fn improve(&mut self, j: usize, current: f64, progress: &dyn Progress) -> Result<Option<(u32, Scores)>> {
        let p = self.problem;
        let (allowed, table, held) = (p.allowed(j), p.sensor(j), self.placement[j]);
        // The sums without sensor j (rounded: used to rank only).
        let others: Vec<[f64; 3]> = self
            .white
            .iter()
            .enumerate()
            .map(|(i, w)| {
                let e = p.entry(j, held as usize, i).white;
                [w[0] - e[0], w[1] - e[1], w[2] - e[2]]
            })
            .collect();
        let gain = self.gain - table.gain[held as usize];
        let rank = |c: u32| self.score(self.inv_with(&others, j, c), gain + table.gain[c as usize]);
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
        let exact = lemma_scores(p, &self.prior, &self.placement);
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
