//! The GPU backend against the f64 reference: shader validation without a
//! device, and stage-1 tables, batch scores, greedy and exhaustive search on
//! an adapter (lavapipe in CI) over random scenarios drawn fresh every run.
//!
//! Without an adapter these tests print that they were skipped, unless
//! `ACTIVESENSE_REQUIRE_GPU=1`, which makes a missing adapter a failure.

use crate::common;
use crate::common::{GPU_TOL, gpu_device as gpu, marginal, within_gpu as within};
use wgpu::naga;

use activesense::backend::gpu::{Gpu, shader_sources};
use activesense::backend::reference::Reference;
use activesense::generate::{RandomSpec, random_scenario, uniform};
use activesense::model::{arm::camera_pose, camera::observe};
use activesense::progress::NoProgress;
use activesense::tracking::score::{association_variance, inverse_min_distance};
use activesense::tracking::scorer::{Backend, Batch, SearchSpace};
use activesense::tracking::search;
use activesense::{Problem, Scenario, ScoreForm, Scores};
use rand_chacha::ChaCha8Rng;
use rand_core::SeedableRng;

/// A random scenario whose visibility decisions are not marginal.
fn scenario(seed: u64, sensors: usize, objects: usize, max_pitches: u32, form: ScoreForm) -> Problem {
    for attempt in 0.. {
        let mut s = random_scenario(seed.wrapping_add(attempt), &RandomSpec { sensors, objects, max_pitches, form });
        if attempt % 3 == 1 {
            // Joint limits that remove candidates.
            for sensor in &mut s.sensors {
                let q = sensor.joints;
                sensor.joint_limits =
                    Some([[q[0] - 0.05, q[0] + 1.0], [q[1] - 1.0, q[1] + 1.0], [q[2] - 1.0, q[2] + 0.05]]);
            }
        }
        let p = Problem::new(&s).unwrap();
        if !marginal(&p, 1e-4) {
            return p;
        }
    }
    unreachable!()
}

/// Whether sensor `j`'s `1/D_j` at candidate `c` is ill-conditioned for f32:
/// moving the camera by 1e-7 (the rounding of f32 forward kinematics) changes
/// it by more than 2e-5 relatively. This happens when two objects lie almost
/// on one ray from the camera, so that their image coordinates nearly cancel;
/// no f32 evaluation can meet SPEC 3's 1e-4 there, so E_a is compared only
/// where it is well conditioned (ln E_all is compared everywhere).
fn ill_conditioned(problem: &Problem, j: usize, c: usize) -> bool {
    let s = problem.scenario();
    let sensor = &s.sensors[j];
    let inv_d = |pose: &activesense::model::arm::CameraPose| {
        let seen: Vec<(f64, f64)> = problem
            .objects()
            .iter()
            .filter_map(|o| {
                observe(&sensor.camera, pose, o.position()).map(|ob| {
                    (ob.h, association_variance(ob.predicted_variance(&o.cov), ob.variance, s.score.association_noise))
                })
            })
            .collect();
        inverse_min_distance(&seen, s.score.d_floor)
    };
    let pose = camera_pose(sensor, problem.sensor(j).candidates[c].joints);
    let base = inv_d(&pose);
    [[1e-7, 0.0], [0.0, 1e-7], [-1e-7, 0.0], [0.0, -1e-7]].iter().any(|d| {
        let mut q = pose;
        q.position = [pose.position[0] + d[0], pose.position[1] + d[1]];
        (inv_d(&q) - base).abs() > 2e-5 * base
    })
}

fn assert_gpu_close(got: &Scores, want: &Scores, what: &str) {
    let tol = GPU_TOL * want.ln_e_all.abs().max(1.0);
    assert!((got.ln_e_all - want.ln_e_all).abs() <= tol, "{what}: ln_e_all {} vs {}", got.ln_e_all, want.ln_e_all);
    assert!(got.score.is_finite(), "{what}: non-finite score");
}

