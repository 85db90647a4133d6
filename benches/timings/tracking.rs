//! The tracking searches on the shipped scenarios, on every backend this
//! machine has. Throughput is in placements evaluated.

use activesense::backend::cpu::{Cpu, Kernel};
use activesense::backend::reference::Reference;
use activesense::progress::NoProgress;
use activesense::tracking::scorer::{Backend, Batch};
use activesense::tracking::search;
use activesense::{BackendChoice, Problem, Scenario};
use criterion::{BenchmarkId, Criterion, Throughput};
use std::hint::black_box;
use std::time::Duration;

fn problem(path: &str) -> Problem {
    Problem::new(&Scenario::load(path).unwrap()).unwrap()
}

/// Every backend this machine has; `gpu` when an adapter (lavapipe included) opens.
fn backends() -> Vec<(&'static str, Box<dyn Backend>)> {
    let mut b: Vec<(&'static str, Box<dyn Backend>)> = vec![
        ("cpu", Box::new(Cpu::with_kernel(Kernel::Lemma))),
        ("cpu-factor", Box::new(Cpu::with_kernel(Kernel::Factor))),
        ("reference", Box::new(Reference)),
    ];
    match activesense::backend::create(BackendChoice::Gpu) {
        Ok(g) => {
            eprintln!("gpu benchmarks on {}", g.backend.describe());
            b.push(("gpu", g.backend));
        }
        Err(e) => eprintln!("gpu benchmarks skipped: {e}"),
    }
    b
}

pub fn paper(c: &mut Criterion) {
    let p = problem("scenarios/paper_tracking.json");
    let mut g = c.benchmark_group("paper_exhaustive_M2");
    g.throughput(Throughput::Elements(729 * 729));
    g.sample_size(10).measurement_time(Duration::from_secs(4));
    for (name, b) in backends() {
        g.bench_function(BenchmarkId::from_parameter(name), |bch| {
            bch.iter(|| search::exhaustive(b.as_ref(), black_box(&p), 1, &NoProgress).unwrap())
        });
    }
    g.finish();

    let mut g = c.benchmark_group("paper_greedy_M2");
    g.throughput(Throughput::Elements(2 * 729));
    for (name, b) in backends() {
        g.bench_function(BenchmarkId::from_parameter(name), |bch| {
            bch.iter(|| search::greedy(b.as_ref(), black_box(&p), 1, &NoProgress).unwrap())
        });
    }
    g.finish();

    let s = Scenario::load("scenarios/paper_tracking.json").unwrap();
    c.bench_function("paper_prepare", |bch| bch.iter(|| Problem::new(black_box(&s)).unwrap()));
}

pub fn three(c: &mut Criterion) {
    let p = problem("scenarios/three_cameras.json");
    let mut g = c.benchmark_group("three_exhaustive_M3");
    g.throughput(Throughput::Elements(729 * 729 * 729));
    g.sample_size(10).measurement_time(Duration::from_secs(10));
    // The reference would take hours (about 3·10^5 placements/s); lavapipe
    // takes about 10 s per iteration.
    for (name, b) in backends().into_iter().filter(|(n, _)| *n == "cpu" || *n == "gpu") {
        g.bench_function(BenchmarkId::from_parameter(name), |bch| {
            bch.iter(|| search::exhaustive(b.as_ref(), black_box(&p), 1, &NoProgress).unwrap())
        });
    }
    g.finish();
}

pub fn batch(c: &mut Criterion) {
    let p = problem("scenarios/paper_tracking.json");
    let n = 1_000_000u32;
    // A fixed pseudo-random batch of full placements.
    let mut x = 0x2545f4914f6cdd1du64;
    let idx: Vec<u32> = (0..2 * n)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x % 729) as u32
        })
        .collect();
    let mut g = c.benchmark_group("batch_1e6_M2");
    g.throughput(Throughput::Elements(n as u64));
    g.sample_size(10);
    for (name, b) in backends().into_iter().filter(|(n, _)| *n != "reference") {
        g.bench_function(BenchmarkId::from_parameter(name), |bch| {
            bch.iter(|| b.score_batch(black_box(&p), Batch::new(2, &idx)).unwrap())
        });
    }
    g.finish();
}

