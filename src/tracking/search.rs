//! Placement search (SPEC 1.5), written once on top of the two backend
//! primitives: greedy sensor-by-sensor search (paper III-A/B, eq. 24–31),
//! streaming exhaustive search, and two searches beyond the paper —
//! `refine` (greedy, then coordinate ascent) and `exact` (branch and bound
//! on the certified bound of [`crate::tracking::bound`]).

use crate::backend::{Backend, Best, Leaves, Progress, Ranked, SearchSpace, TopK};
use crate::error::Result;
use crate::tracking::bound::Bounder;
use crate::tracking::problem::Problem;
use rayon::prelude::*;
use serde::Serialize;
use std::str::FromStr;
use std::sync::atomic::{AtomicU64, Ordering};

/// A search strategy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum Search {
    /// Fix sensor 0, then 1, …, each maximising `I` of the sensors fixed so
    /// far (eq. 24–31). `M · K` evaluations.
    Greedy,
    /// Maximise `I` over every full placement. `K^M` evaluations.
    Exhaustive,
    /// Greedy, then coordinate ascent: re-optimise one sensor at a time with
    /// the others fixed until a whole sweep changes nothing (a local optimum
    /// in every single-sensor direction). Each sweep costs `M · K`.
    Refine,
    /// Branch and bound: the same placement as exhaustive, evaluating only
    /// the subtrees whose certified bound can beat the best found.
    Exact,
}

impl Search {
    /// The lowercase name.
    pub fn name(self) -> &'static str {
        match self {
            Search::Greedy => "greedy",
            Search::Exhaustive => "exhaustive",
            Search::Refine => "refine",
            Search::Exact => "exact",
        }
    }
}

impl FromStr for Search {
    type Err = crate::Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "greedy" => Ok(Search::Greedy),
            "exhaustive" => Ok(Search::Exhaustive),
            "refine" => Ok(Search::Refine),
            "exact" => Ok(Search::Exact),
            other => Err(crate::Error::invalid(
                "search",
                format!("unknown search {other:?}; expected greedy, exhaustive, refine or exact"),
            )),
        }
    }
}

/// Exhaustive search: the `top_k` best full placements.
pub fn exhaustive(backend: &dyn Backend, problem: &Problem, top_k: usize, progress: &dyn Progress) -> Result<Best> {
    backend.best(problem, &SearchSpace::full(problem), top_k, progress)
}

/// Greedy search (eq. 24–31): for `j = 0..M`, sensor `j` takes the candidate
/// maximising `I(c_0, …, c_j)` with the earlier sensors fixed and the later
/// ones absent. The `top_k` list holds the best completions of the last stage.
pub fn greedy(backend: &dyn Backend, problem: &Problem, top_k: usize, progress: &dyn Progress) -> Result<Best> {
    greedy_from(backend, problem, Vec::new(), top_k, progress)
}

/// Greedy search continued from sensors `0..prefix.len()` already fixed.
fn greedy_from(
    backend: &dyn Backend,
    problem: &Problem,
    mut prefix: Vec<u32>,
    top_k: usize,
    progress: &dyn Progress,
) -> Result<Best> {
    let m = problem.n_sensors();
    let mut evaluated = 0;
    if prefix.len() == m {
        // Through a search, so the scores are the backend's f64 ones.
        let space = SearchSpace { sensors: prefix.iter().map(|&c| vec![c]).collect() };
        return backend.best(problem, &space, 1, progress);
    }
    for j in prefix.len()..m {
        let k = if j + 1 == m { top_k } else { 1 };
        let stage = backend.best(problem, &SearchSpace::greedy_stage(problem, &prefix), k, progress)?;
        evaluated += stage.evaluated;
        if j + 1 == m {
            return Ok(Best { ranked: stage.ranked, evaluated });
        }
        prefix.push(stage.ranked[0].placement[j]);
    }
    unreachable!("a problem has at least one sensor")
}

/// Sweeps over all sensors after which coordinate ascent stops even if it
/// still improves (it cannot cycle: every accepted move strictly increases
/// the score; this only caps the cost).
pub const MAX_REFINE_SWEEPS: usize = 50;

