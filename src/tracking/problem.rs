//! A scenario made ready for scoring: the predicted objects (SPEC 1.1), every
//! sensor's candidates (SPEC 1.3), and the per-(sensor, candidate) table of
//! what the camera would measure (SPEC 1.2–1.4) — "stage 1", which every
//! fast backend consumes and the GPU recomputes on the device.

use crate::error::{Error, Result};
use crate::model::arm::Candidate;
use crate::model::motion::Predicted;
use crate::model::packed::cholesky2;
use crate::progress::{NoProgress, Progress};
use crate::scenario::{Scenario, ScoreForm};
use crate::tracking::magnitudes::ln_gain_bound;
use crate::tracking::stage1::{check_table, sensor_tables};

pub use crate::tracking::magnitudes::{ROUNDING_ULPS, Rounding};

pub use crate::tracking::stage1::{ObjectEntry, SensorTable};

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
    // The entry, its `white_soa` column and its part of the rows (3 values,
    // the rows' padding counted as up to 8 more values per candidate).
    let per_pair = (std::mem::size_of::<ObjectEntry>() + 3 * 8 + 3 * 8) as u64;
    // Joints, 1/D_j, D_j, the gain, the rows' own two values and padding,
    // and the allowed index.
    let per_candidate = (std::mem::size_of::<Candidate>() + 8 + 8 + 8 + 10 * 8 + 4) as u64;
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

/// The most visibility tests (candidates × search points, over the sensors)
/// one problem may ask for: about a minute on one core.
pub const MAX_SEARCH_TESTS: u64 = 1 << 32;

/// Refuses a search term whose table would take more than
/// [`MAX_SEARCH_TESTS`] visibility tests.
fn check_search_work(scenario: &Scenario, per_sensor: u64) -> Result<()> {
    let points: u64 = scenario.search.iter().map(|t| t.points.len() as u64).sum();
    let tests = points.saturating_mul(per_sensor).saturating_mul(scenario.sensors.len() as u64);
    if tests > MAX_SEARCH_TESTS {
        return Err(Error::invalid(
            "search",
            format!(
                "{points} search points against {} sensors with up to {per_sensor} candidates each need {tests} \
                 visibility tests, more than the {MAX_SEARCH_TESTS} allowed; use fewer points",
                scenario.sensors.len()
            ),
        ));
    }
    Ok(())
}

/// What a [`Problem`] was built from.
#[derive(Debug, Clone)]
enum Source {
    /// The arm cameras' scenario (SPEC 1), through stage 1.
    Scenario(Scenario),
    /// A placement table of any sensor (SPEC 4), reduced
    /// ([`crate::tracking::reduce`]).
    Tables(crate::placement::Tables),
}

