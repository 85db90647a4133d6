//! The pose filter of paper Section V in information form (eq. 48–50 for
//! the camera, 54–56 for tactile points, 57–59 for tactile edges): the state
//! is static, so there is no prediction; each measurement adds
//! `Hᵀ R⁻¹ H` to the information `P⁻¹`, and the gain is `W = P Hᵀ R⁻¹` with
//! the updated `P`. `P` is recomputed from the information by a Cholesky
//! inverse (exactly symmetric, positive definite by construction), so the
//! covariance cannot drift out of the SPD cone.

use crate::error::{Error, Result};
use crate::model::observe::Linearised;
use crate::model::pose::Pose;
use nalgebra::{Cholesky, DMatrix, DVector, Matrix6, Vector6};

/// A pose estimate: `Ŷ` and `P_Y⁻¹`.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseEstimate {
    /// `Ŷ`.
    pub mean: Pose,
    /// `P_Y⁻¹`, row-major 6×6.
    pub info: [f64; 36],
}

/// `M⁻¹` of a symmetric positive definite `M` through its Cholesky factor,
/// made exactly symmetric; `None` unless `M` factors.
fn spd_inverse(m: Matrix6<f64>) -> Option<Matrix6<f64>> {
    let inv = Cholesky::new(m)?.inverse();
    Some((inv + inv.transpose()) * 0.5)
}

/// A 6×6 matrix as a row-major array.
fn rows(m: &Matrix6<f64>) -> [f64; 36] {
    std::array::from_fn(|t| m[(t / 6, t % 6)])
}

impl PoseEstimate {
    /// From a prior mean and covariance.
    pub fn new(mean: Pose, covariance: &[[f64; 6]; 6]) -> Result<PoseEstimate> {
        let inv = spd_inverse(Matrix6::from_fn(|r, c| covariance[r][c]))
            .ok_or_else(|| Error::invalid("prior.covariance", "not positive definite"))?;
        Ok(PoseEstimate { mean, info: rows(&inv) })
    }

    /// `P_Y⁻¹` as a matrix.
    pub fn info_matrix(&self) -> Matrix6<f64> {
        Matrix6::from_row_slice(&self.info)
    }

    /// `ln det P_Y⁻¹ = 2 Σ ln L_kk`, the quantity eq. 60 maximises.
    pub fn ln_det_info(&self) -> f64 {
        Cholesky::new(self.info_matrix())
            .map_or(f64::NEG_INFINITY, |l| 2.0 * l.l_dirty().diagonal().iter().map(|d| d.ln()).sum::<f64>())
    }

    /// One EKF update with measurement `z` of the linearised model `lin`
    /// (evaluated at the current mean) and noise `noise` (`dim × dim`,
    /// row-major): eq. 48/55/58 for the information, eq. 50/56/59 for the gain.
    pub fn update(&mut self, lin: &Linearised, z: &[f64], noise: &[f64]) -> Result<()> {
        let d = lin.dim;
        let h = DMatrix::from_fn(d, 6, |k, c| lin.jacobian[k][c]);
        let r_inv = Cholesky::new(DMatrix::from_row_slice(d, d, noise))
            .ok_or_else(|| Error::Numerical("measurement noise is not SPD".into()))?
            .inverse();
        // Hᵀ R⁻¹ (6 × d), and the information Hᵀ R⁻¹ H it adds.
        let ht_ri = h.transpose() * r_inv;
        let added = &ht_ri * &h;
        let j = self.info_matrix() + Matrix6::from_fn(|r, c| added[(r, c)]);
        // Symmetrise against rounding, then P = (P⁻¹)⁻¹.
        let j = (j + j.transpose()) * 0.5;
        self.info = rows(&j);
        // Inside the representable range (tactile::problem::Setup) this
        // factors; a linearisation far from the prior (a point nearly in the
        // camera plane at a wild estimate) can still make one measurement
        // swamp it.
        let p = spd_inverse(j).ok_or_else(|| {
            Error::Numerical(
                "the information after a measurement does not factor: the measurement, linearised at this \
                 estimate, is too precise in some direction for f64 to keep the estimate's own information"
                    .into(),
            )
        })?;
        let innovation = DVector::from_fn(d, |k, _| z[k] - lin.value[k]);
        // W (z − h) = P Hᵀ R⁻¹ (z − h)
        let v = ht_ri * innovation;
        let step = p * Vector6::from_fn(|r, _| v[r]);
        for r in 0..6 {
            self.mean[r] += step[r];
        }
        if self.mean.iter().any(|x| !x.is_finite()) {
            return Err(Error::Numerical("the estimate became non-finite (the filter diverged)".into()));
        }
        Ok(())
    }

    /// `P_Y` (row-major 6×6).
    pub fn covariance(&self) -> Vec<f64> {
        rows(&spd_inverse(self.info_matrix()).expect("information stays positive definite")).to_vec()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A linear measurement of the full state: the information update is
    /// exact Bayesian fusion, so mean and information have closed forms.
    #[test]
    fn linear_update_is_bayesian_fusion() {
        let mut cov = [[0.0; 6]; 6];
        for k in 0..6 {
            cov[k][k] = 0.5 + k as f64 * 0.1;
        }
        cov[0][1] = 0.1;
        cov[1][0] = 0.1;
        let mut e = PoseEstimate::new([0.0; 6], &cov).unwrap();
        let info0 = e.info;
        // Measure the first three coordinates, H = [I 0], R = 0.25 I.
        let mut lin = Linearised { dim: 3, value: [0.0; 4], jacobian: [[0.0; 6]; 4] };
        for k in 0..3 {
            lin.jacobian[k][k] = 1.0;
        }
        let noise = [0.25, 0.0, 0.0, 0.0, 0.25, 0.0, 0.0, 0.0, 0.25];
        e.update(&lin, &[1.0, 2.0, 3.0], &noise).unwrap();
        for k in 0..3 {
            assert!((e.info[k * 6 + k] - info0[k * 6 + k] - 4.0).abs() < 1e-12);
        }
        // Residual check of the mean: J_post μ = Hᵀ R⁻¹ z (prior mean 0).
        let rhs = [4.0, 8.0, 12.0, 0.0, 0.0, 0.0];
        for r in 0..6 {
            let jm: f64 = (0..6).map(|c| e.info[r * 6 + c] * e.mean[c]).sum();
            assert!((jm - rhs[r]).abs() < 1e-12, "row {r}: {jm} vs {}", rhs[r]);
        }
        assert!(e.ln_det_info() > PoseEstimate::new([0.0; 6], &cov).unwrap().ln_det_info());
    }
}
