//! The `tactile` command: visual–tactile trials (paper Section V).

use crate::Bar;
use activesense::BackendChoice;
use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;

#[allow(clippy::too_many_arguments)]
pub(crate) fn tactile(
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
    use activesense::tactile::{Setup, problem::binomial, select, trial};
    let setup = Setup::load(path)?;
    let strategies: Vec<select::Strategy> =
        if strategy == "all" { select::Strategy::ALL.to_vec() } else { vec![strategy.parse()?] };
    if trials == 0 || contacts == 0 {
        return Err(activesense::Error::invalid(if trials == 0 { "trials" } else { "contacts" }, "must be at least 1"));
    }
    let activesense::backend::Created { backend: scorer, fallback } = activesense::backend::create(backend)?;
    if let Some(why) = fallback {
        eprintln!("note: using the cpu backend ({why})");
    }
    let mut staged = out.map(activesense::output::Staged::new).transpose()?;
    let (site_list, invalid) = (&setup.sites, &setup.invalid);
    if !json && !invalid.is_empty() {
        eprintln!("note: {} edges are not candidate sites (SPEC 2):", invalid.len());
        for s in invalid {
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
        let subsets = binomial(site_list.len(), contacts);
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
    let report = trial::run_trials(&setup, &settings, scorer.as_ref(), &progress, &mut |records| {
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
            "backend": activesense::Backend::name(scorer.as_ref()),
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
        activesense::Backend::name(scorer.as_ref()),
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
