//! Placement search (SPEC 1.5), written once on top of the two backend
//! primitives: greedy sensor-by-sensor search (paper III-A/B, eq. 24–31),
//! streaming exhaustive search, and two searches beyond the paper —
//! `refine` (greedy, then coordinate ascent) and `exact` (branch and bound
//! on the certified bound of [`crate::tracking::bound`]).

use crate::backend::SharedMax;
use crate::backend::{Backend, Best, Leaves, Progress, Ranked, SearchSpace, TopK};
use crate::error::Result;
use crate::tracking::bound::Bounder;
use crate::tracking::problem::Problem;
use rayon::prelude::*;
use serde::Serialize;
use std::str::FromStr;
use std::time::{Duration, Instant};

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
    coordinate_ascent_until(backend, problem, start, Deadline::NONE, progress)
}

/// [`coordinate_ascent`] that stops moving at `deadline` (checked before
/// each single-sensor search).
pub fn coordinate_ascent_until(
    backend: &dyn Backend,
    problem: &Problem,
    start: Ranked,
    deadline: Deadline,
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
            if last_change == Some(j) || deadline.passed() {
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
    refine_until(backend, problem, top_k, Deadline::NONE, progress)
}

/// [`refine`] that stops at `deadline`: greedy always completes (it is the
/// first answer); the ascents and restarts stop when it passes, keeping the
/// best local optimum so far.
pub fn refine_until(
    backend: &dyn Backend,
    problem: &Problem,
    top_k: usize,
    deadline: Deadline,
    progress: &dyn Progress,
) -> Result<Best> {
    let g = greedy(backend, problem, top_k, progress)?;
    let m = problem.n_sensors();
    if m == 1 {
        return Ok(g);
    }
    let first = &g.ranked[0];
    let mut evaluated = g.evaluated;
    let (mut best, e) = coordinate_ascent_until(backend, problem, first.clone(), deadline, progress)?;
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
        if deadline.passed() {
            break;
        }
        let start = greedy_from(backend, problem, vec![c], 1, progress)?;
        evaluated += start.evaluated;
        let (local, e) = coordinate_ascent_until(backend, problem, start.ranked[0].clone(), deadline, progress)?;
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
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ExactStats {
    /// Full placements scored at the leaves.
    pub evaluated: u64,
    /// Subtrees bounded (one per child examined).
    pub bounded: u64,
    /// Subtrees pruned by their bound.
    pub pruned: u64,
    /// The largest certified bound of the subtrees left unexplored when the
    /// deadline passed; −∞ when the search finished (the result is then the
    /// optimum).
    pub open_bound: f64,
}

impl Default for ExactStats {
    fn default() -> ExactStats {
        ExactStats { evaluated: 0, bounded: 0, pruned: 0, open_bound: f64::NEG_INFINITY }
    }
}

impl ExactStats {
    /// Whether every subtree was scored or pruned: the result is optimal.
    pub fn finished(&self) -> bool {
        self.open_bound == f64::NEG_INFINITY
    }
}

/// A wall-clock deadline for the anytime searches (refine and exact): `None`
/// runs to the end.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Deadline(pub Option<Instant>);

impl Deadline {
    /// No deadline.
    pub const NONE: Deadline = Deadline(None);

    /// `seconds` from now; an error for a negative, non-finite or absurd
    /// (over a year) number.
    pub fn after(seconds: f64) -> Result<Deadline> {
        if !(seconds.is_finite() && (0.0..=3.2e7).contains(&seconds)) {
            return Err(crate::Error::invalid(
                "deadline",
                format!("must be a number of seconds in [0, 3.2e7], got {seconds}"),
            ));
        }
        Ok(Deadline(Some(Instant::now() + Duration::from_secs_f64(seconds))))
    }

    /// Whether the deadline has passed.
    #[inline]
    pub fn passed(&self) -> bool {
        self.0.is_some_and(|t| Instant::now() >= t)
    }
}

/// Per-thread state of the branch-and-bound search.
struct Walk {
    top: TopK,
    top_k: usize,
    buf: Vec<f64>,
    ln_e: Vec<f64>,
    prefix: Vec<u32>,
    stats: ExactStats,
    /// Leaves visited since the clock was last read.
    ticks: u32,
    /// The deadline passed (sticky).
    expired: bool,
    /// A backend error at the leaves (the walk stops).
    error: Option<crate::Error>,
    /// Batched leaf children of the current node (reused).
    children: Vec<(u32, u32)>,
    /// Scratch of the leaf screen, and the children it leaves to visit.
    screen: Vec<f64>,
    visit: Vec<u32>,
}

/// Leaves between two reads of the clock (a leaf costs about a microsecond,
/// a clock read some tens of nanoseconds).
const LEAVES_PER_CLOCK_READ: u32 = 16;

impl Walk {
    /// Whether the deadline has passed, reading the clock every
    /// [`LEAVES_PER_CLOCK_READ`] calls.
    #[inline]
    fn expired(&mut self, deadline: &Deadline) -> bool {
        if !self.expired && deadline.0.is_some() {
            self.ticks += 1;
            if self.ticks >= LEAVES_PER_CLOCK_READ {
                self.ticks = 0;
                self.expired = deadline.passed();
            }
        }
        self.expired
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
/// down. The leaves are `backend`'s [`Backend::leaves`]: the cpu's f64
/// loop, one prefix at a time, or on `gpu` (three sensors or more) every
/// surviving child of a node whose children are leaves in one device
/// search, rescored in f64. The backends also come in through the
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
    exact_until(backend, problem, top_k, incumbent, Deadline::NONE, progress)
}

/// [`exact`] that stops at `deadline`: the subtrees not yet explored then
/// keep only their certified bounds, whose maximum is
/// [`ExactStats::open_bound`]. No placement outside the explored part
/// scores more than `max(open_bound, incumbent, the best found)`. The best
/// found may be below `incumbent` then (the caller holds that placement).
pub fn exact_until(
    backend: &dyn Backend,
    problem: &Problem,
    top_k: usize,
    incumbent: f64,
    deadline: Deadline,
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
        ticks: 0,
        expired: false,
        error: None,
        children: Vec::new(),
        screen: Vec::new(),
        visit: Vec::new(),
    };
    let root = bounder.root();
    let root_bound = if deadline.0.is_some() { bounder.upper_bound() } else { f64::INFINITY };
    progress.standing(incumbent, root_bound);
    let ctx = Ctx { bounder: &bounder, leaves, shared: &shared, below: &below, progress, deadline, root_bound };
    let walks: Vec<Walk> = if m == 1 {
        let mut w = fresh();
        w.stats.open_bound = walk(&ctx, &mut w, &root, 0, f64::INFINITY);
        vec![w]
    } else {
        let relax = bounder.relax(&root, true);
        (0..counts[0] as u32)
            .into_par_iter()
            .fold(fresh, |mut w, pos| {
                let c = space.sensors[0][pos as usize];
                w.stats.bounded += 1;
                w.expired = w.expired || deadline.passed();
                // Past the deadline only the cheap bound: the rest must return soon.
                let thorough = m > 2 && !w.expired;
                let b = bounder.child_bound(&root, &relax, c, threshold(&w.top, top_k, &shared), thorough, &mut w.ln_e);
                if Bounder::prunes(b, threshold(&w.top, top_k, &shared)) {
                    w.stats.pruned += 1;
                    progress.advance(below[1]);
                } else if w.expired {
                    w.stats.open_bound = w.stats.open_bound.max(b);
                } else {
                    w.prefix.push(c);
                    let open = walk(&ctx, &mut w, &bounder.child(&root, c), pos as u64, b);
                    w.stats.open_bound = w.stats.open_bound.max(open);
                    w.prefix.pop();
                }
                w
            })
            .collect()
    };
    let mut top = TopK::new(top_k);
    let mut stats = ExactStats::default();
    let mut walks = walks;
    if let Some(e) = walks.iter_mut().find_map(|w| w.error.take()) {
        return Err(e);
    }
    for w in walks {
        top = top.merge(w.top);
        stats.evaluated += w.stats.evaluated;
        stats.bounded += w.stats.bounded;
        stats.pruned += w.stats.pruned;
        stats.open_bound = stats.open_bound.max(w.stats.open_bound);
    }
    if top.is_empty() && stats.finished() {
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

/// What every node of one exact search shares.
struct Ctx<'a> {
    bounder: &'a Bounder<'a>,
    leaves: &'a dyn Leaves,
    shared: &'a SharedMax,
    below: &'a [u64],
    progress: &'a dyn Progress,
    deadline: Deadline,
    /// The root's certified bound (shown with the incumbent).
    root_bound: f64,
}

/// The depth-first walk below `node` (whose fixed sensors are `w.prefix`,
/// with mixed-radix key `key` and certified bound `bound`). Returns the
/// largest bound of what it left unexplored because the deadline passed
/// (−∞ when it finished): a subtree not entered keeps its own bound.
fn walk(ctx: &Ctx<'_>, w: &mut Walk, node: &crate::tracking::bound::Node, key: u64, bound: f64) -> f64 {
    let (bounder, shared, below) = (ctx.bounder, ctx.shared, ctx.below);
    let m = below.len() - 1;
    let top_k = w.top_k;
    if w.expired(&ctx.deadline) {
        return bound;
    }
    if node.depth + 1 == m {
        // Only the last sensor is free: score its candidates exactly.
        let floor = threshold(&w.top, top_k, shared);
        let floor = floor - crate::tracking::bound::PRUNE_MARGIN * floor.abs();
        ctx.leaves.offer(&w.prefix, key, &mut w.top, floor, &mut w.buf);
        w.stats.evaluated += below[m - 1];
        ctx.progress.advance(below[m - 1]);
        if top_k == 1
            && let Some((s, _)) = w.top.best()
            && shared.raise(s)
        {
            ctx.progress.standing(s, ctx.root_bound);
        }
        return f64::NEG_INFINITY;
    }
    let allowed = bounder.problem().allowed(node.depth);
    let k = allowed.len() as u64;
    if node.depth + 2 == m && ctx.leaves.batches() {
        return walk_batched(ctx, w, node, key, &bounder.relax(node, false));
    }
    // A node whose children are leaves needs only the box tree: a child it
    // cannot prove below the threshold costs one inner loop, less than any
    // relaxation would. Its root box screens every child first.
    let relax = match bounder.leaf_relax(node) {
        Some(light) => NodeRelax::Leaf(light),
        None => NodeRelax::Full(bounder.relax(node, node.depth + 2 < m)),
    };
    let mut visit = std::mem::take(&mut w.visit);
    match &relax {
        NodeRelax::Leaf(light) => {
            bounder.leaf_screen(node, light, threshold(&w.top, top_k, shared), &mut w.screen, &mut visit);
            let screened = allowed.len() - visit.len();
            w.stats.bounded += screened as u64;
            w.stats.pruned += screened as u64;
            ctx.progress.advance(screened as u64 * below[node.depth + 1]);
        }
        NodeRelax::Full(_) => {
            visit.clear();
            visit.extend(0..allowed.len() as u32);
        }
    }
    let mut open = f64::NEG_INFINITY;
    for &pos in &visit {
        let c = allowed[pos as usize];
        w.stats.bounded += 1;
        let thr = threshold(&w.top, top_k, shared);
        let b = match &relax {
            NodeRelax::Leaf(light) => match bounder.leaf_bound(node, light, c, thr) {
                Ok(b) => b,
                Err(whole) => whole,
            },
            // A leaf child costs one inner loop: not worth the Pareto set
            // (nor is any child past the deadline).
            NodeRelax::Full(relax) => {
                bounder.child_bound(node, relax, c, thr, node.depth + 2 < m && !w.expired, &mut w.ln_e)
            }
        };
        if Bounder::prunes(b, thr) {
            w.stats.pruned += 1;
            ctx.progress.advance(below[node.depth + 1]);
            continue;
        }
        if w.expired {
            // Past the deadline the rest only contribute their bounds.
            open = open.max(b);
            continue;
        }
        w.prefix.push(c);
        let child = bounder.child(node, c);
        open = open.max(walk(ctx, w, &child, key * k + pos as u64, b));
        w.prefix.pop();
    }
    w.visit = visit;
    open
}

/// How [`walk`] bounds a node's children: by the box tree alone, when they
/// are leaves and there is one ([`Bounder::leaf_relax`]), or by the full
/// relaxation ([`Bounder::relax`]).
enum NodeRelax {
    Leaf(crate::tracking::bound::Relaxation),
    Full(crate::tracking::bound::Relaxation),
}

/// What an anytime search returns: the placements found, and what it
/// proved about the optimum.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// The best placements found, best first.
    pub best: Best,
    /// A certified upper bound the search itself established on every
    /// full placement's score, where it has one: the optimum for exhaustive
    /// search and finished exact search, the bound of the unexplored
    /// subtrees for exact search stopped by its deadline; `None` for greedy
    /// and refine (the caller has [`Bounder::upper_bound`]).
    pub bound: Option<f64>,
    /// Whether `best` is proved optimal.
    pub optimal: bool,
}

/// [`walk`] of a node whose children are leaves, for leaves that batch:
/// bound every child first, then score the survivors at once.
fn walk_batched(
    ctx: &Ctx<'_>,
    w: &mut Walk,
    node: &crate::tracking::bound::Node,
    key: u64,
    relax: &crate::tracking::bound::Relaxation,
) -> f64 {
    let (bounder, below) = (ctx.bounder, ctx.below);
    let m = below.len() - 1;
    let allowed = bounder.problem().allowed(node.depth);
    let thr = threshold(&w.top, w.top_k, ctx.shared);
    let mut children = std::mem::take(&mut w.children);
    children.clear();
    for (pos, &c) in allowed.iter().enumerate() {
        w.stats.bounded += 1;
        let b = bounder.child_bound(node, relax, c, thr, false, &mut w.ln_e);
        if Bounder::prunes(b, thr) {
            w.stats.pruned += 1;
            ctx.progress.advance(below[m - 1]);
        } else {
            children.push((pos as u32, c));
        }
    }
    let floor = thr - crate::tracking::bound::PRUNE_MARGIN * thr.abs();
    let offered =
        ctx.leaves.offer_children(&mut w.prefix, key, &children, allowed.len() as u64, &mut w.top, floor, &mut w.buf);
    let scored = children.len() as u64 * below[m - 1];
    w.children = children;
    if let Err(e) = offered {
        w.error = Some(e);
        w.expired = true;
        return f64::INFINITY;
    }
    w.stats.evaluated += scored;
    ctx.progress.advance(scored);
    if w.top_k == 1
        && let Some((s, _)) = w.top.best()
        && ctx.shared.raise(s)
    {
        ctx.progress.standing(s, ctx.root_bound);
    }
    f64::NEG_INFINITY
}

/// Runs `search`.
pub fn run(
    search: Search,
    backend: &dyn Backend,
    problem: &Problem,
    top_k: usize,
    progress: &dyn Progress,
) -> Result<Best> {
    Ok(run_until(search, backend, problem, top_k, Deadline::NONE, progress)?.best)
}

/// Runs `search` with a deadline, which refine and exact honour (greedy
/// always completes inside them); greedy and exhaustive take none.
///
/// Exact search under a deadline is anytime: it starts from refine's
/// placement, and when the deadline passes it returns the better of that and
/// the best it has scored, with the bound of what it left unexplored.
pub fn run_until(
    search: Search,
    backend: &dyn Backend,
    problem: &Problem,
    top_k: usize,
    deadline: Deadline,
    progress: &dyn Progress,
) -> Result<Outcome> {
    if deadline.0.is_some() && matches!(search, Search::Greedy | Search::Exhaustive) {
        return Err(crate::Error::invalid(
            "deadline",
            format!("applies to refine and exact search, not {}", search.name()),
        ));
    }
    let single = problem.n_sensors() == 1;
    match search {
        Search::Greedy => {
            Ok(Outcome { best: greedy(backend, problem, top_k, progress)?, bound: None, optimal: single })
        }
        Search::Exhaustive => {
            let best = exhaustive(backend, problem, top_k, progress)?;
            let bound = Some(best.ranked[0].scores.score);
            Ok(Outcome { best, bound, optimal: true })
        }
        Search::Refine => {
            let best = refine_until(backend, problem, top_k, deadline, progress)?;
            Ok(Outcome { best, bound: None, optimal: single })
        }
        Search::Exact => {
            let start = refine_until(backend, problem, 1, deadline, progress)?;
            let incumbent = start.ranked[0].scores.score;
            let (best, stats) = exact_until(backend, problem, top_k, incumbent, deadline, progress)?;
            let evaluated = best.evaluated + start.evaluated;
            if stats.finished() {
                let bound = Some(best.ranked[0].scores.score);
                return Ok(Outcome { best: Best { ranked: best.ranked, evaluated }, bound, optimal: true });
            }
            // Stopped: pruned subtrees score below the incumbent or the best
            // found, the rest below their bounds (rounded outward as
            // `Bounder::upper_bound` is).
            let found = best.ranked.first().map_or(f64::NEG_INFINITY, |r| r.scores.score);
            let ranked = if found >= incumbent { best.ranked } else { start.ranked };
            let b = stats.open_bound.max(found).max(incumbent);
            let bound = Some(b + crate::tracking::bound::PRUNE_MARGIN * b.abs().max(f64::MIN_POSITIVE));
            Ok(Outcome { best: Best { ranked, evaluated }, bound, optimal: false })
        }
    }
}
