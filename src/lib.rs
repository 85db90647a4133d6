//! Decide where to put sensors so that what they measure next is worth the
//! most: the active sensing method of Mukai & Ishikawa for multisensor
//! fusion, with the f64 reference, a fast CPU path and WGSL compute shaders.
//!
//! For every candidate placement of sensors on actuators (hand-eye cameras on
//! 3-joint arms), the library predicts each object's EKF posterior
//! information `det P⁻¹(t+1|t+1)` (eq. 8–9, 17–19, 23, 27) and how separable
//! the objects' predicted measurements are for data association
//! (`E_a`, eq. 13–16), scores the placement `I = E_all + λ E_a` (eq. 20) and
//! searches for the best: greedily (eq. 24–31), exhaustively, by coordinate
//! ascent (`refine`) or by branch and bound on a certified bound (`exact`).
//! "SPEC n.m" in the documentation is section n.m of the mathematical
//! contract, `docs/spec.md` in the repository.
//!
//! # Tracking (paper Section IV)
//!
//! [`Engine`] is the front door: a scenario, prepared once, with a backend.
//!
//! ```
//! use activesense::{BackendChoice, Engine, Scenario, Search};
//!
//! let scenario = Scenario::load("scenarios/paper_tracking.json")?;
//! let engine = Engine::new(&scenario, BackendChoice::Auto)?;
//!
//! // Batched scoring: one candidate index per sensor.
//! let scores = engine.score_batch(&[vec![364, 364], vec![0, 728]])?;
//! assert!(scores.iter().all(|s| s.score.is_finite()));
//!
//! // Planning.
//! let greedy = engine.plan(Search::Greedy)?;          // 2 × 729 evaluations
//! let best = engine.plan(Search::Exhaustive)?;        // 729² evaluations, streamed
//! assert!(best.scores.score >= greedy.scores.score);
//! for choice in &best.placement {
//!     println!("sensor {} → candidate {} joints {:?}", choice.sensor, choice.candidate, choice.joints);
//! }
//! # Ok::<(), activesense::Error>(())
//! ```
//!
//! The closed loop of Fig. 2 is [`Engine::simulate`] ([`tracking::simulate`],
//! [`tracking::runs`]); [`Engine::plan_until`] makes refine and exact search
//! anytime; every plan carries a certified upper bound
//! ([`tracking::bound`]).
//!
//! # Visual and tactile fusion (paper Section V)
//!
//! [`TactileEngine`] chooses where a tactile probe should touch an object
//! after a camera has estimated its pose (eq. 60), and runs Monte-Carlo
//! trials of the whole pipeline:
//!
//! ```
//! use activesense::{BackendChoice, TactileEngine};
//! use activesense::tactile::{select::Strategy, trial::TrialSettings};
//!
//! let engine = TactileEngine::load("scenarios/tactile_box.json", BackendChoice::Cpu)?;
//! let settings = TrialSettings { contacts: 2, strategies: vec![Strategy::Greedy], trials: 3, seed: 1 };
//! let report = engine.trials(&settings)?;
//! let greedy = report.summary("greedy").expect("a summary per strategy");
//! assert!(greedy.rotation_error_deg_mean.is_finite());
//! # Ok::<(), activesense::Error>(())
//! ```
//!
//! # Any sensor (paper Section II; SPEC 4)
//!
//! A [`placement::Tables`] states one step of the general problem for any
//! sensor: the objects' predicted covariances and, per sensor, candidate and
//! object, `H`, `R`, `h` and visibility. [`Engine::from_tables`] plans it with
//! every search, bound and backend; [`Problem::to_tables`] writes a scenario
//! as its table (SPEC 4.5).
//!
//! ```
//! use activesense::{BackendChoice, Engine, Search};
//! let table = activesense::placement::stations::bearing_tables(1, 2, 2, 5)?; // 2 sensors × 25 stations
//! let plan = Engine::from_tables(table, BackendChoice::Cpu)?.plan(Search::Exact)?;
//! assert!(plan.optimal && plan.placement.iter().all(|c| c.joints.is_none()));
//! # Ok::<(), activesense::Error>(())
//! ```
//!
//! # The house
//!
//! The placement core's input, [`placement`] (tables of any sensor), under
//! two applications, [`tracking`] and [`tactile`], each owning the scorer
//! contract its backends implement ([`tracking::scorer::Backend`],
//! [`tactile::scorer::SubsetScorer`]), on shared parts: [`model`] (the
//! physics), [`scenario`] (the files), [`progress`], [`stats`]. The
//! [`backend`]s implement both contracts: [`backend::reference`] (f64,
//! faer: the oracle of the tests), [`backend::cpu`] (the fast path) and
//! `backend::gpu` (feature `gpu`). [`engine`] holds the front doors.
//!
//! # Features
//!
//! `gpu` (the WGSL backend: wgpu, pollster), `plot` (PNG figures: plotters)
//! and `cli` (the `activesense` program: clap, indicatif; it needs the other
//! two), all on by default. `default-features = false` is the lean library:
//! model, scores, searches, tracker and the tactile pipeline on the
//! `reference` and `cpu` backends, with none of those crates; asking it for
//! `gpu` is an error saying the build has no GPU backend, and `auto` falls
//! back to `cpu`. Under `cli`, [`BackendChoice`], [`Search`] and the
//! policy, strategy and association enums derive clap's
//! `ValueEnum`.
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
pub mod placement;
#[cfg(feature = "plot")]
pub mod plot;
pub mod progress;
pub mod scenario;
pub mod stats;
pub mod tactile;
pub mod tracking;

pub use backend::BackendChoice;
pub use engine::{Engine, Plan, SensorChoice, TactileEngine};
pub use error::{Error, Result};
pub use scenario::{
    AssociationNoise, Camera, CandidateGrid, Detection, Motion, Object, Scenario, ScoreConfig, ScoreForm, SearchTarget,
    Sensor,
};
pub use tracking::problem::Problem;
pub use tracking::score::Scores;
pub use tracking::scorer::{Backend, SearchSpace};
pub use tracking::search::Search;
