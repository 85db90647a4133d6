#![forbid(unsafe_code)]
//! The `activesense` command-line program.

use activesense::backend::Progress;
use activesense::{BackendChoice, Engine, Plan, Scenario, Search};
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "activesense",
    version,
    about = "Choose where to put sensors so that what they measure next is worth the most (Mukai & Ishikawa)."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Plan the next joint angles of every sensor for a scenario.
    Plan {
        /// Scenario file (JSON, version 1).
        scenario: PathBuf,
        /// Search strategy.
        #[arg(long, value_enum, default_value = "greedy")]
        search: Search,
        /// Scoring backend.
        #[arg(long, value_enum, default_value = "auto")]
        backend: BackendChoice,
        /// Also list the K best placements.
        #[arg(long, default_value_t = 1, value_name = "K")]
        top: usize,
        /// Print one JSON object instead of a table.
        #[arg(long)]
        json: bool,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// Simulate the closed tracking loop (paper Section IV, Fig. 2).
    Simulate {
        /// Scenario file (JSON, version 1).
        scenario: PathBuf,
        /// Camera policy, or `all`.
        #[arg(long, default_value = "all")]
        policy: String,
        /// Steps per run.
        #[arg(long, default_value_t = 200)]
        steps: usize,
        /// Seed of the run's random streams.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Runs per policy.
        #[arg(long, default_value_t = 1)]
        runs: usize,
        /// Scoring backend of the planner.
        #[arg(long, value_enum, default_value = "auto")]
        backend: BackendChoice,
        /// Output folder for trajectory.csv, fig2.png and scene.png.
        #[arg(long)]
        out: PathBuf,
        /// Print one JSON object instead of a table.
        #[arg(long)]
        json: bool,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// Run the fixed benchmark suite on every available backend.
    Bench {
        /// Print one JSON object instead of a table.
        #[arg(long)]
        json: bool,
        /// Comma-separated backends to run.
        #[arg(long, default_value = "cpu,gpu,reference", value_delimiter = ',')]
        backends: Vec<String>,
        /// Tiny problems and one run each (a smoke test, not a measurement).
        #[arg(long)]
        quick: bool,
    },
    /// Visual and tactile pose estimation (paper Section V): camera pass, then
    /// contact sites chosen by det P⁻¹ (eq. 60), over Monte-Carlo trials.
    Tactile {
        /// Tactile scenario file (JSON, version 1).
        scenario: PathBuf,
        /// Contacts per trial.
        #[arg(long, default_value_t = 2)]
        contacts: usize,
        /// Contact selection strategy, or `all`.
        #[arg(long, default_value = "all")]
        strategy: String,
        /// Monte-Carlo trials.
        #[arg(long, default_value_t = 200)]
        trials: usize,
        /// Seed of the noise streams.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Contact-selection backend.
        #[arg(long, value_enum, default_value = "auto")]
        backend: BackendChoice,
        /// Print one JSON object instead of a table.
        #[arg(long)]
        json: bool,
        /// Output folder for trials.csv, rotation_errors.png and position_errors.png.
        #[arg(long)]
        out: Option<PathBuf>,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// Studies of the search methods.
    Study {
        #[command(subcommand)]
        study: StudyCommand,
    },
    /// List the GPU adapters wgpu can see (honours WGPU_BACKEND).
    Devices {
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Subcommand)]
enum StudyCommand {
    /// How far greedy (and refine) are from the optimum over random scenarios.
    GreedyGap {
        /// Number of random scenarios.
        #[arg(long, default_value_t = 200)]
        scenarios: usize,
        /// Sensors per scenario.
        #[arg(long, default_value_t = 2)]
        sensors: usize,
        /// Objects per scenario.
        #[arg(long, default_value_t = 2)]
        objects: usize,
        /// Pitches per joint (4 gives the paper's 729 candidates).
        #[arg(long, default_value_t = 4)]
        max_pitches: u32,
        /// Study seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Brute-force exhaustive search too (default: when M ≤ 3); the
        /// optimum always comes from exact search and is checked against it.
        #[arg(long)]
        exhaustive: Option<bool>,
        /// Scoring backend of greedy, refine and exhaustive.
        #[arg(long, value_enum, default_value = "cpu")]
        backend: BackendChoice,
        /// Output folder for greedy_gap.csv and greedy_gap.png.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Print one JSON object instead of a table.
        #[arg(long)]
        json: bool,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
}

/// A progress bar on stderr for long searches.
struct Bar(ProgressBar);

impl Progress for Bar {
    fn advance(&self, n: u64) {
        self.0.inc(n);
    }
}

/// The most a run keeps in memory for its summary and plots (its records
/// are streamed to the CSV).
const MAX_KEPT_BYTES: u64 = 4 << 30;

/// Searches with more placements than this get a progress bar.
const PROGRESS_MIN_PLACEMENTS: u64 = 50_000_000;

/// Mesa's Vulkan loader probes window systems and prints a bare
/// "error: XDG_RUNTIME_DIR is invalid or not set" when it is missing, which
/// reads like one of ours; compute needs no display, so give it a private
/// dir. Setting a variable of our own process is `unsafe` (other threads
/// could read the environment), so the program replaces itself, by `exec`,
/// with the same arguments and the variable set: safe code, same process id,
/// once at most (the new image finds the variable set).
fn quiet_mesa() {
    if std::env::var_os("XDG_RUNTIME_DIR").is_some() {
        return;
    }
    let user = std::env::var("USER").unwrap_or_else(|_| "user".into());
    let dir = std::env::temp_dir().join(format!("activesense-runtime-{user}"));
    if std::fs::create_dir_all(&dir).is_ok() {
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            use std::os::unix::process::CommandExt;
            let _ = std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700));
            if let Ok(me) = std::env::current_exe() {
                // Returns only if the exec failed; then run on, unquieted.
                let mut args = std::env::args_os();
                let arg0 = args.next().unwrap_or_else(|| me.clone().into_os_string());
                let _ = std::process::Command::new(&me).arg0(arg0).args(args).env("XDG_RUNTIME_DIR", &dir).exec();
            }
        }
    }
}

