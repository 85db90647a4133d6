//! Reliability, third round: defects a red team found in the features added
//! since the second (each test failed on the main it was found on).

use activesense::backend::cpu::Cpu;
use activesense::generate::{RandomSpec, random_scenario, test_seed};
use activesense::progress::NoProgress;
use activesense::tracking::runs::RunsSettings;
use activesense::tracking::search::{Deadline, Search};
use activesense::tracking::simulate::{self, Policy, Settings};
use activesense::{BackendChoice, Engine, Scenario, ScoreForm};

/// With one sensor greedy and refine are exact: the plan says so, and its
/// bound is the score itself, not the root bound's outward rounding of it.
#[test]
fn one_sensor_plans_are_their_own_bound() {
    let seed = test_seed("one_sensor_plans_are_their_own_bound");
    for k in 0..4 {
        let form = [ScoreForm::Paper, ScoreForm::Log, ScoreForm::Constrained][k % 3];
        let s =
            random_scenario(seed.wrapping_add(k as u64), &RandomSpec { sensors: 1, objects: 2, max_pitches: 2, form });
        let engine = Engine::new(&s, BackendChoice::Cpu).unwrap();
        for search in [Search::Greedy, Search::Refine, Search::Exact, Search::Exhaustive] {
            let plan = engine.plan(search).unwrap();
            assert!(plan.optimal, "{search:?} {form:?}: {plan:?}");
            assert_eq!(plan.upper_bound, plan.scores.score, "{search:?} {form:?}");
            assert_eq!(plan.gap, 0.0, "{search:?} {form:?}");
        }
    }
}

/// Exact search stopped before it scored anything still returns the top-k
/// list asked for (refine's, real placements with their own scores, best
/// first and distinct), as refine under the same deadline does.
#[test]
fn exact_under_a_passed_deadline_keeps_its_top_list() {
    let s = Scenario::load("scenarios/three_cameras.json").unwrap();
    let engine = Engine::new(&s, BackendChoice::Cpu).unwrap();
    for search in [Search::Exact, Search::Refine] {
        let plan = engine.plan_until(search, 5, Deadline::after(0.0).unwrap(), &NoProgress).unwrap();
        assert_eq!(plan.top.len(), 5, "{search:?}");
        assert_eq!(plan.to_json()["top"].as_array().map(Vec::len), Some(5), "{search:?}");
        assert_eq!(plan.top[0].placement, plan.placement.iter().map(|c| c.candidate).collect::<Vec<_>>());
        let batch: Vec<Vec<u32>> = plan.top.iter().map(|r| r.placement.clone()).collect();
        let rescored = engine.score_batch(&batch).unwrap();
        for (k, (r, again)) in plan.top.iter().zip(&rescored).enumerate() {
            let tol = 1e-12 * again.score.abs().max(1.0);
            assert!((r.scores.score - again.score).abs() <= tol, "{search:?}: rank {k} is not its placement's score");
            if k > 0 {
                assert!(plan.top[k - 1].scores.score >= r.scores.score, "{search:?}: rank {k} out of order");
                assert!(plan.top[..k].iter().all(|o| o.placement != r.placement), "{search:?}: rank {k} repeated");
            }
        }
    }
}

/// A velocity noise whose step is longer than the box: the truth is brought
/// back between the walls every step (it bounces), so the loss account is
/// computed on a truth inside the box.
#[test]
fn a_large_velocity_noise_keeps_the_truth_inside_the_walls() {
    let mut s = Scenario::load("scenarios/paper_tracking.json").unwrap();
    for q in [2.0, 10.0, 1e3] {
        s.motion.velocity_noise = q;
        let settings = Settings { steps: 60, ..Settings::default() };
        let run = simulate::run(&s, Policy::Fixed, 0, 7, &settings, &Cpu::default(), &NoProgress).unwrap();
        let [x0, y0, x1, y1] = s.walls;
        for step in &run.steps {
            for t in &step.truth {
                assert!(t.iter().all(|v| v.is_finite()), "q = {q}, step {}: {t:?}", step.step);
                assert!((x0..=x1).contains(&t[0]) && (y0..=y1).contains(&t[1]), "q = {q}, step {}: {t:?}", step.step);
            }
        }
    }
}

