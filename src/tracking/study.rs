//! `activesense study greedy-gap`: how far the paper's greedy search
//! (eq. 24–31) is from the exhaustive optimum, and what `refine` and
//! `exact` buy, over many random tracking scenarios.
//!
//! Scenario `k` of a study with seed `S` is
//! [`random_scenario`]`(S · 2³² + k)` in the paper's score form
//! (`E_all + λ E_a`, the generator's documented distribution of objects,
//! arms and priors). A draw whose paper-form score would leave the f64 range
//! is rejected by [`Problem::new`]; the study skips it and draws the next
//! index, and reports how many it skipped.

use crate::tracking::scorer::Backend;

use crate::error::{Error, Result};
use crate::generate::{RandomSpec, random_scenario};
use crate::progress::NoProgress;
use crate::scenario::ScoreForm;
use crate::stats::Stats;
use crate::tracking::bound::Bounder;
use crate::tracking::problem::Problem;
use crate::tracking::search;
use serde::Serialize;
use std::time::Instant;

/// What to study.
#[derive(Debug, Clone, Copy)]
pub struct GapSettings {
    /// Number of scenarios.
    pub scenarios: usize,
    /// Sensors M.
    pub sensors: usize,
    /// Objects N.
    pub objects: usize,
    /// Pitches per joint (4: 729 candidates per sensor, as in the paper).
    pub max_pitches: u32,
    /// Study seed.
    pub seed: u64,
    /// Also run brute-force exhaustive search (otherwise `exact` alone gives
    /// the optimum; brute force is checked against it when both run).
    pub exhaustive: bool,
    /// The score form of every scenario (the paper's by default; the
    /// constrained form's searches run over the safe candidates, SPEC 1.7).
    pub form: ScoreForm,
}

/// One scenario's results. Scores are paper-form `I`; times are seconds.
#[derive(Debug, Clone, Serialize)]
pub struct GapRow {
    /// Generator seed of the scenario.
    pub seed: u64,
    /// Greedy's score and `ln E_all`.
    pub greedy: f64,
    /// `ln E_all` of greedy's placement.
    pub greedy_ln_e_all: f64,
    /// Refine's score.
    pub refine: f64,
    /// `ln E_all` of refine's placement.
    pub refine_ln_e_all: f64,
    /// The optimum (exact search).
    pub optimum: f64,
    /// `ln E_all` of the optimum.
    pub optimum_ln_e_all: f64,
    /// The certified upper bound ([`Bounder::upper_bound`]).
    pub upper_bound: f64,
    /// Wall times.
    pub greedy_seconds: f64,
    /// Wall time of refine.
    pub refine_seconds: f64,
    /// Wall time of exact search (its refine incumbent included).
    pub exact_seconds: f64,
    /// Wall time of brute-force exhaustive search (NaN when not run).
    pub exhaustive_seconds: f64,
    /// Wall time of the upper bound.
    pub bound_seconds: f64,
    /// Placements greedy scored.
    pub greedy_evaluated: u64,
    /// Placements refine scored.
    pub refine_evaluated: u64,
    /// Placements exact search scored.
    pub exact_evaluated: u64,
    /// All placements.
    pub placements: u64,
}

/// The summary printed by the study.
#[derive(Debug, Clone, Serialize)]
pub struct GapSummary {
    /// Scenarios studied.
    pub scenarios: usize,
    /// Draws skipped (paper form out of f64 range).
    pub skipped: usize,
    /// Sensors, objects, candidates per sensor.
    pub sensors: usize,
    /// Objects per scenario.
    pub objects: usize,
    /// Candidates per sensor.
    pub candidates: usize,
    /// `score(greedy) / score(optimum)`.
    pub greedy_ratio: Stats,
    /// `score(refine) / score(optimum)`.
    pub refine_ratio: Stats,
    /// `ln E_all(optimum) − ln E_all(greedy)`.
    pub greedy_ln_e_all_gap: Stats,
    /// `ln E_all(optimum) − ln E_all(refine)`.
    pub refine_ln_e_all_gap: Stats,
    /// Fraction of scenarios where greedy's score equals the optimum (to 1e-12).
    pub greedy_optimal: f64,
    /// The same for refine.
    pub refine_optimal: f64,
    /// `upper_bound / score(optimum)`.
    pub bound_ratio: Stats,
    /// Mean wall times, seconds.
    pub seconds: Times,
    /// Mean fraction of all placements that exact search scored.
    pub exact_fraction_scored: f64,
    /// Mean of `placements scored by refine / placements scored by greedy`.
    pub refine_cost_ratio: f64,
    /// Mean of `time(refine) / time(greedy)`.
    pub refine_time_ratio: f64,
}

