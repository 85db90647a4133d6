//! The scenario file (SPEC 1.6, JSON version 1): objects with their current
//! estimates, sensors on arms, the candidate grid and the score settings.
//!
//! [`Scenario::from_json`] parses and validates; every rejected value is an
//! [`Error`] naming its field path. Unknown fields are rejected so that a typo
//! never silently falls back to a default.

use crate::error::{Error, Result};
use crate::scenario::validate::{covariance, finite, finite_all, non_negative, parse_json, positive};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The most candidates one sensor may have (`(2K+1)^3` before joint limits).
/// Far above the paper's 729; it bounds the candidate tables to a few hundred MiB.
pub const MAX_CANDIDATES_PER_SENSOR: u64 = 1 << 22;

/// A tracking scenario, SPEC 1.6.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Format version; must be 1.
    pub version: u32,
    /// Time step Δt of eq. 33.
    pub dt: f64,
    /// `[xmin, ymin, xmax, ymax]` of the box the objects bounce in.
    pub walls: [f64; 4],
    /// Motion model of every object.
    pub motion: Motion,
    /// The tracked objects (N ≥ 1).
    pub objects: Vec<Object>,
    /// The movable sensors (M ≥ 1).
    pub sensors: Vec<Sensor>,
    /// Discretisation of the next step's joint motion (SPEC 1.3).
    pub candidates: CandidateGrid,
    /// Score settings (SPEC 1.4); defaults as in the SPEC.
    #[serde(default)]
    pub score: ScoreConfig,
    /// Objects the tracker has lost, each as a search density
    /// (docs/design/reacquisition.md); none by default.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub search: Vec<SearchTarget>,
}

/// The most points one search density may have.
pub const MAX_SEARCH_POINTS: usize = 1 << 14;
/// The most search targets a scenario may have.
pub const MAX_SEARCH_TARGETS: usize = 64;

/// A lost object's position density as weighted points
/// (docs/design/reacquisition.md): the planner scores the probability mass its
/// cameras would see.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SearchTarget {
    /// `[x, y, w]` per point: a position and its probability `w ≥ 0`, the
    /// weights summing to at most 1.
    pub points: Vec<[f64; 3]>,
}

/// Damped constant-velocity motion (eq. 33).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Motion {
    /// Velocity damping `a` (paper: 0.98).
    pub damping: f64,
    /// Standard deviation `q` of the velocity process noise, `Q = q² I₂`.
    pub velocity_noise: f64,
}

/// One object: its current estimate `x̂(t|t)`, `P(t|t)` and optionally its true state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Object {
    /// `x̂(t|t) = [x, y, vx, vy]`.
    pub mean: [f64; 4],
    /// `P(t|t)`, symmetric positive definite.
    pub covariance: [[f64; 4]; 4],
    /// True state, for simulation only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub truth: Option<[f64; 4]>,
}

/// A camera on the tip of a planar 3-joint arm (SPEC 1.2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sensor {
    /// Arm base position `b`.
    pub base: [f64; 2],
    /// Base heading `β`.
    pub base_heading: f64,
    /// Link lengths `l1, l2, l3` (> 0).
    pub links: [f64; 3],
    /// Current joint angles `q`.
    pub joints: [f64; 3],
    /// Optional inclusive `[lo, hi]` interval per joint.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub joint_limits: Option<[[f64; 2]; 3]>,
    /// The camera at the tip.
    pub camera: Camera,
}

/// The 1-D hand-eye camera of eq. 34.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Camera {
    /// Focal length `f` (> 0).
    pub focal_length: f64,
    /// Noise constant `C1` (> 0): `σ = C1 + C2 h²`.
    pub c1: f64,
    /// Noise constant `C2` (≥ 0).
    pub c2: f64,
    /// Visible iff `|h| ≤ half_width` (> 0).
    pub half_width: f64,
    /// Visible iff depth `η > min_depth` (> 0).
    pub min_depth: f64,
}

