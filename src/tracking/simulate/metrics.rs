//! How well a run tracked, from the truth and the estimates alone
//! (docs/design/reacquisition.md, "Metrics"):
//!
//! * **coverage**: per (step, object), whether its own track's estimate lies
//!   within the radius `r`, and whether some estimate does (the optimal
//!   assignment of estimates to objects, each estimate used once);
//! * **GOSPA** (Rahmathullah, García-Fernández and Svensson 2017) with
//!   `p = 2`, `α = 2` and cutoff `c`:
//!   `d² = min_γ Σ_{(i,j)∈γ} d(x_i, y_j)² + (c²/2)(|X| + |Y| − 2|γ|)`, over
//!   assignments `γ` of pairs closer than `c`; its localisation part is the
//!   first sum, its missed and false parts `c²/2` per unassigned object and
//!   estimate. The estimates are the tracks not declared lost.
//! * **identity switches**: an object's GOSPA-assigned track label changing
//!   from one label to another (gaps without an assignment are skipped);
//! * **object losses**: spells of at least [`LOSS_SPELL`] steps in which no
//!   estimate lies within the lost distance of the object; recovered when
//!   the spell ends before the run does, after as many steps as it lasted.

use crate::tracking::tracker::hungarian;

/// Steps without an estimate within the lost distance that make an object loss.
pub const LOSS_SPELL: usize = 5;

/// What one step scores.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepMetrics {
    /// Objects whose own track is healthy and within the radius.
    pub own_covered: u32,
    /// Objects with some healthy estimate within the radius (optimal assignment).
    pub any_covered: u32,
    /// GOSPA `d` (module docs).
    pub gospa: f64,
    /// Its localisation part `Σ d²` over the assigned pairs.
    pub localisation: f64,
    /// Objects left unassigned.
    pub missed: u32,
    /// Estimates left unassigned.
    pub false_tracks: u32,
}

