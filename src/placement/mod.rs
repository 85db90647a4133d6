//! The placement core's input for any sensor: **placement tables** (SPEC 4),
//! the method of Section II of the paper written for any state, sensor and
//! measurement function (eq. 1–2, 5–9, 11–31).
//!
//! A table states one step of the problem directly: each object's predicted
//! covariance `P_i(t+1|t)` (eq. 5) and, per sensor, candidate and object,
//! whether the object is seen, the measurement Jacobian `H` at the predicted
//! mean (eq. 7), the noise `R`, the predicted measurement `h` (eq. 12) and
//! optionally a detection weight `p` (SPEC 1.8). The arm cameras of
//! Section IV are one producer of tables (`tracking::export`, SPEC 4.5); a
//! user's radar, pan-tilt camera or Stone Soup model is another.
//!
//! * [`tables`] — the [`Tables`] type, its accessors and its checks (SPEC 4.1, 4.4);
//! * [`file`] — the JSON table file (SPEC 4.6);
//! * [`stations`] — example producers: bearing-only sensors and range-bearing
//!   radars on movable platforms.
//!
//! The f64 oracle of a table's scores (SPEC 4.2) is
//! `backend::reference::Reference::score_tables`.

pub mod file;
pub mod stations;
pub mod tables;

pub use tables::{Entry, TableScore, TableSensor, Tables};

/// The most bytes the candidate tables of one problem may take (4 GiB):
/// larger problems are refused before anything is allocated.
pub const MAX_TABLE_BYTES: u64 = 4 << 30;

/// The largest state dimension `n` of a table (SPEC 4.1).
pub const MAX_STATE: usize = 6;

/// The largest measurement dimension `m_j` of a table's sensor (SPEC 4.1).
pub const MAX_MEASUREMENT: usize = 6;
