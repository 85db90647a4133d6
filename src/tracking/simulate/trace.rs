//! What a run keeps of its steps: every step in full ([`Run`]) or only
//! what the summary and Fig. 2 need ([`RunTrace`]), and the bytes each costs.

use super::identity::{CAUSE_WINDOW, IdentityAccumulator, IdentityCounts, StepCauses, SwitchCauses, cause_of};
use super::metrics::{StepMetrics, loss_spells, step_metrics};
use super::world::position_error;
use super::{Policy, Settings};
use crate::tracking::losses::{Loss, StepEvents, Watch};
use crate::tracking::reacquire::Changes;

/// One step of one run.
#[derive(Debug, Clone, PartialEq)]
pub struct StepRecord {
    /// Step number, 1-based (0 is the initial state).
    pub step: usize,
    /// True states.
    pub truth: Vec<[f64; 4]>,
    /// Estimates `x̂(t|t)`.
    pub estimate: Vec<[f64; 4]>,
    /// Their covariances `P(t|t)`.
    pub covariance: Vec<[[f64; 4]; 4]>,
    /// `d(t)` of eq. 35: Σ_i of the position errors.
    pub d: f64,
    /// Joint angles of every sensor during the measurement.
    pub joints: Vec<[f64; 3]>,
    /// Which objects (true origin) each camera detected.
    pub seen: Vec<Vec<usize>>,
    /// Detections assigned to a track other than their origin.
    pub association_errors: usize,
    /// What the tracker did with each object's detections this step.
    pub events: Vec<StepEvents>,
    /// Whether each track is declared lost after this step (its estimate is
    /// then not reported: coverage and GOSPA leave it out).
    pub lost: Vec<bool>,
    /// Tracks declared lost and started again this step.
    pub changes: Changes,
    /// The step's coverage and GOSPA ([`super::metrics`]; the closed loop
    /// fills them in).
    pub metrics: StepMetrics,
}

impl StepRecord {
    /// The estimates the tracker reports: `None` for a lost track.
    pub fn reported(&self) -> Vec<Option<[f64; 2]>> {
        let lost = |i: usize| self.lost.get(i).copied().unwrap_or(false);
        self.estimate.iter().enumerate().map(|(i, e)| (!lost(i)).then_some([e[0], e[1]])).collect()
    }

    /// The step's metrics against the truth, and each object's assigned label.
    pub fn metrics(&self, settings: &Settings) -> (StepMetrics, Vec<Option<usize>>) {
        step_metrics(&self.truth, &self.reported(), settings.coverage_radius, settings.gospa_cutoff)
    }
}

/// A whole run of one policy.
#[derive(Debug, Clone, PartialEq)]
pub struct Run {
    /// The policy.
    pub policy: Policy,
    /// Run number.
    pub run: usize,
    /// Steps 0..=steps.
    pub steps: Vec<StepRecord>,
}

/// What a run keeps of its steps for the summary and Fig. 2: `d(t)` of each
/// (8 bytes a step), the association errors and the lost tracks.
#[derive(Debug, Clone, PartialEq)]
pub struct RunTrace {
    /// The policy.
    pub policy: Policy,
    /// Run number.
    pub run: usize,
    /// `d(t)`, steps 0..=N.
    pub d: Vec<f64>,
    /// Detections assigned to the wrong track, summed over the steps.
    pub association_errors: usize,
    /// Objects whose final position error exceeds the lost distance.
    pub lost_tracks: usize,
    /// Those tracks: when each was lost and why (see [`crate::tracking::losses`]).
    pub losses: Vec<Loss>,
    /// Every step's [`StepEvents`] per object (`N` bytes a step).
    events: Vec<StepEvents>,
    watch: Watch,
    /// Objects with some reported estimate within the coverage radius, per step.
    pub any_covered: Vec<u16>,
    /// GOSPA `d` per step ([`super::metrics`]).
    pub gospa: Vec<f64>,
    /// Over steps 1..=N: (step, object) pairs covered by their own track.
    pub own_covered_total: u64,
    /// Over steps 1..=N: (step, object) pairs covered by some estimate.
    pub any_covered_total: u64,
    /// Over steps 1..=N: GOSPA's localisation, missed and false parts of `d²`.
    pub gospa_parts: [f64; 3],
    /// Identity switches ([`super::metrics`]).
    pub identity_switches: usize,
    /// CLEAR MOT's and the identity measures' counts over steps 1..=N
    /// ([`super::identity`]), complete once the run is finished.
    pub identity: IdentityCounts,
    /// The causes of its switches ([`super::identity::SwitchCauses`]).
    pub switch_causes: SwitchCauses,
    /// `(step, track)` of every loss the tracker declared.
    pub declared: Vec<(usize, usize)>,
    /// `(step, track, steps lost)` of every re-initialisation.
    pub restarted: Vec<(usize, usize, usize)>,
    /// `(object, start, steps, recovered)` of every object loss ([`super::metrics`]).
    pub object_losses: Vec<(usize, usize, usize, bool)>,
    /// The tracker's declarations against the truth's losses (README, "Tracking that lasts").
    pub declarations: Declarations,
    /// Per step and object: some estimate within the lost distance; the own
    /// track beyond it (2 bytes an object a step, dropped at the end).
    near: Vec<bool>,
    far_own: Vec<bool>,
    last_label: Vec<Option<usize>>,
    lost_since: Vec<Option<usize>>,
    accumulator: IdentityAccumulator,
    /// The last steps' [`StepCauses`] (at most [`CAUSE_WINDOW`] + 1), the
    /// first of them the accumulator's step `history_first`.
    history: std::collections::VecDeque<StepCauses>,
    history_first: usize,
}

