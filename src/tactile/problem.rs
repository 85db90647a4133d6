//! The contact selection problem of eq. 60 at one estimate: the information
//! `J = P_Y⁻¹` after the camera pass, and each site's information
//! `A_s = H_sᵀ R_s⁻¹ H_s` (eq. 55, 58), stored as a factor `U_s` (6×4,
//! `A_s = U_s U_sᵀ`); and [`Setup`], a loaded scenario checked against the
//! representable range with its candidate sites at the prior mean.

use super::sites::{InvalidSite, Site, candidate_sites, observe_site};
use crate::error::{Error, Result};
use crate::model::observe::Linearised;
use crate::model::pose::Pose;
use crate::scenario::tactile::MAX_WHITENED_INFORMATION;
use crate::scenario::tactile::{ObjectModel, TactileScenario};
use nalgebra::{Cholesky, DMatrix, Matrix6, Matrix6x4};

/// The contact selection problem of eq. 60 at one estimate.
#[derive(Debug, Clone)]
pub struct ContactProblem {
    /// `J = P_Y⁻¹` before any contact (row-major 6×6).
    pub info: [f64; 36],
    /// The sites.
    pub sites: Vec<Site>,
    /// `U_s` of each site, row-major 6×4 (`A_s = U_s U_sᵀ`; points leave
    /// the 4th column zero).
    pub factors: Vec<[f64; 24]>,
}

/// `U = (L⁻¹ H)ᵀ` for `R = L Lᵀ`, so that `U Uᵀ = Hᵀ R⁻¹ H`, padded to 4
/// columns.
pub fn information_factor(lin: &Linearised, noise: &[f64]) -> [f64; 24] {
    let d = lin.dim;
    let r = DMatrix::from_row_slice(d, d, noise);
    let h = DMatrix::from_fn(d, 6, |k, c| lin.jacobian[k][c]);
    // L⁻¹ H by a triangular solve; `U = (L⁻¹ H)ᵀ`.
    let l = Cholesky::new(r).expect("noise covariances are validated").unpack();
    let v = l.solve_lower_triangular(&h).expect("a Cholesky factor has a non-zero diagonal");
    let mut u = [0.0; 24];
    for row in 0..6 {
        for c in 0..d {
            u[row * 4 + c] = v[(c, row)];
        }
    }
    u
}

