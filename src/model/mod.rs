//! The physical model, independent of any backend and of either
//! application's search: object motion and prediction (eq. 1–4, 33), arm
//! kinematics (SPEC 1.2), the hand-eye camera (eq. 34), and the pose and
//! observations of visual–tactile fusion (eq. 36–47), and the packed
//! symmetric 2×2 and 4×4 algebra the fast paths share ([`packed`]).

pub mod arm;
pub mod camera;
pub mod motion;
pub mod observe;
pub mod packed;
pub mod pose;
