//! Prediction at the walls (SPEC 1.1), checked against derivations that do
//! not restate the implementation:
//!
//! * Monte Carlo: samples of `N(x̂, P)` pushed through `F`, the process noise
//!   and the mirror map (written out here), whose sample covariance must be
//!   `P(t+1|t)`;
//! * a metamorphic twin: an object about to bounce and its mirror image on
//!   the far side of the wall, moving back in, have the same prediction
//!   (the mirror map `m(x) = c + J x` commutes with `F`, and `F c = c`,
//!   `J G Q Gᵀ Jᵀ = G Q Gᵀ`), so every backend must score every placement of
//!   the two scenarios alike; the twin never touches the wall code.

use crate::common;
use crate::common::{LN_TOL, gpu, within_gpu, within_tie};
use activesense::backend::cpu::{Cpu, Kernel};
use activesense::backend::reference::Reference;
use activesense::generate::{RandomSpec, normal, random_scenario, uniform};
use activesense::model::motion::predict;
use activesense::progress::NoProgress;
use activesense::tracking::scorer::{Backend, Batch};
use activesense::tracking::search;
use activesense::{Motion, Problem, Scenario, ScoreForm};
use rand_chacha::ChaCha8Rng;
use rand_core::SeedableRng;

const WALLS: [f64; 4] = [0.0, 0.0, 1.0, 1.0];

/// The mirror map of SPEC 1.1, written out: a position past a wall goes to
/// its mirror image and that velocity turns round. Returns which axes mirrored.
fn mirror(x: &mut [f64; 4]) -> [bool; 2] {
    let mut hit = [false; 2];
    for axis in 0..2 {
        let (lo, hi) = (WALLS[axis], WALLS[axis + 2]);
        if x[axis] > hi || x[axis] < lo {
            x[axis] = if x[axis] > hi { 2.0 * hi - x[axis] } else { 2.0 * lo - x[axis] };
            x[axis + 2] = -x[axis + 2];
            hit[axis] = true;
        }
    }
    hit
}

/// 10⁵ samples of `N(x̂, P)`, propagated by `x' = F x + G w` (`w ~ N(0, q² I)`)
/// and mirrored, against `predict`: the sample mean and covariance must match
/// `x̂(t+1|t)` and `P(t+1|t)` within six standard errors. Every sample lies
/// past the wall (about 14 σ), so the map is linear on them and the
/// covariance transform is exact. Mirrors in x, in y, and in both.
#[test]
fn prediction_past_a_wall_matches_monte_carlo() {
    let seed = common::fresh_seed("prediction_past_a_wall_matches_monte_carlo");
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (dt, motion) = (0.05, Motion { damping: 0.98, velocity_noise: 0.05 });
    let q = motion.velocity_noise;
    // Position σ 0.01, velocity σ 0.05, strong correlations everywhere.
    let b = [[0.01, 0.0, 0.0, 0.0], [0.006, 0.008, 0.0, 0.0], [0.02, -0.03, 0.03, 0.0], [-0.025, 0.02, 0.02, 0.03]];
    let p0: [[f64; 4]; 4] = std::array::from_fn(|r| std::array::from_fn(|c| (0..4).map(|k| b[r][k] * b[c][k]).sum()));
    let l = faer::Mat::<f64>::from_fn(4, 4, |r, c| p0[r][c]).llt(faer::Side::Lower).unwrap().L().to_owned();
    let cases = [
        ("x", [0.95, 0.4, 4.0, 1.0], [true, false]),
        ("y", [0.3, 0.05, -1.0, -4.0], [false, true]),
        ("both", [0.04, 0.96, -3.8, 3.8], [true, true]),
    ];
    let n = 100_000;
    for (axes, mean, want_hit) in cases {
        let (x_pred, p_pred) = predict(&mean, &p0, dt, &motion, &WALLS);
        let f = activesense::model::motion::transition(dt, motion.damping);
        let mut samples = Vec::with_capacity(n);
        for _ in 0..n {
            let z: [f64; 4] = std::array::from_fn(|_| normal(&mut rng));
            let x0: [f64; 4] = std::array::from_fn(|r| mean[r] + (0..4).map(|k| l[(r, k)] * z[k]).sum::<f64>());
            let mut x1: [f64; 4] = std::array::from_fn(|r| (0..4).map(|k| f[(r, k)] * x0[k]).sum());
            x1[2] += q * normal(&mut rng);
            x1[3] += q * normal(&mut rng);
            assert_eq!(mirror(&mut x1), want_hit, "mirror in {axes}: a sample did not cross the wall");
            samples.push(x1);
        }
        let m: [f64; 4] = std::array::from_fn(|r| samples.iter().map(|s| s[r]).sum::<f64>() / n as f64);
        let cov: [[f64; 4]; 4] = std::array::from_fn(|r| {
            std::array::from_fn(|c| samples.iter().map(|s| (s[r] - m[r]) * (s[c] - m[c])).sum::<f64>() / (n - 1) as f64)
        });
        for r in 0..4 {
            let se = (p_pred[r][r] / n as f64).sqrt();
            assert!((m[r] - x_pred[r]).abs() <= 6.0 * se, "mirror in {axes}: mean[{r}] {} vs {}", m[r], x_pred[r]);
            for c in 0..4 {
                // Standard error of a sample covariance of Gaussian data.
                let se = ((p_pred[r][r] * p_pred[c][c] + p_pred[r][c].powi(2)) / n as f64).sqrt();
                assert!(
                    (cov[r][c] - p_pred[r][c]).abs() <= 6.0 * se,
                    "mirror in {axes}: P[{r}][{c}] = {} but the samples give {} (± {se})",
                    p_pred[r][c],
                    cov[r][c]
                );
            }
        }
    }
}

