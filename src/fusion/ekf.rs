//! The pose filter of paper Section V in information form (eq. 48–50 for
//! the camera, 54–56 for tactile points, 57–59 for tactile edges): the state
//! is static, so there is no prediction; each measurement adds
//! `Hᵀ R⁻¹ H` to the information `P⁻¹`, and the gain is `W = P Hᵀ R⁻¹` with
//! the updated `P`. `P` is recomputed from the information by a Cholesky
//! inverse (exactly symmetric, positive definite by construction), so the
//! covariance cannot drift out of the SPD cone.

use super::observe::Linearised;
use super::pose::Pose;
use crate::error::{Error, Result};
use crate::linalg::{cholesky, ln_det_cholesky, spd_inverse};

/// A pose estimate: `Ŷ` and `P_Y⁻¹`.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseEstimate {
    /// `Ŷ`.
    pub mean: Pose,
    /// `P_Y⁻¹`, row-major 6×6.
    pub info: [f64; 36],
}

impl PoseEstimate {
    /// From a prior mean and covariance.
    pub fn new(mean: Pose, covariance: &[[f64; 6]; 6]) -> Result<PoseEstimate> {
        let flat: Vec<f64> = covariance.iter().flatten().copied().collect();
        let inv = spd_inverse(&flat, 6).ok_or_else(|| Error::invalid("prior.covariance", "not positive definite"))?;
        Ok(PoseEstimate { mean, info: inv.try_into().expect("36 entries") })
    }

    /// `ln det P_Y⁻¹`, the quantity eq. 60 maximises.
    pub fn ln_det_info(&self) -> f64 {
        cholesky(&self.info, 6).map_or(f64::NEG_INFINITY, |l| ln_det_cholesky(&l, 6))
    }

    /// One EKF update with measurement `z` of the linearised model `lin`
    /// (evaluated at the current mean) and noise `noise` (`dim × dim`,
    /// row-major): eq. 48/55/58 for the information, eq. 50/56/59 for the gain.
    pub fn update(&mut self, lin: &Linearised, z: &[f64], noise: &[f64]) -> Result<()> {
        let d = lin.dim;
        let r_inv = spd_inverse(noise, d).ok_or_else(|| Error::Numerical("measurement noise is not SPD".into()))?;
        // Hᵀ R⁻¹ (6 × d)
        let mut ht_ri = [[0.0; 4]; 6];
        for r in 0..6 {
            for c in 0..d {
                ht_ri[r][c] = (0..d).map(|k| lin.jacobian[k][r] * r_inv[k * d + c]).sum();
            }
        }
        for r in 0..6 {
            for c in 0..6 {
                self.info[r * 6 + c] += (0..d).map(|k| ht_ri[r][k] * lin.jacobian[k][c]).sum::<f64>();
            }
        }
        // Symmetrise against rounding, then P = (P⁻¹)⁻¹.
        for r in 0..6 {
            for c in 0..r {
                let v = 0.5 * (self.info[r * 6 + c] + self.info[c * 6 + r]);
                self.info[r * 6 + c] = v;
                self.info[c * 6 + r] = v;
            }
        }
        // Inside the representable range (fusion::scenario) this factors;
        // a linearisation far from the prior (a point nearly in the camera
        // plane at a wild estimate) can still make one measurement swamp it.
        let p = spd_inverse(&self.info, 6).ok_or_else(|| {
            Error::Numerical(
                "the information after a measurement does not factor: the measurement, linearised at this \
                 estimate, is too precise in some direction for f64 to keep the estimate's own information"
                    .into(),
            )
        })?;
        let innovation: Vec<f64> = (0..d).map(|k| z[k] - lin.value[k]).collect();
        // W (z − h) = P Hᵀ R⁻¹ (z − h)
        let v: Vec<f64> = (0..6).map(|r| (0..d).map(|k| ht_ri[r][k] * innovation[k]).sum()).collect();
        for r in 0..6 {
            self.mean[r] += (0..6).map(|c| p[r * 6 + c] * v[c]).sum::<f64>();
        }
        if self.mean.iter().any(|x| !x.is_finite()) {
            return Err(Error::Numerical("the estimate became non-finite (the filter diverged)".into()));
        }
        Ok(())
    }

    /// `P_Y` (row-major 6×6).
    pub fn covariance(&self) -> Vec<f64> {
        spd_inverse(&self.info, 6).expect("information stays positive definite")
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
