//! Greedy search (paper III-A/B, eq. 24–31): one sensor at a time, each
//! taking the candidate that maximises the score of the sensors fixed so far.

use crate::error::Result;
use crate::progress::Progress;
use crate::tracking::problem::Problem;
use crate::tracking::scorer::{Backend, Best, SearchSpace};

/// Greedy search (eq. 24–31): for `j = 0..M`, sensor `j` takes the candidate
/// maximising `I(c_0, …, c_j)` with the earlier sensors fixed and the later
/// ones absent. The `top_k` list holds the best completions of the last stage.
pub fn greedy(backend: &dyn Backend, problem: &Problem, top_k: usize, progress: &dyn Progress) -> Result<Best> {
    greedy_from(backend, problem, Vec::new(), top_k, progress)
}

/// Greedy search continued from sensors `0..prefix.len()` already fixed.
pub(super) fn greedy_from(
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
        return super::nonempty(backend.best(problem, &space, 1, progress)?);
    }
    // One space, grown a sensor per stage (the fixed ones as single
    // candidates), rather than one built afresh for every stage.
    let mut space = SearchSpace { sensors: prefix.iter().map(|&c| vec![c]).collect() };
    for j in prefix.len()..m {
        if j + 1 < m && problem.allowed(j).len() == 1 {
            // Its only allowed candidate maximises whatever the score: no
            // search, so a long run of such sensors costs no stage each.
            prefix.push(problem.allowed(j)[0]);
            space.sensors.push(vec![problem.allowed(j)[0]]);
            continue;
        }
        let k = if j + 1 == m { top_k } else { 1 };
        space.sensors.push(problem.allowed(j).to_vec());
        let stage = super::nonempty(backend.best(problem, &space, k, progress)?)?;
        evaluated += stage.evaluated;
        if j + 1 == m {
            return Ok(Best { ranked: stage.ranked, evaluated });
        }
        let chosen = stage.ranked[0].placement[j];
        prefix.push(chosen);
        *space.sensors.last_mut().expect("pushed above") = vec![chosen];
    }
    unreachable!("a problem has at least one sensor")
}
