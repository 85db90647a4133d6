//! Damped constant-velocity motion with wall reflection (eq. 3, 4, 10, 33; SPEC 1.1).

use crate::scenario::Motion;
use nalgebra::{Cholesky, Matrix4, Vector4};

/// The transition matrix `F` of eq. 33 (SPEC 1.1).
#[rustfmt::skip]
pub fn transition(dt: f64, damping: f64) -> Matrix4<f64> {
    Matrix4::new(
        1.0, 0.0, dt, 0.0,
        0.0, 1.0, 0.0, dt,
        0.0, 0.0, damping, 0.0,
        0.0, 0.0, 0.0, damping,
    )
}

/// A row-major 4×4 array as a matrix.
pub fn matrix4(a: &[[f64; 4]; 4]) -> Matrix4<f64> {
    Matrix4::from_fn(|r, c| a[r][c])
}

/// A 4×4 matrix as a row-major array, symmetrised exactly (`(M + Mᵀ)/2`),
/// so that the two triangles of a covariance never drift apart.
pub fn symmetric_rows4(m: &Matrix4<f64>) -> [[f64; 4]; 4] {
    std::array::from_fn(|r| std::array::from_fn(|c| 0.5 * (m[(r, c)] + m[(c, r)])))
}

/// Mirrors a position coordinate back inside `[lo, hi]`, once (SPEC 1.1).
/// Returns the new coordinate and whether it was mirrored.
#[inline]
pub fn reflect(x: f64, lo: f64, hi: f64) -> (f64, bool) {
    if x < lo {
        (2.0 * lo - x, true)
    } else if x > hi {
        (2.0 * hi - x, true)
    } else {
        (x, false)
    }
}

/// Applies the wall reflection to a state and, when given, its covariance
/// (SPEC 1.1): each position coordinate outside `walls` is mirrored, that
/// velocity component negated, and `P → J P Jᵀ` with the mirror map's
/// Jacobian `J = ∂x'/∂x = diag(s_x, s_y, s_x, s_y)`.
///
/// The mirror `x' = 2·xmax − x`, `vx' = −vx` negates the position error as
/// well as the velocity error, so on a mirrored axis both its position and
/// its velocity carry `s = −1`: `cov(x, vx)` keeps its sign, while every
/// covariance between the mirrored axis and the other one changes sign.
pub fn reflect_state(x: &mut [f64; 4], p: Option<&mut [[f64; 4]; 4]>, walls: &[f64; 4]) {
    let mut sign = [1.0f64; 4];
    for axis in 0..2 {
        let (v, flipped) = reflect(x[axis], walls[axis], walls[axis + 2]);
        if flipped {
            x[axis] = v;
            x[axis + 2] = -x[axis + 2];
            sign[axis] = -1.0;
            sign[axis + 2] = -1.0;
        }
    }
    if let Some(p) = p {
        for r in 0..4 {
            for c in 0..4 {
                p[r][c] *= sign[r] * sign[c];
            }
        }
    }
}

/// One prediction step, eq. 3–4: `x̂(t+1|t) = F x̂`, `P(t+1|t) = F P Fᵀ + G Q Gᵀ`,
/// then the wall reflection of SPEC 1.1.
///
/// ```
/// use activesense::model::motion::predict;
/// use activesense::Motion;
/// let p = [[1e-4, 0., 0., 0.], [0., 1e-4, 0., 0.], [0., 0., 1e-2, 0.], [0., 0., 0., 1e-2]];
/// let (x, _) = predict(&[0.99, 0.5, 1.0, 0.0], &p, 0.05,
///                      &Motion { damping: 0.98, velocity_noise: 0.05 }, &[0., 0., 1., 1.]);
/// // 0.99 + 0.05 = 1.04 is past the wall at 1: mirrored to 0.96, velocity negated.
/// assert!((x[0] - 0.96).abs() < 1e-12 && (x[2] + 0.98).abs() < 1e-12);
/// ```
pub fn predict(
    mean: &[f64; 4],
    cov: &[[f64; 4]; 4],
    dt: f64,
    motion: &Motion,
    walls: &[f64; 4],
) -> ([f64; 4], [[f64; 4]; 4]) {
    let f = transition(dt, motion.damping);
    let mut x: [f64; 4] = (f * Vector4::from(*mean)).into();
    let mut fpf = f * matrix4(cov) * f.transpose();
    // G Q Gᵀ adds q² to the velocity diagonal.
    let q2 = motion.velocity_noise * motion.velocity_noise;
    fpf[(2, 2)] += q2;
    fpf[(3, 3)] += q2;
    // Exact symmetry, so packed storage loses nothing.
    let mut p = symmetric_rows4(&fpf);
    reflect_state(&mut x, Some(&mut p), walls);
    (x, p)
}

