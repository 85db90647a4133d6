//! Times exact search on one random 4-sensor scenario (development aid).
use activesense::backend::NoProgress;
use activesense::generate::{RandomSpec, random_scenario};
fn main() {
    let seed: u64 = std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(4294967296);
    let pitches: u32 = std::env::args().nth(2).and_then(|s| s.parse().ok()).unwrap_or(4);
    let spec = RandomSpec { sensors: 4, objects: 2, max_pitches: pitches, form: activesense::ScoreForm::Paper };
    let p = activesense::Problem::new(&random_scenario(seed, &spec)).unwrap();
    let cpu = activesense::backend::cpu::Cpu::default();
    let t = std::time::Instant::now();
    let r = activesense::search::refine(&cpu, &p, 1, &NoProgress).unwrap();
    let (b, st) = activesense::search::exact(&p, 1, r.ranked[0].scores.score, &NoProgress).unwrap();
    println!("{:?} {:?} {:?} {:.3}s", b.ranked[0].placement, b.ranked[0].scores.score, st, t.elapsed().as_secs_f64());
}
