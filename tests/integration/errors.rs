//! Every class of rejected input gives an error naming the field, never a
//! panic and never a NaN score.

use activesense::tracking::scorer::{Backend, Batch, SearchSpace};

use activesense::progress::NoProgress;

use activesense::backend::{cpu::Cpu, reference::Reference};
use activesense::{BackendChoice, Engine, Error, Problem, Scenario};
use serde_json::{Value, json};

fn paper() -> Value {
    serde_json::from_str(&std::fs::read_to_string("scenarios/paper_tracking.json").unwrap()).unwrap()
}

/// The error text of a scenario edited by `edit`.
fn rejected(edit: impl FnOnce(&mut Value)) -> String {
    let mut v = paper();
    edit(&mut v);
    match Scenario::from_json(&v.to_string()) {
        Ok(_) => panic!("scenario was accepted: {v}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn shipped_scenarios_are_valid() {
    for f in ["scenarios/paper_tracking.json", "scenarios/three_cameras.json"] {
        let s = Scenario::load(f).unwrap();
        assert_eq!(Scenario::from_json(&s.to_json()).unwrap(), s, "{f} round-trips");
    }
}

#[test]
fn syntax_errors_name_the_position() {
    let e = Scenario::from_json("{\"version\": 1,").unwrap_err().to_string();
    assert!(e.contains("line 1"), "{e}");
    let e = Scenario::load("no/such/file.json").unwrap_err().to_string();
    assert!(e.starts_with("cannot read no/such/file.json"), "{e}");
}

#[test]
fn unknown_fields_are_rejected_with_their_path() {
    let e = rejected(|v| v["sensors"][1]["camera"]["focal"] = json!(1.0));
    assert!(e.starts_with("sensors[1].camera") && e.contains("unknown field `focal`"), "{e}");
    let e = rejected(|v| v["score"]["lamda"] = json!(1.0));
    assert!(e.starts_with("score") && e.contains("unknown field `lamda`"), "{e}");
    let e = rejected(|v| v["extra"] = json!(0));
    assert!(e.contains("unknown field `extra`"), "{e}");
}

#[test]
fn wrong_shapes_and_missing_fields() {
    let e = rejected(|v| v["objects"][0]["mean"] = json!([0.1, 0.2, 0.3]));
    assert!(e.starts_with("objects[0].mean") && e.contains("invalid length 3"), "{e}");
    let e = rejected(|v| v["objects"][1]["covariance"][2] = json!([0.0, 0.0, 0.01]));
    assert!(e.starts_with("objects[1].covariance[2]"), "{e}");
    let e = rejected(|v| {
        v["sensors"][0].as_object_mut().unwrap().remove("links");
    });
    assert!(e.contains("missing field `links`"), "{e}");
    let e = rejected(|v| v["score"]["form"] = json!("linear"));
    assert!(e.starts_with("score.form") && e.contains("unknown variant `linear`"), "{e}");
    let e = rejected(|v| v["dt"] = json!("fast"));
    assert!(e.starts_with("dt: invalid type"), "{e}");
}

#[test]
fn out_of_domain_values_name_the_field() {
    type Edit = Box<dyn FnOnce(&mut Value)>;
    let cases: Vec<(Edit, &str)> = vec![
        (Box::new(|v| v["version"] = json!(2)), "version: unsupported version 2, expected 1"),
        (Box::new(|v| v["dt"] = json!(0.0)), "dt: must be positive, got 0"),
        (Box::new(|v| v["walls"] = json!([1.0, 0.0, 0.0, 1.0])), "walls: need xmin < xmax and ymin < ymax"),
        (
            Box::new(|v| v["motion"]["velocity_noise"] = json!(-0.1)),
            "motion.velocity_noise: must not be negative, got -0.1",
        ),
        (Box::new(|v| v["objects"] = json!([])), "objects: at least one object is required"),
        (Box::new(|v| v["sensors"] = json!([])), "sensors: at least one sensor is required"),
        (
            Box::new(|v| v["objects"][1]["covariance"][0][0] = json!(-1.0)),
            "objects[1].covariance: not positive definite",
        ),
        (
            Box::new(|v| v["objects"][0]["covariance"][0][1] = json!(0.0001)),
            "objects[0].covariance: not symmetric ([1][0] = 0 but [0][1] = 0.0001)",
        ),
        (Box::new(|v| v["sensors"][0]["links"][1] = json!(0.0)), "sensors[0].links[1]: must be positive, got 0"),
        (
            Box::new(|v| v["sensors"][1]["camera"]["focal_length"] = json!(-1.0)),
            "sensors[1].camera.focal_length: must be positive, got -1",
        ),
        (Box::new(|v| v["sensors"][0]["camera"]["c1"] = json!(0.0)), "sensors[0].camera.c1: must be positive, got 0"),
        (
            Box::new(|v| v["sensors"][0]["camera"]["min_depth"] = json!(0.0)),
            "sensors[0].camera.min_depth: must be positive, got 0",
        ),
        (
            Box::new(|v| v["sensors"][0]["camera"]["half_width"] = json!(0.0)),
            "sensors[0].camera.half_width: must be positive, got 0",
        ),
        (Box::new(|v| v["candidates"]["pitch_deg"] = json!(0.0)), "candidates.pitch_deg: must be positive, got 0"),
        (
            Box::new(|v| v["candidates"]["max_pitches"] = json!(200)),
            "candidates.max_pitches: 200 gives 64481201 candidates per sensor, more than the supported 4194304",
        ),
        (Box::new(|v| v["score"]["d_floor"] = json!(0.0)), "score.d_floor: must be positive, got 0"),
        (Box::new(|v| v["score"]["lambda"] = json!(-1.0)), "score.lambda: must not be negative, got -1"),
        (
            Box::new(|v| v["sensors"][1]["joint_limits"][0] = json!([1.0, 2.0])),
            "sensors[1].joint_limits: no candidate joint vector lies within the limits",
        ),
        (
            Box::new(|v| v["sensors"][1]["joint_limits"][2] = json!([1.0, -1.0])),
            "sensors[1].joint_limits[2]: lower limit above upper limit",
        ),
    ];
    for (edit, want) in cases {
        assert_eq!(rejected(edit), want);
    }
}

#[test]
fn non_finite_values_from_the_library_are_rejected() {
    let mut s = Scenario::load("scenarios/paper_tracking.json").unwrap();
    s.objects[0].mean[2] = f64::NAN;
    assert_eq!(s.validate().unwrap_err().to_string(), "objects[0].mean[2]: must be finite, got NaN");
    let mut s = Scenario::load("scenarios/paper_tracking.json").unwrap();
    s.sensors[1].camera.c2 = f64::INFINITY;
    assert_eq!(Problem::new(&s).unwrap_err().to_string(), "sensors[1].camera.c2: must be finite, got inf");
    let mut s = Scenario::load("scenarios/paper_tracking.json").unwrap();
    s.objects[1].covariance[3][2] = f64::NAN;
    assert_eq!(
        Engine::new(&s, BackendChoice::Cpu).err().unwrap().to_string(),
        "objects[1].covariance[3][2]: must be finite, got NaN"
    );
    // JSON has no NaN; an out-of-range literal is a parse error, not infinity.
    let e = Scenario::from_json(
        &std::fs::read_to_string("scenarios/paper_tracking.json").unwrap().replacen("0.05", "1e999", 1),
    )
    .unwrap_err()
    .to_string();
    assert!(e.starts_with("dt:"), "{e}");
}

#[test]
fn paper_form_beyond_f64_is_an_error_and_log_form_is_fine() {
    let mut s = Scenario::load("scenarios/paper_tracking.json").unwrap();
    for o in &mut s.objects {
        o.covariance = [[1e-80, 0.0, 0.0, 0.0], [0.0, 1e-80, 0.0, 0.0], [0.0, 0.0, 1e-80, 0.0], [0.0, 0.0, 0.0, 1e-80]];
    }
    s.motion.velocity_noise = 1e-40;
    let e = Problem::new(&s).unwrap_err().to_string();
    assert!(e.starts_with("score.form: the paper form needs E_all itself"), "{e}");
    s.score.form = activesense::ScoreForm::Log;
    let engine = Engine::new(&s, BackendChoice::Cpu).unwrap();
    let plan = engine.plan(activesense::Search::Exhaustive).unwrap();
    assert!(plan.scores.score.is_finite() && plan.scores.ln_e_all > 700.0);
}

#[test]
fn bad_placements_and_search_spaces() {
    let problem = Problem::new(&Scenario::load("scenarios/paper_tracking.json").unwrap()).unwrap();
    for backend in [&Cpu::default() as &dyn Backend, &Reference] {
        let e = backend.score_batch(&problem, Batch::new(2, &[0, 0, 5, 729])).unwrap_err();
        assert_eq!(e.to_string(), "placements[1]: sensor 1: candidate 729 out of range (sensor has 729)");
        let e = backend.score_batch(&problem, Batch::new(3, &[0, 0, 0])).unwrap_err();
        assert_eq!(e.to_string(), "placements[0]: width 3 not in 1..=2");
        let e = backend.score_batch(&problem, Batch::new(2, &[0, 0, 5])).unwrap_err();
        assert!(e.to_string().contains("do not split"), "{e}");
        let space = SearchSpace::full(&problem);
        let e = backend.best(&problem, &space, 0, &NoProgress).unwrap_err();
        assert_eq!(e.to_string(), "search space: top-k must be between 1 and 100000, got 0");
        let e = backend.best(&problem, &SearchSpace { sensors: vec![vec![3, 1]] }, 1, &NoProgress).unwrap_err();
        assert!(e.to_string().contains("sorted, distinct"), "{e}");
        let e = backend.best(&problem, &SearchSpace { sensors: vec![vec![0], vec![]] }, 1, &NoProgress).unwrap_err();
        assert_eq!(e.to_string(), "search space: sensor 1 has no candidate");
    }
    let engine = Engine::new(problem.scenario().unwrap(), BackendChoice::Cpu).unwrap();
    let e = engine.score_batch(&[vec![1, 2], vec![3]]).unwrap_err();
    assert!(matches!(e, Error::Placement { index: 1, .. }), "{e}");
    assert!(engine.score_batch(&[]).unwrap().is_empty());
}

#[test]
fn search_space_too_large_is_an_error() {
    let mut s = Scenario::load("scenarios/paper_tracking.json").unwrap();
    let sensor = s.sensors[0].clone();
    s.sensors = vec![sensor; 7]; // 729^7 ≈ 1.1e20 placements
    let engine = Engine::new(&s, BackendChoice::Cpu).unwrap();
    let e = engine.plan(activesense::Search::Exhaustive).unwrap_err().to_string();
    assert!(e.starts_with("search space:") && e.contains("overflow"), "{e}");
    // Greedy is linear in M and fine.
    assert_eq!(engine.plan(activesense::Search::Greedy).unwrap().evaluated, 7 * 729);
}

/// Anything after the JSON document (a second document, stray text) is an
/// error, in scenario and model files alike; whitespace is not.
#[test]
fn content_after_the_document_is_an_error() {
    let text = std::fs::read_to_string("scenarios/paper_tracking.json").unwrap();
    for tail in ["\n{}", " x", "\n{\"version\": 1}"] {
        let e = Scenario::from_json(&format!("{text}{tail}")).unwrap_err().to_string();
        assert!(e.starts_with("(document): content after the end of the JSON document"), "{tail:?}: {e}");
    }
    assert!(Scenario::from_json(&format!("{text}\n\n  ")).is_ok());
    let model = std::fs::read_to_string("scenarios/models/box.json").unwrap();
    let e = activesense::scenario::tactile::ObjectModel::from_json(&format!("{model}[]")).unwrap_err().to_string();
    assert!(e.contains("content after the end of the JSON document"), "{e}");
}

/// A prior so wide (or a camera so precise) that one camera's information is
/// more than 10¹² times the prior's is outside the representable range: an
/// error naming the object and the sensor, before any search, never a panic
/// or a NaN (diagonals of 10¹⁶⁰ used to panic in greedy and exhaustive search).
#[test]
fn priors_beyond_the_representable_range_are_rejected_before_any_search() {
    for diag in [1e12, 1e100, 1e160, 1e300] {
        let mut v = paper();
        for o in v["objects"].as_array_mut().unwrap() {
            for k in 0..4 {
                o["covariance"][k][k] = json!(diag);
            }
        }
        let s = Scenario::from_json(&v.to_string()).unwrap();
        let e = Problem::new(&s).map(|_| ()).unwrap_err().to_string();
        assert!(
            e.starts_with("objects[") && e.contains(".covariance: with sensors[") && e.contains("representable"),
            "{diag}: {e}"
        );
        for backend in [BackendChoice::Cpu, BackendChoice::Reference] {
            assert!(Engine::new(&s, backend).is_err(), "{diag}: {backend:?} accepted it");
        }
    }
}

/// Just inside the range (the widest prior the range admits, with
/// |w|² between 10¹¹ and 10¹²), every backend answers with finite scores,
/// and the reference, which factors I + Lᵀ A L rather than the posterior
/// information itself, agrees with the fast path.
#[test]
fn every_backend_answers_at_the_edge_of_the_range() {
    let s = Scenario::load("scenarios/paper_tracking.json").unwrap();
    let max_w2 = |s: &Scenario| {
        let p = Problem::new(s).unwrap();
        (0..p.n_sensors())
            .flat_map(|j| p.sensor(j).entries.iter().map(|e| e.white[0] + e.white[2]).collect::<Vec<_>>())
            .fold(0.0f64, f64::max)
    };
    let scale = 0.5e12 / max_w2(&s);
    let mut wide = s.clone();
    for o in &mut wide.objects {
        o.covariance = o.covariance.map(|row| row.map(|x| x * scale));
    }
    let w2 = max_w2(&wide);
    assert!((1e11..=1e12).contains(&w2), "{w2}");
    let p = Problem::new(&wide).unwrap();
    let want = activesense::tracking::search::exhaustive(&Reference, &p, 1, &NoProgress).unwrap();
    let got = activesense::tracking::search::exhaustive(&Cpu::default(), &p, 1, &NoProgress).unwrap();
    let (w, g) = (want.ranked[0].scores, Reference::score(&p, &got.ranked[0].placement).unwrap());
    assert!(w.score.is_finite() && g.score.is_finite());
    // The same placement, scored by both: the fast path against the reference.
    let fast = got.ranked[0].scores.ln_e_all;
    assert!((fast - g.ln_e_all).abs() <= 1e-6 * g.ln_e_all.abs().max(1.0), "cpu {fast} vs reference {}", g.ln_e_all);
    assert!(
        g.score >= w.score - 1e-6 * w.score.abs().max(1.0),
        "cpu chose {} < reference optimum {}",
        g.score,
        w.score
    );
}

/// Small inputs cannot ask for unbounded memory: the candidate tables, a
/// study's scenarios and a tactile scenario's surface samples are sized
/// before anything is allocated, and refused with the field and the size.
#[test]
fn small_files_cannot_ask_for_unbounded_memory() {
    // 100 objects and max_pitches 80 (a 51 KB file) asked for 26.7 GB.
    let mut v = paper();
    let objects = v["objects"].as_array().unwrap().clone();
    v["objects"] = json!((0..50).flat_map(|_| objects.clone()).collect::<Vec<_>>());
    v["candidates"]["max_pitches"] = json!(80);
    let s = Scenario::from_json(&v.to_string()).unwrap();
    let e = Problem::new(&s).map(|_| ()).unwrap_err().to_string();
    assert!(e.starts_with("candidates.max_pitches: 100 objects") && e.contains("GiB of candidate tables"), "{e}");

    let settings = activesense::tracking::study::GapSettings {
        scenarios: 2,
        sensors: 2,
        objects: 1_000_000_000,
        max_pitches: 4,
        seed: 1,
        exhaustive: false,
        form: activesense::ScoreForm::Paper,
    };
    let e = activesense::tracking::study::greedy_gap(&settings, &Cpu::default(), &|_| ())
        .map(|_| ())
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("objects: 1000000000 objects") && e.contains("GiB"), "{e}");

    let (tactile, model) = activesense::scenario::tactile::TactileScenario::load("scenarios/tactile_box.json").unwrap();
    for samples in [usize::MAX, 1_000_000_000] {
        let mut t = tactile.clone();
        t.sites.surface_samples = samples;
        let e = t.validate(&model).unwrap_err().to_string();
        assert!(e.starts_with("sites.surface_samples") && e.contains("more than the 1000000 supported"), "{e}");
    }
}

/// An object more than one box width outside the walls, or carried there by
/// one step of its velocity, cannot be brought back by SPEC 1.1's single
/// mirror per step: an error naming the object, for its mean and its truth.
#[test]
fn objects_out_of_reach_of_the_walls_are_rejected() {
    let e = rejected(|v| v["objects"][0]["mean"][0] = json!(50.0));
    assert!(e.starts_with("objects[0].mean: x = 50 lies more than one box width"), "{e}");
    let e = rejected(|v| v["objects"][1]["truth"][1] = json!(-1.5));
    assert!(e.starts_with("objects[1].truth: y = -1.5 lies more than one box width"), "{e}");
    let e = rejected(|v| v["objects"][0]["mean"][2] = json!(100.0));
    assert!(e.starts_with("objects[0].mean: the velocity vx = 100 carries x"), "{e}");
    let e = rejected(|v| v["objects"][0]["mean"][0] = json!(1e300));
    assert!(e.starts_with("objects[0].mean: x = "), "{e}");
    // Just outside (within one width) is fine: the mirror brings it back.
    let mut v = paper();
    v["objects"][0]["mean"][0] = json!(1.9);
    v["objects"][0]["mean"][2] = json!(-1.0);
    assert!(Scenario::from_json(&v.to_string()).is_ok());
}

/// A tactile truth or model vertex of 10²⁰⁰–10³⁰⁸ made NaN site information
/// and then a panic in contact selection; now it is outside the
/// representable range (±10⁶) and named.
#[test]
fn tactile_coordinates_beyond_the_range_are_rejected() {
    let (tactile, model) = activesense::scenario::tactile::TactileScenario::load("scenarios/tactile_box.json").unwrap();
    for x in [1e7, 1e200, 1e308] {
        let mut t = tactile.clone();
        t.truth[0] = x;
        let e = t.validate(&model).unwrap_err().to_string();
        assert!(e.starts_with("truth:") && e.contains("representable range"), "{e}");
        let mut m = model.clone();
        m.vertices[3][2] = -x;
        let e = m.validate("model").unwrap_err().to_string();
        assert!(e.starts_with("model.vertices[3]:") && e.contains("representable range"), "{e}");
    }
}

/// `study --seed 4294967297` drew the same scenarios as `--seed 1` (seed·2³²
/// wrapped); seeds that would alias are now an error.
#[test]
fn study_seeds_that_would_alias_are_rejected() {
    let settings = |seed| activesense::tracking::study::GapSettings {
        scenarios: 1,
        sensors: 2,
        objects: 2,
        max_pitches: 1,
        seed,
        exhaustive: false,
        form: activesense::ScoreForm::Paper,
    };
    let e = activesense::tracking::study::greedy_gap(&settings(4_294_967_297), &Cpu::default(), &|_| ()).map(|_| ());
    assert!(e.unwrap_err().to_string().starts_with("seed: must be below 2^32"));
    assert!(activesense::tracking::study::greedy_gap(&settings(4_294_967_295), &Cpu::default(), &|_| ()).is_ok());
}

/// The certified bound is rounded outward: with every covariance at
/// 1e-12·I it sat 2.3e-13 (relative) below the optimum's score.
#[test]
fn the_bound_is_never_below_the_optimum_with_confident_priors() {
    for form in ["paper", "log"] {
        let mut v = paper();
        for o in v["objects"].as_array_mut().unwrap() {
            o["covariance"] = json!([[1e-12, 0, 0, 0], [0, 1e-12, 0, 0], [0, 0, 1e-12, 0], [0, 0, 0, 1e-12]]);
        }
        v["score"] = json!({ "form": form, "lambda": 1.0 });
        let s = Scenario::from_json(&v.to_string()).unwrap();
        let plan = Engine::new(&s, BackendChoice::Cpu).unwrap().plan(activesense::Search::Exhaustive).unwrap();
        assert!(
            plan.upper_bound >= plan.scores.score,
            "{form}: bound {} < score {}",
            plan.upper_bound,
            plan.scores.score
        );
    }
}

/// Errors name the real cause: motion parameters out of range are blamed on
/// themselves (not on an object's covariance), a study's candidate count on
/// `max-pitches`, an inline model's unknown field on the model (not on an
/// "untagged enum"), and an unreadable model file by its path.
#[test]
fn errors_name_the_real_cause() {
    let e = rejected(|v| v["motion"]["damping"] = json!(1e200));
    assert!(e.starts_with("motion.damping: must be in [0, 1]"), "{e}");
    let e = rejected(|v| v["dt"] = json!(1e300));
    assert!(e.starts_with("dt: must be at most 1e6"), "{e}");
    let e = rejected(|v| v["motion"]["velocity_noise"] = json!(1e300));
    assert!(e.starts_with("motion.velocity_noise: must be at most 1e6"), "{e}");

    let settings = activesense::tracking::study::GapSettings {
        scenarios: 1,
        sensors: 2,
        objects: 2,
        max_pitches: 100,
        seed: 1,
        exhaustive: false,
        form: activesense::ScoreForm::Paper,
    };
    let e = activesense::tracking::study::greedy_gap(&settings, &Cpu::default(), &|_| ())
        .map(|_| ())
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("max-pitches: 100 gives 8120601 candidates per sensor"), "{e}");

    use activesense::scenario::tactile::TactileScenario;
    let mut v: Value = serde_json::from_str(&std::fs::read_to_string("scenarios/tactile_box.json").unwrap()).unwrap();
    let mut model: Value =
        serde_json::from_str(&std::fs::read_to_string("scenarios/models/box.json").unwrap()).unwrap();
    model["colour"] = json!("red");
    v["model"] = model;
    let e = TactileScenario::from_parts(&v.to_string(), "{}").unwrap_err().to_string();
    assert!(e.starts_with("model:") && e.contains("unknown field `colour`") && !e.contains("untagged"), "{e}");

    let dir = std::env::temp_dir().join(format!("activesense-model-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("bad.txt"), "solid box\nfacet normal 0 0 1\n").unwrap();
    v["model"] = json!("bad.txt");
    std::fs::write(dir.join("scenario.json"), v.to_string()).unwrap();
    let e = TactileScenario::load(dir.join("scenario.json")).unwrap_err().to_string();
    assert!(e.contains("model file") && e.contains("bad.txt"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}
