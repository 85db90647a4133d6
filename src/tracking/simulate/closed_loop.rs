//! One run of the closed loop: plan from the tracks, move the truth and the
//! arms, measure, and track (predict, associate, update), step after step.

use super::trace::{Run, RunTrace, StepRecord};
use super::world::{initial_truth, measure, move_truth, position_error, streams};
use super::{Policy, Settings};
use crate::error::{Error, Result};
use crate::generate::index;
use crate::model::arm::camera_pose;
use crate::model::camera::project;
use crate::progress::{ChecksOnly, Progress};
use crate::scenario::{Scenario, SearchTarget};
use crate::tracking::jpda;
use crate::tracking::losses::StepEvents;
use crate::tracking::problem::Problem;
use crate::tracking::reacquire::{Changes, Health, Seen, health_step};
use crate::tracking::scorer::Backend;
use crate::tracking::search;
use crate::tracking::tracker::{Association, Track, gated_mu};
use rand_chacha::ChaCha8Rng;

/// Simulates one run of `policy`; `backend` scores the placements and
/// `progress` is advanced by one per step. Holds every step in memory; see
/// [`run_streamed`] for long runs.
pub fn run(
    scenario: &Scenario,
    policy: Policy,
    run: usize,
    seed: u64,
    settings: &Settings,
    backend: &dyn Backend,
    progress: &dyn Progress,
) -> Result<Run> {
    let mut steps = Vec::with_capacity(settings.steps.min(1 << 20) + 1);
    run_streamed(scenario, policy, run, seed, settings, backend, progress, &mut |r| {
        steps.push(r.clone());
        Ok(())
    })?;
    Ok(Run { policy, run, steps })
}

/// Simulates one run of `policy`, handing each step's record to `on_step`
/// (step 0, the initial state, first) and keeping only its [`RunTrace`], so
/// memory does not grow with the steps beyond 8 bytes each.
#[allow(clippy::too_many_arguments)]
pub fn run_streamed(
    scenario: &Scenario,
    policy: Policy,
    run: usize,
    seed: u64,
    settings: &Settings,
    backend: &dyn Backend,
    progress: &dyn Progress,
    on_step: &mut dyn FnMut(&StepRecord) -> Result<()>,
) -> Result<RunTrace> {
    scenario.validate()?;
    let (mut rng, mut policy_rng) = streams(seed, run);
    let m = scenario.sensors.len();
    let mut truth = initial_truth(scenario, &mut rng);
    let mut tracks: Vec<Track> = scenario.objects.iter().map(|o| Track { mean: o.mean, cov: o.covariance }).collect();
    let mut joints: Vec<[f64; 3]> = scenario.sensors.iter().map(|s| s.joints).collect();
    settings.validate()?;
    let mut trace = RunTrace::new(policy, run);
    let n = truth.len();
    let mut health = vec![Health::default(); n];
    let mut previous: Option<Problem> = None;
    let mut last = record(0, &truth, &tracks, &joints, vec![Vec::new(); m], 0, vec![StepEvents::default(); n]);
    last.lost = vec![false; n];
    last.metrics = trace.push(&last, settings);
    on_step(&last)?;
    for step in 1..=settings.steps {
        // 1. Plan from x̂(t|t), P(t|t) (the truth under `truth`), the lost
        //    tracks' search densities and the current joints.
        //    From the second step on, only what the loop changed is checked again.
        let view = if policy == Policy::Truth { Some(&truth[..]) } else { None };
        let next = plan_scenario(scenario, &last, &health, view);
        let problem = match previous.take() {
            Some(p) => p.replan_with(next, &ChecksOnly(progress))?,
            None => Problem::new_with(&next, &ChecksOnly(progress))?,
        };
        let planned = plan(policy, backend, &problem, settings, &mut policy_rng, &ChecksOnly(progress))?;
        // 2. Move the truth (eq. 10), reflected by the walls.
        move_truth(scenario, &mut truth, &mut rng);
        // 3. Move the arms.
        for (j, &c) in planned.iter().enumerate() {
            joints[j] = problem.sensor(j).candidates[c as usize].joints;
        }
        // 4. Measure (visibility by the true position).
        let detections = measure(scenario, &joints, &truth, &mut rng);
        // 5. Predict, associate, update (eq. 32, linearised at the prediction).
        let outcome = track_healthy(scenario, settings, &mut tracks, &health, &joints, &detections);
        // 6. The loss test, the search densities and re-initialisation.
        let seen = Seen {
            joints: &joints,
            predicted: &outcome.prediction,
            updated: &outcome.updated,
            unclaimed: &outcome.unclaimed,
        };
        let changes = health_step(scenario, &settings.reacquire, &seen, &mut tracks, &mut health);
        let (seen, errors, events) = (outcome.seen, outcome.errors, outcome.events);
        for (i, t) in tracks.iter().enumerate() {
            if t.mean.iter().chain(t.cov.iter().flatten()).any(|v| !v.is_finite()) {
                return Err(Error::Numerical(format!("track {i} became non-finite at step {step}")));
            }
        }
        previous = Some(problem);
        progress.advance(1);
        last = record(step, &truth, &tracks, &joints, seen, errors, events);
        last.lost = health.iter().map(Health::is_lost).collect();
        last.changes = changes;
        last.metrics = trace.push(&last, settings);
        on_step(&last)?;
    }
    trace.finish(&last, settings);
    Ok(trace)
}

