//! Tracking that lasts (issue "tracking that lasts", docs/design/reacquisition.md):
//! the search term of every backend against an independent evaluation of
//! SPEC 1.2's visibility, the loop over 1000 steps with and without
//! re-acquisition, and bad settings.

use activesense::backend::cpu::Cpu;
use activesense::backend::reference::Reference;
use activesense::progress::NoProgress;
use activesense::tracking::simulate::{self, Policy, Settings};
use activesense::tracking::{scorer::Backend, search};
use activesense::{Problem, Scenario, SearchSpace, SearchTarget};

fn paper() -> Scenario {
    Scenario::load("scenarios/paper_tracking.json").unwrap()
}

/// SPEC 1.2 restated from the paper's geometry, without the crate's model:
/// the tip of the planar arm and its heading, then `η`, `ξ` and the test
/// `η > min_depth`, `|f ξ / η| ≤ w`.
fn sees(s: &Scenario, j: usize, joints: [f64; 3], o: [f64; 2]) -> bool {
    let sensor = &s.sensors[j];
    let (mut x, mut y, mut a) = (sensor.base[0], sensor.base[1], sensor.base_heading);
    for (q, l) in joints.iter().zip(sensor.links) {
        a += q;
        x += l * a.cos();
        y += l * a.sin();
    }
    let (dx, dy) = (o[0] - x, o[1] - y);
    let eta = dx * a.cos() + dy * a.sin();
    let xi = -dx * a.sin() + dy * a.cos();
    let c = &sensor.camera;
    eta > c.min_depth && (c.focal_length * xi / eta).abs() <= c.half_width
}

/// Every placement's score gains exactly `μ` times the search mass its
/// cameras see, on every backend, and every search returns the best
/// placement of the whole score (exact = exhaustive, the bound above it).
#[test]
fn the_search_term_is_mu_times_the_mass_the_cameras_see() {
    let mut s = paper();
    s.candidates.max_pitches = 2;
    s.score.form = activesense::ScoreForm::Log;
    let plain = Problem::new(&s).unwrap();
    s.search = vec![
        SearchTarget { points: vec![[0.2, 0.8, 0.3], [0.85, 0.15, 0.25], [0.5, 0.5, 0.1]] },
        SearchTarget { points: vec![[0.1, 0.3, 0.6], [3.0, 3.0, 0.2]] },
    ];
    s.score.search_weight = 2.5;
    let with = Problem::new(&s).unwrap();
    let space = SearchSpace::full(&with);
    let placements: Vec<Vec<u32>> = (0..space.count().unwrap()).map(|k| space.decode(k)).collect();
    let cpu = Cpu::default();
    #[allow(unused_mut)]
    let mut backends: Vec<&dyn Backend> = vec![&Reference, &cpu];
    #[cfg(feature = "gpu")]
    if let Some(g) = crate::common::gpu_device() {
        backends.push(g);
    }
    let flat: Vec<u32> = placements.iter().flatten().copied().collect();
    let batch = activesense::tracking::scorer::Batch::new(2, &flat);
    for b in &backends {
        let tol = if b.describe().starts_with("gpu") { 2e-3 } else { 1e-9 };
        let a = b.score_batch(&plain, batch).unwrap();
        let c = b.score_batch(&with, batch).unwrap();
        for ((p, a), c) in placements.iter().zip(&a).zip(&c) {
            let mass: f64 = (0..2)
                .map(|j| {
                    let q = with.sensor(j).candidates[p[j] as usize].joints;
                    s.search
                        .iter()
                        .flat_map(|t| &t.points)
                        .filter(|x| sees(&s, j, q, [x[0], x[1]]))
                        .map(|x| x[2])
                        .sum::<f64>()
                })
                .sum();
            let want = a.score + 2.5 * mass;
            assert!(
                (c.score - want).abs() <= tol * want.abs().max(1.0),
                "{}: {p:?} {} against {want}",
                b.describe(),
                c.score
            );
            assert_eq!((c.ln_e_all, c.e_assoc), (a.ln_e_all, a.e_assoc), "{}: only the score changes", b.describe());
        }
    }
    assert!(placements.iter().any(|p| with.search_value(p) > 0.0), "some placement sees some mass");
    let brute = search::exhaustive(&cpu, &with, 3, &NoProgress).unwrap();
    let (exact, _) = search::exact(&cpu, &with, 3, f64::NEG_INFINITY, &NoProgress).unwrap();
    let keys =
        |b: &activesense::tracking::scorer::Best| b.ranked.iter().map(|r| r.placement.clone()).collect::<Vec<_>>();
    assert_eq!(keys(&exact), keys(&brute));
    let bound = activesense::tracking::bound::Bounder::new(&with).upper_bound();
    assert!(bound >= brute.ranked[0].scores.score, "bound {bound} below the optimum {}", brute.ranked[0].scores.score);
}

