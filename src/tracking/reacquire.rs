//! Tracking that lasts (beyond the paper): the tracker notices a lost track
//! from what it sees alone, keeps a search density for it, and starts it
//! again from detections that no healthy track takes. The planner scores the
//! density through the search term (docs/design/reacquisition.md).
//!
//! * **Loss test.** A healthy track whose predicted position lies well
//!   inside a camera's view (`|h| ≤ 0.8 w`, `η > 2·min_depth`) and which no
//!   detection updates, [`Reacquire::miss_steps`] steps in a row, is
//!   declared lost; so is one whose position standard deviation exceeds a
//!   quarter of the box (it is no longer an estimate of anything).
//! * **Search density.** A lost track's position density lives on a
//!   `G × G` grid of cells over the box ([`Density`]). At the loss it is half
//!   the track's Gaussian (its position covariance widened by a cell), half
//!   uniform. Every step it diffuses towards uniform (`ρ = 1 − e^{−Δt/τ}`,
//!   [`DIFFUSION_SECONDS`]) and takes the negative information of every
//!   view: a cell whose centre a camera sees keeps `1 − P_D` of its mass.
//! * **Re-initialisation.** Detections that no healthy track takes become
//!   candidate positions: two cameras' detections triangulated where their
//!   rays cross inside the box, or one detection's ray at its point of
//!   highest density. Candidates within [`HEALTHY_CLEARANCE`] of a healthy
//!   estimate are dropped (that object is tracked). Lost tracks take the
//!   candidates by the least-cost assignment, the cost of a pair being
//!   `−ln` of the track's density at the candidate; a triangulated
//!   candidate costs [`TRIANGULATED_BONUS`] less.

use crate::model::arm::camera_pose;
use crate::model::camera::Frame;
use crate::scenario::{Scenario, SearchTarget};
use crate::tracking::tracker::{Track, hungarian};

/// Probability that a camera detects an object at a cell centre it sees
/// (below 1: the cell is wider than its centre).
pub const DETECTION_PROBABILITY: f64 = 0.9;
/// Time constant `τ` of the density's diffusion towards uniform, in seconds.
pub const DIFFUSION_SECONDS: f64 = 2.0;
/// Candidates nearer than this to a healthy estimate do not re-initialise.
pub const HEALTHY_CLEARANCE: f64 = 0.08;
/// How much cheaper (in `−ln` density) a triangulated candidate is.
pub const TRIANGULATED_BONUS: f64 = 3.0;

/// Candidates past which re-initialisation keeps only each lost track's
/// cheapest before the assignment (its cost matrix is square in them).
pub const MAX_ASSIGNED_CANDIDATES: usize = 1024;
/// Velocity standard deviation of a re-initialised track.
pub const REINIT_SPEED: f64 = 0.3;

/// Settings of the loss test and the search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reacquire {
    /// Whether tracks can be declared lost and searched for (off: the
    /// paper's loop of Fig. 2).
    pub enabled: bool,
    /// Steps in a row a track predicted well inside a view may go undetected
    /// before it is declared lost (`K ≥ 1`).
    pub miss_steps: u32,
    /// Cells per side of the search grid.
    pub grid: usize,
    /// Steps a track may go without any update, wherever it is predicted,
    /// before it is declared lost (`0`: never for this reason).
    pub unseen_steps: u32,
}

impl Default for Reacquire {
    fn default() -> Reacquire {
        Reacquire { enabled: true, miss_steps: 2, grid: 10, unseen_steps: 20 }
    }
}

/// A lost track's position density over the grid of cells of the box.
#[derive(Debug, Clone, PartialEq)]
pub struct Density {
    /// Cell weights, row-major from `(xmin, ymin)`, summing to 1.
    pub weights: Vec<f64>,
    grid: usize,
}

