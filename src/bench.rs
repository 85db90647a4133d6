//! The fixed benchmark suite of `activesense bench`: the paper scenario's
//! exhaustive and greedy searches, a 3-sensor exhaustive search, batch
//! scoring of 10⁶ placements, exhaustive search of two placement tables of
//! sensors the paper does not have (range-bearing radars, pan-tilt cameras
//! in 3-D) and the dense box's contact selection, on
//! every available backend, reported as placements per second. The
//! workloads ([`Workload`], [`Suite`]) are defined here once; the criterion
//! harness (`benches/timings`) times the same calls with statistics.

use crate::tracking::scorer::{Backend, Batch, Columns};

use crate::progress::NoProgress;

use crate::backend::{Scorer, cpu::Cpu, open_gpu, reference::Reference};
use crate::error::Result;
use crate::scenario::Scenario;
use crate::tactile::problem::ContactProblem;
use crate::tracking::problem::Problem;
use crate::tracking::search;
use serde::Serialize;
use std::time::{Duration, Instant};

/// The paper's two-camera scenario, shipped with the crate.
pub const PAPER_SCENARIO: &str = include_str!("../scenarios/paper_tracking.json");
/// The three-camera scenario, shipped with the crate.
pub const THREE_CAMERAS_SCENARIO: &str = include_str!("../scenarios/three_cameras.json");

/// The box with 10 000 surface samples (tactile throughput), and its model.
pub const TACTILE_DENSE_SCENARIO: &str = include_str!("../scenarios/tactile_box_dense.json");
/// The box model.
pub const BOX_MODEL: &str = include_str!("../scenarios/models/box.json");

/// One measurement.
#[derive(Debug, Clone, Serialize)]
pub struct Measurement {
    /// Benchmark name.
    pub benchmark: &'static str,
    /// Backend name.
    pub backend: &'static str,
    /// Placements (tactile: site subsets) evaluated per run.
    pub placements: u64,
    /// Median wall time of one run, seconds (`null` when skipped).
    pub seconds: Option<f64>,
    /// `placements / seconds`.
    pub placements_per_second: Option<f64>,
    /// Runs timed (after one warm-up run).
    pub runs: usize,
    /// Device queue submissions of one run (gpu only: dispatches and
    /// readbacks, [`crate::tracking::scorer::Backend::submits`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub submits: Option<u64>,
    /// Why it was skipped, if it was.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub skipped: Option<String>,
}

/// The whole report.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// The host CPU and thread count.
    pub machine: String,
    /// The GPU adapter, when the `gpu` backend ran.
    pub device: Option<crate::backend::AdapterReport>,
    /// Every measurement.
    pub results: Vec<Measurement>,
}

/// Options of the suite.
#[derive(Debug, Clone)]
pub struct Options {
    /// Backends to run (`cpu`, `gpu`, `reference`).
    pub backends: Vec<String>,
    /// Smaller problems and one run each: a smoke test, not a measurement.
    pub quick: bool,
    /// Time budget per measurement (runs repeat until it is spent, at most 9).
    pub budget: Duration,
}

impl Default for Options {
    fn default() -> Options {
        Options {
            backends: vec!["cpu".into(), "gpu".into(), "reference".into()],
            quick: false,
            budget: Duration::from_secs(2),
        }
    }
}

fn host_description() -> String {
    let model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_else(|| std::env::consts::ARCH.to_string());
    format!("{model}, {} threads", rayon::current_num_threads())
}

fn time(budget: Duration, max_runs: usize, mut f: impl FnMut() -> Result<()>) -> Result<(f64, usize)> {
    f()?; // warm-up: pipeline JIT, caches, stage 1
    let mut t = Vec::new();
    let start = Instant::now();
    while t.len() < max_runs && (t.is_empty() || start.elapsed() < budget) {
        let s = Instant::now();
        f()?;
        t.push(s.elapsed().as_secs_f64());
    }
    t.sort_by(f64::total_cmp);
    Ok((t[t.len() / 2], t.len()))
}

