//! The fixed benchmark suite of `activesense bench`: the paper scenario's
//! exhaustive and greedy searches, a 3-sensor exhaustive search and batch
//! scoring of 10⁶ placements, on every available backend, reported as
//! placements per second. (Criterion benchmarks live in `benches/`.)

use crate::tracking::scorer::{Backend, Batch};

use crate::progress::NoProgress;

use crate::backend::{Scorer, cpu::Cpu, open_gpu, reference::Reference};
use crate::error::Result;
use crate::scenario::Scenario;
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

/// Runs the suite. `progress` is told the name of each measurement as it starts.
pub fn run(options: &Options, mut progress: impl FnMut(&str)) -> Result<Report> {
    let mut paper = Scenario::from_json(PAPER_SCENARIO)?;
    let mut three = Scenario::from_json(THREE_CAMERAS_SCENARIO)?;
    if options.quick {
        paper.candidates.max_pitches = 2;
        three.candidates.max_pitches = 1;
    }
    let paper = Problem::new(&paper)?;
    let three = Problem::new(&three)?;
    let batch_n: usize = if options.quick { 10_000 } else { 1_000_000 };
    let batch = batch_placements(&paper, batch_n);
    let mut results = Vec::new();
    let (backends, device) = open_backends(&options.backends, &mut results)?;
    let max_runs = if options.quick { 1 } else { 9 };
    let tactile = tactile_problem(options.quick)?;
    for (name, scorer) in &backends {
        let b: &dyn Backend = scorer.as_ref();
        let suite: [(&'static str, &Problem, u64); 4] = [
            ("paper exhaustive (M=2)", &paper, paper.candidate_counts().iter().map(|&c| c as u64).product()),
            ("paper greedy (M=2)", &paper, paper.candidate_counts().iter().map(|&c| c as u64).sum()),
            ("three-camera exhaustive (M=3)", &three, three.candidate_counts().iter().map(|&c| c as u64).product()),
            ("batch scoring", &paper, batch_n as u64),
        ];
        for (bench, problem, placements) in suite {
            progress(&format!("{bench} on {name}"));
            // The reference evaluates ~3·10⁵ placements/s: hours for 729³.
            if *name == "reference" && bench.starts_with("three") && !options.quick {
                results.push(Measurement::skipped(bench, name, placements, "would take hours"));
                continue;
            }
            let (seconds, runs) = time(options.budget, max_runs, || {
                if bench.starts_with("batch") {
                    b.score_batch(problem, Batch::new(2, &batch)).map(|_| ())
                } else if bench.contains("greedy") {
                    search::greedy(b, problem, 1, &NoProgress).map(|_| ())
                } else {
                    search::exhaustive(b, problem, 1, &NoProgress).map(|_| ())
                }
            })?;
            results.push(Measurement::timed(bench, name, placements, seconds, runs));
        }
        let n = tactile.len();
        for (bench, k) in [("tactile sites scored (k=1)", 1usize), ("tactile pairs, exhaustive (k=2)", 2)] {
            progress(&format!("{bench} on {name}"));
            let subsets = crate::tactile::problem::binomial(n, k);
            if *name == "reference" && k == 2 && !options.quick {
                results.push(Measurement::skipped(bench, name, subsets, "about a minute (faer at ~10⁶ subsets/s)"));
                continue;
            }
            let (seconds, runs) = time(options.budget, max_runs, || scorer.best_subset(&tactile, &[], k).map(|_| ()))?;
            results.push(Measurement::timed(bench, name, subsets, seconds, runs));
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
            skipped: Some(why.to_string()),
        }
    }
}

/// `n` pseudo-random placements of the paper scenario's two sensors
/// (xorshift, fixed seed: the same batch every run).
fn batch_placements(paper: &Problem, n: usize) -> Vec<u32> {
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
