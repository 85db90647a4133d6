//! A scenario made ready for scoring: the predicted objects (SPEC 1.1), every
//! sensor's candidates (SPEC 1.3), and the per-(sensor, candidate) table of
//! what the camera would measure (SPEC 1.2–1.4) — "stage 1", which every
//! fast backend consumes and the GPU recomputes on the device.

use crate::error::{Error, Result};
use crate::model::arm::{Candidate, camera_pose, candidate_joints};
use crate::model::camera::{Frame, Observation, observe_expected};
use crate::model::motion::Predicted;
use crate::model::packed::cholesky2;
use crate::scenario::{Detection, Scenario, ScoreForm, Sensor};
use crate::tracking::score::{association_variance, floored_inverse, min_distance};

/// Largest `ln E_all` for which the paper form `E_all + λ E_a` stays well
/// inside the f64 range (e^700 ≈ 10^304).
pub const MAX_PAPER_LN_E_ALL: f64 = 700.0;

pub use crate::scenario::validate::MAX_WHITENED_INFORMATION;

/// The most memory the candidate tables of one problem may take (4 GiB): a
/// small file (100 objects, `max_pitches` 80) would otherwise ask for tens
/// of GB before any search starts.
pub const MAX_TABLE_BYTES: u64 = 4 << 30;

/// Bytes of the candidate tables of `objects` objects and sensors with
/// `candidates` candidates each (upper bounds before joint limits): per
/// (candidate, object) an [`ObjectEntry`] and its three structure-of-arrays
/// copies, per candidate its joints and `1/D_j`. Saturates instead of
/// overflowing.
pub fn table_bytes(objects: u64, candidates: &[u64]) -> u64 {
    let per_pair = (std::mem::size_of::<ObjectEntry>() + 3 * 8) as u64;
    // Joints, 1/D_j, D_j and the allowed index.
    let per_candidate = (std::mem::size_of::<Candidate>() + 8 + 8 + 4) as u64;
    candidates.iter().fold(0u64, |acc, &c| {
        acc.saturating_add(c.saturating_mul(objects.saturating_mul(per_pair).saturating_add(per_candidate)))
    })
}

/// Refuses a problem whose candidate tables would exceed [`MAX_TABLE_BYTES`].
pub fn check_table_bytes(objects: u64, candidates: &[u64]) -> Result<()> {
    let bytes = table_bytes(objects, candidates);
    if bytes > MAX_TABLE_BYTES {
        let most = candidates.iter().max().copied().unwrap_or(0);
        return Err(Error::invalid(
            "candidates.max_pitches",
            format!(
                "{}: lower max_pitches, add joint_limits or track fewer objects",
                table_bytes_excess(objects, candidates.len() as u64, most, bytes)
            ),
        ));
    }
    Ok(())
}

/// What the refusal of [`check_table_bytes`] says of `bytes` of tables for
/// `objects` objects and `sensors` sensors of up to `most` candidates each
/// (the caller names the field and what to change).
pub fn table_bytes_excess(objects: u64, sensors: u64, most: u64, bytes: u64) -> String {
    format!(
        "{objects} objects and {sensors} sensors with up to {most} candidates each need {:.1} GiB of candidate \
         tables, more than the {} GiB allowed",
        bytes as f64 / (1u64 << 30) as f64,
        MAX_TABLE_BYTES >> 30
    )
}

/// The stage-1 entry of one (sensor, candidate, object).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ObjectEntry {
    /// The predicted measurement, `None` when the object is invisible.
    pub obs: Option<Observation>,
    /// The information `A_ij = Hᵀ H / R` of eq. 22 in whitened form:
    /// with `P_pp = L Lᵀ` the position block of `P_i(t+1|t)` and
    /// `w = Lᵀ ∂h/∂o / √R`, the packed `w wᵀ` = `[w0², w0 w1, w1²]`.
    /// Zero when invisible. Then `det J_i = det P⁻¹ · det(I₂ + Σ_j w wᵀ)`
    /// (Sylvester's determinant identity), which the fast paths use.
    /// With probabilistic detection (SPEC 1.8) it is `p · w wᵀ`, `w` taken at
    /// the mean whenever `η > min_depth` and `R` at the clamped `h`
    /// ([`crate::model::camera::expected`]; the bearing form:
    /// [`crate::model::camera::expected_bearing`]).
    pub white: [f64; 3],
    /// `A_ij = weight · Hᵀ H` as `(∂h/∂o, weight)`: `1/R` when visible (or
    /// `p/R` at the clamped `h` under SPEC 1.8), weight 0 when the camera
    /// contributes nothing. The generic 4×4 path builds `A_ij` from it.
    pub info: ([f64; 2], f64),
}