impl Density {
    /// Half `N(x̂, P_pp + cell² I)`, half uniform, over the cells of `walls`.
    pub fn at_loss(track: &Track, walls: &[f64; 4], grid: usize) -> Density {
        let cell = ((walls[2] - walls[0]) / grid as f64).max((walls[3] - walls[1]) / grid as f64);
        let (a, b, d) = (track.cov[0][0] + cell * cell, track.cov[0][1], track.cov[1][1] + cell * cell);
        let det = a * d - b * b;
        let mut weights: Vec<f64> = (0..grid * grid)
            .map(|k| {
                let c = centre(walls, grid, k);
                let (dx, dy) = (c[0] - track.mean[0], c[1] - track.mean[1]);
                let m = (d * dx * dx - 2.0 * b * dx * dy + a * dy * dy) / det;
                if m.is_finite() { (-0.5 * m).exp() } else { 0.0 }
            })
            .collect();
        let gauss: f64 = weights.iter().sum();
        let uniform = 0.5 / (grid * grid) as f64;
        for w in &mut weights {
            *w = if gauss > 0.0 { 0.5 * *w / gauss } else { 0.0 } + uniform;
        }
        let mut out = Density { weights, grid };
        out.normalise();
        out
    }

    /// One step of motion: `w ← (1 − ρ) w + ρ / G²`.
    pub fn diffuse(&mut self, dt: f64) {
        let rho = 1.0 - (-dt / DIFFUSION_SECONDS).exp();
        let uniform = rho / self.weights.len() as f64;
        for w in &mut self.weights {
            *w = (1.0 - rho) * *w + uniform;
        }
    }

    /// The negative information of the cameras at `joints`: a cell whose
    /// centre a camera sees keeps `1 − P_D` of its weight, per camera.
    pub fn unseen_by(&mut self, scenario: &Scenario, joints: &[[f64; 3]]) {
        for (sensor, q) in scenario.sensors.iter().zip(joints) {
            let frame = Frame::new(&camera_pose(sensor, *q));
            for (k, w) in self.weights.iter_mut().enumerate() {
                if frame.sees(&sensor.camera, centre(&scenario.walls, self.grid, k)) {
                    *w *= 1.0 - DETECTION_PROBABILITY;
                }
            }
        }
        self.normalise();
    }

    /// The weight of the cell holding `o` (0 outside the box).
    pub fn at(&self, walls: &[f64; 4], o: [f64; 2]) -> f64 {
        cell_of(walls, self.grid, o).map_or(0.0, |k| self.weights[k])
    }

    /// The density as the planner's search target: the cell centres and
    /// their weights (cells below 10⁻⁴ left out).
    pub fn target(&self, walls: &[f64; 4]) -> SearchTarget {
        let points = (self.weights.iter().enumerate())
            .filter(|(_, w)| **w >= 1e-4)
            .map(|(k, &w)| {
                let c = centre(walls, self.grid, k);
                [c[0], c[1], w * (1.0 - 1e-12)]
            })
            .collect();
        SearchTarget { points }
    }

    fn normalise(&mut self) {
        let total: f64 = self.weights.iter().sum();
        if total > 0.0 && total.is_finite() {
            for w in &mut self.weights {
                *w /= total;
            }
        } else {
            let u = 1.0 / self.weights.len() as f64;
            self.weights.iter_mut().for_each(|w| *w = u);
        }
    }
}

/// The centre of cell `k` of the `grid × grid` cells of `walls`.
fn centre(walls: &[f64; 4], grid: usize, k: usize) -> [f64; 2] {
    let (cx, cy) = ((k % grid) as f64 + 0.5, (k / grid) as f64 + 0.5);
    let g = grid as f64;
    [walls[0] + (walls[2] - walls[0]) * cx / g, walls[1] + (walls[3] - walls[1]) * cy / g]
}

