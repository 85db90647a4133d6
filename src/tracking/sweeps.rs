//! Single-sensor searches over a held placement: the stages of greedy search
//! (eq. 24–31) and the moves of coordinate ascent. Part of the scorer
//! contract ([`crate::tracking::scorer::Backend::sweeps`]).
//!
//! Each stage or move varies one sensor over its allowed candidates with
//! every other sensor held. Said as a [`SearchSpace`] with the held sensors
//! as single candidates ([`SpaceSweeps`], what every backend can do), a
//! stage costs the held sensors again, so greedy search over `M` sensors
//! costs `O(M²)`. A backend that keeps what the held sensors sum to
//! (the cpu backend's running sums) makes each stage cost its candidates
//! only, and the searches linear in `M`.

use crate::error::Result;
use crate::progress::Progress;
use crate::tracking::problem::Problem;
use crate::tracking::score::Scores;
use crate::tracking::scorer::{Backend, SearchSpace};

/// A placement of sensors `0..len` held by a backend, searched one sensor
/// at a time.
pub trait Sweeps {
    /// The sensors held (`0..len`), their candidates.
    fn placement(&self) -> &[u32];

    /// One greedy stage: the `top_k` best candidates of sensor `len` over
    /// its allowed ones, with sensors `0..len` held and the later ones
    /// absent (SPEC 1.5), best first (ties to the smaller candidate), each
    /// with the f64 scores of the extended placement. Empty when no
    /// candidate has a finite score.
    fn extend(&mut self, top_k: usize, progress: &dyn Progress) -> Result<Vec<(u32, Scores)>>;

    /// Holds sensor `len` at candidate `c`.
    fn push(&mut self, c: u32);

    /// One move of coordinate ascent: the candidate of sensor `j < len` that
    /// maximises the held placement's score with the others held, and its
    /// f64 scores, when that score is strictly above `current` (the held
    /// placement's own); `None` otherwise.
    fn improve(&mut self, j: usize, current: f64, progress: &dyn Progress) -> Result<Option<(u32, Scores)>>;

    /// Holds sensor `j < len` at candidate `c`.
    fn set(&mut self, j: usize, c: u32);

    /// Placements evaluated so far.
    fn evaluated(&self) -> u64;
}

/// The sweeps of a backend (its own where it has them, else
/// [`SpaceSweeps`]) starting from `placement`.
pub fn sweeps<'a>(backend: &'a dyn Backend, problem: &'a Problem, placement: Vec<u32>) -> Box<dyn Sweeps + 'a> {
    match backend.sweeps(problem, &placement) {
        Some(own) => own,
        None => Box::new(SpaceSweeps::new(backend, problem, placement)),
    }
}

/// [`Sweeps`] by [`Backend::best`] on the space of each stage or move: the
/// held sensors as single candidates.
pub struct SpaceSweeps<'a> {
    backend: &'a dyn Backend,
    problem: &'a Problem,
    placement: Vec<u32>,
    /// The held placement as a space, kept from call to call.
    space: SearchSpace,
    evaluated: u64,
}

impl<'a> SpaceSweeps<'a> {
    /// Sweeps of `backend` from `placement`.
    pub fn new(backend: &'a dyn Backend, problem: &'a Problem, placement: Vec<u32>) -> SpaceSweeps<'a> {
        let space = SearchSpace { sensors: placement.iter().map(|&c| vec![c]).collect() };
        SpaceSweeps { backend, problem, placement, space, evaluated: 0 }
    }
}

impl Sweeps for SpaceSweeps<'_> {
    fn placement(&self) -> &[u32] {
        &self.placement
    }

    fn extend(&mut self, top_k: usize, progress: &dyn Progress) -> Result<Vec<(u32, Scores)>> {
        let j = self.placement.len();
        self.space.sensors.push(self.problem.allowed(j).to_vec());
        let best = self.backend.best(self.problem, &self.space, top_k, progress);
        self.space.sensors.pop();
        let best = best?;
        self.evaluated += best.evaluated;
        Ok(best.ranked.into_iter().map(|r| (r.placement[j], r.scores)).collect())
    }

    fn push(&mut self, c: u32) {
        self.placement.push(c);
        self.space.sensors.push(vec![c]);
    }

    fn improve(&mut self, j: usize, current: f64, progress: &dyn Progress) -> Result<Option<(u32, Scores)>> {
        let held = std::mem::replace(&mut self.space.sensors[j], self.problem.allowed(j).to_vec());
        let best = self.backend.best(self.problem, &self.space, 1, progress);
        self.space.sensors[j] = held;
        let best = super::search::nonempty(best?)?;
        self.evaluated += best.evaluated;
        let top = best.ranked.into_iter().next().expect("nonempty");
        Ok((top.scores.score > current).then(|| (top.placement[j], top.scores)))
    }

    fn set(&mut self, j: usize, c: u32) {
        self.placement[j] = c;
        self.space.sensors[j] = vec![c];
    }

    fn evaluated(&self) -> u64 {
        self.evaluated
    }
}
