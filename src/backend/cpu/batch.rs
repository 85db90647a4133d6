//! The cpu backend's batch scoring (SPEC 1.4): each placement gathered from
//! the stage-1 rows ([`crate::tracking::stage1::SensorTable::rows`], one
//! cache line per candidate up to two objects), the object count a
//! compile-time constant up to four, blocks of placements in parallel, and
//! only the columns asked for written (the paper form's score needs no
//! logarithm; `ln E_all` is taken only when asked for or in the log forms).
//!
//! The arithmetic is [`super::placement`]'s, the searches' rescoring: a
//! batch score is the score a search reports for the same placement, to the
//! bit. The indices are range-checked in the same pass.

use super::placement::Arith;
use crate::error::{Error, Result};
use crate::tracking::problem::Problem;
use crate::tracking::score::Scores;
use crate::tracking::scorer::{Batch, Columns};
use crate::tracking::stage1::row_stride;
use rayon::prelude::*;

/// Placements per parallel block: large enough that a block's hand-off
/// (about a microsecond) is noise, small enough that two threads balance.
const BLOCK: usize = 8192;

/// What a block of placements needs: each sensor's rows and the arithmetic.
struct Gather<'a> {
    rows: Vec<&'a [f64]>,
    arith: Arith,
}

/// Where a block of placements' scores go: columns, or [`Scores`].
pub(super) trait Sink: Send {
    /// Placements in the block.
    fn len(&self) -> usize;
    /// The values of placements `base..base + r.len()` from their `r`,
    /// `Σ_j g_j` and `Σ_j 1/D_j` (one slice each, lane by lane): each
    /// column asked for in a loop of its own, so that it vectorises.
    fn put_lanes(&mut self, base: usize, a: &Arith, r: &[f64], gain: &[f64], inv_d: &[f64]);
}

impl Sink for Columns<'_> {
    fn len(&self) -> usize {
        self.score.len()
    }
    #[inline(always)]
    fn put_lanes(&mut self, base: usize, a: &Arith, r: &[f64], gain: &[f64], inv_d: &[f64]) {
        let score = &mut self.score[base..base + r.len()];
        for ((s, &r), &g) in score.iter_mut().zip(r).zip(gain) {
            *s = a.score(r, g);
        }
        if let Some(c) = self.ln_e_all.as_deref_mut() {
            c[base..base + r.len()].iter_mut().zip(r).for_each(|(l, &r)| *l = a.ln_e_all(r));
        }
        if let Some(c) = self.e_assoc.as_deref_mut() {
            c[base..base + r.len()].iter_mut().zip(inv_d).for_each(|(e, &v)| *e = a.e_assoc(v));
        }
    }
}

impl Sink for &mut [Scores] {
    fn len(&self) -> usize {
        <[Scores]>::len(self)
    }
    #[inline(always)]
    fn put_lanes(&mut self, base: usize, a: &Arith, r: &[f64], gain: &[f64], inv_d: &[f64]) {
        for (q, out) in self[base..base + r.len()].iter_mut().enumerate() {
            *out = a.scores(r[q], gain[q], inv_d[q]);
        }
    }
}

/// Placements gathered before their fractions are taken together.
const LANES: usize = 64;

/// The sum of a placement's rows (`rows[j]`'s row of candidate
/// `placement[j]`, each `stride` values) into `acc`, a whole row at a time
/// in sensor order (vectorised across the row): the sums of
/// [`super::placement::add_row`], whose `empty_sum` start plus the first
/// row is the first row (its `w` sums, started from `+0`, can differ only
/// in the sign of a zero, which no `d_i` sees). `None` when an index is
/// out of range.
#[inline(always)]
fn sum_rows(rows: &[&[f64]], placement: &[u32], stride: usize, acc: &mut [f64]) -> Option<()> {
    let row = |j: usize| {
        let c = placement[j] as usize;
        rows[j].get(c * stride..(c + 1) * stride)
    };
    acc.copy_from_slice(row(0)?);
    for j in 1..placement.len() {
        for (a, &v) in acc.iter_mut().zip(row(j)?) {
            *a += v;
        }
    }
    Some(())
}