/// Coordinate ascent from `start`: for each sensor in turn, the candidate
/// maximising the full placement's score with the others fixed, accepted
/// only when it strictly improves the f64 score; repeated until a sweep
/// changes nothing. Returns the local optimum with the f64 scores the
/// backend's search reported for it, and the placements evaluated. A greedy
/// start's last sensor is already optimal given the others, so the first
/// sweep skips it.
pub fn coordinate_ascent(
    backend: &dyn Backend,
    problem: &Problem,
    start: Ranked,
    progress: &dyn Progress,
) -> Result<(Ranked, u64)> {
    let m = problem.n_sensors();
    let (mut current, mut evaluated) = (start, 0);
    // The sensor whose move was last accepted (or that is known optimal
    // given the others): a sweep that comes back to it without another move
    // is done.
    let mut last_change = Some(m - 1);
    'sweeps: for _ in 0..MAX_REFINE_SWEEPS {
        for j in 0..m {
            if last_change == Some(j) {
                break 'sweeps;
            }
            let mut sensors: Vec<Vec<u32>> = current.placement.iter().map(|&c| vec![c]).collect();
            sensors[j] = problem.allowed(j).to_vec();
            let mut best = backend.best(problem, &SearchSpace { sensors }, 1, progress)?;
            evaluated += best.evaluated;
            let top = best.ranked.swap_remove(0);
            if top.scores.score > current.scores.score {
                current = top;
                last_change = Some(j);
            }
        }
    }
    Ok((current, evaluated))
}

/// Greedy search followed by [`coordinate_ascent`], restarted from more
/// starts for sensor 0: greedy's own choice, and for each object the
/// candidate of sensor 0 that alone gains the most information on it
/// (`max_c det(I + W_i0(c))`), each completed greedily and refined; the best
/// local optimum wins (the first on ties). The extra starts cost about one
/// greedy pass and one ascent each; they catch the scenarios where greedy's
/// first choice serves every object a little and the optimum has each sensor
/// serve one object. With one sensor this is greedy (which is then exact).
/// The `top_k` list holds the best placements that differ from the result in
/// the last sensor only.
pub fn refine(backend: &dyn Backend, problem: &Problem, top_k: usize, progress: &dyn Progress) -> Result<Best> {
    let g = greedy(backend, problem, top_k, progress)?;
    let m = problem.n_sensors();
    if m == 1 {
        return Ok(g);
    }
    let first = &g.ranked[0];
    let mut evaluated = g.evaluated;
    let (mut best, e) = coordinate_ascent(backend, problem, first.clone(), progress)?;
    evaluated += e;
    let mut starts: Vec<u32> = Vec::new();
    for i in 0..problem.n_objects() {
        let gain = |c: u32| {
            let w = problem.entry(0, c as usize, i).white;
            (1.0 + w[0]) * (1.0 + w[2]) - w[1] * w[1]
        };
        let allowed = problem.allowed(0);
        let c = allowed.iter().fold(allowed[0], |b, &c| if gain(c) > gain(b) { c } else { b });
        if c != first.placement[0] && !starts.contains(&c) && gain(c) > 1.0 {
            starts.push(c);
        }
    }
    for c in starts {
        let start = greedy_from(backend, problem, vec![c], 1, progress)?;
        evaluated += start.evaluated;
        let (local, e) = coordinate_ascent(backend, problem, start.ranked[0].clone(), progress)?;
        evaluated += e;
        if local.scores.score > best.scores.score {
            best = local;
        }
    }
    if best.placement == first.placement {
        return Ok(Best { ranked: g.ranked, evaluated });
    }
    if top_k == 1 {
        return Ok(Best { ranked: vec![best], evaluated });
    }
    let mut sensors: Vec<Vec<u32>> = best.placement.iter().map(|&c| vec![c]).collect();
    sensors[m - 1] = problem.allowed(m - 1).to_vec();
    let last = backend.best(problem, &SearchSpace { sensors }, top_k, progress)?;
    Ok(Best { ranked: last.ranked, evaluated: evaluated + last.evaluated })
}

