//! [`Tables`]: one step of the general problem of Section II (SPEC 4.1),
//! checked as SPEC 4.4 asks, every refusal naming the array and index.

use super::{MAX_MEASUREMENT, MAX_STATE, MAX_TABLE_BYTES};
use crate::error::{Error, Result};
use crate::scenario::validate::{MAX_WHITENED_INFORMATION, non_negative, positive, square_covariance};
use crate::scenario::{AssociationNoise, Detection, ScoreConfig, ScoreForm};
use serde::{Deserialize, Serialize};

/// The largest `|h|` of a table: differences of predicted measurements are
/// squared in `D_j` (eq. 15), which stays finite below this.
pub const MAX_MEASUREMENT_VALUE: f64 = 1e100;

/// `2 · χ²_m(0.99)`, rounded to two decimals as SPEC 4.2 prints it for
/// m = 1, 2, 3: the default `d_safe` of a sensor with `m` components, at
/// which two predicted measurements' 99 % ellipsoids are disjoint when
/// their covariances are equal (SPEC 1.7 for m = 1).
pub const DEFAULT_D_SAFE_BY_M: [f64; MAX_MEASUREMENT] = [13.27, 18.42, 22.69, 26.55, 30.17, 33.62];

/// The score settings of a table (SPEC 4.1: those of 1.4, 1.6 and 1.7).
/// There is no `detection`: a table carries its weights `p` itself.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TableScore {
    /// Form of eq. 20 (or SPEC 1.7).
    pub form: ScoreForm,
    /// Weight λ of the association term.
    pub lambda: f64,
    /// The floor of `D_j` (eq. 16).
    pub d_floor: f64,
    /// Which variance normalises `D_j` (eq. 14–15).
    pub association_noise: AssociationNoise,
    /// The constrained form's threshold, for every sensor; by default each
    /// sensor's own [`DEFAULT_D_SAFE_BY_M`].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub d_safe: Option<f64>,
    /// Weight μ of the search term.
    pub search_weight: f64,
}

impl Default for TableScore {
    fn default() -> Self {
        let d = ScoreConfig::default();
        TableScore {
            form: d.form,
            lambda: d.lambda,
            d_floor: d.d_floor,
            association_noise: d.association_noise,
            d_safe: None,
            search_weight: d.search_weight,
        }
    }
}

impl TableScore {
    /// The settings as the tracking problem's [`ScoreConfig`] for a sensor
    /// of `m` components (its default `d_safe`); detection is certain, the
    /// weights being the table's.
    pub fn config(&self, m: usize) -> ScoreConfig {
        ScoreConfig {
            form: self.form,
            lambda: self.lambda,
            d_floor: self.d_floor,
            association_noise: self.association_noise,
            d_safe: self.d_safe.unwrap_or(DEFAULT_D_SAFE_BY_M[m.clamp(1, MAX_MEASUREMENT) - 1]),
            detection: Detection::Certain,
            search_weight: self.search_weight,
        }
    }
}

/// One sensor of a table: `C` candidates of `N` objects, every array in
/// row-major order with the shapes of SPEC 4.6 (`C × N × m × n` for `H`).
#[derive(Debug, Clone, PartialEq)]
pub struct TableSensor {
    /// Measurement dimension `m` (1 ≤ m ≤ 6).
    pub m: usize,
    /// Candidates `C` (≥ 1).
    pub candidates: usize,
    /// `visible[c·N + i]`: the sensor at `c` measures object `i`.
    pub visible: Vec<bool>,
    /// `H`, `C × N × m × n`: the Jacobian at the predicted mean (eq. 7).
    pub jacobian: Vec<f64>,
    /// `R`, `C × N × m × m`: the measurement noise.
    pub noise: Vec<f64>,
    /// `h`, `C × N × m`: the predicted measurement (association only).
    pub measurement: Vec<f64>,
    /// `p`, `C × N`, optional: the weight of the information (SPEC 4.1).
    pub weight: Option<Vec<f64>>,
    /// `m` flags: the components that are angles, wrapped in `D_j`.
    pub angular: Vec<bool>,
    /// `v_j(c)`, `C`, optional: the search mass of each candidate.
    pub search: Option<Vec<f64>>,
}

