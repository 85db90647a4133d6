//! Contact selection (eq. 60): choose `k` sites maximising
//! `ln det(J + Σ_{s∈S} A_s)`, greedily (one site at a time, re-scoring with
//! the chosen ones included) or exhaustively over every `k`-subset, on any
//! [`SubsetScorer`] backend: [`Reference`] (faer), [`Cpu`] (fast, rayon) or
//! the WGSL backend `crate::backend::gpu::Gpu` (feature `gpu`).

use super::sites::ContactProblem;
use crate::backend::cpu::Cpu;
use crate::backend::reference::Reference;
use crate::backend::{NoProgress, Progress};
use crate::error::{Error, Result};
use crate::linalg::{cholesky, ln_det_cholesky};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Serialize;

/// The best subset a backend found.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Selection {
    /// Site indices, in the order chosen (greedy) or increasing (exhaustive).
    pub sites: Vec<usize>,
    /// `ln det(J + Σ A_s)`, f64.
    pub ln_det: f64,
    /// Subsets scored.
    pub evaluated: u64,
}

/// A backend that scores sets of contact sites.
pub trait SubsetScorer: Sync {
    /// Short name.
    fn name(&self) -> &'static str;

    /// The best `k`-subset of the sites not in `base`, each scored together
    /// with `base`: `max ln det(J + Σ_{base} A + Σ_{S} A)`. Ties go to the
    /// lexicographically smallest subset (f64); an f32 backend may return any
    /// subset within SPEC 3's tolerance. Returns the subset (increasing) and
    /// the number of subsets scored.
    fn best_subset(&self, problem: &ContactProblem, base: &[usize], k: usize) -> Result<(Vec<usize>, u64)> {
        self.best_subset_with(problem, base, k, &NoProgress)
    }

    /// [`SubsetScorer::best_subset`], advancing `progress` by the subsets
    /// scored as they are scored (a long exhaustive selection shows a bar).
    fn best_subset_with(
        &self,
        problem: &ContactProblem,
        base: &[usize],
        k: usize,
        progress: &dyn Progress,
    ) -> Result<(Vec<usize>, u64)>;
}

/// `C(n, k)`, saturating.
pub fn binomial(n: usize, k: usize) -> u64 {
    if k > n {
        return 0;
    }
    (0..k.min(n - k)).fold(1u64, |acc, i| acc.saturating_mul((n - i) as u64) / (i as u64 + 1))
}

/// The sites not in `base`, checking the request.
pub fn free_sites(problem: &ContactProblem, base: &[usize], k: usize) -> Result<Vec<usize>> {
    problem.check(base)?;
    let free: Vec<usize> = (0..problem.len()).filter(|s| !base.contains(s)).collect();
    if k == 0 || k > free.len() {
        return Err(Error::invalid("contacts", format!("cannot choose {k} of {} free sites", free.len())));
    }
    Ok(free)
}

/// The f64 `ln det(J + Σ A_s)` of a subset (reference arithmetic: faer).
pub fn ln_det_reference(problem: &ContactProblem, subset: &[usize]) -> f64 {
    let j = problem.information_with(subset);
    let m = faer::Mat::<f64>::from_fn(6, 6, |r, c| j[r * 6 + c]);
    match m.llt(faer::Side::Lower) {
        Ok(l) => 2.0 * (0..6).map(|k| l.L()[(k, k)].ln()).sum::<f64>(),
        Err(_) => f64::NEG_INFINITY,
    }
}

/// Calls `f` on every `k`-subset of `items` in lexicographic order.
fn for_each_subset(items: &[usize], k: usize, f: &mut dyn FnMut(&[usize])) {
    fn rec(items: &[usize], k: usize, start: usize, cur: &mut Vec<usize>, f: &mut dyn FnMut(&[usize])) {
        if cur.len() == k {
            f(cur);
            return;
        }
        for i in start..=items.len() - (k - cur.len()) {
            cur.push(items[i]);
            rec(items, k, i + 1, cur, f);
            cur.pop();
        }
    }
    rec(items, k, 0, &mut Vec::with_capacity(k), f);
}

impl SubsetScorer for Reference {
    fn name(&self) -> &'static str {
        "reference"
    }

    fn best_subset_with(
        &self,
        problem: &ContactProblem,
        base: &[usize],
        k: usize,
        progress: &dyn Progress,
    ) -> Result<(Vec<usize>, u64)> {
        let free = free_sites(problem, base, k)?;
        let mut best = (f64::NEG_INFINITY, Vec::new());
        let mut count = 0u64;
        let mut all = base.to_vec();
        for_each_subset(&free, k, &mut |s| {
            all.truncate(base.len());
            all.extend_from_slice(s);
            let v = ln_det_reference(problem, &all);
            count += 1;
            if count.is_multiple_of(4096) {
                progress.advance(4096);
            }
            if v > best.0 {
                best = (v, s.to_vec());
            }
        });
        progress.advance(count % 4096);
        if best.1.is_empty() {
            return Err(Error::Numerical(format!(
                "no subset of {k} of the {} free sites has a finite ln det",
                free.len()
            )));
        }
        Ok((best.1, count))
    }
}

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