/// What branch and bound did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct ExactStats {
    /// Full placements scored at the leaves.
    pub evaluated: u64,
    /// Subtrees bounded (one per child examined).
    pub bounded: u64,
    /// Subtrees pruned by their bound.
    pub pruned: u64,
}

/// Per-thread state of the branch-and-bound search.
struct Walk {
    top: TopK,
    top_k: usize,
    buf: Vec<f64>,
    ln_e: Vec<f64>,
    prefix: Vec<u32>,
    stats: ExactStats,
}

/// An `f64` maximum shared between threads (the incumbent score).
struct SharedMax(AtomicU64);

impl SharedMax {
    fn new(v: f64) -> SharedMax {
        SharedMax(AtomicU64::new(v.to_bits()))
    }
    fn get(&self) -> f64 {
        f64::from_bits(self.0.load(Ordering::Relaxed))
    }
    fn raise(&self, v: f64) {
        let mut cur = self.0.load(Ordering::Relaxed);
        while v > f64::from_bits(cur) {
            match self.0.compare_exchange_weak(cur, v.to_bits(), Ordering::Relaxed, Ordering::Relaxed) {
                Ok(_) => return,
                Err(now) => cur = now,
            }
        }
    }
}

/// Exact search by branch and bound (depth first over sensors `0..M`, the
/// subtrees under sensor 0's candidates in parallel). A subtree is skipped
/// when its certified bound ([`Bounder::child_bound`]) is below the score a
/// placement needs to enter the top-k (for `top_k = 1`, below the best
/// found by any thread, starting from `incumbent`, a score some placement
/// is known to reach). The last sensor is scored by the exhaustive search's
/// own inner loop, so the result is the placement exhaustive search returns.
///
/// The tree runs on the host: branch and bound is sequential decision
/// making on tiny problems, which a GPU dispatch per node would only slow
/// down. The leaves are `backend`'s [`Backend::leaves`] (every backend here
/// lends the cpu's f64 loop); the backends also come in through the
/// incumbent (`refine`).
/// With several threads the counts in [`ExactStats`] depend on timing; the
/// result does not.
pub fn exact(
    backend: &dyn Backend,
    problem: &Problem,
    top_k: usize,
    incumbent: f64,
    progress: &dyn Progress,
) -> Result<(Best, ExactStats)> {
    let space = SearchSpace::full(problem);
    let total = crate::backend::check_best_args(problem, &space, top_k)?;
    if incumbent.is_nan() || incumbent == f64::INFINITY {
        return Err(crate::Error::SearchSpace(format!(
            "the incumbent of exact search must be finite or −∞, got {incumbent}"
        )));
    }
    let leaves = backend.leaves(problem, &space, top_k);
    let leaves = leaves.as_ref();
    let m = problem.n_sensors();
    // The allowed candidates (SPEC 1.7; all of them in the other forms).
    let counts: Vec<usize> = space.sensors.iter().map(Vec::len).collect();
    // Placements under one node at depth d: Π_{j ≥ d} K_j.
    let below: Vec<u64> = (0..=m).map(|d| counts[d..].iter().map(|&k| k as u64).product()).collect();
    let bounder = Bounder::new(problem);
    let shared = SharedMax::new(if top_k == 1 { incumbent } else { f64::NEG_INFINITY });
    let fresh = || Walk {
        top: TopK::new(top_k),
        top_k,
        buf: Vec::new(),
        ln_e: Vec::new(),
        prefix: Vec::with_capacity(m),
        stats: ExactStats::default(),
    };
    let root = bounder.root();
    let visit = |w: &mut Walk, node: &crate::tracking::bound::Node, key: u64| {
        walk(&bounder, leaves, &shared, &below, progress, w, node, key);
    };
    let walks: Vec<Walk> = if m == 1 {
        let mut w = fresh();
        visit(&mut w, &root, 0);
        vec![w]
    } else {
        let relax = bounder.relax(&root, true);
        (0..counts[0] as u32)
            .into_par_iter()
            .fold(fresh, |mut w, pos| {
                let c = space.sensors[0][pos as usize];
                w.stats.bounded += 1;
                let b = bounder.child_bound(&root, &relax, c, threshold(&w.top, top_k, &shared), m > 2, &mut w.ln_e);
                if Bounder::prunes(b, threshold(&w.top, top_k, &shared)) {
                    w.stats.pruned += 1;
                    progress.advance(below[1]);
                } else {
                    w.prefix.push(c);
                    visit(&mut w, &bounder.child(&root, c), pos as u64);
                    w.prefix.pop();
                }
                w
            })
            .collect()
    };
    let mut top = TopK::new(top_k);
    let mut stats = ExactStats::default();
    for w in walks {
        top = top.merge(w.top);
        stats.evaluated += w.stats.evaluated;
        stats.bounded += w.stats.bounded;
        stats.pruned += w.stats.pruned;
    }
    if top.is_empty() {
        // Unreachable with an incumbent that some placement reaches; kept
        // as an error rather than a panic should a caller pass a bad one.
        return Err(crate::Error::SearchSpace(format!(
            "exact search found no placement reaching the incumbent {incumbent} among {total}"
        )));
    }
    Ok((Best { ranked: leaves.ranked(&top), evaluated: stats.evaluated }, stats))
}

