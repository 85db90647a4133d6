//! Contact-subset selection (eq. 60) on the device against the f64 reference.

use super::*;

/// Contact selection on the device (eq. 60, `shaders/tactile/subsets.wgsl`): the
/// chosen k-subset's f64 `ln det` is within SPEC 3's tolerance of the
/// reference's best, for k = 1, 2, 3, with and without already chosen sites,
/// on random problems; greedy and exhaustive selection through the device
/// agree with the CPU's the same way.
#[test]
fn contact_subsets_match_the_reference() {
    let Some(g) = gpu() else { return };
    use activesense::tactile::problem::ln_det_reference;
    use activesense::tactile::scorer::SubsetScorer;
    use activesense::tactile::select::{Strategy, select};
    let seed = common::fresh_seed("contact_subsets_match_the_reference");
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for t in 0..8u64 {
        let p = common::random_contact_problem(seed.wrapping_add(t), 8 + t as usize, 6);
        for k in 1..=3 {
            for base in [vec![], vec![0]] {
                let (want, _) = Reference.best_subset(&p, &base, k).unwrap();
                let progress = common::Counter::default();
                let (got, count) = g.best_subset_with(&p, &base, k, &progress).unwrap();
                assert_eq!(progress.0.into_inner(), count, "progress advances by the subsets scored");
                assert_eq!(got.len(), k);
                assert!(got.iter().all(|s| !base.contains(s)), "{got:?} repeats {base:?}");
                assert_eq!(count, activesense::tactile::problem::binomial(p.len() - base.len(), k));
                let with = |s: &[usize]| ln_det_reference(&p, &[base.clone(), s.to_vec()].concat());
                let (w, v) = (with(&want), with(&got));
                assert!(within(v, w), "problem {t} k {k} base {base:?}: gpu {got:?} ({v}) vs reference {want:?} ({w})");
            }
        }
        let cpu = activesense::backend::cpu::Cpu::default();
        for strategy in [Strategy::Greedy, Strategy::Exhaustive] {
            let a = select(strategy, g, &p, 2, &mut rng).unwrap();
            let b = select(strategy, &cpu, &p, 2, &mut rng).unwrap();
            assert!(within(a.ln_det, b.ln_det), "{strategy:?}: gpu {} vs cpu {}", a.ln_det, b.ln_det);
        }
    }
    // Too large a k is an error, not a panic.
    let p = common::random_contact_problem(seed, 8, 2);
    assert!(g.best_subset(&p, &[], 4).unwrap_err().to_string().contains("up to 3"));
}

/// Contact selection where some sites are far more informative than the
/// prior: a third of the sites have their information scaled by 10²–10⁷ (an
/// edge nearly along the line of sight does this by itself), on a prior
/// `J = Q Λ Qᵀ` with a random rotation `Q` and eigenvalues spread over
/// 10⁴–10⁸ (strongly correlated errors). The device's choice must be within
/// SPEC 3 of the reference's best, for k = 1, 2, 3, with and without a
/// chosen site. (An f32 Cholesky of the summed `J + Σ A_s` failed on such
/// sites and dropped them; the device now updates the whitened factor.)
#[test]
fn contact_subsets_with_dominant_sites_match_the_reference() {
    let Some(g) = gpu() else { return };
    use activesense::tactile::problem::ln_det_reference;
    use activesense::tactile::scorer::SubsetScorer;
    let seed = common::fresh_seed("contact_subsets_with_dominant_sites_match_the_reference");
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for t in 0..8u64 {
        let mut p = common::random_contact_problem(seed.wrapping_add(t), 10 + t as usize, 8);
        // Q from Gram–Schmidt on a random matrix.
        let mut q = [[0.0f64; 6]; 6];
        for r in 0..6 {
            let mut v: [f64; 6] = std::array::from_fn(|_| uniform(&mut rng) - 0.5);
            for prev in q.iter().take(r) {
                let d: f64 = (0..6).map(|c| v[c] * prev[c]).sum();
                (0..6).for_each(|c| v[c] -= d * prev[c]);
            }
            let n = v.iter().map(|x| x * x).sum::<f64>().sqrt();
            q[r] = v.map(|x| x / n);
        }
        // The prior's precision scale: the geometric mean of its diagonal.
        let scale = (0..6).map(|r| p.info[r * 6 + r].ln()).sum::<f64>() / 6.0;
        let span = 4.0 + 4.0 * uniform(&mut rng);
        let lambda: [f64; 6] =
            std::array::from_fn(|i| (scale + span * std::f64::consts::LN_10 * (i as f64 / 5.0 - 0.5)).exp());
        for r in 0..6 {
            for c in 0..6 {
                p.info[r * 6 + c] = (0..6).map(|i| q[i][r] * lambda[i] * q[i][c]).sum();
            }
        }
        for s in (0..p.len()).filter(|s| s % 3 == t as usize % 3) {
            let gain = 10f64.powf(1.0 + 2.5 * uniform(&mut rng));
            p.factors[s].iter_mut().for_each(|x| *x *= gain);
        }
        for k in 1..=3 {
            for base in [vec![], vec![1]] {
                let (want, _) = Reference.best_subset(&p, &base, k).unwrap();
                let (got, _) = g.best_subset(&p, &base, k).unwrap();
                let with = |s: &[usize]| ln_det_reference(&p, &[base.clone(), s.to_vec()].concat());
                let (w, v) = (with(&want), with(&got));
                assert!(
                    within(v, w),
                    "problem {t} (span 1e{span:.1}) k {k} base {base:?}: gpu {got:?} ({v}) vs reference {want:?} ({w})"
                );
            }
        }
    }
}

