//! Refine (beyond the paper): greedy, then coordinate ascent to a local
//! optimum in every single-sensor direction, restarted from one start per
//! object.

use super::deadline::Deadline;
use super::greedy::{greedy, greedy_from};
use crate::error::Result;
use crate::progress::Progress;
use crate::tracking::problem::Problem;
use crate::tracking::scorer::{Backend, Best, Ranked, SearchSpace};
use crate::tracking::sweeps::sweeps;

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
    let mut current = start.scores;
    let mut held = sweeps(backend, problem, start.placement);
    // The sensor whose move was last accepted (or that is known optimal
    // given the others): a sweep that comes back to it without another move
    // is done.
    let mut last_change = Some(m - 1);
    'sweeps: for _ in 0..MAX_REFINE_SWEEPS {
        for j in 0..m {
            if last_change == Some(j) || deadline.passed() {
                break 'sweeps;
            }
            if problem.allowed(j).len() == 1 {
                // A sensor with one allowed candidate cannot move: no search
                // (a long run of them stays linear in the sensors).
                continue;
            }
            if let Some((c, scores)) = held.improve(j, current.score, progress)? {
                held.set(j, c);
                current = scores;
                last_change = Some(j);
            }
        }
    }
    let evaluated = held.evaluated();
    Ok((Ranked { placement: held.placement().to_vec(), scores: current }, evaluated))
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
    // (Every placement an ascent evaluates it scores.)
    let (mut evaluated, mut scored) = (g.evaluated, g.scored);
    let (mut best, e) = coordinate_ascent_until(backend, problem, first.clone(), deadline, progress)?;
    (evaluated, scored) = (evaluated + e, scored + e);
    let mut starts: Vec<u32> = Vec::new();
    for i in 0..problem.n_objects() {
        let gain = |c: u32| problem.entry_det(0, c as usize, i);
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
        (evaluated, scored) = (evaluated + start.evaluated, scored + start.scored);
        let (local, e) = coordinate_ascent_until(backend, problem, start.ranked[0].clone(), deadline, progress)?;
        (evaluated, scored) = (evaluated + e, scored + e);
        if local.scores.score > best.scores.score {
            best = local;
        }
    }
    if best.placement == first.placement {
        return Ok(Best { ranked: g.ranked, evaluated, scored });
    }
    if top_k == 1 {
        return Ok(Best { ranked: vec![best], evaluated, scored });
    }
    let mut sensors: Vec<Vec<u32>> = best.placement.iter().map(|&c| vec![c]).collect();
    sensors[m - 1] = problem.allowed(m - 1).to_vec();
    let last = super::nonempty(backend.best(problem, &SearchSpace { sensors }, top_k, progress)?)?;
    Ok(Best { ranked: last.ranked, evaluated: evaluated + last.evaluated, scored: scored + last.scored })
}
