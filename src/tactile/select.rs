//! Contact selection (eq. 60): choose `k` sites maximising
//! `ln det(J + Σ_{s∈S} A_s)`, greedily (one site at a time, re-scoring with
//! the chosen ones included) or exhaustively over every `k`-subset, on any
//! [`SubsetScorer`] backend (see [`crate::backend::create`]).

use super::problem::{ContactProblem, binomial, free_sites, ln_det_reference};
use crate::error::{Error, Result};
use crate::progress::{NoProgress, Progress};
use crate::tactile::scorer::SubsetScorer;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

/// The best subset a backend found.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Selection {
    /// Site indices, in the order chosen (greedy) or increasing (exhaustive).
    pub sites: Vec<usize>,
    /// `ln det(J + Σ A_s)`, f64.
    pub ln_det: f64,
    /// Subsets scored.
    pub evaluated: u64,
}

/// A selection strategy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum Strategy {
    /// One site at a time, each maximising eq. 60 with the chosen ones included.
    Greedy,
    /// The best `k`-subset.
    Exhaustive,
    /// `k` distinct sites uniformly at random (the baseline).
    Random,
}

impl Strategy {
    /// All strategies, in report order.
    pub const ALL: [Strategy; 3] = [Strategy::Greedy, Strategy::Exhaustive, Strategy::Random];

    /// The lowercase name.
    pub fn name(self) -> &'static str {
        match self {
            Strategy::Greedy => "greedy",
            Strategy::Exhaustive => "exhaustive",
            Strategy::Random => "random",
        }
    }
}

impl std::str::FromStr for Strategy {
    type Err = Error;
    fn from_str(s: &str) -> Result<Strategy> {
        match s {
            "greedy" => Ok(Strategy::Greedy),
            "exhaustive" => Ok(Strategy::Exhaustive),
            "random" => Ok(Strategy::Random),
            other => Err(Error::invalid(
                "strategy",
                format!("unknown strategy {other:?}; expected greedy, exhaustive, random or all"),
            )),
        }
    }
}

/// Chooses `k` sites with `strategy` on `backend` (`rng` only for random).
pub fn select(
    strategy: Strategy,
    backend: &dyn SubsetScorer,
    problem: &ContactProblem,
    k: usize,
    rng: &mut ChaCha8Rng,
) -> Result<Selection> {
    select_with(strategy, backend, problem, k, rng, &NoProgress)
}

/// The subsets a selection of `k` of `n` sites scores: `C(n, k)` exhaustive,
/// `n + (n − 1) + … + (n − k + 1)` greedy, none random (saturating).
pub fn subsets_scored(strategy: Strategy, n: usize, k: usize) -> u64 {
    match strategy {
        Strategy::Exhaustive => binomial(n, k),
        Strategy::Greedy => (0..k.min(n)).fold(0u64, |acc, i| acc.saturating_add((n - i) as u64)),
        Strategy::Random => 0,
    }
}

/// [`select`], advancing `progress` by the subsets scored.
pub fn select_with(
    strategy: Strategy,
    backend: &dyn SubsetScorer,
    problem: &ContactProblem,
    k: usize,
    rng: &mut ChaCha8Rng,
    progress: &dyn Progress,
) -> Result<Selection> {
    let (sites, evaluated) = match strategy {
        Strategy::Exhaustive => backend.best_subset_with(problem, &[], k, progress)?,
        Strategy::Greedy => {
            let mut chosen = Vec::with_capacity(k);
            let mut evaluated = 0;
            for _ in 0..k {
                let (s, e) = backend.best_subset_with(problem, &chosen, 1, progress)?;
                chosen.push(s[0]);
                evaluated += e;
            }
            (chosen, evaluated)
        }
        Strategy::Random => {
            free_sites(problem, &[], k)?;
            // k distinct sites, uniformly (rand's index sampling), in the order drawn.
            (rand::seq::index::sample(rng, problem.len(), k).into_vec(), 0)
        }
    };
    let ln_det = ln_det_reference(problem, &sites);
    Ok(Selection { sites, ln_det, evaluated })
}