/// Scores placements `first..first + out.len()` of `batch` into `out`;
/// the first placement out of range, if any (`Err(k)`, `k` in the batch).
/// `N` objects and `W` sensors per placement are compile-time constants
/// where they are not 0 (0: the problem's, at run time). Per run of
/// [`LANES`] placements: each placement's row sums ([`sum_rows`], on the
/// stack) and at once its fraction ([`Arith::ratio_as`], its form decided
/// here once per block), so the sums never leave the registers and cache
/// line they were made in (15–20 % faster on Zen 2 than gathering every term
/// into columns first and taking the fractions of a run together, measured
/// side by side); then the columns asked for ([`Sink::put_lanes`]).
#[inline(always)]
fn block<const N: usize, const W: usize, S: Sink>(
    g: &Gather<'_>,
    batch: Batch<'_>,
    first: usize,
    out: S,
) -> std::result::Result<(), usize> {
    match (g.arith.fused, g.arith.packed) {
        (true, 3) => block_as::<N, W, true, 3, S>(g, batch, first, out),
        (false, 3) => block_as::<N, W, false, 3, S>(g, batch, first, out),
        (true, 6) => block_as::<N, W, true, 6, S>(g, batch, first, out),
        (false, 6) => block_as::<N, W, false, 6, S>(g, batch, first, out),
        _ => unreachable!("tables of k > 3 dimensions are scored by `ordered`"),
    }
}

/// [`block`] of a table reduced to `k > 3` dimensions (`P` of 10, 15 or
/// 21 packed values per object), its object and sensor counts at run time.
fn ordered<S: Sink>(g: &Gather<'_>, batch: Batch<'_>, first: usize, out: S) -> std::result::Result<(), usize> {
    match (g.arith.fused, g.arith.packed) {
        (true, 10) => block_as::<0, 0, true, 10, S>(g, batch, first, out),
        (false, 10) => block_as::<0, 0, false, 10, S>(g, batch, first, out),
        (true, 15) => block_as::<0, 0, true, 15, S>(g, batch, first, out),
        (false, 15) => block_as::<0, 0, false, 15, S>(g, batch, first, out),
        (true, _) => block_as::<0, 0, true, 21, S>(g, batch, first, out),
        (false, _) => block_as::<0, 0, false, 21, S>(g, batch, first, out),
    }
}

/// [`block`] with the fraction's form ([`Arith::ratio_as`]) and the packed
/// values per object (`P`: 3, or a reduced table's `k (k + 1) / 2`)
/// decided outside its loop.
#[inline(always)]
fn block_as<const N: usize, const W: usize, const FUSED: bool, const P: usize, S: Sink>(
    g: &Gather<'_>,
    batch: Batch<'_>,
    first: usize,
    mut out: S,
) -> std::result::Result<(), usize> {
    let n = if N > 0 { N } else { g.arith.weight.len() };
    let width = if W > 0 { W } else { batch.width };
    let stride = row_stride(n, P);
    let (mut r, mut gain, mut inv_d) = ([0.0; LANES], [0.0; LANES], [0.0; LANES]);
    // A placement's row sum: on the stack up to four objects.
    let mut acc_stack = [0.0; 32];
    let mut acc_heap = vec![0.0; if N > 0 && N <= 4 { 0 } else { stride }];
    let (a, len) = (&g.arith, out.len());
    for base in (0..len).step_by(LANES) {
        let lanes = LANES.min(len - base);
        for q in 0..lanes {
            let k = first + base + q;
            let acc: &mut [f64] = if N > 0 && N <= 4 { &mut acc_stack[..stride] } else { &mut acc_heap };
            sum_rows(&g.rows, &batch.indices[k * width..(k + 1) * width], stride, acc).ok_or(k)?;
            r[q] = a.ratio_as::<FUSED>(n, |i| Arith::det_of::<P>(&acc[2 + P * i..2 + P * (i + 1)]));
            (gain[q], inv_d[q]) = (acc[0], acc[1]);
        }
        out.put_lanes(base, a, &r[..lanes], &gain[..lanes], &inv_d[..lanes]);
    }
    Ok(())
}

