//! Monte-Carlo trials of the visual–tactile pipeline (paper Section V):
//! the camera pass (eq. 48–53) over the characteristic points, contact
//! selection at its estimate (eq. 60), the tactile updates (eq. 54–59), and
//! the final pose errors.
//!
//! Streams (ChaCha8, seed `S`): trial `t` draws its camera noise from stream
//! `2t`; the tactile noise of site `s` in trial `t` is drawn from stream
//! `2t + 1` at word offset `s · 64`, so every strategy that touches a site in a
//! trial reads the same noise there (paired comparison); the random strategy
//! draws its sites from a separate stream. The truth and the prior mean are
//! the scenario's.

use super::ekf::PoseEstimate;
use super::observe::camera_point;
use super::pose::{Pose, position_error, rotation_error};
use super::scenario::{ObjectModel, TactileScenario};
use super::select::{Selection, Strategy, SubsetScorer, select};
use super::sites::{ContactProblem, candidate_sites, observe_site};
use crate::error::Result;
use crate::generate::normal;
use rand_chacha::ChaCha8Rng;
use rand_core::SeedableRng;
use serde::Serialize;

/// Trial settings.
#[derive(Debug, Clone)]
pub struct TrialSettings {
    /// Contacts per trial.
    pub contacts: usize,
    /// Strategies to compare.
    pub strategies: Vec<Strategy>,
    /// Number of trials.
    pub trials: usize,
    /// Seed of the noise streams.
    pub seed: u64,
}

/// One strategy in one trial.
#[derive(Debug, Clone, Serialize)]
pub struct TrialRecord {
    /// Trial index.
    pub trial: usize,
    /// The strategy (`"camera"` for the camera pass alone).
    pub strategy: &'static str,
    /// The chosen sites' labels.
    pub sites: Vec<String>,
    /// `ln det P⁻¹` predicted by the selection (eq. 60) at the camera estimate.
    pub predicted_ln_det: f64,
    /// `|X̂ − X|` after the contacts.
    pub position_error: f64,
    /// Angle of `R(φ̂) R(φ)ᵀ`, degrees.
    pub rotation_error_deg: f64,
    /// Final `ln det P_Y⁻¹`.
    pub ln_det_info: f64,
    /// Sites whose tactile reading could not be taken at the truth (an edge
    /// degenerate there).
    pub skipped: usize,
}

/// `x ~ N(0, C)` for a `d × d` covariance (row-major), from `rng`.
fn gaussian(rng: &mut ChaCha8Rng, cov: &[f64], d: usize) -> Vec<f64> {
    let l = crate::linalg::cholesky(cov, d).expect("noise covariances are validated");
    let z: Vec<f64> = (0..d).map(|_| normal(rng)).collect();
    (0..d).map(|r| (0..=r).map(|c| l[r * d + c] * z[c]).sum()).collect()
}

/// The camera pass of eq. 48–53 from the prior, with the noise of `rng`:
/// every characteristic point in front of the camera at the truth is
/// measured and fused, linearised at the current estimate.
pub fn camera_pass(s: &TactileScenario, model: &ObjectModel, rng: &mut ChaCha8Rng) -> Result<PoseEstimate> {
    let mut est = PoseEstimate::new(s.prior.mean, &s.prior.covariance)?;
    let noise: Vec<f64> = s.camera.noise.iter().flatten().copied().collect();
    for &i in &s.camera.points {
        let x_m = &model.vertices[i];
        let Some(truth) = camera_point(&s.truth, x_m, s.camera.focal_length) else { continue };
        let v = gaussian(rng, &noise, 2);
        let z = [truth.value[0] + v[0], truth.value[1] + v[1]];
        if let Some(lin) = camera_point(&est.mean, x_m, s.camera.focal_length) {
            est.update(&lin, &z, &noise)?;
        }
    }
    Ok(est)
}

fn record(trial: usize, strategy: &'static str, truth: &Pose, est: &PoseEstimate) -> TrialRecord {
    TrialRecord {
        trial,
        strategy,
        sites: Vec::new(),
        predicted_ln_det: f64::NAN,
        position_error: position_error(&est.mean, truth),
        rotation_error_deg: rotation_error(&est.mean, truth).to_degrees(),
        ln_det_info: est.ln_det_info(),
        skipped: 0,
    }
}

