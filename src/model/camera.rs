//! The 1-D hand-eye camera of paper Section IV: projection, visibility,
//! noise (eq. 34) and the analytic Jacobian (eq. 7, 22; SPEC 1.2).

use crate::model::arm::CameraPose;
use crate::scenario::Camera;

/// What a camera would see of an object at a predicted position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    /// Predicted image coordinate `h = −f ξ / η` (eq. 12, 34).
    pub h: f64,
    /// `∂h/∂(x, y)`; the velocity part of `H` is zero.
    pub grad: [f64; 2],
    /// Noise variance `R = (c1 + c2 h²)²` (eq. 34).
    pub variance: f64,
}

impl Observation {
    /// The full 1×4 Jacobian `H = [∂h/∂x, ∂h/∂y, 0, 0]`.
    pub fn jacobian(&self) -> [f64; 4] {
        [self.grad[0], self.grad[1], 0.0, 0.0]
    }

    /// `H P Hᵀ` for a 4×4 covariance `P` (only its position block matters).
    pub fn predicted_variance(&self, p: &[[f64; 4]; 4]) -> f64 {
        quad_form(self.grad, [p[0][0], p[0][1], p[1][1]])
    }
}

/// `v P vᵀ` for a 2-vector `v` and a packed symmetric `P = [p00, p01, p11]`.
#[inline]
fn quad_form(v: [f64; 2], p: [f64; 3]) -> f64 {
    v[0] * v[0] * p[0] + 2.0 * v[0] * v[1] * p[1] + v[1] * v[1] * p[2]
}

/// A camera pose ready to project points: its position and forward axis
/// `e_f = (cos θ3, sin θ3)`, from one `sin_cos` of the heading shared by
/// every object the pose looks at (SPEC 1.2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    position: [f64; 2],
    e_f: [f64; 2],
}

impl Frame {
    /// The frame of `pose`.
    #[inline]
    pub fn new(pose: &CameraPose) -> Frame {
        let (s, c) = pose.heading.sin_cos();
        Frame { position: pose.position, e_f: [c, s] }
    }

    /// Whether `camera` in this frame sees point `o` (SPEC 1.2's visibility:
    /// `η > min_depth` and `|h| ≤ half_width`), as [`observe`] decides it.
    #[inline]
    pub fn sees(&self, camera: &Camera, o: [f64; 2]) -> bool {
        let (eta, xi) = self.point(o);
        project_in_frame(camera, eta, xi, self.e_f).and_then(|obs| in_view(camera, obs)).is_some()
    }

    /// Depth `η = d · e_f` and lateral offset `ξ = d · e_l` of point `o`,
    /// `d = o − p`.
    #[inline]
    fn point(&self, o: [f64; 2]) -> (f64, f64) {
        let [c, s] = self.e_f;
        let d = [o[0] - self.position[0], o[1] - self.position[1]];
        (d[0] * c + d[1] * s, -d[0] * s + d[1] * c)
    }
}

/// Depth `η` and lateral offset `ξ` of point `o` in the camera frame, and
/// the forward axis `e_f`.
#[inline]
fn frame(pose: &CameraPose, o: [f64; 2]) -> (f64, f64, [f64; 2]) {
    let frame = Frame::new(pose);
    let (eta, xi) = frame.point(o);
    (eta, xi, frame.e_f)
}

/// Depth `η` and lateral offset `ξ` of point `o` in the camera frame.
#[inline]
pub fn camera_frame(pose: &CameraPose, o: [f64; 2]) -> (f64, f64) {
    let (eta, xi, _) = frame(pose, o);
    (eta, xi)
}

/// SPEC 1.2's `h`, `∂h/∂o = −(f/η²)(η e_l − ξ e_f)` and `R` at a point of
/// the camera frame (`e_l` is `e_f` turned by 90°).
#[inline]
fn linearise(camera: &Camera, eta: f64, xi: f64, e_f: [f64; 2]) -> Observation {
    let f = camera.focal_length;
    let h = -f * xi / eta;
    let e_l = [-e_f[1], e_f[0]];
    let k = -f / (eta * eta);
    let grad = [k * (eta * e_l[0] - xi * e_f[0]), k * (eta * e_l[1] - xi * e_f[1])];
    Observation { h, grad, variance: camera_variance(camera, h) }
}

