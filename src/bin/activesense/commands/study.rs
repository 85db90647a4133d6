//! The `study greedy-gap` command: greedy against the optimum on random scenarios.

use activesense::BackendChoice;

pub(crate) fn greedy_gap(
    settings: &activesense::tracking::study::GapSettings,
    backend: BackendChoice,
    out: Option<&std::path::Path>,
    json: bool,
    quiet: bool,
) -> activesense::Result<()> {
    use activesense::tracking::study;
    let mut staged = out.map(activesense::output::Staged::new).transpose()?;
    let bar = crate::bar(!quiet, settings.scenarios as u64, "{pos}/{len} scenarios").0;
    let gap = activesense::Engine::study_greedy_gap(settings, backend, &|k| bar.set_position(k as u64))?;
    bar.finish_and_clear();
    if let Some(why) = &gap.fallback {
        eprintln!("note: used the cpu backend ({why})");
    }
    let (rows, skipped) = (gap.rows, gap.skipped);
    let summary = study::summarise(&rows, skipped, settings);
    if let (Some(dir), Some(mut staged)) = (out, staged.take()) {
        let (csv, png) = (dir.join("greedy_gap.csv"), dir.join("greedy_gap.png"));
        staged.write("greedy_gap.csv", study::to_csv(&rows))?;
        activesense::plot::histograms(
            &staged.path("greedy_gap.png")?,
            &format!(
                "score / optimum, {} random scenarios, M = {}, N = {}, {} candidates per sensor",
                rows.len(),
                settings.sensors,
                settings.objects,
                summary.candidates
            ),
            "score(search) / score(optimum)",
            &[
                ("greedy", rows.iter().map(|r| r.greedy / r.optimum).collect()),
                ("refine", rows.iter().map(|r| r.refine / r.optimum).collect()),
            ],
            40,
        )?;
        staged.commit()?;
        if !json {
            eprintln!("wrote {} and {}", csv.display(), png.display());
        }
    }
    if json {
        println!("{}", serde_json::to_string_pretty(&summary).expect("serialisable"));
        return Ok(());
    }
    let s = &summary;
    println!(
        "{} scenarios ({} skipped), M = {}, N = {}, {} candidates per sensor, paper form",
        s.scenarios, s.skipped, s.sensors, s.objects, s.candidates
    );
    println!();
    println!("                  mean      median    min       optimal");
    for (name, r, opt) in [("greedy", &s.greedy_ratio, s.greedy_optimal), ("refine", &s.refine_ratio, s.refine_optimal)]
    {
        println!("{name:<8} ratio   {:<8.4}  {:<8.4}  {:<8.4}  {:.1} %", r.mean, r.median, r.min, 100.0 * opt);
    }
    println!(
        "bound / optimum   {:<8.4}  {:<8.4}  max {:.4}",
        s.bound_ratio.mean, s.bound_ratio.median, s.bound_ratio.max
    );
    println!(
        "ln E_all gap      greedy mean {:.4}, refine mean {:.4}",
        s.greedy_ln_e_all_gap.mean, s.refine_ln_e_all_gap.mean
    );
    println!();
    let t = &s.seconds;
    println!(
        "mean time   greedy {:.3} ms, refine {:.3} ms ({:.1}× greedy's time, {:.1}× its placements scored), bound {:.3} ms, exact {:.3} ms (scored {:.3} % of placements), exhaustive {}",
        t.greedy * 1e3,
        t.refine * 1e3,
        s.refine_time_ratio,
        s.refine_cost_ratio,
        t.bound * 1e3,
        t.exact * 1e3,
        100.0 * s.exact_fraction_scored,
        if t.exhaustive.is_nan() { "not run".to_string() } else { format!("{:.3} ms", t.exhaustive * 1e3) }
    );
    Ok(())
}
