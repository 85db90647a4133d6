//! The tracking application on the reference backend: eq. 20 per
//! placement, straight from the model.

use super::Reference;
use crate::error::{Error, Result};
use crate::model::arm::camera_pose;
use crate::model::camera::{expected_for, observe};
use crate::progress::Progress;
use crate::scenario::Detection;
use crate::tracking::problem::Problem;
use crate::tracking::score::{Scores, association_variance, inverse_min_distance, scores};
use crate::tracking::scorer::{Backend, Batch, Best, Leaves, Ranked, SearchSpace, check_best_args};
use crate::tracking::topk::TopK;
use faer::{Mat, Side};

/// Per-problem quantities computed once per call: `P_i(t+1|t)`, its
/// Cholesky factor `L_i` and `ln det P_i⁻¹`.
struct ScenarioPriors {
    cov: Vec<Mat<f64>>,
    chol: Vec<Mat<f64>>,
    ln_det_info: Vec<f64>,
}

/// The priors of a scenario's problem, or of a table's: a problem built
/// from a placement table is scored from the table itself
/// ([`Reference::score_tables`]), not from its reduction.
enum Priors {
    Scenario(ScenarioPriors),
    Tables(super::tables::TablePriors),
}

impl Priors {
    fn new(problem: &Problem) -> Result<Priors> {
        if let Some(t) = problem.tables() {
            return Ok(Priors::Tables(super::tables::TablePriors::new(t)));
        }
        let cov: Vec<Mat<f64>> = problem.objects().iter().map(|o| Mat::from_fn(4, 4, |r, c| o.cov[r][c])).collect();
        let chol = cov
            .iter()
            .enumerate()
            .map(|(i, p)| {
                p.llt(Side::Lower).map(|l| l.L().to_owned()).map_err(|_| {
                    Error::invalid(format!("objects[{i}].covariance"), "predicted covariance is not positive definite")
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let ln_det_info = chol.iter().map(|l| -(0..4).map(|k| 2.0 * l[(k, k)].ln()).sum::<f64>()).collect();
        Ok(Priors::Scenario(ScenarioPriors { cov, chol, ln_det_info }))
    }
}

/// `ln det` of an SPD matrix through faer's Cholesky factor, `2 Σ ln L_kk`.
fn ln_det(m: &Mat<f64>) -> Option<f64> {
    let llt = m.llt(Side::Lower).ok()?;
    let l = llt.L();
    Some((0..m.nrows()).map(|k| 2.0 * l[(k, k)].ln()).sum())
}

impl Reference {
    fn score_one(problem: &Problem, priors: &Priors, placement: &[u32]) -> Result<Scores> {
        let (priors, scenario) = match (priors, problem.scenario(), problem.tables()) {
            (Priors::Scenario(p), Some(s), _) => (p, s),
            (Priors::Tables(p), _, Some(t)) => return Ok(Reference::score_table_one(t, p, placement)),
            _ => return Err(Error::Numerical("reference priors of another problem".into())),
        };
        let cfg = &scenario.score;
        let n = problem.n_objects();
        // The camera information Σ_j A_ij of eq. 23, per object.
        let mut info: Vec<Mat<f64>> = vec![Mat::zeros(4, 4); n];
        let mut inv_d = Vec::with_capacity(placement.len());
        let mut seen = Vec::with_capacity(n);
        let mut search = 0.0;
        for (j, &c) in placement.iter().enumerate() {
            let sensor = &scenario.sensors[j];
            let pose = camera_pose(sensor, problem.sensor(j).candidates[c as usize].joints);
            seen.clear();
            for (i, obj) in problem.objects().iter().enumerate() {
                if cfg.detection != Detection::Certain {
                    // SPEC 1.8: p Hᵀ R⁻¹ H at the mean, no visibility test.
                    let p_pp = [obj.cov[0][0], obj.cov[0][1], obj.cov[1][1]];
                    if let Some(e) = expected_for(cfg.detection, &sensor.camera, &pose, obj.position(), p_pp) {
                        let h = Mat::from_fn(1, 4, |_, k| if k < 2 { e.grad[k] } else { 0.0 });
                        info[i] += h.transpose() * &h * faer::Scale(e.p / e.variance);
                    }
                }
                let Some(obs) = observe(&sensor.camera, &pose, obj.position()) else { continue };
                let h = Mat::from_fn(1, 4, |_, k| obs.jacobian()[k]);
                if cfg.detection == Detection::Certain {
                    // eq. 22: Hᵀ R⁻¹ H
                    info[i] += h.transpose() * &h * faer::Scale(1.0 / obs.variance);
                }
                // eq. 14: S = H P Hᵀ (+ R)
                let hph = (&h * &priors.cov[i] * h.transpose())[(0, 0)];
                seen.push((obs.h, association_variance(hph, obs.variance, cfg.association_noise)));
            }
            inv_d.push(inverse_min_distance(&seen, cfg.d_floor));
            // docs/design/reacquisition.md: the mass of every search density this
            // camera sees, by SPEC 1.2's visibility of each point.
            for target in &scenario.search {
                for p in &target.points {
                    if observe(&sensor.camera, &pose, [p[0], p[1]]).is_some() {
                        search += p[2];
                    }
                }
            }
        }
        // ln det J = ln det (P⁻¹ + A) = ln det P⁻¹ + ln det (I + Lᵀ A L) with
        // P = L Lᵀ: the same determinant, factored in the prior's own units,
        // where I + Lᵀ A L ⪰ I stays well conditioned however confident the
        // prior is (J itself can have a condition number past 1/ε).
        let ln_det_j = info
            .iter()
            .enumerate()
            .map(|(i, a)| {
                let l = &priors.chol[i];
                let whitened = Mat::<f64>::identity(4, 4) + l.transpose() * a * l;
                ln_det(&whitened)
                    .map(|g| priors.ln_det_info[i] + g)
                    .ok_or_else(|| Error::Numerical(format!("posterior information of {placement:?} does not factor")))
            })
            .collect::<Result<Vec<f64>>>()?;
        Ok(scores(&ln_det_j, inv_d.into_iter(), search, cfg))
    }

    /// The f64 scores of one placement of the first `placement.len()` sensors.
    ///
    /// ```
    /// use activesense::{backend::reference::Reference, Problem, Scenario};
    /// let p = Problem::new(&Scenario::load("scenarios/paper_tracking.json").unwrap()).unwrap();
    /// let s = Reference::score(&p, &[364, 364]).unwrap(); // both arms stay put
    /// assert!(s.score.is_finite() && s.e_assoc <= 0.0);
    /// ```
    pub fn score(problem: &Problem, placement: &[u32]) -> Result<Scores> {
        problem.check_placement(placement).map_err(|message| Error::Placement { index: 0, message })?;
        Self::score_one(problem, &Priors::new(problem)?, placement)
    }
}

impl Backend for Reference {
    fn name(&self) -> &'static str {
        "reference"
    }

    fn describe(&self) -> String {
        "reference (f64, faer, single-threaded)".to_string()
    }

    fn score_batch(&self, problem: &Problem, batch: Batch<'_>) -> Result<Vec<Scores>> {
        batch.validate(problem)?;
        let priors = Priors::new(problem)?;
        (0..batch.len()).map(|k| Self::score_one(problem, &priors, batch.get(k))).collect()
    }

    fn best(&self, problem: &Problem, space: &SearchSpace, top_k: usize, progress: &dyn Progress) -> Result<Best> {
        let total = check_best_args(problem, space, top_k)?;
        let priors = Priors::new(problem)?;
        let mut top = TopK::new(top_k);
        // Every 1 % of the search, and at least every 4096 placements (a few
        // milliseconds), so that a progress hook can stop a long one.
        let step = (total / 100).clamp(1, 4096);
        for key in 0..total {
            let s = Self::score_one(problem, &priors, &space.decode(key))?;
            top.offer(s.score, key);
            if (key + 1) % step == 0 {
                progress.advance(step);
            }
        }
        progress.advance(total % step);
        let ranked = top
            .sorted()
            .iter()
            .map(|&(_, key)| {
                let placement = space.decode(key);
                Ok(Ranked { scores: Self::score_one(problem, &priors, &placement)?, placement })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Best { ranked, evaluated: total, scored: total })
    }

    /// Exact search on the reference scores its leaves one by one, in the
    /// reference's own arithmetic, so that its placements, scores and
    /// certificate are the reference's.
    fn leaves<'a>(&'a self, problem: &'a Problem, space: &'a SearchSpace, top_k: usize) -> Box<dyn Leaves + 'a> {
        match Priors::new(problem) {
            Ok(priors) => Box::new(ReferenceLeaves { problem, space, priors, top_k }),
            // (A problem's priors factor: Problem::new checked them.)
            Err(_) => Box::new(crate::backend::cpu::tracking::CpuLeaves::new(problem, space, top_k)),
        }
    }
}

/// The reference's [`Leaves`]: each last-sensor candidate scored by
/// [`Reference::score_one`].
struct ReferenceLeaves<'a> {
    problem: &'a Problem,
    space: &'a SearchSpace,
    priors: Priors,
    top_k: usize,
}

impl ReferenceLeaves<'_> {
    /// The reference's score of `placement`; NaN (which no top-k keeps)
    /// should its posterior not factor, which a valid prior rules out
    /// (SPEC 1.4).
    fn score(&self, placement: &[u32]) -> f64 {
        Reference::score_one(self.problem, &self.priors, placement).map_or(f64::NAN, |s| s.score)
    }
}

impl Leaves for ReferenceLeaves<'_> {
    fn len(&self) -> usize {
        self.space.sensors.last().map_or(0, Vec::len)
    }

    fn offer(&self, outer: &[u32], outer_key: u64, top: &mut TopK, floor: f64, _buf: &mut Vec<f64>) -> u64 {
        let mut placement: Vec<u32> = outer.iter().copied().chain(std::iter::once(0)).collect();
        let last = placement.len() - 1;
        for (pos, &c) in self.space.sensors[last].iter().enumerate() {
            placement[last] = c;
            let need = if top.len() < self.top_k { floor } else { top.threshold().max(floor) };
            let s = self.score(&placement);
            if s >= need {
                top.offer(s, outer_key * self.len() as u64 + pos as u64);
            }
        }
        self.len() as u64
    }

    fn ranked(&self, top: &TopK) -> Vec<Ranked> {
        top.sorted()
            .iter()
            .filter_map(|&(_, key)| {
                let placement = self.space.decode(key);
                let scores = Reference::score_one(self.problem, &self.priors, &placement).ok()?;
                Some(Ranked { scores, placement })
            })
            .collect()
    }
}