/// The scenario the planner sees after step `record`: its estimates and
/// covariances as the objects' `x̂(t|t)`, `P(t|t)`, its joints as the current ones.
///
/// A lost track's estimate can drift anywhere, while a scenario's objects
/// must lie within one box width of the walls (where one reflection brings
/// them back, SPEC 1.1). The truth always lies inside the walls, so the
/// planner's copy of such an estimate is brought back to that band: its
/// position clamped into it, and its velocity capped so that one step stays
/// in it. Estimates already within reach, and the track itself, are left
/// exactly as they are.
pub fn planning_scenario(base: &Scenario, record: &StepRecord) -> Scenario {
    plan_scenario(base, record, &[], None)
}

/// [`planning_scenario`] with the tracker's health: the objects are the
/// healthy tracks (all tracks when none is), each lost track's search
/// density a search target (docs/design/reacquisition.md). With `truth` (the
/// `truth` policy) the healthy tracks are at their objects' true states,
/// with the tracker's covariances, and a lost track's density is all at its
/// object's true position.
pub fn plan_scenario(base: &Scenario, record: &StepRecord, health: &[Health], truth: Option<&[[f64; 4]]>) -> Scenario {
    let mut s = base.clone();
    let lost = |i: usize| health.get(i).is_some_and(Health::is_lost);
    let n = base.objects.len();
    let estimate = truth.map_or(&record.estimate[..], |t| t);
    if (0..n).any(lost) {
        s.search = match truth {
            Some(t) => {
                (0..n).filter(|&i| lost(i)).map(|i| SearchTarget { points: vec![[t[i][0], t[i][1], 1.0]] }).collect()
            }
            None => health.iter().filter_map(|h| h.lost.as_ref()).map(|d| d.target(&base.walls)).collect(),
        };
    }
    let keep: Vec<usize> = if (0..n).all(lost) { (0..n).collect() } else { (0..n).filter(|&i| !lost(i)).collect() };
    s.objects = keep.iter().map(|&i| base.objects[i].clone()).collect();
    for (o, &i) in s.objects.iter_mut().zip(&keep) {
        o.mean = within_reach(estimate[i], &base.walls, base.dt);
        o.covariance = record.covariance[i];
    }
    for (sensor, q) in s.sensors.iter_mut().zip(&record.joints) {
        sensor.joints = *q;
    }
    s
}

