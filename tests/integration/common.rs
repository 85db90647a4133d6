//! Shared helpers of the integration tests.
#![allow(clippy::needless_range_loop)]
#![allow(dead_code)]

use activesense::backend::Scorer;
use activesense::{Problem, Scores};

/// SPEC 3 tolerance on `ln E_all`, applied here to the f64 fast path, which
/// must do far better than the f32 bound: `|Δ| ≤ tol · max(1, |ref|)`.
pub const LN_TOL: f64 = 1e-9;

/// A seed for this run: `ACTIVESENSE_TEST_SEED` if set (to replay a
/// failure), otherwise fresh from the clock. Printed so a failure names it.
pub fn fresh_seed(test: &str) -> u64 {
    activesense::generate::test_seed(test)
}

/// Asserts that `got` agrees with the reference `want`.
pub fn assert_scores_close(got: &Scores, want: &Scores, what: &str) {
    let tol = LN_TOL * want.ln_e_all.abs().max(1.0);
    assert!(
        (got.ln_e_all - want.ln_e_all).abs() <= tol,
        "{what}: ln_e_all {} vs reference {}",
        got.ln_e_all,
        want.ln_e_all
    );
    let ea_tol = 1e-12 * want.e_assoc.abs().max(1e-300);
    assert!(
        (got.e_assoc - want.e_assoc).abs() <= ea_tol,
        "{what}: e_assoc {} vs reference {}",
        got.e_assoc,
        want.e_assoc
    );
    assert!(got.score.is_finite(), "{what}: non-finite score {}", got.score);
    assert!(
        (got.score - want.score).abs() <= LN_TOL * want.score.abs().max(1.0),
        "{what}: score {} vs reference {}",
        got.score,
        want.score
    );
}

/// Asserts that `backend`'s batch scoring into columns, whichever columns
/// are asked for, writes `want` (its `score_batch` of `batch`) bit for bit
/// into those and leaves the others alone.
pub fn assert_columns_are_scores(
    backend: &dyn activesense::tracking::scorer::Backend,
    problem: &Problem,
    batch: activesense::tracking::scorer::Batch<'_>,
    want: &[Scores],
    what: &str,
) {
    let n = batch.len();
    for ask in 0..4 {
        let (mut s, mut l, mut a) = (vec![f64::NAN; n], vec![7.0; n], vec![7.0; n]);
        let out = activesense::tracking::scorer::Columns {
            score: &mut s,
            ln_e_all: (ask & 1 == 1).then_some(&mut l[..]),
            e_assoc: (ask & 2 == 2).then_some(&mut a[..]),
        };
        backend.score_into(problem, batch, out).unwrap();
        for k in 0..n {
            let asked = |bit: usize, v: f64| if ask & bit == bit { v } else { 7.0 };
            assert_eq!(s[k].to_bits(), want[k].score.to_bits(), "{what}, columns {ask}, placement {k}: score");
            assert_eq!(l[k].to_bits(), asked(1, want[k].ln_e_all).to_bits(), "{what}, columns {ask}: ln E_all of {k}");
            assert_eq!(a[k].to_bits(), asked(2, want[k].e_assoc).to_bits(), "{what}, columns {ask}: E_a of {k}");
        }
    }
}

/// Whether `got` is within the tie tolerance of the optimum `best` (both
/// reference scores): SPEC 1.5 lets a backend return any such placement.
pub fn within_tie(got: f64, best: f64) -> bool {
    got >= best - LN_TOL * best.abs().max(1.0)
}

