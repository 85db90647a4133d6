//! Greedy search (paper III-A/B, eq. 24–31): one sensor at a time, each
//! taking the candidate that maximises the score of the sensors fixed so far.

use crate::error::Result;
use crate::progress::Progress;
use crate::tracking::problem::Problem;
use crate::tracking::scorer::{Backend, Best, Ranked, SearchSpace};
use crate::tracking::sweeps::sweeps;

/// Greedy search (eq. 24–31): for `j = 0..M`, sensor `j` takes the candidate
/// maximising `I(c_0, …, c_j)` with the earlier sensors fixed and the later
/// ones absent. The `top_k` list holds the best completions of the last stage.
pub fn greedy(backend: &dyn Backend, problem: &Problem, top_k: usize, progress: &dyn Progress) -> Result<Best> {
    greedy_from(backend, problem, Vec::new(), top_k, progress)
}

/// Greedy search continued from sensors `0..prefix.len()` already fixed.
/// Each stage is one [`Sweeps::extend`] of the backend's sweeps, which keep
/// the fixed sensors' sums where the backend can (cpu), so that a stage
/// costs its candidates only and the search is linear in the sensors.
pub(super) fn greedy_from(
    backend: &dyn Backend,
    problem: &Problem,
    prefix: Vec<u32>,
    top_k: usize,
    progress: &dyn Progress,
) -> Result<Best> {
    crate::tracking::scorer::check_top_k(top_k)?;
    let m = problem.n_sensors();
    if prefix.len() == m {
        // Through a search, so the scores are the backend's f64 ones.
        let space = SearchSpace { sensors: prefix.iter().map(|&c| vec![c]).collect() };
        return super::nonempty(backend.best(problem, &space, 1, progress)?);
    }
    let mut held = sweeps(backend, problem, prefix);
    for j in held.placement().len()..m {
        if j + 1 < m && problem.allowed(j).len() == 1 {
            // Its only allowed candidate maximises whatever the score: no
            // search, so a long run of such sensors costs no stage each.
            held.push(problem.allowed(j)[0]);
            continue;
        }
        let last = j + 1 == m;
        let stage = held.extend(if last { top_k } else { 1 }, progress)?;
        if stage.is_empty() {
            return super::nonempty(Best { ranked: Vec::new(), evaluated: held.evaluated(), scored: held.evaluated() });
        }
        if last {
            let ranked = stage
                .into_iter()
                .map(|(c, scores)| {
                    let mut placement = held.placement().to_vec();
                    placement.push(c);
                    Ranked { placement, scores }
                })
                .collect();
            // (A stage scores each of its candidates.)
            return Ok(Best { ranked, evaluated: held.evaluated(), scored: held.evaluated() });
        }
        held.push(stage[0].0);
    }
    unreachable!("a problem has at least one sensor")
}