/// Candidate joint motions: each joint moves by `k · pitch`, `|k| ≤ max_pitches`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CandidateGrid {
    /// Pitch in degrees (paper: 5).
    pub pitch_deg: f64,
    /// Maximum pitches per joint and step (paper: 4).
    pub max_pitches: u32,
}

/// Which form of eq. 20 to maximise.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum ScoreForm {
    /// `I = E_all + λ E_a` (eq. 20, as in the paper).
    Paper,
    /// `I = ln E_all + λ E_a` (scale-free variant, not in the paper).
    Log,
    /// `I = ln E_all` over the association-safe candidates only (SPEC 1.7,
    /// the rule of paper II-C's last paragraph); λ is ignored.
    Constrained,
}

/// Whether a camera surely sees what is in its field of view (SPEC 1.8).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum Detection {
    /// The paper: an object visible at its predicted mean is observed.
    Certain,
    /// Each camera's information is weighted by the probability that the
    /// object lies in its field of view under `N(o, P_pp)` (SPEC 1.8).
    Probabilistic,
    /// SPEC 1.8's weighting computed in the bearing rather than the image
    /// coordinate, which stays valid far outside the field of view
    /// ([`crate::model::camera::expected_bearing`]; beyond the SPEC).
    Bearing,
}

/// Which variance normalises the association distance (eq. 14–15).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AssociationNoise {
    /// `S = H P Hᵀ + R`, the innovation variance (default).
    Innovation,
    /// `S = H P Hᵀ`, eq. 14 as printed.
    Prediction,
}

/// Score settings (SPEC 1.4).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ScoreConfig {
    /// Form of eq. 20.
    pub form: ScoreForm,
    /// Weight λ of the association term (≥ 0).
    pub lambda: f64,
    /// The "small positive value" of eq. 16 and the floor of `D_j` (> 0).
    pub d_floor: f64,
    /// Variance used in the association distance.
    pub association_noise: AssociationNoise,
    /// The constrained form's safety threshold on `D_j` (SPEC 1.7, > 0):
    /// a candidate is association-safe when `D_j ≥ d_safe`.
    pub d_safe: f64,
    /// Certain or probabilistic detection (SPEC 1.8).
    pub detection: Detection,
    /// Weight `μ ≥ 0` of the search term (docs/design/reacquisition.md): the score
    /// gains `μ` per expected detection of a lost object.
    pub search_weight: f64,
}

/// The default search weight `μ` (docs/design/reacquisition.md).
pub const DEFAULT_SEARCH_WEIGHT: f64 = 4.0;

/// The default `d_safe` of SPEC 1.7: `2 · χ²₁(0.99)`, at which two
/// predicted measurements' 99 % intervals are disjoint when their variances
/// are equal.
pub const DEFAULT_D_SAFE: f64 = 13.27;

impl ScoreConfig {
    /// Every setting within its domain (SPEC 1.4, 1.7; the search weight of
    /// docs/design/reacquisition.md), or an error naming `score.<field>`.
    pub fn validate(&self) -> Result<()> {
        non_negative("score.lambda", self.lambda)?;
        positive("score.d_floor", self.d_floor)?;
        // λ E_a with E_a ≥ −M / d_floor stays finite (and far from overflow).
        if self.d_floor < 1e-100 {
            return Err(Error::invalid("score.d_floor", format!("must be at least 1e-100, got {:e}", self.d_floor)));
        }
        positive("score.d_safe", self.d_safe)?;
        if self.lambda > 1e100 {
            return Err(Error::invalid("score.lambda", format!("must be at most 1e100, got {:e}", self.lambda)));
        }
        non_negative("score.search_weight", self.search_weight)?;
        if self.search_weight > 1e100 {
            return Err(Error::invalid(
                "score.search_weight",
                format!("must be at most 1e100, got {:e}", self.search_weight),
            ));
        }
        Ok(())
    }

    /// The weight of `E_a` in the maximised score: λ, or 0 in the constrained
    /// form, whose `E_a` is reported for information only (SPEC 1.7).
    #[inline]
    pub fn assoc_weight(&self) -> f64 {
        if self.form == ScoreForm::Constrained { 0.0 } else { self.lambda }
    }