/// The predicted object of SPEC 1.1: `x̂(t+1|t)`, `P(t+1|t)` and the derived
/// quantities every backend needs.
#[derive(Debug, Clone, PartialEq)]
pub struct Predicted {
    /// `x̂(t+1|t)`.
    pub mean: [f64; 4],
    /// `P(t+1|t)`.
    pub cov: [[f64; 4]; 4],
    /// `P(t+1|t)⁻¹`, the prior information of eq. 23 (exactly symmetric).
    pub info: Matrix4<f64>,
    /// `ln det P(t+1|t)⁻¹`.
    pub ln_det_info: f64,
}

impl Predicted {
    /// Predicts from `x̂(t|t)`, `P(t|t)`; `None` if the predicted covariance
    /// does not factor (impossible for a valid prior: it adds a PSD term).
    pub fn new(mean: &[f64; 4], cov: &[[f64; 4]; 4], dt: f64, motion: &Motion, walls: &[f64; 4]) -> Option<Predicted> {
        let (mean, cov) = predict(mean, cov, dt, motion, walls);
        let chol = Cholesky::new(matrix4(&cov))?;
        let info = matrix4(&symmetric_rows4(&chol.inverse()));
        // ln det P⁻¹ = −2 Σ ln L_kk.
        let ln_det_info = -2.0 * chol.l_dirty().diagonal().iter().map(|d| d.ln()).sum::<f64>();
        Some(Predicted { mean, cov, info, ln_det_info })
    }

