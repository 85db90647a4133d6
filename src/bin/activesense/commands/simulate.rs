//! The `simulate` command: the closed tracking loop and Fig. 2.

use crate::Bar;
use activesense::output::MAX_KEPT_BYTES;
use activesense::{BackendChoice, Scenario};
use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;

#[allow(clippy::too_many_arguments)]
pub(crate) fn simulate(
    path: &std::path::Path,
    policy: &str,
    steps: usize,
    seed: u64,
    runs: usize,
    backend: BackendChoice,
    out: &std::path::Path,
    json: bool,
    quiet: bool,
) -> activesense::Result<()> {
    use activesense::tracking::simulate::{self, Policy, Settings};
    use rayon::prelude::*;
    let scenario = Scenario::load(path)?;
    let policies: Vec<Policy> = if policy == "all" { Policy::ALL.to_vec() } else { vec![policy.parse()?] };
    if runs == 0 || steps == 0 {
        return Err(activesense::Error::invalid(if runs == 0 { "runs" } else { "steps" }, "must be at least 1"));
    }
    let mut staged = activesense::output::Staged::new(out)?;
    // Every target is checked before the runs, so a bad --out fails fast.
    let mut csv = staged.writer("trajectory.csv")?;
    csv.write(&simulate::csv_header(scenario.objects.len(), scenario.sensors.len()))?;
    let (fig2, scene) = (staged.path("fig2.png")?, staged.path("scene.png")?);
    let created = activesense::backend::create(backend)?;
    if let Some(why) = &created.fallback {
        eprintln!("note: using the cpu backend ({why})");
    }
    let settings = Settings { steps, ..Settings::default() };
    let total = (policies.len() * runs * steps) as u64;
    let bar = if !quiet && std::io::stderr().is_terminal() {
        let pb = ProgressBar::new(total);
        pb.set_style(
            ProgressStyle::with_template("{spinner} {bar:40} {percent}% {pos}/{len} steps, eta {eta}")
                .expect("valid template"),
        );
        pb
    } else {
        ProgressBar::hidden()
    };
    let progress = Bar(bar);
    let jobs: Vec<(Policy, usize)> = policies.iter().flat_map(|&p| (0..runs).map(move |r| (p, r))).collect();
    // Memory: every run keeps d(t) (8 bytes a step) for Fig. 2 and the
    // summary, and the run drawn in scene.png keeps its whole path; the CSV
    // rows are streamed to one part file per run and joined in order.
    let shown_job = jobs.iter().position(|&(p, r)| p == Policy::Greedy && r == 0).unwrap_or(0);
    let kept = (jobs.len() as u64)
        .saturating_mul(steps as u64 + 1)
        .saturating_mul(simulate::TRACE_BYTES_PER_STEP)
        .saturating_add(
            (steps as u64 + 1)
                .saturating_mul(simulate::step_record_bytes(scenario.objects.len(), scenario.sensors.len())),
        );
    if kept > MAX_KEPT_BYTES {
        return Err(activesense::Error::invalid(
            "steps",
            format!(
                "{} runs of {steps} steps keep {:.1} GiB for Fig. 2, the summary and the scene plot (the limit is \
                 {} GiB); run fewer steps or runs",
                jobs.len(),
                kept as f64 / (1u64 << 30) as f64,
                MAX_KEPT_BYTES >> 30
            ),
        ));
    }
    // Runs go in batches of a few per thread, each streaming its rows to a
    // part file; a finished batch's parts are appended in run order.
    let batch = (2 * rayon::current_num_threads()).max(1);
    let parts: Vec<std::path::PathBuf> = (0..batch).map(|k| staged.scratch(&format!("trajectory.{k}"))).collect();
    let mut results: Vec<(simulate::RunTrace, Option<simulate::Run>)> = Vec::with_capacity(jobs.len());
    for (b, chunk) in jobs.chunks(batch).enumerate() {
        let done: Vec<(simulate::RunTrace, Option<simulate::Run>)> = chunk
            .par_iter()
            .enumerate()
            .map(|(k, &(p, r))| {
                use std::io::Write;
                let io = |e: std::io::Error| activesense::Error::Output {
                    path: out.join("trajectory.csv"),
                    message: e.to_string(),
                };
                let mut w = std::io::BufWriter::new(std::fs::File::create(&parts[k]).map_err(io)?);
                let mut path = (b * batch + k == shown_job).then(Vec::new);
                let trace = simulate::run_streamed(
                    &scenario,
                    p,
                    r,
                    seed,
                    &settings,
                    created.backend.as_ref(),
                    &progress,
                    &mut |s| {
                        if let Some(path) = path.as_mut() {
                            path.push(s.clone());
                        }
                        w.write_all(simulate::csv_line(r, p, s).as_bytes()).map_err(io)
                    },
                )?;
                w.flush().map_err(io)?;
                Ok((trace, path.map(|steps| simulate::Run { policy: p, run: r, steps })))
            })
            .collect::<activesense::Result<_>>()?;
        for part in &parts[..chunk.len()] {
            csv.copy_from(part)?;
        }
        results.extend(done);
    }
    progress.0.finish_and_clear();
    csv.finish()?;
    let traces: Vec<simulate::RunTrace> = results.iter().map(|(t, _)| t.clone()).collect();
    let title = format!(
        "tracking error d(t), {} ({} run{} of {steps} steps, seed {seed})",
        path.file_name().and_then(|f| f.to_str()).unwrap_or("scenario"),
        runs,
        if runs == 1 { "" } else { "s" }
    );
    activesense::plot::fig2(&fig2, &traces, &title)?;
    let shown = results.iter().find_map(|(_, r)| r.as_ref()).expect("the shown run keeps its path");
    activesense::plot::scene(&scene, &scenario, shown)?;
    staged.commit()?;
    let mut summary = serde_json::Map::new();
    for &p in &policies {
        let mine: Vec<&simulate::RunTrace> = traces.iter().filter(|r| r.policy == p).collect();
        summary.insert(p.name().into(), serde_json::to_value(simulate::summarise(&mine)).expect("serialisable"));
    }
    if json {
        let v = serde_json::json!({ "policies": summary, "steps": steps, "runs": runs, "seed": seed });
        println!("{}", serde_json::to_string_pretty(&v).expect("serialisable"));
    } else {
        println!("{runs} run(s) × {steps} steps, seed {seed}, planner on {}", created.backend.describe());
        println!("{:<11} {:>10} {:>10} {:>12} {:>11}", "policy", "mean d", "median d", "assoc. err.", "lost tracks");
        for (name, s) in &summary {
            println!(
                "{:<11} {:>10.5} {:>10.5} {:>12} {:>11}",
                name,
                s["mean_d"].as_f64().unwrap_or(f64::NAN),
                s["median_d"].as_f64().unwrap_or(f64::NAN),
                s["association_errors"],
                s["lost_tracks"]
            );
        }
        println!(
            "wrote {}",
            ["trajectory.csv", "fig2.png", "scene.png"].map(|f| out.join(f).display().to_string()).join(", ")
        );
    }
    Ok(())
}
