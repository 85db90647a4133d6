//! The truth simulator of the closed loop: the objects' true motion (eq. 10
//! with process noise from `Q`, reflected by the walls) and each camera's
//! unlabelled detections of what is truly in its view (eq. 34).

use crate::generate::normal;
use crate::model::arm::camera_pose;
use crate::model::camera::observe;
use crate::model::motion::{matrix4, reflect_state, transition};
use crate::scenario::Scenario;
use rand_chacha::ChaCha8Rng;
use rand_core::SeedableRng;

/// The streams of run `run`: (truth and noise, policy).
pub(super) fn streams(seed: u64, run: usize) -> (ChaCha8Rng, ChaCha8Rng) {
    let mut a = ChaCha8Rng::seed_from_u64(seed);
    a.set_stream(2 * run as u64);
    let mut b = ChaCha8Rng::seed_from_u64(seed);
    b.set_stream(2 * run as u64 + 1);
    (a, b)
}

/// The initial truth: each object's given `truth`, or a draw from its
/// estimate's distribution `N(x̂, P)` (four normals drawn either way).
pub(super) fn initial_truth(scenario: &Scenario, rng: &mut ChaCha8Rng) -> Vec<[f64; 4]> {
    scenario
        .objects
        .iter()
        .map(|o| {
            let z: [f64; 4] = std::array::from_fn(|_| normal(rng));
            o.truth.unwrap_or_else(|| {
                let l = nalgebra::Cholesky::new(matrix4(&o.covariance)).expect("validated covariance").unpack();
                (nalgebra::Vector4::from(o.mean) + l * nalgebra::Vector4::from(z)).into()
            })
        })
        .collect()
}

/// One step of the truth: eq. 10 with velocity noise `q`, reflected by the walls.
pub(super) fn move_truth(scenario: &Scenario, truth: &mut [[f64; 4]], rng: &mut ChaCha8Rng) {
    let f = transition(scenario.dt, scenario.motion.damping);
    let q = scenario.motion.velocity_noise;
    for t in truth.iter_mut() {
        let w = [normal(rng) * q, normal(rng) * q];
        let mut x: [f64; 4] = (f * nalgebra::Vector4::from(*t)).into();
        x[2] += w[0];
        x[3] += w[1];
        reflect_state(&mut x, None, &scenario.walls);
        fold_inside(&mut x, &scenario.walls);
        *t = x;
    }
}

/// Each sensor's detections `(z, true object)`, sorted by value (the tracker
/// sees them unlabelled); a noise draw for every sensor–object pair, seen or not.
pub(super) fn measure(
    scenario: &Scenario,
    joints: &[[f64; 3]],
    truth: &[[f64; 4]],
    rng: &mut ChaCha8Rng,
) -> Vec<Vec<(f64, usize)>> {
    let mut detections: Vec<Vec<(f64, usize)>> = vec![Vec::new(); scenario.sensors.len()];
    for (j, sensor) in scenario.sensors.iter().enumerate() {
        let pose = camera_pose(sensor, joints[j]);
        for (i, t) in truth.iter().enumerate() {
            let v = normal(rng);
            if let Some(o) = observe(&sensor.camera, &pose, [t[0], t[1]]) {
                detections[j].push((o.h + o.variance.sqrt() * v, i));
            }
        }
        detections[j].sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    detections
}

pub(super) fn position_error(t: &[f64; 4], e: &[f64; 4]) -> f64 {
    ((t[0] - e[0]).powi(2) + (t[1] - e[1]).powi(2)).sqrt()
}

/// Brings a true state that one mirror left outside the walls (a step longer
/// than the box, from a large velocity noise) back inside, as a point
/// bouncing between the walls would be: the position unfolded modulo twice
/// the width, the velocity negated once per wall crossed. A state inside is
/// left exactly as it is (the one mirror of [`reflect_state`] is the same
/// map, rounded as SPEC 1.1's formula).
fn fold_inside(x: &mut [f64; 4], walls: &[f64; 4]) {
    for axis in 0..2 {
        let (lo, hi) = (walls[axis], walls[axis + 2]);
        if (lo..=hi).contains(&x[axis]) {
            continue;
        }
        let width = hi - lo;
        let crossings = ((x[axis] - lo) / width).floor();
        let r = ((x[axis] - lo) - crossings * width).clamp(0.0, width);
        let odd = crossings.rem_euclid(2.0) == 1.0;
        x[axis] = if odd { hi - r } else { lo + r }.clamp(lo, hi);
        if odd {
            x[axis + 2] = -x[axis + 2];
        }
    }
}
