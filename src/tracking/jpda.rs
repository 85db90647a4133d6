//! Joint probabilistic data association (beyond the paper; Fortmann,
//! Bar-Shalom & Scheffe 1983): instead of committing each camera's
//! detections to the tracks of one matching (eq. 13's nearest neighbour),
//! each track is updated with every detection in its gate, in proportion to
//! the probability that the detection is its object's over every feasible
//! joint assignment, and its covariance grows by the spread of those
//! innovations ([`Track::update_hedged`]). Where two objects' predicted
//! measurements overlap in one image, their tracks hedge between the
//! detections instead of one taking the other's (docs/results/identity).
//!
//! A joint assignment `a` of one camera's detections `z_k` to the tracks'
//! predictions `(h_i, S_i)` takes each detection and each track at most once
//! and no pair beyond the gate (`μ_ik = (z_k − h_i)² / S_i ≤ gate`, eq. 13).
//! Its probability is
//!
//! `P(a) ∝ Π_{(k,i) ∈ a} P_D N(z_k; h_i, S_i) · Π_{k unassigned} λ · Π_{i in view, unassigned} (1 − P_D)`,
//!
//! the standard model: a track whose prediction lies in the view
//! (`|h_i| ≤ w`) is detected with probability `P_D`
//! ([`DETECTION_PROBABILITY`], the search densities' value), and a detection
//! no track explains (a lost object's) is uniform over the image, `λ = 1/(2w)`
//! per unit of image coordinate. The marginal `β_ki` sums `P(a)` over the
//! assignments that pair `k` with `i`. The assignment of greatest
//! probability decides what the rest of the loop sees as claimed, updated
//! and confused.
//!
//! Detections and tracks fall into clusters (connected by gated pairs);
//! assignments factor over them, so each is enumerated alone. A cluster of
//! more than [`MAX_HYPOTHESES`] assignments (7 detections and 7 tracks in
//! one gate) is associated by the global nearest neighbour instead, with its
//! pairs' probabilities 0 or 1.

use crate::tracking::reacquire::DETECTION_PROBABILITY;
#[cfg(doc)]
use crate::tracking::tracker::Track;
use crate::tracking::tracker::{Assignment, associate_global, gated_mu};

/// Assignments one cluster may have before it is associated by the global
/// nearest neighbour instead (6 detections against 6 tracks have 13 327).
pub const MAX_HYPOTHESES: usize = 1 << 14;

/// One camera's association by [`associate`].
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// The assignment of greatest probability.
    pub map: Vec<Assignment>,
    /// `beta[k][i]`: the probability that detection `k` is track `i`'s object's.
    pub beta: Vec<Vec<f64>>,
}

/// `−2 ln` of the weights of the model (module docs), so that an
/// assignment's cost is the sum of its parts' and its probability
/// `∝ exp(−cost / 2)`.
struct Costs {
    /// Per detection and track: the pair's cost, `None` beyond the gate or
    /// behind the camera.
    pair: Vec<Vec<Option<f64>>>,
    /// A detection left unassigned: `−2 ln λ`.
    unassigned: f64,
    /// Per track: left without a detection (`−2 ln(1 − P_D)` in view, 0 out of it).
    missed: Vec<f64>,
}

