//! Mutation fuzzing of both input formats: the shipped scenarios, mutated at
//! random (numbers replaced by extremes, arrays resized, fields dropped or
//! duplicated), each run through parsing and then a greedy plan (tracking)
//! or one tactile trial. No mutation may panic, and every error must name
//! where it comes from (a field path or a file). proptest draws fresh cases
//! every run and prints a failing one.

use activesense::backend::cpu::Cpu;
use activesense::tactile::Setup;
use activesense::tactile::select::Strategy as Selection;
use activesense::tactile::trial::{TrialOutcome, TrialSettings, run_trial};
use activesense::{BackendChoice, Engine, Error, Scenario, Search};
use proptest::prelude::*;
use serde_json::{Value, json};

/// The extremes a number is replaced by.
fn extreme(choice: u8) -> Value {
    match choice % 12 {
        0 => json!(0.0),
        1 => json!(-0.0),
        2 => json!(1e308),
        3 => json!(-1e308),
        4 => json!(1e-308),
        5 => json!(5e-324),
        6 => json!(9.223372036854776e18),
        7 => json!(-1.0),
        8 => json!(1e-300),
        9 => json!(1e300),
        10 => json!(u64::MAX),
        _ => json!(-9223372036854775808i64),
    }
}

/// Every place a mutation can act on: the path of every value.
fn places(v: &Value, path: &mut Vec<Step>, out: &mut Vec<Vec<Step>>) {
    out.push(path.clone());
    match v {
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                path.push(Step::Index(i));
                places(x, path, out);
                path.pop();
            }
        }
        Value::Object(o) => {
            for (k, x) in o {
                path.push(Step::Key(k.clone()));
                places(x, path, out);
                path.pop();
            }
        }
        _ => {}
    }
}

#[derive(Debug, Clone)]
enum Step {
    Index(usize),
    Key(String),
}

fn at<'a>(v: &'a mut Value, path: &[Step]) -> &'a mut Value {
    path.iter().fold(v, |v, s| match s {
        Step::Index(i) => &mut v[*i],
        Step::Key(k) => &mut v[k.as_str()],
    })
}

/// Applies one mutation; returns text, since a duplicated key cannot live in a `Value`.
fn mutate(v: &mut Value, pick: u64, kind: u8, choice: u8, dup: &mut Option<(String, String)>) {
    let mut all = Vec::new();
    places(v, &mut Vec::new(), &mut all);
    let path = &all[(pick % all.len() as u64) as usize];
    let target = at(v, path);
    match (kind % 5, &mut *target) {
        (0 | 1, Value::Number(_)) => *target = extreme(choice),
        (0 | 1, _) | (2, Value::Number(_)) => {
            // Any value replaced by a number, or a number by another type.
            *target = if kind % 5 == 2 { json!("text") } else { extreme(choice) };
        }
        (2 | 3, Value::Array(a)) => {
            if choice.is_multiple_of(2) && !a.is_empty() {
                a.remove(choice as usize % a.len());
            } else if let Some(x) = a.first().cloned() {
                for _ in 0..=(choice % 3) {
                    a.push(x.clone());
                }
            } else {
                a.push(json!(0));
            }
        }
        (2 | 3, Value::Object(o)) => {
            let keys: Vec<String> = o.keys().cloned().collect();
            if !keys.is_empty() {
                let k = &keys[choice as usize % keys.len()];
                if choice.is_multiple_of(2) {
                    o.remove(k);
                } else {
                    *dup = Some((k.clone(), o[k].to_string()));
                }
            }
        }
        _ => *target = json!(null),
    }
}

/// The text of `v` with the first `"key":` duplicated (when asked).
fn text(v: &Value, dup: &Option<(String, String)>) -> String {
    let t = v.to_string();
    match dup {
        Some((k, val)) => t.replacen(&format!("\"{k}\":"), &format!("\"{k}\":{val},\"{k}\":"), 1),
        None => t,
    }
}

/// Every error names its origin: a field path, a file, or a named resource.
fn names_a_place(e: &Error) -> bool {
    match e {
        Error::Parse { field, .. } | Error::Invalid { field, .. } => !field.is_empty(),
        Error::Io { .. } => true,
        _ => {
            let s = e.to_string();
            s.contains('[') || s.contains('.') || s.contains(':')
        }
    }
}