/// Runs one trial: the camera pass, then each strategy from the same camera
/// estimate. Returns the camera-only record followed by one per strategy.
pub fn run_trial(
    s: &TactileScenario,
    model: &ObjectModel,
    settings: &TrialSettings,
    trial: usize,
    backend: &dyn SubsetScorer,
) -> Result<Vec<TrialRecord>> {
    let mut cam_rng = ChaCha8Rng::seed_from_u64(settings.seed);
    cam_rng.set_stream(2 * trial as u64);
    let camera = camera_pass(s, model, &mut cam_rng)?;
    let mut out = vec![record(trial, "camera", &s.truth, &camera)];
    let (sites, _) = candidate_sites(s, model, &camera.mean);
    let problem = ContactProblem::new(camera.info, sites, &camera.mean, s)?;
    let mut pick_rng = ChaCha8Rng::seed_from_u64(settings.seed ^ 0x7261_6e64_6f6d);
    pick_rng.set_stream(trial as u64);
    let point: Vec<f64> = s.tactile.point_noise.iter().flatten().copied().collect();
    let edge: Vec<f64> = s.tactile.edge_noise.iter().flatten().copied().collect();
    for &strategy in &settings.strategies {
        let Selection { sites: chosen, ln_det: predicted, .. } =
            select(strategy, backend, &problem, settings.contacts, &mut pick_rng)?;
        let mut est = camera.clone();
        let mut skipped = 0;
        for &site in &chosen {
            let site_ref = &problem.sites[site];
            let Ok(truth) = observe_site(site_ref, &s.truth, s.sites.edge_min_cos) else {
                skipped += 1;
                continue;
            };
            let noise = if truth.dim == 3 { &point } else { &edge };
            let mut rng = ChaCha8Rng::seed_from_u64(settings.seed);
            rng.set_stream(2 * trial as u64 + 1);
            rng.set_word_pos(site as u128 * 64);
            let v = gaussian(&mut rng, noise, truth.dim);
            let z: Vec<f64> = (0..truth.dim).map(|k| truth.value[k] + v[k]).collect();
            // Linearised at the current estimate (eq. 54, 57).
            match observe_site(site_ref, &est.mean, 0.0) {
                Ok(lin) => est.update(&lin, &z, noise)?,
                Err(_) => skipped += 1,
            }
        }
        let mut r = record(trial, strategy.name(), &s.truth, &est);
        r.sites = chosen.iter().map(|&c| problem.sites[c].label.clone()).collect();
        r.predicted_ln_det = predicted;
        r.skipped = skipped;
        out.push(r);
    }
    Ok(out)
}

/// Summary of one strategy over the trials.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct StrategySummary {
    /// Mean position error.
    pub position_error_mean: f64,
    /// Median position error.
    pub position_error_median: f64,
    /// Mean rotation error, degrees.
    pub rotation_error_deg_mean: f64,
    /// Median rotation error, degrees.
    pub rotation_error_deg_median: f64,
    /// Mean final `ln det P_Y⁻¹`.
    pub ln_det_info_mean: f64,
    /// Mean `ln det` predicted by the selection.
    pub predicted_ln_det_mean: f64,
}

/// Summarises the records of one strategy.
pub fn summarise(records: &[&TrialRecord]) -> StrategySummary {
    let stats = |f: fn(&TrialRecord) -> f64| crate::study::Stats::of(records.iter().map(|r| f(r)));
    StrategySummary {
        position_error_mean: stats(|r| r.position_error).mean,
        position_error_median: stats(|r| r.position_error).median,
        rotation_error_deg_mean: stats(|r| r.rotation_error_deg).mean,
        rotation_error_deg_median: stats(|r| r.rotation_error_deg).median,
        ln_det_info_mean: stats(|r| r.ln_det_info).mean,
        predicted_ln_det_mean: stats(|r| r.predicted_ln_det).mean,
    }
}

/// The records as CSV, one line per trial and strategy.
pub fn to_csv(records: &[TrialRecord]) -> String {
    let mut out =
        String::from("trial,strategy,sites,predicted_ln_det,position_error,rotation_error_deg,ln_det_info,skipped\n");
    for r in records {
        out.push_str(&format!(
            "{},{},{},{},{:e},{:e},{},{}\n",
            r.trial,
            r.strategy,
            r.sites.join(";"),
            r.predicted_ln_det,
            r.position_error,
            r.rotation_error_deg,
            r.ln_det_info,
            r.skipped
        ));
    }
    out
}
