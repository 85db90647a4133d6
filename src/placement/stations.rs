//! Producers of placement tables other than the arm cameras: sensors on
//! platforms that can move to a grid of stations, tracking planar objects
//! with state `[x, vx, y, vy]` (n = 4): bearing-only sensors (a passive
//! direction finder, a camera reduced to its azimuth; m = 1, the bearing
//! angular), range-bearing radars (m = 2, entries of rank two) and Doppler
//! radars that add the range rate (m = 3; the rate's Jacobian touches the
//! velocities, so the views span all four dimensions, k = 4); and
//! pan-tilt cameras over objects in 3-D with state `[x, vx, y, vy, z, vz]`
//! (n = 6, m = 2: azimuth and elevation; k = 3). They are the worked
//! examples of docs/usage.md and the benchmarks' tables of sensors the
//! paper does not have. Each kind's `h` and its Jacobian are written side
//! by side (`Kind::measure`); the tests check the one against finite
//! differences of the other.

use super::{TableScore, TableSensor, Tables};
use crate::error::Result;
use crate::scenario::ScoreForm;

/// The sensors of this module.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    Bearing,
    Radar,
    Doppler,
    PanTilt,
}

impl Kind {
    /// Measurement components.
    fn m(self) -> usize {
        match self {
            Kind::Bearing => 1,
            Kind::Radar | Kind::PanTilt => 2,
            Kind::Doppler => 3,
        }
    }

    /// Position axes of the state (2: `[x, vx, y, vy]`, 3: with `z, vz`).
    fn axes(self) -> usize {
        if self == Kind::PanTilt { 3 } else { 2 }
    }

    /// Which components are angles (wrapped in `D_j`).
    fn angular(self) -> Vec<bool> {
        match self {
            Kind::Bearing => vec![true],
            Kind::Radar => vec![false, true],
            Kind::Doppler => vec![false, true, false],
            Kind::PanTilt => vec![true, true],
        }
    }

    /// `R` (row-major, diagonal): 0.01 in range, 0.02 rad in bearing, 0.05
    /// in range rate; 0.01 rad in azimuth and elevation.
    fn noise(self) -> Vec<f64> {
        let diagonal: &[f64] = match self {
            Kind::Bearing => &[0.02],
            Kind::Radar => &[0.01, 0.02],
            Kind::Doppler => &[0.01, 0.02, 0.05],
            Kind::PanTilt => &[0.01, 0.01],
        };
        let m = diagonal.len();
        (0..m * m).map(|q| if q / m == q % m { diagonal[q / m] * diagonal[q / m] } else { 0.0 }).collect()
    }

    /// The range within which a station sees an object (a sensor's reach).
    fn reach(self) -> f64 {
        if self == Kind::PanTilt { 1.5 } else { 1.2 }
    }

    /// `h` and `∂h/∂x` (m × n, row-major) of an object of state `x`
    /// (`[x, vx, y, vy]`, or with `z, vz`) seen from a station at `s` (its
    /// `z` unused in the plane); the station does not move. Bearing
    /// `θ = atan2(dy, dx)`, range `ρ = |d|`, range rate
    /// `ρ̇ = (dx vx + dy vy) / ρ`, elevation `φ = atan2(dz, √(dx² + dy²))`.
    fn measure(self, s: [f64; 3], x: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let (dx, dy) = (x[0] - s[0], x[2] - s[1]);
        let r2 = dx * dx + dy * dy;
        let rho = r2.sqrt();
        let theta = dy.atan2(dx);
        // ∂θ and ∂ρ / ∂(x, vx, y, vy).
        let d_theta = [-dy / r2, 0.0, dx / r2, 0.0];
        let d_rho = [dx / rho, 0.0, dy / rho, 0.0];
        match self {
            Kind::Bearing => (vec![theta], d_theta.to_vec()),
            Kind::Radar => (vec![rho, theta], [d_rho, d_theta].concat()),
            Kind::Doppler => {
                let (vx, vy) = (x[1], x[3]);
                let rate = (dx * vx + dy * vy) / rho;
                // ∂ρ̇/∂x = (vx − ρ̇ dx / ρ) / ρ, ∂ρ̇/∂vx = dx / ρ (and in y).
                let d_rate = [(vx - rate * dx / rho) / rho, dx / rho, (vy - rate * dy / rho) / rho, dy / rho];
                (vec![rho, theta, rate], [d_rho, d_theta, d_rate].concat())
            }
            Kind::PanTilt => {
                let dz = x[4] - s[2];
                let big2 = r2 + dz * dz;
                let d_phi = [-dz * dx / (rho * big2), 0.0, -dz * dy / (rho * big2), 0.0, rho / big2, 0.0];
                let d_theta = [d_theta[0], 0.0, d_theta[2], 0.0, 0.0, 0.0];
                (vec![theta, dz.atan2(rho)], [d_theta, d_phi].concat())
            }
        }
    }
}