/// One workload of the suite. The command line's suite ([`run`]) and the
/// criterion harness (`benches/timings`) time these same calls.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Workload {
    /// Exhaustive search of the paper scenario (2 × 729 candidates).
    PaperExhaustive,
    /// Greedy search of the paper scenario.
    PaperGreedy,
    /// Exhaustive search of the three-camera scenario (3 × 729).
    ThreeExhaustive,
    /// Batch scoring of 10⁶ given placements of the paper scenario.
    Batch,
    /// Exhaustive search of two range-bearing radars' table (SPEC 4: m = 2,
    /// k = 2, 2 × 729 stations, the paper's score settings).
    RadarTable,
    /// Exhaustive search of two pan-tilt cameras' table over objects in 3-D
    /// (n = 6, m = 2, k = 3: the 3 × 3 kernels; 2 × 729 stations).
    PanTiltTable,
    /// Exhaustive search of two Doppler radars' table (n = 4, m = 3:
    /// range, bearing and range rate, k = 4: the order-k pivots; 2 × 729
    /// stations).
    DopplerTable,
    /// Every contact site of the dense box scored once (k = 1).
    TactileSites,
    /// Every pair of the dense box's sites (k = 2), exhaustively.
    TactilePairs,
}

impl Workload {
    /// Every workload, in the order the suite runs them.
    pub const ALL: [Workload; 9] = [
        Workload::PaperExhaustive,
        Workload::PaperGreedy,
        Workload::ThreeExhaustive,
        Workload::Batch,
        Workload::RadarTable,
        Workload::PanTiltTable,
        Workload::DopplerTable,
        Workload::TactileSites,
        Workload::TactilePairs,
    ];

    /// The name in the suite's table.
    pub fn name(self) -> &'static str {
        match self {
            Workload::PaperExhaustive => "paper exhaustive (M=2)",
            Workload::PaperGreedy => "paper greedy (M=2)",
            Workload::ThreeExhaustive => "three-camera exhaustive (M=3)",
            Workload::Batch => "batch scoring (the scores)",
            Workload::RadarTable => "radar table exhaustive (k=2)",
            Workload::PanTiltTable => "pan-tilt 3-D exhaustive (k=3)",
            Workload::DopplerTable => "Doppler radar exhaustive (k=4)",
            Workload::TactileSites => "tactile sites scored (k=1)",
            Workload::TactilePairs => "tactile pairs, exhaustive (k=2)",
        }
    }

    /// The criterion group's name.
    pub fn group(self) -> &'static str {
        match self {
            Workload::PaperExhaustive => "paper_exhaustive_M2",
            Workload::PaperGreedy => "paper_greedy_M2",
            Workload::ThreeExhaustive => "three_exhaustive_M3",
            Workload::Batch => "batch_1e6_M2",
            Workload::RadarTable => "radar_table_exhaustive_M2",
            Workload::PanTiltTable => "pan_tilt_table_exhaustive_M2",
            Workload::DopplerTable => "doppler_table_exhaustive_M2",
            Workload::TactileSites => "tactile_sites_k1",
            Workload::TactilePairs => "tactile_pairs_k2",
        }
    }
}

/// The suite's problems, prepared once: the paper and three-camera
/// scenarios, a fixed batch of placements, and the dense box's contact
/// problem at its prior estimate.
pub struct Suite {
    /// The paper scenario (`quick`: 2 pitches per joint).
    pub paper: Problem,
    /// The three-camera scenario (`quick`: 1 pitch per joint).
    pub three: Problem,
    /// Pseudo-random full placements of the paper scenario (10⁶; `quick`: 10⁴).
    pub batch: Vec<u32>,
    /// Two radars' table under the paper's score settings (2 × 729
    /// stations; `quick`: 2 × 25).
    pub radar: Problem,
    /// Two pan-tilt cameras' 3-D table, likewise.
    pub pan_tilt: Problem,
    /// Two Doppler radars' table (k = 4), likewise.
    pub doppler: Problem,
    /// The dense box's contact problem (10 012 sites; `quick`: 512).
    pub tactile: ContactProblem,
    quick: bool,
}

