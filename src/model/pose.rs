//! The rigid pose `Y = [X, Y, Z, φx, φy, φz]` of paper Section V: the
//! rotation `R(φ) = Rz(φz) Ry(φy) Rx(φx)` (eq. 36), its derivatives, and the
//! model-to-world map `x_W = R(φ) x_M + X` (eq. 37).

use nalgebra::{Matrix3, Rotation3, Vector3};

/// A 3×3 matrix, row-major.
pub type Mat3 = [[f64; 3]; 3];

/// The pose vector `Y = [X, Y, Z, φx, φy, φz]`.
pub type Pose = [f64; 6];

/// `M v`.
pub fn apply(m: &Mat3, v: &[f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|r| m[r][0] * v[0] + m[r][1] * v[1] + m[r][2] * v[2])
}

/// A 3×3 matrix as a row-major array.
fn rows(m: &Matrix3<f64>) -> Mat3 {
    std::array::from_fn(|r| std::array::from_fn(|c| m[(r, c)]))
}

/// `R(φ)` of eq. 36: nalgebra's roll–pitch–yaw `Rz(φz) Ry(φy) Rx(φx)`.
///
/// ```
/// let r = activesense::model::pose::rotation(&[0.0, 0.0, std::f64::consts::FRAC_PI_2]);
/// // A quarter turn about z takes x to y.
/// let y = activesense::model::pose::apply(&r, &[1.0, 0.0, 0.0]);
/// assert!((y[0]).abs() < 1e-15 && (y[1] - 1.0).abs() < 1e-15);
/// ```
pub fn rotation(phi: &[f64; 3]) -> Mat3 {
    rows(Rotation3::from_euler_angles(phi[0], phi[1], phi[2]).matrix())
}

/// `R(φ)` and `[∂R/∂φx, ∂R/∂φy, ∂R/∂φz]` (used by eq. 52 and its analogues):
/// an elementary rotation about the unit axis `e` has `∂R_e(a)/∂a = [e]× R_e(a)`.
pub fn rotation_and_derivatives(phi: &[f64; 3]) -> (Mat3, [Mat3; 3]) {
    let axes = [Vector3::x(), Vector3::y(), Vector3::z()];
    let [x, y, z] = [0, 1, 2].map(|k| *Rotation3::new(axes[k] * phi[k]).matrix());
    let [kx, ky, kz] = axes.map(|e| e.cross_matrix());
    let r = z * y * x;
    (rows(&r), [rows(&(z * y * kx * x)), rows(&(z * ky * y * x)), rows(&(kz * z * y * x))])
}

/// The orientation part `φ` of a pose.
pub fn angles(y: &Pose) -> [f64; 3] {
    [y[3], y[4], y[5]]
}

/// `x_W = R(φ) x_M + X` (eq. 37).
pub fn to_world(y: &Pose, x_m: &[f64; 3]) -> [f64; 3] {
    let r = apply(&rotation(&angles(y)), x_m);
    [r[0] + y[0], r[1] + y[1], r[2] + y[2]]
}

/// The angle (radians) of the rotation `R(φ_a) R(φ_b)ᵀ` between two
/// orientations: `acos((tr − 1)/2)`, clamped.
pub fn rotation_error(a: &Pose, b: &Pose) -> f64 {
    let euler = |y: &Pose| Rotation3::from_euler_angles(y[3], y[4], y[5]);
    let tr = (euler(a) * euler(b).inverse()).matrix().trace();
    ((tr - 1.0) / 2.0).clamp(-1.0, 1.0).acos()
}

/// The distance between the positions of two poses.
pub fn position_error(a: &Pose, b: &Pose) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mul(a: &Mat3, b: &Mat3) -> Mat3 {
        std::array::from_fn(|r| std::array::from_fn(|c| (0..3).map(|t| a[r][t] * b[t][c]).sum()))
    }

    /// eq. 36 written out, `Rz(φz) Ry(φy) Rx(φx)`, independently of
    /// nalgebra's Euler-angle convention.
    #[test]
    fn rotation_is_eq_36() {
        let phi = [0.3, -0.7, 1.9];
        let (s, c) = (phi.map(f64::sin), phi.map(f64::cos));
        let rx = [[1.0, 0.0, 0.0], [0.0, c[0], -s[0]], [0.0, s[0], c[0]]];
        let ry = [[c[1], 0.0, s[1]], [0.0, 1.0, 0.0], [-s[1], 0.0, c[1]]];
        let rz = [[c[2], -s[2], 0.0], [s[2], c[2], 0.0], [0.0, 0.0, 1.0]];
        let want = mul(&rz, &mul(&ry, &rx));
        let (got, _) = rotation_and_derivatives(&phi);
        for a in 0..3 {
            for b in 0..3 {
                assert!((rotation(&phi)[a][b] - want[a][b]).abs() < 1e-15, "R[{a}][{b}]");
                assert!((got[a][b] - want[a][b]).abs() < 1e-15, "R[{a}][{b}] with derivatives");
            }
        }
    }

    #[test]
    fn rotation_is_orthonormal_and_derivatives_match_differences() {
        let phi = [0.3, -0.7, 1.9];
        let (r, d) = rotation_and_derivatives(&phi);
        let rrt = mul(&r, &[0, 1, 2].map(|a| [0, 1, 2].map(|b| r[b][a])));
        for a in 0..3 {
            for b in 0..3 {
                assert!((rrt[a][b] - if a == b { 1.0 } else { 0.0 }).abs() < 1e-14);
            }
        }
        let h = 1e-6;
        for k in 0..3 {
            let (mut p, mut m) = (phi, phi);
            p[k] += h;
            m[k] -= h;
            let (rp, rm) = (rotation(&p), rotation(&m));
            for a in 0..3 {
                for b in 0..3 {
                    let fd = (rp[a][b] - rm[a][b]) / (2.0 * h);
                    assert!((fd - d[k][a][b]).abs() < 1e-9, "∂R/∂φ{k} [{a}][{b}]");
                }
            }
        }
    }

    #[test]
    fn rotation_error_of_a_known_turn() {
        let a = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let b = [1.0, 2.0, 3.0, 0.0, 0.0, 0.25];
        assert!((rotation_error(&a, &b) - 0.25).abs() < 1e-12);
        assert!((position_error(&a, &b) - 14f64.sqrt()).abs() < 1e-15);
    }
}