/// One (sensor, candidate, object) entry of a table.
#[derive(Debug, Clone, Copy)]
pub struct Entry<'a> {
    /// Whether the sensor measures the object (association).
    pub visible: bool,
    /// The weight of `Hᵀ R⁻¹ H`: `p` when the table has it, else 1 where
    /// visible and 0 elsewhere (SPEC 4.1).
    pub weight: f64,
    /// `h` (`m`).
    pub h: &'a [f64],
    /// `H` (`m × n`, row-major).
    pub jacobian: &'a [f64],
    /// `R` (`m × m`, row-major).
    pub noise: &'a [f64],
}

/// A checked placement table (SPEC 4.1): built only through
/// [`Tables::new`] (or the file of [`super::file`]), so every table in hand
/// satisfies SPEC 4.4.
#[derive(Debug, Clone, PartialEq)]
pub struct Tables {
    n: usize,
    covariances: Vec<Vec<f64>>,
    sensors: Vec<TableSensor>,
    score: TableScore,
}

/// Bytes a table of these shapes holds (`per_sensor`: `(m, C)`), saturating.
pub fn table_bytes(n: usize, objects: usize, per_sensor: impl Iterator<Item = (usize, usize)>) -> u64 {
    let n = n as u64;
    per_sensor.fold(0u64, |acc, (m, c)| {
        let m = m as u64;
        // visible, H, R, h and p of each entry, and the search mass.
        let entry = 1 + 8 * (m * n + m * m + m + 1);
        acc.saturating_add((c as u64).saturating_mul((objects as u64).saturating_mul(entry).saturating_add(8)))
    })
}

/// The dimensions and counts of a table (SPEC 4.4): `n` and each `m_j` in
/// range, at least one object, one sensor and one candidate per sensor
/// (`per_sensor`: `(m, C)`), and the whole within [`MAX_TABLE_BYTES`],
/// checked from the shapes alone, before any array is allocated.
pub fn check_table_shapes(n: usize, objects: usize, per_sensor: &[(usize, usize)]) -> Result<()> {
    if !(1..=MAX_STATE).contains(&n) {
        return Err(Error::invalid("n", format!("the state dimension must be 1 to {MAX_STATE}, got {n}")));
    }
    if objects == 0 {
        return Err(Error::invalid("objects", "at least one object is required"));
    }
    if per_sensor.is_empty() {
        return Err(Error::invalid("sensors", "at least one sensor is required"));
    }
    for (j, &(m, c)) in per_sensor.iter().enumerate() {
        if !(1..=MAX_MEASUREMENT).contains(&m) {
            return Err(Error::invalid(
                format!("sensors[{j}].m"),
                format!("the measurement dimension must be 1 to {MAX_MEASUREMENT}, got {m}"),
            ));
        }
        if c == 0 {
            return Err(Error::invalid(format!("sensors[{j}].visible"), "at least one candidate is required"));
        }
    }
    let bytes = table_bytes(n, objects, per_sensor.iter().copied());
    if bytes > MAX_TABLE_BYTES {
        return Err(Error::invalid(
            "sensors",
            format!(
                "{objects} objects and {} sensors with {} candidates in all need {:.1} GiB of tables, more than the \
                 {} GiB allowed",
                per_sensor.len(),
                per_sensor.iter().map(|s| s.1 as u64).sum::<u64>(),
                bytes as f64 / (1u64 << 30) as f64,
                MAX_TABLE_BYTES >> 30
            ),
        ));
    }
    Ok(())
}

