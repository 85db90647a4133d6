//! The tracking application's scorer contract, which every backend
//! implements and the searches ([`crate::tracking::search`]) are written
//! once on top of:
//!
//! * [`Backend::score_batch`] scores given placements (SPEC 1.4);
//! * [`Backend::best`] finds the best placement (or the top k) of a
//!   [`SearchSpace`], streamed, so scores are never all held in memory;
//! * [`Backend::leaves`] is the innermost loop of exact search ([`Leaves`]).

use crate::error::{Error, Result};
use crate::progress::Progress;
use crate::tracking::problem::Problem;
use crate::tracking::score::Scores;
use crate::tracking::sweeps::Sweeps;
use crate::tracking::topk::TopK;
use rayon::prelude::*;
use serde::Serialize;

/// The largest `k` a top-k request may ask for.
pub const MAX_TOP_K: usize = 100_000;

/// A set of placements: for each of the first `M'` sensors, the candidate
/// indices it may take (sorted, distinct). Sensors after `M'` are absent from
/// both score terms (as inside greedy search, SPEC 1.5).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SearchSpace {
    /// `sensors[j]`: the allowed candidates of sensor `j`.
    pub sensors: Vec<Vec<u32>>,
}

impl SearchSpace {
    /// Every full placement of `problem` that its form allows (exhaustive
    /// search): every candidate, or in the constrained form each sensor's
    /// allowed ones (SPEC 1.7).
    pub fn full(problem: &Problem) -> SearchSpace {
        SearchSpace { sensors: (0..problem.n_sensors()).map(|j| problem.allowed(j).to_vec()).collect() }
    }

    /// Sensors `0..prefix.len()` fixed to `prefix`, sensor `prefix.len()`
    /// free over its allowed candidates, later sensors absent: one stage of
    /// greedy search (eq. 24–31; SPEC 1.7).
    pub fn greedy_stage(problem: &Problem, prefix: &[u32]) -> SearchSpace {
        let j = prefix.len();
        let mut sensors: Vec<Vec<u32>> = prefix.iter().map(|&c| vec![c]).collect();
        sensors.push(problem.allowed(j).to_vec());
        SearchSpace { sensors }
    }

    /// Number of placements, or an error if it does not fit in a `u64`.
    pub fn count(&self) -> Result<u64> {
        self.sensors
            .iter()
            .try_fold(1u64, |acc, s| acc.checked_mul(s.len() as u64))
            .ok_or_else(|| Error::SearchSpace(format!("{} placements overflow a 64-bit count", self.size_text())))
    }

    /// The space's size as a product of candidate counts, runs of equal
    /// counts as powers (`27^2500`, `3 × 27^2`), so that a space of
    /// thousands of sensors is described in a line.
    fn size_text(&self) -> String {
        let mut runs: Vec<(usize, usize)> = Vec::new();
        for s in &self.sensors {
            match runs.last_mut() {
                Some((k, n)) if *k == s.len() => *n += 1,
                _ => runs.push((s.len(), 1)),
            }
        }
        let text: Vec<String> =
            runs.iter().map(|&(k, n)| if n == 1 { k.to_string() } else { format!("{k}^{n}") }).collect();
        crate::error::shortened(text.join(" × "))
    }

    /// Checks the space against `problem`.
    pub fn validate(&self, problem: &Problem) -> Result<()> {
        if self.sensors.is_empty() || self.sensors.len() > problem.n_sensors() {
            return Err(Error::SearchSpace(format!(
                "covers {} sensors, expected 1 to {}",
                self.sensors.len(),
                problem.n_sensors()
            )));
        }
        for (j, s) in self.sensors.iter().enumerate() {
            let n = problem.sensor(j).candidates.len() as u32;
            if s.is_empty() {
                return Err(Error::SearchSpace(format!("sensor {j} has no candidate")));
            }
            if !s.windows(2).all(|w| w[0] < w[1]) || *s.last().unwrap() >= n {
                return Err(Error::SearchSpace(format!(
                    "sensor {j}: candidates must be sorted, distinct and below {n}"
                )));
            }
        }
        self.count().map(|_| ())
    }

    /// The placement with linear index `key` (mixed radix, last sensor
    /// fastest). Keys order placements lexicographically by candidate index.
    pub fn decode(&self, key: u64) -> Vec<u32> {
        let mut out = vec![0; self.sensors.len()];
        self.decode_into(key, &mut out);
        out
    }

