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

//!
//! * [`world`] — the truth simulator: object motion and measurements;
//! * [`closed_loop`] — plan, move, measure, track, step after step;
//! * [`trace`] — what a run keeps of its steps, and what that costs in memory;
//! * [`metrics`] — coverage, GOSPA, identity switches and object losses;
//! * [`identity`] — MOTA and IDF1 as py-motmetrics computes them;
//! * [`report`] — the summary of many runs and the trajectory CSV.

pub mod closed_loop;
pub mod identity;
pub mod metrics;
pub mod report;
pub mod trace;
pub mod world;

pub use crate::tracking::reacquire::Reacquire;
pub use crate::tracking::tracker::Association;
pub use closed_loop::{plan_scenario, planning_scenario, run, run_streamed};
pub use report::{PolicySummary, csv_header, csv_line, summarise, to_csv};
pub use trace::{Run, RunTrace, StepRecord, step_record_bytes, trace_bytes_per_step};

use crate::error::{Error, Result};
use crate::tracking::tracker::GATE_CHI2_99;
use serde::Serialize;
use std::str::FromStr;

/// How the cameras move.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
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
    /// Greedy placement search on the *true* state with the tracker's
    /// covariances: no real system has it; it shows what planning could
    /// reach (a ceiling for greedy).
    Truth,
}

impl Policy {
    /// The policies of `--policy all` (Fig. 2), in report order.
    pub const ALL: [Policy; 4] = [Policy::Fixed, Policy::Random, Policy::Greedy, Policy::Exhaustive];
    /// Every policy, in report order.
    pub const EVERY: [Policy; 6] =
        [Policy::Fixed, Policy::Random, Policy::Greedy, Policy::Exhaustive, Policy::Exact, Policy::Truth];

    /// The lowercase name.
    pub fn name(self) -> &'static str {
        match self {
            Policy::Fixed => "fixed",
            Policy::Random => "random",
            Policy::Greedy => "greedy",
            Policy::Exhaustive => "exhaustive",
            Policy::Exact => "exact",
            Policy::Truth => "truth",
        }
    }
}