fn assert_assoc_close(got: &Scores, want: &Scores, what: &str) {
    assert!(
        (got.e_assoc - want.e_assoc).abs() <= GPU_TOL * want.e_assoc.abs(),
        "{what}: e_assoc {} vs {}",
        got.e_assoc,
        want.e_assoc
    );
}

#[test]
fn shaders_parse_and_validate_with_naga() {
    for (name, src) in shader_sources() {
        let module =
            naga::front::wgsl::parse_str(&src).unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(&src)));
        naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::empty())
            .validate(&module)
            .unwrap_or_else(|e| panic!("{name}: {e:?}"));
    }
}

/// Every host struct of `backend::gpu::layout` against its WGSL twin, as
/// naga lays the shader out: the same size and, field by field in order,
/// the same names and byte offsets. The top-k entries and subset results
/// are `vec4<u32>` in WGSL: their host twins must match that array stride.
#[test]
fn host_structs_match_the_wgsl_layouts() {
    use activesense::backend::gpu::layout::*;
    use std::mem::{offset_of, size_of};
    let modules: Vec<(String, naga::Module)> = shader_sources()
        .into_iter()
        .map(|(name, src)| (name.to_string(), naga::front::wgsl::parse_str(&src).unwrap()))
        .collect();
    // (size, [(field, offset)]) of a struct.
    type Layout = (u32, Vec<(String, u32)>);
    let wgsl = |shader: &str, name: &str| -> Layout {
        let (_, m) = modules.iter().find(|(n, _)| n == shader).unwrap_or_else(|| panic!("no shader {shader}"));
        let ty = m.types.iter().find(|(_, t)| t.name.as_deref() == Some(name)).unwrap_or_else(|| panic!("no {name}"));
        match &ty.1.inner {
            naga::TypeInner::Struct { members, span } => {
                (*span, members.iter().map(|f| (f.name.clone().unwrap_or_default(), f.offset)).collect())
            }
            other => panic!("{name} is not a struct: {other:?}"),
        }
    };
    macro_rules! host {
        ($t:ty, $($f:ident),+) => {
            (size_of::<$t>() as u32, vec![$((stringify!($f).to_string(), offset_of!($t, $f) as u32)),+])
        };
    }
    let cases: Vec<(&str, &str, Layout)> = vec![
        (
            "stage1",
            "Stage1Params",
            host!(Stage1Params, n_objects, n_candidates, innovation, row, d_floor, detection, _pad1, _pad2),
        ),
        (
            "stage1",
            "SensorRecord",
            host!(SensorRecord, base_x, base_y, heading, l1, l2, l3, focal_length, c1, c2, half_width, min_depth, _pad),
        ),
        ("stage1", "ObjectRecord", host!(ObjectRecord, x, y, l00, l10, l11, p00, p01, p11)),
        ("stage1", "CandidateRecord", host!(CandidateRecord, q1, q2, q3, sensor)),
        ("batch", "BatchParams", host!(BatchParams, n_objects, width, count, with_assoc, row, _pad0, _pad1, _pad2)),
        (
            "search",
            "SearchParams",
            host!(
                SearchParams,
                n_objects,
                n_outer,
                has_a,
                n_b,
                inner,
                k,
                with_assoc,
                log_form,
                lambda,
                slot0,
                rem0,
                count,
                per_thread,
                slot_base,
                stride,
                n_groups,
                chunk,
                row,
                fused,
                _pad1
            ),
        ),
        ("subsets", "SubsetParams", host!(SubsetParams, n, k, outer, offset, block, blocks, _pad0, _pad1)),
        ("linalg_check", "CheckParams", host!(CheckParams, order, count, _pad0, _pad1)),
    ];
    for (shader, name, host) in cases {
        assert_eq!(host, wgsl(shader, name), "{shader}.wgsl {name}: (size, fields) host vs WGSL");
    }
    let stride = |shader: &str, var: &str| -> u32 {
        let (_, m) = modules.iter().find(|(n, _)| n == shader).unwrap();
        let (_, g) = m.global_variables.iter().find(|(_, g)| g.name.as_deref() == Some(var)).unwrap();
        match m.types[g.ty].inner {
            naga::TypeInner::Array { stride, .. } => stride,
            ref other => panic!("{var} is not an array: {other:?}"),
        }
    };
    assert_eq!(size_of::<TopKEntry>() as u32, stride("search", "acc"));
    assert_eq!(size_of::<TopKEntry>() as u32, stride("search", "results"));
    assert_eq!(size_of::<SubsetResult>() as u32, stride("subsets", "result"));
}

