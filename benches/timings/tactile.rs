//! Contact selection (eq. 60) on the box with 10 000 surface samples
//! (10 012 candidate sites). Throughput is in site subsets scored.

use activesense::tactile::scorer::SubsetScorer;

use activesense::BackendChoice;
use activesense::backend::{cpu::Cpu, reference::Reference};
use activesense::tactile::{Setup, ekf::PoseEstimate, problem::ContactProblem};
use criterion::{BenchmarkId, Criterion, Throughput};
use std::hint::black_box;
use std::time::Duration;

fn problem() -> ContactProblem {
    let setup = Setup::load("scenarios/tactile_box_dense.json").unwrap();
    let s = &setup.scenario;
    let prior = PoseEstimate::new(s.prior.mean, &s.prior.covariance).unwrap();
    ContactProblem::new(prior.info, setup.sites.clone(), &prior.mean, s).unwrap()
}

pub fn selection(c: &mut Criterion) {
    let p = problem();
    let n = p.len() as u64;
    let mut scorers: Vec<(&str, Box<dyn SubsetScorer>)> =
        vec![("cpu", Box::new(Cpu::default())), ("reference", Box::new(Reference))];
    match activesense::backend::create(BackendChoice::Gpu) {
        Ok(g) => scorers.push(("gpu", g.backend)),
        Err(e) => eprintln!("gpu benchmarks skipped: {e}"),
    }
    let mut g = c.benchmark_group("tactile_sites_k1");
    g.throughput(Throughput::Elements(n));
    g.sample_size(10);
    for (name, s) in &scorers {
        g.bench_function(BenchmarkId::from_parameter(name), |b| {
            b.iter(|| s.best_subset(black_box(&p), &[], 1).unwrap())
        });
    }
    g.finish();
    let mut g = c.benchmark_group("tactile_pairs_k2");
    g.throughput(Throughput::Elements(n * (n - 1) / 2));
    g.sample_size(10).measurement_time(Duration::from_secs(10));
    // The reference scores ~10⁶ subsets/s: about a minute per run.
    for (name, s) in scorers.iter().filter(|(n, _)| *n != "reference") {
        g.bench_function(BenchmarkId::from_parameter(name), |b| {
            b.iter(|| s.best_subset(black_box(&p), &[], 2).unwrap())
        });
    }
    g.finish();
}
