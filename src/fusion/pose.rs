//! The rigid pose `Y = [X, Y, Z, φx, φy, φz]` of paper Section V: the
//! rotation `R(φ) = Rz(φz) Ry(φy) Rx(φx)` (eq. 36), its derivatives, and the
//! model-to-world map `x_W = R(φ) x_M + X` (eq. 37).

/// A 3×3 matrix, row-major.
pub type Mat3 = [[f64; 3]; 3];

/// The pose vector `Y = [X, Y, Z, φx, φy, φz]`.
pub type Pose = [f64; 6];

fn mul(a: &Mat3, b: &Mat3) -> Mat3 {
    let mut c = [[0.0; 3]; 3];
    for r in 0..3 {
        for k in 0..3 {
            c[r][k] = (0..3).map(|t| a[r][t] * b[t][k]).sum();
        }
    }
    c
}

/// `M v`.
pub fn apply(m: &Mat3, v: &[f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|r| m[r][0] * v[0] + m[r][1] * v[1] + m[r][2] * v[2])
}

fn rx(a: f64) -> (Mat3, Mat3) {
    let (s, c) = a.sin_cos();
    ([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]], [[0.0, 0.0, 0.0], [0.0, -s, -c], [0.0, c, -s]])
}

fn ry(a: f64) -> (Mat3, Mat3) {
    let (s, c) = a.sin_cos();
    ([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]], [[-s, 0.0, c], [0.0, 0.0, 0.0], [-c, 0.0, -s]])
}

fn rz(a: f64) -> (Mat3, Mat3) {
    let (s, c) = a.sin_cos();
    ([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]], [[-s, -c, 0.0], [c, -s, 0.0], [0.0, 0.0, 0.0]])
}

/// `R(φ)` of eq. 36.
///
/// ```
/// let r = activesense::fusion::pose::rotation(&[0.0, 0.0, std::f64::consts::FRAC_PI_2]);
/// // A quarter turn about z takes x to y.
/// let y = activesense::fusion::pose::apply(&r, &[1.0, 0.0, 0.0]);
/// assert!((y[0]).abs() < 1e-15 && (y[1] - 1.0).abs() < 1e-15);
/// ```
pub fn rotation(phi: &[f64; 3]) -> Mat3 {
    let (x, _) = rx(phi[0]);
    let (y, _) = ry(phi[1]);
    let (z, _) = rz(phi[2]);
    mul(&z, &mul(&y, &x))
}

/// `R(φ)` and `[∂R/∂φx, ∂R/∂φy, ∂R/∂φz]` (used by eq. 52 and its analogues).
pub fn rotation_and_derivatives(phi: &[f64; 3]) -> (Mat3, [Mat3; 3]) {
    let (x, dx) = rx(phi[0]);
    let (y, dy) = ry(phi[1]);
    let (z, dz) = rz(phi[2]);
    let r = mul(&z, &mul(&y, &x));
    (r, [mul(&z, &mul(&y, &dx)), mul(&z, &mul(&dy, &x)), mul(&dz, &mul(&y, &x))])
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
    let (ra, rb) = (rotation(&angles(a)), rotation(&angles(b)));
    // tr(Ra Rbᵀ) = Σ_rc Ra[r][c] Rb[r][c]
    let tr: f64 = (0..3).flat_map(|r| (0..3).map(move |c| (r, c))).map(|(r, c)| ra[r][c] * rb[r][c]).sum();
    ((tr - 1.0) / 2.0).clamp(-1.0, 1.0).acos()
}

/// The distance between the positions of two poses.
pub fn position_error(a: &Pose, b: &Pose) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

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