/// How the tracker's own loss declarations compare with the truth's: a
/// **truth loss** is a spell of at least [`super::metrics::LOSS_SPELL`]
/// steps with the own track's error beyond the lost distance; a declaration
/// is **false** when at its step the track's error is within it.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct Declarations {
    /// Truth losses.
    pub truth_losses: usize,
    /// Truth losses during which the tracker declared the track lost.
    pub declared: usize,
    /// Declarations while the track was within the lost distance of its object.
    pub false_declarations: usize,
    /// Steps from each declared truth loss's start to its first declaration.
    #[serde(skip)]
    pub delays: Vec<usize>,
}

impl Run {
    /// The run's [`RunTrace`].
    pub fn trace(&self, settings: &Settings) -> RunTrace {
        let mut t = RunTrace::new(self.policy, self.run);
        for s in &self.steps {
            let _ = t.push(s, settings);
        }
        if let Some(last) = self.steps.last() {
            t.finish(last, settings);
        }
        t
    }
}

impl RunTrace {
    pub(super) fn new(policy: Policy, run: usize) -> RunTrace {
        RunTrace {
            policy,
            run,
            d: Vec::new(),
            association_errors: 0,
            lost_tracks: 0,
            losses: Vec::new(),
            events: Vec::new(),
            watch: Watch::default(),
            any_covered: Vec::new(),
            gospa: Vec::new(),
            own_covered_total: 0,
            any_covered_total: 0,
            gospa_parts: [0.0; 3],
            identity_switches: 0,
            identity: IdentityCounts::default(),
            switch_causes: SwitchCauses::default(),
            declared: Vec::new(),
            restarted: Vec::new(),
            object_losses: Vec::new(),
            declarations: Declarations::default(),
            near: Vec::new(),
            far_own: Vec::new(),
            last_label: Vec::new(),
            lost_since: Vec::new(),
            accumulator: IdentityAccumulator::default(),
            history: std::collections::VecDeque::new(),
            history_first: 1,
        }
    }

    /// Keeps what the summary needs of step `s`, and returns the step's
    /// metrics (computed here once; the closed loop stores them in the record).
    pub(super) fn push(&mut self, s: &StepRecord, settings: &Settings) -> StepMetrics {
        self.d.push(s.d);
        self.association_errors += s.association_errors;
        self.events.extend_from_slice(&s.events);
        let errors = s.truth.iter().zip(&s.estimate).map(|(t, e)| position_error(t, e));
        self.watch.observe(s.step, errors, settings.lost_distance);
        self.push_metrics(s, settings)
    }

    /// Objects of the run (0 before its first step).
    pub fn last_label_count(&self) -> usize {
        self.last_label.len()
    }

    /// Coverage, GOSPA, switches and the tracker's declarations of step `s`.
    fn push_metrics(&mut self, s: &StepRecord, settings: &Settings) -> StepMetrics {
        let n = s.truth.len();
        let reported = s.reported();
        let (m, labels): (StepMetrics, _) = s.metrics(settings);
        self.any_covered.push(m.any_covered as u16);
        self.gospa.push(m.gospa);
        if self.last_label.len() != n {
            self.last_label = vec![None; n];
            self.lost_since = vec![None; s.estimate.len()];
        }
        if s.step > 0 {
            self.own_covered_total += m.own_covered as u64;
            self.any_covered_total += m.any_covered as u64;
            let half_c2 = 0.5 * settings.gospa_cutoff * settings.gospa_cutoff;
            self.gospa_parts[0] += m.localisation;
            self.gospa_parts[1] += half_c2 * m.missed as f64;
            self.gospa_parts[2] += half_c2 * m.false_tracks as f64;
            self.push_identity(s, &reported, settings);
        }
        for (i, label) in labels.into_iter().enumerate() {
            if let Some(l) = label {
                if self.last_label[i].is_some_and(|old| old != l) {
                    self.identity_switches += 1;
                }
                self.last_label[i] = Some(l);
            }
        }
        for &i in &s.changes.declared {
            self.declared.push((s.step, i));
            self.lost_since[i] = Some(s.step);
        }
        for &i in &s.changes.restarted {
            let since = self.lost_since[i].take().unwrap_or(s.step);
            self.restarted.push((s.step, i, s.step - since));
        }
        for (i, t) in s.truth.iter().enumerate() {
            let near = reported
                .iter()
                .flatten()
                .any(|e| ((t[0] - e[0]).powi(2) + (t[1] - e[1]).powi(2)).sqrt() <= settings.lost_distance);
            self.near.push(near);
            self.far_own.push(position_error(t, &s.estimate[i]) > settings.lost_distance);
        }
        m
    }