/// Puts every object of `s` about to bounce off a random wall or corner
/// (0.001–0.02 inside it, moving out fast enough to cross within `dt`), and
/// returns its mirror-image twin: each object reflected across the same
/// walls, on their far side and moving back in.
fn bouncing_and_twin(s: &mut Scenario, rng: &mut ChaCha8Rng) -> Scenario {
    let mut twin = s.clone();
    for (o, t) in s.objects.iter_mut().zip(&mut twin.objects) {
        let corner = uniform(rng) < 0.3;
        let first = (uniform(rng) * 2.0) as usize;
        let mut sign = [1.0f64; 4];
        for axis in 0..2 {
            if !(corner || axis == first) {
                continue;
            }
            let high = uniform(rng) < 0.5;
            let gap = 0.001 + 0.019 * uniform(rng);
            let speed = gap / s.dt + 0.05 + uniform(rng);
            let (lo, hi) = (WALLS[axis], WALLS[axis + 2]);
            o.mean[axis] = if high { hi - gap } else { lo + gap };
            o.mean[axis + 2] = if high { speed } else { -speed };
            t.mean[axis] = if high { 2.0 * hi - o.mean[axis] } else { 2.0 * lo - o.mean[axis] };
            t.mean[axis + 2] = -o.mean[axis + 2];
            sign[axis] = -1.0;
            sign[axis + 2] = -1.0;
        }
        t.covariance = std::array::from_fn(|r| std::array::from_fn(|c| sign[r] * sign[c] * o.covariance[r][c]));
        o.truth = None;
        t.truth = None;
    }
    twin
}

