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
use super::problem::{ContactProblem, Setup};
use super::select::{Selection, Strategy, select_with};
use super::sites::{candidate_sites, observe_site};
use crate::error::{Error, Result};
use crate::generate::normal;
use crate::model::observe::camera_point;
use crate::model::pose::{Pose, position_error, rotation_error};
use crate::progress::{NoProgress, Progress};
use crate::scenario::tactile::{ObjectModel, TactileScenario};
use crate::tactile::scorer::SubsetScorer;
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
    /// Contacts made: the settings' count, or every valid site at the camera
    /// estimate when there are fewer.
    pub contacts: usize,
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
    let l = nalgebra::Cholesky::new(nalgebra::DMatrix::from_row_slice(d, d, cov))
        .expect("noise covariances are validated")
        .unpack();
    let z = nalgebra::DVector::from_fn(d, |_, _| normal(rng));
    (l * z).iter().copied().collect()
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
        contacts: 0,
        sites: Vec::new(),
        predicted_ln_det: f64::NAN,
        position_error: position_error(&est.mean, truth),
        rotation_error_deg: rotation_error(&est.mean, truth).to_degrees(),
        ln_det_info: est.ln_det_info(),
        skipped: 0,
    }
}

/// What became of one trial.
#[derive(Debug, Clone)]
pub enum TrialOutcome {
    /// The camera-only record followed by one per strategy.
    Done(Vec<TrialRecord>),
    /// The trial could not be run at its own camera estimate (no valid
    /// contact site there, or its filter failed); the run goes on without it.
    Skipped {
        /// Trial index.
        trial: usize,
        /// Why.
        reason: String,
    },
}

impl TrialOutcome {
    /// The records of a trial that ran.
    pub fn records(self) -> Option<Vec<TrialRecord>> {
        match self {
            TrialOutcome::Done(r) => Some(r),
            TrialOutcome::Skipped { .. } => None,
        }
    }
}

/// Runs one trial: the camera pass, then each strategy from the same camera
/// estimate. Returns the camera-only record followed by one per strategy.
///
/// Edge validity (SPEC 2) is decided again at the trial's camera estimate,
/// so a trial may have fewer valid sites than the scenario's prior mean: it
/// then makes every valid contact (`TrialRecord::contacts` says how many),
/// and a trial with none is [`TrialOutcome::Skipped`], as is one whose own
/// filter fails numerically. A backend failure stops the run.
pub fn run_trial(
    setup: &Setup,
    settings: &TrialSettings,
    trial: usize,
    backend: &dyn SubsetScorer,
) -> Result<TrialOutcome> {
    run_trial_with(setup, settings, trial, backend, &NoProgress)
}

/// [`run_trial`], advancing `progress` by the subsets scored.
pub fn run_trial_with(
    setup: &Setup,
    settings: &TrialSettings,
    trial: usize,
    backend: &dyn SubsetScorer,
    progress: &dyn Progress,
) -> Result<TrialOutcome> {
    match trial_records(&setup.scenario, &setup.model, settings, trial, backend, progress) {
        Ok(records) => Ok(TrialOutcome::Done(records)),
        Err(e @ (Error::Backend { .. } | Error::SearchSpace(_))) => Err(e),
        Err(e) => Ok(TrialOutcome::Skipped { trial, reason: e.to_string() }),
    }
}

fn trial_records(
    s: &TactileScenario,
    model: &ObjectModel,
    settings: &TrialSettings,
    trial: usize,
    backend: &dyn SubsetScorer,
    progress: &dyn Progress,
) -> Result<Vec<TrialRecord>> {
    let mut cam_rng = ChaCha8Rng::seed_from_u64(settings.seed);
    cam_rng.set_stream(2 * trial as u64);
    let camera = camera_pass(s, model, &mut cam_rng)?;
    let mut out = vec![record(trial, "camera", &s.truth, &camera)];
    let (sites, _) = candidate_sites(s, model, &camera.mean);
    if sites.is_empty() {
        return Err(Error::invalid(
            "contacts",
            "no edge or point is a valid contact site at this trial's camera estimate",
        ));
    }
    let contacts = settings.contacts.min(sites.len());
    let problem = ContactProblem::new(camera.info, sites, &camera.mean, s)?;
    let mut pick_rng = ChaCha8Rng::seed_from_u64(settings.seed ^ 0x7261_6e64_6f6d);
    pick_rng.set_stream(trial as u64);
    let point: Vec<f64> = s.tactile.point_noise.iter().flatten().copied().collect();
    let edge: Vec<f64> = s.tactile.edge_noise.iter().flatten().copied().collect();
    for &strategy in &settings.strategies {
        let Selection { sites: chosen, ln_det: predicted, .. } =
            select_with(strategy, backend, &problem, contacts, &mut pick_rng, progress)?;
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
        r.contacts = contacts;
        r.sites = chosen.iter().map(|&c| problem.sites[c].label.clone()).collect();
        r.predicted_ln_det = predicted;
        r.skipped = skipped;
        out.push(r);
    }
    Ok(out)
}