    /// Whether the maximised score is `ln E_all + …` (log and constrained)
    /// rather than the paper's `E_all + …`.
    #[inline]
    pub fn log_space(&self) -> bool {
        self.form != ScoreForm::Paper
    }
}

impl Default for ScoreConfig {
    fn default() -> Self {
        ScoreConfig {
            form: ScoreForm::Paper,
            lambda: 1.0,
            d_floor: 1e-3,
            association_noise: AssociationNoise::Innovation,
            d_safe: DEFAULT_D_SAFE,
            detection: Detection::Certain,
            search_weight: DEFAULT_SEARCH_WEIGHT,
        }
    }
}

impl Scenario {
    /// Parses and validates a scenario from JSON text.
    ///
    /// ```
    /// let text = std::fs::read_to_string("scenarios/paper_tracking.json").unwrap();
    /// let scenario = activesense::Scenario::from_json(&text).unwrap();
    /// assert_eq!(scenario.sensors.len(), 2);
    ///
    /// let bad = text.replacen("\"dt\": 0.05", "\"dt\": -1", 1);
    /// let err = activesense::Scenario::from_json(&bad).unwrap_err();
    /// assert_eq!(err.to_string(), "dt: must be positive, got -1");
    /// ```
    pub fn from_json(text: &str) -> Result<Scenario> {
        let scenario: Scenario = parse_json(text, "")?;
        scenario.validate()?;
        Ok(scenario)
    }

