//! The front door of tracking (paper Section IV): a scenario, prepared
//! once, with a backend; plans, batch scores, the closed loop and the study.

use crate::backend::{self, BackendChoice};

use crate::tracking::scorer::{Backend, Batch, Columns, Ranked};

use crate::error::{Error, Result};
use crate::progress::{NoProgress, Progress};
use crate::scenario::Scenario;
use crate::tracking::problem::Problem;
use crate::tracking::runs::{CsvSink, RunsReport, RunsSettings, run_all};
use crate::tracking::score::Scores;
use crate::tracking::search::{self, Search};
use crate::tracking::study::{GapRow, GapSettings};
use serde::Serialize;
use std::time::Instant;

/// A prepared scenario and a backend to score it with.
pub struct Engine {
    problem: Problem,
    backend: Box<dyn Backend>,
    fallback: Option<String>,
}

/// One sensor's part of a placement.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SensorChoice {
    /// Sensor index.
    pub sensor: usize,
    /// Candidate index (SPEC 1.3).
    pub candidate: u32,
    /// The joint angles that candidate moves to (`None` for a placement
    /// table, whose candidates are indices only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub joints: Option<[f64; 3]>,
}

/// The result of [`Engine::plan`].
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// The strategy used.
    pub search: Search,
    /// The backend's name.
    pub backend: &'static str,
    /// The chosen placement, one entry per sensor.
    pub placement: Vec<SensorChoice>,
    /// Its f64 scores.
    pub scores: Scores,
    /// The best placements found, best first (length = requested top-k).
    pub top: Vec<Ranked>,
    /// Placements evaluated: decided, by a bound or by their score.
    pub evaluated: u64,
    /// Of those, the placements whose score was computed (in any of the
    /// backend's arithmetics; the others a bound ruled out unscored): at
    /// most `evaluated`, and equal to it on the reference and the gpu,
    /// which score every placement of a space. A parallel search's count
    /// varies from run to run (how many its bounds rule out depends on when
    /// each thread's floor rises); its result does not.
    pub scored: u64,
    /// A certified upper bound on the best full placement's score: no
    /// placement scores more, so `upper_bound − score` bounds what a better
    /// search could still gain. The smaller of
    /// [`crate::tracking::bound::Bounder::upper_bound`] and what the search
    /// proved ([`search::Outcome::bound`]): the score itself when optimal.
    pub upper_bound: f64,
    /// The relative gap `(upper_bound − score) / |upper_bound|` (0 when
    /// optimal).
    pub gap: f64,
    /// Whether the placement is proved optimal (exhaustive search, exact
    /// search that finished, any search with one sensor).
    pub optimal: bool,
    /// Wall time of the whole plan, seconds: the search, the certified bound
    /// (computed on an engine's first plan that needs it, then kept) and
    /// the result.
    pub seconds: f64,
    /// The sensors that had no association-safe candidate (constrained
    /// form, SPEC 1.7; empty otherwise): the placement is fully
    /// association-safe when this is empty.
    pub unsafe_sensors: Vec<usize>,
    /// Device queue submissions during the call (dispatches and readbacks;
    /// gpu only, `None` on the host backends): each is one round trip's
    /// worth of fixed cost. Counted on the backend, so calls running at
    /// once on one engine share the count.
    pub submits: Option<u64>,
}

impl Plan {
    /// The JSON object of `activesense plan --json`:
    /// `{"search", "backend", "score", "ln_e_all", "e_assoc", "upper_bound", "gap", "optimal", "placement",
    /// "evaluated", "scored", "seconds", "unsafe_sensors"}`,
    /// plus `"top"` when more than one placement was requested and
    /// `"submits"` on the gpu.
    pub fn to_json(&self) -> serde_json::Value {
        let mut v = serde_json::json!({
            "search": self.search.name(),
            "backend": self.backend,
            "score": self.scores.score,
            "ln_e_all": self.scores.ln_e_all,
            "e_assoc": self.scores.e_assoc,
            "upper_bound": self.upper_bound,
            "gap": self.gap,
            "optimal": self.optimal,
            "placement": self.placement,
            "evaluated": self.evaluated,
            "scored": self.scored,
            "seconds": self.seconds,
            "unsafe_sensors": self.unsafe_sensors,
        });
        if self.top.len() > 1 {
            v["top"] = serde_json::to_value(&self.top).expect("serialisable");
        }
        if let Some(n) = self.submits {
            v["submits"] = n.into();
        }
        v
    }
}

impl Engine {
    /// Validates and prepares `scenario` for the chosen backend.
    ///
    /// ```
    /// use activesense::{BackendChoice, Engine, Scenario, Search};
    /// let scenario = Scenario::load("scenarios/paper_tracking.json")?;
    /// let engine = Engine::new(&scenario, BackendChoice::Cpu)?;
    /// let greedy = engine.plan(Search::Greedy)?;
    /// let best = engine.plan(Search::Exhaustive)?;
    /// assert!(best.scores.score >= greedy.scores.score);
    /// assert_eq!(best.evaluated, 729 * 729);
    /// # Ok::<(), activesense::Error>(())
    /// ```
    pub fn new(scenario: &Scenario, choice: BackendChoice) -> Result<Engine> {
        Engine::new_with(scenario, choice, &NoProgress)
    }