/// Bytes a run keeps per record for its summary and plots (four f64).
const KEPT_BYTES_PER_RECORD: u64 = 32;
pub use crate::output::MAX_KEPT_BYTES;

/// The per-record values a run keeps (its records themselves are streamed).
#[derive(Debug, Clone, Default)]
pub struct Kept {
    /// `|X̂ − X|` of each record of this strategy, in trial order.
    pub position_error: Vec<f64>,
    /// Rotation error of each, degrees.
    pub rotation_error_deg: Vec<f64>,
    /// Final `ln det P_Y⁻¹` of each.
    pub ln_det_info: Vec<f64>,
    /// Predicted `ln det` of each.
    pub predicted_ln_det: Vec<f64>,
}

/// The outcome of many trials.
#[derive(Debug, Clone)]
pub struct TrialsReport {
    /// `"camera"` then the strategies, each with its kept values.
    pub kept: Vec<(&'static str, Kept)>,
    /// Trials skipped, with why (trial order).
    pub skipped: Vec<(usize, String)>,
    /// Trials that made fewer contacts than asked (fewer valid sites).
    pub fewer_contacts: usize,
}

impl TrialsReport {
    /// The summary of one strategy (or `"camera"`).
    pub fn summary(&self, name: &str) -> Option<StrategySummary> {
        self.kept.iter().find(|(n, _)| *n == name).map(|(_, k)| summarise_kept(k))
    }
}

/// Checks `settings` against `setup`: at least one trial and one contact,
/// and no more contacts than the scenario has candidate sites.
pub fn check_settings(setup: &Setup, settings: &TrialSettings) -> Result<()> {
    if settings.trials == 0 || settings.contacts == 0 {
        return Err(Error::invalid(if settings.trials == 0 { "trials" } else { "contacts" }, "must be at least 1"));
    }
    if settings.contacts > setup.sites.len() {
        return Err(Error::invalid(
            "contacts",
            format!("{} contacts but the scenario has {} candidate sites", settings.contacts, setup.sites.len()),
        ));
    }
    Ok(())
}

/// Trials `0..settings.trials` in parallel, in batches: each batch's records
/// go to `sink` in trial order and are then dropped, so memory stays bounded
/// whatever the trial count (the run keeps four numbers per record, checked
/// against [`MAX_KEPT_BYTES`] before it starts). `progress` advances by the
/// subsets scored.
pub fn run_trials(
    setup: &Setup,
    settings: &TrialSettings,
    backend: &dyn SubsetScorer,
    progress: &dyn Progress,
    sink: &mut dyn FnMut(&[TrialRecord]) -> Result<()>,
) -> Result<TrialsReport> {
    use rayon::prelude::*;
    check_settings(setup, settings)?;
    let per_trial = settings.strategies.len() as u64 + 1;
    let kept = (settings.trials as u64).saturating_mul(per_trial).saturating_mul(KEPT_BYTES_PER_RECORD);
    crate::output::check_kept_bytes(
        "trials",
        kept,
        &format!("{} trials of {} strategies", settings.trials, per_trial - 1),
        "of per-trial errors for the summary and plots",
        "run fewer trials per call",
    )?;
    let names: Vec<&'static str> =
        std::iter::once("camera").chain(settings.strategies.iter().map(|s| s.name())).collect();
    let mut report = TrialsReport {
        kept: names.iter().map(|&n| (n, Kept::default())).collect(),
        skipped: Vec::new(),
        fewer_contacts: 0,
    };
    let batch = (4 * rayon::current_num_threads()).max(1);
    let mut start = 0;
    while start < settings.trials {
        let end = (start + batch).min(settings.trials);
        let outcomes: Vec<TrialOutcome> = (start..end)
            .into_par_iter()
            .map(|t| run_trial_with(setup, settings, t, backend, progress))
            .collect::<Result<_>>()?;
        for outcome in outcomes {
            match outcome {
                TrialOutcome::Done(records) => {
                    if records.iter().any(|r| r.strategy != "camera" && r.contacts < settings.contacts) {
                        report.fewer_contacts += 1;
                    }
                    for r in &records {
                        let (_, k) = report.kept.iter_mut().find(|(n, _)| *n == r.strategy).expect("a known strategy");
                        k.position_error.push(r.position_error);
                        k.rotation_error_deg.push(r.rotation_error_deg);
                        k.ln_det_info.push(r.ln_det_info);
                        k.predicted_ln_det.push(r.predicted_ln_det);
                    }
                    sink(&records)?;
                }
                TrialOutcome::Skipped { trial, reason } => report.skipped.push((trial, reason)),
            }
        }
        start = end;
    }
    Ok(report)
}

impl TrialsReport {
    /// The report as `tactile --json` prints it: each strategy's summary,
    /// the camera pass's, the trials run, skipped (with why) and made with
    /// fewer contacts, the sites, and `backend` and `seconds` as given.
    pub fn to_json(&self, setup: &Setup, settings: &TrialSettings, backend: &str, seconds: f64) -> serde_json::Value {
        let summary: Vec<(&str, StrategySummary)> = self.kept.iter().map(|(n, k)| (*n, summarise_kept(k))).collect();
        let strategies: serde_json::Map<String, serde_json::Value> = summary
            .iter()
            .filter(|(n, _)| *n != "camera")
            .map(|(n, s)| (n.to_string(), serde_json::to_value(s).expect("serialisable")))
            .collect();
        serde_json::json!({
            "strategies": strategies,
            "camera": summary[0].1,
            "trials": settings.trials,
            "trials_run": settings.trials - self.skipped.len(),
            "trials_skipped": self.skipped.iter().map(|(t, why)| serde_json::json!({ "trial": t, "reason": why })).collect::<Vec<_>>(),
            "trials_with_fewer_contacts": self.fewer_contacts,
            "contacts": settings.contacts,
            "sites": setup.sites.len(),
            "invalid_sites": setup.invalid.iter().map(|s| format!("{}: {}", s.label, s.reason)).collect::<Vec<_>>(),
            "backend": backend,
            "seconds": seconds,
        })
    }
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
    summarise_kept(&Kept {
        position_error: records.iter().map(|r| r.position_error).collect(),
        rotation_error_deg: records.iter().map(|r| r.rotation_error_deg).collect(),
        ln_det_info: records.iter().map(|r| r.ln_det_info).collect(),
        predicted_ln_det: records.iter().map(|r| r.predicted_ln_det).collect(),
    })
}

/// Summarises the kept values of one strategy.
pub fn summarise_kept(k: &Kept) -> StrategySummary {
    let stats = |v: &[f64]| crate::stats::Stats::of(v.iter().copied());
    let (position, rotation) = (stats(&k.position_error), stats(&k.rotation_error_deg));
    StrategySummary {
        position_error_mean: position.mean,
        position_error_median: position.median,
        rotation_error_deg_mean: rotation.mean,
        rotation_error_deg_median: rotation.median,
        ln_det_info_mean: stats(&k.ln_det_info).mean,
        predicted_ln_det_mean: stats(&k.predicted_ln_det).mean,
    }
}

/// The header line of the trials CSV.
pub const CSV_HEADER: &str =
    "trial,strategy,contacts,sites,predicted_ln_det,position_error,rotation_error_deg,ln_det_info,skipped\n";

/// The records as CSV lines (no header), one per trial and strategy.
pub fn csv_lines(records: &[TrialRecord]) -> String {
    let mut out = String::new();
    for r in records {
        out.push_str(&format!(
            "{},{},{},{},{},{:e},{:e},{},{}\n",
            r.trial,
            r.strategy,
            r.contacts,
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

/// The records as CSV with its header.
pub fn to_csv(records: &[TrialRecord]) -> String {
    format!("{CSV_HEADER}{}", csv_lines(records))
}
