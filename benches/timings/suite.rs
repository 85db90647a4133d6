//! The suite of `activesense bench` ([`activesense::bench::Suite`]), the
//! same workloads on every backend this machine has, with statistics.
//! Throughput is in placements (tactile: site subsets) evaluated.

use activesense::BackendChoice;
use activesense::backend::Scorer;
use activesense::backend::cpu::{Cpu, Kernel};
use activesense::backend::reference::Reference;
use activesense::bench::{Suite, Workload};
use criterion::{BenchmarkId, Criterion, Throughput};
use std::time::Duration;

/// Every backend this machine has; `gpu` when an adapter (lavapipe included) opens.
fn backends() -> Vec<(&'static str, Box<dyn Scorer>)> {
    let mut b: Vec<(&'static str, Box<dyn Scorer>)> = vec![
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

/// Whether criterion times `workload` on `backend`: what the suite runs,
/// less what ten samples would make take minutes (the reference's batch,
/// pairs and tables, the factor kernel's three cameras and pairs).
fn timed(suite: &Suite, workload: Workload, backend: &str) -> bool {
    suite.skip(workload, backend).is_none()
        && !matches!(
            (backend, workload),
            (
                "reference",
                Workload::Batch
                    | Workload::TactilePairs
                    | Workload::RadarTable
                    | Workload::PanTiltTable
                    | Workload::DopplerTable,
            ) | ("cpu-factor", Workload::ThreeExhaustive | Workload::TactileSites | Workload::TactilePairs)
        )
}

pub fn suite(c: &mut Criterion) {
    // `cargo bench` passes `--bench`; `cargo test` runs each benchmark once,
    // untimed, and then the suite's quick problems exercise the same calls.
    let timing = std::env::args().any(|a| a == "--bench");
    let suite = Suite::new(!timing).unwrap();
    let backends = backends();
    for workload in Workload::ALL {
        let mut g = c.benchmark_group(workload.group());
        g.throughput(Throughput::Elements(suite.units(workload)));
        g.sample_size(10);
        if matches!(workload, Workload::ThreeExhaustive | Workload::TactilePairs) {
            // lavapipe takes about 10 s an iteration here.
            g.measurement_time(Duration::from_secs(10));
        } else if workload == Workload::PaperExhaustive {
            g.measurement_time(Duration::from_secs(4));
        }
        for (name, b) in backends.iter().filter(|(name, _)| timed(&suite, workload, name)) {
            g.bench_function(BenchmarkId::from_parameter(name), |bch| {
                bch.iter(|| suite.run(workload, b.as_ref()).unwrap())
            });
        }
        g.finish();
    }
}
