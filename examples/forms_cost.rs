//! What each score form costs per plan, preparation included, as ratios to
//! the log form: `cargo run --release --example forms_cost [greedy|exhaustive]`.
//!
//! The criterion group `forms` (`cargo bench --bench search -- forms`) times
//! the same plans; on a noisy machine its run-to-run spread is larger than
//! the differences between the certain forms, so this takes the fastest of
//! 7 rounds of 300 plans per form, the forms alternating within each round.

use activesense::backend::NoProgress;
use activesense::backend::cpu::Cpu;
use activesense::tracking::search;
use activesense::{Detection, Problem, Scenario, ScoreForm};
use std::hint::black_box;
use std::time::Instant;
fn main() {
    let variants = [
        ("log", ScoreForm::Log, Detection::Certain),
        ("paper", ScoreForm::Paper, Detection::Certain),
        ("constrained", ScoreForm::Constrained, Detection::Certain),
        ("log + prob.", ScoreForm::Log, Detection::Probabilistic),
        ("constrained + prob.", ScoreForm::Constrained, Detection::Probabilistic),
        ("constrained + bearing", ScoreForm::Constrained, Detection::Bearing),
    ];
    let cpu = Cpu::default();
    let searches: Vec<search::Search> = match std::env::args().nth(1).as_deref() {
        Some("exhaustive") => vec![search::Search::Exhaustive],
        Some("greedy") => vec![search::Search::Greedy],
        _ => vec![search::Search::Greedy, search::Search::Exhaustive],
    };
    for path in ["scenarios/paper_tracking.json", "scenarios/tracking_three_objects.json"] {
        let base = Scenario::load(path).unwrap();
        for &srch in &searches {
            let mut best = vec![f64::INFINITY; variants.len()];
            for _round in 0..7 {
                for (k, (_, form, det)) in variants.iter().enumerate() {
                    let mut s = base.clone();
                    (s.score.form, s.score.lambda, s.score.detection) =
                        (*form, if *form == ScoreForm::Paper { 1.0 } else { 1e-3 }, *det);
                    let n = 300;
                    let t = Instant::now();
                    for _ in 0..n {
                        let p = Problem::new(black_box(&s)).unwrap();
                        black_box(search::run(srch, &cpu, &p, 1, &NoProgress).unwrap());
                    }
                    best[k] = best[k].min(t.elapsed().as_secs_f64() / n as f64 * 1e6);
                }
            }
            let line: Vec<String> = variants
                .iter()
                .zip(&best)
                .map(|((l, _, _), t)| format!("{l} {t:.0} ({:+.0}%)", 100.0 * (t / best[0] - 1.0)))
                .collect();
            println!("{path}, {} (µs per plan): {}", srch.name(), line.join(", "));
        }
    }
}
