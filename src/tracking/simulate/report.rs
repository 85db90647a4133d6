//! The summary of many runs of a policy, and the trajectory CSV.

use super::Policy;
use super::trace::{Run, RunTrace, StepRecord};
use crate::tracking::losses::{Loss, LossCounts};
use serde::Serialize;

/// Summary of one policy over all runs.
#[derive(Debug, Clone, Serialize)]
pub struct PolicySummary {
    /// Mean of `d(t)` over steps 1..=N and runs.
    pub mean_d: f64,
    /// Median of `d(t)` over steps 1..=N and runs.
    pub median_d: f64,
    /// Detections assigned to the wrong track, summed.
    pub association_errors: usize,
    /// Objects whose final position error exceeds the lost distance, summed over runs.
    pub lost_tracks: usize,
    /// Those tracks counted by first cause (see [`crate::tracking::losses`]).
    pub track_losses: LossCounts,
    /// Mean step at which they were lost (0 when none was).
    pub mean_loss_step: f64,
}

/// Summarises the runs of one policy.
pub fn summarise(runs: &[&RunTrace]) -> PolicySummary {
    let mut d: Vec<f64> = runs.iter().flat_map(|r| r.d[1..].iter().copied()).collect();
    d.sort_by(f64::total_cmp);
    let mean_d = d.iter().sum::<f64>() / d.len().max(1) as f64;
    let median_d = if d.is_empty() { 0.0 } else { d[d.len() / 2] };
    let association_errors = runs.iter().map(|r| r.association_errors).sum();
    let lost_tracks = runs.iter().map(|r| r.lost_tracks).sum();
    let losses: Vec<&Loss> = runs.iter().flat_map(|r| &r.losses).collect();
    let mean_loss_step = losses.iter().map(|l| l.step as f64).sum::<f64>() / losses.len().max(1) as f64;
    PolicySummary {
        mean_d,
        median_d,
        association_errors,
        lost_tracks,
        track_losses: LossCounts::of(losses),
        mean_loss_step,
    }
}

/// The header line of the trajectory CSV.
pub fn csv_header(n_objects: usize, n_sensors: usize) -> String {
    let mut out = String::from("run,policy,step");
    for i in 0..n_objects {
        out += &format!(",true_x{i},true_y{i},est_x{i},est_y{i}");
    }
    out += ",d";
    for j in 0..n_sensors {
        out += &format!(",q1_{j},q2_{j},q3_{j},seen_{j}");
    }
    out += ",association_errors\n";
    out
}

/// One step of one run as a CSV line.
pub fn csv_line(run: usize, policy: Policy, s: &StepRecord) -> String {
    let mut out = format!("{},{},{}", run, policy.name(), s.step);
    for (t, e) in s.truth.iter().zip(&s.estimate) {
        out += &format!(",{},{},{},{}", t[0], t[1], e[0], e[1]);
    }
    out += &format!(",{}", s.d);
    for (q, seen) in s.joints.iter().zip(&s.seen) {
        let ids: Vec<String> = seen.iter().map(|i| i.to_string()).collect();
        out += &format!(",{},{},{},{}", q[0], q[1], q[2], ids.join(";"));
    }
    out += &format!(",{}\n", s.association_errors);
    out
}

/// The CSV of every run, policy and step.
pub fn to_csv(runs: &[Run], n_objects: usize, n_sensors: usize) -> String {
    let mut out = csv_header(n_objects, n_sensors);
    for r in runs {
        for s in &r.steps {
            out += &csv_line(r.run, r.policy, s);
        }
    }
    out
}