/// Projects `o` whenever it is in front of the camera (`η > min_depth`),
/// with `∂h/∂o = −(f/η²)(η e_l − ξ e_f)` (SPEC 1.2), whether or not `h` falls
/// inside the image. The tracker linearises there; [`observe`] adds the
/// field-of-view test.
#[inline]
pub fn project(camera: &Camera, pose: &CameraPose, o: [f64; 2]) -> Option<Observation> {
    let (eta, xi, e_f) = frame(pose, o);
    project_in_frame(camera, eta, xi, e_f)
}

/// [`project`] at a point of the camera frame.
#[inline]
fn project_in_frame(camera: &Camera, eta: f64, xi: f64, e_f: [f64; 2]) -> Option<Observation> {
    (eta > camera.min_depth).then(|| linearise(camera, eta, xi, e_f))
}

/// Projects `o`: `Some` iff visible (`η > min_depth` and `|h| ≤ half_width`).
///
/// ```
/// use activesense::model::{arm::CameraPose, camera::observe};
/// use activesense::Camera;
/// let cam = Camera { focal_length: 1.0, c1: 0.01, c2: 0.0, half_width: 1.0, min_depth: 1e-3 };
/// let pose = CameraPose { position: [0.0, 0.0], heading: 0.0 };
/// let obs = observe(&cam, &pose, [2.0, 1.0]).unwrap();
/// assert_eq!(obs.h, -0.5);                           // −f ξ/η = −1/2
/// assert!(observe(&cam, &pose, [-2.0, 1.0]).is_none()); // behind the camera
/// ```
#[inline]
pub fn observe(camera: &Camera, pose: &CameraPose, o: [f64; 2]) -> Option<Observation> {
    project(camera, pose, o).and_then(|obs| in_view(camera, obs))
}

/// SPEC 1.2's field-of-view test: the projection if `|h| ≤ half_width`.
#[inline]
fn in_view(camera: &Camera, obs: Observation) -> Option<Observation> {
    (obs.h.abs() <= camera.half_width).then_some(obs)
}

/// The standard normal CDF `Φ(x) = erfc(−x/√2) / 2` (libm's `erfc`, accurate
/// in both tails).
///
/// Beyond ±8.3 standard deviations `Φ` is 0 or 1 to within half an ulp of
/// 1 (`1 − Φ(8.3) = 5.2·10⁻¹⁷`), and below −38.6 `erfc` underflows to 0, so
/// both sides return without calling `erfc` (the common case: an object well
/// inside the view, or far outside it).
#[inline]
pub fn normal_cdf(x: f64) -> f64 {
    if x > 8.3 {
        1.0
    } else if x < -38.6 {
        0.0
    } else {
        0.5 * libm::erfc(-x * std::f64::consts::FRAC_1_SQRT_2)
    }
}

/// `Φ(b) − Φ(a)` for `a ≤ b`, without cancellation: when both lie in the
/// upper tail it is computed as `Φ(−a) − Φ(−b)` from the two small tails.
/// Either way it is `Φ(hi) − Φ(lo)` with `lo < hi` (`hi ≤ 0` or `lo ≤ 0`).
///
/// Two shortcuts return what the subtraction gives, bit for bit, without
/// the second `erfc`:
///
/// * an interval reaching more than 8.3 standard deviations past both ends
///   (an object well inside the view: the common case) gives 1, since
///   `Φ(hi)` is 1 and `Φ(lo) ≤ Φ(−8.3) = 5.2·10⁻¹⁷ < 2⁻⁵⁴` (half the
///   spacing of the floats below 1), so `1 − Φ(lo)` rounds to 1;
/// * `Φ(lo)` below `Φ(hi) · 2⁻⁵⁵` is less than half the spacing of the
///   floats below `Φ(hi)` (for `Φ(hi)` in `[2ᵉ, 2ᵉ⁺¹)` that spacing is at
///   least `2ᵉ⁻⁵³`, and `Φ(hi) · 2⁻⁵⁵ < 2ᵉ⁻⁵⁴`), so `Φ(hi) − Φ(lo)` rounds to
///   `Φ(hi)`. That is decided from the Mills-ratio bound
///   `Φ(x) < φ(x)/|x|` (`x < 0`), taken twice over to cover the rounding of
///   both it and `erfc`, with one `exp` instead of an `erfc`: an object out
///   of view, whose far edge lies many of its (wide) spreads away.
#[inline]
pub fn normal_interval(a: f64, b: f64) -> f64 {
    if a < -8.3 && b > 8.3 {
        return 1.0;
    }
    let (hi, lo) = if a > 0.0 { (-a, -b) } else { (b, a) };
    let upper = normal_cdf(hi);
    // Above −37 `Φ(lo)` and the bound are normal numbers (Φ(−37) = 5.7·10⁻³⁰¹),
    // so the product with 2⁵⁶ is exact.
    if lo > -37.0 && lo < -8.3 && mills_bound(lo) * TWO_POW_56 < upper {
        return upper;
    }
    upper - normal_cdf(lo)
}

