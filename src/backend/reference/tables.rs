//! Placement tables on the reference backend: SPEC 4.2 per placement,
//! straight from the table's `P_i`, `H`, `R` and `h` with faer, in the
//! table's own `n` dimensions (no reduction to the objects' subspaces, which
//! the fast paths use): the oracle of every table path.

use super::Reference;
use crate::error::{Error, Result};
use crate::placement::Tables;
use crate::placement::tables::wrap_angle;
use crate::tracking::score::{Scores, floored_inverse, scores};
use faer::linalg::solvers::Solve;
use faer::{Mat, Side};

/// Per-table quantities: each prior `P_i`, its Cholesky factor `L_i` and
/// `ln det P_i⁻¹`.
pub(super) struct TablePriors {
    cov: Vec<Mat<f64>>,
    chol: Vec<Mat<f64>>,
    ln_det_info: Vec<f64>,
}

impl TablePriors {
    pub(super) fn new(t: &Tables) -> TablePriors {
        let n = t.n();
        let cov: Vec<Mat<f64>> =
            (0..t.n_objects()).map(|i| Mat::from_fn(n, n, |r, c| t.covariance(i)[r * n + c])).collect();
        let chol: Vec<Mat<f64>> =
            cov.iter().map(|p| p.llt(Side::Lower).expect("a table's priors are checked").L().to_owned()).collect();
        let ln_det_info = chol.iter().map(|l| -(0..n).map(|k| 2.0 * l[(k, k)].ln()).sum::<f64>()).collect();
        TablePriors { cov, chol, ln_det_info }
    }
}

/// `ln det` of an SPD matrix, `2 Σ ln L_kk` of faer's Cholesky factor.
fn ln_det(m: &Mat<f64>) -> Option<f64> {
    let llt = m.llt(Side::Lower).ok()?;
    Some((0..m.nrows()).map(|k| 2.0 * llt.L()[(k, k)].ln()).sum())
}

impl Reference {
    /// The f64 scores (SPEC 4.2) of one placement of a table's first
    /// `placement.len()` sensors: `J_i = P_i⁻¹ + Σ_j p Hᵀ R⁻¹ H` factored
    /// as the full `n × n` matrix, `D_j` the smallest Mahalanobis distance
    /// `Δᵀ (S_a + S_b)⁻¹ Δ` between visible objects, and the search mass.
    pub fn score_tables(t: &Tables, placement: &[u32]) -> Result<Scores> {
        if placement.len() > t.n_sensors() {
            return Err(Error::Placement {
                index: 0,
                message: format!("{} candidates for {} sensors", placement.len(), t.n_sensors()),
            });
        }
        for (j, &c) in placement.iter().enumerate() {
            if c as usize >= t.sensor(j).candidates {
                return Err(Error::Placement {
                    index: 0,
                    message: format!("sensor {j} has {} candidates, got candidate {c}", t.sensor(j).candidates),
                });
            }
        }
        Ok(Self::score_table_one(t, &TablePriors::new(t), placement))
    }

    /// [`Reference::score_tables`] of every placement of `batch` (each
    /// `width` candidates).
    pub fn score_tables_batch(t: &Tables, width: usize, batch: &[u32]) -> Result<Vec<Scores>> {
        let priors = TablePriors::new(t);
        batch
            .chunks(width.max(1))
            .enumerate()
            .map(|(k, p)| {
                Self::score_tables(t, p).map_err(|e| match e {
                    Error::Placement { message, .. } => Error::Placement { index: k, message },
                    e => e,
                })?;
                Ok(Self::score_table_one(t, &priors, p))
            })
            .collect()
    }

    pub(super) fn score_table_one(t: &Tables, priors: &TablePriors, placement: &[u32]) -> Scores {
        let (n, big) = (t.n(), t.n_objects());
        let cfg = t.score().config(1);
        let mut info: Vec<Mat<f64>> = vec![Mat::zeros(n, n); big];
        let mut inv_d = Vec::with_capacity(placement.len());
        let mut search = 0.0;
        for (j, &c) in placement.iter().enumerate() {
            let s = t.sensor(j);
            let m = s.m;
            // (h, S) of each visible object, for D_j.
            let mut seen: Vec<(Vec<f64>, Mat<f64>)> = Vec::new();
            for (i, a) in info.iter_mut().enumerate() {
                let e = t.entry(j, c as usize, i);
                let h = Mat::from_fn(m, n, |r, k| e.jacobian[r * n + k]);
                let r = Mat::from_fn(m, m, |a, b| e.noise[a * m + b]);
                if e.weight > 0.0 {
                    // eq. 6, 22: p Hᵀ R⁻¹ H.
                    let r_inv_h = r.llt(Side::Lower).expect("a table's R is checked").solve(&h);
                    *a += h.transpose() * r_inv_h * faer::Scale(e.weight);
                }
                if e.visible {
                    let hph = &h * &priors.cov[i] * h.transpose();
                    let s_a = match cfg.association_noise {
                        crate::scenario::AssociationNoise::Innovation => hph + &r,
                        crate::scenario::AssociationNoise::Prediction => hph,
                    };
                    seen.push((e.h.to_vec(), s_a));
                }
            }
            let mut d = f64::INFINITY;
            for (a, (ha, sa)) in seen.iter().enumerate() {
                for (hb, sb) in &seen[a + 1..] {
                    let delta = Mat::from_fn(m, 1, |q, _| {
                        let x = ha[q] - hb[q];
                        if s.angular[q] { wrap_angle(x) } else { x }
                    });
                    let sum = sa + sb;
                    // S_a + S_b is positive definite with "innovation" (R
                    // is); with "prediction" and Jacobians of rank below m
                    // it can be singular, and the pair is then taken as
                    // separable (D = ∞), as a zero variance is in 1-D.
                    let dist = match sum.llt(Side::Lower) {
                        Ok(llt) => (delta.transpose() * llt.solve(&delta))[(0, 0)],
                        Err(_) => f64::INFINITY,
                    };
                    d = d.min(dist);
                }
            }
            inv_d.push(floored_inverse(d, cfg.d_floor));
            search += s.search.as_ref().map_or(0.0, |v| v[c as usize]);
        }
        // ln det J = ln det P⁻¹ + ln det (I + Lᵀ A L), P = L Lᵀ: factored in
        // the prior's own units, where I + Lᵀ A L ⪰ I is well conditioned.
        let ln_det_j: Vec<f64> = info
            .iter()
            .enumerate()
            .map(|(i, a)| {
                let l = &priors.chol[i];
                let whitened = Mat::<f64>::identity(n, n) + l.transpose() * a * l;
                priors.ln_det_info[i] + ln_det(&whitened).expect("I + Lᵀ A L ⪰ I factors")
            })
            .collect();
        scores(&ln_det_j, inv_d.into_iter(), search, &cfg)
    }
}
