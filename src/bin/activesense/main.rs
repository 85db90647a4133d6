#![forbid(unsafe_code)]
//! The `activesense` command-line program.

mod commands;

use activesense::progress::Progress;
use activesense::{BackendChoice, Search};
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
    /// Plan the next joint angles of every sensor for a scenario, or the
    /// next candidate of every sensor for a placement table (SPEC 4).
    Plan {
        /// Scenario file or table file (JSON, version 1; `"kind": "tables"`).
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
        /// Stop refine or exact search after this many seconds with the best
        /// placement found, the certified bound and the gap (anytime search).
        #[arg(long, value_name = "SECONDS")]
        deadline: Option<f64>,
        #[command(flatten)]
        score: commands::ScoreArgs,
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
        /// Camera policy (fixed, random, greedy, exhaustive, exact, truth),
        /// or `all` (fixed, random, greedy, exhaustive).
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
        /// Seconds the `exact` policy may plan each step (anytime search).
        #[arg(long, value_name = "SECONDS")]
        deadline_per_step: Option<f64>,
        /// How the tracker matches detections to tracks: jpda (each track
        /// hedged between the detections in its gate, the default), global
        /// (least total μ), nearest (smallest μ first) or truth (each
        /// detection to its own object's track: a bound for studies).
        #[arg(long, default_value = "jpda", value_name = "RULE")]
        association: String,
        /// The paper's loop (Fig. 2): no loss test, no search for lost tracks.
        #[arg(long)]
        no_reacquire: bool,
        /// Steps a track predicted well inside a view may go undetected
        /// before the tracker declares it lost.
        #[arg(long, default_value_t = 2, value_name = "K")]
        miss_steps: u32,
        /// Coverage radius of the metrics.
        #[arg(long, default_value_t = 0.05, value_name = "R")]
        coverage_radius: f64,
        /// GOSPA's cutoff c (p = 2, α = 2).
        #[arg(long, default_value_t = 0.1, value_name = "C")]
        gospa_cutoff: f64,
        /// Scoring backend of the planner.
        #[arg(long, value_enum, default_value = "auto")]
        backend: BackendChoice,
        #[command(flatten)]
        score: commands::ScoreArgs,
        /// Output folder for trajectory.csv, fig2.png, coverage.png and scene.png.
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
    /// Write a scenario's placement table (SPEC 4.5): one step of the
    /// problem, for any planner that reads tables.
    Export {
        /// Scenario file (JSON, version 1).
        scenario: PathBuf,
        /// The table file to write.
        #[arg(long)]
        out: PathBuf,
        #[command(flatten)]
        score: commands::ScoreArgs,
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
        /// Score form of the random scenarios.
        #[arg(long, value_enum, default_value = "paper")]
        form: activesense::ScoreForm,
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

/// The one bar style: `{bar} {percent}% <what>, eta`, where `what` is an
/// indicatif template fragment (`"{pos}/{len} steps"`). Hidden when `show`
/// is false or stderr is not a terminal.
fn bar(show: bool, total: u64, what: &str) -> Bar {
    if !show || !std::io::stderr().is_terminal() {
        return Bar(ProgressBar::hidden());
    }
    let pb = ProgressBar::new(total.max(1));
    pb.set_style(
        ProgressStyle::with_template(&format!("{{spinner}} {{bar:40}} {{percent}}% {what}, eta {{eta}} {{msg}}"))
            .expect("valid template"),
    );
    Bar(pb)
}

impl Progress for Bar {
    fn advance(&self, n: u64) {
        self.0.inc(n);
    }

    fn standing(&self, incumbent: f64, bound: f64) {
        self.0.set_message(format!("best {incumbent:.6e}, bound {bound:.6e}"));
    }
}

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
        Command::Plan { scenario, search, backend, top, deadline, score, json, quiet } => {
            commands::plan::plan(&scenario, &score, search, backend, top, deadline, json, quiet)
        }
        Command::Simulate {
            scenario,
            policy,
            steps,
            seed,
            runs,
            deadline_per_step,
            association,
            no_reacquire,
            miss_steps,
            coverage_radius,
            gospa_cutoff,
            backend,
            score,
            out,
            json,
            quiet,
        } => {
            let settings = commands::simulate::LoopArgs {
                steps,
                seed,
                runs,
                deadline_per_step,
                association,
                reacquire: !no_reacquire,
                miss_steps,
                coverage_radius,
                gospa_cutoff,
            };
            commands::simulate::simulate(&scenario, &score, &policy, settings, backend, &out, json, quiet)
        }
        Command::Bench { json, backends, quick } => commands::bench::bench(backends, quick, json),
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
                    form,
                    out,
                    json,
                    quiet,
                },
        } => {
            let settings = activesense::tracking::study::GapSettings {
                scenarios,
                sensors,
                objects,
                max_pitches,
                seed,
                exhaustive: exhaustive.unwrap_or(sensors <= 3),
                form,
            };
            commands::study::greedy_gap(&settings, backend, out.as_deref(), json, quiet)
        }
        Command::Tactile { scenario, contacts, strategy, trials, seed, backend, json, out, quiet } => {
            commands::tactile::tactile(
                &scenario,
                contacts,
                &strategy,
                trials,
                seed,
                backend,
                json,
                out.as_deref(),
                quiet,
            )
        }
        Command::Export { scenario, out, score } => commands::plan::export(&scenario, &out, &score),
        Command::Devices { json } => commands::devices::devices(json),
    }
}
