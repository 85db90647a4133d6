//! Placement search (SPEC 1.5), written once on top of the two backend
//! primitives ([`crate::tracking::scorer::Backend`]):
//!
//! * [`greedy`](mod@greedy) — sensor by sensor (paper III-A/B, eq. 24–31);
//! * [`exhaustive`] — every placement, streamed by the backend;
//! * [`refine`](mod@refine) — beyond the paper: greedy, then coordinate ascent;
//! * [`exact`](mod@exact) — beyond the paper: branch and bound on the certified
//!   bound of [`crate::tracking::bound`];
//! * [`deadline`] — the wall-clock limit that makes refine and exact anytime.

pub mod deadline;
pub mod exact;
pub mod greedy;
pub mod refine;

pub use deadline::Deadline;
pub use exact::{ExactStats, branch_and_bound, exact, exact_until};
pub use greedy::greedy;
pub use refine::{MAX_REFINE_SWEEPS, coordinate_ascent, coordinate_ascent_until, refine, refine_until};

use crate::error::Result;
use crate::progress::Progress;
use crate::tracking::problem::Problem;
use crate::tracking::scorer::{Backend, Best, Ranked, SearchSpace};
use serde::Serialize;
use std::str::FromStr;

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
    nonempty(backend.best(problem, &SearchSpace::full(problem), top_k, progress)?)
}

/// `best`, or an error when it holds no placement: a backend keeps only
/// placements with a finite score, so none means that every placement's
/// score left the f64 range (a scenario at the edge of what validation
/// lets through), which a search must report rather than index into.
pub(crate) fn nonempty(best: Best) -> Result<Best> {
    if best.ranked.is_empty() {
        return Err(crate::Error::Numerical(format!(
            "no placement of the {} evaluated has a finite score (the scenario's numbers are beyond the range the \
             scores can represent)",
            best.evaluated
        )));
    }
    Ok(best)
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
    /// and refine (the caller has [`crate::tracking::bound::Bounder::upper_bound`]).
    pub bound: Option<f64>,
    /// Whether `best` is proved optimal.
    pub optimal: bool,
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
            Ok(certified(backend, problem, best))
        }
        Search::Refine => {
            let best = refine_until(backend, problem, top_k, deadline, progress)?;
            Ok(Outcome { best, bound: None, optimal: single })
        }
        Search::Exact => {
            // Refine's own top-k (its placements' completions in the last
            // sensor) stands in for what exact search did not reach.
            let start = refine_until(backend, problem, top_k, deadline, progress)?;
            let incumbent = start.ranked[0].scores.score;
            let (best, stats) = exact_until(backend, problem, top_k, incumbent, deadline, progress)?;
            let (evaluated, scored) = (best.evaluated + start.evaluated, best.scored + start.scored);
            if stats.finished() {
                // (Refine's placements are among the exact top k, with the
                // same scores, on an f64 backend; an f32 one may have ranked
                // one of them below what it kept.)
                let ranked = merge_ranked(nonempty(best)?.ranked, start.ranked, top_k);
                return Ok(certified(backend, problem, Best { ranked, evaluated, scored }));
            }
            // Stopped: pruned subtrees score below the incumbent or the best
            // found, the rest below their bounds (rounded outward as
            // `Bounder::upper_bound` is).
            let found = best.ranked.first().map_or(f64::NEG_INFINITY, |r| r.scores.score);
            let ranked = merge_ranked(best.ranked, start.ranked, top_k);
            debug_assert!(ranked[0].scores.score >= found.max(incumbent));
            let b = stats.open_bound.max(found).max(incumbent);
            let bound = Some(crate::tracking::bound::outward(problem, b));
            Ok(Outcome { best: Best { ranked, evaluated, scored }, bound, optimal: false })
        }
    }
}

/// The outcome of a search that scored or bounded every placement: the
/// optimum, its own bound, on a backend that decides in f64; on an f32 one,
/// not proved optimal, its bound the pick's score widened by
/// [`Backend::score_tolerance`] (rounded outward).
fn certified(backend: &dyn Backend, problem: &Problem, best: Best) -> Outcome {
    let score = best.ranked[0].scores.score;
    let tol = backend.score_tolerance(problem, &best.ranked[0].scores);
    if tol > 0.0 {
        let bound = Some(crate::tracking::bound::outward(problem, score + tol));
        return Outcome { best, bound, optimal: false };
    }
    Outcome { best, bound: Some(score), optimal: true }
}

/// The `top_k` best of two ranked lists of real placements, each placement
/// once, best first, ties to the lexicographically smallest placement (the
/// order of [`Best::ranked`]).
fn merge_ranked(a: Vec<Ranked>, b: Vec<Ranked>, top_k: usize) -> Vec<Ranked> {
    let mut all: Vec<Ranked> = a.into_iter().chain(b).collect();
    all.sort_by(|x, y| y.scores.score.total_cmp(&x.scores.score).then_with(|| x.placement.cmp(&y.placement)));
    let mut seen = std::collections::HashSet::new();
    all.retain(|r| seen.insert(r.placement.clone()));
    all.truncate(top_k);
    all
}