    /// Reads, parses and validates a scenario file.
    pub fn load(path: impl AsRef<Path>) -> Result<Scenario> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| Error::Io { path: path.to_path_buf(), source })?;
        Scenario::from_json(&text)
    }

    /// The scenario as pretty JSON (round-trips through [`Scenario::from_json`]).
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a scenario always serialises")
    }

    /// SPEC 1.1 mirrors a position at most once per axis and step, which
    /// brings it back inside only from within one box width of the walls. So
    /// a state's position, and where one step of its velocity takes it, must
    /// lie within one box width outside the walls (an object 50 outside a
    /// unit box would jump 50 → −48 → 48 and never return).
    fn within_reach(&self, field: &str, state: &[f64; 4]) -> Result<()> {
        for axis in 0..2 {
            let (lo, hi) = (self.walls[axis], self.walls[axis + 2]);
            let width = hi - lo;
            let name = ["x", "y"][axis];
            let outside = |v: f64| v < lo - width || v > hi + width;
            if outside(state[axis]) {
                return Err(Error::invalid(
                    field,
                    format!(
                        "{name} = {} lies more than one box width ({width}) outside the walls [{lo}, {hi}]; \
                         one reflection per step cannot bring it back",
                        state[axis]
                    ),
                ));
            }
            let next = state[axis] + self.dt * state[axis + 2];
            if outside(next) {
                return Err(Error::invalid(
                    field,
                    format!(
                        "the velocity v{name} = {} carries {name} to {next} in one step (dt = {}), more than one box \
                         width ({width}) outside the walls [{lo}, {hi}]",
                        state[axis + 2],
                        self.dt
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Checks every value against its domain (SPEC 1.6).
    pub fn validate(&self) -> Result<()> {
        if self.version != 1 {
            return Err(Error::invalid("version", format!("unsupported version {}, expected 1", self.version)));
        }
        positive("dt", self.dt)?;
        finite_all("walls", &self.walls)?;
        let [xmin, ymin, xmax, ymax] = self.walls;
        if xmin >= xmax || ymin >= ymax {
            return Err(Error::invalid("walls", "need xmin < xmax and ymin < ymax"));
        }
        finite("motion.damping", self.motion.damping)?;
        non_negative("motion.velocity_noise", self.motion.velocity_noise)?;
        // Beyond these the prediction's F P Fᵀ + G Q Gᵀ overflows, and the
        // failure would surface as an object's covariance.
        if !(0.0..=1.0).contains(&self.motion.damping) {
            return Err(Error::invalid(
                "motion.damping",
                format!("must be in [0, 1] (the paper's a = 0.98), got {}", self.motion.damping),
            ));
        }
        if self.dt > 1e6 {
            return Err(Error::invalid("dt", format!("must be at most 1e6, got {}", self.dt)));
        }
        if self.motion.velocity_noise > 1e6 {
            return Err(Error::invalid(
                "motion.velocity_noise",
                format!("must be at most 1e6, got {}", self.motion.velocity_noise),
            ));
        }
        self.validate_objects()?;
        if self.sensors.is_empty() {
            return Err(Error::invalid("sensors", "at least one sensor is required"));
        }
        positive("candidates.pitch_deg", self.candidates.pitch_deg)?;
        let per_axis = 2 * self.candidates.max_pitches as u64 + 1;
        if per_axis.saturating_pow(3) > MAX_CANDIDATES_PER_SENSOR {
            return Err(Error::invalid(
                "candidates.max_pitches",
                format!(
                    "{} gives {} candidates per sensor, more than the supported {}",
                    self.candidates.max_pitches,
                    per_axis.saturating_pow(3),
                    MAX_CANDIDATES_PER_SENSOR
                ),
            ));
        }
        for (j, s) in self.sensors.iter().enumerate() {
            let p = format!("sensors[{j}]");
            finite_all(&format!("{p}.base"), &s.base)?;
            finite(&format!("{p}.base_heading"), s.base_heading)?;
            for (k, &l) in s.links.iter().enumerate() {
                positive(&format!("{p}.links[{k}]"), l)?;
            }
            finite_all(&format!("{p}.joints"), &s.joints)?;
            if let Some(limits) = &s.joint_limits {
                for (k, lim) in limits.iter().enumerate() {
                    finite_all(&format!("{p}.joint_limits[{k}]"), lim)?;
                    if lim[0] > lim[1] {
                        return Err(Error::invalid(format!("{p}.joint_limits[{k}]"), "lower limit above upper limit"));
                    }
                }
            }
            let c = &s.camera;
            positive(&format!("{p}.camera.focal_length"), c.focal_length)?;
            positive(&format!("{p}.camera.c1"), c.c1)?;
            non_negative(&format!("{p}.camera.c2"), c.c2)?;
            positive(&format!("{p}.camera.half_width"), c.half_width)?;
            positive(&format!("{p}.camera.min_depth"), c.min_depth)?;
            self.validate_candidates(j)?;
        }
        self.score.validate()?;
        self.validate_search()
    }

    /// The objects: at least one, each estimate finite and within reach of
    /// the walls, each covariance symmetric positive definite.
    fn validate_objects(&self) -> Result<()> {
        if self.objects.is_empty() {
            return Err(Error::invalid("objects", "at least one object is required"));
        }
        for (i, o) in self.objects.iter().enumerate() {
            finite_all(&format!("objects[{i}].mean"), &o.mean)?;
            self.within_reach(&format!("objects[{i}].mean"), &o.mean)?;
            covariance(&format!("objects[{i}].covariance"), &o.covariance)?;
            if let Some(t) = &o.truth {
                finite_all(&format!("objects[{i}].truth"), t)?;
                self.within_reach(&format!("objects[{i}].truth"), t)?;
            }
        }
        Ok(())
    }

    /// Sensor `j` keeps a candidate within its joint limits: its current
    /// joints (candidate `k = 0`) lie within them, or some other does.
    fn validate_candidates(&self, j: usize) -> Result<()> {
        let s = &self.sensors[j];
        let inside =
            s.joint_limits.is_none_or(|lim| (0..3).all(|k| lim[k][0] <= s.joints[k] && s.joints[k] <= lim[k][1]));
        if !inside && candidate_joints(s, &self.candidates).is_empty() {
            return Err(Error::invalid(
                format!("sensors[{j}].joint_limits"),
                "no candidate joint vector lies within the limits",
            ));
        }
        Ok(())
    }

    /// What a closed loop changes between steps, checked as
    /// [`Scenario::validate`] checks it: the objects, the joints and the
    /// search targets. The rest must already be valid
    /// ([`crate::Problem::replan`] checks that it is unchanged).
    pub fn validate_state(&self) -> Result<()> {
        self.validate_objects()?;
        for (j, s) in self.sensors.iter().enumerate() {
            finite_all(&format!("sensors[{j}].joints"), &s.joints)?;
            self.validate_candidates(j)?;
        }
        self.validate_search()
    }

    /// Whether `other` differs from this scenario at most in what a closed
    /// loop changes: the objects, the joints and the search targets.
    pub fn same_setup(&self, other: &Scenario) -> bool {
        let fixed = |s: &Scenario| (s.version, s.dt, s.walls, s.motion, s.candidates, s.score);
        fixed(self) == fixed(other)
            && self.sensors.len() == other.sensors.len()
            && self.sensors.iter().zip(&other.sensors).all(|(a, b)| Sensor { joints: b.joints, ..a.clone() } == *b)
    }

    /// The search densities: at most [`MAX_SEARCH_TARGETS`] of at most
    /// [`MAX_SEARCH_POINTS`] finite points each, weights `≥ 0` summing to at
    /// most 1 (a probability; `1 + 1e-9` allows for rounding).
    fn validate_search(&self) -> Result<()> {
        if self.search.len() > MAX_SEARCH_TARGETS {
            return Err(Error::invalid(
                "search",
                format!("{} search targets, more than the {MAX_SEARCH_TARGETS} supported", self.search.len()),
            ));
        }
        for (l, target) in self.search.iter().enumerate() {
            let field = format!("search[{l}].points");
            if target.points.len() > MAX_SEARCH_POINTS {
                return Err(Error::invalid(
                    field,
                    format!("{} points, more than the {MAX_SEARCH_POINTS} supported", target.points.len()),
                ));
            }
            let mut mass = 0.0;
            for (k, p) in target.points.iter().enumerate() {
                finite_all(&format!("{field}[{k}]"), p)?;
                non_negative(&format!("{field}[{k}][2]"), p[2])?;
                mass += p[2];
            }
            if mass > 1.0 + 1e-9 {
                return Err(Error::invalid(field, format!("the weights sum to {mass}, more than 1")));
            }
        }
        Ok(())
    }
}

/// One candidate of a sensor: pitch counts `k` per joint and the joint angles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// `k1, k2, k3 ∈ [−K, K]`.
    pub steps: [i32; 3],
    /// `q + k · pitch`.
    pub joints: [f64; 3],
}

/// All candidates of `sensor` in index order (SPEC 1.3): lexicographic in
/// `(k1, k2, k3)`, joint 1 slowest, with those outside `joint_limits`
/// (inclusive) dropped.
///
/// ```
/// use activesense::{model::arm::candidate_joints, Scenario};
/// let s = Scenario::load("scenarios/paper_tracking.json").unwrap();
/// let c = candidate_joints(&s.sensors[0], &s.candidates);
/// assert_eq!(c.len(), 729);
/// assert_eq!(c[0].steps, [-4, -4, -4]);
/// assert_eq!(c[1].steps, [-4, -4, -3]);
/// ```
pub fn candidate_joints(sensor: &Sensor, grid: &CandidateGrid) -> Vec<Candidate> {
    let kmax = grid.max_pitches as i32;
    let pitch = grid.pitch_deg.to_radians();
    let mut out = Vec::with_capacity(((2 * kmax + 1) as usize).pow(3));
    for k1 in -kmax..=kmax {
        for k2 in -kmax..=kmax {
            for k3 in -kmax..=kmax {
                let steps = [k1, k2, k3];
                let joints = [0, 1, 2].map(|j| sensor.joints[j] + steps[j] as f64 * pitch);
                let inside = match &sensor.joint_limits {
                    None => true,
                    Some(lim) => (0..3).all(|j| lim[j][0] <= joints[j] && joints[j] <= lim[j][1]),
                };
                if inside {
                    out.push(Candidate { steps, joints });
                }
            }
        }
    }
    out
}
