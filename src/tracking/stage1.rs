//! Stage 1 of a problem on the host: per (sensor, candidate, object) what
//! the camera would measure and the information it would give (SPEC 1.2–1.4),
//! per (sensor, candidate) `1/D_j` (eq. 16), the search term's `v_j`
//! (docs/design/reacquisition.md) and the gain `g_j`. Every fast backend
//! consumes these tables; the GPU recomputes the measurement part on the device.

use super::problem::MAX_WHITENED_INFORMATION;
use crate::error::{Error, Result};
use crate::model::arm::{Candidate, camera_pose, candidate_joints};
use crate::model::camera::{Expected, Frame, Observation, observe_expected};
use crate::model::motion::Predicted;
use crate::progress::Progress;
use crate::scenario::{Detection, Scenario, Sensor};
use crate::tracking::score::{association_variance, floored_inverse, min_distance};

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
    /// The position block of `A_ij = weight · Hᵀ H`, packed
    /// `[a₀₀, a₀₁, a₁₁]` (the velocity part of a camera's `H` is zero):
    /// weight `1/R` when visible (or `p/R` at the clamped `h` under SPEC
    /// 1.8), zero when the camera contributes nothing. The generic 4×4 path
    /// builds `A_ij` from it. (A placement table's entries, SPEC 4, give
    /// it in their objects' whitened coordinates, where it equals `white`.)
    pub info: [f64; 3],
    /// `white` as one vector when it has rank one (`white = w wᵀ`, the
    /// sign free): always for a camera (m = 1), `None` for a table entry of
    /// rank two (SPEC 4, m > 1). The GPU scores these vectors (and a rank-two
    /// entry's eigen-axes, [`crate::model::packed::eigen_axes`]).
    pub w: Option<[f64; 2]>,
    /// Under SPEC 1.8 (probabilistic or bearing detection), what the camera
    /// expects at the mean: `∂h/∂o`, `R` at the clamped `h`, and `p`
    /// (`None` when `η ≤ min_depth`, or under certain detection).
    pub expected: Option<Expected>,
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
    /// `v_j(c)` of each candidate: the probability mass of the search
    /// densities this sensor would see (docs/design/reacquisition.md); empty
    /// without search targets.
    pub search: Vec<f64>,
    /// `g_j(c) = λ (−1/D_j(c)) + μ v_j(c)`, the candidate's additive part of
    /// the score (λ the weight of `E_a`, 0 with one object or in the
    /// constrained form; `μ` the search weight). `I(s)` is `E_all` (paper
    /// form) or `ln E_all` plus `Σ_j g_j(c_j)`, which is how every fast path
    /// and bound takes it.
    pub gain: Vec<f64>,
    /// The packed `w wᵀ` of every candidate in structure-of-arrays order,
    /// `white_soa[(i·3 + t)·K + c]` (object `i`, component `t`), the layout
    /// of the fast inner loops.
    pub white_soa: Vec<f64>,
    /// Every candidate's terms of a placement side by side, in cache lines:
    /// [`SensorTable::row_values`]`[c·S ..(c + 1)·S] = [g_j(c), 1/D_j(c), w_0,
    /// …, w_{N−1}, padding]` (each `w_i` the packed `w wᵀ` of object `i`, or
    /// a reduced table's packed `k × k`, `S` = [`row_stride`]): the layout of batch
    /// scoring, one aligned cache line per candidate up to two objects.
    pub rows: Vec<CacheLine>,
    /// The entries of a table reduced to k ≥ 3 dimensions (SPEC 4 with an
    /// object whose entries span three to six whitened dimensions,
    /// [`crate::tracking::reduce`]): `wide[(c · N + i) · P ..][..P]` the
    /// packed `k × k` whitened information `Vᵀ V` (lower triangle, row by
    /// row, `P = k (k + 1) / 2` = [`SensorTable::packed`]), which then
    /// replaces `white` (zero), `white_soa` (empty) and the 2 × 2 parts of
    /// `rows` (`P` values per object). Empty for every other problem.
    pub wide: Vec<f64>,
    /// Values per object of the packed information: 3 (the 2 × 2 of every
    /// problem of k ≤ 2), or `k (k + 1) / 2` of a table reduced to `k ≥ 3`.
    pub packed: usize,
}

impl SensorTable {
    /// [`SensorTable::rows`] as values.
    #[inline]
    pub fn row_values(&self) -> &[f64] {
        bytemuck::cast_slice(&self.rows)
    }

    /// The packed `k × k` of candidate `c` and object `i` of a table reduced
    /// to `k ≥ 3` dimensions ([`SensorTable::wide`], `n` objects).
    #[inline]
    pub fn wide_entry(&self, c: usize, i: usize, n: usize) -> &[f64] {
        let p = self.packed;
        &self.wide[(c * n + i) * p..(c * n + i + 1) * p]
    }