/// Greedy, refine, exact (branch and bound) and exhaustive search on the
/// `cpu` backend, for M = 2, 3 and 4 sensors of 729 candidates. The 4-sensor
/// scenario is the study generator's (`study greedy-gap --sensors 4 --seed 1`,
/// its second draw); brute force there (2.8·10¹¹ placements) is left out.
pub fn strategies(c: &mut Criterion) {
    let four = activesense::generate::random_scenario(
        (1u64 << 32) + 1,
        &activesense::generate::RandomSpec {
            sensors: 4,
            objects: 2,
            max_pitches: 4,
            form: activesense::ScoreForm::Paper,
        },
    );
    let cases = [
        ("paper_M2", problem("scenarios/paper_tracking.json")),
        ("three_cameras_M3", problem("scenarios/three_cameras.json")),
        ("random_M4", Problem::new(&four).unwrap()),
    ];
    let cpu = Cpu::default();
    for (name, p) in &cases {
        let mut g = c.benchmark_group(format!("strategies_{name}"));
        g.sample_size(10).measurement_time(Duration::from_secs(5));
        g.bench_function("greedy", |b| b.iter(|| search::greedy(&cpu, black_box(p), 1, &NoProgress).unwrap()));
        g.bench_function("refine", |b| b.iter(|| search::refine(&cpu, black_box(p), 1, &NoProgress).unwrap()));
        g.bench_function("upper_bound", |b| {
            b.iter(|| activesense::tracking::bound::Bounder::new(black_box(p)).upper_bound())
        });
        g.bench_function("exact", |b| {
            b.iter(|| search::run(search::Search::Exact, &cpu, black_box(p), 1, &NoProgress).unwrap())
        });
        if p.n_sensors() <= 3 {
            g.bench_function("exhaustive", |b| {
                b.iter(|| search::exhaustive(&cpu, black_box(p), 1, &NoProgress).unwrap())
            });
        }
        g.finish();
    }
}

/// One plan (preparation, which computes the constrained form's allowed
/// candidates and the detection probabilities, then the search) under each
/// score form, `cpu` backend: the cost of SPEC 1.7 and 1.8 against the log form.
pub fn forms(c: &mut Criterion) {
    use activesense::{Detection, ScoreForm};
    let variants = [
        ("log", ScoreForm::Log, Detection::Certain),
        ("paper", ScoreForm::Paper, Detection::Certain),
        ("constrained", ScoreForm::Constrained, Detection::Certain),
        ("log+probabilistic", ScoreForm::Log, Detection::Probabilistic),
        ("constrained+probabilistic", ScoreForm::Constrained, Detection::Probabilistic),
        ("constrained+bearing", ScoreForm::Constrained, Detection::Bearing),
    ];
    let cpu = Cpu::default();
    for path in ["scenarios/paper_tracking.json", "scenarios/tracking_three_objects.json"] {
        let base = Scenario::load(path).unwrap();
        let name = std::path::Path::new(path).file_stem().unwrap().to_str().unwrap();
        for search in [search::Search::Greedy, search::Search::Exhaustive] {
            let mut g = c.benchmark_group(format!("forms_{name}_{}", search.name()));
            g.sample_size(20).measurement_time(Duration::from_secs(3));
            for (label, form, detection) in variants {
                let mut s = base.clone();
                (s.score.form, s.score.lambda, s.score.detection) =
                    (form, if form == ScoreForm::Paper { 1.0 } else { 1e-3 }, detection);
                g.bench_function(label, |b| {
                    b.iter(|| {
                        let p = Problem::new(black_box(&s)).unwrap();
                        search::run(search, &cpu, &p, 1, &NoProgress).unwrap()
                    })
                });
            }
            g.finish();
        }
    }
}

/// Anytime search under a deadline on the four-sensor scenario of
/// `strategies`, whose exact search takes far longer: the time of the whole
/// `Engine::plan_until` call against the deadline it was given (a kept
/// deadline times at about the deadline; the certified bound is computed
/// after the search).
pub fn deadline(c: &mut Criterion) {
    let four = activesense::generate::random_scenario(
        3,
        &activesense::generate::RandomSpec {
            sensors: 4,
            objects: 3,
            max_pitches: 4,
            form: activesense::ScoreForm::Paper,
        },
    );
    let engine = activesense::Engine::new(&four, BackendChoice::Cpu).unwrap();
    let mut g = c.benchmark_group("deadline_M4");
    g.sample_size(10).measurement_time(Duration::from_secs(3));
    for seconds in [0.0, 0.05] {
        for what in [search::Search::Exact, search::Search::Refine] {
            g.bench_function(format!("{}_{seconds}s", what.name()), |b| {
                b.iter(|| {
                    let deadline = search::Deadline::after(seconds).unwrap();
                    engine.plan_until(what, 1, deadline, &NoProgress).unwrap()
                })
            });
        }
    }
    g.finish();
}
