//! The fast CPU path (both kernels) against the f64 faer reference, on
//! random scenarios drawn fresh every run (proptest picks new seeds each
//! time and prints any failing case), plus search properties.

use crate::common;
use crate::common::{assert_scores_close, within_tie};
use activesense::backend::cpu::{Cpu, Kernel};
use activesense::backend::reference::Reference;
use activesense::generate::{RandomSpec, random_scenario};
use activesense::progress::NoProgress;
use activesense::tracking::scorer::{Backend, Batch};
use activesense::tracking::search;
use activesense::{Detection, Problem, Scenario, ScoreForm};
use proptest::prelude::*;

const CPU_KERNELS: [Cpu; 2] = [Cpu { kernel: Kernel::Lemma }, Cpu { kernel: Kernel::Factor }];

fn scenario(seed: u64, sensors: usize, objects: usize, form: ScoreForm, lambda: f64) -> Scenario {
    // Keep exhaustive search small enough for the reference: 27 or 125 candidates.
    let max_pitches = if sensors >= 3 { 1 } else { 2 };
    let mut s = random_scenario(seed, &RandomSpec { sensors, objects, max_pitches, form });
    s.score.lambda = lambda;
    s
}

fn lambdas() -> impl Strategy<Value = f64> {
    // 0, moderate, and large enough that the association range defeats the
    // log-form proxy of the lemma kernel (exercising its exact fallback).
    prop_oneof![Just(0.0), 0.001f64..2.0, Just(1.0), 5.0f64..50.0]
}

fn forms() -> impl Strategy<Value = ScoreForm> {
    prop_oneof![Just(ScoreForm::Paper), Just(ScoreForm::Log)]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// Batch scores of random full and partial placements agree with the reference.
    #[test]
    fn batch_scores_agree(seed in any::<u64>(), sensors in 1usize..=3, objects in 1usize..=4,
                          form in forms(), lambda in lambdas(), picks in prop::collection::vec(any::<u32>(), 60)) {
        let problem = Problem::new(&scenario(seed, sensors, objects, form, lambda)).unwrap();
        let counts = problem.candidate_counts();
        for width in 1..=sensors {
            let idx: Vec<u32> = picks.chunks(sensors).flat_map(|p| (0..width).map(|j| p[j] % counts[j] as u32)).collect();
            let batch = Batch::new(width, &idx);
            let want = Reference.score_batch(&problem, batch).unwrap();
            for cpu in CPU_KERNELS {
                let got = cpu.score_batch(&problem, batch).unwrap();
                for k in 0..batch.len() {
                    assert_scores_close(&got[k], &want[k], &format!("{:?} placement {:?}", cpu.kernel, batch.get(k)));
                }
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 16, ..ProptestConfig::default() })]

    /// Exhaustive search: the CPU's choice is optimal by the reference's own
    /// scores, its top-5 matches, and exhaustive ≥ greedy.
    #[test]
    fn exhaustive_agrees_and_dominates_greedy(seed in any::<u64>(), sensors in 1usize..=3, objects in 1usize..=6,
                                               form in forms(), lambda in lambdas()) {
        let problem = Problem::new(&scenario(seed, sensors, objects, form, lambda)).unwrap();
        let want = search::exhaustive(&Reference, &problem, 5, &NoProgress).unwrap();
        let best = want.ranked[0].scores.score;
        for cpu in CPU_KERNELS {
            let got = search::exhaustive(&cpu, &problem, 5, &NoProgress).unwrap();
            prop_assert_eq!(got.evaluated, want.evaluated);
            prop_assert_eq!(got.ranked.len(), want.ranked.len());
            let chosen = Reference::score(&problem, &got.ranked[0].placement).unwrap();
            prop_assert!(within_tie(chosen.score, best), "{:?}: chose {} < optimum {}", cpu.kernel, chosen.score, best);
            for (g, w) in got.ranked.iter().zip(&want.ranked) {
                assert_scores_close(&g.scores, &w.scores, &format!("{:?} top-5", cpu.kernel));
            }
            let greedy = search::greedy(&cpu, &problem, 1, &NoProgress).unwrap();
            let g = Reference::score(&problem, &greedy.ranked[0].placement).unwrap();
            prop_assert!(g.score <= best + common::LN_TOL * best.abs().max(1.0), "greedy {} beats exhaustive {}", g.score, best);
            let total: usize = problem.candidate_counts().iter().sum();
            prop_assert_eq!(greedy.evaluated, total as u64);
        }
    }

    /// With one sensor greedy is exhaustive search.
    #[test]
    fn greedy_on_one_sensor_is_exhaustive(seed in any::<u64>(), objects in 1usize..=4, form in forms(), lambda in lambdas()) {
        let problem = Problem::new(&scenario(seed, 1, objects, form, lambda)).unwrap();
        for backend in [&Reference as &dyn Backend, &CPU_KERNELS[0], &CPU_KERNELS[1]] {
            let g = search::greedy(backend, &problem, 1, &NoProgress).unwrap();
            let e = search::exhaustive(backend, &problem, 1, &NoProgress).unwrap();
            prop_assert_eq!(&g.ranked[0].placement, &e.ranked[0].placement);
            prop_assert_eq!(g.ranked[0].scores, e.ranked[0].scores);
        }
    }
}