/// Mean wall times of each search.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Times {
    /// Greedy.
    pub greedy: f64,
    /// Refine.
    pub refine: f64,
    /// Exact.
    pub exact: f64,
    /// Brute-force exhaustive (NaN when not run).
    pub exhaustive: f64,
    /// The upper bound.
    pub bound: f64,
}

/// Runs the study; `tick` is called after each scenario.
pub fn greedy_gap(settings: &GapSettings, backend: &dyn Backend, tick: &dyn Fn(usize)) -> Result<(Vec<GapRow>, usize)> {
    if settings.scenarios == 0 {
        return Err(Error::invalid("scenarios", "must be at least 1"));
    }
    // Scenario k of study seed S is generated from S·2³² + k: one stream per
    // (S, k) only while both stay below 2³² (S = 2³² + 1 would alias S = 1).
    if settings.seed >= 1 << 32 {
        return Err(Error::invalid(
            "seed",
            format!("must be below 2^32 = 4294967296, got {} (scenario k uses seed·2^32 + k)", settings.seed),
        ));
    }
    if settings.scenarios as u64 >= 1 << 32 {
        return Err(Error::invalid("scenarios", "must be below 2^32"));
    }
    if settings.sensors == 0 || settings.objects == 0 {
        return Err(Error::invalid(if settings.sensors == 0 { "sensors" } else { "objects" }, "must be at least 1"));
    }
    // Before generating anything: the candidates and the tables each scenario would need.
    let per_sensor = (2 * settings.max_pitches as u64 + 1).saturating_pow(3);
    if per_sensor > crate::scenario::MAX_CANDIDATES_PER_SENSOR {
        return Err(Error::invalid(
            "max-pitches",
            format!(
                "{} gives {per_sensor} candidates per sensor, more than the supported {}",
                settings.max_pitches,
                crate::scenario::MAX_CANDIDATES_PER_SENSOR
            ),
        ));
    }
    // Every sensor has the same candidates: the tables of M are M times one's
    // (no list of M entries, whatever M is asked for). The field blamed is
    // `sensors` when one sensor's tables fit, else `objects`.
    let one = crate::tracking::problem::table_bytes(settings.objects as u64, &[per_sensor]);
    let all = one.saturating_mul(settings.sensors as u64);
    if all > crate::tracking::problem::MAX_TABLE_BYTES {
        let field = if one > crate::tracking::problem::MAX_TABLE_BYTES { "objects" } else { "sensors" };
        let excess = crate::tracking::problem::table_bytes_excess(
            settings.objects as u64,
            settings.sensors as u64,
            per_sensor,
            all,
        );
        return Err(Error::invalid(field, format!("{excess}: study fewer {field} or lower max-pitches")));
    }
    let spec = RandomSpec {
        sensors: settings.sensors,
        objects: settings.objects,
        max_pitches: settings.max_pitches,
        form: settings.form,
    };
    let mut rows = Vec::with_capacity(settings.scenarios.min(1 << 12));
    let mut skipped = 0;
    let mut k = 0u64;
    while rows.len() < settings.scenarios {
        let seed = (settings.seed << 32).wrapping_add(k);
        k += 1;
        if k >= 1 << 32 {
            return Err(Error::invalid("scenarios", "more than 2^32 draws were needed (too many skipped)"));
        }
        let Ok(problem) = Problem::new(&random_scenario(seed, &spec)) else {
            skipped += 1;
            if skipped > 10 * settings.scenarios + 100 {
                return Err(Error::invalid("seed", "almost every random scenario is out of the paper form's range"));
            }
            continue;
        };
        rows.push(study_one(&problem, seed, settings.exhaustive, backend)?);
        tick(rows.len());
    }
    Ok((rows, skipped))
}

fn timed<T>(f: impl FnOnce() -> Result<T>) -> Result<(T, f64)> {
    let t = Instant::now();
    let v = f()?;
    Ok((v, t.elapsed().as_secs_f64()))
}

