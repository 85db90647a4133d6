//! Planar 3-joint arm kinematics and the discretised joint-angle candidates
//! of the next step (SPEC 1.2–1.3, paper Section IV).

use crate::scenario::Sensor;

/// Where a hand-eye camera sits and where it looks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraPose {
    /// Camera position `p` (the arm tip).
    pub position: [f64; 2],
    /// Heading `θ3` of the last link, the optical axis.
    pub heading: f64,
}

impl CameraPose {
    /// Forward axis `e_f = (cos θ3, sin θ3)`.
    pub fn forward(&self) -> [f64; 2] {
        [self.heading.cos(), self.heading.sin()]
    }
}

/// Forward kinematics (SPEC 1.2): `θ1 = β + q1`, `θ2 = θ1 + q2`, `θ3 = θ2 + q3`,
/// `p = b + Σ l_k (cos θ_k, sin θ_k)`.
///
/// ```
/// use activesense::model::arm::forward_kinematics;
/// let pose = forward_kinematics([0.0, 0.0], std::f64::consts::FRAC_PI_2, [0.1, 0.2, 0.3], [0.0; 3]);
/// assert!(pose.position[0].abs() < 1e-15 && (pose.position[1] - 0.6).abs() < 1e-15);
/// ```
pub fn forward_kinematics(base: [f64; 2], heading: f64, links: [f64; 3], q: [f64; 3]) -> CameraPose {
    let (points, heading) = joint_points(base, heading, links, q);
    CameraPose { position: points[3], heading }
}

/// The base, the two elbows and the tip of the arm, and the last link's
/// heading `θ3` (the kinematics of [`forward_kinematics`], for drawing).
pub fn joint_points(base: [f64; 2], heading: f64, links: [f64; 3], q: [f64; 3]) -> ([[f64; 2]; 4], f64) {
    let mut theta = heading;
    let mut points = [base; 4];
    for k in 0..3 {
        theta += q[k];
        let (s, c) = theta.sin_cos();
        points[k + 1] = [points[k][0] + links[k] * c, points[k][1] + links[k] * s];
    }
    (points, theta)
}

/// The pose of `sensor`'s camera at joint angles `q`.
pub fn camera_pose(sensor: &Sensor, q: [f64; 3]) -> CameraPose {
    forward_kinematics(sensor.base, sensor.base_heading, sensor.links, q)
}

pub use crate::scenario::tracking::{Candidate, candidate_joints};

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::Camera;
    use crate::scenario::CandidateGrid;

    fn sensor(limits: Option<[[f64; 2]; 3]>) -> Sensor {
        Sensor {
            base: [0.0, 0.0],
            base_heading: 0.0,
            links: [1.0, 1.0, 1.0],
            joints: [0.0, 0.0, 0.0],
            joint_limits: limits,
            camera: Camera { focal_length: 1.0, c1: 0.01, c2: 0.0, half_width: 1.0, min_depth: 1e-3 },
        }
    }

    #[test]
    fn kinematics_of_a_folded_arm() {
        // q = (90°, -90°, 90°): up one link, right one link, up one link.
        let h = std::f64::consts::FRAC_PI_2;
        let p = forward_kinematics([1.0, 2.0], 0.0, [1.0, 2.0, 3.0], [h, -h, h]);
        assert!((p.position[0] - 3.0).abs() < 1e-14);
        assert!((p.position[1] - 6.0).abs() < 1e-14);
        assert!((p.heading - h).abs() < 1e-15);
    }

    #[test]
    fn candidate_order_and_index_formula() {
        let grid = CandidateGrid { pitch_deg: 5.0, max_pitches: 4 };
        let c = candidate_joints(&sensor(None), &grid);
        assert_eq!(c.len(), 729);
        for (idx, cand) in c.iter().enumerate() {
            let k = cand.steps.map(|k| (k + 4) as usize);
            assert_eq!(idx, (k[0] * 9 + k[1]) * 9 + k[2]);
            for j in 0..3 {
                assert!((cand.joints[j] - cand.steps[j] as f64 * 5f64.to_radians()).abs() < 1e-15);
            }
        }
    }

    #[test]
    fn joint_limits_drop_candidates_inclusively() {
        let grid = CandidateGrid { pitch_deg: 10.0, max_pitches: 2 };
        // Joint 1 limited to [0, 10°] (inclusive: k1 ∈ {0, 1}), joint 3 to ≥ 0.
        let lim = [[0.0, 10f64.to_radians()], [-1.0, 1.0], [0.0, 1.0]];
        let c = candidate_joints(&sensor(Some(lim)), &grid);
        assert_eq!(c.len(), 2 * 5 * 3);
        assert!(c.iter().all(|c| (0..=1).contains(&c.steps[0]) && c.steps[2] >= 0));
        // Still lexicographic.
        assert!(c.windows(2).all(|w| w[0].steps < w[1].steps));
        let none = candidate_joints(&sensor(Some([[2.0, 3.0], [-1.0, 1.0], [-1.0, 1.0]])), &grid);
        assert!(none.is_empty());
    }
}
