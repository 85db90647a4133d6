//! Random valid tracking scenarios from a seed, for tests, studies and
//! benchmarks. The stream is ChaCha8 (`rand_chacha`), so a seed gives the
//! same scenario on every machine.
//!
//! The generator: the box is `[0,1]²`; objects are uniform in
//! `[0.1, 0.9]²` with velocities uniform in `[−0.5, 0.5]²` and a random
//! SPD covariance `B Bᵀ + δI` (position standard deviations about 0.01–0.1,
//! velocities about 0.05–0.5); arms stand on a circle of radius 0.9–1.2
//! around the box centre, facing it, with links 0.1–0.25 and joints within
//! ±0.5 rad.

use crate::scenario::*;
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_core::SeedableRng;

/// What to generate.
#[derive(Debug, Clone, Copy)]
pub struct RandomSpec {
    /// Number of sensors.
    pub sensors: usize,
    /// Number of objects.
    pub objects: usize,
    /// Candidate pitches per joint (729 candidates for 4).
    pub max_pitches: u32,
    /// Score form.
    pub form: ScoreForm,
}

/// A seed for a randomised check: `ACTIVESENSE_TEST_SEED` if set (to replay
/// a failure), otherwise fresh from the clock, printed with `name` so that a
/// failure names it.
pub fn test_seed(name: &str) -> u64 {
    let seed = std::env::var("ACTIVESENSE_TEST_SEED").ok().and_then(|s| s.parse().ok()).unwrap_or_else(|| {
        std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(1, |d| d.as_nanos() as u64)
    });
    eprintln!("{name}: seed {seed} (replay with ACTIVESENSE_TEST_SEED={seed})");
    seed
}

/// A standard normal `f64` (rand_distr's `StandardNormal`, a ziggurat).
pub fn normal(rng: &mut ChaCha8Rng) -> f64 {
    rng.sample(rand_distr::StandardNormal)
}

/// A uniform `f64` in `[0, 1)` (rand's `StandardUniform`: 53 random bits).
pub fn uniform(rng: &mut ChaCha8Rng) -> f64 {
    rng.random()
}

/// A uniform index in `0..n` (`n ≥ 1`; rand's unbiased integer range).
pub fn index(rng: &mut ChaCha8Rng, n: usize) -> usize {
    rng.random_range(0..n)
}

/// A uniform `f64` in `[lo, hi)` (rand's `Uniform`).
fn range(rng: &mut ChaCha8Rng, lo: f64, hi: f64) -> f64 {
    rng.random_range(lo..hi)
}

/// A random valid scenario.
///
/// ```
/// use activesense::generate::{random_scenario, RandomSpec};
/// let spec = RandomSpec { sensors: 3, objects: 2, max_pitches: 1, form: activesense::ScoreForm::Log };
/// let s = random_scenario(7, &spec);
/// assert!(s.validate().is_ok());
/// assert_eq!(s, random_scenario(7, &spec)); // reproducible
/// ```
pub fn random_scenario(seed: u64, spec: &RandomSpec) -> Scenario {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let objects = (0..spec.objects)
        .map(|_| {
            let mean = [
                range(&mut rng, 0.1, 0.9),
                range(&mut rng, 0.1, 0.9),
                range(&mut rng, -0.5, 0.5),
                range(&mut rng, -0.5, 0.5),
            ];
            let scale = [
                range(&mut rng, 0.01, 0.1),
                range(&mut rng, 0.01, 0.1),
                range(&mut rng, 0.05, 0.5),
                range(&mut rng, 0.05, 0.5),
            ];
            let mut b = [[0.0; 4]; 4];
            for r in 0..4 {
                for c in 0..4 {
                    b[r][c] = scale[r] * if r == c { 1.0 } else { range(&mut rng, -0.5, 0.5) };
                }
            }
            let mut p = [[0.0; 4]; 4];
            for r in 0..4 {
                for c in 0..4 {
                    p[r][c] = (0..4).map(|k| b[r][k] * b[c][k]).sum::<f64>() + if r == c { 1e-6 } else { 0.0 };
                }
            }
            Object { mean, covariance: p, truth: None }
        })
        .collect();
    let sensors = (0..spec.sensors)
        .map(|_| {
            let phi = range(&mut rng, 0.0, std::f64::consts::TAU);
            let radius = range(&mut rng, 0.9, 1.2);
            let base = [0.5 + radius * phi.cos(), 0.5 + radius * phi.sin()];
            let links = [range(&mut rng, 0.1, 0.25), range(&mut rng, 0.1, 0.25), range(&mut rng, 0.1, 0.25)];
            let joints = [range(&mut rng, -0.5, 0.5), range(&mut rng, -0.5, 0.5), range(&mut rng, -0.5, 0.5)];
            Sensor {
                base,
                base_heading: phi + std::f64::consts::PI,
                links,
                joints,
                joint_limits: None,
                camera: Camera {
                    focal_length: range(&mut rng, 0.7, 1.5),
                    c1: range(&mut rng, 0.002, 0.01),
                    c2: range(&mut rng, 0.0, 0.1),
                    half_width: range(&mut rng, 0.5, 1.2),
                    min_depth: 1e-3,
                },
            }
        })
        .collect();
    let (search, search_weight) = random_search(seed);
    Scenario {
        version: 1,
        dt: 0.05,
        walls: [0.0, 0.0, 1.0, 1.0],
        motion: Motion { damping: 0.98, velocity_noise: range(&mut rng, 0.01, 0.1) },
        objects,
        sensors,
        candidates: CandidateGrid { pitch_deg: range(&mut rng, 3.0, 8.0), max_pitches: spec.max_pitches },
        score: ScoreConfig {
            form: spec.form,
            lambda: range(&mut rng, 0.0, 2.0),
            d_floor: 1e-3,
            association_noise: if uniform(&mut rng) < 0.5 {
                AssociationNoise::Innovation
            } else {
                AssociationNoise::Prediction
            },
            search_weight,
            ..ScoreConfig::default()
        },
        search,
    }
}

/// Half of the random scenarios carry one or two search targets (1–24
/// points in and just outside the unit box, total mass 0.3–1) and a search
/// weight in [0.5, 8], drawn from a stream of their own so that the rest of
/// a seed's scenario does not depend on them.
fn random_search(seed: u64) -> (Vec<SearchTarget>, f64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x05EA_2C4E_D7A2_6E75);
    let weight = range(&mut rng, 0.5, 8.0);
    if uniform(&mut rng) < 0.5 {
        return (Vec::new(), weight);
    }
    let targets = (0..1 + index(&mut rng, 2))
        .map(|_| {
            let mut points: Vec<[f64; 3]> = (0..1 + index(&mut rng, 24))
                .map(|_| [range(&mut rng, -0.1, 1.1), range(&mut rng, -0.1, 1.1), uniform(&mut rng)])
                .collect();
            let mass = range(&mut rng, 0.3, 1.0) / points.iter().map(|p| p[2]).sum::<f64>().max(1e-300);
            for p in &mut points {
                p[2] *= mass * (1.0 - 1e-12);
            }
            SearchTarget { points }
        })
        .collect();
    (targets, weight)
}
