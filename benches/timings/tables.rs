//! Placement tables (SPEC 4) against the scenario path, side by side in one
//! run: the paper scenario and its exported table (exhaustive, greedy,
//! batch scoring of 10⁶ placements, preparation), and a table of a sensor
//! the paper does not have (bearing-only, 2 × 729 stations), and of two
//! range-bearing radars (m = 2: entries of rank two, 2 × 729 stations, two
//! objects and the score settings of the paper's), and of two pan-tilt
//! cameras over objects in 3-D (n = 6, m = 2, k = 3: the 3 × 3 kernels),
//! and of two Doppler radars (n = 4, m = 3, k = 4: the order-k pivots).

use activesense::backend::cpu::Cpu;
use activesense::placement::TableScore;
use activesense::progress::NoProgress;
use activesense::tracking::scorer::{Backend, Batch};
use activesense::tracking::search;
use activesense::{Problem, Scenario, ScoreForm};
use criterion::Criterion;
use std::hint::black_box;
use std::time::Duration;

pub fn tables(c: &mut Criterion) {
    let s = Scenario::load("scenarios/paper_tracking.json").unwrap();
    let paper = Problem::new(&s).unwrap();
    let exported = paper.to_tables().unwrap();
    let table = Problem::from_tables(exported.clone()).unwrap();
    use activesense::placement::stations::{bearing_tables, doppler_tables, pan_tilt_tables, radar_tables};
    let bearing = Problem::from_tables(bearing_tables(1, 2, 3, 27).unwrap()).unwrap();
    // The radars under the paper's score settings (its form and λ), so that
    // the two differ in their sensors only.
    let radar = radar_tables(1, 2, 2, 27).unwrap().with_score(*exported.score()).unwrap();
    let radar = Problem::from_tables(radar).unwrap();
    // Both in the log form too (a form a user may choose: `ln` per placement).
    let log = TableScore { form: ScoreForm::Log, ..*exported.score() };
    let paper_log = Problem::from_tables(exported.clone().with_score(log).unwrap()).unwrap();
    let radar_log = Problem::from_tables(radar_tables(1, 2, 2, 27).unwrap().with_score(log).unwrap()).unwrap();
    // Two pan-tilt cameras in 3-D, in both forms of the paper's settings.
    let pan_tilt =
        Problem::from_tables(pan_tilt_tables(1, 2, 2, 27).unwrap().with_score(*exported.score()).unwrap()).unwrap();
    let pan_tilt_log = Problem::from_tables(pan_tilt_tables(1, 2, 2, 27).unwrap().with_score(log).unwrap()).unwrap();
    assert!(pan_tilt.wide() && pan_tilt_log.wide());
    let doppler =
        Problem::from_tables(doppler_tables(1, 2, 2, 27).unwrap().with_score(*exported.score()).unwrap()).unwrap();
    assert_eq!(doppler.dims(), 4);
    let cpu = Cpu::default();
    let mut g = c.benchmark_group("tables_M2");
    g.sample_size(10).measurement_time(Duration::from_secs(4));
    for (name, p) in [
        ("paper_scenario", &paper),
        ("paper_table", &table),
        ("bearing_table", &bearing),
        ("radar_table", &radar),
        ("paper_table_log", &paper_log),
        ("radar_table_log", &radar_log),
        ("pan_tilt_table", &pan_tilt),
        ("pan_tilt_table_log", &pan_tilt_log),
        ("doppler_table", &doppler),
    ] {
        g.bench_function(format!("{name}/exhaustive"), |b| {
            b.iter(|| search::exhaustive(&cpu, black_box(p), 1, &NoProgress).unwrap())
        });
        g.bench_function(format!("{name}/greedy"), |b| {
            b.iter(|| search::greedy(&cpu, black_box(p), 1, &NoProgress).unwrap())
        });
        let flat = activesense::bench::batch_placements(p, 1_000_000);
        g.bench_function(format!("{name}/batch_1e6"), |b| b.iter(|| cpu.score_batch(p, Batch::new(2, &flat)).unwrap()));
    }
    g.bench_function("paper_scenario/prepare", |b| b.iter(|| Problem::new(black_box(&s)).unwrap()));
    g.bench_function("paper_table/prepare", |b| b.iter(|| Problem::from_tables(black_box(exported.clone())).unwrap()));
    g.finish();
}