#[test]
fn stage1_table_matches_the_host_model() {
    let Some(g) = gpu() else { return };
    let seed = common::fresh_seed("stage1_table_matches_the_host_model");
    let (mut checked, mut skipped) = (0, 0);
    for (k, objects) in [1usize, 2, 5].into_iter().enumerate() {
        let p = scenario(seed + k as u64 * 1000, 3, objects, 2, ScoreForm::Log);
        let t = g.stage1(&p).unwrap();
        for j in 0..p.n_sensors() {
            for c in 0..p.sensor(j).candidates.len() {
                let row = t.offsets[j] as usize + c;
                for i in 0..objects {
                    let host = p.entry(j, c, i);
                    let w = t.w[row * objects + i].map(|v| v as f64);
                    let dev = [w[0] * w[0], w[0] * w[1], w[1] * w[1]];
                    let scale = host.white[0] + host.white[2];
                    assert_eq!(host.obs.is_some(), scale > 0.0);
                    for q in 0..3 {
                        assert!(
                            (dev[q] - host.white[q]).abs() <= 1e-4 * scale.max(1e-30),
                            "sensor {j} candidate {c} object {i}: w wᵀ {dev:?} vs {:?}",
                            host.white
                        );
                    }
                }
                let want = p.sensor(j).inv_d[c];
                let got = t.inv_d[row] as f64;
                if ill_conditioned(&p, j, c) {
                    skipped += 1;
                    continue;
                }
                checked += 1;
                assert!((got - want).abs() <= 1e-4 * want, "sensor {j} candidate {c}: 1/D {got} vs {want}");
            }
        }
    }
    eprintln!("1/D_j compared on {checked} candidates, {skipped} ill-conditioned ones left out");
    assert!(checked > 10 * skipped, "too few well-conditioned candidates: {checked} vs {skipped}");
}

#[test]
fn batch_scores_match_the_reference() {
    let Some(g) = gpu() else { return };
    let seed = common::fresh_seed("batch_scores_match_the_reference");
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for case in 0..12u64 {
        let (sensors, objects) = [(1, 1), (2, 2), (3, 3), (2, 4), (3, 1), (4, 2)][case as usize % 6];
        let form = if case % 2 == 0 { ScoreForm::Paper } else { ScoreForm::Log };
        let p = scenario(seed ^ (case << 32), sensors, objects, 2, form);
        let counts = p.candidate_counts();
        for width in 1..=sensors {
            let idx: Vec<u32> = (0..300)
                .flat_map(|_| (0..width).map(|j| (uniform(&mut rng) * counts[j] as f64) as u32).collect::<Vec<_>>())
                .collect();
            let batch = Batch::new(width, &idx);
            let want = Reference.score_batch(&p, batch).unwrap();
            let got = g.score_batch(&p, batch).unwrap();
            for k in 0..batch.len() {
                let what = format!("case {case} placement {:?}", batch.get(k));
                assert_gpu_close(&got[k], &want[k], &what);
                if !batch.get(k).iter().enumerate().any(|(j, &c)| ill_conditioned(&p, j, c as usize)) {
                    assert_assoc_close(&got[k], &want[k], &what);
                }
            }
        }
    }
}