/// `2⁵⁶`: the `2⁻⁵⁵` of [`normal_interval`] with a factor 2 of margin.
const TWO_POW_56: f64 = (1u64 << 56) as f64;

/// `φ(x)/|x| = exp(−x²/2) / (|x| √(2π))`, an upper bound on `Φ(x)` for `x < 0`
/// (the Mills ratio; within 1.5 % of it below −8.3).
#[inline]
fn mills_bound(x: f64) -> f64 {
    const INV_SQRT_2PI: f64 = 0.398_942_280_401_432_7;
    (-0.5 * x * x).exp() * INV_SQRT_2PI / -x
}

/// Whether `d > 0` lies more than 8.5 standard deviations `√var` away,
/// decided without the square root or a division (`d² > 8.5² var`). The
/// margin over [`normal_interval`]'s and [`normal_cdf`]'s 8.3 covers the
/// rounding of both forms, so where this holds they return exactly 1.
#[inline]
fn far_past(d: f64, var: f64) -> bool {
    d > 0.0 && d * d > 72.25 * var
}

/// SPEC 1.8's depth factor `Φ((η − min_depth)/σ_η)` from `depth = η − min_depth`
/// and `var = σ_η²`: exactly 1 without the root and the division when the
/// limit lies 8.5σ behind ([`far_past`]), as it nearly always does.
#[inline]
fn depth_factor(depth: f64, var: f64) -> f64 {
    if far_past(depth, var) { 1.0 } else { normal_cdf(depth / var.sqrt()) }
}

/// What a camera expects of an object under probabilistic detection
/// (SPEC 1.8): the linearised measurement at the predicted mean, with no
/// visibility test, and the probability that the object is in view.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Expected {
    /// `∂h/∂o` at the mean.
    pub grad: [f64; 2],
    /// `R` evaluated at `h` clamped to `[−half_width, half_width]`.
    pub variance: f64,
    /// `p = [Φ((w − h)/σ_h) − Φ((−w − h)/σ_h)] · Φ((η − min_depth)/σ_η)`.
    pub p: f64,
}

/// SPEC 1.8 for an object predicted at `o` with position covariance
/// `p_pp = [[p00, p01], [p01, p11]]` (packed `[p00, p01, p11]`): `None` when
/// `η ≤ min_depth` (then `p = 0` and the camera contributes nothing).
///
/// Our reading of SPEC 1.8, which evaluates wherever `η > 0`: as `η → 0⁺`
/// the Jacobian grows like `1/η²` while `p` shrinks only like `η²` (through
/// `σ_h ∝ |∂h/∂o|`), so `p Hᵀ H / R` grows like `1/η²` without bound. Closed
/// loops meet it (a candidate with `η ≈ 10⁻⁶` gave a whitened information of
/// 3.5·10¹²). The linearisation is taken only where SPEC 1.2's camera model
/// is defined, `η > min_depth`; there the information is bounded by the
/// scenario's own `min_depth`, and `p`'s depth factor still softens the
/// approach to it.
///
/// `σ_h² = ∂h/∂o P_pp ∂h/∂oᵀ` and `σ_η² = e_fᵀ P_pp e_f` are the linearised
/// spreads of the image coordinate and of the depth; the two factors of `p`
/// treat them as independent (the paper's cameras have no depth noise model,
/// this is the simplest product that is exact in each limit).
pub fn expected(camera: &Camera, pose: &CameraPose, o: [f64; 2], p_pp: [f64; 3]) -> Option<Expected> {
    expected_for(crate::scenario::Detection::Probabilistic, camera, pose, o, p_pp)
}