/// [`block`] for the problem's object count (and two or three sensors per
/// placement), dispatched at run time for AVX-512, AVX2 + FMA or the baseline.
#[multiversion::multiversion(targets(
    "x86_64+avx+avx2+avx512f+avx512vl+avx512dq+avx512bw+avx512cd+fma+bmi1+bmi2+lzcnt+popcnt",
    "x86_64+avx+avx2+fma+bmi1+bmi2+lzcnt+popcnt"
))]
fn dispatched<S: Sink>(g: &Gather<'_>, batch: Batch<'_>, first: usize, out: S) -> std::result::Result<(), usize> {
    if g.arith.packed > 6 {
        return ordered(g, batch, first, out);
    }
    match (g.arith.weight.len(), batch.width) {
        (1, 2) => block::<1, 2, S>(g, batch, first, out),
        (2, 2) => block::<2, 2, S>(g, batch, first, out),
        (3, 2) => block::<3, 2, S>(g, batch, first, out),
        (4, 2) => block::<4, 2, S>(g, batch, first, out),
        (1, 3) => block::<1, 3, S>(g, batch, first, out),
        (2, 3) => block::<2, 3, S>(g, batch, first, out),
        (3, 3) => block::<3, 3, S>(g, batch, first, out),
        (4, 3) => block::<4, 3, S>(g, batch, first, out),
        (1, _) => block::<1, 0, S>(g, batch, first, out),
        (2, _) => block::<2, 0, S>(g, batch, first, out),
        (3, _) => block::<3, 0, S>(g, batch, first, out),
        (4, _) => block::<4, 0, S>(g, batch, first, out),
        _ => block::<0, 0, S>(g, batch, first, out),
    }
}

/// Scores `batch` into `out` (see the module docs).
pub(super) fn score_into(problem: &Problem, batch: Batch<'_>, mut out: Columns<'_>) -> Result<()> {
    out.check(batch.len())?;
    run(problem, batch, out.chunks_mut(BLOCK))
}

/// The [`Scores`] of every placement of `batch`.
pub(super) fn scores(problem: &Problem, batch: Batch<'_>) -> Result<Vec<Scores>> {
    let mut out = vec![Scores { score: 0.0, ln_e_all: 0.0, e_assoc: 0.0 }; batch.len()];
    run(problem, batch, out.chunks_mut(BLOCK).collect())?;
    Ok(out)
}

/// Scores `batch` into its consecutive blocks `sinks` (each of [`BLOCK`]
/// placements but the last), in parallel past one block.
fn run<S: Sink>(problem: &Problem, batch: Batch<'_>, sinks: Vec<S>) -> Result<()> {
    let m = problem.n_sensors();
    if batch.width == 0 || batch.width > m || !batch.indices.len().is_multiple_of(batch.width) {
        // The shape errors, worded as `Batch::validate` words them.
        return batch.validate(problem);
    }
    let g =
        Gather { rows: (0..batch.width).map(|j| problem.sensor(j).row_values()).collect(), arith: Arith::new(problem) };
    let one = |(b, sink): (usize, S)| dispatched(&g, batch, b * BLOCK, sink);
    let failed = if sinks.len() <= 1 {
        sinks.into_iter().enumerate().map(one).find_map(|r| r.err())
    } else {
        sinks.into_par_iter().enumerate().map(one).filter_map(|r| r.err()).min()
    };
    match failed {
        None => Ok(()),
        Some(k) => {
            let message = problem.check_placement(batch.get(k)).expect_err("an index is out of range");
            Err(Error::Placement { index: k, message })
        }
    }
}