    /// [`SearchSpace::decode`] into a caller's buffer of length `M'`.
    #[inline]
    pub fn decode_into(&self, mut key: u64, out: &mut [u32]) {
        for (j, s) in self.sensors.iter().enumerate().rev() {
            let n = s.len() as u64;
            out[j] = s[(key % n) as usize];
            key /= n;
        }
    }
}

/// A flat batch of placements of equal width `M'` (`indices.len() = n · M'`).
#[derive(Debug, Clone, Copy)]
pub struct Batch<'a> {
    /// Sensors per placement (the first `width` sensors).
    pub width: usize,
    /// Candidate indices, placement after placement.
    pub indices: &'a [u32],
}

impl<'a> Batch<'a> {
    /// Wraps `indices` as placements of `width` sensors.
    pub fn new(width: usize, indices: &'a [u32]) -> Batch<'a> {
        Batch { width, indices }
    }

    /// Number of placements.
    pub fn len(&self) -> usize {
        self.indices.len().checked_div(self.width).unwrap_or(0)
    }

    /// Whether the batch is empty.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Placement `k`.
    pub fn get(&self, k: usize) -> &'a [u32] {
        &self.indices[k * self.width..(k + 1) * self.width]
    }

    /// Checks shape and every index against `problem`.
    pub fn validate(&self, problem: &Problem) -> Result<()> {
        if self.width == 0 || self.width > problem.n_sensors() {
            return Err(Error::Placement {
                index: 0,
                message: format!("width {} not in 1..={}", self.width, problem.n_sensors()),
            });
        }
        if !self.indices.len().is_multiple_of(self.width) {
            return Err(Error::Placement {
                index: self.len(),
                message: format!("{} indices do not split into placements of {}", self.indices.len(), self.width),
            });
        }
        // The first bad placement, looked for on every thread.
        let first_bad = (0..self.len())
            .into_par_iter()
            .with_min_len(1 << 14)
            .find_first(|&k| problem.check_placement(self.get(k)).is_err());
        match first_bad {
            Some(k) => problem.check_placement(self.get(k)).map_err(|message| Error::Placement { index: k, message }),
            None => Ok(()),
        }
    }
}

/// Where batch scoring writes ([`Backend::score_into`]): a column per
/// value, each the batch's length; the score always, the components only
/// where the caller asks for them (what is not asked for is not computed:
/// the paper form's score needs no logarithm).
pub struct Columns<'a> {
    /// The scores `I` (SPEC 1.4).
    pub score: &'a mut [f64],
    /// `ln E_all`, when asked for.
    pub ln_e_all: Option<&'a mut [f64]>,
    /// `E_a`, when asked for.
    pub e_assoc: Option<&'a mut [f64]>,
}

impl Columns<'_> {
    /// Copies `scores` in (for backends that score into [`Scores`]).
    pub fn fill(&mut self, scores: &[Scores]) {
        for (k, s) in scores.iter().enumerate() {
            self.score[k] = s.score;
            if let Some(c) = self.ln_e_all.as_deref_mut() {
                c[k] = s.ln_e_all;
            }
            if let Some(c) = self.e_assoc.as_deref_mut() {
                c[k] = s.e_assoc;
            }
        }
    }

    /// The columns cut into chunks of `size` placements, side by side (the
    /// last may be shorter), for writing the chunks in parallel.
    pub fn chunks_mut(&mut self, size: usize) -> Vec<Columns<'_>> {
        let mut ln = self.ln_e_all.as_deref_mut().map(|c| c.chunks_mut(size));
        let mut assoc = self.e_assoc.as_deref_mut().map(|c| c.chunks_mut(size));
        self.score
            .chunks_mut(size)
            .map(|score| Columns {
                score,
                ln_e_all: ln.as_mut().and_then(|c| c.next()),
                e_assoc: assoc.as_mut().and_then(|c| c.next()),
            })
            .collect()
    }

    /// Checks that every column holds `n` values.
    pub fn check(&self, n: usize) -> Result<()> {
        let lens =
            [Some(self.score.len()), self.ln_e_all.as_ref().map(|c| c.len()), self.e_assoc.as_ref().map(|c| c.len())];
        if let Some(len) = lens.into_iter().flatten().find(|&l| l != n) {
            return Err(Error::invalid("out", format!("a column holds {len} values for {n} placements")));
        }
        Ok(())
    }
}

