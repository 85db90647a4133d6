//! The tracking searches beyond the suite's: every strategy on two to four
//! sensors, each score form's whole plan, deadlines, and preparation.

use activesense::backend::cpu::Cpu;
use activesense::progress::NoProgress;
use activesense::tracking::search;
use activesense::{BackendChoice, Problem, Scenario};
use criterion::Criterion;
use std::hint::black_box;
use std::time::Duration;

fn problem(path: &str) -> Problem {
    Problem::new(&Scenario::load(path).unwrap()).unwrap()
}

/// Scenario preparation (prediction and the stage-1 table) of the paper scenario.
pub fn prepare(c: &mut Criterion) {
    let s = Scenario::load("scenarios/paper_tracking.json").unwrap();
    c.bench_function("paper_prepare", |bch| bch.iter(|| Problem::new(black_box(&s)).unwrap()));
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

/// Greedy and refine over 2 000 and 20 000 sensors of 27 candidates (the
/// paper scenario's two arms in turn, one object), `cpu` backend: linear in
/// the sensors, so the second of each pair takes about 10× the first.
pub fn many_sensors(c: &mut Criterion) {
    let cpu = Cpu::default();
    let mut g = c.benchmark_group("many_sensors");
    g.sample_size(10).measurement_time(Duration::from_secs(5));
    for m in [2_000, 20_000] {
        let mut s = Scenario::load("scenarios/paper_tracking.json").unwrap();
        s.objects.truncate(1);
        s.candidates.max_pitches = 1;
        s.sensors = (0..m).map(|j| s.sensors[j % 2].clone()).collect();
        let p = Problem::new(&s).unwrap();
        g.bench_function(format!("greedy_{m}"), |b| {
            b.iter(|| search::greedy(&cpu, black_box(&p), 1, &NoProgress).unwrap())
        });
        g.bench_function(format!("refine_{m}"), |b| {
            b.iter(|| search::refine(&cpu, black_box(&p), 1, &NoProgress).unwrap())
        });
    }
    g.finish();
}

/// The whole `Engine::plan` call on the paper scenario (search, certified
/// bound, result), greedy and exhaustive, on one engine: what a caller of
/// the library (and, beneath Python's own overhead, of `Engine.plan`) waits.
pub fn plan_calls(c: &mut Criterion) {
    let engine =
        activesense::Engine::new(&Scenario::load("scenarios/paper_tracking.json").unwrap(), BackendChoice::Cpu)
            .unwrap();
    let mut g = c.benchmark_group("plan_call_paper");
    for search in [search::Search::Greedy, search::Search::Exhaustive] {
        g.bench_function(search.name(), |b| b.iter(|| engine.plan(black_box(search)).unwrap()));
    }
    g.finish();
}

/// Batch scoring of 10⁶ placements of the paper scenario: the scores alone
/// (what `Engine.score_batch` returns), with the components, and as
/// [`activesense::Scores`].
pub fn batch_columns(c: &mut Criterion) {
    use activesense::tracking::scorer::{Backend, Batch, Columns};
    let p = problem("scenarios/paper_tracking.json");
    let flat = activesense::bench::batch_placements(&p, 1_000_000);
    let batch = Batch::new(2, &flat);
    let cpu = Cpu::default();
    let (mut s, mut l, mut a) = (vec![0.0; 1_000_000], vec![0.0; 1_000_000], vec![0.0; 1_000_000]);
    let mut g = c.benchmark_group("batch_1e6_paper");
    g.sample_size(20);
    g.bench_function("scores", |b| {
        b.iter(|| cpu.score_into(&p, batch, Columns { score: &mut s, ln_e_all: None, e_assoc: None }).unwrap())
    });
    g.bench_function("scores_and_components", |b| {
        b.iter(|| {
            cpu.score_into(&p, batch, Columns { score: &mut s, ln_e_all: Some(&mut l), e_assoc: Some(&mut a) }).unwrap()
        })
    });
    g.bench_function("score_batch", |b| b.iter(|| cpu.score_batch(&p, batch).unwrap()));
    g.finish();
}

/// Exhaustive and exact search under the paper form and the log form at λ
/// from 1 to 10⁶ with `d_floor` down to 10⁻⁶, on the same geometry: the
/// paper scenario (M = 2), three cameras (M = 3) and a random scenario of
/// two sensors and two objects.
pub fn log_form(c: &mut Criterion) {
    use activesense::ScoreForm;
    let random = activesense::generate::random_scenario(
        7,
        &activesense::generate::RandomSpec { sensors: 2, objects: 2, max_pitches: 4, form: ScoreForm::Paper },
    );
    let bases = [
        ("paper_M2", Scenario::load("scenarios/paper_tracking.json").unwrap()),
        ("three_cameras_M3", Scenario::load("scenarios/three_cameras.json").unwrap()),
        ("random_M2", random),
    ];
    let variants = [
        ("paper", ScoreForm::Paper, 1.0, 1e-3),
        ("log_l1", ScoreForm::Log, 1.0, 1e-3),
        ("log_l1e3_df1e-6", ScoreForm::Log, 1e3, 1e-6),
        ("log_l1e6_df1e-6", ScoreForm::Log, 1e6, 1e-6),
    ];
    let cpu = Cpu::default();
    for (name, base) in &bases {
        let mut g = c.benchmark_group(format!("log_form_{name}"));
        g.sample_size(10).measurement_time(Duration::from_secs(3));
        for (label, form, lambda, d_floor) in variants {
            let mut s = base.clone();
            (s.score.form, s.score.lambda, s.score.d_floor) = (form, lambda, d_floor);
            let p = Problem::new(&s).unwrap();
            g.bench_function(format!("exhaustive_{label}"), |b| {
                b.iter(|| search::exhaustive(&cpu, black_box(&p), 1, &NoProgress).unwrap())
            });
            g.bench_function(format!("exact_{label}"), |b| {
                b.iter(|| search::exact(&cpu, black_box(&p), 1, f64::NEG_INFINITY, &NoProgress).unwrap())
            });
        }
        g.finish();
    }
}