/// JPDA of detections `z` to the tracks' predictions `predicted[i] = (h_i, S_i)`
/// (`None` behind the camera) for a camera of half width `half_width`, gated
/// at `gate` (module docs).
pub fn associate(z: &[f64], predicted: &[Option<(f64, f64)>], gate: f64, half_width: f64) -> Joint {
    let (d, n) = (z.len(), predicted.len());
    // −2 ln(P_D N(z; h, S)) = μ + ln(2π S) − 2 ln P_D.
    let pair = (0..d)
        .map(|k| {
            (0..n)
                .map(|i| {
                    let (_, s) = predicted[i]?;
                    gated_mu(z[k], predicted[i], gate)
                        .map(|mu| mu + (std::f64::consts::TAU * s).ln() - 2.0 * DETECTION_PROBABILITY.ln())
                })
                .collect()
        })
        .collect();
    let missed_in_view = -2.0 * (1.0 - DETECTION_PROBABILITY).ln();
    let missed = predicted
        .iter()
        .map(|p| if p.is_some_and(|(h, _)| h.abs() <= half_width) { missed_in_view } else { 0.0 })
        .collect();
    let costs = Costs { pair, unassigned: 2.0 * (2.0 * half_width).ln(), missed };
    let mut joint = Joint { map: vec![None; d], beta: vec![vec![0.0; n]; d] };
    for (dets, tracks) in clusters(&costs.pair, n) {
        if !enumerate(&costs, &dets, &tracks, &mut joint) {
            // Too many assignments: the cluster's global nearest neighbour.
            let sub_z: Vec<f64> = dets.iter().map(|&k| z[k]).collect();
            let sub_p: Vec<Option<(f64, f64)>> = tracks.iter().map(|&i| predicted[i]).collect();
            for (a, &k) in associate_global(&sub_z, &sub_p, gate).into_iter().zip(&dets) {
                joint.map[k] = a.map(|c| tracks[c]);
                if let Some(i) = joint.map[k] {
                    joint.beta[k][i] = 1.0;
                }
            }
        }
    }
    joint
}

/// The connected clusters of detections and tracks linked by gated pairs
/// (each as its detections and its tracks, ascending); tracks with no gated
/// detection and detections with no gated track are left out (they have one
/// assignment: none).
fn clusters(pair: &[Vec<Option<f64>>], n: usize) -> Vec<(Vec<usize>, Vec<usize>)> {
    let d = pair.len();
    // Union-find over detections 0..d and tracks d..d+n.
    let mut parent: Vec<usize> = (0..d + n).collect();
    fn root(parent: &mut [usize], mut x: usize) -> usize {
        while parent[x] != x {
            parent[x] = parent[parent[x]];
            x = parent[x];
        }
        x
    }
    for (k, row) in pair.iter().enumerate() {
        for (i, c) in row.iter().enumerate() {
            if c.is_some() {
                let (a, b) = (root(&mut parent, k), root(&mut parent, d + i));
                parent[a.max(b)] = a.min(b);
            }
        }
    }
    let linked =
        |x: usize| if x < d { pair[x].iter().any(Option::is_some) } else { pair.iter().any(|r| r[x - d].is_some()) };
    let mut out: Vec<(usize, Vec<usize>, Vec<usize>)> = Vec::new();
    for x in (0..d + n).filter(|&x| linked(x)) {
        let r = root(&mut parent, x);
        let slot = match out.iter().position(|c| c.0 == r) {
            Some(s) => s,
            None => {
                out.push((r, Vec::new(), Vec::new()));
                out.len() - 1
            }
        };
        if x < d { out[slot].1.push(x) } else { out[slot].2.push(x - d) }
    }
    out.into_iter().map(|(_, dets, tracks)| (dets, tracks)).collect()
}

/// Enumerates every assignment of one cluster (depth first over its
/// detections, "unassigned" before the tracks in ascending order), writing
/// its marginals and its assignment of least cost (the first found among
/// equals) into `joint`; `false`, with `joint` untouched, when the cluster
/// has more than [`MAX_HYPOTHESES`] assignments.
fn enumerate(costs: &Costs, dets: &[usize], tracks: &[usize], joint: &mut Joint) -> bool {
    let mut found: Vec<(f64, Vec<Option<usize>>)> = Vec::new();
    let mut current = vec![None; dets.len()];
    let mut taken = vec![false; tracks.len()];
    if !descend(costs, dets, tracks, 0, 0.0, &mut current, &mut taken, &mut found) {
        return false;
    }
    let least = found.iter().map(|f| f.0).fold(f64::INFINITY, f64::min);
    let best = found.iter().position(|f| f.0 == least).expect("a cluster has at least the empty assignment");
    // Weights relative to the most probable assignment: in (0, 1], so the
    // sum lies in [1, MAX_HYPOTHESES] and neither overflows nor underflows
    // to 0.
    let mut total = 0.0;
    let mut beta = vec![vec![0.0; tracks.len()]; dets.len()];
    for (cost, a) in &found {
        let w = (-0.5 * (cost - least)).exp();
        total += w;
        for (r, c) in a.iter().enumerate() {
            if let Some(c) = *c {
                beta[r][c] += w;
            }
        }
    }
    for (r, &k) in dets.iter().enumerate() {
        joint.map[k] = found[best].1[r].map(|c| tracks[c]);
        for (c, &i) in tracks.iter().enumerate() {
            joint.beta[k][i] = beta[r][c] / total;
        }
    }
    true
}