/// [`expected`] from the projection `obs` at depth `eta` (`η > min_depth`).
#[inline]
fn expected_in_frame(camera: &Camera, obs: Observation, eta: f64, e_f: [f64; 2], p_pp: [f64; 3]) -> Expected {
    let Observation { h, grad, variance } = obs;
    let w = camera.half_width;
    let (var_h, var_eta) = (quad_form(grad, p_pp), quad_form(e_f, p_pp));
    let depth = eta - camera.min_depth;
    // The depth factor 1 and both edges 8.5σ away (the common case): p = 1
    // as below, bit for bit, without the root and the divisions.
    let in_front = depth_factor(depth, var_eta);
    let p = if in_front == 1.0 && far_past(w - h.abs(), var_h) {
        1.0
    } else {
        let sigma_h = var_h.sqrt();
        let in_image = normal_interval((-w - h) / sigma_h, (w - h) / sigma_h);
        (in_image * in_front).clamp(0.0, 1.0)
    };
    // R at h clamped to [−w, w]: the projection's own inside the view.
    let variance = if h.abs() <= w { variance } else { camera_variance(camera, w) };
    Expected { grad, variance, p }
}

/// `R = (c1 + c2 h²)²` (eq. 34).
#[inline]
fn camera_variance(camera: &Camera, h: f64) -> f64 {
    let sigma = camera.c1 + camera.c2 * h * h;
    sigma * sigma
}

/// The bearing form of [`expected`] (`detection: "bearing"`, beyond SPEC 1.8).
///
/// SPEC 1.8 linearises the image coordinate `h = −f tan α` (`α` the bearing
/// of the object off the optical axis). Far outside the field of view, near
/// `α = ±90°`, `h` and `∂h/∂o` blow up: `σ_h` grows like `1/η²`, so `p`
/// shrinks only like `η²` while `Hᵀ H` grows like `1/η⁴`, and `p Hᵀ H / R`
/// rates objects beside the camera above any object in view (in the closed
/// loop the cameras turn away and lose everything; README, ablation). Here
/// the same two steps are taken in the bearing, where the linearisation
/// holds at every angle:
///
/// * `p = [Φ((a_w − α)/σ_α) − Φ((−a_w − α)/σ_α)] · Φ((η − min_depth)/σ_η)`,
///   with `α = atan2(ξ, η)`, `a_w = atan(w/f)` (so `|h| ≤ w ⇔ |α| ≤ a_w`),
///   `σ_α² = ∇α P_pp ∇αᵀ`, `∇α = (η e_l − ξ e_f)/(η² + ξ²)`;
/// * `H` and `R` at the clamped bearing `α_c = clamp(α, ±a_w)`, where a
///   detection would come from: `∂h/∂o = −f sec²α_c ∇α`,
///   `R = (c1 + c2 h_c²)²`, `h_c = −f tan α_c` (SPEC 1.8 clamps `h` for `R`
///   too). Inside the view that is SPEC 1.2's `H` and `R` (`−f sec²α ∇α` is
///   `−(f/η²)(η e_l − ξ e_f)`), taken from the projection; outside,
///   `tan α_c = ±w/f`, so `sec²α_c = 1 + (w/f)²` and `h_c = ∓w`.
///
/// `p` agrees with SPEC 1.8's to first order in the spread. `None` when
/// `η ≤ min_depth`, as in [`expected`].
pub fn expected_bearing(camera: &Camera, pose: &CameraPose, o: [f64; 2], p_pp: [f64; 3]) -> Option<Expected> {
    expected_for(crate::scenario::Detection::Bearing, camera, pose, o, p_pp)
}

