//! The multi-target tracker of paper Section IV: one extended Kalman filter
//! per object (eq. 3–7), nearest-neighbour association of unlabelled
//! detections by the Mahalanobis distance of eq. 13 with a gate, and the
//! fused update of eq. 32 as sequential scalar updates linearised at the
//! prediction (Joseph form, so the covariance stays symmetric positive definite).

use crate::model::motion::{matrix4, predict, symmetric_rows4};
use crate::scenario::Motion;
use nalgebra::{Matrix4, Vector4};

/// The 99% point of χ² with one degree of freedom: the default gate.
pub const GATE_CHI2_99: f64 = 6.634896601021214;

/// One object's filter state `x̂(t|t)`, `P(t|t)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Track {
    /// Estimate `[x, y, vx, vy]`.
    pub mean: [f64; 4],
    /// Covariance.
    pub cov: [[f64; 4]; 4],
}

impl Track {
    /// The prediction step (eq. 3–4 with the wall reflection of SPEC 1.1).
    pub fn predict(&mut self, dt: f64, motion: &Motion, walls: &[f64; 4]) {
        let (m, p) = predict(&self.mean, &self.cov, dt, motion, walls);
        self.mean = m;
        self.cov = p;
    }

    /// One scalar EKF update with measurement `z`, linearised at `at`
    /// (`h0 = h(at)`, gradient `grad` over the position, variance `r`): the
    /// innovation is `z − h0 − H (x̂ − at)`, so a sequence of these at the
    /// same `at` equals the fused update of eq. 32. Joseph form.
    pub fn update_scalar(&mut self, z: f64, h0: f64, grad: [f64; 2], r: f64, at: &[f64; 4]) {
        let h = Vector4::new(grad[0], grad[1], 0.0, 0.0);
        let p = matrix4(&self.cov);
        let ph = p * h;
        let s = h.dot(&ph) + r;
        let k = ph / s;
        let predicted = h0 + grad[0] * (self.mean[0] - at[0]) + grad[1] * (self.mean[1] - at[1]);
        let mean = Vector4::from(self.mean) + k * (z - predicted);
        self.mean = mean.into();
        // Joseph form: P = (I − K H) P (I − K H)ᵀ + K R Kᵀ
        let a = Matrix4::identity() - k * h.transpose();
        self.cov = symmetric_rows4(&(a * p * a.transpose() + k * r * k.transpose()));
    }
}

/// One detection's association: `Some(object)` or `None` when gated out.
pub type Assignment = Option<usize>;