fn summary(s: &Scenario, settings: &Settings, runs: usize) -> simulate::PolicySummary {
    let traces: Vec<_> = (0..runs)
        .map(|r| {
            simulate::run(s, Policy::Greedy, r, 5, settings, &Cpu::default(), &NoProgress).unwrap().trace(settings)
        })
        .collect();
    simulate::summarise(&traces.iter().collect::<Vec<_>>())
}

/// Over 1000 steps the tracker declares losses, finds the objects again and
/// covers them far more than the paper's loop, whose tracks stay lost. With
/// global association, under which the paper's loop loses tracks in these
/// four runs (JPDA's paper loop loses few: 0.96 coverage to the full loop's
/// 0.98 here, docs/results/identity).
#[test]
fn lost_tracks_are_found_again_over_a_thousand_steps() {
    let s = paper();
    let on = Settings { steps: 1000, association: simulate::Association::Global, ..Settings::default() };
    let off = Settings { reacquire: simulate::Reacquire { enabled: false, ..Default::default() }, ..on };
    let (a, b) = (summary(&s, &on, 4), summary(&s, &off, 4));
    assert!(a.declared_losses > 0 && a.reacquisitions > 0, "{a:?}");
    assert_eq!((b.declared_losses, b.reacquisitions), (0, 0), "the paper's loop declares nothing");
    assert!(a.coverage_any >= 0.9, "coverage {}", a.coverage_any);
    assert!(a.coverage_any > b.coverage_any + 0.03, "{} against the paper's loop {}", a.coverage_any, b.coverage_any);
    assert!(a.gospa < b.gospa, "GOSPA {} against {}", a.gospa, b.gospa);
    assert!(
        a.object_losses_recovered * 10 >= a.object_losses * 9,
        "{} of {}",
        a.object_losses_recovered,
        a.object_losses
    );
    assert!(a.gospa_growth <= 1.5, "GOSPA grows {}×", a.gospa_growth);
}

/// The truth policy plans on the true state. The truth and greedy runs share
/// everything until their plans first differ (the same streams, so the same
/// truth, detections and tracks while the joints agree); at that step the
/// truth run's joints are greedy's plan on the previous step's truth and
/// greedy's are its plan on the estimates, each recomputed here from the
/// record: a loop that did not pass the truth in would plan as greedy does.
#[test]
fn the_truth_policy_plans_on_the_true_state() {
    let s = paper();
    let st = Settings { steps: 40, ..Settings::default() };
    let g = simulate::run(&s, Policy::Greedy, 0, 9, &st, &Cpu::default(), &NoProgress).unwrap();
    let t = simulate::run(&s, Policy::Truth, 0, 9, &st, &Cpu::default(), &NoProgress).unwrap();
    assert_eq!(g.steps[1].truth, t.steps[1].truth, "the same truth");
    let k = (1..t.steps.len()).find(|&k| g.steps[k].joints != t.steps[k].joints).expect("the plans differ");
    let before = &t.steps[k - 1];
    assert_eq!(before.estimate, g.steps[k - 1].estimate, "the same tracks until then");
    assert!(before.lost.iter().all(|l| !l), "no track lost before step {k}");
    let plan_on = |truth: Option<&[[f64; 4]]>| {
        let p = Problem::new(&simulate::plan_scenario(&s, before, &[], truth)).unwrap();
        let best = search::greedy(&Cpu::default(), &p, 1, &NoProgress).unwrap().ranked[0].placement.clone();
        best.iter().enumerate().map(|(j, &c)| p.sensor(j).candidates[c as usize].joints).collect::<Vec<_>>()
    };
    assert_eq!(t.steps[k].joints, plan_on(Some(&before.truth)), "step {k}: the truth policy's plan");
    assert_eq!(g.steps[k].joints, plan_on(None), "step {k}: greedy's plan");
    let planned = simulate::plan_scenario(&s, &t.steps[3], &[], Some(&t.steps[3].truth));
    for (o, truth) in planned.objects.iter().zip(&t.steps[3].truth) {
        assert_eq!([o.mean[0], o.mean[1]], [truth[0], truth[1]]);
    }
}

