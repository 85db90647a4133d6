//! The object model and tactile scenario files (JSON) of the visual–tactile
//! application (paper Section V, SPEC 2).
//!
//! A model lists points and line segments in model coordinates (eq. 37):
//!
//! ```json
//! { "name": "box",
//!   "vertices": [[-0.05, -0.03, -0.02], …],
//!   "edges": [[0, 1], …],                 // vertex-index pairs
//!   "faces": [[0, 1, 2, 3], …] }          // optional: planar convex polygons
//! ```
//!
//! A scenario names the model (a path relative to the scenario file, or the
//! model inline), the true pose, the prior estimate, the camera, the tactile
//! noises and the candidate sites:
//!
//! ```json
//! { "version": 1,
//!   "model": "models/box.json",
//!   "truth": [0.02, -0.01, 0.6, 0.3, -0.2, 0.5],          // [X, Y, Z, φx, φy, φz]
//!   "prior": { "mean": [6 numbers], "covariance": [[6×6]] },
//!   "camera": { "focal_length": 1.0, "noise": [[2×2]], "points": [0, 1, 2] },
//!   "tactile": { "point_noise": [[3×3]], "edge_noise": [[4×4]] },
//!   "sites": { "vertices": true, "edges": true, "surface_samples": 0, "seed": 1,
//!              "edge_min_cos": 0.1 } }
//! ```
//!
//! `camera.points` are the characteristic points (vertex indices) the camera
//! pass measures, in that order. `sites` is optional (defaults shown):
//! every vertex and every valid edge is a candidate contact site, plus
//! `surface_samples` points drawn uniformly by area on the faces (seeded
//! ChaCha8, so the same on every machine). An edge is valid when `|cos|` of
//! its angle to the z axis, in the model and in the world at the estimate,
//! is at least `edge_min_cos` (eq. 41 and 43 degenerate at 0).

use crate::error::{Error, Result};
use crate::scenario::validate::{covariance, finite_all, positive};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// An object model: points and segments in model coordinates.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectModel {
    /// A name for reports.
    #[serde(default)]
    pub name: String,
    /// Vertices `x_M`.
    pub vertices: Vec<[f64; 3]>,
    /// Edges as vertex-index pairs.
    #[serde(default)]
    pub edges: Vec<[usize; 2]>,
    /// Planar convex faces as vertex-index polygons (for surface samples).
    #[serde(default)]
    pub faces: Vec<Vec<usize>>,
}

/// The prior estimate of the pose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Prior {
    /// `Ŷ(0)`.
    pub mean: [f64; 6],
    /// `P_Y(0)`, 6×6 symmetric positive definite.
    pub covariance: [[f64; 6]; 6],
}

/// The fixed camera at the world origin looking along +z (eq. 38).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FusionCamera {
    /// Focal length `f` (> 0).
    pub focal_length: f64,
    /// `R_c`, 2×2 symmetric positive definite.
    pub noise: [[f64; 2]; 2],
    /// The characteristic points (vertex indices), in measurement order.
    pub points: Vec<usize>,
}

/// Tactile sensor noises.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Tactile {
    /// `R_t` of eq. 40, 3×3.
    pub point_noise: [[f64; 3]; 3],
    /// `R_T` of eq. 47, 4×4.
    pub edge_noise: [[f64; 4]; 4],
}

/// Which contact sites are candidates.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Sites {
    /// Every vertex is a point site.
    pub vertices: bool,
    /// Every valid edge is an edge site.
    pub edges: bool,
    /// Extra point sites sampled on the faces.
    pub surface_samples: usize,
    /// Seed of the surface samples.
    pub seed: u64,
    /// Smallest `|cos|` of an edge's angle to the z axis (model and world).
    pub edge_min_cos: f64,
}

impl Default for Sites {
    fn default() -> Sites {
        Sites { vertices: true, edges: true, surface_samples: 0, seed: 1, edge_min_cos: 0.1 }
    }
}

/// The model field: a path (relative to the scenario file) or inline.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum ModelRef {
    /// A model file.
    Path(String),
    /// The model itself.
    Inline(ObjectModel),
}

// By hand rather than `untagged`, so that an inline model's own error (an
// unknown field, a wrong shape) reaches the user instead of serde's "data
// did not match any variant of untagged enum ModelRef".
impl<'de> Deserialize<'de> for ModelRef {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        use serde::de::Error as _;
        match serde_json::Value::deserialize(d)? {
            serde_json::Value::String(p) => Ok(ModelRef::Path(p)),
            v @ serde_json::Value::Object(_) => ObjectModel::deserialize(v)
                .map(ModelRef::Inline)
                .map_err(|e| D::Error::custom(format!("inline model: {e}"))),
            other => {
                Err(D::Error::custom(format!("expected a model file path or an inline model object, got {other}")))
            }
        }
    }
}

