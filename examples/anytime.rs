//! Anytime exact search on the study's four-sensor scenarios: for each
//! deadline, how close the placement returned is to the optimum and how
//! tight the certified bound returned with it is.
//!
//! ```text
//! cargo run --release --example anytime -- [--seed 1] [--scenarios 10] [--deadlines 0.01,0.1,1,3]
//! ```
//!
//! The scenarios are those of `activesense study greedy-gap --sensors 4
//! --seed S` (draw `k` has seed `S·2³² + k`); their optima are read from
//! `docs/results/study/m4/greedy_gap.csv` when `--seed 1`, else found by exact search
//! without a deadline (minutes each).

use activesense::generate::{RandomSpec, random_scenario};
use activesense::progress::NoProgress;
use activesense::tracking::search::{Deadline, Search};
use activesense::{BackendChoice, Engine, ScoreForm};

fn arg<T: std::str::FromStr>(args: &[String], name: &str, default: T) -> T {
    args.iter().position(|a| a == name).and_then(|i| args.get(i + 1)).and_then(|v| v.parse().ok()).unwrap_or(default)
}

/// The optimum of each draw from the study's CSV (`seed` → `optimum`).
fn known_optima() -> Vec<(u64, f64)> {
    let Ok(text) = std::fs::read_to_string("docs/results/study/m4/greedy_gap.csv") else { return Vec::new() };
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let (Some(s), Some(o)) = (header.iter().position(|&h| h == "seed"), header.iter().position(|&h| h == "optimum"))
    else {
        return Vec::new();
    };
    lines
        .filter_map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            Some((f.get(s)?.parse().ok()?, f.get(o)?.parse().ok()?))
        })
        .collect()
}

fn main() -> activesense::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let seed: u64 = arg(&args, "--seed", 1);
    let count: u64 = arg(&args, "--scenarios", 10);
    let deadlines: Vec<f64> = arg(&args, "--deadlines", "0.01,0.1,1,3".to_string())
        .split(',')
        .map(|d| d.parse().expect("--deadlines: comma-separated seconds"))
        .collect();
    let known = if seed == 1 { known_optima() } else { Vec::new() };
    let spec = RandomSpec { sensors: 4, objects: 2, max_pitches: 4, form: ScoreForm::Paper };
    // Per deadline: (score / optimum, gap, optimal, seconds) of every scenario.
    let mut rows: Vec<Vec<(f64, f64, bool, f64)>> = vec![Vec::new(); deadlines.len()];
    for k in 0..count {
        let draw = (seed << 32) + k;
        let engine = Engine::new(&random_scenario(draw, &spec), BackendChoice::Cpu)?;
        let optimum = match known.iter().find(|(s, _)| *s == draw) {
            Some(&(_, o)) => o,
            None => engine.plan(Search::Exact)?.scores.score,
        };
        for (d, &seconds) in deadlines.iter().enumerate() {
            let plan = engine.plan_until(Search::Exact, 1, Deadline::after(seconds)?, &NoProgress)?;
            assert!(plan.upper_bound >= optimum * (1.0 - 1e-12), "draw {draw}: the bound is below the optimum");
            rows[d].push((plan.scores.score / optimum, plan.gap, plan.optimal, plan.seconds));
        }
        eprintln!("draw {k} done");
    }
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        if v.is_empty() { f64::NAN } else { v[v.len() / 2] }
    };
    println!(
        "| deadline | score / optimum (mean, min) | optimum found | proved optimal | certified gap (median, max) | time (max) |"
    );
    println!("|---|---|---|---|---|---|");
    for (d, r) in deadlines.iter().zip(&rows) {
        let n = r.len() as f64;
        let ratio: Vec<f64> = r.iter().map(|x| x.0).collect();
        let gaps: Vec<f64> = r.iter().map(|x| x.1).collect();
        println!(
            "| {d} s | {:.4}, {:.4} | {} of {} | {} | {:.3}, {:.3} | {:.3} s |",
            ratio.iter().sum::<f64>() / n,
            ratio.iter().copied().fold(f64::INFINITY, f64::min),
            ratio.iter().filter(|&&x| x >= 1.0 - 1e-12).count(),
            r.len(),
            r.iter().filter(|x| x.2).count(),
            median(gaps.clone()),
            gaps.iter().copied().fold(0.0, f64::max),
            r.iter().map(|x| x.3).fold(0.0, f64::max),
        );
    }
    Ok(())
}
