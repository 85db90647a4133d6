//! Exhaustive and exact search against the brute force: every allowed
//! placement scored by the backend's own `score_batch`, ranked by score,
//! then by placement (SPEC 1.5). The searches must return its top k to the
//! bit, ties and order included, and every certificate (`optimal`,
//! `upper_bound`) must hold against it, on the cpu and reference backends:
//! on the red team's reproductions (near ties of an ulp that the block
//! loops decided in their own rounding), on random problems with exact
//! ties, and on the planning states of a closed loop.

use activesense::progress::NoProgress;
use activesense::tracking::scorer::SearchSpace;
use activesense::tracking::simulate::{Policy, Settings, planning_scenario, run_streamed};
use activesense::{BackendChoice, Engine, Problem, Scenario, Search};

/// Reproductions of the fourth round (tests/data/reliability4).
const REPRODUCTIONS: [&str; 10] = [
    "exact_error_paper_step",
    "exact_error_constrained_step",
    "exact_error_log_step",
    "log_band_exact_error_16placements",
    "log_band_exact_error_lambda1e9",
    "log_band_tie_order",
    "reference_exact_bound_below_optimum",
    "reference_exact_score_not_reference",
    "simulate_exact_aborts_constrained_limits",
    "simulate_exact_aborts_log_limits",
];

fn reproduction(name: &str) -> Scenario {
    Scenario::load(format!("tests/data/reliability4/{name}.json")).unwrap()
}

/// The brute force's `k` best `(placement, score)`.
fn brute_force(engine: &Engine, k: usize) -> Vec<(Vec<u32>, f64)> {
    let p = engine.problem();
    let space = SearchSpace::full(p);
    let m = space.sensors.len();
    let total = space.count().unwrap();
    let mut flat = vec![0u32; total as usize * m];
    for (key, out) in flat.chunks_mut(m).enumerate() {
        space.decode_into(key as u64, out);
    }
    let scores = engine.score_flat(m, &flat).unwrap();
    let mut all: Vec<(Vec<u32>, f64)> = flat.chunks(m).zip(&scores).map(|(c, s)| (c.to_vec(), s.score)).collect();
    all.sort_by(|a, b| b.1.total_cmp(&a.1).then_with(|| a.0.cmp(&b.0)));
    all.truncate(k);
    all
}

/// Exhaustive and exact search, top 1 and top 3, against the brute force.
pub(crate) fn assert_brute_force(engine: &Engine, what: &str) {
    let want = brute_force(engine, 3);
    for search in [Search::Exhaustive, Search::Exact] {
        for k in [1, 3] {
            let plan = engine.plan_with(search, k, &NoProgress).unwrap();
            let got: Vec<(Vec<u32>, u64)> =
                plan.top.iter().map(|r| (r.placement.clone(), r.scores.score.to_bits())).collect();
            let expect: Vec<(Vec<u32>, u64)> = want.iter().take(k).map(|(c, s)| (c.clone(), s.to_bits())).collect();
            assert_eq!(
                got,
                expect,
                "{what}, {} {search:?} top {k}: {:?} against the brute force's {:?}",
                engine.backend().name(),
                plan.top.iter().map(|r| (&r.placement, r.scores.score)).collect::<Vec<_>>(),
                &want[..k.min(want.len())]
            );
            assert!(plan.optimal, "{what}, {search:?} top {k}: not optimal");
            assert!(
                plan.upper_bound >= want[0].1,
                "{what}, {search:?} top {k}: upper bound {} below the optimum {}",
                plan.upper_bound,
                want[0].1
            );
        }
    }
}

/// The reproductions on cpu, and on the reference where the space is small
/// enough for it to score whole (it scores one placement at a time).
#[test]
fn the_reproductions_are_the_brute_force_top_k() {
    for name in REPRODUCTIONS {
        let s = reproduction(name);
        let cpu = Engine::new(&s, BackendChoice::Cpu).unwrap();
        assert_brute_force(&cpu, name);
        if SearchSpace::full(cpu.problem()).count().unwrap() <= 20_000 {
            assert_brute_force(&Engine::new(&s, BackendChoice::Reference).unwrap(), name);
        }
    }
}

/// Random problems whose last two sensors are twins (the same arm and
/// camera at the same joints): placements `(…, a, b)` and `(…, b, a)` then
/// score the same to the bit, so every search must break those ties to the
/// smaller placement. Paper, log (up to λ 10⁹) and constrained forms, two
/// and three sensors, one to four objects, cpu and reference.
#[test]
fn random_twin_sensors_are_the_brute_force_top_k() {
    let seed = activesense::generate::test_seed("random_twin_sensors_are_the_brute_force_top_k");
    use activesense::generate::{RandomSpec, random_scenario};
    use activesense::scenario::ScoreForm;
    for t in 0..18u64 {
        let form = [ScoreForm::Paper, ScoreForm::Log, ScoreForm::Constrained][(t % 3) as usize];
        let sensors = 2 + (t / 3 % 2) as usize;
        let objects = 1 + (t / 2 % 4) as usize;
        let mut s = random_scenario(seed.wrapping_add(t), &RandomSpec { sensors, objects, max_pitches: 1, form });
        if form == ScoreForm::Log {
            s.score.lambda = [1.0, 1e3, 1e9][(t / 3 % 3) as usize];
        }
        let twin = s.sensors[sensors - 2].clone();
        s.sensors[sensors - 1] = twin;
        let what = format!("seed {seed} + {t}, {form:?}, {sensors} sensors, {objects} objects");
        for choice in [BackendChoice::Cpu, BackendChoice::Reference] {
            let Ok(engine) = Engine::new(&s, choice) else { continue };
            assert_brute_force(&engine, &what);
        }
    }
}

/// The planning states of a closed loop on the paper's scenario (where
/// `simulate --policy exact` failed at 12 of 200 states): exhaustive and
/// exact search are the brute force's top k on cpu at every fifth step.
#[test]
fn closed_loop_planning_states_are_the_brute_force_top_k() {
    let base = Scenario::load("scenarios/paper_tracking.json").unwrap();
    let settings = Settings { steps: 60, ..Settings::default() };
    let cpu = activesense::backend::cpu::Cpu::default();
    let mut states = Vec::new();
    run_streamed(&base, Policy::Greedy, 0, 7, &settings, &cpu, &NoProgress, &mut |record| {
        if record.step % 5 == 0 {
            states.push(planning_scenario(&base, record));
        }
        Ok(())
    })
    .unwrap();
    assert_eq!(states.len(), 13);
    for (q, s) in states.iter().enumerate() {
        let engine = Engine::new(s, BackendChoice::Cpu).unwrap();
        assert_brute_force(&engine, &format!("step {}", q * 5));
    }
}

/// Problem-level sanity of the rounding slack the screens use: finite and
/// small on the shipped scenario, and a score's slack grows with it.
#[test]
fn the_rounding_slack_is_small_and_grows_with_the_score() {
    let p = Problem::new(&Scenario::load("scenarios/paper_tracking.json").unwrap()).unwrap();
    let r = p.rounding();
    assert!(r.delta > 0.0 && r.delta < 1e-8, "delta {}", r.delta);
    assert!(r.slack(1e6) > r.slack(1.0) && r.lowered(1.0) < 1.0 && r.lowered(f64::NEG_INFINITY) == f64::NEG_INFINITY);
}
