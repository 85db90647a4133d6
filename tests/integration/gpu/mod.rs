//! The GPU backend against the f64 reference: shader validation without a
//! device, and batch scores, greedy and exhaustive search on
//! an adapter (lavapipe in CI) over random scenarios drawn fresh every run.
//!
//! * [`tactile`] — contact-subset selection on the device;
//! * [`limits`] — lopsided shapes and forced small device limits.
//!
//! Without an adapter these tests print that they were skipped, unless
//! `ACTIVESENSE_REQUIRE_GPU=1`, which makes a missing adapter a failure.

use crate::common;
use crate::common::{GPU_TOL, gpu_device as gpu, within_gpu as within};
use wgpu::naga;

use activesense::backend::gpu::{Gpu, shader_sources};
use activesense::backend::reference::Reference;
use activesense::generate::{RandomSpec, random_scenario, uniform};
use activesense::model::{arm::camera_pose, camera::camera_frame};
use activesense::progress::NoProgress;
use activesense::tracking::scorer::{Backend, Batch, SearchSpace};
use activesense::tracking::search;
use activesense::{Problem, Scenario, ScoreForm, Scores};
use rand_chacha::ChaCha8Rng;
use rand_core::SeedableRng;

mod limits;
mod tactile;

/// A random scenario, with joint limits that remove candidates for one
/// seed in three. (Visibility decisions near their boundary need no
/// filtering: the device scores the host's table.)
fn scenario(seed: u64, sensors: usize, objects: usize, max_pitches: u32, form: ScoreForm) -> Problem {
    let mut s = random_scenario(seed, &RandomSpec { sensors, objects, max_pitches, form });
    if seed % 3 == 1 {
        for sensor in &mut s.sensors {
            let q = sensor.joints;
            sensor.joint_limits =
                Some([[q[0] - 0.05, q[0] + 1.0], [q[1] - 1.0, q[1] + 1.0], [q[2] - 1.0, q[2] + 0.05]]);
        }
    }
    Problem::new(&s).unwrap()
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
        ("batch", "BatchParams", host!(BatchParams, n_objects, width, count, with_assoc, row, rank, _pad1, _pad2)),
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
                rank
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
                // Everywhere: 1/D_j is the host's f64 value rounded once,
                // so no candidate is ill-conditioned for the device.
                assert_assoc_close(&got[k], &want[k], &what);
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

/// Past 64 sensors the gpu backend's greedy stages and ascent moves run on
/// the host's running sums (a device stage sums every held sensor again):
/// greedy and refine then equal the cpu backend's, placements and f64
/// scores; at 64 and below each stage is a device search, within the
/// tolerance of the cpu's stage scores.
#[test]
fn greedy_over_many_sensors_runs_on_the_host_sums() {
    let Some(g) = gpu() else { return };
    let cpu = activesense::backend::cpu::Cpu::default();
    for m in [12, 80] {
        let mut s = Scenario::load("scenarios/paper_tracking.json").unwrap();
        s.candidates.max_pitches = 1;
        s.sensors = (0..m).map(|j| s.sensors[j % 2].clone()).collect();
        let p = Problem::new(&s).unwrap();
        let want = search::greedy(&cpu, &p, 3, &NoProgress).unwrap();
        let got = search::greedy(g, &p, 3, &NoProgress).unwrap();
        if m > 64 {
            assert_eq!(got, want, "{m} sensors");
            let refined = search::refine(g, &p, 1, &NoProgress).unwrap();
            assert_eq!(refined, search::refine(&cpu, &p, 1, &NoProgress).unwrap(), "{m} sensors, refine");
        } else {
            let chosen = Reference::score(&p, &got.ranked[0].placement).unwrap();
            assert!(
                within(chosen.score, want.ranked[0].scores.score),
                "{m} sensors: {} vs {}",
                chosen.score,
                want.ranked[0].scores.score
            );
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

/// Under both detection models of SPEC 1.8 the gpu batch scores stay within
/// SPEC 3's tolerance of the reference, objects just past `min_depth` and
/// far outside the view included (reliability, third round, item 5): with
/// `min_depth` raised to 0.2–0.6, many candidates put an object a hair in
/// front of the camera's plane, where f32's `η − min_depth` and `h = −fξ/η`
/// lose their digits.
#[test]
fn detection_models_just_past_min_depth_match_the_reference() {
    let Some(g) = gpu() else { return };
    let seed = common::fresh_seed("detection_models_just_past_min_depth_match_the_reference");
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut near = 0;
    for case in 0..8u64 {
        let mut s = random_scenario(
            seed ^ (case << 40),
            &RandomSpec { sensors: 2, objects: 3, max_pitches: 3, form: ScoreForm::Log },
        );
        s.score.detection =
            if case % 2 == 0 { activesense::Detection::Probabilistic } else { activesense::Detection::Bearing };
        for sensor in &mut s.sensors {
            sensor.camera.min_depth = [1e-3, 0.2 + 0.4 * uniform(&mut rng)][case as usize / 2 % 2];
        }
        if case / 4 % 2 == 1 {
            // Confident priors: an object out of view lies many of its
            // spreads past the image edge, deep in Φ's tail.
            for o in &mut s.objects {
                o.covariance = o.covariance.map(|row| row.map(|v| v * 1e-4));
            }
        }
        let p = Problem::new(&s).unwrap();
        let space = SearchSpace::full(&p);
        let idx: Vec<u32> = (0..space.count().unwrap()).flat_map(|k| space.decode(k)).collect();
        let batch = Batch::new(2, &idx);
        let want = Reference.score_batch(&p, batch).unwrap();
        let got = g.score_batch(&p, batch).unwrap();
        for k in 0..batch.len() {
            assert_gpu_close(&got[k], &want[k], &format!("seed {seed} case {case} placement {:?}", batch.get(k)));
        }
        near += (0..2)
            .flat_map(|j| (0..p.sensor(j).candidates.len()).map(move |c| (j, c)))
            .filter(|&(j, c)| {
                let pose = camera_pose(&s.sensors[j], p.sensor(j).candidates[c].joints);
                p.objects().iter().any(|o| {
                    let (eta, _) = camera_frame(&pose, o.position());
                    eta > s.sensors[j].camera.min_depth && eta < s.sensors[j].camera.min_depth + 0.01
                })
            })
            .count();
    }
    eprintln!("{near} candidates put an object within 0.01 past min_depth");
    assert!(near > 0, "seed {seed}: no candidate put an object within 0.01 past min_depth");
}

/// The regime where a lost digit of `p` shows (reliability, third round,
/// item 5): a confident prior just past `min_depth` and far outside the
/// view, so that `p` lies 3–6 spreads into Φ's tail while `p Hᵀ H / R` is
/// still of order one. Every candidate of one camera, one object on a grid
/// of positions around the arm, both detection models.
#[test]
fn detection_in_the_tail_of_the_view_matches_the_reference() {
    let Some(g) = gpu() else { return };
    let mut s = Scenario::load("scenarios/paper_tracking.json").unwrap();
    s.sensors.truncate(1);
    s.objects.truncate(1);
    s.score.form = ScoreForm::Log;
    let mut in_tail = 0;
    let mut worst: f64 = 0.0;
    for detection in [activesense::Detection::Probabilistic, activesense::Detection::Bearing] {
        s.score.detection = detection;
        for (k, sigma) in [1e-3, 3e-3, 1e-2].into_iter().enumerate() {
            for x in 0..6 {
                for y in 0..4 {
                    let o = &mut s.objects[0];
                    o.mean = [0.05 + 0.08 * x as f64, 0.02 + 0.05 * y as f64 + 0.01 * k as f64, 0.0, 0.0];
                    o.covariance = [
                        [sigma * sigma, 0.0, 0.0, 0.0],
                        [0.0, sigma * sigma, 0.0, 0.0],
                        [0.0, 0.0, 1e-4, 0.0],
                        [0.0, 0.0, 0.0, 1e-4],
                    ];
                    let p = Problem::new(&s).unwrap();
                    let idx: Vec<u32> = (0..p.sensor(0).candidates.len() as u32).collect();
                    let batch = Batch::new(1, &idx);
                    let want = Reference.score_batch(&p, batch).unwrap();
                    let got = g.score_batch(&p, batch).unwrap();
                    for c in 0..idx.len() {
                        worst = worst.max((got[c].ln_e_all - want[c].ln_e_all).abs() / want[c].ln_e_all.abs().max(1.0));
                        let e = p.entry(0, c, 0);
                        in_tail += (e.obs.is_none() && e.white[0] + e.white[2] > 0.1) as usize;
                        assert_gpu_close(
                            &got[c],
                            &want[c],
                            &format!("{detection:?} σ {sigma} at {:?} candidate {c}", s.objects[0].mean),
                        );
                    }
                }
            }
        }
    }
    eprintln!("{in_tail} out-of-view candidates with information above 0.1; worst relative ln E_all error {worst:.2e}");
    assert!(in_tail > 0, "no candidate put the object out of view with information left");
}

/// Batch scoring of 250 to 600 sensors agrees with the cpu within SPEC 3:
/// past about 254 sensors of two objects one placement overran lavapipe's
/// loop budget, which cut the shader's last loop short (the score lost
/// `λ E_a`, about −340 against −72 926); such batches are scored on the
/// host.
#[test]
fn batch_scores_of_250_to_600_sensors_match_the_cpu() {
    let Some(g) = gpu() else { return };
    let cpu = activesense::backend::cpu::Cpu::default();
    let seed = common::fresh_seed("batch_scores_of_250_to_600_sensors_match_the_cpu");
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for m in [250, 254, 255, 256, 300, 600] {
        let mut s = Scenario::load("scenarios/paper_tracking.json").unwrap();
        s.candidates.max_pitches = 1;
        s.sensors = (0..m).map(|j| s.sensors[j % 2].clone()).collect();
        let p = Problem::new(&s).unwrap();
        let flat: Vec<u32> = (0..8 * m).map(|_| (uniform(&mut rng) * 27.0) as u32 % 27).collect();
        let batch = Batch::new(m, &flat);
        let want = cpu.score_batch(&p, batch).unwrap();
        let got = g.score_batch(&p, batch).unwrap();
        for (k, (a, b)) in got.iter().zip(&want).enumerate() {
            let what = format!("{m} sensors, placement {k}");
            assert_gpu_close(a, b, &what);
            assert_assoc_close(a, b, &what);
            let tol = GPU_TOL * b.score.abs().max(1.0);
            assert!((a.score - b.score).abs() <= tol, "{what}: score {} vs {}", a.score, b.score);
        }
    }
}

/// The gpu batch on the two reproductions of reliability's third round,
/// item 5 (open until the fourth round, item 13): an object 0.0034 in front
/// of the lens (min_depth 0.00306) and far outside the view, where
/// `w wᵀ ∝ 1/η⁴` turned the f32 cancellation in `η = (o − p)·e_f` into a
/// 1.1e-4 error in `ln E_all`; and every placement of a three-sensor problem
/// under probabilistic detection, tens of which were past SPEC 3. The
/// device now scores the host's f64 table, rounded once.
#[test]
fn probabilistic_objects_at_the_lens_match_the_reference() {
    let Some(g) = gpu() else { return };
    for file in ["gpu_probabilistic_lnE.json", "gpu_probabilistic_3sensor.json"] {
        let s = Scenario::load(format!("tests/data/reliability4/{file}")).unwrap();
        let p = Problem::new(&s).unwrap();
        let space = SearchSpace::full(&p);
        let count = space.count().unwrap().min(20_000);
        let idx: Vec<u32> = (0..count).flat_map(|k| space.decode(k)).collect();
        let batch = Batch::new(p.n_sensors(), &idx);
        let want = Reference.score_batch(&p, batch).unwrap();
        let got = g.score_batch(&p, batch).unwrap();
        let mut worst: f64 = 0.0;
        for k in 0..batch.len() {
            worst = worst.max((got[k].ln_e_all - want[k].ln_e_all).abs() / want[k].ln_e_all.abs().max(1.0));
            assert_gpu_close(&got[k], &want[k], &format!("{file} placement {:?}", batch.get(k)));
        }
        eprintln!("{file}: {} placements, worst relative ln E_all error {worst:.2e}", batch.len());
    }
}

/// Many objects: the device keeps no per-object array, so 40 and 64
/// objects score as few do (the device's own stage 1 stopped at 32).
#[test]
fn batch_scores_of_many_objects_match_the_reference() {
    let Some(g) = gpu() else { return };
    let seed = common::fresh_seed("batch_scores_of_many_objects_match_the_reference");
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for (k, objects) in [33usize, 40, 64].into_iter().enumerate() {
        let p = scenario(seed.wrapping_add(k as u64), 2, objects, 1, ScoreForm::Log);
        let counts = p.candidate_counts();
        let idx: Vec<u32> = (0..400).map(|q| (uniform(&mut rng) * counts[q % 2] as f64) as u32).collect();
        let batch = Batch::new(2, &idx);
        let want = Reference.score_batch(&p, batch).unwrap();
        let got = g.score_batch(&p, batch).unwrap();
        for k in 0..batch.len() {
            let what = format!("seed {seed}, {objects} objects, placement {:?}", batch.get(k));
            assert_gpu_close(&got[k], &want[k], &what);
            assert_assoc_close(&got[k], &want[k], &what);
        }
        let best = search::exhaustive(&Reference, &p, 1, &NoProgress).unwrap().ranked[0].scores.score;
        let chosen = search::exhaustive(g, &p, 1, &NoProgress).unwrap().ranked[0].placement.clone();
        let chosen = Reference::score(&p, &chosen).unwrap().score;
        assert!(within(chosen, best), "seed {seed}, {objects} objects: gpu chose {chosen} < optimum {best}");
    }
}

/// A plan on the gpu reports its queue submissions (dispatches and
/// readbacks), counted from what the host code does: the paper's
/// exhaustive search is one chunk (its search pass and merge in one
/// submit, then the top-k's readback), greedy two device searches; the
/// host backends report none.
#[test]
fn gpu_plans_count_their_submits() {
    use activesense::{BackendChoice, Engine, Search};
    if gpu().is_none() {
        return;
    }
    let s = Scenario::load("scenarios/paper_tracking.json").unwrap();
    let engine = Engine::new(&s, BackendChoice::Gpu).unwrap();
    // The first plan uploads the table (writes, not submits) and computes
    // no bound on the device.
    assert_eq!(engine.plan(Search::Exhaustive).unwrap().submits, Some(2));
    assert_eq!(engine.plan(Search::Exhaustive).unwrap().submits, Some(2));
    assert_eq!(engine.plan(Search::Greedy).unwrap().submits, Some(4));
    let json = engine.plan(Search::Exhaustive).unwrap().to_json();
    assert_eq!(json["submits"], 2);
    let cpu = Engine::new(&s, BackendChoice::Cpu).unwrap().plan(Search::Exhaustive).unwrap();
    assert_eq!(cpu.submits, None);
    assert!(cpu.to_json().get("submits").is_none());
}