/// [`expected_bearing`] from the projection `obs` of the point `(η, ξ)` of
/// the camera frame (`η > min_depth`).
#[inline]
fn expected_bearing_in_frame(
    camera: &Camera,
    obs: Observation,
    eta: f64,
    xi: f64,
    e_f: [f64; 2],
    p_pp: [f64; 3],
) -> Expected {
    let e_l = [-e_f[1], e_f[0]];
    let r2 = eta * eta + xi * xi;
    let grad_alpha = [(eta * e_l[0] - xi * e_f[0]) / r2, (eta * e_l[1] - xi * e_f[1]) / r2];
    let (var_alpha, var_eta) = (quad_form(grad_alpha, p_pp), quad_form(e_f, p_pp));
    let (f, w) = (camera.focal_length, camera.half_width);
    let depth = eta - camera.min_depth;
    // In view, the bearing's distance to the nearer edge is
    // a_w − |α| = atan(u), u = (w − |h|) f / (f² + |h| w) (the tangent of a
    // difference), and atan(u) ≥ u / (1 + u²); that bound 8.5σ_α clear,
    // u² > 8.5² σ_α² (1 + u²)², is tested times the denominator's fourth
    // power, without a division. Then, with the depth factor 1, p = 1 as
    // below, bit for bit.
    let (num, den) = ((w - obs.h.abs()) * f, f * f + obs.h.abs() * w);
    let clear = num > 0.0 && {
        let (n2, d2) = (num * num, den * den);
        n2 * d2 > 72.25 * var_alpha * (d2 + n2) * (d2 + n2)
    };
    let in_front = depth_factor(depth, var_eta);
    let p = if in_front == 1.0 && clear {
        1.0
    } else {
        let sigma_alpha = var_alpha.sqrt();
        let alpha = xi.atan2(eta);
        let a_w = (w / f).atan();
        let in_image = normal_interval((-a_w - alpha) / sigma_alpha, (a_w - alpha) / sigma_alpha);
        (in_image * in_front).clamp(0.0, 1.0)
    };
    let (grad, variance) = if obs.h.abs() <= w {
        (obs.grad, obs.variance)
    } else {
        let sec2 = 1.0 + (w / f) * (w / f);
        ([-f * sec2 * grad_alpha[0], -f * sec2 * grad_alpha[1]], camera_variance(camera, w))
    };
    Expected { grad, variance, p }
}

/// What a camera expects of an object under `detection` (SPEC 1.8, or the
/// bearing form): `None` for certain detection or when it contributes nothing.
pub fn expected_for(
    detection: crate::scenario::Detection,
    camera: &Camera,
    pose: &CameraPose,
    o: [f64; 2],
    p_pp: [f64; 3],
) -> Option<Expected> {
    observe_expected(detection, camera, &Frame::new(pose), o, p_pp).1
}