/// A tactile scenario file (version 1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TactileScenario {
    /// Format version; must be 1.
    pub version: u32,
    /// The object model.
    pub model: ModelRef,
    /// The true pose `Y`.
    pub truth: [f64; 6],
    /// The prior estimate.
    pub prior: Prior,
    /// The camera.
    pub camera: FusionCamera,
    /// The tactile noises.
    pub tactile: Tactile,
    /// The candidate sites.
    #[serde(default)]
    pub sites: Sites,
}

/// The representable range of a tactile scenario's positions (model
/// vertices, the pose's translation): |x| ≤ 10⁶ model units. Every
/// measurement model squares and multiplies coordinates (eq. 38–47), so
/// beyond about 10¹⁵⁰ the site information overflows to NaN; 10⁶ (a
/// kilometre in metres) keeps every product far inside f64 and f32 alike.
pub const MAX_COORDINATE: f64 = 1e6;
/// The representable range of a pose's angles, |φ| ≤ 10³ rad (beyond that,
/// f64 `sin`/`cos` lose their digits to argument reduction).
pub const MAX_ANGLE: f64 = 1e3;

/// The representable range of a tactile scenario's variances (the diagonals
/// of `prior.covariance`, `camera.noise`, `tactile.point_noise` and
/// `tactile.edge_noise`): 10⁻¹⁰⁰ to 10¹⁰⁰, so that informations, their
/// products and their determinants stay far inside f64.
pub const VARIANCE_RANGE: (f64, f64) = (1e-100, 1e100);
/// The widest prior: position variances up to `MAX_COORDINATE²` (10¹²) and
/// angle variances up to 10² rad² (a standard deviation of 10 rad, more than
/// a full turn: a wider prior on an angle says nothing more, and the EKF's
/// linearisation of eq. 36 at it means nothing).
pub const MAX_PRIOR_VARIANCE: [f64; 6] = [1e12, 1e12, 1e12, 1e2, 1e2, 1e2];
/// The representable range of the focal length: 10⁻⁶ to 10⁶ (in the units
/// of the image coordinates per unit depth).
pub const FOCAL_RANGE: (f64, f64) = (1e-6, 1e6);
/// The representable range of one measurement's information relative to the
/// prior: `‖L_Pᵀ U‖²_F` (an upper bound on the whitened information
/// `λ_max(L_Pᵀ Hᵀ R⁻¹ H L_P)`, how many times more precisely, squared, one
/// camera point or one contact locates the pose than the prior does) is at
/// most this for every characteristic point and candidate site at the prior
/// mean. Beyond it the information `P⁻¹ + Hᵀ R⁻¹ H` keeps fewer than 4 of the
/// prior's digits in f64, and an EKF update could lose positive
/// definiteness; the same limit as the tracking problem's
/// (the tracking application's limit, [`crate::scenario::validate::MAX_WHITENED_INFORMATION`]).
pub use crate::scenario::validate::MAX_WHITENED_INFORMATION;

fn variances_within<const N: usize>(field: &str, p: &[[f64; N]; N]) -> Result<()> {
    let (lo, hi) = VARIANCE_RANGE;
    match (0..N).find(|&k| !(p[k][k] >= lo && p[k][k] <= hi)) {
        Some(k) => Err(Error::invalid(
            format!("{field}[{k}][{k}]"),
            format!("variance {:e} is outside the representable range [{lo:e}, {hi:e}]", p[k][k]),
        )),
        None => Ok(()),
    }
}

fn within_range(field: &str, v: &[f64], max: f64) -> Result<()> {
    match v.iter().find(|x| x.abs() > max) {
        Some(x) => Err(Error::invalid(field, format!("{x:e} is outside the representable range ±{max:e}"))),
        None => Ok(()),
    }
}

/// The most surface samples a tactile scenario may ask for (10⁶ sites take
/// about 0.5 GB; the shipped dense box has 10⁴).
pub const MAX_SURFACE_SAMPLES: usize = 1_000_000;

use crate::scenario::parse_json as parse;

impl ObjectModel {
    /// Parses and validates a model file's text.
    pub fn from_json(text: &str) -> Result<ObjectModel> {
        let m: ObjectModel = parse(text, "")?;
        m.validate("")?;
        Ok(m)
    }

