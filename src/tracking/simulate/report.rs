//! The summary of many runs of a policy, and the trajectory CSV.

use super::Policy;
use super::identity::{IdentityCounts, SwitchCauses};
use super::trace::{Declarations, Run, RunTrace, StepRecord};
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
    /// Share of (step, object) over steps 1..=N with its own track's
    /// reported estimate within the coverage radius.
    pub coverage_own: f64,
    /// Share of (step, object) with some reported estimate within it
    /// (optimal assignment).
    pub coverage_any: f64,
    /// Mean GOSPA `d` over steps 1..=N and runs ([`super::metrics`]).
    pub gospa: f64,
    /// Mean per step of GOSPA's localisation, missed and false parts of `d²`.
    pub gospa_parts: GospaParts,
    /// Mean GOSPA `d` in each quarter of the run (a run of fewer than four
    /// steps: the step in which each quarter begins).
    pub gospa_by_quarter: [f64; 4],
    /// The last quarter's mean GOSPA over the first's.
    pub gospa_growth: f64,
    /// Losses the tracker declared.
    pub declared_losses: usize,
    /// Lost tracks it started again, and the median steps they were lost.
    pub reacquisitions: usize,
    /// Median steps from a declared loss to its re-initialisation (0 when none).
    pub median_reacquisition_steps: f64,
    /// Object losses (spells of at least 5 steps with no estimate within the
    /// lost distance), and how many ended before the run did.
    pub object_losses: usize,
    /// Object losses that ended before the run did.
    pub object_losses_recovered: usize,
    /// Median length of the recovered object losses, in steps (0 when none).
    pub median_recovery_steps: f64,
    /// Identity switches ([`super::metrics`]).
    pub identity_switches: usize,
    /// CLEAR MOT accuracy over steps 1..=N and runs ([`super::identity`]).
    pub mota: f64,
    /// The identity F1 score ([`super::identity`]).
    pub idf1: f64,
    /// Their counts, summed over runs.
    pub identity: IdentityCounts,
    /// The causes of the CLEAR switches, summed over runs.
    pub switch_causes: SwitchCauses,
    /// Mean `d(t)` (each object against its own track, eq. 35) in each
    /// quarter of the run, as `gospa_by_quarter`.
    pub d_by_quarter: [f64; 4],
    /// The tracker's declarations against the truth's losses, summed over runs.
    pub declarations: Declarations,
    /// Median delay from a truth loss to its declaration, in steps.
    pub median_declaration_delay: f64,
}

/// GOSPA's parts of `d²`, each a mean per step.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct GospaParts {
    /// `Σ d²` over the assigned pairs.
    pub localisation: f64,
    /// `c²/2` per missed object.
    pub missed: f64,
    /// `c²/2` per false estimate.
    pub false_tracks: f64,
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    let k = v.len();
    if k % 2 == 1 { v[k / 2] } else { 0.5 * (v[k / 2 - 1] + v[k / 2]) }
}