/// Too many runs for the memory a summary keeps names `runs`, not `steps`.
#[test]
fn too_many_runs_names_runs() {
    let s = Scenario::load("scenarios/paper_tracking.json").unwrap();
    let engine = Engine::new(&s, BackendChoice::Cpu).unwrap();
    let run = |runs: usize, steps: usize| {
        let settings = RunsSettings {
            policies: vec![Policy::Fixed],
            runs,
            seed: 1,
            loop_settings: Settings { steps, ..Settings::default() },
        };
        engine.simulate(&settings, &NoProgress, None).unwrap_err().to_string()
    };
    let e = run(100_000_000, 200);
    assert!(e.starts_with("runs: "), "{e}");
    let e = run(1, 1 << 40);
    assert!(e.starts_with("steps: "), "{e}");
    // At the extremes: 2⁶⁴ − 1 runs panicked building the list of jobs
    // ("capacity overflow"), 2⁶⁴ − 1 steps wrapped `steps + 1` to 0 and
    // ran, and 10⁹ × 10⁹ aborted on an allocation.
    let e = run(usize::MAX, 1);
    assert!(e.starts_with("runs: "), "{e}");
    let e = run(1, usize::MAX);
    assert!(e.starts_with("steps: "), "{e}");
    let e = run(1_000_000_000, 1_000_000_000);
    assert!(e.starts_with("steps: "), "{e}");
}

/// A GOSPA cutoff whose square overflows the sums is refused (1e160 passed
/// as positive and finite, and GOSPA came out null and NaN with exit 0).
#[test]
fn a_gospa_cutoff_past_1e100_is_refused() {
    let settings = Settings { gospa_cutoff: 1e160, ..Settings::default() };
    let e = settings.validate().unwrap_err().to_string();
    assert!(e.starts_with("gospa_cutoff: must be at most 1e100"), "{e}");
    assert!(Settings { gospa_cutoff: 1e100, ..Settings::default() }.validate().is_ok());
}

/// Runs of one to three steps report a GOSPA in every quarter: the step in
/// which that quarter begins (they were 0.0, and the growth 0.0 with them).
#[test]
fn short_runs_have_every_gospa_quarter() {
    let s = Scenario::load("scenarios/paper_tracking.json").unwrap();
    let engine = Engine::new(&s, BackendChoice::Cpu).unwrap();
    for steps in 1..=3usize {
        let settings = RunsSettings {
            policies: vec![Policy::Greedy],
            runs: 1,
            seed: 1,
            loop_settings: Settings { steps, ..Settings::default() },
        };
        let report = engine.simulate(&settings, &NoProgress, None).unwrap();
        let g = &report.traces[0].gospa;
        let summary = &report.summary[0].1;
        let want: Vec<f64> = (0..4).map(|q| g[q * steps / 4 + 1]).collect();
        assert_eq!(summary.gospa_by_quarter.to_vec(), want, "{steps} steps: {g:?}");
        assert!(want.iter().all(|&v| v > 0.0), "{steps} steps: {want:?}");
        assert_eq!(summary.gospa_growth, want[3] / want[0], "{steps} steps");
    }
}

/// A study of a million sensors names `sensors` and the count asked for
/// (the tables of 65 536 of them were checked and `objects` blamed).
#[test]
fn a_study_of_too_many_sensors_names_sensors() {
    use activesense::tracking::study::GapSettings;
    let base = GapSettings {
        scenarios: 1,
        sensors: 2,
        objects: 2,
        max_pitches: 4,
        seed: 1,
        exhaustive: false,
        form: ScoreForm::Paper,
    };
    let settings = GapSettings { sensors: 1_000_000, ..base };
    let e = Engine::study_greedy_gap(&settings, BackendChoice::Cpu, &|_| {}).unwrap_err().to_string();
    assert!(e.starts_with("sensors: 2 objects and 1000000 sensors"), "{e}");
    let settings = GapSettings { objects: 100_000, ..base };
    let e = Engine::study_greedy_gap(&settings, BackendChoice::Cpu, &|_| {}).unwrap_err().to_string();
    assert!(e.starts_with("objects: 100000 objects and 2 sensors"), "{e}");
}