/// The shipped paper scenario, full 729 × 729 exhaustive search on all three paths.
#[test]
fn paper_scenario_exhaustive_matches_reference() {
    let problem = Problem::new(&Scenario::load("scenarios/paper_tracking.json").unwrap()).unwrap();
    let want = search::exhaustive(&Reference, &problem, 3, &NoProgress).unwrap();
    assert_eq!(want.evaluated, 729 * 729);
    for cpu in CPU_KERNELS {
        let got = search::exhaustive(&cpu, &problem, 3, &NoProgress).unwrap();
        for (g, w) in got.ranked.iter().zip(&want.ranked) {
            assert_eq!(g.placement, w.placement, "{:?}", cpu.kernel);
            assert_scores_close(&g.scores, &w.scores, "paper scenario");
        }
    }
    let greedy = search::greedy(&CPU_KERNELS[0], &problem, 1, &NoProgress).unwrap();
    assert!(greedy.ranked[0].scores.score <= want.ranked[0].scores.score);
}

/// Greedy stages: each stage's choice maximises the partial score of eq. 28/30
/// (checked by scoring every candidate of the stage with the reference).
#[test]
fn greedy_stages_maximise_partial_scores() {
    let seed = common::fresh_seed("greedy_stages_maximise_partial_scores");
    let problem = Problem::new(&scenario(seed, 3, 2, ScoreForm::Log, 0.5)).unwrap();
    let plan = search::greedy(&CPU_KERNELS[0], &problem, 1, &NoProgress).unwrap().ranked[0].placement.clone();
    for j in 0..3 {
        let n = problem.candidate_counts()[j] as u32;
        let flat: Vec<u32> = (0..n).flat_map(|c| plan[..j].iter().copied().chain([c])).collect();
        let scores = Reference.score_batch(&problem, Batch::new(j + 1, &flat)).unwrap();
        let best = scores.iter().map(|s| s.score).fold(f64::NEG_INFINITY, f64::max);
        assert!(within_tie(scores[plan[j] as usize].score, best), "stage {j}");
    }
}

/// An object no camera can see keeps the prior's information: finite scores.
#[test]
fn invisible_objects_score_as_the_prior() {
    let mut s = Scenario::load("scenarios/paper_tracking.json").unwrap();
    for sensor in &mut s.sensors {
        sensor.base_heading = -std::f64::consts::FRAC_PI_2; // looking away from the box
        sensor.joint_limits = None;
        sensor.camera.half_width = 0.05;
    }
    s.candidates.max_pitches = 1;
    let problem = Problem::new(&s).unwrap();
    let best = search::exhaustive(&CPU_KERNELS[0], &problem, 1, &NoProgress).unwrap();
    let r = Reference::score(&problem, &best.ranked[0].placement).unwrap();
    let prior: Vec<f64> = problem.objects().iter().map(|o| o.ln_det_info).collect();
    assert!((r.ln_e_all - activesense::tracking::score::ln_e_all(&prior)).abs() < 1e-9);
    // Both cameras see fewer than two objects: D_j = d_floor for each.
    assert_eq!(r.e_assoc, -2.0 / s.score.d_floor);
    assert!(best.ranked[0].scores.score.is_finite());
}

