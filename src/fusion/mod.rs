//! Visual and tactile fusion (paper Section V, SPEC 2): a fixed camera gives
//! a rough 6-DOF pose of a known object; the contact sites a tactile sensor
//! should touch are chosen to maximise `det P_Y⁻¹` (eq. 60); the readings
//! refine the pose.
//!
//! * [`pose`] — the rotation of eq. 36 and the map of eq. 37;
//! * [`observe`] — camera point, tactile point and tactile edge observations
//!   with analytic Jacobians (eq. 38–47, 51–53);
//! * [`scenario`] — the object model and scenario files;
//! * [`sites`] — candidate sites and the selection problem;
//! * [`ekf`] — the information-form pose filter (eq. 48–59);
//! * [`select`] — greedy and exhaustive contact selection on the backends;
//! * [`trial`] — Monte-Carlo trials of the whole pipeline.

pub mod ekf;
pub mod observe;
pub mod pose;
pub mod scenario;
pub mod select;
pub mod sites;
pub mod trial;