impl Tables {
    /// Checks and wraps a table: state dimension `n`, each object's
    /// predicted covariance (`n × n`, row-major), the sensors and the score
    /// settings. Every case of SPEC 4.4 is an error naming the array and
    /// index (`sensors[1].H[5][2]`: sensor 1, candidate 5, object 2).
    pub fn new(n: usize, covariances: Vec<Vec<f64>>, sensors: Vec<TableSensor>, score: TableScore) -> Result<Tables> {
        let big = covariances.len();
        let shapes: Vec<(usize, usize)> = sensors.iter().map(|s| (s.m, s.candidates)).collect();
        check_table_shapes(n, big, &shapes)?;
        let mut whiteners = Vec::with_capacity(big);
        for (i, p) in covariances.iter().enumerate() {
            let field = format!("objects[{i}].covariance");
            expect_len(&field, p.len(), n * n, &format!("{n} × {n} values"))?;
            square_covariance(&field, n, p)?;
            whiteners.push(nalgebra::DMatrix::from_row_slice(n, n, p).cholesky().expect("checked").unpack());
        }
        for (j, s) in sensors.iter().enumerate() {
            check_sensor(j, s, n, big, &whiteners)?;
        }
        check_score(&score)?;
        Ok(Tables { n, covariances, sensors, score })
    }

    /// The same table with other score settings, checked as [`Tables::new`]
    /// checks them.
    pub fn with_score(self, score: TableScore) -> Result<Tables> {
        check_score(&score)?;
        Ok(Tables { score, ..self })
    }

    /// The state dimension `n`.
    pub fn n(&self) -> usize {
        self.n
    }

    /// Objects `N`.
    pub fn n_objects(&self) -> usize {
        self.covariances.len()
    }

    /// Sensors `M`.
    pub fn n_sensors(&self) -> usize {
        self.sensors.len()
    }

    /// Object `i`'s `P_i(t+1|t)`, `n × n` row-major.
    pub fn covariance(&self, i: usize) -> &[f64] {
        &self.covariances[i]
    }

    /// Sensor `j`.
    pub fn sensor(&self, j: usize) -> &TableSensor {
        &self.sensors[j]
    }

    /// Every sensor's candidate count.
    pub fn candidate_counts(&self) -> Vec<usize> {
        self.sensors.iter().map(|s| s.candidates).collect()
    }

    /// The score settings.
    pub fn score(&self) -> &TableScore {
        &self.score
    }

    /// Sensor `j`'s entry of candidate `c` and object `i`.
    pub fn entry(&self, j: usize, c: usize, i: usize) -> Entry<'_> {
        let s = &self.sensors[j];
        let (n, m, k) = (self.n, s.m, c * self.n_objects() + i);
        Entry {
            visible: s.visible[k],
            weight: s.weight.as_ref().map_or(if s.visible[k] { 1.0 } else { 0.0 }, |p| p[k]),
            h: &s.measurement[k * m..(k + 1) * m],
            jacobian: &s.jacobian[k * m * n..(k + 1) * m * n],
            noise: &s.noise[k * m * m..(k + 1) * m * m],
        }
    }
}

/// The score settings in their domains (SPEC 1.4, 1.7), `score.<field>` named.
fn check_score(score: &TableScore) -> Result<()> {
    if let Some(d) = score.d_safe {
        positive("score.d_safe", d)?;
    }
    score.config(1).validate()
}

/// `x` wrapped into `[−π, π)` (SPEC 4.2's angular components).
pub fn wrap_angle(x: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let y = x - TAU * ((x + PI) / TAU).floor();
    // Rounding can land a hair outside; fold it back.
    if y >= PI {
        y - TAU
    } else if y < -PI {
        y + TAU
    } else {
        y
    }
}

/// `got` values where `want` (described as `what`) belong, or an error.
pub(crate) fn expect_len(field: &str, got: usize, want: usize, what: &str) -> Result<()> {
    if got == want { Ok(()) } else { Err(Error::invalid(field, format!("expected {what}, got {got}"))) }
}

