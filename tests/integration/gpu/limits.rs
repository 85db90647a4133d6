//! Exhaustive search on the device against the cpu on lopsided shapes, with
//! the device's limits forced small, and a driver's loop limit as an error.

use super::*;

/// A random scenario of `sensors` sensors and `objects` objects whose
/// candidate counts are lopsided (each joint's window cut at random between
/// one candidate and all 2·max_pitches + 1), with `min_total..=max_total`
/// placements.
fn lopsided(rng: &mut ChaCha8Rng, sensors: usize, objects: usize, min_total: f64, max_total: f64) -> Problem {
    loop {
        let form = if uniform(rng) < 0.5 { ScoreForm::Paper } else { ScoreForm::Log };
        let max_pitches = if uniform(rng) < 0.5 { 1 } else { 2 };
        let mut s = random_scenario(rand_core::Rng::next_u64(rng), &RandomSpec { sensors, objects, max_pitches, form });
        let pitch = s.candidates.pitch_deg.to_radians();
        let k = max_pitches as f64;
        let mut total = 1.0;
        for sensor in &mut s.sensors {
            let q = sensor.joints;
            // Per joint: keep k_lo..=k_hi pitches, 1 to 2K + 1 candidates.
            let limits = [0, 1, 2].map(|i| {
                let lo = (uniform(rng) * (2.0 * k + 1.0)).floor() - k;
                let hi = lo + (uniform(rng) * (k - lo + 1.0)).floor();
                [q[i] + (lo - 0.5) * pitch, q[i] + (hi + 0.5) * pitch]
            });
            total *= limits.iter().map(|l| ((l[1] - l[0]) / pitch).round()).product::<f64>();
            sensor.joint_limits = Some(limits);
        }
        if total > max_total || total < min_total {
            continue;
        }
        return Problem::new(&s).unwrap();
    }
}

/// Issue: a driver that ends long loops early (llvmpipe at 65 535 back-edges
/// per invocation) made exhaustive search return placements 22–72 % below the
/// optimum. Differential test of exhaustive search, `gpu` against `cpu`, on
/// random shapes up to 8 sensors and 32 objects with lopsided candidate
/// counts, on the default device and on devices with forced small limits:
/// chunks of a few hundred placements, a loop budget of a few placements per
/// thread (many workgroups, many chunks), a prefix table capped at 4 KiB (a
/// big table split over many dispatches) and one workgroup per dispatch
/// (long runs). The last two shapes are large enough that one workgroup's
/// threads run past llvmpipe's loop limit unless the host bounds the runs.
/// The chosen placement and every one of the top k must score, in f64,
/// within SPEC 3 of the cpu's.
#[test]
fn exhaustive_agrees_with_cpu_on_lopsided_shapes_and_forced_limits() {
    let Some(g) = gpu() else { return };
    let seed = common::fresh_seed("exhaustive_agrees_with_cpu_on_lopsided_shapes_and_forced_limits");
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let cpu = activesense::backend::cpu::Cpu::default();
    let forced = [
        ("chunk 347", Gpu::new(true).unwrap().with_chunk(347)),
        ("loop budget for 3 placements", Gpu::new(true).unwrap().with_loop_budget(1024 + 3 * 300)),
        ("prefix binding 4 KiB", Gpu::new(true).unwrap().with_max_binding(4096)),
        ("one workgroup", Gpu::new(true).unwrap().with_max_groups(1)),
    ];
    let small = (1.0, 4e4);
    let large = (1e5, 3e5);
    let shapes = [
        (8, 2, small),
        (6, 4, small),
        (5, 32, small),
        (3, 12, small),
        (2, 32, small),
        (4, 1, small),
        (7, 5, small),
        (1, 3, small),
        (4, 32, large),
        (3, 12, large),
    ];
    for (case, &(sensors, objects, (lo, hi))) in shapes.iter().enumerate() {
        let p = lopsided(&mut rng, sensors, objects, lo, hi);
        let counts = p.candidate_counts();
        let k = 1 + (uniform(&mut rng) * 16.0) as usize;
        let want = search::exhaustive(&cpu, &p, k, &NoProgress).unwrap();
        let best = want.ranked[0].scores.score;
        let named: Vec<(&str, &Gpu)> =
            std::iter::once(("default", g)).chain(forced.iter().map(|(n, b)| (*n, b))).collect();
        for (name, b) in named {
            let what = format!("case {case} ({sensors} sensors {counts:?}, {objects} objects, top {k}) on {name}");
            let got = search::exhaustive(b, &p, k, &NoProgress).unwrap_or_else(|e| panic!("{what}: {e}"));
            assert_eq!(got.evaluated, want.evaluated, "{what}");
            assert_eq!(got.ranked.len(), want.ranked.len(), "{what}");
            let chosen = Reference::score(&p, &got.ranked[0].placement).unwrap().score;
            assert!(within(chosen, best), "{what}: chose {chosen} < optimum {best}");
            for (r, (gr, wr)) in got.ranked.iter().zip(&want.ranked).enumerate() {
                assert!(
                    within(gr.scores.score, wr.scores.score),
                    "{what}: rank {r} {} vs {}",
                    gr.scores.score,
                    wr.scores.score
                );
            }
        }
    }
}