fn mutations() -> impl Strategy<Value = Vec<(u64, u8, u8)>> {
    prop::collection::vec((any::<u64>(), any::<u8>(), any::<u8>()), 1..4)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 6000, failure_persistence: None, ..ProptestConfig::default() })]

    /// Tracking: mutated shipped scenarios through parsing and a greedy plan.
    #[test]
    fn mutated_tracking_scenarios_never_panic(file in 0usize..3, ops in mutations()) {
        let name = ["scenarios/paper_tracking.json", "scenarios/three_cameras.json", "scenarios/tracking_sides.json"][file];
        let mut v: Value = serde_json::from_str(&std::fs::read_to_string(name).unwrap()).unwrap();
        let mut dup = None;
        for (pick, kind, choice) in ops {
            mutate(&mut v, pick, kind, choice, &mut dup);
        }
        let t = text(&v, &dup);
        match Scenario::from_json(&t) {
            Err(e) => prop_assert!(names_a_place(&e), "{e} for {t}"),
            Ok(s) => match Engine::new(&s, BackendChoice::Cpu).and_then(|engine| engine.plan(Search::Greedy)) {
                Err(e) => prop_assert!(names_a_place(&e), "{e} for {t}"),
                Ok(plan) => prop_assert!(plan.scores.score.is_finite(), "non-finite score for {t}"),
            },
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 4000, failure_persistence: None, ..ProptestConfig::default() })]

    /// Tactile: the mutated box scenario (and its model, inline) through
    /// parsing and one greedy trial of one contact.
    #[test]
    fn mutated_tactile_scenarios_never_panic(ops in mutations()) {
        let mut v: Value = serde_json::from_str(&std::fs::read_to_string("scenarios/tactile_box.json").unwrap()).unwrap();
        let model: Value = serde_json::from_str(&std::fs::read_to_string("scenarios/models/box.json").unwrap()).unwrap();
        v["model"] = model;
        let mut dup = None;
        for (pick, kind, choice) in ops {
            mutate(&mut v, pick, kind, choice, &mut dup);
        }
        let t = text(&v, &dup);
        match Setup::from_parts(&t, "{}") {
            Err(e) => prop_assert!(names_a_place(&e), "{e} for {t}"),
            Ok(setup) => {
                let settings = TrialSettings { contacts: 1, strategies: vec![Selection::Greedy], trials: 1, seed: 1 };
                match run_trial(&setup, &settings, 0, &Cpu::default()) {
                    Err(e) => prop_assert!(names_a_place(&e), "{e} for {t}"),
                    Ok(TrialOutcome::Skipped { reason, .. }) => prop_assert!(reason.contains(':'), "{reason} for {t}"),
                    Ok(TrialOutcome::Done(records)) => {
                        for r in records {
                            prop_assert!(r.ln_det_info.is_finite() && r.position_error.is_finite(), "{r:?} for {t}");
                        }
                    }
                }
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 10, failure_persistence: None, ..ProptestConfig::default() })]

    /// The input classes of the third reliability round: sensor counts in
    /// the thousands, velocity noise up to 10 and search targets, mutated,
    /// through a greedy plan, an anytime exact plan and a few closed-loop
    /// steps. No panic, no hang, every error named.
    #[test]
    fn many_sensors_fast_objects_and_search_targets_never_panic(
        sensors in 1000usize..2500, noise in 0.0f64..10.0, pitches in 0u32..2, ops in mutations()
    ) {
        let mut v: Value = serde_json::from_str(&std::fs::read_to_string("scenarios/paper_tracking.json").unwrap()).unwrap();
        let arms = v["sensors"].as_array().unwrap().clone();
        v["sensors"] = Value::Array((0..sensors).map(|j| arms[j % arms.len()].clone()).collect());
        v["motion"]["velocity_noise"] = json!(noise);
        v["candidates"]["max_pitches"] = json!(pitches);
        v["search"] = json!([{"points": [[0.5, 0.5, 0.5], [0.2, 0.8, 0.3]]}]);
        let mut dup = None;
        for (pick, kind, choice) in ops {
            mutate(&mut v, pick, kind, choice, &mut dup);
        }
        let t = text(&v, &dup);
        let Ok(s) = Scenario::from_json(&t).map_err(|e| assert!(names_a_place(&e), "{e}")) else { return Ok(()) };
        let engine = match Engine::new(&s, BackendChoice::Cpu) {
            Ok(engine) => engine,
            Err(e) => { prop_assert!(names_a_place(&e), "{e}"); return Ok(()) }
        };
        for (search, until) in [(Search::Greedy, None), (Search::Exact, Some(0.05))] {
            let deadline = until.map_or(activesense::tracking::search::Deadline::NONE, |d| activesense::tracking::search::Deadline::after(d).unwrap());
            match engine.plan_until(search, 1, deadline, &activesense::progress::NoProgress) {
                Err(e) => prop_assert!(names_a_place(&e), "{e}"),
                Ok(plan) => prop_assert!(plan.scores.score.is_finite() && plan.upper_bound >= plan.scores.score),
            }
        }
        let settings = activesense::tracking::simulate::Settings { steps: 3, ..Default::default() };
        if let Err(e) = activesense::tracking::simulate::run(
            &s, activesense::tracking::simulate::Policy::Greedy, 0, 1, &settings, &Cpu::default(), &activesense::progress::NoProgress,
        ) {
            prop_assert!(names_a_place(&e), "{e}");
        }
    }
}