/// The score a subtree must be able to reach to be worth visiting.
#[inline]
fn threshold(top: &TopK, top_k: usize, shared: &SharedMax) -> f64 {
    let own = if top.len() < top_k { f64::NEG_INFINITY } else { top.threshold() };
    if top_k == 1 { own.max(shared.get()) } else { own }
}

/// The depth-first walk below `node` (whose fixed sensors are `w.prefix`,
/// with mixed-radix key `key`).
#[allow(clippy::too_many_arguments)]
fn walk(
    bounder: &Bounder<'_>,
    leaves: &dyn Leaves,
    shared: &SharedMax,
    below: &[u64],
    progress: &dyn Progress,
    w: &mut Walk,
    node: &crate::tracking::bound::Node,
    key: u64,
) {
    let m = below.len() - 1;
    let top_k = w.top_k;
    if node.depth + 1 == m {
        // Only the last sensor is free: score its candidates exactly.
        let floor = threshold(&w.top, top_k, shared);
        let floor = floor - crate::tracking::bound::PRUNE_MARGIN * floor.abs();
        leaves.offer(&w.prefix, key, &mut w.top, floor, &mut w.buf);
        w.stats.evaluated += below[m - 1];
        progress.advance(below[m - 1]);
        if top_k == 1
            && let Some((s, _)) = w.top.best()
        {
            shared.raise(s);
        }
        return;
    }
    let relax = bounder.relax(node, node.depth + 2 < m);
    let allowed = bounder.problem().allowed(node.depth);
    let k = allowed.len() as u64;
    for (pos, &c) in allowed.iter().enumerate() {
        w.stats.bounded += 1;
        let thr = threshold(&w.top, top_k, shared);
        // A leaf child costs one inner loop: not worth the Pareto set.
        let b = bounder.child_bound(node, &relax, c, thr, node.depth + 2 < m, &mut w.ln_e);
        if Bounder::prunes(b, thr) {
            w.stats.pruned += 1;
            progress.advance(below[node.depth + 1]);
            continue;
        }
        w.prefix.push(c);
        let child = bounder.child(node, c);
        walk(bounder, leaves, shared, below, progress, w, &child, key * k + pos as u64);
        w.prefix.pop();
    }
}

/// Runs `search`.
pub fn run(
    search: Search,
    backend: &dyn Backend,
    problem: &Problem,
    top_k: usize,
    progress: &dyn Progress,
) -> Result<Best> {
    match search {
        Search::Greedy => greedy(backend, problem, top_k, progress),
        Search::Exhaustive => exhaustive(backend, problem, top_k, progress),
        Search::Refine => refine(backend, problem, top_k, progress),
        Search::Exact => {
            let start = refine(backend, problem, 1, progress)?;
            let (best, _) = exact(backend, problem, top_k, start.ranked[0].scores.score, progress)?;
            Ok(Best { ranked: best.ranked, evaluated: best.evaluated + start.evaluated })
        }
    }
}