impl FromStr for Policy {
    type Err = Error;
    fn from_str(s: &str) -> Result<Policy> {
        Policy::EVERY.into_iter().find(|p| p.name() == s).ok_or_else(|| {
            Error::invalid(
                "policy",
                format!("unknown policy {s:?}; expected fixed, random, greedy, exhaustive, exact or truth"),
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
    /// The tracker's loss test and search for lost tracks (on by default).
    pub reacquire: Reacquire,
    /// Coverage radius `r` (> 0): an object is covered when an estimate lies
    /// within it (default 0.05).
    pub coverage_radius: f64,
    /// GOSPA's cutoff `c` (> 0, default 0.1).
    pub gospa_cutoff: f64,
}

/// The largest GOSPA cutoff [`Settings::validate`] accepts.
pub const MAX_GOSPA_CUTOFF: f64 = 1e100;

impl Settings {
    /// Checks the settings' domains; the error names the setting.
    pub fn validate(&self) -> Result<()> {
        let positive = |field: &str, v: f64| {
            if v > 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err(Error::invalid(field, format!("must be positive and finite, got {v}")))
            }
        };
        positive("coverage_radius", self.coverage_radius)?;
        positive("gospa_cutoff", self.gospa_cutoff)?;
        // GOSPA adds `c²/2` per missed or false track and `min(d, c)²` per
        // pair, over every object and step: a cutoff past 10¹⁰⁰ (the walls
        // are 1 across) would overflow those sums.
        if self.gospa_cutoff > MAX_GOSPA_CUTOFF {
            return Err(Error::invalid(
                "gospa_cutoff",
                format!("must be at most {MAX_GOSPA_CUTOFF:e} (GOSPA sums its square), got {:e}", self.gospa_cutoff),
            ));
        }
        positive("lost_distance", self.lost_distance)?;
        // An infinite gate would admit every pair: the association's costs
        // (the gate per unmatched detection, JPDA's clusters) need it finite.
        if !(self.gate > 0.0 && self.gate.is_finite()) {
            return Err(Error::invalid("gate", format!("must be positive and finite, got {}", self.gate)));
        }
        if self.reacquire.miss_steps == 0 {
            return Err(Error::invalid("miss_steps", "must be at least 1 (steps without a detection before a loss)"));
        }
        if !(1..=100).contains(&self.reacquire.grid) {
            return Err(Error::invalid(
                "grid",
                format!("must be 1 to 100 cells per side, got {}", self.reacquire.grid),
            ));
        }
        Ok(())
    }
}

impl Default for Settings {
    fn default() -> Settings {
        Settings {
            steps: 200,
            gate: GATE_CHI2_99,
            lost_distance: 0.1,
            deadline_per_step: None,
            association: Association::default(),
            reacquire: Reacquire::default(),
            coverage_radius: 0.05,
            gospa_cutoff: 0.1,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::closed_loop::*;

    use super::*;
    use crate::model::arm::camera_pose;
    use crate::model::camera::project;
    use crate::model::motion::matrix4;
    use crate::progress::NoProgress;
    use crate::scenario::Scenario;
    use crate::tracking::problem::Problem;
    use crate::tracking::tracker::{Association, Track};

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
            lost: vec![false; n],
            changes: Default::default(),
            metrics: Default::default(),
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
            // A certain detection per camera: the hard rules' update (JPDA's
            // hedges against a miss, the test below).
            let settings = Settings { association: Association::Global, ..Settings::default() };
            let (seen, errors, _) = track(&o, &settings, &mut tracks, &jt, &det);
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

    /// Two tracks predicted on one spot, each camera seeing two detections
    /// beside it (4 and 8 thousandths either side in x): the hard rule gives
    /// each track one detection and the tracks split; JPDA moves both to the
    /// same hedged point, between the prediction and the farther detection
    /// (the pairings are equally likely), with a covariance between the
    /// prediction's and the hard update's (the spread of the innovations
    /// kept). `truth` gives each track its own.
    #[test]
    fn jpda_hedges_where_two_tracks_overlap_and_truth_takes_the_origins() {
        let s = paper();
        let joints: Vec<[f64; 3]> = s.sensors.iter().map(|x| x.joints).collect();
        let start = Track { mean: [0.5, 0.5, 0.0, 0.0], cov: s.objects[0].covariance };
        let mut pred = start;
        pred.predict(s.dt, &s.motion, &s.walls);
        let h =
            |j: usize, o: [f64; 2]| project(&s.sensors[j].camera, &camera_pose(&s.sensors[j], joints[j]), o).unwrap().h;
        let (a, b) = ([pred.mean[0] - 0.004, pred.mean[1]], [pred.mean[0] + 0.008, pred.mean[1]]);
        let detections: Vec<Vec<(f64, usize)>> = (0..2).map(|j| vec![(h(j, a), 0), (h(j, b), 1)]).collect();
        let step = |rule: Association| {
            let mut tracks = vec![start, start];
            let settings = Settings { association: rule, ..Settings::default() };
            track(&s, &settings, &mut tracks, &joints, &detections);
            tracks
        };
        let hedged = step(Association::Jpda);
        assert_eq!(hedged[0].mean, hedged[1].mean, "same prediction, same data: same estimate");
        let moved = hedged[0].mean[0] - pred.mean[0];
        assert!(moved > 0.0 && moved < 0.008, "towards the detections' middle, onto neither: {moved}");
        let hard = step(Association::Global);
        let split = (hard[0].mean[0] - hard[1].mean[0]).abs();
        assert!(split > 0.006, "the hard rule splits the tracks: {split}");
        let var = |t: &Track| t.cov[0][0];
        assert!(var(&hard[0]) < var(&hedged[0]) && var(&hedged[0]) < var(&pred), "{:?}", hedged[0].cov);
        let own = step(Association::Truth);
        assert!((own[0].mean[0] - a[0]).abs() < (own[0].mean[0] - b[0]).abs());
        assert!((own[1].mean[0] - b[0]).abs() < (own[1].mean[0] - a[0]).abs());
    }
}