/// The cpu backend with its own sweeps hidden: greedy stages and ascent
/// moves then go through `best` on the held placement as a space.
struct Spaces(Cpu);

impl Backend for Spaces {
    fn name(&self) -> &'static str {
        "cpu by spaces"
    }
    fn score_batch(&self, p: &Problem, batch: Batch<'_>) -> activesense::Result<Vec<activesense::Scores>> {
        self.0.score_batch(p, batch)
    }
    fn best(
        &self,
        p: &Problem,
        space: &activesense::tracking::scorer::SearchSpace,
        top_k: usize,
        progress: &dyn activesense::progress::Progress,
    ) -> activesense::Result<activesense::tracking::scorer::Best> {
        self.0.best(p, space, top_k, progress)
    }
    fn leaves<'a>(
        &'a self,
        p: &'a Problem,
        space: &'a activesense::tracking::scorer::SearchSpace,
        top_k: usize,
    ) -> Box<dyn activesense::tracking::scorer::Leaves + 'a> {
        self.0.leaves(p, space, top_k)
    }
}

/// Greedy and refine on the cpu backend's running sums (linear in the
/// sensors) return what they return through `best` on each stage's space:
/// the same placements, the top-k of the last stage, and the same f64
/// scores to the bit, each the batch score of its placement. 1–6 sensors,
/// 1–5 objects, the three forms (constrained with a safe distance that
/// cuts candidates), λ from 0 to 20, the detection models.
#[test]
fn greedy_and_refine_on_running_sums_equal_their_space_searches() {
    let seed = common::fresh_seed("greedy_and_refine_on_running_sums_equal_their_space_searches");
    let lemma = CPU_KERNELS[0];
    for t in 0..60u64 {
        let form = [ScoreForm::Paper, ScoreForm::Log, ScoreForm::Constrained][(t % 3) as usize];
        let (sensors, objects) = (1 + (t / 3 % 6) as usize, 1 + (t % 5) as usize);
        let mut s =
            scenario(seed.wrapping_add(t * 104_729), sensors, objects, form, [0.0, 0.01, 1.0, 20.0][(t % 4) as usize]);
        if form == ScoreForm::Constrained {
            s.score.d_safe = 0.05;
        }
        s.score.detection = [Detection::Certain, Detection::Probabilistic, Detection::Bearing][(t / 7 % 3) as usize];
        let p = Problem::new(&s).unwrap();
        for top_k in [1, 4] {
            let own = search::greedy(&lemma, &p, top_k, &NoProgress).unwrap();
            let spaces = search::greedy(&Spaces(lemma), &p, top_k, &NoProgress).unwrap();
            assert_eq!(own, spaces, "greedy, case {t}, {form:?}, {sensors}×{objects}, k {top_k}");
            let flat: Vec<u32> = own.ranked.iter().flat_map(|r| r.placement.clone()).collect();
            let batch = lemma.score_batch(&p, Batch::new(sensors, &flat)).unwrap();
            for (r, b) in own.ranked.iter().zip(&batch) {
                assert_eq!(&r.scores, b, "case {t}: a greedy score is not its batch score");
            }
            let own = search::refine(&lemma, &p, top_k, &NoProgress).unwrap();
            let spaces = search::refine(&Spaces(lemma), &p, top_k, &NoProgress).unwrap();
            assert_eq!(own.ranked, spaces.ranked, "refine, case {t}, {form:?}, {sensors}×{objects}, k {top_k}");
        }
    }
}
