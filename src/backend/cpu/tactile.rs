//! Contact selection (eq. 60) on the cpu backend: each `(k−1)`-prefix
//! factored once, its completions scored by the determinant lemma in a loop
//! vectorised across candidate sites.

use crate::backend::cpu::Cpu;
use crate::error::{Error, Result};
use crate::progress::Progress;
use crate::tactile::problem::{ContactProblem, binomial, free_sites};
use crate::tactile::scorer::SubsetScorer;
use nalgebra::{Cholesky, Matrix6};
use rayon::prelude::*;

/// The factors of the free sites in structure-of-arrays order
/// (`u[t · n + c]`, `t` = row · 4 + column of `U`).
fn soa(problem: &ContactProblem, free: &[usize]) -> Vec<f64> {
    let n = free.len();
    let mut u = vec![0.0; 24 * n];
    for (c, &s) in free.iter().enumerate() {
        for t in 0..24 {
            u[t * n + c] = problem.factors[s][t];
        }
    }
    u
}

/// Lanes of the vectorised inner loop.
const LANES: usize = 8;

/// For the prefix information `M = L Lᵀ` (factor `l`, reciprocal diagonal
/// `inv`), the best site among positions `range` of the SoA table by
/// `det(I + Vᵀ V)`, `V = L⁻¹ U_c` (the determinant lemma:
/// `det(M + U Uᵀ) = det M · det(I + Uᵀ M⁻¹ U)`). Returns `(det, position)`,
/// the smallest position on ties.
fn best_inner(l: &[f64; 36], inv: &[f64; 6], u: &[f64], n: usize, range: std::ops::Range<usize>) -> (f64, usize) {
    let mut best = (f64::NEG_INFINITY, usize::MAX);
    let mut c0 = range.start;
    // v[r][col][lane] and the 10 entries of G; every block overwrites them all.
    let mut v = [[[0.0f64; LANES]; 4]; 6];
    let mut g = [[0.0f64; LANES]; 10];
    while c0 < range.end {
        let lanes = (range.end - c0).min(LANES);
        for r in 0..6 {
            for col in 0..4 {
                let row = &u[(r * 4 + col) * n + c0..];
                let mut acc = [0.0; LANES];
                if lanes == LANES {
                    // Fixed length: a register load, not a memmove call.
                    acc = row[..LANES].try_into().expect("LANES entries");
                } else {
                    acc[..lanes].copy_from_slice(&row[..lanes]);
                }
                for k in 0..r {
                    let lrk = l[r * 6 + k];
                    for lane in 0..LANES {
                        acc[lane] -= lrk * v[k][col][lane];
                    }
                }
                for lane in 0..LANES {
                    v[r][col][lane] = acc[lane] * inv[r];
                }
            }
        }
        // G = I + Vᵀ V (10 distinct entries) and its determinant, lane-wise
        // so that the compiler vectorises across candidates.
        let mut e = 0;
        for a in 0..4 {
            for b in a..4 {
                let s = &mut g[e];
                *s = [if a == b { 1.0 } else { 0.0 }; LANES];
                for r in 0..6 {
                    for lane in 0..LANES {
                        s[lane] += v[r][a][lane] * v[r][b][lane];
                    }
                }
                e += 1;
            }
        }
        // det G by the Laplace expansion along rows 0 and 1 (2×2 minors).
        let [g00, g01, g02, g03, g11, g12, g13, g22, g23, g33] = &g;
        let mut d = [0.0f64; LANES];
        for lane in 0..LANES {
            let (a00, a01, a02, a03, a11) = (g00[lane], g01[lane], g02[lane], g03[lane], g11[lane]);
            let (a12, a13, a22, a23, a33) = (g12[lane], g13[lane], g22[lane], g23[lane], g33[lane]);
            d[lane] = (a00 * a11 - a01 * a01) * (a22 * a33 - a23 * a23)
                - (a00 * a12 - a02 * a01) * (a12 * a33 - a23 * a13)
                + (a00 * a13 - a03 * a01) * (a12 * a23 - a22 * a13)
                + (a01 * a12 - a02 * a11) * (a02 * a33 - a23 * a03)
                - (a01 * a13 - a03 * a11) * (a02 * a23 - a22 * a03)
                + (a02 * a13 - a03 * a12) * (a02 * a13 - a12 * a03);
        }
        for lane in 0..lanes {
            if d[lane] > best.0 {
                best = (d[lane], c0 + lane);
            }
        }
        c0 += lanes;
    }
    best
}