    /// Candidate `c`'s row ([`SensorTable::rows`], [`row_stride`] values).
    #[inline]
    pub fn row(&self, c: usize) -> &[f64] {
        let stride = self.rows.len() * 8 / self.candidates.len().max(1);
        &self.row_values()[c * stride..(c + 1) * stride]
    }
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
/// `progress` is advanced by 0 before each candidate: one candidate is at
/// most about 10 ms of work, with the largest search target the problem's
/// work check admits.
pub(super) fn sensor_tables(
    scenario: &Scenario,
    per_sensor: u64,
    objects: &[Predicted],
    whiteners: &[[f64; 3]],
    progress: &dyn Progress,
) -> Vec<SensorTable> {
    use rayon::prelude::*;
    let entries = per_sensor.saturating_mul(scenario.sensors.len() as u64).saturating_mul(objects.len() as u64);
    let parallel = entries >= PARALLEL_MIN_ENTRIES;
    let table = |sensor: &Sensor| sensor_table(scenario, sensor, objects, whiteners, parallel, progress);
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
    progress: &dyn Progress,
) -> SensorTable {
    use rayon::prelude::*;
    let n = objects.len();
    let cfg = scenario.score;
    let candidates = candidate_joints(sensor, &scenario.candidates);
    let k = candidates.len();
    let mut entries = vec![ObjectEntry::default(); k * n];
    // Per candidate: D_j and the search mass v_j seen.
    let mut per_candidate = vec![(0.0, 0.0); k];
    // One candidate's row of every object, its D_j and its v_j, from one
    // frame (`seen`: scratch).
    let fill = |seen: &mut Vec<(f64, f64)>, (cand, (row, out)): (&Candidate, (&mut [ObjectEntry], &mut (f64, f64)))| {
        progress.advance(0);
        let frame = Frame::new(&camera_pose(sensor, cand.joints));
        seen.clear();
        for ((obj, l), entry) in objects.iter().zip(whiteners).zip(row.iter_mut()) {
            *entry = object_entry(cfg, &sensor.camera, &frame, obj, l, seen);
        }
        *out = (min_distance(seen), search_mass(scenario, &sensor.camera, &frame));
    };
    let rows_per = n.max(1);
    if !parallel {
        let mut seen = Vec::with_capacity(n);
        candidates
            .iter()
            .zip(entries.chunks_mut(rows_per).zip(per_candidate.iter_mut()))
            .for_each(|x| fill(&mut seen, x));
    } else {
        candidates
            .par_iter()
            .zip(entries.par_chunks_mut(rows_per).zip(per_candidate.par_iter_mut()))
            .for_each_init(|| Vec::with_capacity(n), fill);
    }
    let search = if scenario.search.is_empty() { None } else { Some(per_candidate.iter().map(|p| p.1).collect()) };
    let d_min = per_candidate.iter().map(|p| p.0).collect();
    SensorTable::assemble(candidates, entries, (Vec::new(), 2), d_min, search, n, &cfg)
}

impl SensorTable {
    /// A sensor's table from its entries (`k` candidates × `n` objects,
    /// candidate-major; `wide` a table's packed `k × k` of each with its
    /// `k` when it was reduced to `k ≥ 3` dimensions, else empty and 2), each candidate's unfloored `D_j` (SPEC 1.7) and its search
    /// mass `v_j` when there are search targets: `1/D_j`, the gain
    /// `g_j = −λ/D_j + μ v_j` and the loop-order copies of the information.
    pub(crate) fn assemble(
        candidates: Vec<Candidate>,
        entries: Vec<ObjectEntry>,
        (wide, dims): (Vec<f64>, usize),
        d_min: Vec<f64>,
        search: Option<Vec<f64>>,
        n: usize,
        cfg: &crate::scenario::ScoreConfig,
    ) -> SensorTable {
        let k = candidates.len();
        let rows_per = n.max(1);
        let inv_d: Vec<f64> = d_min.iter().map(|&d| floored_inverse(d, cfg.d_floor)).collect();
        let search = search.unwrap_or_default();
        let lambda = if n > 1 { cfg.assoc_weight() } else { 0.0 };
        let gain: Vec<f64> =
            (0..k).map(|c| -lambda * inv_d[c] + search.get(c).map_or(0.0, |&v| cfg.search_weight * v)).collect();
        let per = crate::model::packed::packed_len(dims.max(2));
        let mut white_soa = vec![0.0; if wide.is_empty() { n * 3 * k } else { 0 }];
        if wide.is_empty() {
            for (c, e) in entries.chunks(rows_per).enumerate() {
                for (i, e) in e.iter().enumerate() {
                    for t in 0..3 {
                        white_soa[(i * 3 + t) * k + c] = e.white[t];
                    }
                }
            }
        }
        let stride = row_stride(n, per);
        let mut rows = vec![CacheLine::default(); stride * k / 8];
        let flat: &mut [f64] = bytemuck::cast_slice_mut(&mut rows);
        for (c, row) in flat.chunks_mut(stride).enumerate() {
            row[0] = gain[c];
            row[1] = inv_d[c];
            for i in 0..n {
                let at = &mut row[2 + per * i..2 + per * (i + 1)];
                if wide.is_empty() {
                    at.copy_from_slice(&entries[c * rows_per + i].white);
                } else {
                    at.copy_from_slice(&wide[(c * rows_per + i) * per..(c * rows_per + i + 1) * per]);
                }
            }
        }
        SensorTable { candidates, entries, inv_d, d_min, search, gain, white_soa, rows, wide, packed: per }
    }
}

/// Values per candidate in [`SensorTable::rows`] with `n` objects of `per`
/// packed values each (3, or `k (k + 1) / 2` for a table reduced to
/// `k ≥ 3` dimensions): the `2 + per · n` terms,
/// padded to whole cache lines (8 values), so that a candidate's row spans
/// as few lines as it can.
pub fn row_stride(n: usize, per: usize) -> usize {
    (2 + per * n).div_ceil(8) * 8
}

/// One cache line of [`SensorTable::rows`] (64 bytes, aligned to 64).
#[derive(Debug, Clone, Copy, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C, align(64))]
pub struct CacheLine(pub [f64; 8]);

/// `v_j(c)`: the search densities' mass that `camera` in `frame` (a
/// candidate's pose) sees (docs/design/reacquisition.md), summed over the
/// targets; 0 without targets.
fn search_mass(scenario: &Scenario, camera: &crate::scenario::Camera, frame: &Frame) -> f64 {
    scenario
        .search
        .iter()
        .flat_map(|t| &t.points)
        .filter(|p| p[2] != 0.0 && frame.sees(camera, [p[0], p[1]]))
        .map(|p| p[2])
        .sum()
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
    let (white, info, w) = contribution.map_or(([0.0; 3], [0.0; 3], [0.0; 2]), |(g, var, p)| {
        let s = 1.0 / var.sqrt();
        let w0 = (l[0] * g[0] + l[1] * g[1]) * s;
        let w1 = l[2] * g[1] * s;
        // The products in Sym4::add_outer's order, so that the 4×4 path
        // adds what it added from (g, p/R) before.
        let weight = p / var;
        let a = [weight * g[0] * g[0], weight * g[1] * g[0], weight * g[1] * g[1]];
        ([p * w0 * w0, p * w0 * w1, p * w1 * w1], a, [p.sqrt() * w0, p.sqrt() * w1])
    });
    ObjectEntry { obs, white, info, w: Some(w), expected }
}

/// Every number of `table` (sensor `j`) is finite and within the
/// representable range ([`MAX_WHITENED_INFORMATION`]), or the error names
/// the sensor, candidate and object.
pub(super) fn check_table(j: usize, table: &SensorTable, n: usize) -> Result<()> {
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
            if !e.white.iter().chain(&e.info).all(|x| x.is_finite())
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
    use crate::model::packed::cholesky2;
    use crate::progress::NoProgress;
    use crate::scenario::ScoreForm;
    use crate::tracking::problem::Problem;
    use std::sync::atomic::{AtomicU64, Ordering};

    /// Counts `advance` calls and fails the build after `stop` of them, as
    /// Python's Ctrl-C hook does.
    struct StopAfter {
        calls: AtomicU64,
        stop: u64,
    }

    impl Progress for StopAfter {
        fn advance(&self, n: u64) {
            assert_eq!(n, 0, "a table build evaluates no placement");
            if self.calls.fetch_add(1, Ordering::Relaxed) + 1 == self.stop {
                std::panic::panic_any("stopped");
            }
        }
    }

    /// Building the tables checks its progress before every candidate of
    /// every sensor, on one thread and on the pool, and a hook that stops
    /// the work stops it there (reliability, fourth round, item 5: a large
    /// search target made the build seconds long with no check).
    #[test]
    fn table_build_checks_progress_before_every_candidate() {
        let spec = RandomSpec { sensors: 3, objects: 2, max_pitches: 3, form: ScoreForm::Paper };
        let s = random_scenario(test_seed("table_build_checks_progress_before_every_candidate"), &spec);
        let counts = Problem::new(&s).unwrap().candidate_counts();
        let every: u64 = counts.iter().map(|&k| k as u64).sum();
        let seen = StopAfter { calls: AtomicU64::new(0), stop: u64::MAX };
        Problem::new_with(&s, &seen).unwrap();
        assert_eq!(seen.calls.load(Ordering::Relaxed), every, "{counts:?}");
        for stop in [1, every / 2, every] {
            let hook = StopAfter { calls: AtomicU64::new(0), stop };
            let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| Problem::new_with(&s, &hook)));
            assert!(r.is_err(), "stopping at check {stop} of {every} stops the build");
        }
    }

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
                    sensor_table(&s, sensor, p.objects(), &whiteners, true, &NoProgress),
                    sensor_table(&s, sensor, p.objects(), &whiteners, false, &NoProgress),
                );
                assert!(a.candidates.len() > 100, "seed {seed}: {} candidates", a.candidates.len());
                assert_eq!(format!("{:?}", a.entries), format!("{:?}", b.entries), "seed {seed} {detection:?}");
                assert_eq!(
                    format!("{:?}", (&a.inv_d, &a.d_min, &a.white_soa, &a.search, &a.gain, &a.rows)),
                    format!("{:?}", (&b.inv_d, &b.d_min, &b.white_soa, &b.search, &b.gain, &b.rows))
                );
            }
        }
    }
}
