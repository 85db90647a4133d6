//! The `activesense` program end to end.

use std::process::Command;

/// Runs the `activesense` program with `args`.
pub(crate) fn activesense(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_activesense")).args(args).output().expect("runs")
}

/// The score overrides of `plan` and `simulate` (SPEC 1.7–1.8), and the
/// lost tracks by cause in `simulate --json`.
#[test]
fn score_overrides_and_track_losses() {
    let out = activesense(&[
        "plan",
        "scenarios/tracking_three_objects.json",
        "--form",
        "constrained",
        "--detection",
        "bearing",
        "--backend",
        "cpu",
        "--json",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["score"], v["ln_e_all"]);
    assert!(v["unsafe_sensors"].is_array());
    let out = activesense(&["plan", "scenarios/tracking_sides.json", "--backend", "cpu"]);
    let table = String::from_utf8_lossy(&out.stdout);
    assert!(table.contains("where every D_j ≥ d_safe = 2.5") && table.contains("allowed "), "{table}");
    let out = activesense(&["plan", "scenarios/paper_tracking.json", "--d-safe=-1"]);
    assert!(!out.status.success());
    assert_eq!(String::from_utf8_lossy(&out.stderr).trim(), "error: score.d_safe: must be positive, got -1");
    let dir = std::env::temp_dir().join(format!("activesense-cli-losses-{}", std::process::id()));
    let out = activesense(&[
        "simulate",
        "scenarios/tracking_corner.json",
        "--runs",
        "2",
        "--steps",
        "60",
        "--backend",
        "cpu",
        "--policy",
        "greedy",
        "--json",
        "--quiet",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let g = &v["policies"]["greedy"];
    let causes = g["track_losses"].as_object().unwrap();
    let total: u64 = causes.values().map(|c| c.as_u64().unwrap()).sum();
    assert_eq!(total, g["lost_tracks"].as_u64().unwrap());
    assert_eq!(g["lost"].as_array().unwrap().len() as u64, total);
    for l in g["lost"].as_array().unwrap() {
        assert!(l["step"].as_u64().unwrap() <= 60 && l["object"].as_u64().unwrap() < 2);
        assert!(causes.contains_key(l["cause"].as_str().unwrap()));
    }
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn plan_json_follows_the_contract() {
    let out = activesense(&["plan", "scenarios/paper_tracking.json", "--search", "exhaustive", "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let obj = v.as_object().unwrap();
    let mut keys: Vec<&str> = obj.keys().map(|k| k.as_str()).collect();
    keys.sort();
    assert_eq!(
        keys,
        [
            "backend",
            "e_assoc",
            "evaluated",
            "gap",
            "ln_e_all",
            "optimal",
            "placement",
            "score",
            "scored",
            "search",
            "seconds",
            "unsafe_sensors",
            "upper_bound"
        ]
    );
    assert_eq!(v["unsafe_sensors"], serde_json::json!([]));
    // Exhaustive search proves its placement optimal: the bound is its score.
    assert_eq!(v["upper_bound"], v["score"]);
    assert_eq!((v["gap"].as_f64(), v["optimal"].as_bool()), (Some(0.0), Some(true)));
    assert_eq!(v["search"], "exhaustive");
    assert_eq!(v["backend"], "cpu");
    assert_eq!(v["evaluated"], 729 * 729);
    // The cpu's block and prefix bounds leave most placements unscored.
    let scored = v["scored"].as_u64().unwrap();
    assert!(0 < scored && scored < 729 * 729 / 2, "{scored} scored");
    let placement = v["placement"].as_array().unwrap();
    assert_eq!(placement.len(), 2);
    for (j, p) in placement.iter().enumerate() {
        assert_eq!(p["sensor"], j);
        assert!(p["candidate"].as_u64().unwrap() < 729);
        assert_eq!(p["joints"].as_array().unwrap().len(), 3);
    }
    // The printed scores are those of the printed placement.
    let s = activesense::Scenario::load("scenarios/paper_tracking.json").unwrap();
    let problem = activesense::Problem::new(&s).unwrap();
    let c: Vec<u32> = placement.iter().map(|p| p["candidate"].as_u64().unwrap() as u32).collect();
    let r = activesense::backend::reference::Reference::score(&problem, &c).unwrap();
    let tol = 1e-9 * r.score.abs();
    assert!((v["score"].as_f64().unwrap() - r.score).abs() <= tol);
    assert!((v["ln_e_all"].as_f64().unwrap() - r.ln_e_all).abs() <= 1e-9 * r.ln_e_all.abs());
    assert!((v["e_assoc"].as_f64().unwrap() - r.e_assoc).abs() <= 1e-12 * r.e_assoc.abs());
}

#[test]
fn plan_table_and_top_k() {
    let out = activesense(&["plan", "scenarios/three_cameras.json", "--search", "greedy", "--top", "3"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("search     greedy on cpu"), "{text}");
    assert!(text.lines().filter(|l| l.starts_with("2 ") || l.starts_with("3 ")).count() >= 2, "{text}");
    let out = activesense(&["plan", "scenarios/paper_tracking.json", "--backend", "reference", "--top", "2", "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["backend"], "reference");
    assert_eq!(v["top"].as_array().unwrap().len(), 2);
}

#[test]
fn errors_go_to_stderr_with_failure_status() {
    let dir = std::env::temp_dir().join(format!("activesense-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.json");
    let text = std::fs::read_to_string("scenarios/paper_tracking.json").unwrap().replacen(
        "\"c1\": 0.005",
        "\"c1\": -0.005",
        1,
    );
    std::fs::write(&bad, text).unwrap();
    let out = activesense(&["plan", bad.to_str().unwrap(), "--json"]);
    assert!(!out.status.success());
    assert!(out.stdout.is_empty());
    assert_eq!(
        String::from_utf8_lossy(&out.stderr).trim(),
        "error: sensors[0].camera.c1: must be positive, got -0.005"
    );
    let out = activesense(&["plan", "scenarios/paper_tracking.json", "--search", "sideways"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("invalid value 'sideways'"));
}

/// `activesense simulate` on the paper scenario: all policies, 2 runs of 12 steps.
fn simulate(out: &std::path::Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec!["simulate", "scenarios/paper_tracking.json", "--policy", "all", "--steps", "12", "--runs", "2"];
    args.extend(["--seed", "5", "--backend", "cpu", "--out", out.to_str().unwrap()]);
    args.extend(extra);
    activesense(&args)
}

#[test]
fn simulate_writes_csv_figures_and_json() {
    let dir = std::env::temp_dir().join(format!("activesense-sim-{}", std::process::id()));
    let out = simulate(&dir, &["--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!((v["steps"].as_u64(), v["runs"].as_u64(), v["seed"].as_u64()), (Some(12), Some(2), Some(5)));
    for p in ["fixed", "random", "greedy", "exhaustive"] {
        for k in ["mean_d", "median_d", "association_errors", "lost_tracks"] {
            assert!(v["policies"][p][k].is_number(), "{p}.{k}");
        }
    }
    let csv = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    // Header plus 4 policies × 2 runs × 13 rows (steps 0..=12).
    assert_eq!(csv.lines().count(), 1 + 4 * 2 * 13);
    assert!(csv.starts_with("run,policy,step,true_x0,true_y0,est_x0,est_y0"));
    for f in ["fig2.png", "scene.png"] {
        let bytes = std::fs::read(dir.join(f)).unwrap();
        assert_eq!(&bytes[1..4], b"PNG", "{f}");
    }
    // The streamed CSV (rows written per run as they are produced, joined
    // in run order) and the summary are those of the in-memory library runs.
    {
        use activesense::tracking::simulate::{Policy, Settings, run, summarise, to_csv};
        let s = activesense::Scenario::load("scenarios/paper_tracking.json").unwrap();
        let settings = Settings { steps: 12, ..Settings::default() };
        let cpu = activesense::backend::cpu::Cpu::default();
        let runs: Vec<_> = Policy::ALL
            .iter()
            .flat_map(|&p| (0..2).map(move |r| (p, r)))
            .map(|(p, r)| run(&s, p, r, 5, &settings, &cpu, &activesense::progress::NoProgress).unwrap())
            .collect();
        assert_eq!(to_csv(&runs, s.objects.len(), s.sensors.len()), csv, "streamed CSV differs from the library's");
        for p in Policy::ALL {
            let traces: Vec<_> = runs.iter().filter(|r| r.policy == p).map(|r| r.trace(&settings)).collect();
            let want = summarise(&traces.iter().collect::<Vec<_>>());
            assert_eq!(v["policies"][p.name()]["mean_d"].as_f64(), Some(want.mean_d), "{p:?}");
            assert_eq!(v["policies"][p.name()]["lost_tracks"].as_u64(), Some(want.lost_tracks as u64), "{p:?}");
        }
    }
    // No working files are left behind.
    let hidden: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().starts_with('.'))
        .collect();
    assert!(hidden.is_empty(), "{hidden:?}");
    // Same seed, same CSV.
    let again = dir.join("again");
    assert!(simulate(&again, &["--quiet"]).status.success());
    assert_eq!(std::fs::read_to_string(again.join("trajectory.csv")).unwrap(), csv);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn exact_and_refine_plans_match_exhaustive_on_the_paper_scenario() {
    let run = |search: &str| {
        let out =
            activesense(&["plan", "scenarios/paper_tracking.json", "--search", search, "--json", "--backend", "cpu"]);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        serde_json::from_slice::<serde_json::Value>(&out.stdout).unwrap()
    };
    let (brute, exact, refine) = (run("exhaustive"), run("exact"), run("refine"));
    assert_eq!(exact["placement"], brute["placement"]);
    assert_eq!(exact["score"], brute["score"]);
    assert!(refine["score"].as_f64().unwrap() <= brute["score"].as_f64().unwrap());
    assert_eq!(refine["search"], "refine");
}

/// `plan --deadline` (anytime exact and refine), the `exact` policy of
/// `simulate` with `--deadline-per-step`, and `simulate --association`.
#[test]
fn deadlines_on_plan_and_simulate() {
    let plan = |extra: &[&str]| {
        let mut args = vec!["plan", "scenarios/three_cameras.json", "--backend", "cpu"];
        args.extend_from_slice(extra);
        activesense(&args)
    };
    let out = plan(&["--search", "exact", "--deadline", "0.01", "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let (score, bound, gap) =
        (v["score"].as_f64().unwrap(), v["upper_bound"].as_f64().unwrap(), v["gap"].as_f64().unwrap());
    assert!(bound >= score && (gap - (bound - score) / bound.abs()).abs() < 1e-12, "{v}");
    // How well the deadline is kept is timed by the benchmarks (benches/), not here.
    assert!(v["seconds"].as_f64().is_some_and(|t| t.is_finite() && t >= 0.0), "{v}");
    let table = String::from_utf8_lossy(&plan(&["--search", "exact"]).stdout).into_owned();
    assert!(table.contains("(optimal: no placement scores more)"), "{table}");
    let table = String::from_utf8_lossy(&plan(&["--search", "refine", "--deadline", "5"]).stdout).into_owned();
    assert!(table.contains("gap "), "{table}");
    let out = plan(&["--search", "greedy", "--deadline", "1"]);
    assert_eq!(
        String::from_utf8_lossy(&out.stderr).trim(),
        "error: deadline: applies to refine and exact search, not greedy"
    );
    let dir = std::env::temp_dir().join(format!("activesense-cli-deadline-{}", std::process::id()));
    let d = dir.to_str().unwrap();
    let sim = |extra: &[&str]| {
        let mut args = vec![
            "simulate",
            "scenarios/paper_tracking.json",
            "--steps",
            "5",
            "--out",
            d,
            "--quiet",
            "--backend",
            "cpu",
        ];
        args.extend_from_slice(extra);
        activesense(&args)
    };
    let out = sim(&["--policy", "exact", "--deadline-per-step", "0.01", "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(v.to_string().contains("\"exact\""), "{v}");
    let out = sim(&["--policy", "greedy", "--deadline-per-step", "0.01"]);
    assert_eq!(
        String::from_utf8_lossy(&out.stderr).trim(),
        "error: deadline-per-step: applies to the exact policy only"
    );
    let out = sim(&["--policy", "exact", "--deadline-per-step=-2"]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("deadline-per-step"));
    // The tracker's association rule.
    let out = sim(&["--policy", "greedy", "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["association"], "jpda", "{v}");
    for rule in ["global", "nearest", "truth"] {
        let out = sim(&["--policy", "greedy", "--association", rule, "--json"]);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(v["association"], rule, "{v}");
    }
    let out = sim(&["--policy", "greedy", "--association", "hungarian"]);
    assert_eq!(
        String::from_utf8_lossy(&out.stderr).trim(),
        "error: association: unknown rule \"hungarian\"; expected jpda, global, nearest or truth"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn greedy_gap_study_writes_csv_png_and_json() {
    let dir = std::env::temp_dir().join(format!("activesense-gap-{}", std::process::id()));
    let out = activesense(&[
        "study",
        "greedy-gap",
        "--scenarios",
        "4",
        "--sensors",
        "3",
        "--max-pitches",
        "1",
        "--seed",
        "3",
        "--json",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["scenarios"], 4);
    let ratio = v["greedy_ratio"]["mean"].as_f64().unwrap();
    assert!(ratio > 0.0 && ratio <= 1.0 + 1e-12, "greedy ratio {ratio}");
    assert!(v["refine_ratio"]["mean"].as_f64().unwrap() >= ratio - 1e-12);
    assert!(v["bound_ratio"]["min"].as_f64().unwrap() >= 1.0 - 1e-12);
    let csv = std::fs::read_to_string(dir.join("greedy_gap.csv")).unwrap();
    assert_eq!(csv.lines().count(), 5);
    let png = std::fs::read(dir.join("greedy_gap.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn tactile_json_and_outputs() {
    let dir = std::env::temp_dir().join(format!("activesense-tactile-cli-{}", std::process::id()));
    let out = activesense(&[
        "tactile",
        "scenarios/tactile_bracket.json",
        "--contacts",
        "2",
        "--trials",
        "20",
        "--seed",
        "4",
        "--backend",
        "cpu",
        "--json",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["trials"], 20);
    assert_eq!(v["contacts"], 2);
    for s in ["greedy", "exhaustive", "random"] {
        for key in ["position_error_mean", "rotation_error_deg_mean", "ln_det_info_mean"] {
            assert!(v["strategies"][s][key].as_f64().unwrap().is_finite(), "{s}.{key}");
        }
    }
    let csv = std::fs::read_to_string(dir.join("trials.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 20 * 4, "header + camera and 3 strategies per trial");
    // The streamed CSV is the library's records of the same trials, in order.
    {
        use activesense::tactile::trial::{TrialSettings, run_trial, to_csv};
        let setup = activesense::tactile::Setup::load("scenarios/tactile_bracket.json").unwrap();
        let all = activesense::tactile::select::Strategy::ALL.to_vec();
        let settings = TrialSettings { contacts: 2, strategies: all, trials: 20, seed: 4 };
        let cpu = activesense::backend::cpu::Cpu::default();
        let records: Vec<_> =
            (0..20).flat_map(|t| run_trial(&setup, &settings, t, &cpu).unwrap().records().unwrap()).collect();
        assert_eq!(to_csv(&records), csv, "streamed CSV differs from the library's");
        assert_eq!(v["trials_run"], 20);
        assert_eq!(v["trials_skipped"].as_array().map(|a| a.len()), Some(0));
    }
    for png in ["rotation_errors.png", "position_errors.png"] {
        assert_eq!(&std::fs::read(dir.join(png)).unwrap()[1..4], b"PNG");
    }
    std::fs::remove_dir_all(&dir).ok();
    // Bad requests are errors naming the field.
    let bad = activesense(&["tactile", "scenarios/tactile_box.json", "--contacts", "99", "--backend", "cpu"]);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("contacts"));
    let bad = activesense(&["tactile", "scenarios/tactile_box.json", "--strategy", "best", "--backend", "cpu"]);
    assert!(String::from_utf8_lossy(&bad.stderr).contains("strategy"));
}

/// Outputs land all together or not at all: an `--out` that is a file is an
/// error naming it, and a later output that cannot be written (a directory
/// where `fig2.png` should go) fails the run before any file is replaced or
/// added; no temporary file is left behind. The same for `study --out`.
#[test]
fn outputs_are_written_all_or_nothing() {
    let dir = std::env::temp_dir().join(format!("activesense-cli-atomic-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("fig2.png")).unwrap();
    std::fs::write(dir.join("trajectory.csv"), "old").unwrap();
    let out = simulate(&dir, &["--quiet"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("fig2.png") && err.contains("is a directory"), "{err}");
    assert_eq!(std::fs::read_to_string(dir.join("trajectory.csv")).unwrap(), "old");
    let names: Vec<String> =
        std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
    assert_eq!(names.len(), 2, "{names:?}");

    let file = dir.join("trajectory.csv");
    let out = simulate(&file, &["--quiet"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("trajectory.csv") && err.contains("not a directory"), "{err}");
    let out = activesense(&["study", "greedy-gap", "--scenarios", "1", "--out", file.to_str().unwrap(), "--quiet"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("not a directory"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A simulation whose kept per-step values would pass the memory limit is
/// refused up front, naming `steps` and the size, and writes nothing.
#[test]
fn a_simulation_too_long_to_keep_is_refused_up_front() {
    let dir = std::env::temp_dir().join(format!("activesense-sim-long-{}", std::process::id()));
    let out = activesense(&[
        "simulate",
        "scenarios/paper_tracking.json",
        "--steps",
        "1000000000",
        "--backend",
        "cpu",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("steps:") && e.contains("GiB"), "{e}");
    assert_eq!(std::fs::read_dir(&dir).map(|d| d.count()).unwrap_or(0), 0, "nothing written");
    std::fs::remove_dir_all(&dir).ok();
}

/// An option the score form ignores says so on stderr instead of being
/// dropped in silence (reliability, third round), and the plan is the same.
#[test]
fn options_without_effect_say_so() {
    let run = |extra: &[&str]| {
        let mut args = vec!["plan", "scenarios/paper_tracking.json", "--backend", "cpu", "--json"];
        args.extend_from_slice(extra);
        activesense(&args)
    };
    let plain = run(&[]);
    let out = run(&["--d-safe", "5"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stderr).contains("note: --d-safe has no effect"), "{out:?}");
    let (a, b): (serde_json::Value, serde_json::Value) =
        (serde_json::from_slice(&plain.stdout).unwrap(), serde_json::from_slice(&out.stdout).unwrap());
    assert_eq!(a["placement"], b["placement"]);
    let out = run(&["--form", "constrained", "--lambda", "3"]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("note: --lambda has no effect"), "{out:?}");
    let out = run(&["--form", "constrained", "--d-safe", "5"]);
    assert!(!String::from_utf8_lossy(&out.stderr).contains("no effect"), "{out:?}");
}

/// `simulate`'s tracking-that-lasts options: bad values name the option
/// before any run; the outputs carry the metrics, the declared losses and
/// restarts, the per-step columns and the coverage figure.
#[test]
fn simulate_reacquisition_options_and_outputs() {
    let dir = std::env::temp_dir().join(format!("activesense-lasting-{}", std::process::id()));
    let out_dir = dir.to_str().unwrap();
    let run = |extra: &[&str]| {
        let mut args = vec!["simulate", "scenarios/paper_tracking.json", "--policy", "greedy", "--steps", "60"];
        args.extend_from_slice(&["--backend", "cpu", "--quiet", "--json", "--out", out_dir]);
        args.extend_from_slice(extra);
        activesense(&args)
    };
    for (extra, field) in [
        (&["--coverage-radius", "0"][..], "coverage-radius"),
        (&["--gospa-cutoff=-1"][..], "gospa-cutoff"),
        (&["--miss-steps", "0"][..], "miss-steps"),
        (&["--search-weight=-2"][..], "score.search_weight"),
    ] {
        let out = run(extra);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && err.contains(&format!("error: {field}")), "{extra:?}: {err}");
    }
    let out = run(&["--miss-steps", "1"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let g = &v["policies"]["greedy"];
    for key in
        ["coverage_any", "coverage_own", "gospa", "gospa_by_quarter", "declared", "restarted", "identity_switches"]
    {
        assert!(!g[key].is_null(), "{key} missing: {g}");
    }
    assert_eq!(g["declared"].as_array().unwrap().len() as u64, g["declared_losses"].as_u64().unwrap());
    let csv = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    assert!(
        header.contains(",lost0,") && header.ends_with(",gospa,gospa_localisation,missed,false_tracks"),
        "{header}"
    );
    assert!(dir.join("coverage.png").metadata().unwrap().len() > 1000);
    let _ = std::fs::remove_dir_all(&dir);
}
