//! What a run keeps of its steps: every step in full ([`Run`]) or only
//! what the summary and Fig. 2 need ([`RunTrace`]), and the bytes each costs.

use super::world::position_error;
use super::{Policy, Settings};
use crate::tracking::losses::{Loss, StepEvents, Watch};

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
}

impl Run {
    /// The run's [`RunTrace`].
    pub fn trace(&self, settings: &Settings) -> RunTrace {
        let mut t = RunTrace::new(self.policy, self.run);
        for s in &self.steps {
            t.push(s, settings);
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
        }
    }

    pub(super) fn push(&mut self, s: &StepRecord, settings: &Settings) {
        self.d.push(s.d);
        self.association_errors += s.association_errors;
        self.events.extend_from_slice(&s.events);
        let errors = s.truth.iter().zip(&s.estimate).map(|(t, e)| position_error(t, e));
        self.watch.observe(s.step, errors, settings.lost_distance);
    }

    /// The lost tracks, from the run's final step, and their causes.
    pub(super) fn finish(&mut self, last: &StepRecord, settings: &Settings) {
        let errors: Vec<f64> = last.truth.iter().zip(&last.estimate).map(|(t, e)| position_error(t, e)).collect();
        self.losses = self.watch.losses(&errors, &self.events, settings.lost_distance);
        self.lost_tracks = self.losses.len();
        self.events = Vec::new();
    }
}

/// Bytes a run of `n_objects` keeps per step in its [`RunTrace`]: `d(t)` and
/// a byte of [`StepEvents`] per object.
pub fn trace_bytes_per_step(n_objects: usize) -> u64 {
    8 + n_objects as u64
}

/// Bytes one [`StepRecord`] of `n_objects` and `n_sensors` holds (the
/// objects' truth, estimate and covariance; the joints and detections).
pub fn step_record_bytes(n_objects: usize, n_sensors: usize) -> u64 {
    let per_object = (4 + 4 + 16) * 8 + 8 * n_sensors as u64 + 1;
    let per_sensor = 24 + 24;
    128 + n_objects as u64 * per_object + n_sensors as u64 * per_sensor
}