/// One ranked placement.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Ranked {
    /// Candidate index of each included sensor.
    pub placement: Vec<u32>,
    /// Its f64 scores.
    pub scores: Scores,
}

/// The result of [`Backend::best`].
#[derive(Debug, Clone, PartialEq)]
pub struct Best {
    /// Best first; ties broken by the lexicographically smallest placement.
    pub ranked: Vec<Ranked>,
    /// Placements evaluated: decided, by a bound or by their score.
    pub evaluated: u64,
    /// Of those, the placements whose score was computed (in any
    /// arithmetic; the rest a bound decided without scoring them): at most
    /// `evaluated`.
    pub scored: u64,
}

/// A scoring backend.
pub trait Backend: Send + Sync {
    /// Short name (`"cpu"`, `"reference"`, …).
    fn name(&self) -> &'static str;

    /// Human-readable description (threads, device, driver).
    fn describe(&self) -> String {
        self.name().to_string()
    }

    /// Device queue submissions so far (dispatches and readbacks), for a
    /// backend with a device (gpu); `None` for the host backends. A plan
    /// reports the difference over its call ([`crate::Plan::submits`]).
    fn submits(&self) -> Option<u64> {
        None
    }

    /// The f64 scores of every placement in `batch`.
    fn score_batch(&self, problem: &Problem, batch: Batch<'_>) -> Result<Vec<Scores>>;

    /// The f64 scores of every placement in `batch` into `out` (the
    /// columns asked for only). By default through [`Self::score_batch`].
    fn score_into(&self, problem: &Problem, batch: Batch<'_>, mut out: Columns<'_>) -> Result<()> {
        out.check(batch.len())?;
        out.fill(&self.score_batch(problem, batch)?);
        Ok(())
    }

    /// The `top_k` best placements of `space` (1 ≤ top_k ≤ [`MAX_TOP_K`]).
    fn best(&self, problem: &Problem, space: &SearchSpace, top_k: usize, progress: &dyn Progress) -> Result<Best>;

    /// The innermost loop of exact search over `space` (branch and bound
    /// fixes every other sensor). The `cpu` backend's scores in f64 and is
    /// lent by backends without a loop of their own; `gpu` batches them
    /// ([`Leaves::offer_children`]).
    fn leaves<'a>(&'a self, problem: &'a Problem, space: &'a SearchSpace, top_k: usize) -> Box<dyn Leaves + 'a>;

    /// How far below the f64 optimum the f64 score of a placement this
    /// backend's searches picked (scoring `scores`) may lie: 0 for a
    /// backend that decides in f64 (the default), so exhaustive and
    /// finished exact search are proved optimal; an f32 backend's twice
    /// SPEC 3's tolerance (the pick's and the optimum's), by which their
    /// certificate is widened, and they claim no optimality.
    fn score_tolerance(&self, _problem: &Problem, _scores: &Scores) -> f64 {
        0.0
    }

    /// Whether [`Self::best`] bounds blocks of placements itself, pruning
    /// most of a two-sensor space: exact search of two sensors is then this
    /// search, which costs less than preparing the certified bounds
    /// (`false` by default).
    fn bounds_blocks(&self) -> bool {
        false
    }

    /// The single-sensor searches of greedy search and coordinate ascent
    /// from `placement` ([`Sweeps`]), where the backend has its own that
    /// cost a stage its candidates only; `None` (the default) for
    /// [`crate::tracking::sweeps::SpaceSweeps`], which asks [`Self::best`].
    fn sweeps<'a>(&'a self, _problem: &'a Problem, _placement: &[u32]) -> Option<Box<dyn Sweeps + 'a>> {
        None
    }
}

/// The innermost loop of exhaustive search under a fixed prefix: every
/// candidate of the last sensor, for searches that choose the outer
/// prefixes themselves (branch and bound).
pub trait Leaves: Sync {
    /// Candidates of the last sensor.
    fn len(&self) -> usize;