fn main() -> ExitCode {
    quiet_mesa();
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> activesense::Result<()> {
    match cli.command {
        Command::Plan { scenario, search, backend, top, json, quiet } => {
            let scenario = Scenario::load(&scenario)?;
            let engine = Engine::new(&scenario, backend)?;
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
            let bar = if !quiet && std::io::stderr().is_terminal() && total >= PROGRESS_MIN_PLACEMENTS {
                let pb = ProgressBar::new(total);
                pb.set_style(
                    ProgressStyle::with_template(
                        "{spinner} {bar:40} {percent}% {human_pos}/{human_len} placements, eta {eta}",
                    )
                    .expect("valid template"),
                );
                pb
            } else {
                ProgressBar::hidden()
            };
            let progress = Bar(bar);
            let plan = engine.plan_with(search, top, &progress)?;
            progress.0.finish_and_clear();
            if json {
                println!("{}", serde_json::to_string_pretty(&plan.to_json()).expect("serialisable"));
            } else {
                print_table(&engine, &plan);
            }
            Ok(())
        }
        Command::Simulate { scenario, policy, steps, seed, runs, backend, out, json, quiet } => {
            simulate(&scenario, &policy, steps, seed, runs, backend, &out, json, quiet)
        }
        Command::Bench { json, backends, quick } => {
            let options = activesense::bench::Options { backends, quick, ..Default::default() };
            let report = activesense::bench::run(&options, |what| {
                if !json {
                    eprintln!("running {what} …");
                }
            })?;
            if json {
                println!("{}", serde_json::to_string_pretty(&report).expect("serialisable"));
            } else {
                print_bench(&report, quick);
            }
            Ok(())
        }
        Command::Study {
            study:
                StudyCommand::GreedyGap {
                    scenarios,
                    sensors,
                    objects,
                    max_pitches,
                    seed,
                    exhaustive,
                    backend,
                    out,
                    json,
                    quiet,
                },
        } => {
            let settings = activesense::study::GapSettings {
                scenarios,
                sensors,
                objects,
                max_pitches,
                seed,
                exhaustive: exhaustive.unwrap_or(sensors <= 3),
            };
            greedy_gap(&settings, backend, out.as_deref(), json, quiet)
        }
        Command::Tactile { scenario, contacts, strategy, trials, seed, backend, json, out, quiet } => {
            tactile(&scenario, contacts, &strategy, trials, seed, backend, json, out.as_deref(), quiet)
        }
        Command::Devices { json } => {
            let adapters = activesense::backend::gpu::adapters();
            if json {
                println!("{}", serde_json::to_string_pretty(&adapters).expect("serialisable"));
            } else if adapters.is_empty() {
                println!("no GPU adapter found");
            } else {
                for a in &adapters {
                    let kind = if a.software { "software" } else { "hardware" };
                    println!("{} | {} | {} | {} ({kind}) ", a.name, a.backend, a.device_type, a.driver);
                }
            }
            Ok(())
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn tactile(
    path: &std::path::Path,
    contacts: usize,
    strategy: &str,
    trials: usize,
    seed: u64,
    backend: BackendChoice,
    json: bool,
    out: Option<&std::path::Path>,
    quiet: bool,
) -> activesense::Result<()> {
    use activesense::fusion::{scenario::TactileScenario, select, sites, trial};
    let (scenario, model) = TactileScenario::load(path)?;
    let strategies: Vec<select::Strategy> =
        if strategy == "all" { select::Strategy::ALL.to_vec() } else { vec![strategy.parse()?] };
    if trials == 0 || contacts == 0 {
        return Err(activesense::Error::invalid(if trials == 0 { "trials" } else { "contacts" }, "must be at least 1"));
    }
    let (scorer, fallback) = select::scorer(backend)?;
    if let Some(why) = fallback {
        eprintln!("note: using the cpu backend ({why})");
    }
    let mut staged = out.map(activesense::output::Staged::new).transpose()?;
    let (site_list, invalid) = sites::candidate_sites(&scenario, &model, &scenario.prior.mean);
    if !json && !invalid.is_empty() {
        eprintln!("note: {} edges are not candidate sites (SPEC 2):", invalid.len());
        for s in &invalid {
            eprintln!("  {}: {}", s.label, s.reason);
        }
    }
    if contacts > site_list.len() {
        return Err(activesense::Error::invalid(
            "contacts",
            format!("{contacts} contacts but the scenario has {} candidate sites", site_list.len()),
        ));
    }
    if strategies.contains(&select::Strategy::Exhaustive) && !quiet {
        let subsets = select::binomial(site_list.len(), contacts);
        if subsets > 100_000_000 {
            eprintln!(
                "note: exhaustive selection scores {subsets} subsets of {contacts} of {} sites per trial ({trials} \
                 trials); at about 10^8 subsets/s on cpu that is {:.0} s per trial",
                site_list.len(),
                subsets as f64 / 1e8
            );
        }
    }
    let settings = trial::TrialSettings { contacts, strategies: strategies.clone(), trials, seed };
    // The bar counts subsets scored (estimated at the prior mean's sites;
    // a trial's own camera estimate may have a few more or fewer), so a long
    // exhaustive selection moves it within a trial.
    let per_trial: u64 = strategies.iter().map(|&s| select::subsets_scored(s, site_list.len(), contacts)).sum();
    let bar = if !quiet && std::io::stderr().is_terminal() {
        let pb = ProgressBar::new(per_trial.saturating_mul(trials as u64).max(1));
        pb.set_style(
            ProgressStyle::with_template("{spinner} {bar:40} {percent}% of the subsets, {msg}, eta {eta}")
                .expect("valid template"),
        );
        pb
    } else {
        ProgressBar::hidden()
    };
    let progress = Bar(bar);
    let mut csv = match staged.as_mut() {
        Some(st) => {
            let mut w = st.writer("trials.csv")?;
            w.write(trial::CSV_HEADER)?;
            Some(w)
        }
        None => None,
    };
    let start = std::time::Instant::now();
    let mut done = 0usize;
    let report = trial::run_trials(&scenario, &model, &settings, scorer.as_ref(), &progress, &mut |records| {
        done += 1;
        progress.0.set_message(format!("{done}/{trials} trials"));
        match csv.as_mut() {
            Some(w) => w.write(&trial::csv_lines(records)),
            None => Ok(()),
        }
    })?;
    progress.0.finish_and_clear();
    let seconds = start.elapsed().as_secs_f64();
    let summary: Vec<(&str, trial::StrategySummary)> =
        report.kept.iter().map(|(n, k)| (*n, trial::summarise_kept(k))).collect();
    if !json {
        if !report.skipped.is_empty() {
            eprintln!("note: {} of {trials} trials skipped:", report.skipped.len());
            for (t, why) in report.skipped.iter().take(10) {
                eprintln!("  trial {t}: {why}");
            }
        }
        if report.fewer_contacts > 0 {
            eprintln!(
                "note: {} trials made fewer than {contacts} contacts (fewer valid sites at their camera estimate)",
                report.fewer_contacts
            );
        }
    }
    if let (Some(dir), Some(mut staged), Some(w)) = (out, staged.take(), csv.take()) {
        w.finish()?;
        let csv = dir.join("trials.csv");
        for (file, what, label, f) in [
            (
                "rotation_errors.png",
                "rotation error",
                "rotation error [deg]",
                (|k: &trial::Kept| k.rotation_error_deg.clone()) as fn(&trial::Kept) -> Vec<f64>,
            ),
            ("position_errors.png", "position error", "position error [mm]", |k: &trial::Kept| {
                k.position_error.iter().map(|e| 1e3 * e).collect()
            }),
        ] {
            let series: Vec<(&str, Vec<f64>)> = report.kept.iter().map(|(n, k)| (*n, f(k))).collect();
            activesense::plot::histograms(
                &staged.path(file)?,
                &format!("{what}, {} trials, {contacts} contacts, {}", trials, path.display()),
                label,
                &series,
                40,
            )?;
        }
        staged.commit()?;
        if !json {
            eprintln!("wrote {}, rotation_errors.png and position_errors.png", csv.display());
        }
    }
    if json {
        let strategies: serde_json::Map<String, serde_json::Value> = summary
            .iter()
            .filter(|(n, _)| *n != "camera")
            .map(|(n, s)| (n.to_string(), serde_json::to_value(s).expect("serialisable")))
            .collect();
        let v = serde_json::json!({
            "strategies": strategies,
            "camera": summary[0].1,
            "trials": trials,
            "trials_run": trials - report.skipped.len(),
            "trials_skipped": report.skipped.iter().map(|(t, why)| serde_json::json!({ "trial": t, "reason": why })).collect::<Vec<_>>(),
            "trials_with_fewer_contacts": report.fewer_contacts,
            "contacts": contacts,
            "sites": site_list.len(),
            "invalid_sites": invalid.iter().map(|s| format!("{}: {}", s.label, s.reason)).collect::<Vec<_>>(),
            "backend": scorer.name(),
            "seconds": seconds,
        });
        println!("{}", serde_json::to_string_pretty(&v).expect("serialisable"));
        return Ok(());
    }
    println!(
        "{} ({} sites, {} not valid), {trials} trials ({} skipped), {contacts} contacts, backend {}, {:.2} s",
        path.display(),
        site_list.len(),
        invalid.len(),
        report.skipped.len(),
        scorer.name(),
        seconds
    );
    println!();
    println!("strategy     position error [mm]    rotation error [deg]   ln det P⁻¹");
    println!("             mean       median      mean       median      mean");
    for (n, s) in &summary {
        println!(
            "{n:<11}  {:<9.3}  {:<10.3}  {:<9.3}  {:<10.3}  {:.2}",
            1e3 * s.position_error_mean,
            1e3 * s.position_error_median,
            s.rotation_error_deg_mean,
            s.rotation_error_deg_median,
            s.ln_det_info_mean
        );
    }
    Ok(())
}

fn greedy_gap(
    settings: &activesense::study::GapSettings,
    backend: BackendChoice,
    out: Option<&std::path::Path>,
    json: bool,
    quiet: bool,
) -> activesense::Result<()> {
    use activesense::study;
    let created = activesense::backend::create(backend)?;
    if let Some(why) = &created.fallback {
        eprintln!("note: using the cpu backend ({why})");
    }
    let mut staged = out.map(activesense::output::Staged::new).transpose()?;
    let bar = if !quiet && std::io::stderr().is_terminal() {
        ProgressBar::new(settings.scenarios as u64)
    } else {
        ProgressBar::hidden()
    };
    let (rows, skipped) = study::greedy_gap(settings, created.backend.as_ref(), &|k| bar.set_position(k as u64))?;
    bar.finish_and_clear();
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

#[allow(clippy::too_many_arguments)]
fn simulate(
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
    use activesense::simulate::{self, Policy, Settings};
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

fn print_bench(report: &activesense::bench::Report, quick: bool) {
    println!("machine  {}", report.machine);
    match &report.device {
        Some(d) => println!("device   {} ({}, {}, {})", d.name, d.backend, d.device_type, d.driver),
        None => println!("device   none"),
    }
    if quick {
        println!("(quick smoke run: tiny problems, one run each; not a measurement)");
    }
    println!();
    println!(
        "{:<32} {:<10} {:>12} {:>12} {:>16} {:>10}",
        "benchmark", "backend", "placements", "seconds", "placements/s", "vs cpu"
    );
    for m in &report.results {
        let cpu =
            report.results.iter().find(|c| c.backend == "cpu" && c.benchmark == m.benchmark).and_then(|c| c.seconds);
        match (m.seconds, &m.skipped) {
            (Some(s), _) => {
                let ratio = cpu.map(|c| format!("{:.2}×", c / s)).unwrap_or_default();
                println!(
                    "{:<32} {:<10} {:>12} {:>12.6} {:>16.4e} {:>10}",
                    m.benchmark,
                    m.backend,
                    m.placements,
                    s,
                    m.placements_per_second.unwrap_or(0.0),
                    ratio
                );
            }
            (None, why) => println!("{:<32} {:<10} skipped: {}", m.benchmark, m.backend, why.as_deref().unwrap_or("")),
        }
    }
}

fn print_table(engine: &Engine, plan: &Plan) {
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
