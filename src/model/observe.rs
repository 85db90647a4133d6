//! The three observation models of paper Section V with their analytic
//! Jacobians with respect to the pose `Y = [X, Y, Z, φx, φy, φz]`:
//!
//! * camera point, `x_f = f (x_W/z_W, y_W/z_W)` (eq. 38–39), Jacobian
//!   eq. 51–53;
//! * tactile point, `x_T = x_W` (eq. 40);
//! * tactile edge, `p_T = ξ(Y; p_M) = [a_W, b_W, p_W, q_W]` (eq. 41–47).
//!
//! Each returns a [`Linearised`] observation: the predicted measurement and
//! its Jacobian at the given pose (the EKF linearisation of eq. 48–59).

use super::pose::{Pose, angles, apply, rotation, rotation_and_derivatives};

/// A predicted measurement of dimension `dim` (2, 3 or 4) and its Jacobian.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Linearised {
    /// Measurement dimension.
    pub dim: usize,
    /// The noise-free measurement `h(Y)` (first `dim` entries).
    pub value: [f64; 4],
    /// `∂h/∂Y` (first `dim` rows).
    pub jacobian: [[f64; 6]; 4],
}

/// Camera observation of model point `x_m` (eq. 38–39, 51–53); `None` when
/// the point is not in front of the camera (`z_W ≤ 0`, SPEC 2).
pub fn camera_point(y: &Pose, x_m: &[f64; 3], focal_length: f64) -> Option<Linearised> {
    let (r, d) = rotation_and_derivatives(&angles(y));
    let rx = apply(&r, x_m);
    let w = [rx[0] + y[0], rx[1] + y[1], rx[2] + y[2]];
    if !(w[2] > 0.0) {
        return None;
    }
    let f = focal_length;
    let iz = 1.0 / w[2];
    // eq. 53: ∂h/∂x_W
    let dh = [[f * iz, 0.0, -w[0] * f * iz * iz], [0.0, f * iz, -w[1] * f * iz * iz]];
    let mut out = Linearised { dim: 2, value: [f * w[0] * iz, f * w[1] * iz, 0.0, 0.0], jacobian: [[0.0; 6]; 4] };
    let dphi: [[f64; 3]; 3] = [0, 1, 2].map(|k| apply(&d[k], x_m));
    for row in 0..2 {
        for c in 0..3 {
            // eq. 51: ∂h/∂X = ∂h/∂x_W
            out.jacobian[row][c] = dh[row][c];
        }
        for k in 0..3 {
            // eq. 52: ∂h/∂φ_k = ∂h/∂x_W · ∂R/∂φ_k x_M
            out.jacobian[row][3 + k] = (0..3).map(|c| dh[row][c] * dphi[k][c]).sum();
        }
    }
    Some(out)
}

/// Tactile observation of model point `x_m`: its world coordinates (eq. 40).
pub fn tactile_point(y: &Pose, x_m: &[f64; 3]) -> Linearised {
    let (r, d) = rotation_and_derivatives(&angles(y));
    let rx = apply(&r, x_m);
    let mut out =
        Linearised { dim: 3, value: [rx[0] + y[0], rx[1] + y[1], rx[2] + y[2], 0.0], jacobian: [[0.0; 6]; 4] };
    for k in 0..3 {
        let col = apply(&d[k], x_m);
        for row in 0..3 {
            out.jacobian[row][row] = 1.0;
            out.jacobian[row][3 + k] = col[row];
        }
    }
    out
}

/// An edge in the paper's parametrisation (eq. 41): `x = a z + p`,
/// `y = b z + q`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EdgeParams {
    /// `[a, b, p, q]`.
    pub p: [f64; 4],
}

/// Why an edge is not a valid tactile candidate (SPEC 2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum EdgeDegeneracy {
    /// The segment is (nearly) perpendicular to the model's z axis: eq. 41
    /// cannot describe it. Holds `|cos|` of its angle to the z axis.
    Model(f64),
    /// At the pose, the world form is degenerate (`r31 a + r32 b + r33 ≈ 0`,
    /// eq. 43): the edge is (nearly) perpendicular to the world z axis.
    World(f64),
    /// The two end points coincide.
    Zero,
}