/// `state` with its position clamped to within one box width of the walls
/// (less a hair, so that rounding cannot push it past) and its velocity
/// capped so that one step of `dt` stays there.
pub(super) fn within_reach(mut state: [f64; 4], walls: &[f64; 4], dt: f64) -> [f64; 4] {
    for axis in 0..2 {
        let (lo, hi) = (walls[axis], walls[axis + 2]);
        let reach = (hi - lo) * (1.0 - 1e-9);
        let (a, b) = (lo - reach, hi + reach);
        let x = state[axis].clamp(a, b);
        state[axis] = x;
        state[axis + 2] = state[axis + 2].clamp((a - x) / dt, (b - x) / dt);
    }
    state
}

/// A step's record.
pub(super) fn record(
    step: usize,
    truth: &[[f64; 4]],
    tracks: &[Track],
    joints: &[[f64; 3]],
    seen: Vec<Vec<usize>>,
    association_errors: usize,
    events: Vec<StepEvents>,
) -> StepRecord {
    StepRecord {
        step,
        truth: truth.to_vec(),
        estimate: tracks.iter().map(|t| t.mean).collect(),
        covariance: tracks.iter().map(|t| t.cov).collect(),
        d: truth.iter().zip(tracks).map(|(t, k)| position_error(t, &k.mean)).sum(),
        joints: joints.to_vec(),
        seen,
        association_errors,
        events,
        lost: Vec::new(),
        changes: Changes::default(),
        metrics: Default::default(),
    }
}

/// The policy's next candidate per sensor (none: the arms stay); the
/// search advances `progress` (only checks: the loop counts steps).
pub(super) fn plan(
    policy: Policy,
    backend: &dyn Backend,
    problem: &Problem,
    settings: &Settings,
    rng: &mut ChaCha8Rng,
    progress: &dyn Progress,
) -> Result<Vec<u32>> {
    Ok(match policy {
        Policy::Fixed => Vec::new(),
        Policy::Random => {
            (0..problem.n_sensors()).map(|j| index(rng, problem.sensor(j).candidates.len()) as u32).collect()
        }
        Policy::Greedy | Policy::Truth => search::greedy(backend, problem, 1, progress)?.ranked[0].placement.clone(),
        Policy::Exhaustive => search::exhaustive(backend, problem, 1, progress)?.ranked[0].placement.clone(),
        Policy::Exact => {
            let deadline = settings.deadline_per_step.map_or(Ok(search::Deadline::NONE), search::Deadline::after)?;
            let outcome = search::run_until(search::Search::Exact, backend, problem, 1, deadline, progress)?;
            outcome.best.ranked[0].placement.clone()
        }
    })
}

/// What the tracker's step found.
pub(super) struct Outcome {
    /// Each sensor's seen objects (true origins, sorted).
    pub seen: Vec<Vec<usize>>,
    /// Detections assigned to a track other than their origin.
    pub errors: usize,
    /// What happened to each object's detections.
    pub events: Vec<StepEvents>,
    /// Whether a detection updated each track.
    pub updated: Vec<bool>,
    /// The tracks predicted, before the update.
    pub prediction: Vec<Track>,
    /// Each sensor's detections that no healthy track took.
    pub unclaimed: Vec<Vec<f64>>,
}

/// The tracker's step with every track healthy; see [`track_healthy`].
#[cfg(test)]
pub(super) fn track(
    scenario: &Scenario,
    settings: &Settings,
    tracks: &mut [Track],
    joints: &[[f64; 3]],
    detections: &[Vec<(f64, usize)>],
) -> (Vec<Vec<usize>>, usize, Vec<StepEvents>) {
    let health = vec![Health::default(); tracks.len()];
    let o = track_healthy(scenario, settings, tracks, &health, joints, detections);
    (o.seen, o.errors, o.events)
}