/// `sensors` bearing-only sensors, each with `side × side` stations on a
/// square of half-width 0.3 around its base (bases spread on the unit
/// square's edges), and `objects` objects inside the unit square, each with
/// a prior of standard deviation about 0.05 in position and 0.2 in
/// velocity. Noise 0.02 rad; the bearing is wrapped in `D_j`. Deterministic
/// in `seed`.
pub fn bearing_tables(seed: u64, sensors: usize, objects: usize, side: usize) -> Result<Tables> {
    station_tables(Kind::Bearing, seed, sensors, objects, side)
}

/// [`bearing_tables`]' geometry with range-bearing radars: `h = (ρ, θ)`,
/// `ρ = |o − s|`, `θ = atan2(dy, dx)`, noise 0.01 in range and 0.02 rad in
/// bearing (the bearing wrapped in `D_j`). Each entry's information has
/// rank two in the position plane.
pub fn radar_tables(seed: u64, sensors: usize, objects: usize, side: usize) -> Result<Tables> {
    station_tables(Kind::Radar, seed, sensors, objects, side)
}

/// [`radar_tables`] with the range rate too: `h = (ρ, θ, ρ̇)`,
/// `ρ̇ = (dx vx + dy vy) / ρ` (noise 0.05), of objects moving at up to 0.5
/// in each axis. The rate's Jacobian `(∂ρ̇/∂x, dx/ρ, ∂ρ̇/∂y, dy/ρ)` touches
/// the velocities, so an object's entries span all four dimensions of its
/// state (k = 4).
pub fn doppler_tables(seed: u64, sensors: usize, objects: usize, side: usize) -> Result<Tables> {
    station_tables(Kind::Doppler, seed, sensors, objects, side)
}

/// `sensors` pan-tilt cameras, each with `side × side` stations on a square
/// of half-width 0.3 around its base (bases around the unit square at
/// heights 0.3–0.7), over `objects` objects inside the unit cube with
/// [`bearing_tables`]' priors on each of three axes. Each measures the
/// azimuth `θ = atan2(dy, dx)` and the elevation `φ = atan2(dz, √(dx² + dy²))`
/// of an object within range 1.5 (noise 0.01 rad each, both wrapped in
/// `D_j`): an entry's information has rank two, and the stations' views
/// span the objects' three position dimensions (k = 3).
pub fn pan_tilt_tables(seed: u64, sensors: usize, objects: usize, side: usize) -> Result<Tables> {
    station_tables(Kind::PanTilt, seed, sensors, objects, side)
}