/// The depth-first step of [`enumerate`] at the cluster's detection `r`;
/// `false` once more than [`MAX_HYPOTHESES`] assignments are found.
#[allow(clippy::too_many_arguments)]
fn descend(
    costs: &Costs,
    dets: &[usize],
    tracks: &[usize],
    r: usize,
    cost: f64,
    current: &mut [Option<usize>],
    taken: &mut [bool],
    found: &mut Vec<(f64, Vec<Option<usize>>)>,
) -> bool {
    if r == dets.len() {
        if found.len() == MAX_HYPOTHESES {
            return false;
        }
        let missed: f64 = (0..tracks.len()).filter(|&c| !taken[c]).map(|c| costs.missed[tracks[c]]).sum();
        found.push((cost + missed, current.to_vec()));
        return true;
    }
    current[r] = None;
    if !descend(costs, dets, tracks, r + 1, cost + costs.unassigned, current, taken, found) {
        return false;
    }
    for c in 0..tracks.len() {
        let Some(pair) = costs.pair[dets[r]][tracks[c]] else { continue };
        if taken[c] {
            continue;
        }
        (taken[c], current[r]) = (true, Some(c));
        let more = descend(costs, dets, tracks, r + 1, cost + pair, current, taken, found);
        (taken[c], current[r]) = (false, None);
        if !more {
            return false;
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tracking::tracker::Track;
    use rand::RngExt;
    use rand_core::SeedableRng;

    /// Every assignment of `d` detections to `n` tracks with no pair beyond
    /// the gate, by counting in base `n + 1` (digit `n`: unassigned).
    fn every_assignment(z: &[f64], predicted: &[Option<(f64, f64)>], gate: f64) -> Vec<Vec<Assignment>> {
        let (d, n) = (z.len(), predicted.len());
        (0..(n + 1).pow(d as u32))
            .map(|code| (0..d).map(|k| Some(code / (n + 1).pow(k as u32) % (n + 1)).filter(|&i| i < n)).collect())
            .filter(|a: &Vec<Assignment>| {
                let mut seen = vec![false; n];
                a.iter().enumerate().all(|(k, a)| {
                    a.is_none_or(|i| {
                        !std::mem::replace(&mut seen[i], true)
                            && predicted[i].is_some_and(|(h, s)| (z[k] - h) * (z[k] - h) / s <= gate)
                    })
                })
            })
            .collect()
    }

    /// The model's probability of one assignment, up to the common factor,
    /// written from the formula of the module docs (densities, not costs).
    fn weight(z: &[f64], predicted: &[Option<(f64, f64)>], w: f64, a: &[Assignment]) -> f64 {
        let pd = DETECTION_PROBABILITY;
        let mut p = 1.0;
        for (k, a) in a.iter().enumerate() {
            p *= match *a {
                Some(i) => {
                    let (h, s) = predicted[i].unwrap();
                    pd * (-(z[k] - h) * (z[k] - h) / (2.0 * s)).exp() / (std::f64::consts::TAU * s).sqrt()
                }
                None => 1.0 / (2.0 * w),
            };
        }
        for (i, p_i) in predicted.iter().enumerate() {
            if p_i.is_some_and(|(h, _)| h.abs() <= w) && !a.contains(&Some(i)) {
                p *= 1.0 - pd;
            }
        }
        p
    }

    /// The marginals and the most probable assignment against the brute
    /// force over every assignment, on fresh random detections and tracks
    /// every run (tracks behind the camera and out of view included, gates
    /// shared so that clusters form and merge).
    #[test]
    fn marginals_are_the_brute_force_over_every_assignment() {
        let seed = crate::generate::test_seed("marginals_are_the_brute_force_over_every_assignment");
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let gate = crate::tracking::tracker::GATE_CHI2_99;
        for _ in 0..300 {
            let (d, n) = (rng.random_range(0..5), rng.random_range(0..5));
            let w = 0.5 + rng.random::<f64>();
            let predicted: Vec<Option<(f64, f64)>> = (0..n)
                .map(|_| {
                    (rng.random::<f64>() > 0.15)
                        .then(|| (1.4 * rng.random::<f64>() - 0.2, 1e-3 + 0.05 * rng.random::<f64>()))
                })
                .collect();
            let z: Vec<f64> = (0..d).map(|_| rng.random::<f64>()).collect();
            let got = associate(&z, &predicted, gate, w);
            let all = every_assignment(&z, &predicted, gate);
            let weights: Vec<f64> = all.iter().map(|a| weight(&z, &predicted, w, a)).collect();
            let total: f64 = weights.iter().sum();
            for k in 0..d {
                for i in 0..n {
                    let want: f64 =
                        all.iter().zip(&weights).filter(|(a, _)| a[k] == Some(i)).map(|(_, w)| w).sum::<f64>() / total;
                    assert!(
                        (got.beta[k][i] - want).abs() <= 1e-12,
                        "seed {seed}: β[{k}][{i}] {} against {want}",
                        got.beta[k][i]
                    );
                }
                assert!(got.beta[k].iter().sum::<f64>() <= 1.0 + 1e-12);
            }
            let most = weights.iter().cloned().fold(0.0, f64::max);
            let map = all.iter().position(|a| *a == got.map).expect("the assignment is feasible");
            assert!(weights[map] >= most * (1.0 - 1e-12), "seed {seed}: {:?} is not the most probable", got.map);
        }
    }

    /// Seven detections in seven overlapping gates have more assignments
    /// than [`MAX_HYPOTHESES`]: the cluster is associated by the global
    /// nearest neighbour, with its probabilities 0 or 1, while a far
    /// cluster beside it keeps its hedged probabilities.
    #[test]
    fn a_cluster_past_the_limit_is_the_global_nearest_neighbour() {
        let gate = crate::tracking::tracker::GATE_CHI2_99;
        let mut predicted: Vec<Option<(f64, f64)>> = (0..7).map(|i| Some((0.001 * i as f64, 1e-4))).collect();
        let mut z: Vec<f64> = (0..7).map(|k| 0.001 * k as f64 + 0.0002).collect();
        predicted.extend([Some((0.5, 1e-4)), Some((0.51, 1e-4))]);
        z.extend([0.505, 0.506]);
        let got = associate(&z, &predicted, gate, 1.0);
        let global = associate_global(&z[..7], &predicted[..7], gate);
        assert_eq!(got.map[..7], global[..]);
        for k in 0..7 {
            for i in 0..9 {
                assert_eq!(got.beta[k][i], if global[k] == Some(i) { 1.0 } else { 0.0 });
            }
        }
        assert!(got.beta[7][7] > 0.05 && got.beta[7][8] > 0.05, "{:?}", got.beta[7]);
        assert!((got.beta[7][7] + got.beta[8][7] - 1.0).abs() < 0.2);
    }

    /// With one detection per track and far apart gates, every marginal is
    /// near 0 or 1 and the most probable assignment is the nearest
    /// neighbour's; with two tracks on one spot, the two detections are
    /// shared half and half.
    #[test]
    fn clear_detections_are_certain_and_overlapping_ones_shared() {
        let gate = crate::tracking::tracker::GATE_CHI2_99;
        let predicted = [Some((0.0, 1e-4)), Some((0.5, 1e-4))];
        let got = associate(&[0.001, 0.499], &predicted, gate, 1.0);
        assert_eq!(got.map, vec![Some(0), Some(1)]);
        assert!(got.beta[0][0] > 0.99 && got.beta[1][1] > 0.99);
        let same = [Some((0.2, 1e-4)), Some((0.2, 1e-4))];
        let got = associate(&[0.199, 0.201], &same, gate, 1.0);
        for k in 0..2 {
            for i in 0..2 {
                assert!((got.beta[k][i] - 0.5).abs() < 1e-3, "{:?}", got.beta);
            }
        }
        assert_eq!(associate(&[], &same, gate, 1.0).map, Vec::<Assignment>::new());
        assert_eq!(associate(&[0.3], &[], gate, 1.0).map, vec![None]);
    }

    /// The hedged update is the moment-matched mixture of the hypotheses'
    /// posteriors (Bar-Shalom's derivation of the PDA update): "no
    /// detection" keeps the prediction with probability `β_0`, detection
    /// `k` gives the Kalman posterior with probability `β_k`, each computed
    /// here by the information form; and a certain detection is the plain
    /// update.
    #[test]
    fn the_hedged_update_is_the_moment_matched_mixture() {
        use crate::model::motion::matrix4;
        use nalgebra::{Matrix4, Vector4};
        let seed = crate::generate::test_seed("the_hedged_update_is_the_moment_matched_mixture");
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        for _ in 0..200 {
            let a = Matrix4::from_fn(|_, _| rng.random::<f64>() - 0.5);
            let p0 = a * a.transpose() * 0.05 + Matrix4::identity() * 1e-3;
            let cov: [[f64; 4]; 4] = std::array::from_fn(|r| std::array::from_fn(|c| 0.5 * (p0[(r, c)] + p0[(c, r)])));
            let mean: [f64; 4] = std::array::from_fn(|_| rng.random::<f64>());
            let at: [f64; 4] = std::array::from_fn(|r| mean[r] + 0.01 * (rng.random::<f64>() - 0.5));
            let (grad, r, h0) =
                ([rng.random::<f64>() - 0.5, rng.random::<f64>() - 0.5], 1e-3 + rng.random::<f64>() * 1e-2, 0.1);
            let z: Vec<f64> = (0..3).map(|_| h0 + 0.2 * (rng.random::<f64>() - 0.5)).collect();
            let raw: Vec<f64> = (0..4).map(|_| rng.random::<f64>()).collect();
            let sum: f64 = raw.iter().sum();
            let beta: Vec<f64> = raw[..3].iter().map(|b| b / sum).collect();
            let b0 = raw[3] / sum;
            let mut got = Track { mean, cov };
            got.update_hedged(&z, &beta, h0, grad, r, &at);
            // Each hypothesis's posterior in the information form.
            let h = Vector4::new(grad[0], grad[1], 0.0, 0.0);
            let info = matrix4(&cov).try_inverse().unwrap() + h * h.transpose() / r;
            let post_cov = info.try_inverse().unwrap();
            let x0 = Vector4::from(mean);
            let posts: Vec<Vector4<f64>> = z
                .iter()
                .map(|&zk| {
                    let y = zk - h0 + h.dot(&Vector4::from(at));
                    post_cov * (matrix4(&cov).try_inverse().unwrap() * x0 + h * y / r)
                })
                .collect();
            let xbar = x0 * b0 + posts.iter().zip(&beta).map(|(x, b)| x * *b).sum::<Vector4<f64>>();
            let spread = |x: &Vector4<f64>| (x - xbar) * (x - xbar).transpose();
            let want = (matrix4(&cov) + spread(&x0)) * b0
                + posts.iter().zip(&beta).map(|(x, b)| (post_cov + spread(x)) * *b).sum::<Matrix4<f64>>();
            for i in 0..4 {
                assert!((got.mean[i] - xbar[i]).abs() <= 1e-10, "seed {seed}: mean[{i}]");
                for j in 0..4 {
                    assert!(
                        (got.cov[i][j] - want[(i, j)]).abs() <= 1e-10 * want.abs().max(),
                        "seed {seed}: P[{i}][{j}]"
                    );
                }
            }
            // One certain detection: exactly the plain update.
            let (mut hedged, mut plain) = (Track { mean, cov }, Track { mean, cov });
            hedged.update_hedged(&z[..1], &[1.0], h0, grad, r, &at);
            plain.update_scalar(z[0], h0, grad, r, &at);
            assert_eq!(hedged, plain);
        }
    }
}