fn distance(a: &[f64; 4], b: &[f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// The least-cost assignment of rows to columns of the `rows × cols`
/// matrix `cost`, padded square with `pad` for an unassigned row or column:
/// for each row, its column (`None`: unassigned).
fn assign(cost: &[f64], rows: usize, cols: usize, pad: f64) -> Vec<Option<usize>> {
    let size = rows.max(cols);
    if size == 0 {
        return Vec::new();
    }
    let mut square = vec![pad; size * size];
    for r in 0..rows {
        square[r * size..r * size + cols].copy_from_slice(&cost[r * cols..(r + 1) * cols]);
    }
    hungarian(&square, size).into_iter().take(rows).map(|c| (c < cols).then_some(c)).collect()
}

/// The step's metrics of `truth` against the tracks' `estimates` (`None`
/// for a lost track), and each object's GOSPA-assigned track label.
pub fn step_metrics(
    truth: &[[f64; 4]],
    estimates: &[Option<[f64; 2]>],
    radius: f64,
    cutoff: f64,
) -> (StepMetrics, Vec<Option<usize>>) {
    let labels: Vec<usize> = (0..estimates.len()).filter(|&k| estimates[k].is_some()).collect();
    let ys: Vec<[f64; 2]> = labels.iter().map(|&k| estimates[k].expect("filtered")).collect();
    let (n, m) = (truth.len(), ys.len());
    let d: Vec<f64> = truth.iter().flat_map(|x| ys.iter().map(move |y| distance(x, y))).collect();
    let own_covered = (0..n)
        .filter(|&i| estimates.get(i).copied().flatten().is_some_and(|y| distance(&truth[i], &y) <= radius))
        .count() as u32;
    let within: Vec<f64> = d.iter().map(|&v| if v <= radius { 0.0 } else { 1.0 }).collect();
    let any_covered = assign(&within, n, m, 1.0)
        .iter()
        .enumerate()
        .filter(|(i, c)| c.is_some_and(|c| d[i * m + c] <= radius))
        .count() as u32;
    let c2 = cutoff * cutoff;
    let cost: Vec<f64> = d.iter().map(|&v| (v * v).min(c2)).collect();
    let mut out = StepMetrics { own_covered, any_covered, ..StepMetrics::default() };
    let mut assigned = vec![None; n];
    let mut pairs = 0;
    for (i, c) in assign(&cost, n, m, 0.5 * c2).into_iter().enumerate() {
        if let Some(c) = c.filter(|&c| d[i * m + c] < cutoff) {
            out.localisation += d[i * m + c].powi(2);
            assigned[i] = Some(labels[c]);
            pairs += 1;
        }
    }
    out.missed = (n - pairs) as u32;
    out.false_tracks = (m - pairs) as u32;
    out.gospa = (out.localisation + 0.5 * c2 * (out.missed + out.false_tracks) as f64).sqrt();
    (out, assigned)
}

/// Spells of object loss in one object's per-step "some estimate within the
/// lost distance" flags (module docs): `(start, length, recovered)`.
pub fn loss_spells(covered: impl Iterator<Item = bool>) -> Vec<(usize, usize, bool)> {
    let mut out = Vec::new();
    let mut start = None;
    let mut last = 0;
    for (t, c) in covered.enumerate() {
        last = t;
        match (c, start) {
            (false, None) => start = Some(t),
            (true, Some(s)) => {
                if t - s >= LOSS_SPELL {
                    out.push((s, t - s, true));
                }
                start = None;
            }
            _ => {}
        }
    }
    if let Some(s) = start
        && last + 1 - s >= LOSS_SPELL
    {
        out.push((s, last + 1 - s, false));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// GOSPA against a brute-force minimum over every assignment, with
    /// each term as the formula of the module docs gives it.
    #[test]
    fn gospa_is_the_least_over_every_assignment() {
        use rand::RngExt;
        use rand_core::SeedableRng;
        let seed = crate::generate::test_seed("gospa_is_the_least_over_every_assignment");
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        for _ in 0..300 {
            let n = rng.random_range(0..4);
            let m = rng.random_range(0..5);
            let truth: Vec<[f64; 4]> = (0..n).map(|_| [rng.random(), rng.random(), 0.0, 0.0]).collect();
            let est: Vec<Option<[f64; 2]>> =
                (0..m).map(|_| (rng.random::<f64>() < 0.8).then(|| [rng.random(), rng.random()])).collect();
            let c = 0.05 + 0.5 * rng.random::<f64>();
            let (got, _) = step_metrics(&truth, &est, 0.1, c);
            let ys: Vec<[f64; 2]> = est.iter().flatten().copied().collect();
            // Every injective partial map from objects to estimates.
            let mut best = f64::INFINITY;
            let k = ys.len() + 1;
            for code in 0..k.pow(n as u32) {
                let map: Vec<Option<usize>> =
                    (0..n).map(|i| Some(code / k.pow(i as u32) % k).filter(|&j| j < ys.len())).collect();
                let mut used = vec![false; ys.len()];
                if !map.iter().flatten().all(|&j| !std::mem::replace(&mut used[j], true)) {
                    continue;
                }
                let mut total = 0.0;
                let mut pairs = 0;
                for (i, j) in map.iter().enumerate() {
                    match j {
                        Some(j) if distance(&truth[i], &ys[*j]) < c => {
                            total += distance(&truth[i], &ys[*j]).powi(2);
                            pairs += 1;
                        }
                        _ => {}
                    }
                }
                total += 0.5 * c * c * (n + ys.len() - 2 * pairs) as f64;
                best = best.min(total);
            }
            assert!((got.gospa * got.gospa - best).abs() < 1e-12, "seed {seed}: {} against {best}", got.gospa.powi(2));
            let parts = got.localisation + 0.5 * c * c * (got.missed + got.false_tracks) as f64;
            assert!((parts - best).abs() < 1e-12);
        }
    }

    #[test]
    fn coverage_counts_own_and_assigned_estimates() {
        let truth = [[0.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]];
        // Swapped labels: nobody's own track covers it, both are covered.
        let (m, labels) = step_metrics(&truth, &[Some([1.0, 0.01]), Some([0.0, 0.02])], 0.05, 0.1);
        assert_eq!((m.own_covered, m.any_covered, m.missed, m.false_tracks), (0, 2, 0, 0));
        assert_eq!(labels, vec![Some(1), Some(0)]);
        // One estimate near both: it covers one; a lost track covers nothing.
        let (m, _) = step_metrics(&truth, &[Some([0.5, 0.0]), None], 0.6, 0.1);
        assert_eq!((m.any_covered, m.missed, m.false_tracks), (1, 2, 1));
        assert!((m.gospa - (0.5f64 * 0.01 * 3.0).sqrt()).abs() < 1e-15);
    }

    #[test]
    fn loss_spells_need_five_steps_and_recover_when_they_end() {
        let f = |s: &str| loss_spells(s.chars().map(|c| c == '1'));
        assert_eq!(f("1100000111"), vec![(2, 5, true)]);
        assert_eq!(f("1100001111"), vec![]);
        assert_eq!(f("11000000"), vec![(2, 6, false)]);
    }
}