#[test]
fn searches_choose_f64_optimal_placements() {
    let Some(g) = gpu() else { return };
    let seed = common::fresh_seed("searches_choose_f64_optimal_placements");
    let chunked = Gpu::new(true).unwrap().with_chunk(1000);
    for case in 0..10u64 {
        // 1 object, 3+ objects, 3 sensors (27³ placements), joint limits (in `scenario`).
        let (sensors, objects, pitches) = [(2, 2, 2), (2, 1, 2), (3, 3, 1), (2, 4, 2), (3, 2, 1)][case as usize % 5];
        let form = if case % 2 == 0 { ScoreForm::Paper } else { ScoreForm::Log };
        let p = scenario(seed ^ (case << 40), sensors, objects, pitches, form);
        let want = search::exhaustive(&Reference, &p, 5, &NoProgress).unwrap();
        let best = want.ranked[0].scores.score;
        for (name, b) in [("gpu", g), ("gpu chunked", &chunked)] {
            let got = search::exhaustive(b, &p, 5, &NoProgress).unwrap();
            assert_eq!(got.evaluated, want.evaluated);
            assert_eq!(got.ranked.len(), 5);
            let chosen = Reference::score(&p, &got.ranked[0].placement).unwrap();
            assert!(within(chosen.score, best), "case {case} {name}: chose {} < optimum {best}", chosen.score);
            for (r, (gr, wr)) in got.ranked.iter().zip(&want.ranked).enumerate() {
                assert!(
                    within(gr.scores.score, wr.scores.score),
                    "case {case} {name}: rank {r} {} vs {}",
                    gr.scores.score,
                    wr.scores.score
                );
            }
            // Greedy: every stage within tolerance of the reference's own stage optimum.
            let gg = search::greedy(b, &p, 1, &NoProgress).unwrap();
            let mut prefix = Vec::new();
            for j in 0..p.n_sensors() {
                let stage = Reference.best(&p, &SearchSpace::greedy_stage(&p, &prefix), 1, &NoProgress).unwrap();
                let pick = gg.ranked[0].placement[j];
                prefix.push(pick);
                let mine = Reference::score(&p, &prefix).unwrap().score;
                assert!(within(mine, stage.ranked[0].scores.score), "case {case} {name}: greedy stage {j}");
            }
        }
    }
}

#[test]
fn invisible_objects_and_the_paper_scenario() {
    let Some(g) = gpu() else { return };
    let mut s = Scenario::load("scenarios/paper_tracking.json").unwrap();
    let p = Problem::new(&s).unwrap();
    let got = search::exhaustive(g, &p, 1, &NoProgress).unwrap();
    let want = search::exhaustive(&activesense::backend::cpu::Cpu::default(), &p, 1, &NoProgress).unwrap();
    assert!(within(Reference::score(&p, &got.ranked[0].placement).unwrap().score, want.ranked[0].scores.score));
    // Cameras looking away: every placement is the prior's, and finite.
    for sensor in &mut s.sensors {
        sensor.base_heading = -std::f64::consts::FRAC_PI_2;
        sensor.joint_limits = None;
        sensor.camera.half_width = 0.05;
    }
    s.candidates.max_pitches = 1;
    let p = Problem::new(&s).unwrap();
    let got = search::exhaustive(g, &p, 3, &NoProgress).unwrap();
    let prior: Vec<f64> = p.objects().iter().map(|o| o.ln_det_info).collect();
    for r in &got.ranked {
        assert!(r.scores.score.is_finite());
        assert!((r.scores.ln_e_all - activesense::tracking::score::ln_e_all(&prior)).abs() < 1e-9);
    }
    let batch = g.score_batch(&p, Batch::new(2, &[0, 0, 26, 26])).unwrap();
    assert!(batch.iter().all(|b| b.score.is_finite()));
}

#[test]
fn unsupported_requests_are_errors() {
    let Some(g) = gpu() else { return };
    let p = Problem::new(&Scenario::load("scenarios/paper_tracking.json").unwrap()).unwrap();
    let e = g.best(&p, &SearchSpace::full(&p), 17, &NoProgress).unwrap_err().to_string();
    assert_eq!(e, "backend gpu: top-k of 17 exceeds the device reduction's 16");
}