impl Suite {
    /// Prepares the suite's problems (`quick`: tiny ones, a smoke test).
    pub fn new(quick: bool) -> Result<Suite> {
        let mut paper = Scenario::from_json(PAPER_SCENARIO)?;
        let mut three = Scenario::from_json(THREE_CAMERAS_SCENARIO)?;
        if quick {
            paper.candidates.max_pitches = 2;
            three.candidates.max_pitches = 1;
        }
        let paper = Problem::new(&paper)?;
        let batch = batch_placements(&paper, if quick { 10_000 } else { 1_000_000 });
        let score = *paper.to_tables()?.score();
        let side = if quick { 5 } else { 27 };
        use crate::placement::stations::{doppler_tables, pan_tilt_tables, radar_tables};
        let radar = Problem::from_tables(radar_tables(1, 2, 2, side)?.with_score(score)?)?;
        let pan_tilt = Problem::from_tables(pan_tilt_tables(1, 2, 2, side)?.with_score(score)?)?;
        let doppler = Problem::from_tables(doppler_tables(1, 2, 2, side)?.with_score(score)?)?;
        let (three, tactile) = (Problem::new(&three)?, tactile_problem(quick)?);
        Ok(Suite { paper, three, batch, radar, pan_tilt, doppler, tactile, quick })
    }

    /// Placements (tactile: site subsets) one run of `workload` evaluates.
    pub fn units(&self, workload: Workload) -> u64 {
        let (paper, three) = (self.paper.candidate_counts(), self.three.candidate_counts());
        match workload {
            Workload::PaperExhaustive => paper.iter().map(|&c| c as u64).product(),
            Workload::PaperGreedy => paper.iter().map(|&c| c as u64).sum(),
            Workload::ThreeExhaustive => three.iter().map(|&c| c as u64).product(),
            Workload::Batch => (self.batch.len() / 2) as u64,
            Workload::RadarTable => self.radar.candidate_counts().iter().map(|&c| c as u64).product(),
            Workload::PanTiltTable => self.pan_tilt.candidate_counts().iter().map(|&c| c as u64).product(),
            Workload::DopplerTable => self.doppler.candidate_counts().iter().map(|&c| c as u64).product(),
            Workload::TactileSites => crate::tactile::problem::binomial(self.tactile.len(), 1),
            Workload::TactilePairs => crate::tactile::problem::binomial(self.tactile.len(), 2),
        }
    }

    /// Why `workload` is not run on the backend named `backend`, if it is
    /// not: the reference takes hours for 729³ placements and about a minute
    /// for the dense box's pairs (full-size suite only).
    pub fn skip(&self, workload: Workload, backend: &str) -> Option<&'static str> {
        match (backend, workload, self.quick) {
            ("reference", Workload::ThreeExhaustive, false) => Some("would take hours"),
            ("reference", Workload::TactilePairs, false) => Some("about a minute (faer at ~10⁶ subsets/s)"),
            _ => None,
        }
    }

    /// One run of `workload` on `scorer`.
    pub fn run(&self, workload: Workload, scorer: &dyn Scorer) -> Result<()> {
        let b: &dyn Backend = scorer;
        match workload {
            Workload::PaperExhaustive => search::exhaustive(b, &self.paper, 1, &NoProgress).map(|_| ()),
            Workload::PaperGreedy => search::greedy(b, &self.paper, 1, &NoProgress).map(|_| ()),
            Workload::ThreeExhaustive => search::exhaustive(b, &self.three, 1, &NoProgress).map(|_| ()),
            Workload::RadarTable => search::exhaustive(b, &self.radar, 1, &NoProgress).map(|_| ()),
            Workload::PanTiltTable => search::exhaustive(b, &self.pan_tilt, 1, &NoProgress).map(|_| ()),
            Workload::DopplerTable => search::exhaustive(b, &self.doppler, 1, &NoProgress).map(|_| ()),
            Workload::Batch => {
                // The scores alone, into a fresh column (what `Engine.score_batch` returns).
                let mut score = vec![0.0; self.batch.len() / 2];
                let out = Columns { score: &mut score, ln_e_all: None, e_assoc: None };
                b.score_into(&self.paper, Batch::new(2, &self.batch), out)
            }
            Workload::TactileSites => scorer.best_subset(&self.tactile, &[], 1).map(|_| ()),
            Workload::TactilePairs => scorer.best_subset(&self.tactile, &[], 2).map(|_| ()),
        }
    }
}