/// Whole plans near the walls: on random scenarios whose objects are about to
/// bounce, the reference scores every sampled placement as it scores the
/// mirror-image twin (which needs no mirroring), exhaustive and greedy search
/// agree between the two, and the `cpu` (both kernels) and `gpu` plans agree
/// with the reference within SPEC 3.
#[test]
fn plans_near_walls_match_the_mirror_image_twin_on_every_backend() {
    let seed = common::fresh_seed("plans_near_walls_match_the_mirror_image_twin_on_every_backend");
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let cpus = [Cpu { kernel: Kernel::Lemma }, Cpu { kernel: Kernel::Factor }];
    let gpu = gpu();
    let mut cases = 0;
    while cases < 24 {
        let k = cases as u64;
        let (sensors, objects) = [(1, 1), (2, 2), (2, 3), (3, 2), (1, 4), (3, 3)][cases % 6];
        let form = if cases % 2 == 0 { ScoreForm::Paper } else { ScoreForm::Log };
        let spec = RandomSpec { sensors, objects, max_pitches: if sensors == 3 { 1 } else { 2 }, form };
        let mut s = random_scenario(rand_core::Rng::next_u64(&mut rng), &spec);
        let twin = bouncing_and_twin(&mut s, &mut rng);
        let (a, b) = (Problem::new(&s).unwrap(), Problem::new(&twin).unwrap());
        // The prediction of `s` mirrored; the twin's did not need to.
        for (i, (pa, pb)) in a.objects().iter().zip(b.objects()).enumerate() {
            let raw = activesense::model::motion::transition(s.dt, s.motion.damping);
            let x1: Vec<f64> = (0..2).map(|r| (0..4).map(|c| raw[(r, c)] * s.objects[i].mean[c]).sum()).collect();
            assert!(x1.iter().enumerate().any(|(ax, &v)| v < WALLS[ax] || v > WALLS[ax + 2]), "case {k}: no bounce");
            for r in 0..4 {
                assert!((pa.mean[r] - pb.mean[r]).abs() < 1e-12, "case {k} object {i}: means differ");
            }
        }
        cases += 1;

        // Every sampled placement scores the same on both.
        let counts = a.candidate_counts();
        let idx: Vec<u32> = (0..200)
            .flat_map(|_| counts.iter().map(|&n| (uniform(&mut rng) * n as f64) as u32).collect::<Vec<_>>())
            .collect();
        let batch = Batch::new(sensors, &idx);
        let want = Reference.score_batch(&b, batch).unwrap();
        let got = Reference.score_batch(&a, batch).unwrap();
        for p in 0..batch.len() {
            common::assert_scores_close(&got[p], &want[p], &format!("case {k} placement {:?} vs twin", batch.get(p)));
        }
        // Searches: the twin's optimum, and every backend on the bouncing scenario.
        let best_twin = search::exhaustive(&Reference, &b, 1, &NoProgress).unwrap().ranked[0].scores.score;
        let best = search::exhaustive(&Reference, &a, 1, &NoProgress).unwrap().ranked[0].scores.score;
        assert!(
            (best - best_twin).abs() <= LN_TOL * best.abs().max(1.0),
            "case {k}: optimum {best} vs twin {best_twin}"
        );
        let greedy_ref = search::greedy(&Reference, &a, 1, &NoProgress).unwrap().ranked[0].scores.score;
        for cpu in &cpus {
            let got = search::exhaustive(cpu, &a, 1, &NoProgress).unwrap();
            let chosen = Reference::score(&a, &got.ranked[0].placement).unwrap().score;
            assert!(within_tie(chosen, best), "case {k} {:?}: exhaustive chose {chosen} < optimum {best}", cpu.kernel);
            let g = search::greedy(cpu, &a, 1, &NoProgress).unwrap();
            let g = Reference::score(&a, &g.ranked[0].placement).unwrap().score;
            assert!(
                within_tie(g, greedy_ref),
                "case {k} {:?}: greedy {g} vs reference greedy {greedy_ref}",
                cpu.kernel
            );
            let scores = cpu.score_batch(&a, batch).unwrap();
            for p in 0..batch.len() {
                common::assert_scores_close(&scores[p], &want[p], &format!("case {k} {:?} placement {p}", cpu.kernel));
            }
        }
        if let Some(g) = gpu {
            let got = search::exhaustive(g, &a, 1, &NoProgress).unwrap();
            let chosen = Reference::score(&a, &got.ranked[0].placement).unwrap().score;
            assert!(within_gpu(chosen, best), "case {k} gpu: exhaustive chose {chosen} < optimum {best}");
            let scores = g.score_batch(&a, batch).unwrap();
            for p in 0..batch.len() {
                let (x, w) = (scores[p].ln_e_all, want[p].ln_e_all);
                assert!((x - w).abs() <= common::GPU_TOL * w.abs().max(1.0), "case {k} gpu placement {p}: {x} vs {w}");
            }
        }
    }
}