/// A validated scenario (or placement table) with its predictions and
/// stage-1 tables.
#[derive(Debug, Clone)]
pub struct Problem {
    source: Source,
    /// The score settings (a table's, for its sensors of one component).
    score: crate::scenario::ScoreConfig,
    objects: Vec<Predicted>,
    sensors: Vec<SensorTable>,
    /// [`Problem::ln_gain_upper_bound`] of each object.
    ln_gain_bounds: Vec<f64>,
    /// [`Problem::rounding`].
    rounding: Rounding,
    /// Each sensor's allowed candidates (SPEC 1.7), sorted.
    allowed: Vec<Vec<u32>>,
    /// The sensors with no association-safe candidate (constrained form).
    unsafe_sensors: Vec<usize>,
    /// Whether any `g_j(c)` can be non-zero ([`Problem::has_gain`]).
    has_gain: bool,
    /// [`Problem::rank_two`].
    rank_two: bool,
    /// [`Problem::dims`].
    dims: usize,
    /// Identity for backends that cache device data per problem.
    id: u64,
    /// [`Problem::upper_bound`], once computed (by a plan, or by exact
    /// search's own bounder).
    upper_bound: std::sync::OnceLock<f64>,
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
        Problem::new_with(scenario, &NoProgress)
    }

    /// [`Problem::new`], advancing `progress` by 0 every few milliseconds
    /// while the tables are built (a large search target makes that
    /// seconds of work), so that a hook which stops work is reached.
    pub fn new_with(scenario: &Scenario, progress: &dyn Progress) -> Result<Problem> {
        scenario.validate()?;
        Problem::build(scenario.clone(), progress)
    }

    /// The problem of the next step of a closed loop: `next` must differ
    /// from this problem's scenario only in what the loop changes (the
    /// objects' estimates, the joints and the search targets), which are
    /// all that is validated again. The arms, cameras, candidate grid and
    /// score settings are taken as already checked.
    ///
    /// ```
    /// let s = activesense::Scenario::load("scenarios/paper_tracking.json").unwrap();
    /// let p = activesense::Problem::new(&s).unwrap();
    /// let mut next = s.clone();
    /// next.objects[0].mean[0] += 0.01;
    /// next.sensors[1].joints[2] += 0.05;
    /// let q = p.replan(next.clone()).unwrap();
    /// assert_eq!(q.entry(1, 7, 0), activesense::Problem::new(&next).unwrap().entry(1, 7, 0));
    /// next.dt = 0.1; // not something a loop changes
    /// assert!(p.replan(next).is_err());
    /// ```
    pub fn replan(&self, next: Scenario) -> Result<Problem> {
        self.replan_with(next, &NoProgress)
    }

    /// [`Problem::replan`], advancing `progress` as [`Problem::new_with`] does.
    pub fn replan_with(&self, next: Scenario, progress: &dyn Progress) -> Result<Problem> {
        let Source::Scenario(scenario) = &self.source else {
            return Err(Error::invalid(
                "scenario",
                "a problem built from a placement table has no scenario to re-plan",
            ));
        };
        if !scenario.same_setup(&next) {
            return Err(Error::invalid(
                "scenario",
                "a re-plan may change only the objects, the joints and the search targets; build a new problem",
            ));
        }
        next.validate_state()?;
        Problem::build(next, progress)
    }

    /// Predicts every object and tabulates every candidate of a validated `scenario`.
    fn build(owned: Scenario, progress: &dyn Progress) -> Result<Problem> {
        let scenario = &owned;
        let per_sensor = (2 * scenario.candidates.max_pitches as u64 + 1).saturating_pow(3);
        check_table_bytes(scenario.objects.len() as u64, &vec![per_sensor; scenario.sensors.len()])?;
        check_search_work(scenario, per_sensor)?;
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
        let sensors = sensor_tables(scenario, per_sensor, &objects, &whiteners, progress);
        for (j, table) in sensors.iter().enumerate() {
            check_table(j, table, n)?;
        }
        let d_safe = vec![cfg.d_safe; sensors.len()];
        Problem::assemble(Source::Scenario(owned), cfg, &d_safe, objects, sensors)
    }

    /// A problem from a placement table (SPEC 4): each object reduced to
    /// the subspace its Jacobians span ([`crate::tracking::reduce`]), so
    /// that every search, bound and backend works on it as on a scenario.
    ///
    /// ```
    /// let s = activesense::Scenario::load("scenarios/paper_tracking.json").unwrap();
    /// let table = activesense::Problem::new(&s).unwrap().to_tables().unwrap();
    /// let p = activesense::Problem::from_tables(table).unwrap();
    /// assert_eq!(p.candidate_counts(), vec![729, 729]);
    /// assert!(p.scenario().is_none() && p.tables().is_some());
    /// ```
    pub fn from_tables(tables: crate::placement::Tables) -> Result<Problem> {
        let (objects, sensors) = crate::tracking::reduce::reduce(&tables)?;
        let cfg = tables.score().config(1);
        let d_safe: Vec<f64> =
            (0..tables.n_sensors()).map(|j| tables.score().config(tables.sensor(j).m).d_safe).collect();
        Problem::assemble(Source::Tables(tables), cfg, &d_safe, objects, sensors)
    }

    /// The problem of its tables, whatever their source: bounds, rounding,
    /// the allowed candidates (each sensor's `d_safe`), and the paper
    /// form's range check.
    fn assemble(
        source: Source,
        cfg: crate::scenario::ScoreConfig,
        d_safe: &[f64],
        objects: Vec<Predicted>,
        sensors: Vec<SensorTable>,
    ) -> Result<Problem> {
        let n = objects.len();
        let dims = crate::tracking::magnitudes::dimensions(&sensors);
        let wide = dims >= 3;
        let ln_gain_bounds = (0..n).map(|i| ln_gain_bound(&sensors, n, i)).collect();
        let rounding = Rounding::new(&sensors, n, &objects, cfg.log_space());
        let (allowed, unsafe_sensors) = allowed_candidates(&sensors, cfg.form, d_safe);
        let id = NEXT_ID.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let has_gain = (n > 1 && cfg.assoc_weight() != 0.0)
            || (cfg.search_weight != 0.0 && sensors.iter().any(|t| t.search.iter().any(|&v| v != 0.0)));
        let rank_two = !wide && sensors.iter().any(|t| t.entries.iter().any(|e| e.w.is_none()));
        let problem = Problem {
            source,
            rank_two,
            dims,
            score: cfg,
            objects,
            sensors,
            ln_gain_bounds,
            rounding,
            allowed,
            unsafe_sensors,
            has_gain,
            id,
            upper_bound: std::sync::OnceLock::new(),
        };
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

    /// The certified upper bound on every full placement's score
    /// ([`crate::tracking::bound::Bounder::upper_bound`]), computed on first
    /// use and kept: a problem's bound does not change, so every plan after
    /// the first (and after an exact search, which builds the bounder
    /// anyway) reuses it.
    pub fn upper_bound(&self) -> f64 {
        *self.upper_bound.get_or_init(|| crate::tracking::bound::Bounder::new(self).upper_bound())
    }

    /// Keeps `bound`, computed by a bounder of this problem, as
    /// [`Problem::upper_bound`] (a no-op when it is known already).
    pub(crate) fn keep_upper_bound(&self, bound: f64) {
        let _ = self.upper_bound.set(bound);
    }

    /// A number unique to this problem (clones share it: they hold the same data).
    pub fn id(&self) -> u64 {
        self.id
    }

    /// The scenario this problem was built from (`None` for a table).
    pub fn scenario(&self) -> Option<&Scenario> {
        match &self.source {
            Source::Scenario(s) => Some(s),
            Source::Tables(_) => None,
        }
    }

    /// The placement table this problem was built from (`None` for a scenario).
    pub fn tables(&self) -> Option<&crate::placement::Tables> {
        match &self.source {
            Source::Tables(t) => Some(t),
            Source::Scenario(_) => None,
        }
    }

    /// What the problem was built from as the JSON of its file: the
    /// scenario (SPEC 1.6) or the placement table (SPEC 4.6).
    pub fn input_json(&self) -> serde_json::Value {
        match &self.source {
            Source::Scenario(s) => serde_json::to_value(s).expect("a scenario serialises"),
            Source::Tables(t) => crate::placement::file::to_json(t),
        }
    }

    /// The score settings (SPEC 1.4; a table's, SPEC 4.1).
    pub fn score(&self) -> &crate::scenario::ScoreConfig {
        &self.score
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

    /// Whether the score has an additive part `Σ_j g_j(c_j)` that can be
    /// non-zero: the association term (N > 1, λ > 0, not constrained) or a
    /// search term ([`SensorTable::gain`]). Without one, every fast path may
    /// skip it.
    pub fn has_gain(&self) -> bool {
        self.has_gain
    }

    /// Whether some entry's whitened information has rank two (a placement
    /// table's sensor of m > 1 components, SPEC 4: `ObjectEntry::w` is
    /// `None`), so that `det(M + W) = det M + tr(adj(M) W) + det W` keeps its
    /// last term; never for the arm cameras (SPEC 1.2, m = 1).
    pub fn rank_two(&self) -> bool {
        self.rank_two
    }

    /// Whether the problem is a table's reduced to `k ≥ 3` dimensions
    /// (SPEC 4, an object whose entries span three to six whitened
    /// dimensions, [`crate::tracking::reduce`]): its information is the
    /// packed `k × k` of [`SensorTable::wide`] ([`Problem::dims`]), and the
    /// 2 × 2 parts of its entries (`white`, `info`) are zero.
    pub fn wide(&self) -> bool {
        self.dims >= 3
    }

    /// The whitened dimensions `k` of every object's information: 2 (the
    /// arm cameras, planar tables), or 3 to 6 ([`Problem::wide`]).
    pub fn dims(&self) -> usize {
        self.dims
    }

    /// Packed values per object of its information: 3 (the 2 × 2), or
    /// `k (k + 1) / 2` when [`Problem::wide`].
    pub fn packed(&self) -> usize {
        crate::model::packed::packed_len(self.dims)
    }

    /// The packed `k × k` of sensor `j`, candidate `c`, object `i` of a
    /// problem with [`Problem::wide`] (`k (k + 1) / 2` values).
    #[inline]
    pub fn wide_entry(&self, j: usize, c: usize, i: usize) -> &[f64] {
        self.sensors[j].wide_entry(c, i, self.objects.len())
    }

    /// `tr W` of one entry's whitened information (2 × 2, or `k × k` when
    /// [`Problem::wide`]): positive exactly when the sensor sees the object.
    pub fn entry_trace(&self, j: usize, c: usize, i: usize) -> f64 {
        if self.wide() {
            crate::model::packed::trace_packed(self.wide_entry(j, c, i))
        } else {
            let w = self.entry(j, c, i).white;
            w[0] + w[2]
        }
    }

    /// `det(I + W)` of one entry's whitened information alone (2 × 2, or
    /// `k × k` when [`Problem::wide`]).
    pub fn entry_det(&self, j: usize, c: usize, i: usize) -> f64 {
        if self.wide() {
            crate::model::packed::det_spd_plus_identity(self.wide_entry(j, c, i))
        } else {
            let w = self.entry(j, c, i).white;
            (1.0 + w[0]) * (1.0 + w[2]) - w[1] * w[1]
        }
    }

    /// `Σ_j g_j(c_j)` of a placement of the first `placement.len()` sensors.
    #[inline]
    pub fn gain_of(&self, placement: &[u32]) -> f64 {
        placement.iter().enumerate().map(|(j, &c)| self.sensors[j].gain[c as usize]).sum()
    }

    /// `V(s) = Σ_j v_j(c_j)`, the expected number of detections of the lost
    /// objects (docs/design/reacquisition.md), 0 without search targets.
    pub fn search_value(&self, placement: &[u32]) -> f64 {
        placement.iter().enumerate().map(|(j, &c)| self.sensors[j].search.get(c as usize).copied().unwrap_or(0.0)).sum()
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

    /// How far apart two f64 evaluations of one placement's score may lie
    /// ([`Rounding`]): every search decides in one arithmetic and screens in
    /// others, so each screen lets through what is within this of its
    /// threshold, and each certified bound is raised by it.
    pub fn rounding(&self) -> &Rounding {
        &self.rounding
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

/// Each sensor's allowed candidates and the sensors with no safe one
/// (SPEC 1.7): in the constrained form the candidates with
/// `D_j(c) ≥ d_safe`, or all of them when none is; all in the other forms.
fn allowed_candidates(sensors: &[SensorTable], form: ScoreForm, d_safe: &[f64]) -> (Vec<Vec<u32>>, Vec<usize>) {
    let mut unsafe_sensors = Vec::new();
    let allowed = sensors
        .iter()
        .enumerate()
        .map(|(j, t)| {
            let all = || (0..t.candidates.len() as u32).collect::<Vec<u32>>();
            if form != ScoreForm::Constrained {
                return all();
            }
            let safe: Vec<u32> = (0..t.candidates.len() as u32).filter(|&c| t.d_min[c as usize] >= d_safe[j]).collect();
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