fn study_one(problem: &Problem, seed: u64, exhaustive: bool, backend: &dyn Backend) -> Result<GapRow> {
    let (greedy, greedy_seconds) = timed(|| search::greedy(backend, problem, 1, &NoProgress))?;
    let (refine, refine_seconds) = timed(|| search::refine(backend, problem, 1, &NoProgress))?;
    let (exact, exact_seconds) = timed(|| {
        let start = search::refine(backend, problem, 1, &NoProgress)?;
        search::exact(backend, problem, 1, start.ranked[0].scores.score, &NoProgress)
    })?;
    let (upper_bound, bound_seconds) = timed(|| Ok(Bounder::new(problem).upper_bound()))?;
    let optimum = exact.0.ranked[0].clone();
    let mut exhaustive_seconds = f64::NAN;
    if exhaustive {
        let (brute, t) = timed(|| search::exhaustive(backend, problem, 1, &NoProgress))?;
        exhaustive_seconds = t;
        let b = &brute.ranked[0];
        if (b.scores.score - optimum.scores.score).abs() > 1e-9 * optimum.scores.score.abs() {
            return Err(Error::Numerical(format!(
                "scenario seed {seed}: exact search found {} but exhaustive search {}",
                optimum.scores.score, b.scores.score
            )));
        }
    }
    let placements = problem.candidate_counts().iter().map(|&c| c as u64).product();
    Ok(GapRow {
        seed,
        greedy: greedy.ranked[0].scores.score,
        greedy_ln_e_all: greedy.ranked[0].scores.ln_e_all,
        refine: refine.ranked[0].scores.score,
        refine_ln_e_all: refine.ranked[0].scores.ln_e_all,
        optimum: optimum.scores.score,
        optimum_ln_e_all: optimum.scores.ln_e_all,
        upper_bound,
        greedy_seconds,
        refine_seconds,
        exact_seconds,
        exhaustive_seconds,
        bound_seconds,
        greedy_evaluated: greedy.evaluated,
        refine_evaluated: refine.evaluated,
        exact_evaluated: exact.1.evaluated,
        placements,
    })
}

/// Summarises the rows of a study.
pub fn summarise(rows: &[GapRow], skipped: usize, settings: &GapSettings) -> GapSummary {
    let optimal = |f: fn(&GapRow) -> f64| {
        rows.iter().filter(|r| (r.optimum - f(r)).abs() <= 1e-12 * r.optimum.abs()).count() as f64 / rows.len() as f64
    };
    let mean = |f: fn(&GapRow) -> f64| Stats::of(rows.iter().map(f)).mean;
    GapSummary {
        scenarios: rows.len(),
        skipped,
        sensors: settings.sensors,
        objects: settings.objects,
        candidates: (2 * settings.max_pitches as usize + 1).pow(3),
        greedy_ratio: Stats::of(rows.iter().map(|r| r.greedy / r.optimum)),
        refine_ratio: Stats::of(rows.iter().map(|r| r.refine / r.optimum)),
        greedy_ln_e_all_gap: Stats::of(rows.iter().map(|r| r.optimum_ln_e_all - r.greedy_ln_e_all)),
        refine_ln_e_all_gap: Stats::of(rows.iter().map(|r| r.optimum_ln_e_all - r.refine_ln_e_all)),
        greedy_optimal: optimal(|r| r.greedy),
        refine_optimal: optimal(|r| r.refine),
        bound_ratio: Stats::of(rows.iter().map(|r| r.upper_bound / r.optimum)),
        seconds: Times {
            greedy: mean(|r| r.greedy_seconds),
            refine: mean(|r| r.refine_seconds),
            exact: mean(|r| r.exact_seconds),
            exhaustive: mean(|r| r.exhaustive_seconds),
            bound: mean(|r| r.bound_seconds),
        },
        exact_fraction_scored: mean(|r| r.exact_evaluated as f64 / r.placements as f64),
        refine_cost_ratio: mean(|r| r.refine_evaluated as f64 / r.greedy_evaluated as f64),
        refine_time_ratio: mean(|r| r.refine_seconds / r.greedy_seconds),
    }
}

/// The rows as CSV, one line per scenario.
pub fn to_csv(rows: &[GapRow]) -> String {
    let mut out = String::from(
        "seed,greedy,refine,optimum,upper_bound,greedy_ln_e_all,refine_ln_e_all,optimum_ln_e_all,\
         greedy_seconds,refine_seconds,exact_seconds,exhaustive_seconds,bound_seconds,greedy_evaluated,refine_evaluated,\
         exact_evaluated,placements\n",
    );
    for r in rows {
        out.push_str(&format!(
            "{},{:e},{:e},{:e},{:e},{},{},{},{:e},{:e},{:e},{:e},{:e},{},{},{},{}\n",
            r.seed,
            r.greedy,
            r.refine,
            r.optimum,
            r.upper_bound,
            r.greedy_ln_e_all,
            r.refine_ln_e_all,
            r.optimum_ln_e_all,
            r.greedy_seconds,
            r.refine_seconds,
            r.exact_seconds,
            r.exhaustive_seconds,
            r.bound_seconds,
            r.greedy_evaluated,
            r.refine_evaluated,
            r.exact_evaluated,
            r.placements
        ));
    }
    out
}