    /// Whether the last sensor has no candidate (never, for a valid space).
    fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Scores every last-sensor candidate after `outer` (all other sensors)
    /// that a bound does not rule out and offers those reaching `floor` to
    /// `top`; returns how many were scored ([`Best::scored`]). `outer_key`
    /// is the mixed-radix key of `outer`; `buf` is scratch space.
    fn offer(&self, outer: &[u32], outer_key: u64, top: &mut TopK, floor: f64, buf: &mut Vec<f64>) -> u64;

    /// The ranked placements of `top`, rescored exactly.
    fn ranked(&self, top: &TopK) -> Vec<Ranked>;

    /// Whether [`Self::offer_children`] is worth a batch: branch and bound
    /// then bounds every child of a node whose children are leaves first
    /// and hands the survivors over at once (a device dispatch per batch),
    /// instead of scoring each as soon as it is bounded (which lets the
    /// threshold rise between them).
    fn batches(&self) -> bool {
        false
    }

    /// Scores the leaves of the children `children` (`(position in the
    /// allowed list, candidate)` of the second-to-last sensor) of the node
    /// whose fixed sensors are `prefix` and whose key is `node_key`, and
    /// offers those reaching `floor` to `top`. `radix` is the number of
    /// allowed candidates of the second-to-last sensor. Returns how many
    /// placements were scored. By default one [`Self::offer`] per child.
    #[allow(clippy::too_many_arguments)]
    fn offer_children(
        &self,
        prefix: &mut Vec<u32>,
        node_key: u64,
        children: &[(u32, u32)],
        radix: u64,
        top: &mut TopK,
        floor: f64,
        buf: &mut Vec<f64>,
    ) -> Result<u64> {
        let mut scored = 0;
        for &(pos, c) in children {
            prefix.push(c);
            scored += self.offer(prefix, node_key * radix + pos as u64, top, floor, buf);
            prefix.pop();
        }
        Ok(scored)
    }
}

/// Twice SPEC 3's f32 tolerance around `scores`, in score units: of
/// `ln E_all` `10⁻⁴ max(1, |ln E_all|)` (relative, in the paper form's
/// `E_all`), of the gains `10⁻⁴` of their size. A search on an f32 device
/// picks a placement whose f64 score is within this of the f64 optimum.
pub fn f32_tolerance(problem: &Problem, scores: &Scores) -> f64 {
    let tol = 2e-4;
    let ln = tol * scores.ln_e_all.abs().max(1.0);
    if problem.score().log_space() {
        ln + tol * (scores.score - scores.ln_e_all).abs()
    } else {
        let e_all = scores.ln_e_all.exp();
        e_all * ln.exp_m1() + tol * (scores.score - e_all).abs()
    }
}

/// Checks the arguments of [`Backend::best`]; returns the space's size.
pub fn check_best_args(problem: &Problem, space: &SearchSpace, top_k: usize) -> Result<u64> {
    space.validate(problem)?;
    check_top_k(top_k)?;
    space.count()
}

/// Checks a top-k request: 1 to [`MAX_TOP_K`].
pub fn check_top_k(top_k: usize) -> Result<()> {
    if top_k == 0 || top_k > MAX_TOP_K {
        return Err(Error::SearchSpace(format!("top-k must be between 1 and {MAX_TOP_K}, got {top_k}")));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn top_k_keeps_best_with_lexicographic_ties() {
        let mut t = TopK::new(3);
        for (s, k) in [(1.0, 5), (3.0, 9), (3.0, 2), (0.5, 0), (2.0, 7), (3.0, 4)] {
            t.offer(s, k);
        }
        assert_eq!(t.sorted(), [(3.0, 2), (3.0, 4), (3.0, 9)]);
        let mut u = TopK::new(3);
        u.offer(4.0, 100);
        assert_eq!(t.merge(u).sorted(), [(4.0, 100), (3.0, 2), (3.0, 4)]);
    }

    #[test]
    fn decode_is_mixed_radix_last_fastest() {
        let s = SearchSpace { sensors: vec![vec![0, 2, 5], vec![1, 3]] };
        assert_eq!(s.count().unwrap(), 6);
        let all: Vec<_> = (0..6).map(|k| s.decode(k)).collect();
        assert_eq!(all, vec![vec![0, 1], vec![0, 3], vec![2, 1], vec![2, 3], vec![5, 1], vec![5, 3]]);
        let huge = SearchSpace { sensors: vec![(0..729).collect(); 7] };
        assert!(huge.count().unwrap_err().to_string().contains("overflow"));
    }
}
