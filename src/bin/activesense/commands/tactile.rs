//! The `tactile` command: visual–tactile trials (paper Section V).

use activesense::BackendChoice;
use activesense::tactile::trial;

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
    use activesense::tactile::select;
    let engine = activesense::TactileEngine::load(path, backend)?;
    let setup = engine.setup();
    let strategies: Vec<select::Strategy> =
        if strategy == "all" { select::Strategy::ALL.to_vec() } else { vec![strategy.parse()?] };
    if let Some(why) = engine.fallback() {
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
    let settings = trial::TrialSettings { contacts, strategies: strategies.clone(), trials, seed };
    if strategies.contains(&select::Strategy::Exhaustive) && !quiet {
        warn_long_exhaustive(site_list.len(), contacts, trials);
    }
    // The bar counts subsets scored (estimated at the prior mean's sites;
    // a trial's own camera estimate may have a few more or fewer), so a long
    // exhaustive selection moves it within a trial.
    let per_trial: u64 = strategies.iter().map(|&s| select::subsets_scored(s, site_list.len(), contacts)).sum();
    let progress = crate::bar(!quiet, per_trial.saturating_mul(trials as u64), "of the subsets, {msg}");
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
    let report = engine.trials_with(&settings, &progress, &mut |records| {
        done += 1;
        progress.0.set_message(format!("{done}/{trials} trials"));
        match csv.as_mut() {
            Some(w) => w.write(&trial::csv_lines(records)),
            None => Ok(()),
        }
    })?;
    progress.0.finish_and_clear();
    let seconds = start.elapsed().as_secs_f64();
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
    if let (Some(dir), Some(staged), Some(w)) = (out, staged.take(), csv.take()) {
        w.finish()?;
        write_plots(staged, &report, &format!("{trials} trials, {contacts} contacts, {}", path.display()))?;
        if !json {
            eprintln!("wrote {}, rotation_errors.png and position_errors.png", dir.join("trials.csv").display());
        }
    }
    let run = Run { path, trials, contacts, sites: site_list.len(), invalid, backend: engine.backend_name(), seconds };
    if json {
        let v = report.to_json(setup, &settings, run.backend, run.seconds);
        println!("{}", serde_json::to_string_pretty(&v).expect("serialisable"));
    } else {
        print_table(&run, &report);
    }
    Ok(())
}

/// Exhaustive selection of more than 10⁸ subsets a trial takes seconds each.
fn warn_long_exhaustive(sites: usize, contacts: usize, trials: usize) {
    let subsets = activesense::tactile::problem::binomial(sites, contacts);
    if subsets > 100_000_000 {
        eprintln!(
            "note: exhaustive selection scores {subsets} subsets of {contacts} of {sites} sites per trial ({trials} \
             trials); at about 10^8 subsets/s on cpu that is {:.0} s per trial",
            subsets as f64 / 1e8
        );
    }
}

/// What the printed report says about the run.
struct Run<'a> {
    path: &'a std::path::Path,
    trials: usize,
    contacts: usize,
    sites: usize,
    invalid: &'a [activesense::tactile::sites::InvalidSite],
    backend: &'static str,
    seconds: f64,
}

/// The error histograms of every strategy, committed with `trials.csv`.
fn write_plots(
    mut staged: activesense::output::Staged,
    report: &trial::TrialsReport,
    what_run: &str,
) -> activesense::Result<()> {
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
        activesense::plot::histograms(&staged.path(file)?, &format!("{what}, {what_run}"), label, &series, 40)?;
    }
    staged.commit()?;
    Ok(())
}

fn print_table(run: &Run, report: &trial::TrialsReport) {
    let summary: Vec<(&str, trial::StrategySummary)> =
        report.kept.iter().map(|(n, k)| (*n, trial::summarise_kept(k))).collect();
    println!(
        "{} ({} sites, {} not valid), {} trials ({} skipped), {} contacts, backend {}, {:.2} s",
        run.path.display(),
        run.sites,
        run.invalid.len(),
        run.trials,
        report.skipped.len(),
        run.contacts,
        run.backend,
        run.seconds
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
}