    /// Checks indices and numbers; errors name the field under `prefix`.
    pub fn validate(&self, prefix: &str) -> Result<()> {
        let at = |f: String| if prefix.is_empty() { f } else { format!("{prefix}.{f}") };
        if self.vertices.is_empty() {
            return Err(Error::invalid(at("vertices".into()), "a model needs at least one vertex"));
        }
        for (k, v) in self.vertices.iter().enumerate() {
            finite_all(&at(format!("vertices[{k}]")), v)?;
            within_range(&at(format!("vertices[{k}]")), v, MAX_COORDINATE)?;
        }
        let n = self.vertices.len();
        for (k, e) in self.edges.iter().enumerate() {
            if e[0] >= n || e[1] >= n {
                return Err(Error::invalid(
                    at(format!("edges[{k}]")),
                    format!("vertex index out of range (model has {n})"),
                ));
            }
            if e[0] == e[1] {
                return Err(Error::invalid(at(format!("edges[{k}]")), "joins a vertex to itself"));
            }
        }
        for (k, f) in self.faces.iter().enumerate() {
            if f.len() < 3 || f.iter().any(|&i| i >= n) {
                return Err(Error::invalid(
                    at(format!("faces[{k}]")),
                    format!("a face needs at least 3 vertex indices below {n}"),
                ));
            }
            check_face(&f.iter().map(|&i| self.vertices[i]).collect::<Vec<_>>(), f)
                .map_err(|why| Error::invalid(at(format!("faces[{k}]")), why))?;
        }
        Ok(())
    }
}

/// Relative tolerance of the face checks (of the face's diameter).
const FACE_TOLERANCE: f64 = 1e-6;