    /// [`Engine::new`], advancing `progress` while the problem is built
    /// ([`Problem::new_with`]).
    pub fn new_with(scenario: &Scenario, choice: BackendChoice, progress: &dyn Progress) -> Result<Engine> {
        let problem = Problem::new_with(scenario, progress)?;
        let created = backend::create(choice)?;
        Ok(Engine { problem, backend: created.backend, fallback: created.fallback })
    }

    /// Prepares a placement table (SPEC 4) for the chosen backend: every
    /// search, bound and backend then works on it as on a scenario.
    ///
    /// ```
    /// use activesense::{BackendChoice, Engine, Scenario, Search};
    /// let s = Scenario::load("scenarios/paper_tracking.json")?;
    /// let table = activesense::Problem::new(&s)?.to_tables()?;
    /// let engine = Engine::from_tables(table, BackendChoice::Cpu)?;
    /// let best = engine.plan(Search::Exhaustive)?;
    /// assert_eq!(best.evaluated, 729 * 729);
    /// assert!(best.placement[0].joints.is_none());
    /// # Ok::<(), activesense::Error>(())
    /// ```
    pub fn from_tables(tables: crate::placement::Tables, choice: BackendChoice) -> Result<Engine> {
        let problem = Problem::from_tables(tables)?;
        let created = backend::create(choice)?;
        Ok(Engine { problem, backend: created.backend, fallback: created.fallback })
    }

    /// Prepares `scenario` for a backend of the caller's.
    pub fn with_backend(scenario: &Scenario, backend: Box<dyn Backend>) -> Result<Engine> {
        Ok(Engine { problem: Problem::new(scenario)?, backend, fallback: None })
    }

    /// Why `auto` chose `cpu`, when it did (no usable GPU adapter).
    pub fn fallback(&self) -> Option<&str> {
        self.fallback.as_deref()
    }

    /// The prepared problem.
    pub fn problem(&self) -> &Problem {
        &self.problem
    }

    /// The backend.
    pub fn backend(&self) -> &dyn Backend {
        self.backend.as_ref()
    }

    /// Scores a batch of placements, each a candidate index per sensor
    /// (the first `len` sensors; all of them for full placements). Every
    /// placement gets its score, allowed or not: in the constrained form
    /// (SPEC 1.7) that is `ln E_all`, and whether the placement is feasible is
    /// [`Problem::allows`] (SPEC 3: no infinity leaves a backend as a score).
    ///
    /// ```
    /// use activesense::{BackendChoice, Engine, Scenario};
    /// let engine = Engine::new(&Scenario::load("scenarios/paper_tracking.json")?, BackendChoice::Cpu)?;
    /// let scores = engine.score_batch(&[vec![364, 364], vec![0, 728]])?;
    /// assert_eq!(scores.len(), 2);
    /// assert!(scores.iter().all(|s| s.score.is_finite()));
    /// # Ok::<(), activesense::Error>(())
    /// ```
    pub fn score_batch(&self, placements: &[Vec<u32>]) -> Result<Vec<Scores>> {
        let Some(first) = placements.first() else { return Ok(Vec::new()) };
        let width = first.len();
        if let Some(k) = placements.iter().position(|p| p.len() != width) {
            return Err(Error::Placement {
                index: k,
                message: format!("has {} entries but placements[0] has {width}", placements[k].len()),
            });
        }
        let flat: Vec<u32> = placements.iter().flatten().copied().collect();
        self.backend.score_batch(&self.problem, Batch::new(width, &flat))
    }

    /// Scores a flat batch (`indices.len() = n · width`) without copying.
    pub fn score_flat(&self, width: usize, indices: &[u32]) -> Result<Vec<Scores>> {
        self.backend.score_batch(&self.problem, Batch::new(width, indices))
    }

    /// Scores a flat batch into the caller's columns: the scores, and the
    /// components where `out` asks for them (only those are computed).
    ///
    /// ```
    /// use activesense::{BackendChoice, Engine, Scenario};
    /// use activesense::tracking::scorer::Columns;
    /// let engine = Engine::new(&Scenario::load("scenarios/paper_tracking.json")?, BackendChoice::Cpu)?;
    /// let mut score = vec![0.0; 2];
    /// engine.score_into(2, &[364, 364, 0, 728], Columns { score: &mut score, ln_e_all: None, e_assoc: None })?;
    /// assert_eq!(score[0], engine.score_batch(&[vec![364, 364]])?[0].score);
    /// # Ok::<(), activesense::Error>(())
    /// ```
    pub fn score_into(&self, width: usize, indices: &[u32], out: Columns<'_>) -> Result<()> {
        self.backend.score_into(&self.problem, Batch::new(width, indices), out)
    }