/// [`observe`] and [`expected_for`] at once, from one projection into the
/// camera frame `frame` (one `sin_cos` of the heading per pose, one
/// linearisation for both).
#[inline]
pub fn observe_expected(
    detection: crate::scenario::Detection,
    camera: &Camera,
    frame: &Frame,
    o: [f64; 2],
    p_pp: [f64; 3],
) -> (Option<Observation>, Option<Expected>) {
    use crate::scenario::Detection;
    let (eta, xi) = frame.point(o);
    let Some(obs) = project_in_frame(camera, eta, xi, frame.e_f) else { return (None, None) };
    let expected = match detection {
        Detection::Certain => None,
        Detection::Probabilistic => Some(expected_in_frame(camera, obs, eta, frame.e_f, p_pp)),
        Detection::Bearing => Some(expected_bearing_in_frame(camera, obs, eta, xi, frame.e_f, p_pp)),
    };
    (in_view(camera, obs), expected)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jacobian_matches_central_differences() {
        let cam = Camera { focal_length: 1.3, c1: 0.01, c2: 0.05, half_width: 10.0, min_depth: 1e-3 };
        let mut state = 0x9e3779b97f4a7c15u64;
        let mut u = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut checked = 0;
        for _ in 0..500 {
            let pose = CameraPose { position: [u() - 0.5, u() - 0.5], heading: 6.3 * u() };
            let o = [u() * 2.0 - 1.0, u() * 2.0 - 1.0];
            let Some(obs) = observe(&cam, &pose, o) else { continue };
            let eps = 1e-6;
            for axis in 0..2 {
                let (mut a, mut b) = (o, o);
                a[axis] += eps;
                b[axis] -= eps;
                let h = |p: [f64; 2]| {
                    let (eta, xi) = camera_frame(&pose, p);
                    -cam.focal_length * xi / eta
                };
                let fd = (h(a) - h(b)) / (2.0 * eps);
                let tol = 1e-6 * (1.0 + fd.abs());
                assert!((fd - obs.grad[axis]).abs() < tol, "axis {axis}: fd {fd} vs {}", obs.grad[axis]);
            }
            checked += 1;
        }
        assert!(checked > 100, "only {checked} visible samples");
    }

    #[test]
    fn normal_cdf_matches_known_values() {
        // Φ(0) = 1/2, Φ(1.959963984540054) = 0.975, Φ(−8) = 6.22096057427e−16.
        assert_eq!(normal_cdf(0.0), 0.5);
        assert!((normal_cdf(1.959963984540054) - 0.975).abs() < 1e-15);
        assert!((normal_cdf(-8.0) / 6.22096057427178e-16 - 1.0).abs() < 1e-9);
        // The shortcut above 8.3 is what erfc gives there.
        for x in [8.3000001, 9.0, 20.0, 1e300, -38.6000001, -40.0, -1e300] {
            assert_eq!(normal_cdf(x), 0.5 * libm::erfc(-x * std::f64::consts::FRAC_1_SQRT_2), "x = {x}");
        }
        // The interval's shortcut (both ends past 8.3) is the subtraction of
        // erfc's own values, bit for bit; just inside either end it is not taken.
        let phi = |x: f64| 0.5 * libm::erfc(-x * std::f64::consts::FRAC_1_SQRT_2);
        for a in [-8.3000001, -9.0, -20.0, -38.5, -38.7, -1e300] {
            for b in [8.3000001, 9.0, 30.0, 1e300] {
                assert_eq!(normal_interval(a, b), phi(b) - phi(a), "[{a}, {b}]");
            }
        }
        assert_eq!(normal_interval(-8.2, 9.0), phi(9.0) - phi(-8.2));
        assert!(normal_interval(-8.2, 9.0) < 1.0 && normal_interval(-9.0, 8.2) < 1.0);
        assert_eq!(normal_interval(-9.0, 8.2), phi(8.2) - phi(-9.0));
    }

    /// Both shortcuts of [`normal_interval`] (1 past both ends, and the lower
    /// tail dropped by the Mills-ratio bound) against the plain subtraction
    /// of libm's `erfc`, bit for bit, on fresh intervals from deep in either
    /// tail to the middle, with the shortcuts counted so that each is met.
    #[test]
    fn normal_interval_is_the_subtraction_bit_for_bit() {
        use rand::RngExt;
        use rand_core::SeedableRng;
        let seed = crate::generate::test_seed("normal_interval_is_the_subtraction_bit_for_bit");
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let e = |x: f64| libm::erfc(x * std::f64::consts::FRAC_1_SQRT_2);
        let (mut ones, mut dropped) = (0, 0);
        for _ in 0..200_000 {
            // Ends spread over ±45 with a fine grain near the tails' thresholds.
            let mut end = || {
                let x: f64 = rng.random_range(-45.0..45.0);
                if rng.random_bool(0.3) { x.signum() * (8.0 + rng.random_range(0.0..1.0)) } else { x }
            };
            let (a, b) = {
                let (x, y) = (end(), end());
                (x.min(y), x.max(y))
            };
            let want = if a > 0.0 { 0.5 * e(a) - 0.5 * e(b) } else { 0.5 * e(-b) - 0.5 * e(-a) };
            let got = normal_interval(a, b);
            assert_eq!(got.to_bits(), want.to_bits(), "seed {seed}: [{a}, {b}]: {got:e} vs {want:e}");
            ones += (a < -8.3 && b > 8.3) as usize;
            let (hi, lo) = if a > 0.0 { (-a, -b) } else { (b, a) };
            // Where the shortcut uses it (above −37, clear of the subnormals).
            if lo < 0.0 && lo > -37.0 {
                assert!(mills_bound(lo) >= 0.5 * e(-lo), "seed {seed}: the Mills bound at {lo}");
            }
            dropped +=
                (lo > -37.0 && lo < -8.3 && !(a < -8.3 && b > 8.3) && mills_bound(lo) * TWO_POW_56 < normal_cdf(hi))
                    as usize;
        }
        assert!(ones > 1000 && dropped > 1000, "seed {seed}: shortcuts met {ones} and {dropped} times");
    }

    /// SPEC 1.8's `p` against the fraction of samples of `N(o, P_pp)` that
    /// the camera sees (the visibility test of SPEC 1.2 per sample): with a
    /// covariance small against the field of view the linearisation is
    /// accurate, so the two agree to Monte Carlo precision.
    #[test]
    fn detection_probability_matches_monte_carlo() {
        use rand::RngExt;
        use rand_core::SeedableRng;
        use rand_distr::StandardNormal;
        let cam = Camera { focal_length: 1.0, c1: 0.01, c2: 0.05, half_width: 0.5, min_depth: 0.05 };
        let pose = CameraPose { position: [0.0, 0.0], heading: 0.3 };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        // Objects near the edge of the image (p far from 0 and 1), near the
        // depth limit, well inside and well outside.
        let (s, c) = 0.3f64.sin_cos();
        let at = |eta: f64, xi: f64| [eta * c - xi * s, eta * s + xi * c];
        let cases = [
            (at(1.0, 0.5), 1e-4),
            (at(1.0, -0.47), 4e-4),
            (at(0.06, 0.0), 1e-4),
            (at(1.0, 0.0), 1e-3),
            (at(1.0, 0.8), 1e-3),
        ];
        for ((o, var), bearing) in cases.into_iter().flat_map(|c| [(c, false), (c, true)]) {
            let p_pp = [var, 0.3 * var, 0.5 * var];
            let e =
                if bearing { expected_bearing(&cam, &pose, o, p_pp) } else { expected(&cam, &pose, o, p_pp) }.unwrap();
            let (l00, l10) = (p_pp[0].sqrt(), p_pp[1] / p_pp[0].sqrt());
            let l11 = (p_pp[2] - l10 * l10).sqrt();
            let n = 200_000;
            let hits = (0..n)
                .filter(|_| {
                    let (z0, z1): (f64, f64) = (rng.sample(StandardNormal), rng.sample(StandardNormal));
                    let x = [o[0] + l00 * z0, o[1] + l10 * z0 + l11 * z1];
                    observe(&cam, &pose, x).is_some()
                })
                .count();
            let frac = hits as f64 / n as f64;
            let se = (e.p * (1.0 - e.p) / n as f64).sqrt();
            // Monte Carlo error (4 σ) plus the linearisation's, second order in the spread.
            assert!(
                (frac - e.p).abs() < 4.0 * se + 0.01,
                "o {o:?} (bearing {bearing}): p {} but {frac} of the samples are seen",
                e.p
            );
        }
        // Behind the camera, or nearer than min_depth: nothing.
        assert!(expected(&cam, &pose, at(-0.1, 0.0), [1e-4, 0.0, 1e-4]).is_none());
        assert!(expected(&cam, &pose, at(0.04, 0.3), [1e-4, 0.0, 1e-4]).is_none());
        assert!(expected_bearing(&cam, &pose, at(0.04, 0.3), [1e-4, 0.0, 1e-4]).is_none());
        // In view, the bearing form's H is SPEC 1.2's.
        let o = at(1.0, 0.2);
        let (a, b) = (observe(&cam, &pose, o).unwrap(), expected_bearing(&cam, &pose, o, [1e-4, 0.0, 1e-4]).unwrap());
        assert!((0..2).all(|k| (a.grad[k] - b.grad[k]).abs() < 1e-12 * a.grad[k].abs().max(1.0)));
        assert!((a.variance - b.variance).abs() < 1e-15);
    }

    #[test]
    fn visibility_edges() {
        let cam = Camera { focal_length: 1.0, c1: 0.01, c2: 0.05, half_width: 0.5, min_depth: 0.1 };
        let pose = CameraPose { position: [0.0, 0.0], heading: 0.0 };
        assert!(observe(&cam, &pose, [0.1, 0.0]).is_none()); // η = min_depth is not > min_depth
        assert!(observe(&cam, &pose, [0.2, 0.0]).is_some());
        assert!(observe(&cam, &pose, [1.0, -0.5]).is_some()); // |h| = half_width is visible
        assert!(observe(&cam, &pose, [1.0, -0.51]).is_none());
        let obs = observe(&cam, &pose, [1.0, -0.5]).unwrap();
        assert!((obs.variance - (0.01f64 + 0.05 * 0.25).powi(2)).abs() < 1e-18);
    }
}
