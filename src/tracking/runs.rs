//! Many closed-loop runs at once (what `activesense simulate` does): every
//! policy × run, in parallel batches, with the memory they keep checked up
//! front, the trajectory CSV streamed in run order, and the per-policy
//! summary of Fig. 2's table.

use super::simulate::{self, Policy, PolicySummary, Run, RunTrace, Settings};
use crate::error::{Error, Result};
use crate::output::{Staged, Writer};
use crate::progress::Progress;
use crate::scenario::Scenario;
use crate::tracking::scorer::Backend;

/// What to run.
#[derive(Debug, Clone)]
pub struct RunsSettings {
    /// The policies, each run `runs` times on the same truths.
    pub policies: Vec<Policy>,
    /// Runs per policy.
    pub runs: usize,
    /// The seed of every run's streams.
    pub seed: u64,
    /// Steps and the loss criterion.
    pub loop_settings: Settings,
}

/// The result of [`run_all`].
#[derive(Debug, Clone)]
pub struct RunsReport {
    /// One trace per policy × run, policies in order, runs in order.
    pub traces: Vec<RunTrace>,
    /// The run kept whole for the scene plot: greedy run 0 when greedy ran,
    /// otherwise the first.
    pub shown: Run,
    /// Each policy's summary, in the order of [`RunsSettings::policies`].
    pub summary: Vec<(Policy, PolicySummary)>,
}

impl RunsReport {
    /// The summary as `simulate --json` prints it: `{"policies": {name:
    /// summary}, "steps", "runs", "seed"}`.
    pub fn to_json(&self, settings: &RunsSettings) -> serde_json::Value {
        let policies: serde_json::Map<String, serde_json::Value> = self
            .summary
            .iter()
            .map(|(p, s)| {
                let mut v = serde_json::to_value(s).expect("serialisable");
                // Every lost track: its run, object, the step it was lost and its first cause.
                let lost: Vec<serde_json::Value> = self
                    .traces
                    .iter()
                    .filter(|t| t.policy == *p)
                    .flat_map(|t| {
                        t.losses.iter().map(move |l| {
                            serde_json::json!({"run": t.run, "object": l.object, "step": l.step, "cause": l.cause})
                        })
                    })
                    .collect();
                v["lost"] = serde_json::Value::Array(lost);
                // Every loss the tracker declared, and every restart with the steps it was lost.
                let mine = || self.traces.iter().filter(|t| t.policy == *p);
                v["declared"] = mine()
                    .flat_map(|t| {
                        t.declared
                            .iter()
                            .map(move |&(step, track)| serde_json::json!({"run": t.run, "track": track, "step": step}))
                    })
                    .collect();
                v["restarted"] = mine()
                    .flat_map(|t| {
                        t.restarted.iter().map(move |&(step, track, lost)| {
                            serde_json::json!({"run": t.run, "track": track, "step": step, "steps_lost": lost})
                        })
                    })
                    .collect();
                (p.name().to_string(), v)
            })
            .collect();
        serde_json::json!({
            "policies": policies,
            "steps": settings.loop_settings.steps,
            "runs": settings.runs,
            "seed": settings.seed,
            "association": settings.loop_settings.association.name(),
        })
    }
}

/// Where the trajectory rows go: `csv` (its header already written) in run
/// order, through part files of `staged`'s scratch space.
pub struct CsvSink<'a> {
    /// The staged output the part files live in.
    pub staged: &'a mut Staged,
    /// The trajectory file.
    pub csv: &'a mut Writer,
}

