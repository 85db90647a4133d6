//! Producers of placement tables other than the arm cameras: sensors on
//! platforms that can move to a grid of stations, tracking planar objects
//! with state `[x, vx, y, vy]` (n = 4): bearing-only sensors (a passive
//! direction finder, a camera reduced to its azimuth; m = 1, the bearing
//! angular) and range-bearing radars (m = 2, entries of rank two); and
//! pan-tilt cameras over objects in 3-D with state `[x, vx, y, vy, z, vz]`
//! (n = 6, m = 2: azimuth and elevation; k = 3). They are the worked
//! examples of docs/usage.md and the benchmarks' tables of sensors the
//! paper does not have.

use super::{TableScore, TableSensor, Tables};
use crate::error::Result;
use crate::scenario::ScoreForm;

/// `sensors` bearing-only sensors, each with `side × side` stations on a
/// square of half-width 0.3 around its base (bases spread on the unit
/// square's edges), and `objects` objects inside the unit square, each with
/// a prior of standard deviation about 0.05 in position and 0.2 in
/// velocity. Noise 0.02 rad; the bearing is wrapped in `D_j`. Deterministic
/// in `seed`.
pub fn bearing_tables(seed: u64, sensors: usize, objects: usize, side: usize) -> Result<Tables> {
    station_tables(seed, sensors, objects, side, false)
}

/// [`bearing_tables`]' geometry with range-bearing radars: `h = (ρ, θ)`,
/// `ρ = |o − s|`, `θ = atan2(dy, dx)`, noise 0.01 in range and 0.02 rad in
/// bearing (the bearing wrapped in `D_j`). Each entry's information has
/// rank two in the position plane.
pub fn radar_tables(seed: u64, sensors: usize, objects: usize, side: usize) -> Result<Tables> {
    station_tables(seed, sensors, objects, side, true)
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

/// `sensors` pan-tilt cameras, each with `side × side` stations on a square
/// of half-width 0.3 around its base (bases around the unit square at
/// heights 0.3–0.7), over `objects` objects inside the unit cube with
/// [`bearing_tables`]' priors on each of three axes. Each measures the
/// azimuth `θ = atan2(dy, dx)` and the elevation `φ = atan2(dz, √(dx² + dy²))`
/// of an object within range 1.5 (noise 0.01 rad each, both wrapped in
/// `D_j`): an entry's information has rank two, and the stations' views
/// span the objects' three position dimensions (k = 3).
pub fn pan_tilt_tables(seed: u64, sensors: usize, objects: usize, side: usize) -> Result<Tables> {
    let mut uniform = uniform_from(seed);
    let means: Vec<[f64; 3]> =
        (0..objects).map(|_| [0.2 + 0.6 * uniform(), 0.2 + 0.6 * uniform(), 0.2 + 0.6 * uniform()]).collect();
    let covariances = priors(&mut uniform, objects, 3);
    let candidates = side * side;
    let table_sensors = (0..sensors)
        .map(|j| {
            let t = j as f64 / sensors.max(1) as f64 * std::f64::consts::TAU;
            let base = [0.5 + 0.7 * t.cos(), 0.5 + 0.7 * t.sin(), 0.3 + 0.4 * (j % 2) as f64];
            let mut s = TableSensor {
                m: 2,
                candidates,
                visible: Vec::with_capacity(candidates * objects),
                jacobian: Vec::with_capacity(candidates * objects * 12),
                noise: [1e-4, 0.0, 0.0, 1e-4].repeat(candidates * objects),
                measurement: Vec::with_capacity(candidates * objects * 2),
                weight: None,
                angular: vec![true, true],
                search: None,
            };
            for c in 0..candidates {
                let step = |k: usize| if side > 1 { -0.3 + 0.6 * k as f64 / (side - 1) as f64 } else { 0.0 };
                // The stations tilt as they move: up on one side, down on the other.
                let station = [base[0] + step(c / side), base[1] + step(c % side), base[2] + 0.5 * step(c % side)];
                for o in &means {
                    let (dx, dy, dz) = (o[0] - station[0], o[1] - station[1], o[2] - station[2]);
                    let (r2, big2) = (dx * dx + dy * dy, dx * dx + dy * dy + dz * dz);
                    let r = r2.sqrt();
                    s.visible.push(big2 <= 2.25);
                    s.measurement.extend([dy.atan2(dx), dz.atan2(r)]);
                    // ∂θ and ∂φ / ∂(x, vx, y, vy, z, vz).
                    s.jacobian.extend([-dy / r2, 0.0, dx / r2, 0.0, 0.0, 0.0]);
                    s.jacobian.extend([-dz * dx / (r * big2), 0.0, -dz * dy / (r * big2), 0.0, r / big2, 0.0]);
                }
            }
            s
        })
        .collect();
    let score = TableScore { form: ScoreForm::Log, lambda: 0.1, ..TableScore::default() };
    Tables::new(6, covariances, table_sensors, score)
}

/// The tables of [`bearing_tables`] (`range = false`) and [`radar_tables`].
fn station_tables(seed: u64, sensors: usize, objects: usize, side: usize, range: bool) -> Result<Tables> {
    let m = 1 + range as usize;
    let mut uniform = uniform_from(seed);
    let means: Vec<[f64; 2]> = (0..objects).map(|_| [0.2 + 0.6 * uniform(), 0.2 + 0.6 * uniform()]).collect();
    let covariances = priors(&mut uniform, objects, 2);
    let candidates = side * side;
    let table_sensors = (0..sensors)
        .map(|j| {
            let t = j as f64 / sensors.max(1) as f64 * std::f64::consts::TAU;
            let base = [0.5 + 0.7 * t.cos(), 0.5 + 0.7 * t.sin()];
            let noise: &[f64] = if range { &[0.01 * 0.01, 0.0, 0.0, 0.02 * 0.02] } else { &[0.02 * 0.02] };
            let mut s = TableSensor {
                m,
                candidates,
                visible: Vec::with_capacity(candidates * objects),
                jacobian: Vec::with_capacity(candidates * objects * 4 * m),
                noise: noise.repeat(candidates * objects),
                measurement: Vec::with_capacity(candidates * objects * m),
                weight: None,
                angular: if range { vec![false, true] } else { vec![true] },
                search: None,
            };
            for c in 0..candidates {
                let step = |k: usize| if side > 1 { -0.3 + 0.6 * k as f64 / (side - 1) as f64 } else { 0.0 };
                let station = [base[0] + step(c / side), base[1] + step(c % side)];
                for o in &means {
                    let (dx, dy) = (o[0] - station[0], o[1] - station[1]);
                    let r2 = dx * dx + dy * dy;
                    // Seen within range 1.2 (a sensor's reach).
                    s.visible.push(r2 <= 1.44);
                    let rho = r2.sqrt();
                    if range {
                        // ∂ρ / ∂(x, vx, y, vy).
                        s.measurement.push(rho);
                        s.jacobian.extend([dx / rho, 0.0, dy / rho, 0.0]);
                    }
                    s.measurement.push(dy.atan2(dx));
                    // ∂ atan2(dy, dx) / ∂(x, vx, y, vy).
                    s.jacobian.extend([-dy / r2, 0.0, dx / r2, 0.0]);
                }
            }
            s
        })
        .collect();
    let score = TableScore { form: ScoreForm::Log, lambda: 0.1, ..TableScore::default() };
    Tables::new(4, covariances, table_sensors, score)
}