/// A huge bad string is not echoed whole: the error keeps its field, its
/// beginning and its end.
#[test]
fn a_huge_bad_string_is_shortened_in_the_error() {
    let huge = "x".repeat(10_000_000);
    let e = huge.parse::<Search>().unwrap_err().to_string();
    assert!(e.starts_with("search: unknown search \"xxx") && e.len() < 1000, "{} characters", e.len());
    assert!(e.contains("characters left out") && e.ends_with("expected greedy, exhaustive, refine or exact"), "{e}");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string("scenarios/paper_tracking.json").unwrap()).unwrap();
    v["score"] = serde_json::json!({ "form": huge });
    let e = Scenario::from_json(&v.to_string()).unwrap_err().to_string();
    assert!(e.starts_with("score.form: ") && e.len() < 1000, "{} characters: {}", e.len(), &e[..200.min(e.len())]);
}

/// A field of names given a number, a boolean or null says what it holds
/// and that it takes a string, not a syntax message ("expected value at
/// line 1 column …") for a document that is valid JSON.
#[test]
fn a_wrong_type_in_a_field_of_names_says_what_it_expected() {
    let base: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string("scenarios/paper_tracking.json").unwrap()).unwrap();
    for (field, value, got) in [
        ("form", serde_json::json!(1), "the number 1"),
        ("form", serde_json::Value::Null, "null"),
        ("detection", serde_json::json!(1), "the number 1"),
        ("association_noise", serde_json::json!(true), "the boolean true"),
    ] {
        let mut v = base.clone();
        v["score"] = serde_json::json!({ field: value });
        let e = Scenario::from_json(&v.to_string()).unwrap_err().to_string();
        assert_eq!(e, format!("score.{field}: expected a string (one of the names this field takes), got {got}"));
    }
}

/// A backend that keeps no placement (every score out of the f64 range: a
/// mutated scenario in the fuzz test found one) makes every search an
/// error that says so; greedy indexed into the empty list and panicked.
#[test]
fn a_search_with_no_finite_score_is_an_error_not_a_panic() {
    use activesense::tracking::scorer::{Backend, Batch, Best, Leaves, SearchSpace};
    use activesense::{Problem, Scores};
    struct Empty;
    impl Backend for Empty {
        fn name(&self) -> &'static str {
            "empty"
        }
        fn score_batch(&self, _: &Problem, _: Batch<'_>) -> activesense::Result<Vec<Scores>> {
            Ok(Vec::new())
        }
        fn best(
            &self,
            p: &Problem,
            space: &SearchSpace,
            top_k: usize,
            _: &dyn activesense::progress::Progress,
        ) -> activesense::Result<Best> {
            let evaluated = activesense::tracking::scorer::check_best_args(p, space, top_k)?;
            Ok(Best { ranked: Vec::new(), evaluated, scored: evaluated })
        }
        fn leaves<'a>(&'a self, p: &'a Problem, space: &'a SearchSpace, top_k: usize) -> Box<dyn Leaves + 'a> {
            Box::new(activesense::backend::cpu::tracking::CpuLeaves::new(p, space, top_k))
        }
    }
    let s = Scenario::load("scenarios/paper_tracking.json").unwrap();
    let engine = Engine::with_backend(&s, Box::new(Empty)).unwrap();
    for search in [Search::Greedy, Search::Refine, Search::Exhaustive, Search::Exact] {
        let e = engine.plan(search).unwrap_err().to_string();
        assert!(e.starts_with("numerical failure: no placement of the"), "{search:?}: {e}");
    }
}

/// `paper_tracking` with `m` sensors (its two arms in turn) and one object.
fn many_sensors(m: usize, max_pitches: u32) -> Scenario {
    let mut s = Scenario::load("scenarios/paper_tracking.json").unwrap();
    s.objects.truncate(1);
    s.candidates.max_pitches = max_pitches;
    s.sensors = (0..m).map(|j| s.sensors[j % 2].clone()).collect();
    s
}

/// Items 2 and 3: 20 000 sensors of one placement each. Exact search used
/// to recurse once per sensor and overflow the stack (an abort that takes
/// this test binary down), greedy and refine to search every forced
/// sensor; every search now returns the one placement.
#[test]
fn twenty_thousand_sensors_of_one_placement_are_searched_without_a_crash() {
    let s = many_sensors(20_000, 0);
    let engine = Engine::new(&s, BackendChoice::Cpu).unwrap();
    for search in [Search::Greedy, Search::Refine, Search::Exact, Search::Exhaustive] {
        let plan = engine.plan(search).unwrap();
        assert_eq!(plan.placement.len(), 20_000, "{search:?}");
        assert!(plan.placement.iter().all(|p| p.candidate == 0), "{search:?}");
        assert!(plan.upper_bound >= plan.scores.score, "{search:?}");
    }
}

