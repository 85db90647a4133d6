//! The score-form ablation of the README: every shipped tracking geometry ×
//! score form × policy (greedy, exhaustive), closed-loop runs on paired
//! truths (the same seed gives every form the same truth and noise).
//!
//! ```text
//! cargo run --release --example ablation -- [--runs 30] [--steps 200] [--out docs/results/ablation/ablation.json]
//!     [--geometry NAME] [--d-safe D] [--association global|nearest|jpda|truth]
//! ```
//!
//! Prints the README's markdown table and writes every number as JSON. Its
//! association is `global` unless told (the tracker's default when the
//! ablation was measured; the tracker's default is now `jpda`).

use activesense::backend::cpu::Cpu;
use activesense::tracking::runs::{RunsSettings, run_all};
use activesense::tracking::simulate::{Association, Policy, Settings};
use activesense::{Detection, Scenario, ScoreForm};
use std::time::Instant;

const GEOMETRIES: [&str; 6] = [
    "paper_tracking",
    "tracking_sides",
    "tracking_three_objects",
    "tracking_corner",
    "tracking_above_right",
    "tracking_four_objects",
];

/// A score variant: its label and how it changes the scenario's `score`.
struct Variant {
    label: &'static str,
    form: ScoreForm,
    lambda: f64,
    detection: Detection,
}

const VARIANTS: [Variant; 8] = [
    Variant { label: "paper, λ = 1", form: ScoreForm::Paper, lambda: 1.0, detection: Detection::Certain },
    Variant { label: "log, λ = 0.001", form: ScoreForm::Log, lambda: 0.001, detection: Detection::Certain },
    Variant { label: "log, λ = 0.01", form: ScoreForm::Log, lambda: 0.01, detection: Detection::Certain },
    Variant { label: "constrained", form: ScoreForm::Constrained, lambda: 0.0, detection: Detection::Certain },
    Variant {
        label: "constrained + prob.",
        form: ScoreForm::Constrained,
        lambda: 0.0,
        detection: Detection::Probabilistic,
    },
    Variant { label: "log 0.001 + prob.", form: ScoreForm::Log, lambda: 0.001, detection: Detection::Probabilistic },
    Variant {
        label: "constrained + bearing",
        form: ScoreForm::Constrained,
        lambda: 0.0,
        detection: Detection::Bearing,
    },
    Variant { label: "log 0.001 + bearing", form: ScoreForm::Log, lambda: 0.001, detection: Detection::Bearing },
];

/// The mean of `x` and its standard error (`s/√n`).
fn standard_error(x: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let m = x.iter().sum::<f64>() / n;
    let var = x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
    (m, (var / n).sqrt())
}

fn arg(args: &[String], name: &str, default: &str) -> String {
    args.iter().position(|a| a == name).and_then(|k| args.get(k + 1)).cloned().unwrap_or_else(|| default.to_string())
}

fn main() -> activesense::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let runs: usize = arg(&args, "--runs", "30").parse().expect("--runs takes a count");
    let steps: usize = arg(&args, "--steps", "200").parse().expect("--steps takes a count");
    let out = arg(&args, "--out", "docs/results/ablation/ablation.json");
    let only = arg(&args, "--geometry", "");
    let d_safe: f64 = arg(&args, "--d-safe", "2.5").parse().expect("--d-safe takes a number");
    let association: Association = arg(&args, "--association", "global").parse()?;
    let backend = Cpu::default();
    let threads = rayon::current_num_threads() as f64;
    let mut rows = Vec::new();
    println!(
        "| geometry | form | policy | mean d ± s.e. | median d | lost | by cause (view/assoc./gate/range/other) \
         | assoc. errors | ms/step | exhaustive − greedy (paired) |"
    );
    println!("|---|---|---|---:|---:|---:|---|---:|---:|---:|");
    for geometry in GEOMETRIES.iter().filter(|g| only.is_empty() || **g == only) {
        let base = Scenario::load(format!("scenarios/{geometry}.json"))?;
        for v in &VARIANTS {
            let mut s = base.clone();
            s.score.form = v.form;
            s.score.lambda = v.lambda;
            s.score.detection = v.detection;
            s.score.d_safe = d_safe;
            // Per run, the mean of d(t) over steps 1..=N, for the paired spread.
            let mut greedy_runs: Vec<f64> = Vec::new();
            for policy in [Policy::Greedy, Policy::Exhaustive] {
                let settings = RunsSettings {
                    policies: vec![policy],
                    runs,
                    seed: 1,
                    loop_settings: Settings { steps, association, ..Settings::default() },
                };
                let start = Instant::now();
                let report = run_all(&s, &settings, &backend, &activesense::progress::NoProgress, None)?;
                // Wall time × threads / steps: about one core's time per step.
                let ms = start.elapsed().as_secs_f64() * threads * 1e3 / (runs * steps) as f64;
                let sum = &report.summary[0].1;
                let per_run: Vec<f64> =
                    report.traces.iter().map(|t| t.d[1..].iter().sum::<f64>() / (t.d.len() - 1) as f64).collect();
                let (se, paired) = if policy == Policy::Greedy {
                    greedy_runs = per_run.clone();
                    (standard_error(&per_run).1, String::new())
                } else {
                    let diff: Vec<f64> = per_run.iter().zip(&greedy_runs).map(|(e, g)| e - g).collect();
                    let (m, se) = standard_error(&diff);
                    (standard_error(&per_run).1, format!("{m:+.3} ± {se:.3}"))
                };
                let c = &sum.track_losses;
                println!(
                    "| {geometry} | {} | {} | {:.3} ± {:.3} | {:.3} | {} | {}/{}/{}/{}/{} | {} | {:.2} | {paired} |",
                    v.label,
                    policy.name(),
                    sum.mean_d,
                    se,
                    sum.median_d,
                    sum.lost_tracks,
                    c.out_of_view,
                    c.association,
                    c.gated_out,
                    c.range,
                    c.other,
                    sum.association_errors,
                    ms
                );
                eprintln!("done: {geometry} / {} / {}", v.label, policy.name());
                rows.push(serde_json::json!({
                    "geometry": geometry,
                    "form": v.label,
                    "policy": policy.name(),
                    "summary": sum,
                    "ms_per_step": ms,
                    "run_mean_d": per_run,
                }));
            }
        }
    }
    let json = serde_json::json!({ "runs": runs, "steps": steps, "seed": 1, "rows": rows });
    std::fs::write(&out, serde_json::to_string_pretty(&json).expect("serialisable"))
        .map_err(|source| activesense::Error::Io { path: out.clone().into(), source })?;
    Ok(())
}