/// The loop-cut detector: runs longer than the driver allows (a budget far
/// above the real one, one workgroup, so each thread scores ~7 600 placements
/// of 12 objects, ≈ 3·10⁵ loop trips) either come back right (a GPU without
/// such a limit) or as an error naming the cause (llvmpipe), never as a wrong
/// placement; with the real budget the same device answers right.
#[test]
fn a_driver_loop_limit_is_an_error_never_a_wrong_answer() {
    let Some(g) = gpu() else { return };
    let seed = common::fresh_seed("a_driver_loop_limit_is_an_error_never_a_wrong_answer");
    let spec = RandomSpec { sensors: 3, objects: 12, max_pitches: 2, form: ScoreForm::Paper };
    let p = Problem::new(&random_scenario(seed, &spec)).unwrap();
    let cpu = activesense::backend::cpu::Cpu::default();
    let best = search::exhaustive(&cpu, &p, 1, &NoProgress).unwrap().ranked[0].scores.score;
    let long = Gpu::new(true).unwrap().with_max_groups(1).with_loop_budget(1 << 40);
    match search::exhaustive(&long, &p, 1, &NoProgress) {
        Ok(got) => {
            let chosen = Reference::score(&p, &got.ranked[0].placement).unwrap().score;
            assert!(within(chosen, best), "long runs on {}: chose {chosen} < optimum {best}", g.describe());
            eprintln!("{}: no loop limit met", g.describe());
        }
        Err(e) => {
            assert!(e.to_string().contains("ended a search loop early"), "unexpected error: {e}");
            eprintln!("{}: loop limit detected: {e}", g.describe());
        }
    }
    let bounded = Gpu::new(true).unwrap().with_max_groups(1);
    let got = search::exhaustive(&bounded, &p, 1, &NoProgress).unwrap();
    let chosen = Reference::score(&p, &got.ranked[0].placement).unwrap().score;
    assert!(within(chosen, best), "bounded runs: chose {chosen} < optimum {best}");
}

/// Batch scoring into columns on the device: whatever columns are asked
/// for, each holds what `score_batch` reports for the placement, bit for
/// bit, and what was not asked for is left alone; with dispatches forced
/// small (three and a half per batch) and more placements than one host
/// task writes, so every chunk's offset into the batch and the columns is
/// used; a bad index in the last dispatch is an error naming it.
#[test]
fn batch_columns_are_the_batch_scores_across_dispatches() {
    use activesense::tracking::scorer::Columns;
    let Some(g) = gpu() else { return };
    let seed = common::fresh_seed("batch_columns_are_the_batch_scores_across_dispatches");
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = 70_001;
    let small = Gpu::new(true).unwrap().with_chunk(20_000);
    for (case, (sensors, objects)) in [(2, 2), (3, 1), (2, 3)].into_iter().enumerate() {
        let p = lopsided(&mut rng, sensors, objects, 50.0, 1e6);
        let counts = p.candidate_counts();
        let idx: Vec<u32> = (0..n)
            .flat_map(|_| (0..sensors).map(|j| (uniform(&mut rng) * counts[j] as f64) as u32).collect::<Vec<_>>())
            .collect();
        let batch = Batch::new(sensors, &idx);
        let want = g.score_batch(&p, batch).unwrap();
        assert_eq!(small.score_batch(&p, batch).unwrap(), want, "seed {seed} case {case}: chunked score_batch");
        common::assert_columns_are_scores(&small, &p, batch, &want, &format!("seed {seed} case {case}"));
        let mut bad = idx.clone();
        bad[(n - 3) * sensors + sensors - 1] = counts[sensors - 1] as u32;
        let err = small
            .score_into(
                &p,
                Batch::new(sensors, &bad),
                Columns { score: &mut vec![0.0; n], ln_e_all: None, e_assoc: None },
            )
            .unwrap_err()
            .to_string();
        assert!(err.contains(&(n - 3).to_string()), "seed {seed} case {case}: {err}");
    }
}
