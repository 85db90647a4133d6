//! The `plan` command's table.

use activesense::{Engine, Plan};

pub(crate) fn print_table(engine: &Engine, plan: &Plan) {
    let cfg = &engine.problem().scenario().score;
    let form = match cfg.form {
        activesense::ScoreForm::Paper => "E_all + λ E_a",
        activesense::ScoreForm::Log => "ln E_all + λ E_a",
    };
    let rate = plan.evaluated as f64 / plan.seconds.max(1e-9);
    println!("search     {} on {}", plan.search.name(), engine.backend().describe());
    println!("score      {:.6e}   (I = {form}, λ = {})", plan.scores.score, cfg.lambda);
    println!("ln E_all   {:.6}", plan.scores.ln_e_all);
    println!("E_a        {:.6e}", plan.scores.e_assoc);
    println!(
        "bound      {:.6e}   (no placement scores more; this one is within {:.3} % of it)",
        plan.upper_bound,
        100.0 * (plan.upper_bound - plan.scores.score) / plan.upper_bound.abs().max(f64::MIN_POSITIVE)
    );
    println!("evaluated  {} placements in {:.3} ms ({rate:.3e} placements/s)", plan.evaluated, plan.seconds * 1e3);
    println!();
    println!("sensor  candidate  pitches        joints [rad]");
    for c in &plan.placement {
        let steps = engine.problem().sensor(c.sensor).candidates[c.candidate as usize].steps;
        println!(
            "{:<6}  {:<9}  {:<13}  [{:+.4}, {:+.4}, {:+.4}]",
            c.sensor,
            c.candidate,
            format!("{steps:?}"),
            c.joints[0],
            c.joints[1],
            c.joints[2]
        );
    }
    if plan.top.len() > 1 {
        println!();
        println!("rank  score           ln E_all      E_a           placement");
        for (r, t) in plan.top.iter().enumerate() {
            println!(
                "{:<4}  {:<14.6e}  {:<12.6}  {:<12.6e}  {:?}",
                r + 1,
                t.scores.score,
                t.scores.ln_e_all,
                t.scores.e_assoc,
                t.placement
            );
        }
    }
}
