//! The physical model, independent of any backend: object motion and
//! prediction (eq. 1–4, 33), arm kinematics and candidate generation
//! (SPEC 1.2–1.3), and the hand-eye camera (eq. 34).

pub mod arm;
pub mod camera;
pub mod motion;
