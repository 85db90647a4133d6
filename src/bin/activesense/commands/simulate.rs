//! The `simulate` command: the closed tracking loop and Fig. 2.

use activesense::BackendChoice;

/// The loop's settings from the command line.
pub(crate) struct LoopArgs {
    pub(crate) steps: usize,
    pub(crate) seed: u64,
    pub(crate) runs: usize,
    pub(crate) deadline_per_step: Option<f64>,
    /// The tracker's association rule, as given (`jpda`, `global`, `nearest` or `truth`).
    pub(crate) association: String,
    /// The loss test and search for lost tracks.
    pub(crate) reacquire: bool,
    pub(crate) miss_steps: u32,
    pub(crate) coverage_radius: f64,
    pub(crate) gospa_cutoff: f64,
}

#[allow(clippy::too_many_arguments)]
pub(crate) fn simulate(
    path: &std::path::Path,
    score: &super::ScoreArgs,
    policy: &str,
    args: LoopArgs,
    backend: BackendChoice,
    out: &std::path::Path,
    json: bool,
    quiet: bool,
) -> activesense::Result<()> {
    use activesense::tracking::runs::{CsvSink, RunsSettings};
    use activesense::tracking::simulate::{self, Policy, Settings};
    let scenario = score.load(path)?;
    let LoopArgs {
        steps,
        seed,
        runs,
        deadline_per_step,
        association,
        reacquire,
        miss_steps,
        coverage_radius,
        gospa_cutoff,
    } = args;
    let association: simulate::Association = association.parse()?;
    let policies: Vec<Policy> = if policy == "all" { Policy::ALL.to_vec() } else { vec![policy.parse()?] };
    if let Some(d) = deadline_per_step {
        // Checked here, before the runs, with the library's own rule.
        activesense::tracking::search::Deadline::after(d)
            .map_err(|e| activesense::Error::invalid("deadline-per-step", e.to_string()))?;
        if !policies.contains(&Policy::Exact) {
            return Err(activesense::Error::invalid("deadline-per-step", "applies to the exact policy only"));
        }
    }
    if runs == 0 || steps == 0 {
        return Err(activesense::Error::invalid(if runs == 0 { "runs" } else { "steps" }, "must be at least 1"));
    }
    let mut staged = activesense::output::Staged::new(out)?;
    // Every target is checked before the runs, so a bad --out fails fast.
    let mut csv = staged.writer("trajectory.csv")?;
    csv.write(&simulate::csv_header(scenario.objects.len(), scenario.sensors.len()))?;
    let (fig2, scene) = (staged.path("fig2.png")?, staged.path("scene.png")?);
    let coverage = staged.path("coverage.png")?;
    let loop_settings = Settings {
        steps,
        deadline_per_step,
        association,
        reacquire: simulate::Reacquire { enabled: reacquire, miss_steps, ..Default::default() },
        coverage_radius,
        gospa_cutoff,
        ..Settings::default()
    };
    loop_settings.validate().map_err(|e| match e {
        activesense::Error::Invalid { field, message } => activesense::Error::invalid(field.replace('_', "-"), message),
        other => other,
    })?;
    let engine = activesense::Engine::new(&scenario, backend)?;
    if let Some(why) = engine.fallback() {
        eprintln!("note: using the cpu backend ({why})");
    }
    let settings = RunsSettings { policies: policies.clone(), runs, seed, loop_settings };
    let progress = crate::bar(!quiet, (policies.len() * runs * steps) as u64, "{pos}/{len} steps");
    let report = engine.simulate(&settings, &progress, Some(CsvSink { staged: &mut staged, csv: &mut csv }))?;
    progress.0.finish_and_clear();
    csv.finish()?;
    let traces = &report.traces;
    let title = format!(
        "tracking error d(t), {} ({} run{} of {steps} steps, seed {seed})",
        path.file_name().and_then(|f| f.to_str()).unwrap_or("scenario"),
        runs,
        if runs == 1 { "" } else { "s" }
    );
    activesense::plot::fig2(&fig2, traces, &title)?;
    activesense::plot::scene(&scene, &scenario, &report.shown)?;
    activesense::plot::coverage(
        &coverage,
        traces,
        scenario.objects.len(),
        &title.replace("tracking error d(t)", "coverage"),
    )?;
    staged.commit()?;
    if json {
        println!("{}", serde_json::to_string_pretty(&report.to_json(&settings)).expect("serialisable"));
    } else {
        println!("{runs} run(s) × {steps} steps, seed {seed}, planner on {}", engine.backend().describe());
        println!(
            "{:<11} {:>10} {:>10} {:>12} {:>11}   by first cause: view/assoc./gate/range/other",
            "policy", "mean d", "median d", "assoc. err.", "lost tracks"
        );
        for (p, s) in &report.summary {
            let c = &s.track_losses;
            println!(
                "{:<11} {:>10.5} {:>10.5} {:>12} {:>11}   {}/{}/{}/{}/{}",
                p.name(),
                s.mean_d,
                s.median_d,
                s.association_errors,
                s.lost_tracks,
                c.out_of_view,
                c.association,
                c.gated_out,
                c.range,
                c.other
            );
        }
        println!(
            "{:<11} {:>9} {:>9} {:>8} {:>8} {:>9} {:>9} {:>9} {:>8} {:>7} {:>7}",
            "",
            "cover own",
            "cover any",
            "GOSPA",
            "growth",
            "declared",
            "restarts",
            "obj. lost",
            "switches",
            "MOTA",
            "IDF1"
        );
        for (p, s) in &report.summary {
            println!(
                "{:<11} {:>9.3} {:>9.3} {:>8.4} {:>8.2} {:>9} {:>9} {:>4}/{:<4} {:>8} {:>7.3} {:>7.3}",
                p.name(),
                s.coverage_own,
                s.coverage_any,
                s.gospa,
                s.gospa_growth,
                s.declared_losses,
                s.reacquisitions,
                s.object_losses_recovered,
                s.object_losses,
                s.identity_switches,
                s.mota,
                s.idf1
            );
        }
        println!(
            "wrote {}",
            ["trajectory.csv", "fig2.png", "coverage.png", "scene.png"]
                .map(|f| out.join(f).display().to_string())
                .join(", ")
        );
    }
    Ok(())
}