/// Nearest-neighbour association of one sensor's detections `z` to the
/// tracks (eq. 13): `μ_ik = (z_k − h_i)² / S_i` with `S_i = H P Hᵀ + R`;
/// pairs are taken in order of increasing `μ`, each detection and each track
/// at most once, and pairs with `μ > gate` are never taken.
/// `predicted[i]` is `(h_i, S_i)`, or `None` for a track behind the camera.
pub fn associate(z: &[f64], predicted: &[Option<(f64, f64)>], gate: f64) -> Vec<Assignment> {
    let mut pairs = Vec::new();
    for (k, &zk) in z.iter().enumerate() {
        for (i, p) in predicted.iter().enumerate() {
            if let Some((h, s)) = *p {
                let mu = (zk - h) * (zk - h) / s;
                if mu <= gate {
                    pairs.push((mu, k, i));
                }
            }
        }
    }
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    let mut out = vec![None; z.len()];
    let mut taken = vec![false; predicted.len()];
    for (_, k, i) in pairs {
        if out[k].is_none() && !taken[i] {
            out[k] = Some(i);
            taken[i] = true;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scalar_update_matches_hand_computation() {
        // P = I, H = [1, 0, 0, 0], R = 1: K = [1/2, 0, 0, 0], x = z/2, P00 = 1/2.
        let mut t = Track {
            mean: [0.0; 4],
            cov: [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]],
        };
        let at = t.mean;
        t.update_scalar(2.0, 0.0, [1.0, 0.0], 1.0, &at);
        assert!((t.mean[0] - 1.0).abs() < 1e-15 && t.mean[1] == 0.0);
        assert!((t.cov[0][0] - 0.5).abs() < 1e-15 && t.cov[1][1] == 1.0);
        // Correlated prior: the update moves the correlated velocity too.
        let mut t = Track {
            mean: [0.0; 4],
            cov: [[2.0, 0.0, 1.0, 0.0], [0.0, 1.0, 0.0, 0.0], [1.0, 0.0, 2.0, 0.0], [0.0, 0.0, 0.0, 1.0]],
        };
        t.update_scalar(3.0, 0.0, [1.0, 0.0], 1.0, &[0.0; 4]);
        // S = 3, K = [2/3, 0, 1/3, 0]
        assert!((t.mean[0] - 2.0).abs() < 1e-14 && (t.mean[2] - 1.0).abs() < 1e-14);
        assert!((t.cov[0][0] - 2.0 / 3.0).abs() < 1e-14);
        assert!((t.cov[2][2] - (2.0 - 1.0 / 3.0)).abs() < 1e-14);
        assert!((t.cov[0][2] - 1.0 / 3.0).abs() < 1e-14 && t.cov[0][2] == t.cov[2][0]);
    }

    #[test]
    fn two_sequential_updates_equal_the_information_form_of_eq_32() {
        let p0 = [[0.04, 0.01, 0.0, 0.0], [0.01, 0.09, 0.0, 0.0], [0.0, 0.0, 0.5, 0.1], [0.0, 0.0, 0.1, 0.5]];
        let x0 = [0.3, 0.4, 0.1, -0.2];
        let (g1, r1, z1, h1) = ([1.5, -0.5], 0.01, 0.2, 0.1);
        let (g2, r2, z2, h2) = ([0.2, 2.0], 0.02, -0.3, -0.25);
        let mut t = Track { mean: x0, cov: p0 };
        t.update_scalar(z1, h1, g1, r1, &x0);
        t.update_scalar(z2, h2, g2, r2, &x0);
        // Information form: J = P⁻¹ + Σ HᵀH/R; J x = P⁻¹ x0 + Σ Hᵀ (z − h + H x0)/R.
        let (h1v, h2v) = (Vector4::new(g1[0], g1[1], 0.0, 0.0), Vector4::new(g2[0], g2[1], 0.0, 0.0));
        let info = matrix4(&p0).try_inverse().unwrap();
        let j = info + h1v * h1v.transpose() / r1 + h2v * h2v.transpose() / r2;
        let jp = j.try_inverse().unwrap();
        let jp: [[f64; 4]; 4] = std::array::from_fn(|r| std::array::from_fn(|c| jp[(r, c)]));
        for r in 0..4 {
            for c in 0..4 {
                assert!((jp[r][c] - t.cov[r][c]).abs() < 1e-12, "P[{r}][{c}]");
            }
        }
        let mut b = [0.0; 4];
        for r in 0..4 {
            b[r] = (0..4).map(|c| info[(r, c)] * x0[c]).sum();
        }
        for (g, r, z, h) in [(g1, r1, z1, h1), (g2, r2, z2, h2)] {
            let y = z - h + g[0] * x0[0] + g[1] * x0[1];
            b[0] += g[0] * y / r;
            b[1] += g[1] * y / r;
        }
        for r in 0..4 {
            let x: f64 = (0..4).map(|c| jp[r][c] * b[c]).sum();
            assert!((x - t.mean[r]).abs() < 1e-12, "x[{r}]");
        }
    }

    #[test]
    fn crossing_targets_are_associated_by_smallest_distance_first() {
        // Two tracks close together; detection 0 is nearest to track 1 and
        // detection 1 nearest to track 1 too, but farther: it gets track 0.
        let predicted = [Some((0.0, 0.01)), Some((0.1, 0.01))];
        let a = associate(&[0.09, 0.06], &predicted, GATE_CHI2_99);
        assert_eq!(a, vec![Some(1), Some(0)]);
        // Gate: a detection far from everything is left unassociated.
        let a = associate(&[5.0, 0.0], &predicted, GATE_CHI2_99);
        assert_eq!(a, vec![None, Some(0)]);
        // A track behind the camera takes nothing.
        let a = associate(&[0.1], &[None, Some((0.1, 0.01))], GATE_CHI2_99);
        assert_eq!(a, vec![Some(1)]);
    }
}