/// The Cholesky factor of a 6×6 information matrix and its reciprocal diagonal.
fn factor6(j: &[f64; 36]) -> Option<([f64; 36], [f64; 6], f64)> {
    let l = cholesky(j, 6)?;
    let l: [f64; 36] = l.try_into().expect("36 entries");
    let inv = [0, 1, 2, 3, 4, 5].map(|k| 1.0 / l[k * 6 + k]);
    Some((l, inv, ln_det_cholesky(&l, 6)))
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

/// The contact-selection backend for a choice (`auto`: a hardware GPU when
/// one opens, else `cpu`, saying why).
pub fn scorer(choice: crate::BackendChoice) -> Result<(Box<dyn SubsetScorer>, Option<String>)> {
    use crate::BackendChoice::*;
    Ok(match choice {
        Cpu => (Box::new(crate::backend::cpu::Cpu::default()), None),
        Reference => (Box::new(crate::backend::reference::Reference), None),
        Gpu => (crate::backend::open_gpu(true)?, None),
        Auto => match crate::backend::open_gpu(false) {
            Ok(g) => (g, None),
            Err(e) => (Box::new(crate::backend::cpu::Cpu::default()), Some(e.to_string())),
        },
    })
}

/// A selection strategy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Strategy {
    /// One site at a time, each maximising eq. 60 with the chosen ones included.
    Greedy,
    /// The best `k`-subset.
    Exhaustive,
    /// `k` distinct sites uniformly at random (the baseline).
    Random,
}

impl Strategy {
    /// All strategies, in report order.
    pub const ALL: [Strategy; 3] = [Strategy::Greedy, Strategy::Exhaustive, Strategy::Random];

    /// The lowercase name.
    pub fn name(self) -> &'static str {
        match self {
            Strategy::Greedy => "greedy",
            Strategy::Exhaustive => "exhaustive",
            Strategy::Random => "random",
        }
    }
}

impl std::str::FromStr for Strategy {
    type Err = Error;
    fn from_str(s: &str) -> Result<Strategy> {
        match s {
            "greedy" => Ok(Strategy::Greedy),
            "exhaustive" => Ok(Strategy::Exhaustive),
            "random" => Ok(Strategy::Random),
            other => Err(Error::invalid(
                "strategy",
                format!("unknown strategy {other:?}; expected greedy, exhaustive, random or all"),
            )),
        }
    }
}

/// Chooses `k` sites with `strategy` on `backend` (`rng` only for random).
pub fn select(
    strategy: Strategy,
    backend: &dyn SubsetScorer,
    problem: &ContactProblem,
    k: usize,
    rng: &mut ChaCha8Rng,
) -> Result<Selection> {
    select_with(strategy, backend, problem, k, rng, &NoProgress)
}

/// The subsets a selection of `k` of `n` sites scores: `C(n, k)` exhaustive,
/// `n + (n − 1) + … + (n − k + 1)` greedy, none random (saturating).
pub fn subsets_scored(strategy: Strategy, n: usize, k: usize) -> u64 {
    match strategy {
        Strategy::Exhaustive => binomial(n, k),
        Strategy::Greedy => (0..k.min(n)).fold(0u64, |acc, i| acc.saturating_add((n - i) as u64)),
        Strategy::Random => 0,
    }
}

/// [`select`], advancing `progress` by the subsets scored.
pub fn select_with(
    strategy: Strategy,
    backend: &dyn SubsetScorer,
    problem: &ContactProblem,
    k: usize,
    rng: &mut ChaCha8Rng,
    progress: &dyn Progress,
) -> Result<Selection> {
    let (sites, evaluated) = match strategy {
        Strategy::Exhaustive => backend.best_subset_with(problem, &[], k, progress)?,
        Strategy::Greedy => {
            let mut chosen = Vec::with_capacity(k);
            let mut evaluated = 0;
            for _ in 0..k {
                let (s, e) = backend.best_subset_with(problem, &chosen, 1, progress)?;
                chosen.push(s[0]);
                evaluated += e;
            }
            (chosen, evaluated)
        }
        Strategy::Random => {
            free_sites(problem, &[], k)?;
            let mut chosen = Vec::with_capacity(k);
            while chosen.len() < k {
                let s = ((crate::generate::uniform(rng) * problem.len() as f64) as usize).min(problem.len() - 1);
                if !chosen.contains(&s) {
                    chosen.push(s);
                }
            }
            (chosen, 0)
        }
    };
    let ln_det = ln_det_reference(problem, &sites);
    Ok(Selection { sites, ln_det, evaluated })
}