impl std::fmt::Display for EdgeDegeneracy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            EdgeDegeneracy::Model(c) => write!(f, "perpendicular to the model z axis (|cos| = {c:.3})"),
            EdgeDegeneracy::World(c) => write!(f, "perpendicular to the world z axis at the estimate (|cos| = {c:.3})"),
            EdgeDegeneracy::Zero => write!(f, "zero length"),
        }
    }
}

/// The eq. 41 parameters of the segment `v1 → v2` in model coordinates;
/// degenerate when `|cos|` of its angle to the z axis is below `min_cos`.
pub fn edge_params(v1: &[f64; 3], v2: &[f64; 3], min_cos: f64) -> Result<EdgeParams, EdgeDegeneracy> {
    let d = [v2[0] - v1[0], v2[1] - v1[1], v2[2] - v1[2]];
    let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    if !(len > 0.0) {
        return Err(EdgeDegeneracy::Zero);
    }
    let cos = d[2].abs() / len;
    if cos < min_cos {
        return Err(EdgeDegeneracy::Model(cos));
    }
    let (a, b) = (d[0] / d[2], d[1] / d[2]);
    Ok(EdgeParams { p: [a, b, v1[0] - a * v1[2], v1[1] - b * v1[2]] })
}

/// Whether the world form of `edge` at pose `y` is degenerate (see
/// [`EdgeDegeneracy::World`]).
pub fn edge_world_check(y: &Pose, edge: &EdgeParams, min_cos: f64) -> Result<(), EdgeDegeneracy> {
    let r = rotation(&angles(y));
    let u = apply(&r, &[edge.p[0], edge.p[1], 1.0]);
    let cos = u[2].abs() / (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
    if cos < min_cos { Err(EdgeDegeneracy::World(cos)) } else { Ok(()) }
}

/// Tactile observation of an edge: `ξ(Y; p_M)` of eq. 45–47 and its
/// Jacobian (the derivative of eq. 45, derived in the comments).
pub fn tactile_edge(y: &Pose, edge: &EdgeParams, min_cos: f64) -> Result<Linearised, EdgeDegeneracy> {
    edge_world_check(y, edge, min_cos)?;
    let [a, b, p, q] = edge.p;
    let (r, d) = rotation_and_derivatives(&angles(y));
    // World direction R [a, b, 1] = (nx, ny, den); eq. 43's denominator.
    let nx = r[0][0] * a + r[0][1] * b + r[0][2];
    let ny = r[1][0] * a + r[1][1] * b + r[1][2];
    let den = r[2][0] * a + r[2][1] * b + r[2][2];
    // z_M of the point of the edge with z_W = 0, negated: s = (r31 p + r32 q + Z) / den.
    let t = r[2][0] * p + r[2][1] * q + y[2];
    let s = t / den;
    let (aw, bw) = (nx / den, ny / den);
    let pw = r[0][0] * p + r[0][1] * q + y[0] - s * nx;
    let qw = r[1][0] * p + r[1][1] * q + y[1] - s * ny;
    let mut out = Linearised { dim: 4, value: [aw, bw, pw, qw], jacobian: [[0.0; 6]; 4] };
    // ∂/∂X, ∂/∂Y: p_W and q_W shift one to one; ∂/∂Z: ∂s/∂Z = 1/den.
    out.jacobian[2][0] = 1.0;
    out.jacobian[3][1] = 1.0;
    out.jacobian[2][2] = -aw;
    out.jacobian[3][2] = -bw;
    for k in 0..3 {
        let dr = &d[k];
        let dnx = dr[0][0] * a + dr[0][1] * b + dr[0][2];
        let dny = dr[1][0] * a + dr[1][1] * b + dr[1][2];
        let dden = dr[2][0] * a + dr[2][1] * b + dr[2][2];
        let dt = dr[2][0] * p + dr[2][1] * q;
        let ds = (dt - s * dden) / den;
        out.jacobian[0][3 + k] = (dnx - aw * dden) / den;
        out.jacobian[1][3 + k] = (dny - bw * dden) / den;
        out.jacobian[2][3 + k] = dr[0][0] * p + dr[0][1] * q - ds * nx - s * dnx;
        out.jacobian[3][3 + k] = dr[1][0] * p + dr[1][1] * q - ds * ny - s * dny;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::pose::to_world;
    use rand_chacha::ChaCha8Rng;
    use rand_core::SeedableRng;

    fn random_pose(rng: &mut ChaCha8Rng) -> Pose {
        let u = |rng: &mut ChaCha8Rng, lo: f64, hi: f64| lo + (hi - lo) * crate::generate::uniform(rng);
        [
            u(rng, -0.3, 0.3),
            u(rng, -0.3, 0.3),
            u(rng, 1.0, 2.0),
            u(rng, -1.0, 1.0),
            u(rng, -1.0, 1.0),
            u(rng, -3.0, 3.0),
        ]
    }

    /// Central differences of `f` at `y`, compared with `lin`'s Jacobian.
    fn check(y: &Pose, lin: &Linearised, f: impl Fn(&Pose) -> [f64; 4], what: &str) {
        let h = 1e-6;
        for c in 0..6 {
            let (mut p, mut m) = (*y, *y);
            p[c] += h;
            m[c] -= h;
            let (fp, fm) = (f(&p), f(&m));
            for r in 0..lin.dim {
                let fd = (fp[r] - fm[r]) / (2.0 * h);
                let an = lin.jacobian[r][c];
                assert!((fd - an).abs() <= 1e-6 * (1.0 + an.abs()), "{what}: ∂h{r}/∂Y{c}: analytic {an}, fd {fd}");
            }
        }
    }

    #[test]
    fn jacobians_match_central_differences_over_random_poses() {
        let mut rng = ChaCha8Rng::seed_from_u64(crate::generate::test_seed("fusion jacobians"));
        let mut edges_checked = 0;
        for _ in 0..200 {
            let y = random_pose(&mut rng);
            let x_m = [0, 1, 2].map(|_| crate::generate::uniform(&mut rng) * 0.2 - 0.1);
            let cam = camera_point(&y, &x_m, 1.3).expect("in front");
            let w = to_world(&y, &x_m);
            assert!(
                (cam.value[0] - 1.3 * w[0] / w[2]).abs() < 1e-12 && (cam.value[1] - 1.3 * w[1] / w[2]).abs() < 1e-12
            );
            check(&y, &cam, |p| camera_point(p, &x_m, 1.3).unwrap().value, "camera point");
            let tp = tactile_point(&y, &x_m);
            check(&y, &tp, |p| tactile_point(p, &x_m).value, "tactile point");
            let v2 = [0, 1, 2].map(|_| crate::generate::uniform(&mut rng) * 0.2 - 0.1);
            if let Ok(e) = edge_params(&x_m, &v2, 0.2)
                && let Ok(te) = tactile_edge(&y, &e, 0.2)
            {
                check(&y, &te, |p| tactile_edge(p, &e, 0.0).unwrap().value, "tactile edge");
                edges_checked += 1;
            }
        }
        assert!(edges_checked > 50, "only {edges_checked} edges were valid");
    }

    #[test]
    fn the_world_edge_passes_through_the_transformed_end_points() {
        let y = [0.1, -0.2, 1.5, 0.4, -0.3, 0.9];
        let (v1, v2) = ([0.05, 0.02, -0.04], [-0.03, 0.06, 0.07]);
        let e = edge_params(&v1, &v2, 0.1).unwrap();
        let w = tactile_edge(&y, &e, 0.1).unwrap().value;
        for v in [v1, v2] {
            let x = to_world(&y, &v);
            assert!((x[0] - (w[0] * x[2] + w[2])).abs() < 1e-12);
            assert!((x[1] - (w[1] * x[2] + w[3])).abs() < 1e-12);
        }
    }

    #[test]
    fn degenerate_edges_are_reported() {
        let flat = edge_params(&[0.0, 0.0, 0.0], &[1.0, 0.0, 0.0], 0.1);
        assert!(matches!(flat, Err(EdgeDegeneracy::Model(c)) if c == 0.0));
        assert_eq!(edge_params(&[1.0; 3], &[1.0; 3], 0.1), Err(EdgeDegeneracy::Zero));
        // A vertical model edge turned a quarter about x lies in the world's xy plane.
        let e = edge_params(&[0.0, 0.0, 0.0], &[0.0, 0.0, 1.0], 0.1).unwrap();
        let y = [0.0, 0.0, 1.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0];
        assert!(matches!(tactile_edge(&y, &e, 0.1), Err(EdgeDegeneracy::World(_))));
    }

    #[test]
    fn points_behind_the_camera_are_unobservable() {
        let y = [0.0, 0.0, -1.0, 0.0, 0.0, 0.0];
        assert!(camera_point(&y, &[0.0, 0.0, 0.0], 1.0).is_none());
    }
}