/// One sensor's candidates and their stage-1 table.
#[derive(Debug, Clone)]
pub struct SensorTable {
    /// Candidates in index order (SPEC 1.3).
    pub candidates: Vec<Candidate>,
    /// `entries[c * N + i]`: candidate `c`, object `i`.
    pub entries: Vec<ObjectEntry>,
    /// `1/D_j` of each candidate (eq. 16, SPEC 1.4).
    pub inv_d: Vec<f64>,
    /// `D_j` of each candidate without the floor, `+∞` with fewer than two
    /// objects in view (SPEC 1.7).
    pub d_min: Vec<f64>,
    /// The packed `w wᵀ` of every candidate in structure-of-arrays order,
    /// `white_soa[(i·3 + t)·K + c]` (object `i`, component `t`), the layout
    /// of the fast inner loops.
    pub white_soa: Vec<f64>,
}

/// A validated scenario with its predictions and stage-1 tables.
#[derive(Debug, Clone)]
pub struct Problem {
    scenario: Scenario,
    objects: Vec<Predicted>,
    sensors: Vec<SensorTable>,
    /// [`Problem::ln_gain_upper_bound`] of each object.
    ln_gain_bounds: Vec<f64>,
    /// Each sensor's allowed candidates (SPEC 1.7), sorted.
    allowed: Vec<Vec<u32>>,
    /// The sensors with no association-safe candidate (constrained form).
    unsafe_sensors: Vec<usize>,
    /// Identity for backends that cache device data per problem.
    id: u64,
}

static NEXT_ID: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);