/// The cell holding `o`, if it lies in the box.
fn cell_of(walls: &[f64; 4], grid: usize, o: [f64; 2]) -> Option<usize> {
    let fx = (o[0] - walls[0]) / (walls[2] - walls[0]);
    let fy = (o[1] - walls[1]) / (walls[3] - walls[1]);
    if !(0.0..=1.0).contains(&fx) || !(0.0..=1.0).contains(&fy) {
        return None;
    }
    let g = grid as f64;
    let (ix, iy) = (((fx * g) as usize).min(grid - 1), ((fy * g) as usize).min(grid - 1));
    Some(iy * grid + ix)
}

/// What the loss test watches of one track.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Health {
    /// `Some` while the track is lost: its search density.
    pub lost: Option<Density>,
    /// Steps in a row the track was predicted well inside a view and not updated.
    pub misses: u32,
    /// Steps in a row without any update.
    pub unseen: u32,
}

impl Health {
    /// Whether the track is lost.
    pub fn is_lost(&self) -> bool {
        self.lost.is_some()
    }
}

/// Whether `track`'s prediction lies well inside some camera's view at
/// `joints` (`|h| ≤ 0.8 w`, `η > 2·min_depth`).
pub fn expected_in_view(scenario: &Scenario, joints: &[[f64; 3]], track: &Track) -> bool {
    scenario.sensors.iter().zip(joints).any(|(sensor, q)| {
        let cam = sensor.camera;
        let pose = camera_pose(sensor, *q);
        let (eta, xi) = crate::model::camera::camera_frame(&pose, [track.mean[0], track.mean[1]]);
        eta > 2.0 * cam.min_depth && (cam.focal_length * xi / eta).abs() <= 0.8 * cam.half_width
    })
}

/// Whether `track`'s position is too vague to be an estimate: its largest
/// position standard deviation above a quarter of the box's smaller side.
pub fn too_vague(track: &Track, walls: &[f64; 4]) -> bool {
    let (a, b, d) = (track.cov[0][0], track.cov[0][1], track.cov[1][1]);
    let largest = 0.5 * (a + d) + (0.25 * (a - d) * (a - d) + b * b).sqrt();
    let side = (walls[2] - walls[0]).min(walls[3] - walls[1]);
    !(largest <= (0.25 * side).powi(2))
}

/// One candidate position from unclaimed detections.
#[derive(Debug, Clone, PartialEq)]
struct Candidate {
    position: [f64; 2],
    /// Position covariance `[p00, p01, p11]`.
    cov: [f64; 3],
    /// The detections it uses: (sensor, index into that sensor's unclaimed).
    uses: Vec<(usize, usize)>,
    triangulated: bool,
}

/// The ray of detection `z` from camera `sensor` at joints `q`: origin and
/// direction `u = e_f − (z/f) e_l` (so that `η` along it is the parameter).
fn ray(scenario: &Scenario, sensor: usize, q: [f64; 3], z: f64) -> ([f64; 2], [f64; 2]) {
    let s = &scenario.sensors[sensor];
    let pose = camera_pose(s, q);
    let (sn, cs) = pose.heading.sin_cos();
    let (e_f, e_l) = ([cs, sn], [-sn, cs]);
    let k = z / s.camera.focal_length;
    (pose.position, [e_f[0] - k * e_l[0], e_f[1] - k * e_l[1]])
}

fn inside(walls: &[f64; 4], o: [f64; 2]) -> bool {
    (walls[0]..=walls[2]).contains(&o[0]) && (walls[1]..=walls[3]).contains(&o[1])
}

