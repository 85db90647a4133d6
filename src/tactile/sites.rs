//! Candidate contact sites: the model's vertices, surface samples and edges
//! (SPEC 2), and their tactile observations (eq. 40, 45–47).

use crate::generate::uniform;
use crate::model::observe::{
    EdgeDegeneracy, EdgeParams, Linearised, edge_params, edge_world_check, tactile_edge, tactile_point,
};
use crate::model::pose::Pose;
use crate::scenario::tactile::{ObjectModel, TactileScenario};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_core::SeedableRng;
use serde::Serialize;

/// What a contact site is.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum SiteKind {
    /// A model point (a vertex or a surface sample), touched: eq. 40.
    Point {
        /// Model coordinates.
        x_m: [f64; 3],
    },
    /// A model edge, touched: eq. 47.
    Edge {
        /// Its end vertices.
        vertices: [usize; 2],
        /// eq. 41 parameters in the model frame.
        #[serde(skip)]
        params: EdgeParams,
    },
}

/// One candidate contact site.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Site {
    /// `"vertex 3"`, `"surface 17"`, `"edge 0-4"`.
    pub label: String,
    /// The geometry.
    #[serde(flatten)]
    pub kind: SiteKind,
}

/// A site that is not a candidate, and why (SPEC 2: degenerate edges are
/// reported, never scored).
#[derive(Debug, Clone, PartialEq)]
pub struct InvalidSite {
    /// The site's label.
    pub label: String,
    /// The reason.
    pub reason: EdgeDegeneracy,
}

/// Samples `count` points uniformly by area on the model's faces (each a
/// planar convex polygon, fanned into triangles), with a ChaCha8 stream.
pub fn surface_samples(model: &ObjectModel, count: usize, seed: u64) -> Vec<[f64; 3]> {
    if count == 0 {
        return Vec::new();
    }
    let mut tris = Vec::new();
    for f in &model.faces {
        for t in 1..f.len() - 1 {
            let (a, b, c) = (model.vertices[f[0]], model.vertices[f[t]], model.vertices[f[t + 1]]);
            let (u, v) = ([b[0] - a[0], b[1] - a[1], b[2] - a[2]], [c[0] - a[0], c[1] - a[1], c[2] - a[2]]);
            let n = [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]];
            tris.push((a, u, v, 0.5 * (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt()));
        }
    }
    // By area: rand_distr's weighted index over the triangles.
    let pick = rand_distr::weighted::WeightedIndex::new(tris.iter().map(|t| t.3)).expect("faces were validated");
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..count)
        .map(|_| {
            let (a, u, v, _) = tris[rng.sample(&pick)];
            // Uniform on the triangle: fold the unit square.
            let (mut s, mut t) = (uniform(&mut rng), uniform(&mut rng));
            if s + t > 1.0 {
                (s, t) = (1.0 - s, 1.0 - t);
            }
            [0, 1, 2].map(|k| a[k] + s * u[k] + t * v[k])
        })
        .collect()
}

/// The candidate sites of `scenario` at the pose estimate `estimate`, and
/// the edges that are not candidates there.
pub fn candidate_sites(
    scenario: &TactileScenario,
    model: &ObjectModel,
    estimate: &Pose,
) -> (Vec<Site>, Vec<InvalidSite>) {
    let cfg = &scenario.sites;
    let mut sites = Vec::new();
    let mut invalid = Vec::new();
    if cfg.vertices {
        for (k, v) in model.vertices.iter().enumerate() {
            sites.push(Site { label: format!("vertex {k}"), kind: SiteKind::Point { x_m: *v } });
        }
    }
    for (k, x_m) in surface_samples(model, cfg.surface_samples, cfg.seed).into_iter().enumerate() {
        sites.push(Site { label: format!("surface {k}"), kind: SiteKind::Point { x_m } });
    }
    if cfg.edges {
        for &[a, b] in &model.edges {
            let label = format!("edge {a}-{b}");
            match edge_params(&model.vertices[a], &model.vertices[b], cfg.edge_min_cos)
                .and_then(|p| edge_world_check(estimate, &p, cfg.edge_min_cos).map(|()| p))
            {
                Ok(params) => sites.push(Site { label, kind: SiteKind::Edge { vertices: [a, b], params } }),
                Err(reason) => invalid.push(InvalidSite { label, reason }),
            }
        }
    }
    (sites, invalid)
}

/// The tactile observation of `site` at pose `y` (eq. 40 or 45–47).
pub fn observe_site(site: &Site, y: &Pose, min_cos: f64) -> std::result::Result<Linearised, EdgeDegeneracy> {
    match &site.kind {
        SiteKind::Point { x_m } => Ok(tactile_point(y, x_m)),
        SiteKind::Edge { params, .. } => tactile_edge(y, params, min_cos),
    }
}