/// The mean of a per-step series (steps 0..=N, step 0 left out) in each
/// quarter of the run, over `runs`.
fn by_quarter(runs: &[&RunTrace], series: impl Fn(&RunTrace) -> &[f64]) -> [f64; 4] {
    let mut quarters = [(0.0, 0usize); 4];
    for r in runs {
        let v = series(r);
        let k = v.len().saturating_sub(1);
        if (1..4).contains(&k) {
            // Fewer steps than quarters: each quarter is the step in which
            // it begins (step ⌊q k / 4⌋ + 1), so that none is empty (an
            // empty quarter read 0.0, and the growth 0.0 with it).
            for (q, quarter) in quarters.iter_mut().enumerate() {
                quarter.0 += v[q * k / 4 + 1];
                quarter.1 += 1;
            }
            continue;
        }
        for (t, &g) in v.iter().enumerate().skip(1) {
            let q = ((t - 1) * 4 / k.max(1)).min(3);
            quarters[q].0 += g;
            quarters[q].1 += 1;
        }
    }
    quarters.map(|(s, c)| s / c.max(1) as f64)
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
    let objects = runs.iter().map(|r| r.last_label_count()).max().unwrap_or(0);
    let steps: usize = runs.iter().map(|r| r.gospa.len().saturating_sub(1)).sum();
    let pairs = (steps * objects).max(1) as f64;
    let per_step = steps.max(1) as f64;
    let gospa_by_quarter = by_quarter(runs, |r| &r.gospa);
    let (mut identity, mut switch_causes) = (IdentityCounts::default(), SwitchCauses::default());
    for r in runs {
        identity.add(&r.identity);
        switch_causes.add(&r.switch_causes);
    }
    let mut declarations = Declarations::default();
    for r in runs {
        declarations.truth_losses += r.declarations.truth_losses;
        declarations.declared += r.declarations.declared;
        declarations.false_declarations += r.declarations.false_declarations;
        declarations.delays.extend(&r.declarations.delays);
    }
    let object_losses: Vec<&(usize, usize, usize, bool)> = runs.iter().flat_map(|r| &r.object_losses).collect();
    let recovered: Vec<f64> = object_losses.iter().filter(|l| l.3).map(|l| l.2 as f64).collect();
    PolicySummary {
        coverage_own: runs.iter().map(|r| r.own_covered_total).sum::<u64>() as f64 / pairs,
        coverage_any: runs.iter().map(|r| r.any_covered_total).sum::<u64>() as f64 / pairs,
        gospa: runs.iter().flat_map(|r| r.gospa.iter().skip(1)).sum::<f64>() / per_step,
        gospa_parts: GospaParts {
            localisation: runs.iter().map(|r| r.gospa_parts[0]).sum::<f64>() / per_step,
            missed: runs.iter().map(|r| r.gospa_parts[1]).sum::<f64>() / per_step,
            false_tracks: runs.iter().map(|r| r.gospa_parts[2]).sum::<f64>() / per_step,
        },
        gospa_by_quarter,
        gospa_growth: if gospa_by_quarter[0] > 0.0 { gospa_by_quarter[3] / gospa_by_quarter[0] } else { 1.0 },
        declared_losses: runs.iter().map(|r| r.declared.len()).sum(),
        reacquisitions: runs.iter().map(|r| r.restarted.len()).sum(),
        median_reacquisition_steps: median(runs.iter().flat_map(|r| r.restarted.iter().map(|x| x.2 as f64)).collect()),
        object_losses: object_losses.len(),
        object_losses_recovered: recovered.len(),
        median_recovery_steps: median(recovered),
        identity_switches: runs.iter().map(|r| r.identity_switches).sum(),
        mota: identity.mota(),
        idf1: identity.idf1(),
        identity,
        switch_causes,
        d_by_quarter: by_quarter(runs, |r| &r.d),
        median_declaration_delay: median(declarations.delays.iter().map(|&d| d as f64).collect()),
        declarations,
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
        out += &format!(",true_x{i},true_y{i},est_x{i},est_y{i},lost{i}");
    }
    out += ",d";
    for j in 0..n_sensors {
        out += &format!(",q1_{j},q2_{j},q3_{j},seen_{j}");
    }
    out += ",association_errors,covered,gospa,gospa_localisation,missed,false_tracks\n";
    out
}

/// One step of one run as a CSV line.
pub fn csv_line(run: usize, policy: Policy, s: &StepRecord) -> String {
    let mut out = format!("{},{},{}", run, policy.name(), s.step);
    for (i, (t, e)) in s.truth.iter().zip(&s.estimate).enumerate() {
        let lost = s.lost.get(i).copied().unwrap_or(false) as u8;
        out += &format!(",{},{},{},{},{lost}", t[0], t[1], e[0], e[1]);
    }
    out += &format!(",{}", s.d);
    for (q, seen) in s.joints.iter().zip(&s.seen) {
        let ids: Vec<String> = seen.iter().map(|i| i.to_string()).collect();
        out += &format!(",{},{},{},{}", q[0], q[1], q[2], ids.join(";"));
    }
    let m = &s.metrics;
    out += &format!(
        ",{},{},{},{},{},{}\n",
        s.association_errors, m.any_covered, m.gospa, m.localisation, m.missed, m.false_tracks
    );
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