/// The planner's backend must not change the closed loop beyond the f32 tie
/// tolerance: along a real trajectory, at every step the GPU's greedy and
/// exhaustive choices score (in f64) within tolerance of the CPU's.
#[test]
fn planning_along_a_trajectory_matches_the_cpu() {
    let Some(g) = gpu() else { return };
    use activesense::tracking::simulate::{Policy, Settings, planning_scenario, run};
    let cpu = activesense::backend::cpu::Cpu::default();
    let s = Scenario::load("scenarios/paper_tracking.json").unwrap();
    let seed = common::fresh_seed("planning_along_a_trajectory_matches_the_cpu");
    let r =
        run(&s, Policy::Greedy, 0, seed, &Settings { steps: 12, ..Settings::default() }, &cpu, &NoProgress).unwrap();
    for rec in &r.steps {
        let p = Problem::new(&planning_scenario(&s, rec)).unwrap();
        for search in [activesense::Search::Greedy, activesense::Search::Exhaustive] {
            let want = search::run(search, &cpu, &p, 1, &NoProgress).unwrap().ranked[0].scores.score;
            let got = search::run(search, g, &p, 1, &NoProgress).unwrap();
            let got = Reference::score(&p, &got.ranked[0].placement).unwrap().score;
            assert!(within(got, want), "step {} {search:?}: gpu {got} vs cpu {want}", rec.step);
        }
    }
}

/// Refine on the GPU (coordinate ascent through device searches) reaches a
/// local optimum at least as good as the CPU's greedy, and exact search with
/// the GPU's refine result as incumbent returns the CPU's exhaustive choice.
#[test]
fn refine_and_exact_with_a_gpu_incumbent() {
    let Some(g) = gpu() else { return };
    let cpu = activesense::backend::cpu::Cpu::default();
    let seed = common::fresh_seed("refine_and_exact_with_a_gpu_incumbent");
    for k in 0..8u64 {
        // Three and four sensors: exact search's leaves batched on the device.
        let spec = RandomSpec { sensors: 3 + (k % 2) as usize, objects: 2, max_pitches: 1, form: ScoreForm::Log };
        let p = Problem::new(&random_scenario(seed.wrapping_add(k), &spec)).unwrap();
        if marginal(&p, 1e-4) {
            continue;
        }
        let greedy = search::greedy(&cpu, &p, 1, &NoProgress).unwrap().ranked[0].scores.score;
        let refine = search::refine(g, &p, 1, &NoProgress).unwrap();
        let refined = Reference::score(&p, &refine.ranked[0].placement).unwrap().score;
        assert!(
            within(refined, greedy) || refined >= greedy,
            "scenario {k}: gpu refine {refined} < cpu greedy {greedy}"
        );
        // The leaves are the device's (f32 ranking, f64 rescores of its best
        // k + 7 per batch): exhaustive search's result to SPEC 3's tolerance,
        // as the device's own exhaustive search is.
        let (exact, stats) = search::exact(g, &p, 1, refine.ranked[0].scores.score, &NoProgress).unwrap();
        let brute = search::exhaustive(&cpu, &p, 1, &NoProgress).unwrap();
        let best = brute.ranked[0].scores.score;
        let got = Reference::score(&p, &exact.ranked[0].placement).unwrap().score;
        assert!(within(got, best) && got <= best + 1e-9 * best.abs(), "scenario {k}: gpu exact {got} vs {best}");
        assert!(stats.evaluated > 0 && stats.evaluated <= brute.evaluated, "scenario {k}: {stats:?}");
        // Top-3 from no incumbent: every leaf batch goes through the device.
        let (exact, _) = search::exact(g, &p, 3, f64::NEG_INFINITY, &NoProgress).unwrap();
        let (cpu_exact, _) = search::exact(&cpu, &p, 3, f64::NEG_INFINITY, &NoProgress).unwrap();
        assert_eq!(exact.ranked.len(), 3, "scenario {k}");
        for (r, (a, b)) in exact.ranked.iter().zip(&cpu_exact.ranked).enumerate() {
            let (got, want) = (a.scores.score, b.scores.score);
            assert!(
                within(got, want) && got <= want + 1e-9 * want.abs(),
                "scenario {k}, rank {r}: gpu {got} ({:?}) vs cpu {want} ({:?})",
                a.placement,
                b.placement
            );
        }
        let mut distinct: Vec<_> = exact.ranked.iter().map(|r| r.placement.clone()).collect();
        distinct.dedup();
        assert_eq!(distinct.len(), 3, "scenario {k}: {distinct:?}");
    }
}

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

