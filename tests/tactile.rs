//! The visual–tactile application (paper Section V): contact selection on
//! the `cpu` backend against the faer reference on random problems drawn
//! fresh every run, selection properties, the shipped scenarios' targets,
//! and bad input.

mod common;

use activesense::backend::{cpu::Cpu, reference::Reference};
use activesense::fusion::scenario::TactileScenario;
use activesense::fusion::select::{Strategy, SubsetScorer, binomial, ln_det_reference, select};
use activesense::fusion::trial::{TrialSettings, run_trial, summarise};
use common::random_contact_problem;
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
        let (s, model) = TactileScenario::load(format!("scenarios/tactile_{name}.json")).unwrap();
        let settings = TrialSettings { contacts: 2, strategies: Strategy::ALL.to_vec(), trials: 200, seed: 1 };
        let records: Vec<_> =
            (0..settings.trials).flat_map(|t| run_trial(&s, &model, &settings, t, &Cpu::default()).unwrap()).collect();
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