/// Re-initialises lost tracks from the detections no healthy track took
/// (`unclaimed[j]`: sensor `j`'s values), as the module docs say. Returns
/// the tracks started again.
pub fn reinitialise(
    scenario: &Scenario,
    joints: &[[f64; 3]],
    unclaimed: &[Vec<f64>],
    tracks: &mut [Track],
    health: &mut [Health],
) -> Vec<usize> {
    let lost: Vec<usize> = (0..tracks.len()).filter(|&i| health[i].is_lost()).collect();
    if lost.is_empty() || unclaimed.iter().all(|u| u.is_empty()) {
        return Vec::new();
    }
    let walls = &scenario.walls;
    let healthy: Vec<[f64; 2]> =
        (0..tracks.len()).filter(|&i| !health[i].is_lost()).map(|i| [tracks[i].mean[0], tracks[i].mean[1]]).collect();
    let clear = |o: [f64; 2]| {
        healthy.iter().all(|h| ((h[0] - o[0]).powi(2) + (h[1] - o[1]).powi(2)).sqrt() > HEALTHY_CLEARANCE)
    };
    let mut candidates = Vec::new();
    // Two cameras: where the rays cross, in front of both, inside the box,
    // at an angle of at least 10° (sin² ≥ 0.03).
    for a in 0..unclaimed.len() {
        for b in a + 1..unclaimed.len() {
            for (ka, &za) in unclaimed[a].iter().enumerate() {
                for (kb, &zb) in unclaimed[b].iter().enumerate() {
                    let (pa, ua) = ray(scenario, a, joints[a], za);
                    let (pb, ub) = ray(scenario, b, joints[b], zb);
                    let det = -ua[0] * ub[1] + ua[1] * ub[0];
                    let norms = (ua[0] * ua[0] + ua[1] * ua[1]) * (ub[0] * ub[0] + ub[1] * ub[1]);
                    if det * det < 0.03 * norms {
                        continue;
                    }
                    let (dx, dy) = (pb[0] - pa[0], pb[1] - pa[1]);
                    let ta = (-dx * ub[1] + dy * ub[0]) / det;
                    let tb = (ua[0] * dy - ua[1] * dx) / det;
                    let o = [pa[0] + ta * ua[0], pa[1] + ta * ua[1]];
                    let depth_ok =
                        ta > scenario.sensors[a].camera.min_depth && tb > scenario.sensors[b].camera.min_depth;
                    if depth_ok && inside(walls, o) && clear(o) {
                        let v = 0.02f64.powi(2);
                        candidates.push(Candidate {
                            position: o,
                            cov: [v, 0.0, v],
                            uses: vec![(a, ka), (b, kb)],
                            triangulated: true,
                        });
                    }
                }
            }
        }
    }
    // One camera: the point of its ray inside the box where the lost
    // tracks' density is highest, long along the ray.
    let width = (walls[2] - walls[0]).max(walls[3] - walls[1]);
    for (j, zs) in unclaimed.iter().enumerate() {
        for (k, &z) in zs.iter().enumerate() {
            let (p, u) = ray(scenario, j, joints[j], z);
            let norm = (u[0] * u[0] + u[1] * u[1]).sqrt();
            let mut best: Option<(f64, [f64; 2])> = None;
            for s in 1..=200 {
                let t = scenario.sensors[j].camera.min_depth + 2.0 * width * s as f64 / 200.0 / norm;
                let o = [p[0] + t * u[0], p[1] + t * u[1]];
                if !inside(walls, o) || !clear(o) {
                    continue;
                }
                let d: f64 = lost.iter().map(|&i| health[i].lost.as_ref().map_or(0.0, |g| g.at(walls, o))).sum();
                if best.is_none_or(|(b, _)| d > b) {
                    best = Some((d, o));
                }
            }
            if let Some((_, o)) = best {
                let along = [u[0] / norm, u[1] / norm];
                let (va, vc) = (0.15f64.powi(2), 0.02f64.powi(2));
                let cov = [
                    va * along[0] * along[0] + vc * along[1] * along[1],
                    (va - vc) * along[0] * along[1],
                    va * along[1] * along[1] + vc * along[0] * along[0],
                ];
                candidates.push(Candidate { position: o, cov, uses: vec![(j, k)], triangulated: false });
            }
        }
    }
    if candidates.is_empty() {
        return Vec::new();
    }
    // Least-cost assignment of lost tracks to candidates (square, padded
    // with "no candidate" at a cost above every real pair).
    let cost_of = |i: usize, c: &Candidate| {
        let d = health[i].lost.as_ref().map_or(0.0, |g| g.at(walls, c.position));
        -(d + 1e-9).ln() - if c.triangulated { TRIANGULATED_BONUS } else { 0.0 }
    };
    if candidates.len() > MAX_ASSIGNED_CANDIDATES {
        // Thousands of cameras give as many candidates, and a square cost
        // matrix of them would not fit in memory. Some optimal assignment
        // gives each of the k lost tracks one of its k cheapest candidates
        // (were a track's candidate outside them, one of its k cheapest is
        // free, and cheaper), so only those are kept, in their order.
        let k = lost.len();
        let mut keep = vec![false; candidates.len()];
        for &i in &lost {
            let mut order: Vec<(f64, usize)> =
                candidates.iter().enumerate().map(|(c, cand)| (cost_of(i, cand), c)).collect();
            let k = k.min(order.len());
            order.select_nth_unstable_by(k - 1, |a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            for &(_, c) in &order[..k] {
                keep[c] = true;
            }
        }
        let mut c = 0;
        candidates.retain(|_| {
            c += 1;
            keep[c - 1]
        });
    }
    let size = lost.len().max(candidates.len());
    let none = 1e6;
    let mut cost = vec![none; size * size];
    for (r, &i) in lost.iter().enumerate() {
        for (c, cand) in candidates.iter().enumerate() {
            cost[r * size + c] = cost_of(i, cand);
        }
    }
    let col_of_row = hungarian(&cost, size);
    // Take the assigned pairs cheapest first; a detection starts one track.
    let mut pairs: Vec<(f64, usize, usize)> = (0..lost.len())
        .filter(|&r| col_of_row[r] < candidates.len())
        .map(|r| (cost[r * size + col_of_row[r]], lost[r], col_of_row[r]))
        .collect();
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut used: Vec<(usize, usize)> = Vec::new();
    let mut started = Vec::new();
    for (_, i, c) in pairs {
        let cand = &candidates[c];
        if cand.uses.iter().any(|u| used.contains(u)) {
            continue;
        }
        used.extend(&cand.uses);
        let v = REINIT_SPEED * REINIT_SPEED;
        tracks[i] = Track {
            mean: [cand.position[0], cand.position[1], 0.0, 0.0],
            cov: [
                [cand.cov[0], cand.cov[1], 0.0, 0.0],
                [cand.cov[1], cand.cov[2], 0.0, 0.0],
                [0.0, 0.0, v, 0.0],
                [0.0, 0.0, 0.0, v],
            ],
        };
        health[i] = Health::default();
        started.push(i);
    }
    started
}

/// What the loss test and the re-initialisation did in one step.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Changes {
    /// Tracks declared lost.
    pub declared: Vec<usize>,
    /// Lost tracks started again.
    pub restarted: Vec<usize>,
}

