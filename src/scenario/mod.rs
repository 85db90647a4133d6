//! The input files, as serde types and their validation only (SPEC 1.6 and
//! SPEC 2): nothing here computes a prediction or a score.
//!
//! * [`tracking`] — the tracking scenario (SPEC 1.6, JSON version 1);
//! * [`tactile`] — the tactile scenario and its object model (SPEC 2);
//! * [`validate`] — parsing with field paths and the shared value checks.

pub mod tactile;
pub mod tracking;
pub mod validate;

pub use tracking::*;
pub(crate) use validate::parse_json;