/// The Cholesky factor of a 6×6 information matrix (row-major), its
/// reciprocal diagonal and `ln det = 2 Σ ln L_kk`; `None` unless positive
/// definite. Once per prefix, outside the inner loop.
fn factor6(j: &[f64; 36]) -> Option<([f64; 36], [f64; 6], f64)> {
    let l = Cholesky::new(Matrix6::from_row_slice(j))?.unpack();
    let diag = [0, 1, 2, 3, 4, 5].map(|k| l[(k, k)]);
    if !diag.iter().all(|d| d.is_finite() && *d > 0.0) {
        return None;
    }
    let rows: [f64; 36] = std::array::from_fn(|t| l[(t / 6, t % 6)]);
    Some((rows, diag.map(|d| 1.0 / d), 2.0 * diag.iter().map(|d| d.ln()).sum::<f64>()))
}

impl SubsetScorer for Cpu {
    fn name(&self) -> &'static str {
        "cpu"
    }

    /// Every `(k−1)`-prefix in lexicographic order is factored once; its
    /// completions are scored by the lemma in a vectorised loop. Prefixes
    /// run in parallel (rayon), their first element split across threads.
    fn best_subset_with(
        &self,
        problem: &ContactProblem,
        base: &[usize],
        k: usize,
        progress: &dyn Progress,
    ) -> Result<(Vec<usize>, u64)> {
        let free = free_sites(problem, base, k)?;
        let n = free.len();
        let u = soa(problem, &free);
        let base_info = problem.information_with(base);
        let add = |j: &mut [f64; 36], pos: usize| {
            let a = problem.site_information(free[pos]);
            for (x, y) in j.iter_mut().zip(a) {
                *x += y;
            }
        };
        // Best (score, positions) under a prefix of positions.
        let finish = |prefix: &[usize]| -> Option<(f64, Vec<usize>)> {
            let mut j = base_info;
            for &p in prefix {
                add(&mut j, p);
            }
            let start = prefix.last().map_or(0, |&p| p + 1);
            if start >= n {
                return None;
            }
            progress.advance((n - start) as u64);
            let (l, inv, ln_det) = factor6(&j)?;
            let chunks: Vec<std::ops::Range<usize>> = if prefix.is_empty() {
                (start..n).step_by(1024).map(|a| a..(a + 1024).min(n)).collect()
            } else {
                std::iter::once(start..n).collect()
            };
            let (d, pos) = chunks.into_par_iter().map(|r| best_inner(&l, &inv, &u, n, r)).reduce(
                || (f64::NEG_INFINITY, usize::MAX),
                |a, b| if b.0 > a.0 || (b.0 == a.0 && b.1 < a.1) { b } else { a },
            );
            // No completion scored (every one non-finite): nothing to offer.
            if pos == usize::MAX || !d.is_finite() {
                return None;
            }
            let mut s = prefix.to_vec();
            s.push(pos);
            Some((ln_det + d.ln(), s))
        };
        let better = |a: &(f64, Vec<usize>), b: &(f64, Vec<usize>)| b.0 > a.0 || (b.0 == a.0 && b.1 < a.1);
        let best = if k == 1 {
            finish(&[])
        } else {
            // Parallel over the first position; each task walks its prefixes.
            (0..=n - k)
                .into_par_iter()
                .filter_map(|first| {
                    let mut best: Option<(f64, Vec<usize>)> = None;
                    let mut prefix = vec![first];
                    walk_prefixes(&mut prefix, k - 1, n, &mut |p| {
                        if let Some(c) = finish(p)
                            && best.as_ref().is_none_or(|b| better(b, &c))
                        {
                            best = Some(c);
                        }
                    });
                    best
                })
                .reduce_with(|a, b| if better(&a, &b) { b } else { a })
        };
        let (_, positions) = best.ok_or_else(|| Error::Numerical("no subset could be scored".into()))?;
        Ok((positions.into_iter().map(|p| free[p]).collect(), binomial(n, k)))
    }
}

/// Extends `prefix` (positions, increasing) to every prefix of length `len`
/// that still leaves room for one more position below `n`.
fn walk_prefixes(prefix: &mut Vec<usize>, len: usize, n: usize, f: &mut dyn FnMut(&[usize])) {
    if prefix.len() == len {
        f(prefix);
        return;
    }
    let start = prefix.last().map_or(0, |&p| p + 1);
    // Room for the remaining prefix positions and the final one.
    let room = len - prefix.len();
    for p in start..n.saturating_sub(room) {
        prefix.push(p);
        walk_prefixes(prefix, len, n, f);
        prefix.pop();
    }
}