/// Sensor `j` of a table with state dimension `n` and `big` objects
/// (`whiteners`: each prior's Cholesky factor `L_i`) against SPEC 4.4.
fn check_sensor(j: usize, s: &TableSensor, n: usize, big: usize, whiteners: &[nalgebra::DMatrix<f64>]) -> Result<()> {
    let at = |name: &str| format!("sensors[{j}].{name}");
    let m = s.m;
    let e = s.candidates * big;
    let values =
        |count: usize, dims: &str| format!("{count} values ({} candidates × {big} objects{dims})", s.candidates);
    expect_len(&at("visible"), s.visible.len(), e, &values(e, ""))?;
    expect_len(&at("H"), s.jacobian.len(), e * m * n, &values(e * m * n, &format!(" × {m} × {n}")))?;
    expect_len(&at("R"), s.noise.len(), e * m * m, &values(e * m * m, &format!(" × {m} × {m}")))?;
    expect_len(&at("h"), s.measurement.len(), e * m, &values(e * m, &format!(" × {m}")))?;
    expect_len(&at("angular"), s.angular.len(), m, &format!("{m} flags (m)"))?;
    if let Some(p) = &s.weight {
        expect_len(&at("p"), p.len(), e, &values(e, ""))?;
    }
    if let Some(v) = &s.search {
        expect_len(&at("search"), v.len(), s.candidates, &format!("{} values (one per candidate)", s.candidates))?;
        for (c, &v) in v.iter().enumerate() {
            non_negative(&at(&format!("search[{c}]")), v)?;
        }
    }
    for c in 0..s.candidates {
        for i in 0..big {
            let k = c * big + i;
            let idx = format!("[{c}][{i}]");
            let r = &s.noise[k * m * m..(k + 1) * m * m];
            square_covariance(&at(&format!("R{idx}")), m, r)?;
            let weight = match &s.weight {
                Some(p) => {
                    let p = p[k];
                    if !(0.0..=1.0).contains(&p) {
                        return Err(Error::invalid(at(&format!("p{idx}")), format!("must lie in [0, 1], got {p}")));
                    }
                    p
                }
                None => f64::from(u8::from(s.visible[k])),
            };
            // Every number finite (SPEC 4.4), the ignored ones included.
            let h = &s.measurement[k * m..(k + 1) * m];
            if let Some(q) = h.iter().position(|v| !(v.abs() <= MAX_MEASUREMENT_VALUE)) {
                return Err(Error::invalid(
                    at(&format!("h{idx}[{q}]")),
                    format!("must be finite and at most {MAX_MEASUREMENT_VALUE:e} in size, got {}", h[q]),
                ));
            }
            let jac = &s.jacobian[k * m * n..(k + 1) * m * n];
            if let Some(q) = jac.iter().position(|v| !v.is_finite()) {
                return Err(Error::invalid(
                    at(&format!("H{idx}[{}][{}]", q / n, q % n)),
                    format!("must be finite, got {}", jac[q]),
                ));
            }
            if weight > 0.0 {
                let info = weight * whitened_trace(jac, r, &whiteners[i], m, n);
                if !(info <= MAX_WHITENED_INFORMATION) {
                    return Err(Error::invalid(
                        at(&format!("H{idx}")),
                        format!(
                            "the entry's information is {info:.3e} times its object's prior (p · tr Lᵀ Hᵀ R⁻¹ H L, \
                             P = L Lᵀ), more than the {MAX_WHITENED_INFORMATION:e} a score can represent"
                        ),
                    ));
                }
            }
        }
    }
    Ok(())
}

/// `tr(Lᵀ Hᵀ R⁻¹ H L) = |R^{-1/2} H L|²_F`: how many times more precisely,
/// squared, the entry measures its object than the prior knows it (the
/// scenario's [`MAX_WHITENED_INFORMATION`] in the table's terms).
fn whitened_trace(jac: &[f64], r: &[f64], l: &nalgebra::DMatrix<f64>, m: usize, n: usize) -> f64 {
    let h = nalgebra::DMatrix::from_row_slice(m, n, jac);
    let r = nalgebra::DMatrix::from_row_slice(m, m, r).cholesky().expect("checked positive definite");
    let hl = h * l;
    // R = C Cᵀ: |C⁻¹ H L|²_F.
    let white = r.l().solve_lower_triangular(&hl).expect("a Cholesky factor is invertible");
    white.norm_squared()
}
