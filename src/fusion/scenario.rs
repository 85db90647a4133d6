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

use super::pose::Pose;
use crate::error::{Error, Result};
use crate::scenario::{covariance, finite_all, positive};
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
    pub mean: Pose,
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
    pub truth: Pose,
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
        }
        Ok(())
    }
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
