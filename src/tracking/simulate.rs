//! The closed loop of paper Section IV: a truth simulator, the tracker and
//! the planner, per step:
//!
//! 1. plan the next joint angles from `x̂(t|t)`, `P(t|t)` (SPEC 1.1–1.5);
//! 2. move the truth (eq. 10 with process noise drawn from `Q`, reflected by
//!    the walls: position mirrored inside, that velocity component negated);
//! 3. move the arms to the planned joints;
//! 4. measure: each camera sees each object whose *true* position is in view,
//!    `z = h + σ v`, `σ = c1 + c2 h²` (eq. 34), detections unlabelled;
//! 5. predict the tracks, associate (eq. 13, gated), update (eq. 32).
//!
//! Random draws come from two ChaCha8 streams per run, both derived from the
//! seed: one for the truth and the measurement noise (drawn for every
//! sensor–object pair every step, seen or not), one for the `random` policy.
//! So every policy of a run sees the same object paths and noise, and the same
//! seed gives the same run on every machine.

use crate::backend::{Backend, NoProgress, Progress};
use crate::error::{Error, Result};
use crate::generate::{index, normal};
use crate::model::arm::camera_pose;
use crate::model::camera::{observe, project};
use crate::model::motion::{matrix4, reflect_state, transition};
use crate::scenario::Scenario;
use crate::tracking::losses::{Loss, LossCounts, StepEvents, Watch};
use crate::tracking::problem::Problem;
use crate::tracking::search;
pub use crate::tracking::tracker::Association;
use crate::tracking::tracker::{GATE_CHI2_99, Track};
use rand_chacha::ChaCha8Rng;
use rand_core::SeedableRng;
use serde::Serialize;
use std::str::FromStr;

/// How the cameras move.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Policy {
    /// The joints never move.
    Fixed,
    /// A uniformly random candidate per sensor.
    Random,
    /// Greedy placement search (eq. 24–31).
    Greedy,
    /// Exhaustive placement search.
    Exhaustive,
    /// Exact search (branch and bound), anytime under
    /// [`Settings::deadline_per_step`]: the same placement as exhaustive
    /// when it finishes, refine's or better when the deadline passes.
    Exact,
}

impl Policy {
    /// The policies of `--policy all` (Fig. 2), in report order.
    pub const ALL: [Policy; 4] = [Policy::Fixed, Policy::Random, Policy::Greedy, Policy::Exhaustive];
    /// Every policy, in report order.
    pub const EVERY: [Policy; 5] = [Policy::Fixed, Policy::Random, Policy::Greedy, Policy::Exhaustive, Policy::Exact];

    /// The lowercase name.
    pub fn name(self) -> &'static str {
        match self {
            Policy::Fixed => "fixed",
            Policy::Random => "random",
            Policy::Greedy => "greedy",
            Policy::Exhaustive => "exhaustive",
            Policy::Exact => "exact",
        }
    }
}

impl FromStr for Policy {
    type Err = Error;
    fn from_str(s: &str) -> Result<Policy> {
        Policy::EVERY.into_iter().find(|p| p.name() == s).ok_or_else(|| {
            Error::invalid(
                "policy",
                format!("unknown policy {s:?}; expected fixed, random, greedy, exhaustive or exact"),
            )
        })
    }
}

/// Settings of a simulation.
#[derive(Debug, Clone, Copy)]
pub struct Settings {
    /// Steps per run.
    pub steps: usize,
    /// Association gate on μ of eq. 13 (default: χ²₁ 99%).
    pub gate: f64,
    /// An object counts as lost when its final position error exceeds this.
    pub lost_distance: f64,
    /// Seconds the `exact` policy may plan each step (`None`: to the end).
    pub deadline_per_step: Option<f64>,
    /// How the tracker matches detections to tracks (default: global
    /// nearest neighbour, the matching of least total `μ`).
    pub association: Association,
}

impl Default for Settings {
    fn default() -> Settings {
        Settings {
            steps: 200,
            gate: GATE_CHI2_99,
            lost_distance: 0.1,
            deadline_per_step: None,
            association: Association::Global,
        }
    }
}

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