/// Runs every policy × run of `settings` on `backend`, advancing `progress`
/// by steps. Memory stays bounded: every run keeps `d(t)` (8 bytes a step)
/// for Fig. 2 and the summary, the shown run keeps its whole path, and the
/// CSV rows are streamed; the total is checked against
/// [`crate::output::MAX_KEPT_BYTES`] before any run starts.
pub fn run_all(
    scenario: &Scenario,
    settings: &RunsSettings,
    backend: &dyn Backend,
    progress: &dyn Progress,
    mut sink: Option<CsvSink<'_>>,
) -> Result<RunsReport> {
    use rayon::prelude::*;
    let (runs, steps) = (settings.runs, settings.loop_settings.steps);
    if runs == 0 || steps == 0 {
        return Err(Error::invalid(if runs == 0 { "runs" } else { "steps" }, "must be at least 1"));
    }
    if settings.policies.is_empty() {
        return Err(Error::invalid("policy", "no policy to run"));
    }
    scenario.validate()?;
    // (Checked before the list of jobs is built: `runs` may be 2⁶⁴ − 1.)
    check_kept_bytes(scenario, (settings.policies.len() as u64).saturating_mul(runs as u64), steps)?;
    let jobs: Vec<(Policy, usize)> = settings.policies.iter().flat_map(|&p| (0..runs).map(move |r| (p, r))).collect();
    let shown_job = jobs.iter().position(|&(p, r)| p == Policy::Greedy && r == 0).unwrap_or(0);
    // Runs go in batches of a few per thread, each streaming its rows to a
    // part file; a finished batch's parts are appended in run order.
    let batch = (2 * rayon::current_num_threads()).max(1);
    let parts: Vec<std::path::PathBuf> = match sink.as_mut() {
        Some(s) => (0..batch).map(|k| s.staged.scratch(&format!("trajectory.{k}"))).collect(),
        None => Vec::new(),
    };
    let mut traces = Vec::with_capacity(jobs.len());
    let mut shown = None;
    for (b, chunk) in jobs.chunks(batch).enumerate() {
        let done: Vec<(RunTrace, Option<Run>)> = chunk
            .par_iter()
            .enumerate()
            .map(|(k, &(p, r))| {
                let keep = b * batch + k == shown_job;
                run_one(scenario, settings, p, r, keep, backend, progress, parts.get(k))
            })
            .collect::<Result<_>>()?;
        if let Some(s) = sink.as_mut() {
            for part in &parts[..chunk.len()] {
                s.csv.copy_from(part)?;
            }
        }
        for (trace, run) in done {
            traces.push(trace);
            shown = shown.or(run);
        }
    }
    let summary = settings
        .policies
        .iter()
        .map(|&p| (p, simulate::summarise(&traces.iter().filter(|t| t.policy == p).collect::<Vec<_>>())))
        .collect();
    Ok(RunsReport { traces, shown: shown.expect("the shown job is one of the jobs"), summary })
}

/// What `jobs` runs of `steps` steps keep in memory, checked against
/// [`crate::output::MAX_KEPT_BYTES`] (naming `steps` when one run is too
/// long, else `runs`).
fn check_kept_bytes(scenario: &Scenario, jobs: u64, steps: usize) -> Result<()> {
    let (n, m) = (scenario.objects.len(), scenario.sensors.len());
    // (Saturating: `steps + 1` wrapped to 0 at 2⁶⁴ − 1 steps and passed.)
    let records = (steps as u64).saturating_add(1);
    let kept = jobs
        .saturating_mul(records)
        .saturating_mul(simulate::trace_bytes_per_step(n))
        .saturating_add(records.saturating_mul(simulate::step_record_bytes(n, m)));
    // The field to blame: `steps` when one run of them is already too much,
    // otherwise the number of runs.
    let one_run =
        records.saturating_mul(simulate::trace_bytes_per_step(n).saturating_add(simulate::step_record_bytes(n, m)));
    let (field, advice) = if one_run > crate::output::MAX_KEPT_BYTES {
        ("steps", "run fewer steps")
    } else {
        ("runs", "run fewer runs (or policies)")
    };
    crate::output::check_kept_bytes(
        field,
        kept,
        &format!("{jobs} runs of {steps} steps"),
        "for Fig. 2, the summary and the scene plot",
        advice,
    )
}

/// One run, its rows streamed to `part` when given; `keep` keeps its path.
#[allow(clippy::too_many_arguments)]
fn run_one(
    scenario: &Scenario,
    settings: &RunsSettings,
    policy: Policy,
    run: usize,
    keep: bool,
    backend: &dyn Backend,
    progress: &dyn Progress,
    part: Option<&std::path::PathBuf>,
) -> Result<(RunTrace, Option<Run>)> {
    use std::io::Write;
    let io =
        |path: &std::path::Path, e: std::io::Error| Error::Output { path: path.to_path_buf(), message: e.to_string() };
    let mut w = match part {
        Some(p) => Some((std::io::BufWriter::new(std::fs::File::create(p).map_err(|e| io(p, e))?), p)),
        None => None,
    };
    let mut path = keep.then(Vec::new);
    let trace = simulate::run_streamed(
        scenario,
        policy,
        run,
        settings.seed,
        &settings.loop_settings,
        backend,
        progress,
        &mut |s| {
            if let Some(path) = path.as_mut() {
                path.push(s.clone());
            }
            match w.as_mut() {
                Some((w, p)) => w.write_all(simulate::csv_line(run, policy, s).as_bytes()).map_err(|e| io(p, e)),
                None => Ok(()),
            }
        },
    )?;
    if let Some((mut w, p)) = w {
        w.flush().map_err(|e| io(p, e))?;
    }
    Ok((trace, path.map(|steps| Run { policy, run, steps })))
}
