//! The `bench` command: the fixed suite on every backend asked for.

pub(crate) fn bench(backends: Vec<String>, quick: bool, json: bool) -> activesense::Result<()> {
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
        "{:<32} {:<10} {:>12} {:>12} {:>16} {:>10} {:>8}",
        "benchmark", "backend", "placements", "seconds", "placements/s", "vs cpu", "submits"
    );
    for m in &report.results {
        let cpu =
            report.results.iter().find(|c| c.backend == "cpu" && c.benchmark == m.benchmark).and_then(|c| c.seconds);
        match (m.seconds, &m.skipped) {
            (Some(s), _) => {
                let ratio = cpu.map(|c| format!("{:.2}×", c / s)).unwrap_or_default();
                let submits = m.submits.map(|n| n.to_string()).unwrap_or_default();
                println!(
                    "{:<32} {:<10} {:>12} {:>12.6} {:>16.4e} {:>10} {:>8}",
                    m.benchmark,
                    m.backend,
                    m.placements,
                    s,
                    m.placements_per_second.unwrap_or(0.0),
                    ratio,
                    submits
                );
            }
            (None, why) => println!("{:<32} {:<10} skipped: {}", m.benchmark, m.backend, why.as_deref().unwrap_or("")),
        }
    }
}