/// The streams of run `run`: (truth and noise, policy).
fn streams(seed: u64, run: usize) -> (ChaCha8Rng, ChaCha8Rng) {
    let mut a = ChaCha8Rng::seed_from_u64(seed);
    a.set_stream(2 * run as u64);
    let mut b = ChaCha8Rng::seed_from_u64(seed);
    b.set_stream(2 * run as u64 + 1);
    (a, b)
}

fn position_error(t: &[f64; 4], e: &[f64; 4]) -> f64 {
    ((t[0] - e[0]).powi(2) + (t[1] - e[1]).powi(2)).sqrt()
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
    let mut s = base.clone();
    for ((o, m), p) in s.objects.iter_mut().zip(&record.estimate).zip(&record.covariance) {
        o.mean = within_reach(*m, &base.walls, base.dt);
        o.covariance = *p;
    }
    for (sensor, q) in s.sensors.iter_mut().zip(&record.joints) {
        sensor.joints = *q;
    }
    s
}

/// `state` with its position clamped to within one box width of the walls
/// (less a hair, so that rounding cannot push it past) and its velocity
/// capped so that one step of `dt` stays there.
fn within_reach(mut state: [f64; 4], walls: &[f64; 4], dt: f64) -> [f64; 4] {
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
    fn new(policy: Policy, run: usize) -> RunTrace {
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

    fn push(&mut self, s: &StepRecord, settings: &Settings) {
        self.d.push(s.d);
        self.association_errors += s.association_errors;
        self.events.extend_from_slice(&s.events);
        let errors = s.truth.iter().zip(&s.estimate).map(|(t, e)| position_error(t, e));
        self.watch.observe(s.step, errors, settings.lost_distance);
    }

    /// The lost tracks, from the run's final step, and their causes.
    fn finish(&mut self, last: &StepRecord, settings: &Settings) {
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
    let mut trace = RunTrace::new(policy, run);
    let n = truth.len();
    let mut last = record(0, &truth, &tracks, &joints, vec![Vec::new(); m], 0, vec![StepEvents::default(); n]);
    trace.push(&last, settings);
    on_step(&last)?;
    for step in 1..=settings.steps {
        // 1. Plan from x̂(t|t), P(t|t) and the current joints.
        let problem = Problem::new(&planning_scenario(scenario, &last))?;
        let planned = plan(policy, backend, &problem, settings, &mut policy_rng)?;
        // 2. Move the truth (eq. 10), reflected by the walls.
        move_truth(scenario, &mut truth, &mut rng);
        // 3. Move the arms.
        for (j, &c) in planned.iter().enumerate() {
            joints[j] = problem.sensor(j).candidates[c as usize].joints;
        }
        // 4. Measure (visibility by the true position).
        let detections = measure(scenario, &joints, &truth, &mut rng);
        // 5. Predict, associate, update (eq. 32, linearised at the prediction).
        let (seen, errors, events) = track(scenario, settings, &mut tracks, &joints, &detections);
        for (i, t) in tracks.iter().enumerate() {
            if t.mean.iter().chain(t.cov.iter().flatten()).any(|v| !v.is_finite()) {
                return Err(Error::Numerical(format!("track {i} became non-finite at step {step}")));
            }
        }
        progress.advance(1);
        last = record(step, &truth, &tracks, &joints, seen, errors, events);
        trace.push(&last, settings);
        on_step(&last)?;
    }
    trace.finish(&last, settings);
    Ok(trace)
}

/// The initial truth: each object's given `truth`, or a draw from its
/// estimate's distribution `N(x̂, P)` (four normals drawn either way).
fn initial_truth(scenario: &Scenario, rng: &mut ChaCha8Rng) -> Vec<[f64; 4]> {
    scenario
        .objects
        .iter()
        .map(|o| {
            let z: [f64; 4] = std::array::from_fn(|_| normal(rng));
            o.truth.unwrap_or_else(|| {
                let l = nalgebra::Cholesky::new(matrix4(&o.covariance)).expect("validated covariance").unpack();
                (nalgebra::Vector4::from(o.mean) + l * nalgebra::Vector4::from(z)).into()
            })
        })
        .collect()
}

/// A step's record.
fn record(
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
    }
}

/// The policy's next candidate per sensor (none: the arms stay).
fn plan(
    policy: Policy,
    backend: &dyn Backend,
    problem: &Problem,
    settings: &Settings,
    rng: &mut ChaCha8Rng,
) -> Result<Vec<u32>> {
    Ok(match policy {
        Policy::Fixed => Vec::new(),
        Policy::Random => {
            (0..problem.n_sensors()).map(|j| index(rng, problem.sensor(j).candidates.len()) as u32).collect()
        }
        Policy::Greedy => search::greedy(backend, problem, 1, &NoProgress)?.ranked[0].placement.clone(),
        Policy::Exhaustive => search::exhaustive(backend, problem, 1, &NoProgress)?.ranked[0].placement.clone(),
        Policy::Exact => {
            let deadline = settings.deadline_per_step.map_or(Ok(search::Deadline::NONE), search::Deadline::after)?;
            let outcome = search::run_until(search::Search::Exact, backend, problem, 1, deadline, &NoProgress)?;
            outcome.best.ranked[0].placement.clone()
        }
    })
}

/// One step of the truth: eq. 10 with velocity noise `q`, reflected by the walls.
fn move_truth(scenario: &Scenario, truth: &mut [[f64; 4]], rng: &mut ChaCha8Rng) {
    let f = transition(scenario.dt, scenario.motion.damping);
    let q = scenario.motion.velocity_noise;
    for t in truth.iter_mut() {
        let w = [normal(rng) * q, normal(rng) * q];
        let mut x: [f64; 4] = (f * nalgebra::Vector4::from(*t)).into();
        x[2] += w[0];
        x[3] += w[1];
        reflect_state(&mut x, None, &scenario.walls);
        *t = x;
    }
}

/// Each sensor's detections `(z, true object)`, sorted by value (the tracker
/// sees them unlabelled); a noise draw for every sensor–object pair, seen or not.
fn measure(
    scenario: &Scenario,
    joints: &[[f64; 3]],
    truth: &[[f64; 4]],
    rng: &mut ChaCha8Rng,
) -> Vec<Vec<(f64, usize)>> {
    let mut detections: Vec<Vec<(f64, usize)>> = vec![Vec::new(); scenario.sensors.len()];
    for (j, sensor) in scenario.sensors.iter().enumerate() {
        let pose = camera_pose(sensor, joints[j]);
        for (i, t) in truth.iter().enumerate() {
            let v = normal(rng);
            if let Some(o) = observe(&sensor.camera, &pose, [t[0], t[1]]) {
                detections[j].push((o.h + o.variance.sqrt() * v, i));
            }
        }
        detections[j].sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    detections
}

/// The tracker's step: predict every track, then per sensor associate its
/// detections (eq. 13, gated) and update (eq. 32, linearised at the
/// prediction). Returns each sensor's seen objects, the association errors
/// and what happened to each object's detections.
///
/// Everything is taken at the prediction `x̂(t|t−1)`, `P(t|t−1)`: every
/// sensor's association sees `h(x̂(t|t−1))` and `S = H P(t|t−1) Hᵀ + R`, as
/// eq. 13–14 and the planner's `D_j` do, and every scalar update is
/// linearised there, so the sequence of them is exactly the fused eq. 32
/// whatever the sensor order. (Linearising a later sensor at the mean an
/// earlier one had already moved, while the update's innovation still
/// counted the move from the prediction, took that move twice.)
fn track(
    scenario: &Scenario,
    settings: &Settings,
    tracks: &mut [Track],
    joints: &[[f64; 3]],
    detections: &[Vec<(f64, usize)>],
) -> (Vec<Vec<usize>>, usize, Vec<StepEvents>) {
    let mut events = vec![StepEvents::default(); tracks.len()];
    for t in tracks.iter_mut() {
        t.predict(scenario.dt, &scenario.motion, &scenario.walls);
    }
    let prediction: Vec<Track> = tracks.to_vec();
    let mut errors = 0;
    let mut seen = vec![Vec::new(); scenario.sensors.len()];
    for (j, sensor) in scenario.sensors.iter().enumerate() {
        let pose = camera_pose(sensor, joints[j]);
        let lin: Vec<_> = prediction.iter().map(|t| project(&sensor.camera, &pose, [t.mean[0], t.mean[1]])).collect();
        let predicted: Vec<Option<(f64, f64)>> = lin
            .iter()
            .zip(&prediction)
            .map(|(o, t)| o.map(|o| (o.h, o.predicted_variance(&t.cov) + o.variance)))
            .collect();
        let z: Vec<f64> = detections[j].iter().map(|d| d.0).collect();
        seen[j] = detections[j].iter().map(|d| d.1).collect();
        seen[j].sort_unstable();
        for (k, a) in settings.association.associate(&z, &predicted, settings.gate).into_iter().enumerate() {
            let origin = detections[j][k].1;
            events[origin].detected();
            let Some(i) = a else {
                events[origin].gated();
                continue;
            };
            if i == origin {
                events[i].own_update();
            } else {
                errors += 1;
                events[i].confused();
                events[origin].confused();
            }
            let o = lin[i].expect("associated tracks are in front of the camera");
            tracks[i].update_scalar(z[k], o.h, o.grad, o.variance, &prediction[i].mean);
        }
    }
    (seen, errors, events)
}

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

#[cfg(test)]
mod tests {
    use super::*;

    /// A lost track's estimate far outside the walls, or racing away, still
    /// gives the planner a valid scenario; one within reach is untouched.
    #[test]
    fn planning_scenarios_bring_runaway_estimates_within_reach() {
        let base = paper();
        let n = base.objects.len();
        let mut record = StepRecord {
            step: 1,
            truth: base.objects.iter().map(|o| o.mean).collect(),
            estimate: base.objects.iter().map(|o| o.mean).collect(),
            covariance: base.objects.iter().map(|o| o.covariance).collect(),
            d: 0.0,
            joints: base.sensors.iter().map(|s| s.joints).collect(),
            seen: vec![Vec::new(); base.sensors.len()],
            association_errors: 0,
            events: Vec::new(),
        };
        assert_eq!(planning_scenario(&base, &record).objects[0].mean, base.objects[0].mean);
        for runaway in [[2.156, 0.5, 0.0, 0.0], [-7.0, 30.0, 1e6, -1e6], [0.5, 0.5, 1e9, 0.0], [1.9, -0.9, 40.0, -40.0]]
        {
            record.estimate[n - 1] = runaway;
            let s = planning_scenario(&base, &record);
            s.validate().unwrap_or_else(|e| panic!("{runaway:?}: {e}"));
            Problem::new(&s).unwrap_or_else(|e| panic!("{runaway:?}: {e}"));
        }
    }
    use crate::backend::cpu::Cpu;
    use nalgebra::Vector4;

    fn paper() -> Scenario {
        Scenario::from_json(crate::bench::PAPER_SCENARIO).unwrap()
    }

    #[test]
    fn same_seed_same_run_and_policies_share_the_truth() {
        let s = paper();
        let st = Settings { steps: 15, ..Settings::default() };
        let a = run(&s, Policy::Greedy, 0, 42, &st, &Cpu::default(), &NoProgress).unwrap();
        let b = run(&s, Policy::Greedy, 0, 42, &st, &Cpu::default(), &NoProgress).unwrap();
        assert_eq!(to_csv(std::slice::from_ref(&a), 2, 2), to_csv(&[b], 2, 2));
        let f = run(&s, Policy::Fixed, 0, 42, &st, &Cpu::default(), &NoProgress).unwrap();
        let r = run(&s, Policy::Random, 0, 42, &st, &Cpu::default(), &NoProgress).unwrap();
        for k in 0..=15 {
            assert_eq!(a.steps[k].truth, f.steps[k].truth);
            assert_eq!(a.steps[k].truth, r.steps[k].truth);
        }
        assert!(f.steps.iter().all(|st| st.joints == f.steps[0].joints));
        let c = run(&s, Policy::Greedy, 1, 42, &st, &Cpu::default(), &NoProgress).unwrap();
        assert_ne!(a.steps[15].truth, c.steps[15].truth, "runs use different streams");
    }

    #[test]
    fn truth_stays_inside_the_walls() {
        let mut s = paper();
        for o in &mut s.objects {
            o.truth = Some([0.95, 0.05, 3.0, -3.0]); // fast, heading out of the box
        }
        let r =
            run(&s, Policy::Fixed, 0, 7, &Settings { steps: 50, ..Settings::default() }, &Cpu::default(), &NoProgress)
                .unwrap();
        for st in &r.steps {
            for t in &st.truth {
                assert!((0.0..=1.0).contains(&t[0]) && (0.0..=1.0).contains(&t[1]), "{t:?}");
            }
        }
    }

    #[test]
    fn objects_never_seen_keep_finite_estimates() {
        let mut s = paper();
        for sensor in &mut s.sensors {
            sensor.camera.min_depth = 100.0; // nothing is ever far enough in front
        }
        let r = run(
            &s,
            Policy::Greedy,
            0,
            3,
            &Settings { steps: 120, ..Settings::default() },
            &Cpu::default(),
            &NoProgress,
        )
        .unwrap();
        assert!(r.steps.iter().all(|st| st.seen.iter().all(|v| v.is_empty())));
        assert!(r.steps.iter().all(|st| st.d.is_finite() && st.estimate.iter().flatten().all(|v| v.is_finite())));
    }

    /// One tracker step with two cameras is the fused update of eq. 32 at the
    /// prediction, computed here independently in information form
    /// (`J = P⁻¹ + Σ Hᵀ H / R`, `x = x̂ + J⁻¹ Σ Hᵀ (z − h(x̂)) / R`) with each
    /// `H` by central differences of the camera's `h`, whatever the sensor order.
    #[test]
    fn a_two_camera_step_is_the_fused_update_of_eq_32_at_the_prediction() {
        let mut s = paper();
        s.objects.truncate(1);
        s.objects[0].covariance =
            [[0.01, 0.002, 0.0, 0.0], [0.002, 0.008, 0.0, 0.0], [0.0, 0.0, 0.05, 0.0], [0.0, 0.0, 0.0, 0.05]];
        let joints: Vec<[f64; 3]> = s.sensors.iter().map(|x| x.joints).collect();
        let start = Track { mean: s.objects[0].mean, cov: s.objects[0].covariance };
        let mut pred = start;
        pred.predict(s.dt, &s.motion, &s.walls);
        let truth = [pred.mean[0] + 0.03, pred.mean[1] - 0.04];
        let h_at = |j: usize, o: [f64; 2]| {
            project(&s.sensors[j].camera, &camera_pose(&s.sensors[j], joints[j]), o).expect("in front").h
        };
        let detections: Vec<Vec<(f64, usize)>> = (0..2).map(|j| vec![(h_at(j, truth), 0)]).collect();
        let p0 = matrix4(&pred.cov);
        let mut info = p0.try_inverse().unwrap();
        let mut b = Vector4::zeros();
        for j in 0..2 {
            let x = [pred.mean[0], pred.mean[1]];
            let e = 1e-6;
            let gx = (h_at(j, [x[0] + e, x[1]]) - h_at(j, [x[0] - e, x[1]])) / (2.0 * e);
            let gy = (h_at(j, [x[0], x[1] + e]) - h_at(j, [x[0], x[1] - e])) / (2.0 * e);
            let hv = Vector4::new(gx, gy, 0.0, 0.0);
            let sigma = s.sensors[j].camera.c1 + s.sensors[j].camera.c2 * h_at(j, x).powi(2);
            let r = sigma * sigma;
            info += hv * hv.transpose() / r;
            b += hv * (detections[j][0].0 - h_at(j, x)) / r;
        }
        let cov = info.try_inverse().unwrap();
        let mean = Vector4::from(pred.mean) + cov * b;
        for order in [[0, 1], [1, 0]] {
            let mut o = s.clone();
            o.sensors = order.iter().map(|&j| s.sensors[j].clone()).collect();
            let det: Vec<_> = order.iter().map(|&j| detections[j].clone()).collect();
            let jt: Vec<_> = order.iter().map(|&j| joints[j]).collect();
            let mut tracks = vec![start];
            let (seen, errors, _) = track(&o, &Settings::default(), &mut tracks, &jt, &det);
            assert_eq!((seen, errors), (vec![vec![0], vec![0]], 0));
            for r in 0..4 {
                assert!(
                    (tracks[0].mean[r] - mean[r]).abs() < 1e-8,
                    "order {order:?}: x[{r}] {} against {}",
                    tracks[0].mean[r],
                    mean[r]
                );
                for c in 0..4 {
                    let scale = cov[(r, r)].abs().max(cov[(c, c)].abs());
                    assert!((tracks[0].cov[r][c] - cov[(r, c)]).abs() < 1e-7 * scale, "order {order:?}: P[{r}][{c}]");
                }
            }
        }
    }
}
