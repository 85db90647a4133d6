//! Placement search (SPEC 1.5), written once on top of the two backend
//! primitives: greedy sensor-by-sensor search (paper III-A/B, eq. 24–31) and
//! streaming exhaustive search.

use crate::backend::{Backend, Best, Progress, SearchSpace};
use crate::error::Result;
use crate::problem::Problem;
use serde::Serialize;
use std::str::FromStr;

/// A search strategy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Search {
    /// Fix sensor 0, then 1, …, each maximising `I` of the sensors fixed so
    /// far (eq. 24–31). `M · K` evaluations.
    Greedy,
    /// Maximise `I` over every full placement. `K^M` evaluations.
    Exhaustive,
}

impl Search {
    /// The lowercase name.
    pub fn name(self) -> &'static str {
        match self {
            Search::Greedy => "greedy",
            Search::Exhaustive => "exhaustive",
        }
    }
}

impl FromStr for Search {
    type Err = crate::Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "greedy" => Ok(Search::Greedy),
            "exhaustive" => Ok(Search::Exhaustive),
            other => {
                Err(crate::Error::invalid("search", format!("unknown search {other:?}; expected greedy or exhaustive")))
            }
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
    let m = problem.n_sensors();
    let mut prefix: Vec<u32> = Vec::with_capacity(m);
    let mut evaluated = 0;
    for j in 0..m {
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
    }
}
