//! Visual and tactile fusion (paper Section V, SPEC 2): a fixed camera gives
//! a rough 6-DOF pose of a known object; the contact sites a tactile sensor
//! should touch are chosen to maximise `det P_Y⁻¹` (eq. 60); the readings
//! refine the pose. The pose and observation models are in
//! [`crate::model::pose`] and [`crate::model::observe`], the files in
//! [`crate::scenario::tactile`].
//!
//! * [`sites`] — candidate sites and their observations;
//! * [`problem`] — the selection problem, and [`Setup`]: a scenario checked
//!   against the representable range;
//! * [`ekf`] — the information-form pose filter (eq. 48–59);
//! * [`scorer`] — the contract every backend implements: [`scorer::SubsetScorer`];
//! * [`select`] — greedy and exhaustive contact selection on any backend;
//! * [`trial`] — Monte-Carlo trials of the whole pipeline.

pub mod ekf;
pub mod problem;
pub mod scorer;
pub mod select;
pub mod sites;
pub mod trial;

pub use problem::Setup;