/// The shared packed Cholesky log-determinant of `common.wgsl` against faer,
/// for well-conditioned 4×4 and 6×6 SPD matrices of spread-out scales, and a
/// non-SPD one.
#[test]
fn shared_cholesky_log_det_matches_faer() {
    let Some(g) = gpu() else { return };
    let seed = common::fresh_seed("shared_cholesky_log_det_matches_faer");
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for order in [4usize, 6] {
        let mut mats = Vec::new();
        let mut want = Vec::new();
        for _ in 0..200 {
            // A = D C D: C = B Bᵀ + I/2 is well conditioned (condition number
            // below 3), D scales the rows over three decades. Cholesky is
            // invariant to D, so f32 must do as well as on C.
            let b: Vec<Vec<f64>> = (0..order)
                .map(|_| (0..order).map(|_| (uniform(&mut rng) - 0.5) / (order as f64).sqrt()).collect())
                .collect();
            let d: Vec<f64> = (0..order).map(|_| 10f64.powf(3.0 * uniform(&mut rng) - 1.5)).collect();
            let a = faer::Mat::<f64>::from_fn(order, order, |r, c| {
                let cc = (0..order).map(|k| b[r][k] * b[c][k]).sum::<f64>() + if r == c { 0.5 } else { 0.0 };
                d[r] * cc * d[c]
            });
            let mut packed = [0f32; 21];
            for r in 0..order {
                for c in 0..=r {
                    packed[r * (r + 1) / 2 + c] = a[(r, c)] as f32;
                }
            }
            mats.push(packed);
            // The device sees the f32-rounded matrix: compare with its exact ln det.
            let rounded = faer::Mat::<f64>::from_fn(order, order, |r, c| {
                let (r, c) = if r >= c { (r, c) } else { (c, r) };
                packed[r * (r + 1) / 2 + c] as f64
            });
            want.push(rounded.determinant().ln());
        }
        let mut bad = [0f32; 21];
        bad[0] = 1.0;
        bad[2] = -1.0; // diag(1, −1, …): not positive definite
        mats.push(bad);
        let got = g.ln_det_packed(order as u32, &mats).unwrap();
        for (k, w) in want.iter().enumerate() {
            let gk = got[k] as f64;
            assert!((gk - w).abs() <= 1e-4 * w.abs().max(1.0), "order {order} matrix {k}: {gk} vs {w}");
        }
        assert_eq!(got[want.len()], f32::MIN, "a non-SPD matrix gives LOWEST");
    }
}

/// Contact subsets with the last sites split into blocks of 3 (a forced small
/// loop budget), k = 2 and 3, against the reference.
#[test]
fn contact_subsets_in_blocks_match_the_reference() {
    let Some(_) = gpu() else { return };
    use activesense::tactile::problem::ln_det_reference;
    use activesense::tactile::scorer::SubsetScorer;
    let seed = common::fresh_seed("contact_subsets_in_blocks_match_the_reference");
    let blocked = Gpu::new(true).unwrap().with_loop_budget(1024 + 3 * activesense::backend::gpu::SUBSET_TRIPS);
    for t in 0..4u64 {
        let p = common::random_contact_problem(seed.wrapping_add(t), 15 + t as usize, 5);
        for k in 2..=3 {
            let (want, _) = Reference.best_subset(&p, &[], k).unwrap();
            let (got, _) = blocked.best_subset(&p, &[], k).unwrap();
            let (w, v) = (ln_det_reference(&p, &want), ln_det_reference(&p, &got));
            assert!(within(v, w), "problem {t} k {k}: blocked gpu {got:?} ({v}) vs reference {want:?} ({w})");
        }
    }
    // Blocks at the driver's real limit: with the default budget a block is
    // (LOOP_BUDGET − LOOP_MARGIN) / SUBSET_TRIPS last sites, so 700 sites
    // fill a block; if SUBSET_TRIPS undercounted the shader's loop trips,
    // llvmpipe would cut the loop and the status flag makes this an error.
    let g = gpu().unwrap();
    let p = common::random_contact_problem(seed, 700, 0);
    let (want, _) = Reference.best_subset(&p, &[], 2).unwrap();
    let (got, count) = g.best_subset(&p, &[], 2).expect("no loop cut at the default budget");
    assert_eq!(count, activesense::tactile::problem::binomial(700, 2));
    let (w, v) = (ln_det_reference(&p, &want), ln_det_reference(&p, &got));
    assert!(within(v, w), "700 sites k 2: gpu {got:?} ({v}) vs reference {want:?} ({w})");
}
