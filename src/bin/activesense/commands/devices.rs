//! The `devices` command: the GPU adapters wgpu sees.

pub(crate) fn devices(json: bool) -> activesense::Result<()> {
    let adapters = activesense::engine::adapters();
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