/// The tracker's step: predict every track, then per sensor associate its
/// detections with the healthy tracks (eq. 13, gated; a lost track takes
/// none) and update (eq. 32, linearised at the prediction).
///
/// Everything is taken at the prediction `x̂(t|t−1)`, `P(t|t−1)`: every
/// sensor's association sees `h(x̂(t|t−1))` and `S = H P(t|t−1) Hᵀ + R`, as
/// eq. 13–14 and the planner's `D_j` do, and every scalar update is
/// linearised there, so the sequence of them is exactly the fused eq. 32
/// whatever the sensor order. (Linearising a later sensor at the mean an
/// earlier one had already moved, while the update's innovation still
/// counted the move from the prediction, took that move twice.) Under
/// `jpda` each sensor's update is the hedged one ([`Track::update_hedged`]),
/// linearised there too, in sensor order: a mixture's moments do not
/// commute, so that order matters unless every detection is certain.
pub(super) fn track_healthy(
    scenario: &Scenario,
    settings: &Settings,
    tracks: &mut [Track],
    health: &[Health],
    joints: &[[f64; 3]],
    detections: &[Vec<(f64, usize)>],
) -> Outcome {
    let mut events = vec![StepEvents::default(); tracks.len()];
    for t in tracks.iter_mut() {
        t.predict(scenario.dt, &scenario.motion, &scenario.walls);
    }
    let prediction: Vec<Track> = tracks.to_vec();
    let mut errors = 0;
    let mut seen = vec![Vec::new(); scenario.sensors.len()];
    let mut updated = vec![false; tracks.len()];
    let mut unclaimed = vec![Vec::new(); scenario.sensors.len()];
    for (j, sensor) in scenario.sensors.iter().enumerate() {
        let pose = camera_pose(sensor, joints[j]);
        let lin: Vec<_> = prediction
            .iter()
            .zip(health)
            .map(|(t, h)| if h.is_lost() { None } else { project(&sensor.camera, &pose, [t.mean[0], t.mean[1]]) })
            .collect();
        let predicted: Vec<Option<(f64, f64)>> = lin
            .iter()
            .zip(&prediction)
            .map(|(o, t)| o.map(|o| (o.h, o.predicted_variance(&t.cov) + o.variance)))
            .collect();
        let z: Vec<f64> = detections[j].iter().map(|d| d.0).collect();
        seen[j] = detections[j].iter().map(|d| d.1).collect();
        seen[j].sort_unstable();
        let (assignment, beta) = match settings.association {
            Association::Jpda => {
                let joint = jpda::associate(&z, &predicted, settings.gate, sensor.camera.half_width);
                (joint.map, Some(joint.beta))
            }
            Association::Truth => {
                let own = |k: usize| {
                    let i = detections[j][k].1;
                    gated_mu(z[k], predicted[i], settings.gate).map(|_| i)
                };
                ((0..z.len()).map(own).collect(), None)
            }
            rule => (rule.associate(&z, &predicted, settings.gate), None),
        };
        if let Some(beta) = &beta {
            // Every track with a detection in its gate, hedged between them.
            for (i, track) in tracks.iter_mut().enumerate() {
                let column: Vec<f64> = beta.iter().map(|row| row[i]).collect();
                if let (Some(o), true) = (lin[i], column.iter().any(|&b| b > 0.0)) {
                    track.update_hedged(&z, &column, o.h, o.grad, o.variance, &prediction[i].mean);
                }
            }
        }
        for (k, a) in assignment.into_iter().enumerate() {
            let origin = detections[j][k].1;
            events[origin].detected();
            let Some(i) = a else {
                events[origin].gated();
                unclaimed[j].push(z[k]);
                continue;
            };
            if i == origin {
                events[i].own_update();
            } else {
                errors += 1;
                events[i].confused();
                events[origin].confused();
            }
            if beta.is_none() {
                let o = lin[i].expect("associated tracks are in front of the camera");
                tracks[i].update_scalar(z[k], o.h, o.grad, o.variance, &prediction[i].mean);
            }
            updated[i] = true;
        }
    }
    Outcome { seen, errors, events, updated, prediction, unclaimed }
}
