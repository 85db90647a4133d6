#![doc = include_str!("../README.md")]
#![warn(missing_docs)]
#![forbid(unsafe_code)]
// Small fixed-size matrix code reads best with explicit indices, and `!(x > 0.0)`
// is the NaN-rejecting comparison we mean.
#![allow(clippy::needless_range_loop, clippy::neg_cmp_op_on_partial_ord)]

pub mod backend;
pub mod bench;
pub mod engine;
pub mod error;
pub mod generate;
pub mod model;
pub mod output;
#[cfg(feature = "plot")]
pub mod plot;
pub mod progress;
pub mod scenario;
pub mod stats;
pub mod tactile;
pub mod tracking;

pub use backend::BackendChoice;
pub use engine::{Engine, Plan, SensorChoice};
pub use error::{Error, Result};
pub use scenario::{
    AssociationNoise, Camera, CandidateGrid, Detection, Motion, Object, Scenario, ScoreConfig, ScoreForm, Sensor,
};
pub use tracking::problem::Problem;
pub use tracking::score::Scores;
pub use tracking::scorer::{Backend, SearchSpace};
pub use tracking::search::Search;