/// Runs the suite. `progress` is told the name of each measurement as it starts.
pub fn run(options: &Options, mut progress: impl FnMut(&str)) -> Result<Report> {
    let suite = Suite::new(options.quick)?;
    let mut results = Vec::new();
    let (backends, device) = open_backends(&options.backends, &mut results)?;
    let max_runs = if options.quick { 1 } else { 9 };
    for (name, scorer) in &backends {
        for workload in Workload::ALL {
            let (bench, units) = (workload.name(), suite.units(workload));
            progress(&format!("{bench} on {name}"));
            if let Some(why) = suite.skip(workload, name) {
                results.push(Measurement::skipped(bench, name, units, why));
                continue;
            }
            let before = scorer.submits();
            let (seconds, runs) = time(options.budget, max_runs, || suite.run(workload, scorer.as_ref()))?;
            let mut m = Measurement::timed(bench, name, units, seconds, runs);
            // Every run (the warm-up too) submits alike.
            m.submits = scorer.submits().zip(before).map(|(after, before)| (after - before) / (runs as u64 + 1));
            results.push(m);
        }
    }
    Ok(Report { machine: host_description(), device, results })
}

impl Measurement {
    fn timed(benchmark: &'static str, backend: &'static str, placements: u64, seconds: f64, runs: usize) -> Self {
        Measurement {
            benchmark,
            backend,
            placements,
            seconds: Some(seconds),
            placements_per_second: Some(placements as f64 / seconds),
            runs,
            submits: None,
            skipped: None,
        }
    }

    fn skipped(benchmark: &'static str, backend: &'static str, placements: u64, why: &str) -> Self {
        Measurement {
            benchmark,
            backend,
            placements,
            seconds: None,
            placements_per_second: None,
            runs: 0,
            submits: None,
            skipped: Some(why.to_string()),
        }
    }
}

/// `n` pseudo-random placements of the paper scenario's two sensors
/// (xorshift, fixed seed: the same batch every run).
pub fn batch_placements(paper: &Problem, n: usize) -> Vec<u32> {
    let counts = paper.candidate_counts();
    let mut x = 0x9e3779b97f4a7c15u64;
    (0..n * 2)
        .map(|k| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x % counts[k % 2] as u64) as u32
        })
        .collect()
}

/// The named backends, and the GPU adapter when one opened; a GPU that
/// does not open is recorded as skipped in `results`.
#[allow(clippy::type_complexity)]
fn open_backends(
    names: &[String],
    results: &mut Vec<Measurement>,
) -> Result<(Vec<(&'static str, Box<dyn Scorer>)>, Option<crate::backend::AdapterReport>)> {
    let mut device = None;
    let mut backends: Vec<(&'static str, Box<dyn Scorer>)> = Vec::new();
    for name in names {
        match name.as_str() {
            "cpu" => backends.push(("cpu", Box::<Cpu>::default())),
            "reference" => backends.push(("reference", Box::new(Reference))),
            "gpu" => match open_gpu(true) {
                Ok(g) => {
                    device = gpu_adapter(g.as_ref());
                    backends.push(("gpu", g));
                }
                Err(e) => results.push(Measurement::skipped("all", "gpu", 0, &e.to_string())),
            },
            other => {
                return Err(crate::Error::invalid(
                    "backends",
                    format!("unknown backend {other:?}; expected cpu, gpu or reference"),
                ));
            }
        }
    }
    Ok((backends, device))
}

/// The contact-selection problem of the dense box (10 012 sites; 512 with
/// `quick`) at its prior estimate.
fn tactile_problem(quick: bool) -> Result<crate::tactile::problem::ContactProblem> {
    use crate::tactile::{Setup, ekf::PoseEstimate, problem::ContactProblem};
    let (mut s, model) = crate::scenario::tactile::TactileScenario::from_parts(TACTILE_DENSE_SCENARIO, BOX_MODEL)?;
    if quick {
        s.sites.surface_samples = 500;
    }
    let setup = Setup::new(s, model)?;
    let prior = PoseEstimate::new(setup.scenario.prior.mean, &setup.scenario.prior.covariance)?;
    ContactProblem::new(prior.info, setup.sites, &prior.mean, &setup.scenario)
}

#[cfg(feature = "gpu")]
fn gpu_adapter(g: &crate::backend::gpu::Gpu) -> Option<crate::backend::AdapterReport> {
    Some(g.adapter().clone())
}

#[cfg(not(feature = "gpu"))]
fn gpu_adapter(_: &Cpu) -> Option<crate::backend::AdapterReport> {
    None
}
