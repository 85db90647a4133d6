//! The visual–tactile application (paper Section V): contact selection on
//! the `cpu` backend against the faer reference on random problems drawn
//! fresh every run, selection properties, the shipped scenarios' targets,
//! and bad input.

use crate::common;
use crate::common::random_contact_problem;
use activesense::backend::{cpu::Cpu, reference::Reference};
use activesense::scenario::tactile::TactileScenario;
use activesense::tactile::Setup;
use activesense::tactile::problem::{binomial, ln_det_reference};
use activesense::tactile::scorer::SubsetScorer;
use activesense::tactile::select::{Strategy, select};
use activesense::tactile::trial::{TrialSettings, run_trial, summarise};
use rand_chacha::ChaCha8Rng;
use rand_core::SeedableRng;

#[test]
fn cpu_subsets_match_the_reference_on_random_problems() {
    let seed = common::fresh_seed("cpu_subsets_match_the_reference_on_random_problems");
    for t in 0..12u64 {
        let p = random_contact_problem(seed.wrapping_add(t), 6 + (t as usize % 9), 5);
        for k in 1..=3.min(p.len()) {
            for base in [vec![], vec![p.len() - 1]] {
                if k + base.len() > p.len() {
                    continue;
                }
                let (want, n_ref) = Reference.best_subset(&p, &base, k).unwrap();
                let (got, n_cpu) = Cpu::default().best_subset(&p, &base, k).unwrap();
                assert_eq!(n_ref, n_cpu);
                assert_eq!(n_cpu, binomial(p.len() - base.len(), k));
                let with = |s: &[usize]| ln_det_reference(&p, &[base.clone(), s.to_vec()].concat());
                let (w, g) = (with(&want), with(&got));
                assert!(
                    (w - g).abs() <= 1e-9 * w.abs().max(1.0),
                    "problem {t}, k {k}, base {base:?}: cpu {got:?} ({g}) vs reference {want:?} ({w})"
                );
            }
        }
    }
}

#[test]
fn exhaustive_is_never_below_greedy_and_greedy_picks_are_stagewise_best() {
    let seed = common::fresh_seed("exhaustive_is_never_below_greedy");
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    for t in 0..10u64 {
        let p = random_contact_problem(seed.wrapping_add(t), 12, 6);
        for k in 1..=3 {
            let g = select(Strategy::Greedy, &Cpu::default(), &p, k, &mut rng).unwrap();
            let e = select(Strategy::Exhaustive, &Cpu::default(), &p, k, &mut rng).unwrap();
            assert!(
                e.ln_det >= g.ln_det - 1e-9 * g.ln_det.abs(),
                "k {k}: exhaustive {} < greedy {}",
                e.ln_det,
                g.ln_det
            );
            // Each greedy pick beats every other free site at its stage.
            for stage in 0..k {
                let chosen = &g.sites[..stage];
                let best = ln_det_reference(&p, &g.sites[..=stage]);
                for s in (0..p.len()).filter(|s| !chosen.contains(s)) {
                    let v = ln_det_reference(&p, &[chosen, &[s]].concat());
                    assert!(v <= best + 1e-9 * best.abs(), "stage {stage}: site {s} ({v}) beats the pick ({best})");
                }
            }
        }
    }
}

#[test]
fn greedy_contacts_beat_random_ones_on_the_shipped_models() {
    for name in ["box", "tetrahedron", "bracket"] {
        let setup = Setup::load(format!("scenarios/tactile_{name}.json")).unwrap();
        let settings = TrialSettings { contacts: 2, strategies: Strategy::ALL.to_vec(), trials: 200, seed: 1 };
        let records: Vec<_> = (0..settings.trials)
            .flat_map(|t| run_trial(&setup, &settings, t, &Cpu::default()).unwrap().records().unwrap())
            .collect();
        let of = |n: &str| summarise(&records.iter().filter(|r| r.strategy == n).collect::<Vec<_>>());
        let (greedy, random, exhaustive) = (of("greedy"), of("random"), of("exhaustive"));
        assert!(
            greedy.rotation_error_deg_mean <= 0.7 * random.rotation_error_deg_mean,
            "{name}: greedy {} vs random {}",
            greedy.rotation_error_deg_mean,
            random.rotation_error_deg_mean
        );
        // Per trial, exhaustive's predicted information is at least greedy's.
        for t in 0..settings.trials {
            let at = |n: &str| records.iter().find(|r| r.trial == t && r.strategy == n).unwrap().predicted_ln_det;
            assert!(at("exhaustive") >= at("greedy") - 1e-9, "{name} trial {t}");
        }
        assert!(exhaustive.predicted_ln_det_mean >= greedy.predicted_ln_det_mean);
        // Contacts help: both beat the camera alone.
        assert!(greedy.rotation_error_deg_mean < of("camera").rotation_error_deg_mean);
    }
}