/// Item 3: greedy and refine are linear in the sensors. Each greedy stage
/// used to score the held sensors again (20 000 sensors of 27 candidates:
/// greedy 18 s, refine minutes, on the 2-core development machine); on the
/// cpu backend's running sums both take well under a second there. The
/// guard of 60 s is a hang check, not a timing: today's main exceeds it.
#[test]
fn greedy_and_refine_over_twenty_thousand_sensors_are_linear() {
    let s = many_sensors(20_000, 1);
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let engine = Engine::new(&s, BackendChoice::Cpu).unwrap();
        let plans = [Search::Greedy, Search::Refine].map(|search| engine.plan(search).unwrap());
        tx.send(plans).unwrap();
    });
    let [greedy, refine] = rx.recv_timeout(std::time::Duration::from_secs(60)).expect("greedy and refine hung");
    assert_eq!(greedy.evaluated, 20_000 * 27);
    assert!(refine.scores.score >= greedy.scores.score);
    assert_eq!(greedy.placement.len(), 20_000);
    assert!(greedy.upper_bound >= refine.scores.score);
}

/// Past 512 sensors the bound bounds the cross terms of sensor pairs by
/// their norms (linear in the sensors) and exact search walks on deep
/// stacks: on 600 sensors with one candidate and 8 with three, it still
/// returns exhaustive search's placements and a bound above their score.
#[test]
fn exact_search_over_many_sensors_is_exhaustive_search() {
    let mut s = many_sensors(608, 1);
    for (j, sensor) in s.sensors.iter_mut().enumerate() {
        let q = sensor.joints;
        let free = if j % 76 == 0 { 0.1 } else { 0.01 };
        sensor.joint_limits =
            Some([[q[0] - 0.01, q[0] + 0.01], [q[1] - 0.01, q[1] + 0.01], [q[2] - free, q[2] + free]]);
    }
    let p = activesense::Problem::new(&s).unwrap();
    assert_eq!(p.candidate_counts().iter().filter(|&&k| k == 3).count(), 8);
    let cpu = Cpu::default();
    let brute = activesense::tracking::search::exhaustive(&cpu, &p, 3, &NoProgress).unwrap();
    let (exact, _) = activesense::tracking::search::exact(&cpu, &p, 3, f64::NEG_INFINITY, &NoProgress).unwrap();
    let keys =
        |b: &activesense::tracking::scorer::Best| b.ranked.iter().map(|r| r.placement.clone()).collect::<Vec<_>>();
    assert_eq!(keys(&exact), keys(&brute));
    let bound = activesense::tracking::bound::Bounder::new(&p).upper_bound();
    assert!(bound >= brute.ranked[0].scores.score, "bound {bound} below {}", brute.ranked[0].scores.score);
}

/// A space too large to count names its size in a line, runs of equal
/// candidate counts as powers (it listed every one of 2500 sensors).
#[test]
fn a_space_too_large_to_count_is_described_in_a_line() {
    let s = many_sensors(2500, 1);
    let e = Engine::new(&s, BackendChoice::Cpu).unwrap().plan(Search::Exhaustive).unwrap_err().to_string();
    assert!(e.contains("27^2500 placements overflow a 64-bit count") && e.len() < 120, "{e}");
}

/// A top-k of 0 or past the limit is an error of every search, greedy's
/// and refine's included (their stages on running sums no longer pass
/// through a backend's argument check).
#[test]
fn every_search_checks_its_top_k() {
    let s = Scenario::load("scenarios/paper_tracking.json").unwrap();
    let engine = Engine::new(&s, BackendChoice::Cpu).unwrap();
    for search in [Search::Greedy, Search::Refine, Search::Exhaustive, Search::Exact] {
        for k in [0, activesense::tracking::scorer::MAX_TOP_K + 1] {
            let e = engine.plan_with(search, k, &NoProgress).unwrap_err().to_string();
            assert!(e.contains("top-k must be between 1 and 100000"), "{search:?}, k {k}: {e}");
        }
    }
}