/// A random contact-selection problem: `points` random model points and
/// random edges at a random pose, with a random SPD prior information
/// (position σ 5–30 mm, angles 0.02–0.2 rad, random correlations).
pub fn random_contact_problem(seed: u64, points: usize, edges: usize) -> activesense::tactile::problem::ContactProblem {
    use activesense::generate::uniform;
    use activesense::scenario::tactile::*;
    use rand_chacha::ChaCha8Rng;
    use rand_core::SeedableRng;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut u = |lo: f64, hi: f64| lo + (hi - lo) * uniform(&mut rng);
    let vertices: Vec<[f64; 3]> =
        (0..points.max(2)).map(|_| [u(-0.06, 0.06), u(-0.06, 0.06), u(-0.06, 0.06)]).collect();
    let n = vertices.len();
    let edge_list: Vec<[usize; 2]> = (0..edges).map(|k| [k % n, (k * 7 + 1) % n]).filter(|e| e[0] != e[1]).collect();
    let pose = [u(-0.1, 0.1), u(-0.1, 0.1), u(0.4, 0.9), u(-1.0, 1.0), u(-1.0, 1.0), u(-3.0, 3.0)];
    let sd = [u(0.005, 0.03), u(0.005, 0.03), u(0.005, 0.03), u(0.02, 0.2), u(0.02, 0.2), u(0.02, 0.2)];
    let mut b = [[0.0; 6]; 6];
    for r in 0..6 {
        for c in 0..6 {
            b[r][c] = sd[r] * if r == c { 1.0 } else { u(-0.4, 0.4) };
        }
    }
    let mut cov = [[0.0; 6]; 6];
    for r in 0..6 {
        for c in 0..6 {
            cov[r][c] = (0..6).map(|k| b[r][k] * b[c][k]).sum::<f64>() + if r == c { 1e-8 } else { 0.0 };
        }
    }
    let diag = |d: &[f64]| {
        let mut m = vec![vec![0.0; d.len()]; d.len()];
        for k in 0..d.len() {
            m[k][k] = d[k] * d[k];
        }
        m
    };
    let pt = diag(&[u(0.0005, 0.003), u(0.0005, 0.003), u(0.0005, 0.003)]);
    let ed = diag(&[u(0.005, 0.02), u(0.005, 0.02), u(0.0005, 0.003), u(0.0005, 0.003)]);
    let model = ObjectModel { name: "random".into(), vertices, edges: edge_list, faces: Vec::new() };
    let scenario = TactileScenario {
        version: 1,
        model: ModelRef::Inline(model.clone()),
        truth: pose,
        prior: Prior { mean: pose, covariance: cov },
        camera: FusionCamera { focal_length: 1.0, noise: [[1e-5, 0.0], [0.0, 1e-5]], points: vec![0] },
        tactile: Tactile {
            point_noise: [0, 1, 2].map(|r| [0, 1, 2].map(|c| pt[r][c])),
            edge_noise: [0, 1, 2, 3].map(|r| [0, 1, 2, 3].map(|c| ed[r][c])),
        },
        sites: Sites::default(),
    };
    scenario.validate(&model).unwrap();
    let prior = activesense::tactile::ekf::PoseEstimate::new(pose, &cov).unwrap();
    let (sites, _) = activesense::tactile::sites::candidate_sites(&scenario, &model, &pose);
    activesense::tactile::problem::ContactProblem::new(prior.info, sites, &pose, &scenario).unwrap()
}

/// SPEC 3: `|Δ ln E_all| ≤ 1e-4 · max(1, |ref|)`.
pub const GPU_TOL: f64 = 1e-4;

/// The GPU backend on any adapter (lavapipe included), opened once, or
/// `None` (said on stderr) when no adapter is usable.
/// `ACTIVESENSE_REQUIRE_GPU=1` makes a missing adapter a failure.
#[cfg(feature = "gpu")]
pub fn gpu_device() -> Option<&'static activesense::backend::gpu::Gpu> {
    use activesense::backend::gpu::Gpu;
    use std::sync::OnceLock;
    static GPU: OnceLock<Option<Gpu>> = OnceLock::new();
    let g = GPU.get_or_init(|| match Gpu::new(true) {
        Ok(g) => {
            eprintln!("GPU tests run on: {}", activesense::tracking::scorer::Backend::describe(&g));
            Some(g)
        }
        Err(e) => {
            if std::env::var("ACTIVESENSE_REQUIRE_GPU").as_deref() == Ok("1") {
                panic!("ACTIVESENSE_REQUIRE_GPU=1 but no adapter is usable: {e}");
            }
            None
        }
    });
    if g.is_none() {
        eprintln!("SKIPPED: no GPU adapter (set ACTIVESENSE_REQUIRE_GPU=1 to make this a failure)");
    }
    g.as_ref()
}

/// [`gpu_device`] as a backend of both applications; always `None` in a
/// build without the `gpu` feature (the GPU halves of the tests are skipped).
pub fn gpu() -> Option<&'static dyn Scorer> {
    #[cfg(feature = "gpu")]
    return gpu_device().map(|g| g as &dyn Scorer);
    #[cfg(not(feature = "gpu"))]
    None
}

/// Whether an f32 search's choice `got` is within SPEC 3's tolerance of the
/// f64 optimum `best`.
pub fn within_gpu(got: f64, best: f64) -> bool {
    got >= best - GPU_TOL * best.abs().max(1.0)
}

/// A [`activesense::progress::Progress`] that counts what it is told.
#[derive(Default)]
pub struct Counter(pub std::sync::atomic::AtomicU64);

impl activesense::progress::Progress for Counter {
    fn advance(&self, n: u64) {
        self.0.fetch_add(n, std::sync::atomic::Ordering::Relaxed);
    }
}