    /// The predicted position `o = (x, y)`.
    pub fn position(&self) -> [f64; 2] {
        [self.mean[0], self.mean[1]]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prediction_matches_hand_computation() {
        let motion = Motion { damping: 0.5, velocity_noise: 0.1 };
        let p0 = [[1.0, 0.0, 0.0, 0.0], [0.0, 2.0, 0.0, 0.0], [0.0, 0.0, 3.0, 0.0], [0.0, 0.0, 0.0, 4.0]];
        let (x, p) = predict(&[0.5, 0.5, 1.0, -2.0], &p0, 0.1, &motion, &[-10.0, -10.0, 10.0, 10.0]);
        assert_eq!(x, [0.6, 0.3, 0.5, -1.0]);
        // P = F P0 Fᵀ + diag(0, 0, q², q²)
        assert!((p[0][0] - (1.0 + 0.01 * 3.0)).abs() < 1e-15);
        assert!((p[1][1] - (2.0 + 0.01 * 4.0)).abs() < 1e-15);
        assert!((p[0][2] - 0.1 * 0.5 * 3.0).abs() < 1e-15);
        assert!((p[2][2] - (0.25 * 3.0 + 0.01)).abs() < 1e-15);
        assert!((p[3][3] - (0.25 * 4.0 + 0.01)).abs() < 1e-15);
        assert_eq!(p[0][1], 0.0);
    }

    /// A correlated SPD covariance with every off-diagonal entry non-zero, so
    /// that every sign the mirror could get wrong is visible.
    fn correlated() -> [[f64; 4]; 4] {
        let b = [[0.02, 0.0, 0.0, 0.0], [0.011, 0.03, 0.0, 0.0], [0.04, -0.05, 0.2, 0.0], [-0.03, 0.06, 0.07, 0.25]];
        std::array::from_fn(|r| std::array::from_fn(|c| (0..4).map(|k| b[r][k] * b[c][k]).sum()))
    }

    /// The mean map's Jacobian by central differences, `∂ predict(x)/∂x`:
    /// past the wall the map is affine, so the differences are exact up to
    /// rounding. Independent of how `reflect_state` signs the covariance.
    fn numeric_jacobian(mean: &[f64; 4], dt: f64, motion: &Motion, walls: &[f64; 4]) -> [[f64; 4]; 4] {
        let zero = [[0.0; 4]; 4];
        let step = 1e-6;
        let mut jac = [[0.0; 4]; 4];
        for c in 0..4 {
            let (mut up, mut down) = (*mean, *mean);
            up[c] += step;
            down[c] -= step;
            let (xu, _) = predict(&up, &zero, dt, motion, walls);
            let (xd, _) = predict(&down, &zero, dt, motion, walls);
            for r in 0..4 {
                jac[r][c] = (xu[r] - xd[r]) / (2.0 * step);
            }
        }
        jac
    }

    /// SPEC 1.1: with no process noise, `P(t+1|t) = M P Mᵀ` for `M` the
    /// Jacobian of the whole prediction map (`F`, then the mirror), taken by
    /// central differences. Mirrors in x, in y, and in both at once.
    #[test]
    fn wall_reflection_covariance_is_the_mirror_jacobian_sandwich() {
        let motion = Motion { damping: 0.98, velocity_noise: 0.0 };
        let walls = [0.0, 0.0, 1.0, 1.0];
        let p0 = correlated();
        // Positions 0.02–0.03 from a wall, moving out at speed 1: 0.07–0.08
        // past it after dt = 0.1, so every mean perturbed by 1e-6 mirrors too.
        let cases = [("x", [0.98, 0.5, 1.0, 0.2]), ("y", [0.5, 0.02, -0.3, -1.0]), ("both", [0.03, 0.97, -1.0, 1.0])];
        for (axes, mean) in cases {
            let (_, p) = predict(&mean, &p0, 0.1, &motion, &walls);
            let m = numeric_jacobian(&mean, 0.1, &motion, &walls);
            for r in 0..4 {
                for c in 0..4 {
                    let want: f64 = (0..4).map(|a| (0..4).map(|b| m[r][a] * p0[a][b] * m[c][b]).sum::<f64>()).sum();
                    assert!(
                        (p[r][c] - want).abs() <= 1e-8 * (p[r][r] * p[c][c]).sqrt(),
                        "mirror in {axes}: P[{r}][{c}] = {} but the Jacobian gives {want}",
                        p[r][c]
                    );
                }
            }
        }
    }

    #[test]
    fn wall_reflection_mirrors_position_and_velocity() {
        let mut x = [-0.1, 1.2, -1.0, 2.0];
        reflect_state(&mut x, None, &[0.0, 0.0, 1.0, 1.0]);
        assert!((x[0] - 0.1).abs() < 1e-15 && (x[1] - 0.8).abs() < 1e-15);
        assert_eq!((x[2], x[3]), (1.0, -2.0));
        let mut inside = [0.5, 0.5, -1.0, 2.0];
        reflect_state(&mut inside, None, &[0.0, 0.0, 1.0, 1.0]);
        assert_eq!(inside, [0.5, 0.5, -1.0, 2.0]);
    }

    #[test]
    fn predicted_information_is_inverse_covariance() {
        let p0 = [[0.01, 0.002, 0.0, 0.0], [0.002, 0.02, 0.0, 0.001], [0.0, 0.0, 0.1, 0.0], [0.0, 0.001, 0.0, 0.1]];
        let m = Motion { damping: 0.98, velocity_noise: 0.05 };
        let pr = Predicted::new(&[0.5, 0.5, 0.1, 0.1], &p0, 0.05, &m, &[0.0, 0.0, 1.0, 1.0]).unwrap();
        for r in 0..4 {
            for c in 0..4 {
                let s: f64 = (0..4).map(|k| pr.cov[r][k] * pr.info[(k, c)]).sum();
                assert!((s - if r == c { 1.0 } else { 0.0 }).abs() < 1e-12);
            }
        }
        // ln det by LU, not by the Cholesky factor the prediction uses.
        assert!((pr.ln_det_info - pr.info.determinant().ln()).abs() < 1e-10);
    }
}