impl ContactProblem {
    /// Linearises every site at `estimate` with the scenario's noises.
    pub fn new(
        info: [f64; 36],
        sites: Vec<Site>,
        estimate: &Pose,
        scenario: &TactileScenario,
    ) -> Result<ContactProblem> {
        if sites.is_empty() {
            return Err(Error::invalid("sites", "no valid candidate site at the estimate"));
        }
        let point: Vec<f64> = scenario.tactile.point_noise.iter().flatten().copied().collect();
        let edge: Vec<f64> = scenario.tactile.edge_noise.iter().flatten().copied().collect();
        let factors = sites
            .iter()
            .map(|s| {
                let lin = observe_site(s, estimate, 0.0).map_err(|e| Error::Numerical(format!("{}: {e}", s.label)))?;
                Ok(information_factor(&lin, if lin.dim == 3 { &point } else { &edge }))
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(ContactProblem { info, sites, factors })
    }

    /// Number of sites.
    pub fn len(&self) -> usize {
        self.sites.len()
    }

    /// Whether there is no site.
    pub fn is_empty(&self) -> bool {
        self.sites.is_empty()
    }

    /// `A_s = U_s U_sᵀ`, row-major 6×6.
    pub fn site_information(&self, s: usize) -> [f64; 36] {
        let u = &self.factors[s];
        let mut a = [0.0; 36];
        for r in 0..6 {
            for c in 0..6 {
                a[r * 6 + c] = (0..4).map(|k| u[r * 4 + k] * u[c * 4 + k]).sum();
            }
        }
        a
    }

    /// `J + Σ_{s ∈ subset} A_s`.
    pub fn information_with(&self, subset: &[usize]) -> [f64; 36] {
        let mut j = self.info;
        for &s in subset {
            let a = self.site_information(s);
            for (x, y) in j.iter_mut().zip(a) {
                *x += y;
            }
        }
        j
    }

    /// Checks a subset: distinct, in range.
    pub fn check(&self, subset: &[usize]) -> Result<()> {
        for (k, &s) in subset.iter().enumerate() {
            if s >= self.len() || subset[..k].contains(&s) {
                return Err(Error::invalid("contacts", format!("site {s} is out of range or repeated")));
            }
        }
        Ok(())
    }
}

/// `C(n, k)`, saturating.
pub fn binomial(n: usize, k: usize) -> u64 {
    if k > n {
        return 0;
    }
    (0..k.min(n - k)).fold(1u64, |acc, i| acc.saturating_mul((n - i) as u64) / (i as u64 + 1))
}

/// The sites not in `base`, checking the request.
pub fn free_sites(problem: &ContactProblem, base: &[usize], k: usize) -> Result<Vec<usize>> {
    problem.check(base)?;
    let free: Vec<usize> = (0..problem.len()).filter(|s| !base.contains(s)).collect();
    if k == 0 || k > free.len() {
        return Err(Error::invalid("contacts", format!("cannot choose {k} of {} free sites", free.len())));
    }
    Ok(free)
}

/// The f64 `ln det(J + Σ A_s)` of a subset (reference arithmetic: faer).
pub fn ln_det_reference(problem: &ContactProblem, subset: &[usize]) -> f64 {
    let j = problem.information_with(subset);
    let m = faer::Mat::<f64>::from_fn(6, 6, |r, c| j[r * 6 + c]);
    match m.llt(faer::Side::Lower) {
        Ok(l) => 2.0 * (0..6).map(|k| l.L()[(k, k)].ln()).sum::<f64>(),
        Err(_) => f64::NEG_INFINITY,
    }
}

/// A tactile scenario ready to run: its files validated (SPEC 2), its
/// candidate sites built at the prior mean, and every characteristic point
/// and site checked against the representable range there (the whitened
/// information `‖L_Pᵀ U‖²_F ≤` [`MAX_WHITENED_INFORMATION`], with
/// `P = L_P L_Pᵀ` the prior covariance), so that no trial can overflow.
#[derive(Debug, Clone)]
pub struct Setup {
    /// The scenario.
    pub scenario: TactileScenario,
    /// Its object model.
    pub model: ObjectModel,
    /// The candidate sites at the prior mean.
    pub sites: Vec<Site>,
    /// The edges that are not candidate sites there, and why.
    pub invalid: Vec<InvalidSite>,
}

impl Setup {
    /// Validates `scenario` against `model` and checks the range.
    pub fn new(scenario: TactileScenario, model: ObjectModel) -> Result<Setup> {
        model.validate("model")?;
        scenario.validate(&model)?;
        Setup::from_valid(scenario, model)
    }

    /// The sites and the range check, for files already validated.
    fn from_valid(scenario: TactileScenario, model: ObjectModel) -> Result<Setup> {
        let (sites, invalid) = candidate_sites(&scenario, &model, &scenario.prior.mean);
        check_whitened_information(&scenario, &model, &sites)?;
        Ok(Setup { scenario, model, sites, invalid })
    }

    /// Reads a scenario file (a model path is resolved next to it).
    pub fn load(path: impl AsRef<std::path::Path>) -> Result<Setup> {
        let (scenario, model) = TactileScenario::load(path)?;
        Setup::from_valid(scenario, model)
    }

    /// A scenario and its model from their texts (see
    /// [`TactileScenario::from_parts`]).
    pub fn from_parts(scenario_json: &str, model_json: &str) -> Result<Setup> {
        let (scenario, model) = TactileScenario::from_parts(scenario_json, model_json)?;
        Setup::from_valid(scenario, model)
    }
}

/// Every characteristic point and candidate site at the prior mean is
/// within [`MAX_WHITENED_INFORMATION`] of the prior.
fn check_whitened_information(s: &TactileScenario, model: &ObjectModel, sites: &[Site]) -> Result<()> {
    use crate::model::observe::camera_point;
    let p = Matrix6::from_fn(|r, c| s.prior.covariance[r][c]);
    let l = Cholesky::new(p).ok_or_else(|| Error::invalid("prior.covariance", "not positive definite"))?.unpack();
    // ‖Lᵀ U‖²_F for U with U Uᵀ = Hᵀ R⁻¹ H.
    let whitened = |u: &[f64; 24]| -> f64 { (l.transpose() * Matrix6x4::from_row_slice(u)).norm_squared() };
    let too_much = |field: &str, what: String, w: f64| {
        Error::invalid(
            field,
            format!(
                "{what} would locate the pose {w:.1e} times more precisely (squared, whitened by \
                 prior.covariance) than the prior, beyond the representable {MAX_WHITENED_INFORMATION:.0e}: \
                 the noise is too small or the prior too wide for f64 to keep the prior's digits"
            ),
        )
    };
    let camera: Vec<f64> = s.camera.noise.iter().flatten().copied().collect();
    for (k, &i) in s.camera.points.iter().enumerate() {
        if let Some(lin) = camera_point(&s.prior.mean, &model.vertices[i], s.camera.focal_length) {
            let w = whitened(&information_factor(&lin, &camera));
            if !(w <= MAX_WHITENED_INFORMATION) {
                return Err(too_much(
                    "camera.noise",
                    format!("characteristic point camera.points[{k}] (vertex {i})"),
                    w,
                ));
            }
        }
    }
    let point: Vec<f64> = s.tactile.point_noise.iter().flatten().copied().collect();
    let edge: Vec<f64> = s.tactile.edge_noise.iter().flatten().copied().collect();
    for site in sites {
        let Ok(lin) = observe_site(site, &s.prior.mean, 0.0) else { continue };
        let (field, noise) = if lin.dim == 3 { ("tactile.point_noise", &point) } else { ("tactile.edge_noise", &edge) };
        let w = whitened(&information_factor(&lin, noise));
        if !(w <= MAX_WHITENED_INFORMATION) {
            return Err(too_much(field, format!("contact site {}", site.label), w));
        }
    }
    Ok(())
}
