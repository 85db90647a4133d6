//! The front doors, one per application: each prepares its scenario once,
//! creates the backend ([`crate::backend::create`]) and offers every call a
//! user makes. The command line and the Python package use only these.
//!
//! * [`tracking`] — [`Engine`]: plans, batch scores, the closed loop, the study;
//! * [`input`] — [`Input`]: a scenario or a placement table, as `Engine` reads it;
//! * [`tactile`] — [`TactileEngine`]: contact selection and its trials.

pub mod input;
pub mod tactile;
pub mod tracking;

pub use input::Input;
pub use tactile::TactileEngine;
pub use tracking::{Engine, GapStudy, Plan, SensorChoice};

/// The GPU adapters wgpu can see (honours `WGPU_BACKEND`); empty without
/// the `gpu` feature.
pub fn adapters() -> Vec<crate::backend::AdapterReport> {
    #[cfg(feature = "gpu")]
    return crate::backend::gpu::adapters();
    #[cfg(not(feature = "gpu"))]
    Vec::new()
}