/// A small deterministic generator (SplitMix64) of uniform numbers in
/// `[0, 1)`: tables for benchmarks and docs, not statistics.
fn uniform_from(seed: u64) -> impl FnMut() -> f64 {
    let mut state = seed;
    move || {
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// `objects` priors on `axes` axes of `[position, velocity]` each (state
/// `[x, vx, y, vy, …]`): standard deviation about 0.05 in position and 0.2
/// in velocity, the two correlated along each axis.
fn priors(uniform: &mut impl FnMut() -> f64, objects: usize, axes: usize) -> Vec<Vec<f64>> {
    let n = 2 * axes;
    (0..objects)
        .map(|_| {
            let (sp, sv, r) = (0.04 + 0.02 * uniform(), 0.15 + 0.1 * uniform(), 0.5 * (uniform() - 0.5));
            let (pp, pv, vv) = (sp * sp, r * sp * sv, sv * sv);
            let mut p = vec![0.0; n * n];
            for a in 0..axes {
                let (x, v) = (2 * a, 2 * a + 1);
                (p[x * n + x], p[x * n + v], p[v * n + x], p[v * n + v]) = (pp, pv, pv, vv);
            }
            p
        })
        .collect()
}

/// The tables of every kind: the objects' means (positions in `[0.2,
/// 0.8]` per axis; velocities, which only the range rate sees, in
/// `[−0.5, 0.5]`) and priors, then per sensor its stations and per station
/// and object [`Kind::measure`], seen within [`Kind::reach`].
fn station_tables(kind: Kind, seed: u64, sensors: usize, objects: usize, side: usize) -> Result<Tables> {
    let (m, axes) = (kind.m(), kind.axes());
    let n = 2 * axes;
    let mut uniform = uniform_from(seed);
    let mut means: Vec<Vec<f64>> =
        (0..objects).map(|_| (0..n).map(|q| if q % 2 == 0 { 0.2 + 0.6 * uniform() } else { 0.0 }).collect()).collect();
    if kind == Kind::Doppler {
        means.iter_mut().flat_map(|x| x.iter_mut().skip(1).step_by(2)).for_each(|v| *v = uniform() - 0.5);
    }
    let covariances = priors(&mut uniform, objects, axes);
    let candidates = side * side;
    let table_sensors = (0..sensors)
        .map(|j| {
            let t = j as f64 / sensors.max(1) as f64 * std::f64::consts::TAU;
            let base = [0.5 + 0.7 * t.cos(), 0.5 + 0.7 * t.sin(), 0.3 + 0.4 * (j % 2) as f64];
            let mut s = TableSensor {
                m,
                candidates,
                visible: Vec::with_capacity(candidates * objects),
                jacobian: Vec::with_capacity(candidates * objects * n * m),
                noise: kind.noise().repeat(candidates * objects),
                measurement: Vec::with_capacity(candidates * objects * m),
                weight: None,
                angular: kind.angular(),
                search: None,
            };
            for c in 0..candidates {
                let step = |k: usize| if side > 1 { -0.3 + 0.6 * k as f64 / (side - 1) as f64 } else { 0.0 };
                // (A pan-tilt camera's stations tilt as they move: up on one
                // side, down on the other.)
                let station = [base[0] + step(c / side), base[1] + step(c % side), base[2] + 0.5 * step(c % side)];
                for x in &means {
                    let d2: f64 = (0..axes).map(|a| (x[2 * a] - station[a]).powi(2)).sum();
                    s.visible.push(d2 <= kind.reach() * kind.reach());
                    let (h, jacobian) = kind.measure(station, x);
                    s.measurement.extend(h);
                    s.jacobian.extend(jacobian);
                }
            }
            s
        })
        .collect();
    let score = TableScore { form: ScoreForm::Log, lambda: 0.1, ..TableScore::default() };
    Tables::new(n, covariances, table_sensors, score)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each kind's Jacobian against central differences of its `h`, at
    /// states and stations of the tables' range (moving objects, stations
    /// above and below), to the differences' own error.
    #[test]
    fn jacobians_match_finite_differences() {
        let mut uniform = uniform_from(crate::generate::test_seed("jacobians_match_finite_differences"));
        for kind in [Kind::Bearing, Kind::Radar, Kind::Doppler, Kind::PanTilt] {
            let (m, n) = (kind.m(), 2 * kind.axes());
            for trial in 0..200 {
                let x: Vec<f64> =
                    (0..n).map(|q| if q % 2 == 0 { 0.2 + 0.6 * uniform() } else { uniform() - 0.5 }).collect();
                let s = [1.2 - 1.4 * uniform(), 1.2 - 1.4 * uniform(), uniform()];
                let (h, jacobian) = kind.measure(s, &x);
                assert_eq!((h.len(), jacobian.len()), (m, m * n));
                let eps = 1e-6;
                for col in 0..n {
                    let mut up = x.clone();
                    let mut down = x.clone();
                    up[col] += eps;
                    down[col] -= eps;
                    let (hu, hd) = (kind.measure(s, &up).0, kind.measure(s, &down).0);
                    for r in 0..m {
                        let fd = (hu[r] - hd[r]) / (2.0 * eps);
                        let got = jacobian[r * n + col];
                        assert!(
                            (fd - got).abs() <= 1e-6 * (1.0 + got.abs()),
                            "{kind:?} trial {trial}: ∂h{r}/∂x{col} = {got}, differences {fd}"
                        );
                    }
                }
            }
        }
    }

    /// The Doppler radars' views span all four dimensions of each object
    /// (k = 4), the radars' two, the pan-tilt cameras' three.
    #[test]
    fn each_kind_reduces_to_its_dimensions() {
        for (tables, k) in
            [(radar_tables(5, 2, 3, 4), 2), (pan_tilt_tables(5, 2, 3, 4), 3), (doppler_tables(5, 2, 3, 4), 4)]
        {
            let p = crate::tracking::problem::Problem::from_tables(tables.unwrap()).unwrap();
            assert_eq!(p.dims(), k);
        }
    }
}