#[test]
fn bad_loop_settings_and_search_targets_name_the_field() {
    let s = paper();
    let bad = |st: Settings, field: &str| {
        let e = simulate::run(&s, Policy::Greedy, 0, 1, &st, &Cpu::default(), &NoProgress).unwrap_err().to_string();
        assert!(e.starts_with(field), "{e}");
    };
    let d = Settings { steps: 3, ..Settings::default() };
    bad(Settings { coverage_radius: 0.0, ..d }, "coverage_radius");
    bad(Settings { coverage_radius: f64::NAN, ..d }, "coverage_radius");
    bad(Settings { gospa_cutoff: -1.0, ..d }, "gospa_cutoff");
    for gate in [0.0, -1.0, f64::INFINITY, f64::NAN] {
        bad(Settings { gate, ..d }, "gate");
    }
    bad(Settings { reacquire: simulate::Reacquire { miss_steps: 0, ..Default::default() }, ..d }, "miss_steps");
    let text = std::fs::read_to_string("scenarios/paper_tracking.json").unwrap();
    let with = |search: &str| text.replacen("\"candidates\"", &format!("\"search\": {search}, \"candidates\""), 1);
    let err = |t: String| Scenario::from_json(&t).unwrap_err().to_string();
    assert!(
        err(with(r#"[{"points": [[0.5, 0.5, 0.7], [0.2, 0.2, 0.4]]}]"#))
            .starts_with("search[0].points: the weights sum to 1.1")
    );
    assert!(err(with(r#"[{"points": [[0.5, 0.5, -0.1]]}]"#)).starts_with("search[0].points[0][2]"));
    assert!(err(with(r#"[{"points": [[0.5, 1e999, 0.1]]}]"#)).contains("search"));
    let mut sc = paper();
    sc.score.search_weight = -1.0;
    assert!(sc.validate().unwrap_err().to_string().starts_with("score.search_weight"));
}

/// The two-sensor shipped geometries and the reproductions' closed loops.
const TWO_SENSOR_LOOPS: [&str; 10] = [
    "scenarios/paper_tracking.json",
    "scenarios/tracking_above_right.json",
    "scenarios/tracking_corner.json",
    "scenarios/tracking_four_objects.json",
    "scenarios/tracking_left_top.json",
    "scenarios/tracking_opposite.json",
    "scenarios/tracking_sides.json",
    "scenarios/tracking_three_objects.json",
    "tests/data/reliability4/simulate_exact_aborts_constrained_limits.json",
    "tests/data/reliability4/simulate_exact_aborts_log_limits.json",
];

/// `simulate --policy exact` lasts 1000 steps on every two-sensor
/// geometry (it failed on all of them between steps 21 and 30: exact
/// search found no placement reaching refine's score, an ulp above what
/// its inner loop had computed for the same placement), and 100 steps on
/// the three-sensor ones; [`exact_policy_lasts_1000_steps_on_three_sensors`]
/// runs those for 1000.
#[test]
fn exact_policy_lasts_1000_steps_on_every_geometry() {
    let cpu = Cpu::default();
    let steps = |path: &str| if Scenario::load(path).unwrap().sensors.len() == 2 { 1000 } else { 100 };
    for path in TWO_SENSOR_LOOPS.iter().chain(&THREE_SENSOR_LOOPS) {
        let s = Scenario::load(path).unwrap();
        let settings = Settings { steps: steps(path), ..Settings::default() };
        let trace = simulate::run_streamed(&s, Policy::Exact, 0, 3, &settings, &cpu, &NoProgress, &mut |_| Ok(()));
        assert!(trace.is_ok(), "{path}: {}", trace.unwrap_err());
    }
}

/// The three-sensor shipped geometries.
const THREE_SENSOR_LOOPS: [&str; 2] = ["scenarios/three_cameras.json", "scenarios/tracking_three_arms.json"];

/// [`exact_policy_lasts_1000_steps_on_every_geometry`] for 1000 steps of the
/// three-sensor geometries (40 s: `cargo test -- --ignored`).
#[test]
#[ignore = "slow: 40 s; run with --ignored"]
fn exact_policy_lasts_1000_steps_on_three_sensors() {
    let cpu = Cpu::default();
    for path in THREE_SENSOR_LOOPS {
        let s = Scenario::load(path).unwrap();
        let settings = Settings { steps: 1000, ..Settings::default() };
        let trace = simulate::run_streamed(&s, Policy::Exact, 0, 3, &settings, &cpu, &NoProgress, &mut |_| Ok(()));
        assert!(trace.is_ok(), "{path}: {}", trace.unwrap_err());
    }
}
