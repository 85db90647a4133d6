//! The 1-D hand-eye camera of paper Section IV: projection, visibility,
//! noise (eq. 34) and the analytic Jacobian (eq. 7, 22; SPEC 1.2).

use crate::model::arm::CameraPose;
use crate::scenario::Camera;

/// What a camera would see of an object at a predicted position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    /// Predicted image coordinate `h = −f ξ / η` (eq. 12, 34).
    pub h: f64,
    /// `∂h/∂(x, y)`; the velocity part of `H` is zero.
    pub grad: [f64; 2],
    /// Noise variance `R = (c1 + c2 h²)²` (eq. 34).
    pub variance: f64,
}

impl Observation {
    /// The full 1×4 Jacobian `H = [∂h/∂x, ∂h/∂y, 0, 0]`.
    pub fn jacobian(&self) -> [f64; 4] {
        [self.grad[0], self.grad[1], 0.0, 0.0]
    }

    /// `H P Hᵀ` for a 4×4 covariance `P` (only its position block matters).
    pub fn predicted_variance(&self, p: &[[f64; 4]; 4]) -> f64 {
        let g = self.grad;
        g[0] * g[0] * p[0][0] + 2.0 * g[0] * g[1] * p[0][1] + g[1] * g[1] * p[1][1]
    }
}

/// Depth `η` and lateral offset `ξ` of point `o` in the camera frame.
#[inline]
pub fn camera_frame(pose: &CameraPose, o: [f64; 2]) -> (f64, f64) {
    let (s, c) = pose.heading.sin_cos();
    let d = [o[0] - pose.position[0], o[1] - pose.position[1]];
    let eta = d[0] * c + d[1] * s; // d · e_f
    let xi = -d[0] * s + d[1] * c; // d · e_l
    (eta, xi)
}

/// Projects `o` whenever it is in front of the camera (`η > min_depth`),
/// with `∂h/∂o = −(f/η²)(η e_l − ξ e_f)` (SPEC 1.2), whether or not `h` falls
/// inside the image. The tracker linearises there; [`observe`] adds the
/// field-of-view test.
#[inline]
pub fn project(camera: &Camera, pose: &CameraPose, o: [f64; 2]) -> Option<Observation> {
    let (eta, xi) = camera_frame(pose, o);
    if !(eta > camera.min_depth) {
        return None;
    }
    let f = camera.focal_length;
    let h = -f * xi / eta;
    let (s, c) = pose.heading.sin_cos();
    let (e_f, e_l) = ([c, s], [-s, c]);
    let k = -f / (eta * eta);
    let grad = [k * (eta * e_l[0] - xi * e_f[0]), k * (eta * e_l[1] - xi * e_f[1])];
    let sigma = camera.c1 + camera.c2 * h * h;
    Some(Observation { h, grad, variance: sigma * sigma })
}

/// Projects `o`: `Some` iff visible (`η > min_depth` and `|h| ≤ half_width`).
///
/// ```
/// use activesense::model::{arm::CameraPose, camera::observe};
/// use activesense::Camera;
/// let cam = Camera { focal_length: 1.0, c1: 0.01, c2: 0.0, half_width: 1.0, min_depth: 1e-3 };
/// let pose = CameraPose { position: [0.0, 0.0], heading: 0.0 };
/// let obs = observe(&cam, &pose, [2.0, 1.0]).unwrap();
/// assert_eq!(obs.h, -0.5);                           // −f ξ/η = −1/2
/// assert!(observe(&cam, &pose, [-2.0, 1.0]).is_none()); // behind the camera
/// ```
#[inline]
pub fn observe(camera: &Camera, pose: &CameraPose, o: [f64; 2]) -> Option<Observation> {
    project(camera, pose, o).filter(|obs| obs.h.abs() <= camera.half_width)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jacobian_matches_central_differences() {
        let cam = Camera { focal_length: 1.3, c1: 0.01, c2: 0.05, half_width: 10.0, min_depth: 1e-3 };
        let mut state = 0x9e3779b97f4a7c15u64;
        let mut u = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut checked = 0;
        for _ in 0..500 {
            let pose = CameraPose { position: [u() - 0.5, u() - 0.5], heading: 6.3 * u() };
            let o = [u() * 2.0 - 1.0, u() * 2.0 - 1.0];
            let Some(obs) = observe(&cam, &pose, o) else { continue };
            let eps = 1e-6;
            for axis in 0..2 {
                let (mut a, mut b) = (o, o);
                a[axis] += eps;
                b[axis] -= eps;
                let h = |p: [f64; 2]| {
                    let (eta, xi) = camera_frame(&pose, p);
                    -cam.focal_length * xi / eta
                };
                let fd = (h(a) - h(b)) / (2.0 * eps);
                let tol = 1e-6 * (1.0 + fd.abs());
                assert!((fd - obs.grad[axis]).abs() < tol, "axis {axis}: fd {fd} vs {}", obs.grad[axis]);
            }
            checked += 1;
        }
        assert!(checked > 100, "only {checked} visible samples");
    }

    #[test]
    fn visibility_edges() {
        let cam = Camera { focal_length: 1.0, c1: 0.01, c2: 0.05, half_width: 0.5, min_depth: 0.1 };
        let pose = CameraPose { position: [0.0, 0.0], heading: 0.0 };
        assert!(observe(&cam, &pose, [0.1, 0.0]).is_none()); // η = min_depth is not > min_depth
        assert!(observe(&cam, &pose, [0.2, 0.0]).is_some());
        assert!(observe(&cam, &pose, [1.0, -0.5]).is_some()); // |h| = half_width is visible
        assert!(observe(&cam, &pose, [1.0, -0.51]).is_none());
        let obs = observe(&cam, &pose, [1.0, -0.5]).unwrap();
        assert!((obs.variance - (0.01f64 + 0.05 * 0.25).powi(2)).abs() < 1e-18);
    }
}
