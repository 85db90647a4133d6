//! The benchmarks, one criterion harness: `cargo bench` (or `cargo bench
//! -- GROUP` for one group). `cargo test` runs each benchmark once, untimed,
//! in criterion's test mode, so none can rot. `activesense bench` is the
//! quick fixed suite of the command line; these are its statistics.
//!
//! * [`tracking`] — greedy, refine, exact and exhaustive search, batch
//!   scoring, each score form's whole plan, and deadlines kept;
//! * [`tactile`] — contact-subset selection.

use criterion::{Criterion, criterion_group, criterion_main};

mod tactile;
mod tracking;

// No HTML plots: criterion's plotters backend needs system fonts, which a
// fresh machine may lack.
criterion_group! {
    name = benches;
    config = Criterion::default().without_plots();
    targets = tracking::paper, tracking::three, tracking::batch, tracking::strategies, tracking::forms,
        tracking::deadline, tactile::selection
}
criterion_main!(benches);
