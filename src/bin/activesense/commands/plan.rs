//! The `plan` command: one plan of a scenario or a placement table, as a
//! table or JSON; and `export`, a scenario's placement table.

use activesense::{BackendChoice, Engine, Plan, Search};

/// Searches with more placements than this get a progress bar.
const PROGRESS_MIN_PLACEMENTS: u64 = 50_000_000;

#[allow(clippy::too_many_arguments)]
pub(crate) fn plan(
    path: &std::path::Path,
    score: &super::ScoreArgs,
    search: Search,
    backend: BackendChoice,
    top: usize,
    deadline: Option<f64>,
    json: bool,
    quiet: bool,
) -> activesense::Result<()> {
    let deadline = match deadline {
        Some(s) => activesense::tracking::search::Deadline::after(s)?,
        None => activesense::tracking::search::Deadline::NONE,
    };
    let engine = Engine::from_input(score.load_input(path)?, backend, &activesense::progress::NoProgress)?;
    if let Some(why) = engine.fallback() {
        eprintln!("note: using the cpu backend ({why})");
    }
    let counts = engine.problem().candidate_counts();
    let total = match search {
        Search::Greedy | Search::Refine => counts.iter().map(|&c| c as u64).sum(),
        // Exact search advances by the placements it has covered, pruned or scored.
        Search::Exhaustive | Search::Exact => {
            counts.iter().try_fold(1u64, |a, &c| a.checked_mul(c as u64)).unwrap_or(u64::MAX)
        }
    };
    let long = total >= PROGRESS_MIN_PLACEMENTS || deadline.0.is_some_and(|_| total > 1 << 20);
    let progress = crate::bar(!quiet && long, total, "{human_pos}/{human_len} placements");
    let plan = engine.plan_until(search, top, deadline, &progress)?;
    progress.0.finish_and_clear();
    if json {
        println!("{}", serde_json::to_string_pretty(&plan.to_json()).expect("serialisable"));
    } else {
        print_table(&engine, &plan);
    }
    Ok(())
}

pub(crate) fn print_table(engine: &Engine, plan: &Plan) {
    let cfg = engine.problem().score();
    let form = match cfg.form {
        activesense::ScoreForm::Paper => format!("E_all + λ E_a, λ = {}", cfg.lambda),
        activesense::ScoreForm::Log => format!("ln E_all + λ E_a, λ = {}", cfg.lambda),
        activesense::ScoreForm::Constrained => format!("ln E_all where every D_j ≥ d_safe = {}", cfg.d_safe),
    };
    let detection = match cfg.detection {
        activesense::Detection::Certain => "",
        activesense::Detection::Probabilistic => ", probabilistic detection",
        activesense::Detection::Bearing => ", probabilistic detection (bearing form)",
    };
    let rate = plan.evaluated as f64 / plan.seconds.max(1e-9);
    println!("search     {} on {}", plan.search.name(), engine.backend().describe());
    println!("score      {:.6e}   (I = {form}{detection})", plan.scores.score);
    if cfg.form == activesense::ScoreForm::Constrained {
        let p = engine.problem();
        let allowed: Vec<String> =
            (0..p.n_sensors()).map(|j| format!("{}/{}", p.allowed(j).len(), p.sensor(j).candidates.len())).collect();
        let safety = if plan.unsafe_sensors.is_empty() {
            "association-safe".to_string()
        } else {
            format!("sensors {:?} have no safe candidate and may take any", plan.unsafe_sensors)
        };
        println!("allowed    {} candidates   ({safety})", allowed.join(", "));
    }
    println!("ln E_all   {:.6}", plan.scores.ln_e_all);
    println!("E_a        {:.6e}", plan.scores.e_assoc);
    if plan.optimal {
        println!("bound      {:.6e}   (optimal: no placement scores more)", plan.upper_bound);
    } else {
        println!("bound      {:.6e}   (no placement scores more; gap {:.3} %)", plan.upper_bound, 100.0 * plan.gap);
    }
    println!("evaluated  {} placements in {:.3} ms ({rate:.3e} placements/s)", plan.evaluated, plan.seconds * 1e3);
    println!("scored     {} of them (the rest ruled out by bounds unscored)", plan.scored);
    println!();
    if engine.problem().scenario().is_some() {
        println!("sensor  candidate  pitches        joints [rad]");
    } else {
        println!("sensor  candidate");
    }
    for c in &plan.placement {
        let steps = engine.problem().sensor(c.sensor).candidates[c.candidate as usize].steps;
        match c.joints {
            Some(q) => println!(
                "{:<6}  {:<9}  {:<13}  [{:+.4}, {:+.4}, {:+.4}]",
                c.sensor,
                c.candidate,
                format!("{steps:?}"),
                q[0],
                q[1],
                q[2]
            ),
            None => println!("{:<6}  {}", c.sensor, c.candidate),
        }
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

/// `export`: the placement table of the scenario at `path` (SPEC 4.5),
/// written whole to `out` or not at all.
pub(crate) fn export(
    path: &std::path::Path,
    out: &std::path::Path,
    score: &super::ScoreArgs,
) -> activesense::Result<()> {
    let scenario = score.load(path)?;
    let table = activesense::Problem::new(&scenario)?.to_tables()?;
    let text = serde_json::to_string(&activesense::placement::file::to_json(&table)).expect("serialisable");
    let name = out
        .file_name()
        .and_then(|n| n.to_str())
        .ok_or_else(|| activesense::Error::invalid("--out", format!("{} does not name a file", out.display())))?;
    let dir = out.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(std::path::Path::new("."));
    let mut staged = activesense::output::Staged::new(dir)?;
    staged.write(name, text)?;
    staged.commit()?;
    Ok(())
}