/// A random scenario of `sensors` sensors and `objects` objects whose
/// candidate counts are lopsided (each joint's window cut at random between
/// one candidate and all 2·max_pitches + 1), with `min_total..=max_total`
/// placements, and whose visibility decisions are not marginal for f32.
fn lopsided(rng: &mut ChaCha8Rng, sensors: usize, objects: usize, min_total: f64, max_total: f64) -> Problem {
    loop {
        let form = if uniform(rng) < 0.5 { ScoreForm::Paper } else { ScoreForm::Log };
        let max_pitches = if uniform(rng) < 0.5 { 1 } else { 2 };
        let mut s = random_scenario(rand_core::Rng::next_u64(rng), &RandomSpec { sensors, objects, max_pitches, form });
        let pitch = s.candidates.pitch_deg.to_radians();
        let k = max_pitches as f64;
        let mut total = 1.0;
        for sensor in &mut s.sensors {
            let q = sensor.joints;
            // Per joint: keep k_lo..=k_hi pitches, 1 to 2K + 1 candidates.
            let limits = [0, 1, 2].map(|i| {
                let lo = (uniform(rng) * (2.0 * k + 1.0)).floor() - k;
                let hi = lo + (uniform(rng) * (k - lo + 1.0)).floor();
                [q[i] + (lo - 0.5) * pitch, q[i] + (hi + 0.5) * pitch]
            });
            total *= limits.iter().map(|l| ((l[1] - l[0]) / pitch).round()).product::<f64>();
            sensor.joint_limits = Some(limits);
        }
        if total > max_total || total < min_total {
            continue;
        }
        let p = Problem::new(&s).unwrap();
        if !marginal(&p, 1e-4) {
            return p;
        }
    }
}

