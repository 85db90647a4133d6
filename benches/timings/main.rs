//! The benchmarks, one criterion harness: `cargo bench` (or `cargo bench
//! -- GROUP` for one group). `cargo test` runs each benchmark once, untimed,
//! in criterion's test mode, so none can rot. `activesense bench` is the
//! quick fixed suite of the command line; these are its statistics.
//!
//! * [`suite`] — the workloads of `activesense bench` (defined once, in
//!   `activesense::bench`), on every backend: exhaustive and greedy search,
//!   batch scoring, contact selection;
//! * [`tracking`] — every search strategy on two to four sensors, each score
//!   form's whole plan, deadlines kept, preparation, greedy and refine over
//!   thousands of sensors;
//! * [`tables`] — placement tables (SPEC 4) beside the scenario path.

use criterion::{Criterion, criterion_group, criterion_main};

mod suite;
mod tables;
mod tracking;

// No HTML plots: criterion's plotters backend needs system fonts, which a
// fresh machine may lack.
criterion_group! {
    name = benches;
    config = Criterion::default().without_plots();
    targets = suite::suite, tracking::prepare, tracking::strategies, tracking::forms, tracking::deadline,
        tracking::many_sensors, tracking::plan_calls, tracking::batch_columns, tracking::log_form, tables::tables
}
criterion_main!(benches);