    /// MOTA's and IDF1's step, and the causes of its switches from the last
    /// steps' events.
    fn push_identity(&mut self, s: &StepRecord, reported: &[Option<[f64; 2]>], settings: &Settings) {
        let near = |e: &[f64; 2], t: &[f64; 4]| {
            ((t[0] - e[0]).powi(2) + (t[1] - e[1]).powi(2)).sqrt() <= settings.lost_distance
        };
        let causes = StepCauses {
            restarted: s.changes.restarted.clone(),
            declared: s
                .changes
                .declared
                .iter()
                .map(|&k| {
                    let e = [s.estimate[k][0], s.estimate[k][1]];
                    (k, (0..s.truth.len()).filter(|&i| near(&e, &s.truth[i])).collect())
                })
                .collect(),
            confused: s.events.iter().map(|e| e.was_confused()).collect(),
            crowded: s.truth.iter().map(|t| reported.iter().flatten().filter(|e| near(e, t)).count() >= 2).collect(),
        };
        self.history.push_back(causes);
        if self.history.len() > CAUSE_WINDOW + 1 {
            self.history.pop_front();
            self.history_first += 1;
        }
        let truth: Vec<[f64; 2]> = s.truth.iter().map(|t| [t[0], t[1]]).collect();
        for switch in self.accumulator.update(&truth, reported, settings.coverage_radius) {
            self.switch_causes.count(cause_of(&switch, &self.history, self.history_first));
        }
    }

    /// Object losses and the declarations' account, from the kept flags.
    fn finish_metrics(&mut self) {
        let n = self.last_label.len();
        if n == 0 {
            return;
        }
        let steps = self.near.len() / n;
        for i in 0..n {
            let near = (1..steps).map(|t| self.near[t * n + i]);
            for (start, len, recovered) in loss_spells(near) {
                self.object_losses.push((i, start + 1, len, recovered));
            }
            let within = (1..steps).map(|t| !self.far_own[t * n + i]);
            for (start, len, _) in loss_spells(within) {
                let (a, b) = (start + 1, start + 1 + len);
                self.declarations.truth_losses += 1;
                if let Some(&(t, _)) = self.declared.iter().find(|&&(t, k)| k == i && t + 3 >= a && t < b) {
                    self.declarations.declared += 1;
                    self.declarations.delays.push(t.saturating_sub(a));
                }
            }
        }
        self.declarations.false_declarations =
            self.declared.iter().filter(|&&(t, k)| k < n && t < steps && !self.far_own[t * n + k]).count();
        self.near = Vec::new();
        self.far_own = Vec::new();
    }

    /// The lost tracks, from the run's final step, and their causes.
    pub(super) fn finish(&mut self, last: &StepRecord, settings: &Settings) {
        let errors: Vec<f64> = last.truth.iter().zip(&last.estimate).map(|(t, e)| position_error(t, e)).collect();
        self.losses = self.watch.losses(&errors, &self.events, settings.lost_distance);
        self.lost_tracks = self.losses.len();
        self.events = Vec::new();
        self.finish_metrics();
        self.identity = self.accumulator.counts();
    }
}

/// Bytes a run of `n_objects` keeps per step in its [`RunTrace`]: `d(t)`,
/// GOSPA and the coverage count, and per object a byte of [`StepEvents`] and
/// two flags.
pub fn trace_bytes_per_step(n_objects: usize) -> u64 {
    8 + 8 + 2 + 3 * n_objects as u64
}

/// Bytes one [`StepRecord`] of `n_objects` and `n_sensors` holds (the
/// objects' truth, estimate and covariance; the joints and detections).
pub fn step_record_bytes(n_objects: usize, n_sensors: usize) -> u64 {
    let per_object = (4 + 4 + 16) * 8 + 8 * n_sensors as u64 + 1;
    let per_sensor = 24 + 24;
    128 + n_objects as u64 * per_object + n_sensors as u64 * per_sensor
}