impl Problem {
    /// Validates `scenario`, predicts every object and tabulates every candidate.
    ///
    /// ```
    /// let s = activesense::Scenario::load("scenarios/paper_tracking.json").unwrap();
    /// let p = activesense::Problem::new(&s).unwrap();
    /// assert_eq!(p.candidate_counts(), vec![729, 729]);
    /// ```
    pub fn new(scenario: &Scenario) -> Result<Problem> {
        scenario.validate()?;
        let per_sensor = (2 * scenario.candidates.max_pitches as u64 + 1).saturating_pow(3);
        check_table_bytes(scenario.objects.len() as u64, &vec![per_sensor; scenario.sensors.len()])?;
        let objects = scenario
            .objects
            .iter()
            .enumerate()
            .map(|(i, o)| {
                Predicted::new(&o.mean, &o.covariance, scenario.dt, &scenario.motion, &scenario.walls).ok_or_else(
                    || {
                        Error::invalid(
                            format!("objects[{i}].covariance"),
                            "predicted covariance is not positive definite",
                        )
                    },
                )
            })
            .collect::<Result<Vec<_>>>()?;
        let whiteners = objects
            .iter()
            .enumerate()
            .map(|(i, p)| {
                cholesky2(p.cov[0][0], p.cov[0][1], p.cov[1][1]).ok_or_else(|| {
                    Error::invalid(
                        format!("objects[{i}].covariance"),
                        "predicted position covariance is not positive definite",
                    )
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let n = objects.len();
        let cfg = scenario.score;
        let sensors = sensor_tables(scenario, per_sensor, &objects, &whiteners);
        for (j, table) in sensors.iter().enumerate() {
            check_table(j, table, n)?;
        }
        let ln_gain_bounds = (0..n).map(|i| ln_gain_bound(&sensors, n, i)).collect();
        let (allowed, unsafe_sensors) = allowed_candidates(&sensors, &cfg);
        let id = NEXT_ID.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let problem =
            Problem { scenario: scenario.clone(), objects, sensors, ln_gain_bounds, allowed, unsafe_sensors, id };
        if cfg.form == ScoreForm::Paper {
            let bound = problem.ln_e_all_upper_bound();
            if bound > MAX_PAPER_LN_E_ALL {
                return Err(Error::invalid(
                    "score.form",
                    format!(
                        "the paper form needs E_all itself, which can reach e^{bound:.0} here, beyond f64; use \"log\""
                    ),
                ));
            }
        }
        Ok(problem)
    }

    /// A number unique to this problem (clones share it: they hold the same data).
    pub fn id(&self) -> u64 {
        self.id
    }

    /// The scenario this problem was built from.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// Number of objects N.
    pub fn n_objects(&self) -> usize {
        self.objects.len()
    }

    /// Number of sensors M.
    pub fn n_sensors(&self) -> usize {
        self.sensors.len()
    }

    /// The predicted objects, `x̂(t+1|t)` and `P(t+1|t)` (SPEC 1.1).
    pub fn objects(&self) -> &[Predicted] {
        &self.objects
    }

    /// Stage-1 table of sensor `j`.
    pub fn sensor(&self, j: usize) -> &SensorTable {
        &self.sensors[j]
    }

    /// The candidates sensor `j` may take, sorted: all of them, or in the
    /// constrained form its association-safe ones (`D_j(c) ≥ d_safe`), or
    /// all again when none is safe (SPEC 1.7). Every search draws from
    /// these.
    pub fn allowed(&self, j: usize) -> &[u32] {
        &self.allowed[j]
    }

    /// Whether candidate `c` of sensor `j` is allowed.
    pub fn is_allowed(&self, j: usize, c: u32) -> bool {
        self.allowed[j].binary_search(&c).is_ok()
    }

    /// Whether every candidate of `placement` (sensors `0..len`) is allowed:
    /// whether the constrained form's searches could return it (SPEC 1.7).
    /// Batch scoring scores every placement; this says which are feasible.
    pub fn allows(&self, placement: &[u32]) -> bool {
        placement.iter().enumerate().all(|(j, &c)| j < self.allowed.len() && self.is_allowed(j, c))
    }

    /// The sensors that had no association-safe candidate (constrained form;
    /// always empty in the others), SPEC 1.7.
    pub fn unsafe_sensors(&self) -> &[usize] {
        &self.unsafe_sensors
    }

    /// Candidate count of every sensor.
    pub fn candidate_counts(&self) -> Vec<usize> {
        self.sensors.iter().map(|s| s.candidates.len()).collect()
    }

    /// Stage-1 entry of (sensor `j`, candidate `c`, object `i`).
    #[inline(always)]
    pub fn entry(&self, j: usize, c: usize, i: usize) -> &ObjectEntry {
        &self.sensors[j].entries[c * self.objects.len() + i]
    }

    /// An upper bound on `ln det(I₂ + Σ_j w_ij w_ijᵀ)`, the log of the factor
    /// by which any placement can multiply object `i`'s information: by AM–GM
    /// on the eigenvalues, `det(I + W) ≤ (1 + tr W / 2)²`, and
    /// `tr W ≤ Σ_j max_c |w_ij(c)|²`.
    pub fn ln_gain_upper_bound(&self, i: usize) -> f64 {
        self.ln_gain_bounds[i]
    }

    /// An upper bound on `ln E_all` over every placement:
    /// `ln E_all ≤ min_i ln det J_i ≤ min_i (ln det P_i⁻¹ + ln gain bound_i)`.
    pub fn ln_e_all_upper_bound(&self) -> f64 {
        (0..self.n_objects())
            .map(|i| self.objects[i].ln_det_info + self.ln_gain_upper_bound(i))
            .fold(f64::INFINITY, f64::min)
    }

    /// Checks that `placement` names a valid candidate of each of the first
    /// `placement.len()` sensors (1 ≤ len ≤ M).
    pub fn check_placement(&self, placement: &[u32]) -> std::result::Result<(), String> {
        if placement.is_empty() || placement.len() > self.n_sensors() {
            return Err(format!("has {} entries, expected 1 to {}", placement.len(), self.n_sensors()));
        }
        for (j, &c) in placement.iter().enumerate() {
            let n = self.sensors[j].candidates.len();
            if c as usize >= n {
                return Err(format!("sensor {j}: candidate {c} out of range (sensor has {n})"));
            }
        }
        Ok(())
    }
}

/// See [`Problem::ln_gain_upper_bound`].
fn ln_gain_bound(sensors: &[SensorTable], n: usize, i: usize) -> f64 {
    let tr: f64 =
        sensors.iter().map(|t| t.entries.chunks(n).map(|e| e[i].white[0] + e[i].white[2]).fold(0.0, f64::max)).sum();
    2.0 * (1.0 + 0.5 * tr).ln()
}

/// Each sensor's allowed candidates and the sensors with no safe one
/// (SPEC 1.7): in the constrained form the candidates with
/// `D_j(c) ≥ d_safe`, or all of them when none is; all in the other forms.
fn allowed_candidates(sensors: &[SensorTable], cfg: &crate::scenario::ScoreConfig) -> (Vec<Vec<u32>>, Vec<usize>) {
    let mut unsafe_sensors = Vec::new();
    let allowed = sensors
        .iter()
        .enumerate()
        .map(|(j, t)| {
            let all = || (0..t.candidates.len() as u32).collect::<Vec<u32>>();
            if cfg.form != ScoreForm::Constrained {
                return all();
            }
            let safe: Vec<u32> =
                (0..t.candidates.len() as u32).filter(|&c| t.d_min[c as usize] >= cfg.d_safe).collect();
            if safe.is_empty() {
                unsafe_sensors.push(j);
                all()
            } else {
                safe
            }
        })
        .collect();
    (allowed, unsafe_sensors)
}

/// Problems with fewer (sensor, candidate, object) triples than this (an
/// upper bound before joint limits) fill their stage-1 tables on the calling
/// thread: below it the hand-off to the pool costs more than the work
/// (30–100 ns a triple).
const PARALLEL_MIN_ENTRIES: u64 = 1 << 13;

/// Every sensor's stage-1 table (`per_sensor`: each sensor's candidates
/// before joint limits, as [`check_table_bytes`] counted them). Sensors and
/// candidates are independent, so a large problem fills them in parallel,
/// each row exactly as on one thread.
fn sensor_tables(
    scenario: &Scenario,
    per_sensor: u64,
    objects: &[Predicted],
    whiteners: &[[f64; 3]],
) -> Vec<SensorTable> {
    use rayon::prelude::*;
    let entries = per_sensor.saturating_mul(scenario.sensors.len() as u64).saturating_mul(objects.len() as u64);
    let parallel = entries >= PARALLEL_MIN_ENTRIES;
    let table = |sensor: &Sensor| sensor_table(scenario, sensor, objects, whiteners, parallel);
    if parallel {
        scenario.sensors.par_iter().map(table).collect()
    } else {
        scenario.sensors.iter().map(table).collect()
    }
}

/// Stage 1 on the host for one sensor (SPEC 1.3–1.4): each candidate's
/// predicted measurement of every object, its whitened information
/// `w wᵀ` (packed, and in structure-of-arrays order) and `1/D_j`; the
/// candidates on the pool when `parallel`.
fn sensor_table(
    scenario: &Scenario,
    sensor: &Sensor,
    objects: &[Predicted],
    whiteners: &[[f64; 3]],
    parallel: bool,
) -> SensorTable {
    use rayon::prelude::*;
    let n = objects.len();
    let cfg = scenario.score;
    let candidates = candidate_joints(sensor, &scenario.candidates);
    let k = candidates.len();
    let mut entries = vec![ObjectEntry::default(); k * n];
    let mut d_min = vec![0.0; k];
    // One candidate's row of every object and its D_j (`seen`: scratch).
    let fill = |seen: &mut Vec<(f64, f64)>, (cand, (row, d)): (&Candidate, (&mut [ObjectEntry], &mut f64))| {
        let frame = Frame::new(&camera_pose(sensor, cand.joints));
        seen.clear();
        for ((obj, l), entry) in objects.iter().zip(whiteners).zip(row.iter_mut()) {
            *entry = object_entry(cfg, &sensor.camera, &frame, obj, l, seen);
        }
        *d = min_distance(seen);
    };
    let rows = n.max(1);
    if !parallel {
        let mut seen = Vec::with_capacity(n);
        candidates.iter().zip(entries.chunks_mut(rows).zip(d_min.iter_mut())).for_each(|x| fill(&mut seen, x));
    } else {
        candidates
            .par_iter()
            .zip(entries.par_chunks_mut(rows).zip(d_min.par_iter_mut()))
            .for_each_init(|| Vec::with_capacity(n), fill);
    }
    let inv_d = d_min.iter().map(|&d| floored_inverse(d, cfg.d_floor)).collect();
    let mut white_soa = vec![0.0; n * 3 * k];
    for (c, e) in entries.chunks(rows).enumerate() {
        for (i, e) in e.iter().enumerate() {
            for t in 0..3 {
                white_soa[(i * 3 + t) * k + c] = e.white[t];
            }
        }
    }
    SensorTable { candidates, entries, inv_d, d_min, white_soa }
}

/// The stage-1 entry of one object `obj` (whitener `l`, the Cholesky factor
/// of its position covariance) seen from `frame`, pushing its predicted
/// measurement and association variance (eq. 14) onto `seen` when visible.
#[inline]
fn object_entry(
    cfg: crate::scenario::ScoreConfig,
    camera: &crate::scenario::Camera,
    frame: &Frame,
    obj: &Predicted,
    l: &[f64; 3],
    seen: &mut Vec<(f64, f64)>,
) -> ObjectEntry {
    let p_pp = [obj.cov[0][0], obj.cov[0][1], obj.cov[1][1]];
    let (obs, expected) = observe_expected(cfg.detection, camera, frame, obj.position(), p_pp);
    if let Some(o) = obs {
        let var = association_variance(o.predicted_variance(&obj.cov), o.variance, cfg.association_noise);
        seen.push((o.h, var));
    }
    // What the camera contributes: (∂h/∂o, R, p), p = 1 when visible under
    // certain detection (eq. 22), SPEC 1.8 otherwise.
    let contribution = if cfg.detection == Detection::Certain {
        obs.map(|o| (o.grad, o.variance, 1.0))
    } else {
        expected.map(|e| (e.grad, e.variance, e.p))
    };
    // w = Lᵀ g / σ with L = [[l0, 0], [l1, l2]], packed w wᵀ scaled by p.
    let (white, info) = contribution.map_or(([0.0; 3], ([0.0; 2], 0.0)), |(g, var, p)| {
        let s = 1.0 / var.sqrt();
        let w0 = (l[0] * g[0] + l[1] * g[1]) * s;
        let w1 = l[2] * g[1] * s;
        ([p * w0 * w0, p * w0 * w1, p * w1 * w1], (g, p / var))
    });
    ObjectEntry { obs, white, info }
}

/// Every number of `table` (sensor `j`) is finite and within the
/// representable range ([`MAX_WHITENED_INFORMATION`]), or the error names
/// the sensor, candidate and object.
fn check_table(j: usize, table: &SensorTable, n: usize) -> Result<()> {
    for (c, entries) in table.entries.chunks(n.max(1)).enumerate() {
        if !table.inv_d[c].is_finite() {
            return Err(Error::invalid(
                format!("sensors[{j}]"),
                format!(
                    "candidate {c}: the association distance of eq. 16 is not finite; a number of this sensor \
                     or of the objects is outside the representable range"
                ),
            ));
        }
        for (i, e) in entries.iter().enumerate() {
            if !e.white.iter().chain(&e.info.0).chain([&e.info.1]).all(|x| x.is_finite())
                || e.obs.is_some_and(|o| !(o.h.is_finite() && o.variance.is_finite()))
            {
                return Err(Error::invalid(
                    format!("sensors[{j}]"),
                    format!(
                        "candidate {c}: the measurement model of objects[{i}] (eq. 34) is not finite; a number \
                         of this sensor or of the object is outside the representable range"
                    ),
                ));
            }
            let w2 = e.white[0] + e.white[2];
            if !(w2 <= MAX_WHITENED_INFORMATION) {
                return Err(Error::invalid(
                    format!("objects[{i}].covariance"),
                    format!(
                        "with sensors[{j}].camera at candidate {c}, the camera's information is {w2:.3e} \
                         times the prior's (its whitened |w|²), beyond the representable {MAX_WHITENED_INFORMATION:.0e}: \
                         the prior is too wide or the camera noise too small for these units"
                    ),
                ));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::generate::{RandomSpec, random_scenario, test_seed};

    /// The parallel fill of the stage-1 tables is the serial one, bit for bit
    /// (`{:?}` prints every f64 exactly, signs of zero and infinities
    /// included), on fresh random problems under every detection model.
    #[test]
    fn parallel_stage_1_is_the_serial_one() {
        let seed = test_seed("parallel_stage_1_is_the_serial_one");
        let spec = RandomSpec { sensors: 3, objects: 3, max_pitches: 3, form: ScoreForm::Constrained };
        for (case, detection) in
            [Detection::Certain, Detection::Probabilistic, Detection::Bearing].into_iter().enumerate()
        {
            let mut s = random_scenario(seed.wrapping_add(case as u64), &spec);
            s.score.detection = detection;
            let p = Problem::new(&s).unwrap();
            let whiteners: Vec<[f64; 3]> =
                p.objects().iter().map(|o| cholesky2(o.cov[0][0], o.cov[0][1], o.cov[1][1]).unwrap()).collect();
            for sensor in &s.sensors {
                let (a, b) = (
                    sensor_table(&s, sensor, p.objects(), &whiteners, true),
                    sensor_table(&s, sensor, p.objects(), &whiteners, false),
                );
                assert!(a.candidates.len() > 100, "seed {seed}: {} candidates", a.candidates.len());
                assert_eq!(format!("{:?}", a.entries), format!("{:?}", b.entries), "seed {seed} {detection:?}");
                assert_eq!(
                    format!("{:?}", (&a.inv_d, &a.d_min, &a.white_soa)),
                    format!("{:?}", (&b.inv_d, &b.d_min, &b.white_soa))
                );
            }
        }
    }
}