    /// Plans the next placement with `search`.
    pub fn plan(&self, search: Search) -> Result<Plan> {
        self.plan_with(search, 1, &NoProgress)
    }

    /// Plans with a top-k list and a progress sink.
    pub fn plan_with(&self, search: Search, top_k: usize, progress: &dyn Progress) -> Result<Plan> {
        self.plan_until(search, top_k, search::Deadline::NONE, progress)
    }

    /// Plans with a deadline (refine and exact; [`search::run_until`]): the
    /// best placement found by then, with the certified bound and the gap.
    ///
    /// ```
    /// use activesense::{BackendChoice, Engine, Scenario, Search};
    /// use activesense::tracking::search::Deadline;
    /// let engine = Engine::new(&Scenario::load("scenarios/three_cameras.json")?, BackendChoice::Cpu)?;
    /// let plan = engine.plan_until(Search::Exact, 1, Deadline::after(0.01)?, &activesense::progress::NoProgress)?;
    /// assert!(plan.upper_bound >= plan.scores.score && plan.gap >= 0.0);
    /// # Ok::<(), activesense::Error>(())
    /// ```
    pub fn plan_until(
        &self,
        search: Search,
        top_k: usize,
        deadline: search::Deadline,
        progress: &dyn Progress,
    ) -> Result<Plan> {
        let start = Instant::now();
        let submits_before = self.backend.submits();
        let outcome = search::run_until(search, self.backend.as_ref(), &self.problem, top_k, deadline, progress)?;
        let best = outcome.best;
        let score = best.ranked[0].scores.score;
        // A placement proved optimal is its own bound (one sensor: greedy and
        // refine are exact), not the root bound's outward rounding of it; the
        // root bound is computed only when it is needed.
        let upper_bound = if outcome.optimal {
            score
        } else {
            // Computed once per engine (or by exact search) and kept.
            let root = self.problem.upper_bound();
            outcome.bound.map_or(root, |b| b.min(root))
        };
        let gap = if outcome.optimal {
            0.0
        } else {
            ((upper_bound - score) / upper_bound.abs().max(f64::MIN_POSITIVE)).max(0.0)
        };
        let first = &best.ranked[0];
        let placement = first
            .placement
            .iter()
            .enumerate()
            .map(|(sensor, &candidate)| SensorChoice {
                sensor,
                candidate,
                joints: self
                    .problem
                    .scenario()
                    .map(|_| self.problem.sensor(sensor).candidates[candidate as usize].joints),
            })
            .collect();
        let unsafe_sensors = self.problem.unsafe_sensors().to_vec();
        Ok(Plan {
            search,
            backend: self.backend.name(),
            placement,
            scores: first.scores,
            top: best.ranked,
            evaluated: best.evaluated,
            scored: best.scored,
            upper_bound,
            gap,
            optimal: outcome.optimal,
            // Everything the call did: the search, the bound, the plan.
            seconds: start.elapsed().as_secs_f64(),
            unsafe_sensors,
            submits: self.backend.submits().zip(submits_before).map(|(after, before)| after - before),
        })
    }

    /// Runs the closed loop of Section IV (Fig. 2) on this engine's scenario
    /// and backend: every policy of `settings`, its runs in parallel,
    /// `progress` advanced by one per step, and each finished run's steps
    /// written to `sink` when given ([`run_all`]).
    pub fn simulate(
        &self,
        settings: &RunsSettings,
        progress: &dyn Progress,
        sink: Option<CsvSink<'_>>,
    ) -> Result<RunsReport> {
        let Some(scenario) = self.problem.scenario() else {
            return Err(Error::invalid(
                "scenario",
                "simulate needs a scenario (arms, cameras and truth); a placement table is one step of a problem",
            ));
        };
        run_all(scenario, settings, self.backend.as_ref(), progress, sink)
    }

    /// The greedy-gap study ([`crate::tracking::study`]): greedy, refine,
    /// exact and (M ≤ 3) exhaustive search on random scenarios, on a backend
    /// of `choice`; `tick(k)` after scenario `k`.
    pub fn study_greedy_gap(settings: &GapSettings, choice: BackendChoice, tick: &dyn Fn(usize)) -> Result<GapStudy> {
        let created = backend::create(choice)?;
        let (rows, skipped) = crate::tracking::study::greedy_gap(settings, created.backend.as_ref(), tick)?;
        Ok(GapStudy { rows, skipped, backend: created.backend.describe(), fallback: created.fallback })
    }
}

/// The result of [`Engine::study_greedy_gap`].
#[derive(Debug, Clone)]
pub struct GapStudy {
    /// One row per scenario studied.
    pub rows: Vec<GapRow>,
    /// Draws skipped (paper form out of f64 range).
    pub skipped: usize,
    /// The backend that scored them ([`Backend::describe`]).
    pub backend: String,
    /// Why `auto` chose `cpu`, when it did.
    pub fallback: Option<String>,
}
