//! The integration tests, one binary (one link instead of nine): each
//! module is one family of tests, `common` their shared helpers.
//!
//! The GPU tests (`gpu`, and the GPU halves of the others) need the `gpu`
//! feature and run on any adapter, lavapipe included; the command-line tests
//! need the `cli` feature (the `activesense` program). Without default
//! features the rest still builds and runs: `cargo test --no-default-features`.

mod agreement;
mod batch;
mod brute_force;
#[cfg(feature = "cli")]
mod cli;
#[cfg(feature = "cli")]
mod cli_tables;
mod common;
mod constrained;
mod errors;
mod fuzz;
#[cfg(feature = "gpu")]
mod gpu;
mod lasting;
mod readme;
mod reliability;
mod search;
mod table_problems;
mod tables;
mod tactile;
mod walls;
