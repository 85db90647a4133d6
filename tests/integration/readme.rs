//! The README's promises that code can check: its library example is the
//! crate documentation's (which runs as a doctest), and its two set-up
//! commands are the ones this repository ships.

fn read(path: &str) -> String {
    std::fs::read_to_string(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(path)).unwrap()
}

/// The lines of the first fenced block opened by `fence` in `text`.
fn first_block<'a>(text: &'a str, fence: &str) -> Vec<&'a str> {
    let mut lines = text.lines().skip_while(|l| l.trim() != fence);
    lines.next().unwrap_or_else(|| panic!("no {fence} block"));
    lines.take_while(|l| l.trim() != "```").collect()
}

#[test]
fn the_readme_example_is_the_crate_doctest() {
    let readme = read("README.md");
    let lib = read("src/lib.rs");
    let docs: String = lib
        .lines()
        .filter_map(|l| l.strip_prefix("//!"))
        .map(|l| l.strip_prefix(' ').unwrap_or(l))
        .collect::<Vec<_>>()
        .join("\n");
    assert_eq!(
        first_block(&readme, "```rust"),
        first_block(&docs, "```"),
        "README.md's example differs from src/lib.rs's"
    );
}

#[test]
fn the_readme_has_the_two_set_up_commands() {
    let readme = read("README.md");
    let setup = &readme[readme.find("## Set-up on a fresh machine").expect("a set-up section")..];
    let setup = &setup[..setup[3..].find("\n## ").map_or(setup.len(), |k| k + 3)];
    let commands: Vec<&str> = setup.lines().filter(|l| l.starts_with("cargo ")).collect();
    assert_eq!(
        commands,
        ["cargo run --release -- plan scenarios/paper_tracking.json --search exhaustive", "cargo test"]
    );
    assert!(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/paper_tracking.json").exists());
}