#[test]
fn bad_tactile_input_names_the_field() {
    let dir = std::env::temp_dir().join(format!("activesense-tactile-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("models")).unwrap();
    std::fs::copy("scenarios/models/box.json", dir.join("models/box.json")).unwrap();
    let good = std::fs::read_to_string("scenarios/tactile_box.json").unwrap();
    let cases = [
        ("\"points\": [0, 1, 2, 3, 4, 5, 6, 7]", "\"points\": [0, 99]", "camera.points[1]"),
        ("\"focal_length\": 1.0", "\"focal_length\": -1.0", "camera.focal_length"),
        ("[0.0004, 0.0, 0.0, 0.0, 0.0, 0.0]", "[0.0004, 0.0, 0.0, 0.0, 0.0, 5.0]", "prior.covariance"),
        ("\"edge_min_cos\": 0.1", "\"edge_min_cos\": 0.0", "sites.edge_min_cos"),
        ("\"seed\": 1", "\"seed\": 1, \"colour\": 2", "sites"),
        ("\"truth\": [0.02", "\"truth\": [NaN", "truth[0]"),
        ("\"models/box.json\"", "\"models/missing.json\"", "missing.json"),
    ];
    for (from, to, field) in cases {
        assert!(good.contains(from), "{from}");
        let path = dir.join("s.json");
        std::fs::write(&path, good.replacen(from, to, 1)).unwrap();
        let e = TactileScenario::load(&path).unwrap_err().to_string();
        assert!(e.contains(field), "{to}: {e}");
    }
    let model = std::fs::read_to_string("scenarios/models/box.json").unwrap();
    std::fs::write(dir.join("models/box.json"), model.replacen("[0, 1]", "[0, 42]", 1)).unwrap();
    std::fs::write(dir.join("s.json"), &good).unwrap();
    let e = TactileScenario::load(dir.join("s.json")).unwrap_err().to_string();
    assert!(e.contains("model.edges[0]"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

/// Edge validity is decided again at each trial's camera estimate (SPEC 2),
/// so a trial can have fewer valid sites than the prior mean. The box seen
/// with the prior yaw at π keeps 4 of its 12 edges valid at the mean, and
/// many trials' estimates lose some: asking for every site makes those
/// trials use all they have, and with the vertices off some trials have no
/// site at all and are skipped, with the trial and the reason reported. The
/// run goes on either way, its records streamed to the sink in trial order.
#[test]
fn trials_with_fewer_valid_sites_are_handled_per_trial() {
    use activesense::progress::NoProgress;
    use activesense::tactile::sites::candidate_sites;
    use activesense::tactile::trial::{TrialOutcome, run_trials};
    let (mut s, model) = TactileScenario::load("scenarios/tactile_box.json").unwrap();
    s.prior.mean[5] = std::f64::consts::PI;
    for vertices in [true, false] {
        s.sites.vertices = vertices;
        let n = candidate_sites(&s, &model, &s.prior.mean).0.len();
        let setup = Setup::new(s.clone(), model.clone()).unwrap();
        assert_eq!(setup.sites.len(), n);
        let settings = TrialSettings { contacts: n, strategies: Strategy::ALL.to_vec(), trials: 40, seed: 1 };
        let mut seen = Vec::new();
        let report = run_trials(&setup, &settings, &Cpu::default(), &NoProgress, &mut |records| {
            for r in records {
                assert!(r.contacts <= n && (r.strategy == "camera" || r.sites.len() == r.contacts), "{r:?}");
            }
            seen.push(records[0].trial);
            Ok(())
        })
        .unwrap();
        assert!(seen.windows(2).all(|w| w[0] < w[1]), "records in trial order: {seen:?}");
        assert_eq!(seen.len() + report.skipped.len(), 40);
        for (t, why) in &report.skipped {
            assert!(why.contains("no edge or point is a valid contact site"), "trial {t}: {why}");
            assert!(matches!(
                run_trial(&setup, &settings, *t, &Cpu::default()).unwrap(),
                TrialOutcome::Skipped { trial, .. } if trial == *t
            ));
        }
        if vertices {
            assert!(report.skipped.is_empty(), "vertices are always valid sites");
            assert!(report.fewer_contacts > 0, "no trial lost a site: the test no longer tests this");
        } else {
            assert!(!report.skipped.is_empty(), "no trial was left without a site: the test no longer tests this");
        }
        let summary = report.summary("greedy").unwrap();
        assert!(summary.rotation_error_deg_mean.is_finite());
    }
}

/// A run keeps four numbers per record for its summary and plots and
/// refuses up front when they would pass the limit, naming `trials`.
#[test]
fn too_many_trials_are_refused_up_front() {
    use activesense::progress::NoProgress;
    use activesense::tactile::trial::run_trials;
    let setup = Setup::load("scenarios/tactile_box.json").unwrap();
    let settings = TrialSettings { contacts: 1, strategies: Strategy::ALL.to_vec(), trials: 1_000_000_000, seed: 1 };
    let e = run_trials(&setup, &settings, &Cpu::default(), &NoProgress, &mut |_| Ok(())).unwrap_err().to_string();
    assert!(e.starts_with("trials:") && e.contains("GiB"), "{e}");
}

/// Progress inside a selection: each backend advances by exactly the subsets
/// it scores, C(n, k) exhaustive and the stage sums greedy, so a bar over a
/// long exhaustive selection moves and ends full.
#[test]
fn selections_report_progress_by_subsets_scored() {
    use activesense::tactile::select::{select_with, subsets_scored};
    let seed = common::fresh_seed("selections_report_progress_by_subsets_scored");
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for t in 0..4u64 {
        let p = random_contact_problem(seed.wrapping_add(t), 9 + t as usize, 6);
        for k in 1..=3 {
            for scorer in [&Cpu::default() as &dyn SubsetScorer, &Reference] {
                for base in [vec![], vec![2]] {
                    let c = common::Counter::default();
                    let (_, count) = scorer.best_subset_with(&p, &base, k, &c).unwrap();
                    assert_eq!(count, binomial(p.len() - base.len(), k));
                    assert_eq!(c.0.into_inner(), count, "{} k {k} base {base:?}", scorer.name());
                }
                for strategy in Strategy::ALL {
                    let c = common::Counter::default();
                    let s = select_with(strategy, scorer, &p, k, &mut rng, &c).unwrap();
                    assert_eq!(c.0.into_inner(), s.evaluated, "{strategy:?}");
                    assert_eq!(s.evaluated, subsets_scored(strategy, p.len(), k), "{strategy:?}");
                }
            }
        }
    }
}

/// The representable range of a tactile scenario (README, "Representable
/// range"): variances in [1e-100, 1e100], focal length in [1e-6, 1e6], and
/// no characteristic point or site more than 1e12 times (whitened) as
/// informative as the prior. Inside it a trial runs on every backend with
/// finite results; outside it the scenario is rejected naming the field.
#[test]
fn extreme_tactile_inputs_run_inside_the_range_and_are_named_outside_it() {
    use activesense::tactile::trial::TrialOutcome;
    type Edit = fn(&mut activesense::scenario::tactile::TactileScenario);
    let inside: [(&str, Edit); 6] = [
        ("a prior 1e-90 times as wide", |s| s.prior.covariance.iter_mut().flatten().for_each(|x| *x *= 1e-90)),
        ("noises 1e90 times as large", |s| {
            s.camera.noise.iter_mut().flatten().for_each(|x| *x *= 1e90);
            s.tactile.point_noise.iter_mut().flatten().for_each(|x| *x *= 1e90);
            s.tactile.edge_noise.iter_mut().flatten().for_each(|x| *x *= 1e90);
        }),
        ("tactile noises 1e-4 times as large", |s| {
            s.tactile.point_noise.iter_mut().flatten().for_each(|x| *x *= 1e-4);
            s.tactile.edge_noise.iter_mut().flatten().for_each(|x| *x *= 1e-4);
        }),
        ("a focal length of 1e3", |s| s.camera.focal_length = 1e3),
        ("a focal length of 1e-5", |s| s.camera.focal_length = 1e-5),
        ("everything 1e3 times as wide", |s| {
            s.prior.covariance.iter_mut().flatten().for_each(|x| *x *= 1e3);
            s.camera.noise.iter_mut().flatten().for_each(|x| *x *= 1e3);
            s.tactile.point_noise.iter_mut().flatten().for_each(|x| *x *= 1e3);
            s.tactile.edge_noise.iter_mut().flatten().for_each(|x| *x *= 1e3);
        }),
    ];
    let outside: [(&str, Edit, &str); 7] = [
        ("an angle's prior variance of 1e3", |s| s.prior.covariance[5][5] = 1e3, "prior.covariance[5][5]"),
        (
            "tactile noises of 1e-300 I",
            |s| s.tactile.point_noise = [[1e-300, 0.0, 0.0], [0.0, 1e-300, 0.0], [0.0, 0.0, 1e-300]],
            "tactile.point_noise[0][0]",
        ),
        ("a camera noise of 1e-300 I", |s| s.camera.noise = [[1e-300, 0.0], [0.0, 1e-300]], "camera.noise[0][0]"),
        (
            "a prior covariance of 1e300 I",
            |s| s.prior.covariance.iter_mut().flatten().for_each(|x| *x *= 1e300 / 4e-4),
            "prior.covariance[0][0]",
        ),
        ("a focal length of 1e308", |s| s.camera.focal_length = 1e308, "camera.focal_length"),
        (
            "tactile noises of 1e-30 I",
            |s| s.tactile.point_noise = [[1e-30, 0.0, 0.0], [0.0, 1e-30, 0.0], [0.0, 0.0, 1e-30]],
            "tactile.point_noise",
        ),
        ("a camera noise of 1e-30 I", |s| s.camera.noise = [[1e-30, 0.0], [0.0, 1e-30]], "camera.noise"),
    ];
    for name in ["box", "bracket"] {
        let (base, model) = TactileScenario::load(format!("scenarios/tactile_{name}.json")).unwrap();
        for (what, edit) in inside {
            let mut s = base.clone();
            edit(&mut s);
            let setup = Setup::new(s, model.clone()).unwrap_or_else(|e| panic!("{name}, {what}: rejected: {e}"));
            let settings = TrialSettings { contacts: 2, strategies: Strategy::ALL.to_vec(), trials: 3, seed: 1 };
            for scorer in [&Cpu::default() as &dyn SubsetScorer, &Reference] {
                for t in 0..settings.trials {
                    match run_trial(&setup, &settings, t, scorer).unwrap() {
                        TrialOutcome::Done(records) => {
                            for r in records {
                                assert!(
                                    r.ln_det_info.is_finite()
                                        && r.position_error.is_finite()
                                        && r.rotation_error_deg.is_finite(),
                                    "{name}, {what}, {}: {r:?}",
                                    scorer.name()
                                );
                            }
                        }
                        TrialOutcome::Skipped { reason, .. } => panic!("{name}, {what}, trial {t}: skipped: {reason}"),
                    }
                }
            }
        }
        for (what, edit, field) in outside {
            let mut s = base.clone();
            edit(&mut s);
            let e = Setup::new(s, model.clone()).expect_err(what).to_string();
            assert!(e.starts_with(field), "{name}, {what}: {e}");
        }
    }
}

/// Model faces are planar convex polygons of non-zero area (surface samples
/// fan them into triangles); anything else is an error naming the face.
#[test]
fn bad_faces_are_errors_naming_the_face() {
    use activesense::scenario::tactile::ObjectModel;
    let square = "[0,0,0],[1,0,0],[1,1,0],[0,1,0],[0.5,0.5,0.3],[2,2,0],[0.8,0.5,0]";
    let model = |faces: &str| format!(r#"{{"name":"t","vertices":[{square}],"edges":[],"faces":[{faces}]}}"#);
    ObjectModel::from_json(&model("[0,1,2,3],[3,2,1,0],[0,1,2]")).unwrap();
    for (faces, why) in [
        ("[0,1,2,3],[0,1,4,3]", "is not planar"),
        ("[0,1,6,2,3]", "is not convex"),
        ("[0,2,1,3]", "is not convex"),
        ("[0,2,5]", "zero area"),
        ("[0,1,0]", "repeats vertex 0"),
    ] {
        let e = ObjectModel::from_json(&model(faces)).unwrap_err().to_string();
        assert!(e.contains("faces[") && e.contains(why), "{faces}: {e}");
    }
}
