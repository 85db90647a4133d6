//! The searches beyond the paper (`refine`, `exact`) and the certified
//! upper bound, checked against brute force on random scenarios drawn fresh
//! every run.

use crate::common;
use activesense::backend::cpu::Cpu;
use activesense::generate::{RandomSpec, random_scenario};
use activesense::progress::NoProgress;
use activesense::tracking::bound::Bounder;
use activesense::tracking::scorer::{Backend, Batch};
use activesense::tracking::search;
use activesense::tracking::search::Deadline;
use activesense::{Problem, ScoreForm};
use proptest::prelude::*;
use std::time::Duration;

fn problem(seed: u64, sensors: usize, objects: usize, form: ScoreForm, max_pitches: u32) -> Option<Problem> {
    // A paper-form draw can be out of the f64 range; such draws are rejected by Problem::new.
    Problem::new(&random_scenario(seed, &RandomSpec { sensors, objects, max_pitches, form })).ok()
}

fn forms() -> impl Strategy<Value = ScoreForm> {
    prop_oneof![Just(ScoreForm::Paper), Just(ScoreForm::Log), Just(ScoreForm::Constrained)]
}

/// Every full placement's score, by brute force through the batch API.
fn all_scores(p: &Problem) -> Vec<(Vec<u32>, f64)> {
    let space = activesense::SearchSpace::full(p);
    let n = space.count().unwrap();
    let placements: Vec<Vec<u32>> = (0..n).map(|k| space.decode(k)).collect();
    let flat: Vec<u32> = placements.iter().flatten().copied().collect();
    let scores = Cpu::default().score_batch(p, Batch::new(p.n_sensors(), &flat)).unwrap();
    placements.into_iter().zip(scores.into_iter().map(|s| s.score)).collect()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    /// The bound returned with every plan is never below the optimum.
    #[test]
    fn upper_bound_is_never_below_the_optimum(seed in any::<u64>(), sensors in 1usize..=3, objects in 1usize..=4,
                                              form in forms()) {
        let Some(p) = problem(seed, sensors, objects, form, if sensors == 3 { 1 } else { 2 }) else { return Ok(()) };
        let best = all_scores(&p).into_iter().map(|(_, s)| s).fold(f64::NEG_INFINITY, f64::max);
        let bound = Bounder::new(&p).upper_bound();
        prop_assert!(bound >= best - 1e-9 * best.abs(), "bound {bound} < optimum {best}");
        if sensors == 1 {
            // One sensor: the bound is the exact maximum, rounded outward by
            // the prune margin (PRUNE_MARGIN, or the problem's rounding slack).
            let margin = activesense::tracking::bound::margin(&p, best).max(f64::MIN_POSITIVE);
            prop_assert!(bound >= best && bound - best <= 2.0 * margin, "bound {bound} vs optimum {best}");
        }
    }

    /// At every node of the branch-and-bound tree (a fixed prefix), every
    /// child's bound is at least the best completion of that child: three
    /// sensors (children with one and two sensors free) and four (two and
    /// three free, which the Cauchy–Binet bound covers).
    #[test]
    fn node_bounds_cover_every_completion(seed in any::<u64>(), sensors in 3usize..=4, objects in 1usize..=3,
                                          form in forms(), thorough in any::<bool>(), pareto in any::<bool>()) {
        let Some(p) = problem(seed, sensors, objects, form, 1) else { return Ok(()) };
        node_bounds_hold(&p, thorough, pareto)?;
    }

    /// [`node_bounds_cover_every_completion`] on random placement tables of
    /// 6–14 candidates: span 2, sensors of two or three components (entries
    /// of rank two, SPEC 4); span 3, entries spanning three dimensions (the
    /// relaxations of the 3 × 3 gains and the last sensor's boxes of terms);
    /// spans 4–6 (the relaxations of the order-k gains).
    #[test]
    fn node_bounds_of_tables_cover_every_completion(seed in any::<u64>(), sensors in 3usize..=4,
                                                    objects in 1usize..=3, form in forms(), span in 2usize..=6,
                                                    thorough in any::<bool>(), pareto in any::<bool>()) {
        use rand_core::SeedableRng;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let most = if sensors == 4 { 8 } else { 14 };
        let shape = crate::table_problems::Shape {
            n: span + (seed % (7 - span as u64)) as usize,
            objects,
            m: (0..sensors).map(|j| if span == 3 { 1 + (j + seed as usize) % 3 } else { 2 + (j + seed as usize) % 2 }).collect(),
            candidates: (0..sensors).map(|j| 6 + (seed as usize / 7 + 3 * j) % (most - 5)).collect(),
            weights: seed % 2 == 0,
            form,
            span,
        };
        let p = Problem::from_tables(crate::table_problems::random_table(&mut rng, &shape)).unwrap();
        let reduced = if span == 2 { p.rank_two() } else { p.dims() == span };
        prop_assert!(reduced, "span {} reduced to {}", span, p.dims());
        node_bounds_hold(&p, thorough, pareto)?;
    }

    /// Exact search returns exhaustive search's placements (top-k too), scoring fewer.
    #[test]
    fn exact_search_is_exhaustive_search(seed in any::<u64>(), sensors in 1usize..=3, objects in 1usize..=3,
                                         form in forms(), top_k in prop_oneof![Just(1usize), 2usize..5]) {
        let Some(p) = problem(seed, sensors, objects, form, if sensors == 3 { 1 } else { 2 }) else { return Ok(()) };
        let cpu = Cpu::default();
        let brute = search::exhaustive(&cpu, &p, top_k, &NoProgress).unwrap();
        let start = search::refine(&cpu, &p, 1, &NoProgress).unwrap().ranked[0].scores.score;
        let incumbent = if top_k == 1 { start } else { f64::NEG_INFINITY };
        // The walk itself (two sensors on the cpu otherwise go to the whole-space search)...
        let (exact, stats) =
            search::branch_and_bound(&Cpu::default(), &p, top_k, incumbent, Deadline::NONE, &NoProgress).unwrap();
        let placements = |b: &activesense::tracking::scorer::Best| b.ranked.iter().map(|r| r.placement.clone()).collect::<Vec<_>>();
        prop_assert_eq!(placements(&exact), placements(&brute));
        prop_assert!(stats.evaluated <= brute.evaluated);
        prop_assert!(stats.pruned <= stats.bounded);
        // ... and what a caller of exact search gets.
        let (routed, _) = search::exact(&Cpu::default(), &p, top_k, incumbent, &NoProgress).unwrap();
        prop_assert_eq!(placements(&routed), placements(&brute));
    }

    /// Refine never loses to greedy and ends at a point no single sensor can improve.
    #[test]
    fn refine_is_a_coordinate_optimum_at_least_as_good_as_greedy(seed in any::<u64>(), sensors in 2usize..=3,
                                                                 objects in 1usize..=3, form in forms()) {
        let Some(p) = problem(seed, sensors, objects, form, 1) else { return Ok(()) };
        let cpu = Cpu::default();
        let greedy = search::greedy(&cpu, &p, 1, &NoProgress).unwrap().ranked[0].clone();
        let refine = search::refine(&cpu, &p, 1, &NoProgress).unwrap().ranked[0].clone();
        prop_assert!(refine.scores.score >= greedy.scores.score);
        for (placement, score) in all_scores(&p) {
            let differs = placement.iter().zip(&refine.placement).filter(|(a, b)| a != b).count();
            if differs == 1 {
                prop_assert!(score <= refine.scores.score, "{placement:?} ({score}) beats refine's {:?}", refine.placement);
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    /// Stopped at any point, anytime exact search (and refine) returns a real
    /// placement with its true score, and a bound no placement beats; when
    /// it says optimal, it has exhaustive search's optimum.
    #[test]
    fn anytime_search_is_honest(seed in any::<u64>(), sensors in 2usize..=3, objects in 1usize..=3,
                                form in forms(), stop in 0usize..4, refine in any::<bool>()) {
        let Some(p) = problem(seed, sensors, objects, form, if sensors == 3 { 1 } else { 2 }) else { return Ok(()) };
        let all = all_scores(&p);
        let optimum = all.iter().map(|(_, s)| *s).fold(f64::NEG_INFINITY, f64::max);
        let now = std::time::Instant::now();
        // Passed at once (the search stops at its first clock read), soon, later, never.
        let deadline = [Some(now), Some(now + Duration::from_micros(50)), Some(now + Duration::from_micros(400)), None][stop];
        let search = if refine { search::Search::Refine } else { search::Search::Exact };
        let out = search::run_until(search, &Cpu::default(), &p, 1, search::Deadline(deadline), &NoProgress).unwrap();
        let got = &out.best.ranked[0];
        let truth = all.iter().find(|(pl, _)| *pl == got.placement).unwrap().1;
        let tol = 1e-12 * optimum.abs().max(1e-300);
        prop_assert!((got.scores.score - truth).abs() <= tol, "reported {} vs true {truth}", got.scores.score);
        prop_assert!(truth <= optimum + tol);
        let bound = out.bound.unwrap_or_else(|| Bounder::new(&p).upper_bound());
        prop_assert!(bound >= optimum - tol, "bound {bound} below the optimum {optimum} ({search:?}, stop {stop})");
        if out.optimal {
            prop_assert!((truth - optimum).abs() <= tol, "called optimal at {truth}, optimum {optimum}");
        }
        if search == search::Search::Exact && deadline.is_none() {
            prop_assert!(out.optimal);
        }
    }
}

/// A deadline stops a four-sensor search that would take far longer, and
/// the plan's gap is honest against the best placement known. How closely
/// the deadline is kept is a timing, measured by the benchmarks (`benches/`,
/// group `deadline`), not asserted here.
#[test]
fn deadlines_stop_the_search_and_the_gap_is_honest() {
    let s = random_scenario(3, &RandomSpec { sensors: 4, objects: 3, max_pitches: 4, form: ScoreForm::Paper });
    let engine = activesense::Engine::new(&s, activesense::BackendChoice::Cpu).unwrap();
    // Greedy always completes inside both: the floor of any answer.
    let greedy = engine.plan(search::Search::Greedy).unwrap();
    let total: u64 = (0..engine.problem().n_sensors()).map(|j| engine.problem().allowed(j).len() as u64).product();
    for seconds in [0.0, 0.05, 0.3] {
        for what in [search::Search::Exact, search::Search::Refine] {
            let plan = engine.plan_until(what, 1, search::Deadline::after(seconds).unwrap(), &NoProgress).unwrap();
            assert!(plan.scores.score >= greedy.scores.score, "{plan:?}");
            assert!(plan.upper_bound >= plan.scores.score && plan.gap >= 0.0, "{plan:?}");
            let gap = (plan.upper_bound - plan.scores.score) / plan.upper_bound.abs();
            assert!(plan.optimal || (plan.gap - gap).abs() <= 1e-12, "{} vs {gap}", plan.gap);
            if seconds == 0.0 {
                // A deadline that has passed stops the search at its first look at the clock.
                assert!(!plan.optimal && plan.evaluated < total, "{what:?} with a passed deadline: {plan:?}");
            }
        }
    }
    for bad in [-1.0, f64::NAN, f64::INFINITY, 1e30] {
        let e = search::Deadline::after(bad).unwrap_err().to_string();
        assert!(e.contains("deadline"), "{e}");
    }
    let e =
        engine.plan_until(search::Search::Greedy, 1, search::Deadline::after(1.0).unwrap(), &NoProgress).unwrap_err();
    assert!(e.to_string().contains("refine and exact"), "{e}");
}

#[test]
fn exact_search_on_three_cameras_matches_brute_force_and_prunes() {
    let s = activesense::Scenario::load("scenarios/three_cameras.json").unwrap();
    let p = Problem::new(&s).unwrap();
    let cpu = Cpu::default();
    let brute = search::exhaustive(&cpu, &p, 1, &NoProgress).unwrap();
    let start = search::refine(&cpu, &p, 1, &NoProgress).unwrap().ranked[0].scores.score;
    let (exact, stats) = search::exact(&Cpu::default(), &p, 1, start, &NoProgress).unwrap();
    assert_eq!(exact.ranked[0].placement, brute.ranked[0].placement);
    assert!(stats.evaluated < brute.evaluated / 4, "{stats:?}");
    assert!(Bounder::new(&p).upper_bound() >= brute.ranked[0].scores.score);
}

/// Two sensors on the cpu: exact search is the block-bounded whole-space
/// search (cheaper than the walk's preparation); the walk, asked for, finds
/// the same placement and prunes most of the space.
#[test]
fn exact_search_on_two_sensors_is_the_whole_space_search() {
    let p = Problem::new(&activesense::Scenario::load("scenarios/paper_tracking.json").unwrap()).unwrap();
    let cpu = Cpu::default();
    let brute = search::exhaustive(&cpu, &p, 3, &NoProgress).unwrap();
    let (exact, stats) = search::exact(&cpu, &p, 3, f64::NEG_INFINITY, &NoProgress).unwrap();
    assert_eq!(exact.ranked, brute.ranked);
    assert_eq!((stats.evaluated, stats.bounded), (729 * 729, 0));
    let (walked, stats) =
        search::branch_and_bound(&cpu, &p, 3, f64::NEG_INFINITY, Deadline::NONE, &NoProgress).unwrap();
    let placements =
        |b: &activesense::tracking::scorer::Best| b.ranked.iter().map(|r| r.placement.clone()).collect::<Vec<_>>();
    assert_eq!(placements(&walked), placements(&brute));
    // Most of the space: the walk's threads share their incumbent as they
    // go, so the count varies from run to run (117 369 to 137 052 of the
    // 531 441 placements in eight runs on two cores).
    assert!(stats.evaluated < 729 * 729 / 2 && stats.pruned > 0, "{stats:?}");
    // A backend without block bounds (the 4×4 Cholesky kernel) walks.
    let factor = Cpu::with_kernel(activesense::backend::cpu::Kernel::Factor);
    let (_, stats) = search::exact(&factor, &p, 1, f64::NEG_INFINITY, &NoProgress).unwrap();
    assert!(stats.bounded > 0, "{stats:?}");
}

#[test]
fn a_wrong_incumbent_is_an_error_not_a_panic() {
    let p = problem(5, 2, 2, ScoreForm::Log, 1).unwrap();
    for bad in [f64::INFINITY, f64::NAN, 1e300] {
        let e = search::exact(&Cpu::default(), &p, 1, bad, &NoProgress).unwrap_err().to_string();
        assert!(e.contains("incumbent"), "{bad}: {e}");
    }
}

/// More objects than the box tree takes (8) and more visibility patterns
/// than the groups keep apart (16): the fallbacks (no tree, one merged
/// group) still give exhaustive search's top-k, and the bound covers it.
#[test]
fn exact_search_with_many_objects_uses_the_fallback_bounds() {
    let mut seed = common::fresh_seed("exact_search_with_many_objects_uses_the_fallback_bounds");
    let mut checked = 0;
    while checked < 3 {
        seed = seed.wrapping_add(1);
        let Some(p) = problem(seed, 3, 10, ScoreForm::Log, 1) else { continue };
        checked += 1;
        let cpu = Cpu::default();
        let brute = search::exhaustive(&cpu, &p, 3, &NoProgress).unwrap();
        let (exact, _) = search::exact(&cpu, &p, 3, f64::NEG_INFINITY, &NoProgress).unwrap();
        let placements =
            |b: &activesense::tracking::scorer::Best| b.ranked.iter().map(|r| r.placement.clone()).collect::<Vec<_>>();
        assert_eq!(placements(&exact), placements(&brute), "seed {seed}");
        let best = brute.ranked[0].scores.score;
        assert!(Bounder::new(&p).upper_bound() >= best - 1e-9 * best.abs(), "seed {seed}");
    }
}

/// The node checks of [`node_bounds_cover_every_completion`] on `p` (three
/// or four sensors): every child bound, leaf screen and box-tree bound of
/// the root's and three of its children's nodes against the brute force.
fn node_bounds_hold(p: &Problem, thorough: bool, pareto: bool) -> Result<(), TestCaseError> {
    let sensors = p.n_sensors();
    // The best completion of every prefix of one and two sensors.
    let mut best_of: std::collections::HashMap<Vec<u32>, f64> = std::collections::HashMap::new();
    for (pl, s) in all_scores(p) {
        // The bound covers the placements a search may return (SPEC 1.7's allowed candidates).
        if !pl.iter().enumerate().all(|(j, &c)| p.is_allowed(j, c)) {
            continue;
        }
        for len in 1..=2 {
            let e = best_of.entry(pl[..len].to_vec()).or_insert(f64::NEG_INFINITY);
            *e = e.max(s);
        }
    }
    let b = Bounder::new(p);
    let mut buf = Vec::new();
    let (mut sum, mut kept) = (Vec::new(), Vec::new());
    let k0 = p.candidate_counts()[0] as u32;
    for c0 in [0u32, 13.min(k0 / 2), 26.min(k0 - 1)].into_iter().filter(|&c| p.is_allowed(0, c)) {
        let root = b.root();
        for (node, prefix) in [(root.clone(), vec![]), (b.child(&root, c0), vec![c0])] {
            let relax = b.relax(&node, thorough);
            // (A 3-D table has no box tree: its leaves' parents are bounded
            // by the relaxations alone.)
            let leaf = b.leaf_relax(&node);
            prop_assert_eq!(leaf.is_some(), node.depth + 2 == sensors && !p.wide());
            if let Some(light) = &leaf {
                // The leaf screen only drops children whose best completion is
                // below its threshold (here: each child's best in turn).
                let light = light.clone();
                let allowed = p.allowed(node.depth);
                let best_of_child = |c: u32| {
                    let mut fixed = prefix.clone();
                    fixed.push(c);
                    best_of.get(&fixed).copied().unwrap_or(f64::NEG_INFINITY)
                };
                for &t in allowed.iter() {
                    let t = best_of_child(t);
                    b.leaf_screen(&node, &light, t, &mut sum, &mut kept);
                    for (pos, &c) in allowed.iter().enumerate() {
                        if !kept.contains(&(pos as u32)) {
                            let best = best_of_child(c);
                            prop_assert!(best < t, "prefix {prefix:?} + {c}: screened out at {t}, best {best}");
                        }
                    }
                }
            }
            for &c in p.allowed(node.depth) {
                let bound = b.child_bound(&node, &relax, c, f64::NEG_INFINITY, pareto, &mut buf);
                let mut fixed = prefix.clone();
                fixed.push(c);
                let best = best_of.get(&fixed).copied().unwrap_or(f64::NEG_INFINITY);
                prop_assert!(bound >= best - 1e-9 * best.abs(), "prefix {fixed:?}: bound {bound} < best {best}");
                if let Some(light) = &leaf {
                    // The box tree never proves a leaf child below its own best
                    // completion, and what it proves is a bound.
                    for r in [light, &relax] {
                        let at_best = b.leaf_bound(&node, r, c, best);
                        prop_assert!(at_best.is_err(), "prefix {fixed:?} pruned at its best {best}");
                        let whole = at_best.unwrap_err();
                        prop_assert!(
                            whole >= best - 1e-9 * best.abs(),
                            "prefix {fixed:?}: root box {whole} < best {best}"
                        );
                        let above = best + 0.5 * best.abs().max(1e-300);
                        if let Ok(proved) = b.leaf_bound(&node, r, c, above) {
                            prop_assert!(
                                proved >= best - 1e-9 * best.abs() && proved < above,
                                "prefix {fixed:?}: tree bound {proved} vs best {best}"
                            );
                        }
                    }
                }
            }
        }
    }
    Ok(())
}

/// `scored` (the placements whose score a search computed) on every search
/// and backend: at most `evaluated`; all of them on the reference, the
/// factor kernel (which has no bounds) and the gpu; fewer on the lemma
/// kernel's exhaustive search of the paper's two cameras, whose blocks and
/// prefixes are bounded; and exact search's walk counts its leaves' scores
/// within its evaluated ones. Random scenarios of one to three sensors and
/// the three forms, and the shipped paper scenario.
#[test]
fn scored_counts_what_the_searches_score() {
    use activesense::backend::cpu::Kernel;
    let seed = common::fresh_seed("scored_counts_what_the_searches_score");
    let factor = Cpu { kernel: Kernel::Factor };
    let forms = [ScoreForm::Paper, ScoreForm::Log, ScoreForm::Constrained];
    for case in 0..12u64 {
        let Some(p) = problem(
            seed.wrapping_add(case),
            1 + (case % 3) as usize,
            1 + (case % 4) as usize,
            forms[(case % 3) as usize],
            if case % 3 == 2 { 1 } else { 2 },
        ) else {
            continue;
        };
        for s in [search::Search::Greedy, search::Search::Refine, search::Search::Exhaustive, search::Search::Exact] {
            // (The reference scores one placement at a time: two sensors at most.)
            let reference = activesense::backend::reference::Reference;
            let cpu = Cpu::default();
            let backends: Vec<(&str, &dyn Backend)> =
                if p.n_sensors() <= 2 { vec![("cpu", &cpu), ("reference", &reference)] } else { vec![("cpu", &cpu)] };
            for &(name, b) in &backends {
                let best = search::run(s, b, &p, 3, &NoProgress).unwrap();
                assert!(
                    best.scored <= best.evaluated && best.scored > 0,
                    "seed {seed} case {case} {s:?} {name}: {} of {}",
                    best.scored,
                    best.evaluated
                );
                if name == "reference" {
                    assert_eq!(best.scored, best.evaluated, "seed {seed} case {case} {s:?}");
                }
            }
        }
        let all = search::exhaustive(&factor, &p, 3, &NoProgress).unwrap();
        assert_eq!(all.scored, all.evaluated, "seed {seed} case {case}: the factor kernel has no bounds");
        if p.n_sensors() >= 3 {
            let (best, stats) =
                search::branch_and_bound(&Cpu::default(), &p, 2, f64::NEG_INFINITY, Deadline::NONE, &NoProgress)
                    .unwrap();
            assert!(
                stats.scored <= stats.evaluated && best.scored == stats.scored,
                "seed {seed} case {case}: {stats:?}"
            );
        }
    }
    let p = Problem::new(&activesense::Scenario::load("scenarios/paper_tracking.json").unwrap()).unwrap();
    let best = search::exhaustive(&Cpu::default(), &p, 1, &NoProgress).unwrap();
    assert!(best.scored < best.evaluated / 2, "{} of {} scored", best.scored, best.evaluated);
    #[cfg(feature = "gpu")]
    if let Some(g) = common::gpu_device() {
        let on = search::exhaustive(g, &p, 1, &NoProgress).unwrap();
        assert_eq!(on.scored, on.evaluated, "the device scores every placement");
    }
}
