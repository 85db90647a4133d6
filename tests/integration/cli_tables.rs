//! The `activesense` program on placement tables (SPEC 4): `export`, and
//! `plan` of table files of the example producers on every backend.

use crate::cli::activesense;

/// `export` writes a scenario's placement table (SPEC 4.5) and `plan` reads
/// it as it reads a scenario: the same placement and, to a few ulps, the
/// same score, with no joints; a table's own errors and the options a
/// table does not take name their field.
#[test]
fn export_and_plan_a_placement_table() {
    let dir = std::env::temp_dir().join(format!("activesense-cli-tables-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let table = dir.join("paper_table.json");
    let out = activesense(&["export", "scenarios/paper_tracking.json", "--out", table.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let plan = |path: &str, extra: &[&str]| {
        let mut args = vec!["plan", path, "--search", "exact", "--backend", "cpu", "--json"];
        args.extend_from_slice(extra);
        let out = activesense(&args);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        serde_json::from_slice::<serde_json::Value>(&out.stdout).unwrap()
    };
    let (a, b) = (plan("scenarios/paper_tracking.json", &[]), plan(table.to_str().unwrap(), &[]));
    let cands = |v: &serde_json::Value| {
        v["placement"].as_array().unwrap().iter().map(|p| p["candidate"].clone()).collect::<Vec<_>>()
    };
    assert_eq!(cands(&a), cands(&b));
    let (sa, sb) = (a["score"].as_f64().unwrap(), b["score"].as_f64().unwrap());
    assert!((sa - sb).abs() <= 1e-12 * sa.abs(), "{sa} vs {sb}");
    assert!(b["optimal"].as_bool().unwrap() && b["placement"][0].get("joints").is_none());
    assert!(a["placement"][0].get("joints").is_some());
    // The score overrides apply to a table; --detection is not one of them.
    let log = plan(table.to_str().unwrap(), &["--form", "log", "--lambda", "2"]);
    let want = log["ln_e_all"].as_f64().unwrap() + 2.0 * log["e_assoc"].as_f64().unwrap();
    assert!((log["score"].as_f64().unwrap() - want).abs() <= 1e-12 * want.abs().max(1.0), "{log}");
    let out = activesense(&["plan", table.to_str().unwrap(), "--detection", "probabilistic"]);
    assert!(String::from_utf8_lossy(&out.stderr).starts_with("error: --detection: a placement table carries"));
    let out =
        activesense(&["simulate", table.to_str().unwrap(), "--steps", "2", "--quiet", "--out", dir.to_str().unwrap()]);
    assert!(String::from_utf8_lossy(&out.stderr).starts_with("error: scenario: this is a placement table"), "{out:?}");
    std::fs::write(dir.join("bad.json"), r#"{"version": 1, "kind": "tables", "n": 9, "objects": [], "sensors": []}"#)
        .unwrap();
    let out = activesense(&["plan", dir.join("bad.json").to_str().unwrap()]);
    assert_eq!(String::from_utf8_lossy(&out.stderr).trim(), "error: n: the state dimension must be 1 to 6, got 9");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `t` written as a table file in a fresh directory of its own (`name`
/// and the process id): the directory and the file.
fn table_file(name: &str, t: &activesense::placement::Tables) -> (std::path::PathBuf, std::path::PathBuf) {
    let dir = std::env::temp_dir().join(format!("activesense-cli-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!("{name}.json"));
    std::fs::write(&path, activesense::placement::file::to_json(t).to_string()).unwrap();
    (dir, path)
}

/// A table of range-bearing radars (m = 2, entries of rank two) written as
/// a file and planned by the CLI: exact search on cpu is the library's
/// plan to the bit and certified; on the gpu (where an adapter opens) its
/// placement scores the optimum to SPEC 3's tolerance.
#[test]
fn plan_a_radar_table_file_on_every_backend() {
    use activesense::{BackendChoice, Engine, Search};
    let t = activesense::placement::stations::radar_tables(3, 2, 2, 7).unwrap();
    let (dir, path) = table_file("radars", &t);
    let want = Engine::from_tables(t, BackendChoice::Cpu).unwrap().plan(Search::Exact).unwrap();
    let plan = |backend: &str| {
        let out = activesense(&["plan", path.to_str().unwrap(), "--search", "exact", "--backend", backend, "--json"]);
        assert!(out.status.success(), "{backend}: {}", String::from_utf8_lossy(&out.stderr));
        serde_json::from_slice::<serde_json::Value>(&out.stdout).unwrap()
    };
    let cands = |v: &serde_json::Value| -> Vec<u64> {
        v["placement"].as_array().unwrap().iter().map(|p| p["candidate"].as_u64().unwrap()).collect()
    };
    let cpu = plan("cpu");
    let expect: Vec<u64> = want.placement.iter().map(|c| c.candidate as u64).collect();
    assert_eq!(cands(&cpu), expect);
    assert_eq!(cpu["score"].as_f64().unwrap(), want.scores.score);
    assert!(cpu["optimal"].as_bool().unwrap() && cpu["upper_bound"].as_f64().unwrap() >= want.scores.score);
    if crate::common::gpu().is_some() {
        let gpu = plan("gpu");
        let got = gpu["score"].as_f64().unwrap();
        assert!(crate::common::within_gpu(got, want.scores.score), "gpu {got} vs cpu {}", want.scores.score);
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Tables of pan-tilt cameras over objects in 3-D (n = 6, m = 2, k = 3)
/// and of Doppler radars (n = 4, m = 3, k = 4) written as files: the CLI's
/// exact plan on cpu is the library's to the bit and certified; on the gpu
/// (where an adapter opens) its placement scores the optimum to SPEC 3's
/// tolerance.
#[test]
fn plan_pan_tilt_and_doppler_table_files() {
    use activesense::placement::stations::{doppler_tables, pan_tilt_tables};
    use activesense::{BackendChoice, Engine, Search};
    for (name, t, k) in
        [("pan-tilt", pan_tilt_tables(3, 2, 2, 7).unwrap(), 3), ("doppler", doppler_tables(3, 2, 2, 7).unwrap(), 4)]
    {
        let (dir, path) = table_file(name, &t);
        let engine = Engine::from_tables(t, BackendChoice::Cpu).unwrap();
        assert_eq!(engine.problem().dims(), k, "{name}");
        let want = engine.plan(Search::Exact).unwrap();
        let out = activesense(&["plan", path.to_str().unwrap(), "--search", "exact", "--backend", "cpu", "--json"]);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let cpu: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let cands: Vec<u64> =
            cpu["placement"].as_array().unwrap().iter().map(|p| p["candidate"].as_u64().unwrap()).collect();
        assert_eq!(cands, want.placement.iter().map(|c| c.candidate as u64).collect::<Vec<_>>(), "{name}");
        assert_eq!(cpu["score"].as_f64().unwrap(), want.scores.score, "{name}");
        assert!(cpu["optimal"].as_bool().unwrap() && cpu["upper_bound"].as_f64().unwrap() >= want.scores.score);
        if crate::common::gpu().is_some() {
            let out = activesense(&["plan", path.to_str().unwrap(), "--search", "exact", "--backend", "gpu", "--json"]);
            assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
            let gpu: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
            let got = gpu["score"].as_f64().unwrap();
            assert!(
                crate::common::within_gpu(got, want.scores.score),
                "{name}: gpu {got} vs cpu {}",
                want.scores.score
            );
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