/// What the tracker saw in one step, for [`health_step`].
pub struct Seen<'a> {
    /// The joints the cameras measured from.
    pub joints: &'a [[f64; 3]],
    /// The tracks before the update (the prediction).
    pub predicted: &'a [Track],
    /// Whether a detection updated each track.
    pub updated: &'a [bool],
    /// Each sensor's detections that no healthy track took.
    pub unclaimed: &'a [Vec<f64>],
}

/// The tracker's health step after its update (module docs).
pub fn health_step(
    scenario: &Scenario,
    settings: &Reacquire,
    seen: &Seen<'_>,
    tracks: &mut [Track],
    health: &mut [Health],
) -> Changes {
    let Seen { joints, predicted, updated, unclaimed } = *seen;
    let mut changes = Changes::default();
    if !settings.enabled {
        return changes;
    }
    for i in 0..tracks.len() {
        if let Some(density) = &mut health[i].lost {
            density.diffuse(scenario.dt);
            continue;
        }
        let h = &mut health[i];
        if updated[i] {
            (h.misses, h.unseen) = (0, 0);
        } else {
            h.unseen += 1;
            if expected_in_view(scenario, joints, &predicted[i]) {
                h.misses += 1;
            }
        }
        let unseen = settings.unseen_steps > 0 && h.unseen >= settings.unseen_steps;
        if h.misses >= settings.miss_steps || unseen || too_vague(&tracks[i], &scenario.walls) {
            h.lost = Some(Density::at_loss(&tracks[i], &scenario.walls, settings.grid));
            (h.misses, h.unseen) = (0, 0);
            changes.declared.push(i);
        }
    }
    changes.restarted = reinitialise(scenario, joints, unclaimed, tracks, health);
    for h in health.iter_mut() {
        if let Some(density) = &mut h.lost {
            density.unseen_by(scenario, joints);
        }
    }
    changes
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper() -> Scenario {
        Scenario::from_json(crate::bench::PAPER_SCENARIO).unwrap()
    }

    #[test]
    fn cells_and_centres_agree() {
        let walls = [0.0, -1.0, 2.0, 1.0];
        for k in 0..100 {
            assert_eq!(cell_of(&walls, 10, centre(&walls, 10, k)), Some(k));
        }
        assert_eq!(cell_of(&walls, 10, [2.0, 1.0]), Some(99));
        assert_eq!(cell_of(&walls, 10, [2.1, 0.0]), None);
    }

    #[test]
    fn a_density_sums_to_one_loses_mass_where_seen_and_diffuses_back() {
        let s = paper();
        let t = Track {
            mean: [0.5, 0.5, 0.0, 0.0],
            cov: [[1e-3, 0.0, 0.0, 0.0], [0.0, 1e-3, 0.0, 0.0], [0.0; 4], [0.0; 4]],
        };
        let mut d = Density::at_loss(&t, &s.walls, 10);
        assert!((d.weights.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert!(d.at(&s.walls, [0.5, 0.5]) > d.at(&s.walls, [0.05, 0.05]));
        let joints: Vec<[f64; 3]> = s.sensors.iter().map(|x| x.joints).collect();
        let seen: Vec<usize> = (0..100)
            .filter(|&k| {
                s.sensors.iter().any(|x| Frame::new(&camera_pose(x, x.joints)).sees(&x.camera, centre(&s.walls, 10, k)))
            })
            .collect();
        assert!(!seen.is_empty() && seen.len() < 100, "the paper's cameras see part of the box");
        let before: f64 = seen.iter().map(|&k| d.weights[k]).sum();
        d.unseen_by(&s, &joints);
        let after: f64 = seen.iter().map(|&k| d.weights[k]).sum();
        // Each view keeps 1 − P_D of what it sees: the odds of the seen
        // cells against the rest fall at least tenfold.
        let odds = |m: f64| m / (1.0 - m);
        assert!(
            odds(after) <= (1.0 - DETECTION_PROBABILITY) * odds(before) * (1.0 + 1e-12),
            "{after} against {before}"
        );
        for _ in 0..2000 {
            d.diffuse(s.dt);
        }
        assert!(d.weights.iter().all(|&w| (w - 0.01).abs() < 1e-3), "diffuses to uniform");
        let target = d.target(&s.walls);
        assert_eq!(target.points.len(), 100);
        assert!(target.points.iter().map(|p| p[2]).sum::<f64>() <= 1.0);
    }

    /// Two cameras' detections of one point triangulate to it, one camera's
    /// detection lands on its own ray; neither lands on a healthy track.
    #[test]
    fn reinitialisation_triangulates_and_follows_the_ray() {
        let s = paper();
        let joints: Vec<[f64; 3]> = s.sensors.iter().map(|x| x.joints).collect();
        let point = [0.55, 0.6];
        let z: Vec<f64> = (0..2)
            .map(|j| {
                crate::model::camera::observe(&s.sensors[j].camera, &camera_pose(&s.sensors[j], joints[j]), point)
                    .expect("the paper's cameras both see the middle")
                    .h
            })
            .collect();
        let vague =
            Track { mean: [0.2, 0.2, 0.0, 0.0], cov: [[0.1, 0.0, 0.0, 0.0], [0.0, 0.1, 0.0, 0.0], [0.0; 4], [0.0; 4]] };
        let lost = || Health { lost: Some(Density::at_loss(&vague, &s.walls, 10)), ..Health::default() };
        let mut tracks = vec![vague];
        let mut health = vec![lost()];
        let started = reinitialise(&s, &joints, &[vec![z[0]], vec![z[1]]], &mut tracks, &mut health);
        assert_eq!(started, vec![0]);
        assert!((tracks[0].mean[0] - point[0]).abs() < 1e-9 && (tracks[0].mean[1] - point[1]).abs() < 1e-9);
        assert!(!health[0].is_lost());
        // One camera: the new mean projects to the detection.
        let (mut tracks, mut health) = (vec![vague], vec![lost()]);
        reinitialise(&s, &joints, &[vec![z[0]], vec![]], &mut tracks, &mut health);
        let h = crate::model::camera::observe(
            &s.sensors[0].camera,
            &camera_pose(&s.sensors[0], joints[0]),
            [tracks[0].mean[0], tracks[0].mean[1]],
        )
        .unwrap()
        .h;
        assert!((h - z[0]).abs() < 1e-9, "{h} against {}", z[0]);
        // A healthy track on the point: the lost one starts elsewhere on a ray.
        let on_point = Track { mean: [point[0], point[1], 0.0, 0.0], ..vague };
        let (mut tracks, mut health) = (vec![vague, on_point], vec![lost(), Health::default()]);
        reinitialise(&s, &joints, &[vec![z[0]], vec![z[1]]], &mut tracks, &mut health);
        let gap = ((tracks[0].mean[0] - point[0]).powi(2) + (tracks[0].mean[1] - point[1]).powi(2)).sqrt();
        assert!(health[0].is_lost() || gap > HEALTHY_CLEARANCE, "{gap}");
    }

    /// Thousands of cameras each with an unclaimed detection give more
    /// candidates than a square cost matrix of them can hold (the fuzz test
    /// met 890 GB at 2 000-odd sensors): only each lost track's cheapest
    /// are assigned, and the track still starts on the point all the rays
    /// cross, as with two cameras.
    #[test]
    fn reinitialisation_over_thousands_of_cameras_is_bounded() {
        let mut s = paper();
        let point = [0.55, 0.6];
        s.sensors = (0..1500).map(|j| s.sensors[j % 2].clone()).collect();
        let joints: Vec<[f64; 3]> = s.sensors.iter().map(|x| x.joints).collect();
        let z: Vec<Vec<f64>> = (0..s.sensors.len())
            .map(|j| {
                let o =
                    crate::model::camera::observe(&s.sensors[j].camera, &camera_pose(&s.sensors[j], joints[j]), point);
                vec![o.expect("the paper's cameras both see the middle").h]
            })
            .collect();
        let vague =
            Track { mean: [0.2, 0.2, 0.0, 0.0], cov: [[0.1, 0.0, 0.0, 0.0], [0.0, 0.1, 0.0, 0.0], [0.0; 4], [0.0; 4]] };
        let mut tracks = vec![vague, vague];
        let lost = || Health { lost: Some(Density::at_loss(&vague, &s.walls, 10)), ..Health::default() };
        let mut health = vec![lost(), lost()];
        let started = reinitialise(&s, &joints, &z, &mut tracks, &mut health);
        assert!(!started.is_empty());
        let gap =
            ((tracks[started[0]].mean[0] - point[0]).powi(2) + (tracks[started[0]].mean[1] - point[1]).powi(2)).sqrt();
        assert!(gap < 1e-6, "{gap}");
    }
}