/// A face is a planar convex polygon of non-zero area, its vertices in
/// order around it (surface sampling fans it into triangles from its first
/// vertex, which covers the face exactly only then). With Newell's normal
/// `n = Σ p_i × p_(i+1)` (twice the vector area): the area is `|n|/2`; every
/// vertex must lie within `FACE_TOLERANCE · diameter` of the plane through
/// the centroid normal to `n`; every turn `(p_(i+1) − p_i) × (p_(i+2) −
/// p_(i+1))` must point along `n` (or vanish), and the turning angles must
/// add up to one full turn (a star polygon turns twice).
fn check_face(p: &[[f64; 3]], indices: &[usize]) -> std::result::Result<(), String> {
    let m = p.len();
    let sub = |a: [f64; 3], b: [f64; 3]| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    let cross =
        |a: [f64; 3], b: [f64; 3]| [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
    let dot = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    for i in 0..m {
        if indices[i + 1..].contains(&indices[i]) {
            return Err(format!("repeats vertex {}", indices[i]));
        }
    }
    let diameter = (0..m)
        .flat_map(|i| (0..m).map(move |j| (i, j)))
        .map(|(i, j)| dot(sub(p[i], p[j]), sub(p[i], p[j])).sqrt())
        .fold(0.0f64, f64::max);
    let mut n = [0.0; 3];
    for i in 0..m {
        let c = cross(p[i], p[(i + 1) % m]);
        (0..3).for_each(|k| n[k] += c[k]);
    }
    let spread = (1..m).flat_map(|i| (1..m).map(move |j| (i, j))).fold(0.0f64, |acc, (i, j)| {
        let c = cross(sub(p[i], p[0]), sub(p[j], p[0]));
        acc.max(dot(c, c).sqrt())
    });
    if !(spread > FACE_TOLERANCE * diameter * diameter) {
        return Err(format!("has zero area (its vertices {indices:?} are collinear or coincide)"));
    }
    let norm = dot(n, n).sqrt();
    if !(norm > FACE_TOLERANCE * diameter * diameter) {
        return Err("is not convex: its outline crosses itself (its vertices are out of order)".into());
    }
    let unit = n.map(|x| x / norm);
    let centroid = [0, 1, 2].map(|k| p.iter().map(|q| q[k]).sum::<f64>() / m as f64);
    for (i, q) in p.iter().enumerate() {
        let off = dot(sub(*q, centroid), unit);
        if off.abs() > FACE_TOLERANCE * diameter {
            return Err(format!("is not planar: vertex {} lies {off:.3e} off the face's plane", indices[i]));
        }
    }
    let mut turning = 0.0;
    for i in 0..m {
        let (a, b) = (sub(p[(i + 1) % m], p[i]), sub(p[(i + 2) % m], p[(i + 1) % m]));
        let t = dot(cross(a, b), unit);
        if t < -FACE_TOLERANCE * diameter * diameter {
            return Err(format!("is not convex (or its vertices are out of order) at vertex {}", indices[(i + 1) % m]));
        }
        turning += t.atan2(dot(a, b));
    }
    if (turning - std::f64::consts::TAU).abs() > 1e-6 {
        return Err(format!(
            "is not convex: it winds {:.1} times around (its vertices are out of order)",
            turning / std::f64::consts::TAU
        ));
    }
    Ok(())
}

impl TactileScenario {
    /// Reads a scenario file; a model path is resolved next to it.
    pub fn load(path: impl AsRef<Path>) -> Result<(TactileScenario, ObjectModel)> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| Error::Io { path: path.to_path_buf(), source })?;
        let s: TactileScenario = parse(&text, "")?;
        let model = match &s.model {
            ModelRef::Inline(m) => {
                m.validate("model")?;
                m.clone()
            }
            ModelRef::Path(p) => {
                let file = path.parent().unwrap_or(Path::new(".")).join(p);
                let text = std::fs::read_to_string(&file).map_err(|source| Error::Io { path: file.clone(), source })?;
                let named = |e: Error| match e {
                    Error::Parse { field, message } => {
                        Error::Parse { field: format!("model file {}: {field}", file.display()), message }
                    }
                    e => e,
                };
                let m: ObjectModel = parse(&text, "").map_err(named)?;
                m.validate("model")?;
                m
            }
        };
        s.validate(&model)?;
        Ok((s, model))
    }

    /// A scenario and its model from their texts (the scenario's `model`
    /// field, if a path, is ignored in favour of `model_json`).
    pub fn from_parts(scenario_json: &str, model_json: &str) -> Result<(TactileScenario, ObjectModel)> {
        let s: TactileScenario = parse(scenario_json, "")?;
        let model: ObjectModel = match &s.model {
            ModelRef::Inline(m) => m.clone(),
            ModelRef::Path(_) => parse(model_json, "model")?,
        };
        model.validate("model")?;
        s.validate(&model)?;
        Ok((s, model))
    }

    /// Checks every number and index against SPEC 2 and `model`.
    pub fn validate(&self, model: &ObjectModel) -> Result<()> {
        if self.version != 1 {
            return Err(Error::invalid("version", format!("unsupported version {} (expected 1)", self.version)));
        }
        finite_all("truth", &self.truth)?;
        finite_all("prior.mean", &self.prior.mean)?;
        within_range("truth", &self.truth[..3], MAX_COORDINATE)?;
        within_range("prior.mean", &self.prior.mean[..3], MAX_COORDINATE)?;
        within_range("truth", &self.truth[3..], MAX_ANGLE)?;
        within_range("prior.mean", &self.prior.mean[3..], MAX_ANGLE)?;
        covariance("prior.covariance", &self.prior.covariance)?;
        positive("camera.focal_length", self.camera.focal_length)?;
        covariance("camera.noise", &self.camera.noise)?;
        if self.camera.points.is_empty() {
            return Err(Error::invalid("camera.points", "the camera pass needs at least one characteristic point"));
        }
        for (k, &i) in self.camera.points.iter().enumerate() {
            if i >= model.vertices.len() {
                return Err(Error::invalid(
                    format!("camera.points[{k}]"),
                    format!("vertex {i} out of range (model has {})", model.vertices.len()),
                ));
            }
        }
        covariance("tactile.point_noise", &self.tactile.point_noise)?;
        covariance("tactile.edge_noise", &self.tactile.edge_noise)?;
        variances_within("prior.covariance", &self.prior.covariance)?;
        if let Some(k) = (0..6).find(|&k| self.prior.covariance[k][k] > MAX_PRIOR_VARIANCE[k]) {
            return Err(Error::invalid(
                format!("prior.covariance[{k}][{k}]"),
                format!(
                    "variance {:e} is wider than the representable {:e} for {}",
                    self.prior.covariance[k][k],
                    MAX_PRIOR_VARIANCE[k],
                    if k < 3 { "a position" } else { "an angle (a standard deviation of 10 rad)" }
                ),
            ));
        }
        variances_within("camera.noise", &self.camera.noise)?;
        variances_within("tactile.point_noise", &self.tactile.point_noise)?;
        variances_within("tactile.edge_noise", &self.tactile.edge_noise)?;
        let (lo, hi) = FOCAL_RANGE;
        if !(self.camera.focal_length >= lo && self.camera.focal_length <= hi) {
            return Err(Error::invalid(
                "camera.focal_length",
                format!("{:e} is outside the representable range [{lo:e}, {hi:e}]", self.camera.focal_length),
            ));
        }
        let c = self.sites.edge_min_cos;
        if !(c.is_finite() && c > 0.0 && c <= 1.0) {
            return Err(Error::invalid("sites.edge_min_cos", format!("must be in (0, 1], got {c}")));
        }
        if self.sites.surface_samples > MAX_SURFACE_SAMPLES {
            return Err(Error::invalid(
                "sites.surface_samples",
                format!(
                    "{} samples are more than the {MAX_SURFACE_SAMPLES} supported (each site holds a 6×6 information, \
                     about 0.5 KiB with its Jacobian)",
                    self.sites.surface_samples
                ),
            ));
        }
        if self.sites.surface_samples > 0 && model.faces.is_empty() {
            return Err(Error::invalid("sites.surface_samples", "the model has no faces to sample"));
        }
        if !self.sites.vertices && !self.sites.edges && self.sites.surface_samples == 0 {
            return Err(Error::invalid("sites", "no candidate sites: enable vertices, edges or surface samples"));
        }
        Ok(())
    }
}
