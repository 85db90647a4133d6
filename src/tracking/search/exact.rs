//! Exact search (beyond the paper): branch and bound over sensors `0..M` on
//! the certified bound of [`crate::tracking::bound`], with the exhaustive
//! search's own inner loop at the leaves, so it returns the placement
//! exhaustive search returns; anytime under a [`Deadline`].

use super::deadline::Deadline;
use crate::error::Result;
use crate::progress::Progress;
use crate::tracking::bound::Bounder;
use crate::tracking::problem::Problem;
use crate::tracking::scorer::{Backend, Best, Leaves, SearchSpace};
use crate::tracking::topk::{SharedMax, TopK};
use rayon::prelude::*;
use serde::Serialize;

/// What branch and bound did.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ExactStats {
    /// Full placements decided at the leaves (by a block bound or a score).
    pub evaluated: u64,
    /// Of those, the placements whose score was computed.
    pub scored: u64,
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
        ExactStats { evaluated: 0, scored: 0, bounded: 0, pruned: 0, open_bound: f64::NEG_INFINITY }
    }
}

impl ExactStats {
    /// Whether every subtree was scored or pruned: the result is optimal.
    pub fn finished(&self) -> bool {
        self.open_bound == f64::NEG_INFINITY
    }
}

/// Per-thread state of the branch-and-bound search.
struct Walker {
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

impl Walker {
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
    let (space, total) = checked(problem, top_k, incumbent)?;
    // Two sensors under a backend that bounds its own blocks: its search of
    // the whole space prunes as much as the walk would, without the
    // walk's preparation (on the paper scenario, 729² placements, about
    // 0.16 ms against 0.9 ms; 5–10× less up to 2.4·10⁸ placements, cpu).
    // Under a deadline only where even scoring every placement is quick.
    let two_bounded = problem.n_sensors() == 2
        && backend.bounds_blocks()
        && (deadline.0.is_none() || total <= BOUNDED_WHOLE_UNDER_DEADLINE);
    if total <= SCORE_ALL_BELOW || two_bounded {
        // Scoring every placement is exact search's result by definition,
        // and cheaper than bounding a handful: no walk as deep as the sensors.
        // Its top k are the search's, whatever the incumbent. A best below
        // the incumbent is an f32 backend's rounding (the caller keeps the
        // incumbent's placement), unless no placement can reach it at all.
        let best = backend.best(problem, &space, top_k, progress)?;
        let stats = ExactStats { evaluated: best.evaluated, scored: best.scored, ..ExactStats::default() };
        let found = best.ranked.first().map_or(f64::NEG_INFINITY, |r| r.scores.score);
        if found < incumbent && incumbent > problem.upper_bound() {
            return Err(crate::Error::SearchSpace(format!(
                "exact search found no placement reaching the incumbent {incumbent} among {total}"
            )));
        }
        return Ok((best, stats));
    }
    walk_pooled(backend, problem, &space, total, top_k, incumbent, deadline, progress)
}

/// [`exact_until`] by branch and bound alone, also where [`exact_until`]
/// searches the whole space instead (tiny spaces, two sensors on the cpu):
/// the walk itself, for its tests and benchmarks.
pub fn branch_and_bound(
    backend: &dyn Backend,
    problem: &Problem,
    top_k: usize,
    incumbent: f64,
    deadline: Deadline,
    progress: &dyn Progress,
) -> Result<(Best, ExactStats)> {
    let (space, total) = checked(problem, top_k, incumbent)?;
    walk_pooled(backend, problem, &space, total, top_k, incumbent, deadline, progress)
}

/// The full space of `problem` and its size, after the checks of the
/// arguments of [`exact_until`].
fn checked(problem: &Problem, top_k: usize, incumbent: f64) -> Result<(SearchSpace, u64)> {
    let space = SearchSpace::full(problem);
    let total = crate::tracking::scorer::check_best_args(problem, &space, top_k)?;
    if incumbent.is_nan() || incumbent == f64::INFINITY {
        return Err(crate::Error::SearchSpace(format!(
            "the incumbent of exact search must be finite or −∞, got {incumbent}"
        )));
    }
    Ok((space, total))
}

/// [`walk_all`], on threads with deep stacks past [`DEEP_SENSORS`].
#[allow(clippy::too_many_arguments)]
fn walk_pooled(
    backend: &dyn Backend,
    problem: &Problem,
    space: &SearchSpace,
    total: u64,
    top_k: usize,
    incumbent: f64,
    deadline: Deadline,
    progress: &dyn Progress,
) -> Result<(Best, ExactStats)> {
    if problem.n_sensors() > DEEP_SENSORS {
        // The walk recurses once per sensor: on threads of their own with a
        // stack to match, rather than the pool's (a stack overflow is an abort).
        let stack = (4 << 20) + problem.n_sensors() * 4096;
        let pool = rayon::ThreadPoolBuilder::new().stack_size(stack).build().map_err(|e| {
            crate::Error::SearchSpace(format!("exact search over {} sensors: {e}", problem.n_sensors()))
        })?;
        return pool.install(|| walk_all(backend, problem, space, total, top_k, incumbent, deadline, progress));
    }
    walk_all(backend, problem, space, total, top_k, incumbent, deadline, progress)
}

/// Spaces of at most this many placements are scored whole.
const SCORE_ALL_BELOW: u64 = 4096;

/// Two-sensor spaces of at most this many placements go to the backend's
/// block-bounded search even under a deadline (unpruned, about 10 ms).
const BOUNDED_WHOLE_UNDER_DEADLINE: u64 = 1 << 24;

/// Beyond this many sensors the walk runs on a pool with deep stacks.
const DEEP_SENSORS: usize = 512;

/// The branch and bound of [`exact_until`] on the current thread pool.
#[allow(clippy::too_many_arguments)]
fn walk_all(
    backend: &dyn Backend,
    problem: &Problem,
    space: &SearchSpace,
    total: u64,
    top_k: usize,
    incumbent: f64,
    deadline: Deadline,
    progress: &dyn Progress,
) -> Result<(Best, ExactStats)> {
    let leaves = backend.leaves(problem, space, top_k);
    let leaves = leaves.as_ref();
    let m = problem.n_sensors();
    // The allowed candidates (SPEC 1.7; all of them in the other forms).
    let counts: Vec<usize> = space.sensors.iter().map(Vec::len).collect();
    // Placements under one node at depth d: Π_{j ≥ d} K_j.
    let below: Vec<u64> = (0..=m).map(|d| counts[d..].iter().map(|&k| k as u64).product()).collect();
    let bounder = Bounder::new(problem);
    let shared = SharedMax::new(if top_k == 1 { incumbent } else { f64::NEG_INFINITY });
    let fresh = || Walker {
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
    let root_bound = if deadline.0.is_some() {
        let b = bounder.upper_bound();
        problem.keep_upper_bound(b);
        b
    } else {
        f64::INFINITY
    };
    progress.standing(incumbent, root_bound);
    let ctx = WalkContext { bounder: &bounder, leaves, shared: &shared, below: &below, progress, deadline, root_bound };
    let walks: Vec<Walker> = if m == 1 {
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
                if bounder.prunes(b, threshold(&w.top, top_k, &shared)) {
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
        stats.scored += w.stats.scored;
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
    Ok((Best { ranked: leaves.ranked(&top), evaluated: stats.evaluated, scored: stats.scored }, stats))
}

/// The score a subtree must be able to reach to be worth visiting.
#[inline]
fn threshold(top: &TopK, top_k: usize, shared: &SharedMax) -> f64 {
    let own = if top.len() < top_k { f64::NEG_INFINITY } else { top.threshold() };
    if top_k == 1 { own.max(shared.get()) } else { own }
}

/// What every node of one exact search shares.
struct WalkContext<'a> {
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
fn walk(ctx: &WalkContext<'_>, w: &mut Walker, node: &crate::tracking::bound::Node, key: u64, bound: f64) -> f64 {
    let (bounder, shared, below) = (ctx.bounder, ctx.shared, ctx.below);
    let m = below.len() - 1;
    let top_k = w.top_k;
    if w.expired(&ctx.deadline) {
        return bound;
    }
    if node.depth + 1 == m {
        // Only the last sensor is free: score its candidates exactly.
        let floor = threshold(&w.top, top_k, shared);
        let floor = floor - crate::tracking::bound::margin(bounder.problem(), floor);
        w.stats.scored += ctx.leaves.offer(&w.prefix, key, &mut w.top, floor, &mut w.buf);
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
    if k == 1 {
        // A sensor with one allowed candidate: its child has the node's own
        // bound (already above the threshold), so it is entered without
        // relaxing the node (on 1 000 sensors of which 3 were free, the
        // relaxations of the forced ones cost 90 s; exhaustive search 0.2 s).
        w.prefix.push(allowed[0]);
        let open = walk(ctx, w, &bounder.child(node, allowed[0]), key, bound);
        w.prefix.pop();
        return open;
    }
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
        if bounder.prunes(b, thr) {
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

/// [`walk`] of a node whose children are leaves, for leaves that batch:
/// bound every child first, then score the survivors at once.
fn walk_batched(
    ctx: &WalkContext<'_>,
    w: &mut Walker,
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
        if bounder.prunes(b, thr) {
            w.stats.pruned += 1;
            ctx.progress.advance(below[m - 1]);
        } else {
            children.push((pos as u32, c));
        }
    }
    let floor = thr - crate::tracking::bound::margin(bounder.problem(), thr);
    let offered =
        ctx.leaves.offer_children(&mut w.prefix, key, &children, allowed.len() as u64, &mut w.top, floor, &mut w.buf);
    let decided = children.len() as u64 * below[m - 1];
    w.children = children;
    match offered {
        Ok(scored) => w.stats.scored += scored,
        Err(e) => {
            w.error = Some(e);
            w.expired = true;
            return f64::INFINITY;
        }
    }
    w.stats.evaluated += decided;
    ctx.progress.advance(decided);
    if w.top_k == 1
        && let Some((s, _)) = w.top.best()
        && ctx.shared.raise(s)
    {
        ctx.progress.standing(s, ctx.root_bound);
    }
    f64::NEG_INFINITY
}
