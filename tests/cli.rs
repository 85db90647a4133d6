//! The `activesense` program end to end.

use std::process::Command;

fn activesense(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_activesense")).args(args).output().expect("runs")
}

#[test]
fn plan_json_follows_the_contract() {
    let out = activesense(&["plan", "scenarios/paper_tracking.json", "--search", "exhaustive", "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let obj = v.as_object().unwrap();
    let mut keys: Vec<&str> = obj.keys().map(|k| k.as_str()).collect();
    keys.sort();
    assert_eq!(keys, ["backend", "e_assoc", "evaluated", "ln_e_all", "placement", "score", "search", "seconds"]);
    assert_eq!(v["search"], "exhaustive");
    assert_eq!(v["backend"], "cpu");
    assert_eq!(v["evaluated"], 729 * 729);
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