/// Issue: a driver that ends long loops early (llvmpipe at 65 535 back-edges
/// per invocation) made exhaustive search return placements 22–72 % below the
/// optimum. Differential test of exhaustive search, `gpu` against `cpu`, on
/// random shapes up to 8 sensors and 32 objects with lopsided candidate
/// counts, on the default device and on devices with forced small limits:
/// chunks of a few hundred placements, a loop budget of a few placements per
/// thread (many workgroups, many chunks), a prefix table capped at 4 KiB (a
/// big table split over many dispatches) and one workgroup per dispatch
/// (long runs). The last two shapes are large enough that one workgroup's
/// threads run past llvmpipe's loop limit unless the host bounds the runs.
/// The chosen placement and every one of the top k must score, in f64,
/// within SPEC 3 of the cpu's.
#[test]
fn exhaustive_agrees_with_cpu_on_lopsided_shapes_and_forced_limits() {
    let Some(g) = gpu() else { return };
    let seed = common::fresh_seed("exhaustive_agrees_with_cpu_on_lopsided_shapes_and_forced_limits");
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let cpu = activesense::backend::cpu::Cpu::default();
    let forced = [
        ("chunk 347", Gpu::new(true).unwrap().with_chunk(347)),
        ("loop budget for 3 placements", Gpu::new(true).unwrap().with_loop_budget(1024 + 3 * 300)),
        ("prefix binding 4 KiB", Gpu::new(true).unwrap().with_max_binding(4096)),
        ("one workgroup", Gpu::new(true).unwrap().with_max_groups(1)),
    ];
    let small = (1.0, 4e4);
    let large = (1e5, 3e5);
    let shapes = [
        (8, 2, small),
        (6, 4, small),
        (5, 32, small),
        (3, 12, small),
        (2, 32, small),
        (4, 1, small),
        (7, 5, small),
        (1, 3, small),
        (4, 32, large),
        (3, 12, large),
    ];
    for (case, &(sensors, objects, (lo, hi))) in shapes.iter().enumerate() {
        let p = lopsided(&mut rng, sensors, objects, lo, hi);
        let counts = p.candidate_counts();
        let k = 1 + (uniform(&mut rng) * 16.0) as usize;
        let want = search::exhaustive(&cpu, &p, k, &NoProgress).unwrap();
        let best = want.ranked[0].scores.score;
        let named: Vec<(&str, &Gpu)> =
            std::iter::once(("default", g)).chain(forced.iter().map(|(n, b)| (*n, b))).collect();
        for (name, b) in named {
            let what = format!("case {case} ({sensors} sensors {counts:?}, {objects} objects, top {k}) on {name}");
            let got = search::exhaustive(b, &p, k, &NoProgress).unwrap_or_else(|e| panic!("{what}: {e}"));
            assert_eq!(got.evaluated, want.evaluated, "{what}");
            assert_eq!(got.ranked.len(), want.ranked.len(), "{what}");
            let chosen = Reference::score(&p, &got.ranked[0].placement).unwrap().score;
            assert!(within(chosen, best), "{what}: chose {chosen} < optimum {best}");
            for (r, (gr, wr)) in got.ranked.iter().zip(&want.ranked).enumerate() {
                assert!(
                    within(gr.scores.score, wr.scores.score),
                    "{what}: rank {r} {} vs {}",
                    gr.scores.score,
                    wr.scores.score
                );
            }
        }
    }
}

/// The loop-cut detector: runs longer than the driver allows (a budget far
/// above the real one, one workgroup, so each thread scores ~7 600 placements
/// of 12 objects, ≈ 3·10⁵ loop trips) either come back right (a GPU without
/// such a limit) or as an error naming the cause (llvmpipe), never as a wrong
/// placement; with the real budget the same device answers right.
#[test]
fn a_driver_loop_limit_is_an_error_never_a_wrong_answer() {
    let Some(g) = gpu() else { return };
    let seed = common::fresh_seed("a_driver_loop_limit_is_an_error_never_a_wrong_answer");
    let spec = RandomSpec { sensors: 3, objects: 12, max_pitches: 2, form: ScoreForm::Paper };
    let p = (0..)
        .map(|k| Problem::new(&random_scenario(seed.wrapping_add(k), &spec)).unwrap())
        .find(|p| !marginal(p, 1e-4))
        .unwrap();
    let cpu = activesense::backend::cpu::Cpu::default();
    let best = search::exhaustive(&cpu, &p, 1, &NoProgress).unwrap().ranked[0].scores.score;
    let long = Gpu::new(true).unwrap().with_max_groups(1).with_loop_budget(1 << 40);
    match search::exhaustive(&long, &p, 1, &NoProgress) {
        Ok(got) => {
            let chosen = Reference::score(&p, &got.ranked[0].placement).unwrap().score;
            assert!(within(chosen, best), "long runs on {}: chose {chosen} < optimum {best}", g.describe());
            eprintln!("{}: no loop limit met", g.describe());
        }
        Err(e) => {
            assert!(e.to_string().contains("ended a search loop early"), "unexpected error: {e}");
            eprintln!("{}: loop limit detected: {e}", g.describe());
        }
    }
    let bounded = Gpu::new(true).unwrap().with_max_groups(1);
    let got = search::exhaustive(&bounded, &p, 1, &NoProgress).unwrap();
    let chosen = Reference::score(&p, &got.ranked[0].placement).unwrap().score;
    assert!(within(chosen, best), "bounded runs: chose {chosen} < optimum {best}");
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
