#![doc = include_str!("../README.md")]
#![warn(missing_docs)]
#![forbid(unsafe_code)]
// Small fixed-size matrix code reads best with explicit indices, and `!(x > 0.0)`
// is the NaN-rejecting comparison we mean.
#![allow(clippy::needless_range_loop, clippy::neg_cmp_op_on_partial_ord)]

pub mod backend;
pub mod bench;
pub mod bound;
pub mod engine;
pub mod error;
pub mod fusion;
pub mod generate;
pub mod linalg;
pub mod model;
pub mod output;
#[cfg(feature = "plot")]
pub mod plot;
pub mod problem;
pub mod scenario;
pub mod score;
pub mod search;
pub mod simulate;
pub mod study;
pub mod tracker;

pub use backend::{Backend, BackendChoice, SearchSpace};
pub use engine::{Engine, Plan, SensorChoice};
pub use error::{Error, Result};
pub use problem::Problem;
pub use scenario::{AssociationNoise, Camera, CandidateGrid, Motion, Object, Scenario, ScoreConfig, ScoreForm, Sensor};
pub use score::Scores;
pub use search::Search;
