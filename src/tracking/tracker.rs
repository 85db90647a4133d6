//! The multi-target tracker of paper Section IV: one extended Kalman filter
//! per object (eq. 3–7), association of unlabelled detections by the
//! Mahalanobis distance of eq. 13 with a gate (the matching of least total
//! distance by default, or the paper's smallest distance first), and the
//! fused update of eq. 32 as sequential scalar updates linearised at the
//! prediction (Joseph form, so the covariance stays symmetric positive definite).

use crate::model::motion::{matrix4, predict, symmetric_rows4};
use crate::scenario::Motion;
use nalgebra::{Matrix4, Vector4};

/// The 99% point of χ² with one degree of freedom: the default gate.
pub const GATE_CHI2_99: f64 = 6.634896601021214;

/// One object's filter state `x̂(t|t)`, `P(t|t)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Track {
    /// Estimate `[x, y, vx, vy]`.
    pub mean: [f64; 4],
    /// Covariance.
    pub cov: [[f64; 4]; 4],
}

impl Track {
    /// The prediction step (eq. 3–4 with the wall reflection of SPEC 1.1).
    pub fn predict(&mut self, dt: f64, motion: &Motion, walls: &[f64; 4]) {
        let (m, p) = predict(&self.mean, &self.cov, dt, motion, walls);
        self.mean = m;
        self.cov = p;
    }

    /// One scalar EKF update with measurement `z`, linearised at `at`
    /// (`h0 = h(at)`, gradient `grad` over the position, variance `r`): the
    /// innovation is `z − h0 − H (x̂ − at)`, so a sequence of these at the
    /// same `at` equals the fused update of eq. 32. Joseph form.
    pub fn update_scalar(&mut self, z: f64, h0: f64, grad: [f64; 2], r: f64, at: &[f64; 4]) {
        let g = self.gain(h0, grad, r, at);
        self.mean = (Vector4::from(self.mean) + g.k * (z - g.predicted)).into();
        self.cov = symmetric_rows4(&g.certain);
    }

    /// What one scalar measurement linearised at `at` gives this track: the
    /// predicted measurement `h0 + H (x̂ − at)`, the gain `K = P Hᵀ / S`
    /// (`S = H P Hᵀ + r`) and the posterior covariance of a certain
    /// detection in Joseph form, `(I − K H) P (I − K H)ᵀ + K r Kᵀ`.
    fn gain(&self, h0: f64, grad: [f64; 2], r: f64, at: &[f64; 4]) -> Gain {
        let h = Vector4::new(grad[0], grad[1], 0.0, 0.0);
        let p = matrix4(&self.cov);
        let ph = p * h;
        let s = h.dot(&ph) + r;
        let k = ph / s;
        let predicted = h0 + grad[0] * (self.mean[0] - at[0]) + grad[1] * (self.mean[1] - at[1]);
        let a = Matrix4::identity() - k * h.transpose();
        Gain { p, k, predicted, certain: a * p * a.transpose() + k * r * k.transpose() }
    }

    /// The hedged scalar update of [`crate::tracking::jpda`]: detections
    /// `z[k]`, each the track's object's with probability `beta[k]` (and
    /// none with `β_0 = 1 − Σ β_k`), linearised as [`Track::update_scalar`].
    /// With innovations `ν_k = z_k − h0 − H (x̂ − at)`, `ν̄ = Σ β_k ν_k`, the
    /// gain `K` and the plain posterior `P_c` (Joseph form) of one detection,
    ///
    /// `x̂ ← x̂ + K ν̄`, `P ← β_0 P + (1 − β_0) P_c + K (Σ β_k ν_k² − ν̄²) Kᵀ`,
    ///
    /// the moment-matched mixture of the hypotheses' posteriors. `P` stays
    /// positive definite: a convex combination of `P` and `P_c` plus a
    /// multiple of `K Kᵀ` that is not negative, since `ν̄² ≤ (Σ β_k) Σ β_k ν_k²
    /// ≤ Σ β_k ν_k²` (Cauchy–Schwarz); rounding's negative residue is dropped.
    /// A certain detection (`beta = [1]`) is exactly [`Track::update_scalar`].
    pub fn update_hedged(&mut self, z: &[f64], beta: &[f64], h0: f64, grad: [f64; 2], r: f64, at: &[f64; 4]) {
        let b: f64 = beta.iter().sum();
        if b <= 0.0 {
            return;
        }
        let Gain { p, k, predicted, certain } = self.gain(h0, grad, r, at);
        let nu: f64 = z.iter().zip(beta).map(|(z, b)| b * (z - predicted)).sum();
        let nu2: f64 = z.iter().zip(beta).map(|(z, b)| b * (z - predicted) * (z - predicted)).sum();
        self.mean = (Vector4::from(self.mean) + k * nu).into();
        let spread = (nu2 - nu * nu).max(0.0);
        self.cov = symmetric_rows4(&(p * (1.0 - b) + certain * b + k * k.transpose() * spread));
    }
}

/// [`Track::gain`]'s parts.
struct Gain {
    /// The track's covariance `P`.
    p: Matrix4<f64>,
    /// `K = P Hᵀ / S`.
    k: Vector4<f64>,
    /// The predicted measurement `h0 + H (x̂ − at)`.
    predicted: f64,
    /// The posterior covariance of a certain detection (Joseph form, not yet symmetrised).
    certain: Matrix4<f64>,
}

/// One detection's association: `Some(object)` or `None` when gated out.
pub type Assignment = Option<usize>;

/// Nearest-neighbour association of one sensor's detections `z` to the
/// tracks (eq. 13): `μ_ik = (z_k − h_i)² / S_i` with `S_i = H P Hᵀ + R`;
/// pairs are taken in order of increasing `μ`, each detection and each track
/// at most once, and pairs with `μ > gate` are never taken.
/// `predicted[i]` is `(h_i, S_i)`, or `None` for a track behind the camera.
pub fn associate(z: &[f64], predicted: &[Option<(f64, f64)>], gate: f64) -> Vec<Assignment> {
    let mut pairs = Vec::new();
    for (k, &zk) in z.iter().enumerate() {
        for (i, p) in predicted.iter().enumerate() {
            if let Some(mu) = gated_mu(zk, *p, gate) {
                pairs.push((mu, k, i));
            }
        }
    }
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    let mut out = vec![None; z.len()];
    let mut taken = vec![false; predicted.len()];
    for (_, k, i) in pairs {
        if out[k].is_none() && !taken[i] {
            out[k] = Some(i);
            taken[i] = true;
        }
    }
    out
}

/// `μ = (z − h)² / S` of eq. 13 for detection `z` and a track's predicted
/// `(h, S)`, or `None` when the track is behind the camera or `μ > gate`.
#[inline]
pub(crate) fn gated_mu(z: f64, predicted: Option<(f64, f64)>, gate: f64) -> Option<f64> {
    predicted.map(|(h, s)| (z - h) * (z - h) / s).filter(|&mu| mu <= gate)
}

/// How one sensor's detections are matched to the tracks; the cost of a
/// pair is `μ` of eq. 13 and pairs beyond the gate are never taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum Association {
    /// Pairs taken in order of increasing `μ` ([`associate`]): the paper's
    /// nearest neighbour.
    Nearest,
    /// Global nearest neighbour ([`associate_global`]): the matching of least
    /// total cost, an unmatched detection costing the gate (README, "Global
    /// association": lower mean error than [`Nearest`] under every score
    /// form, on two seeds).
    ///
    /// [`Nearest`]: Association::Nearest
    Global,
    /// Joint probabilistic data association ([`crate::tracking::jpda`]):
    /// each track updated with every gated detection by the probability
    /// that it is its object's, its covariance grown by their spread. The
    /// default (docs/results/identity: fewer identity switches, more
    /// coverage and lower GOSPA than [`Global`] on every geometry of the study).
    ///
    /// [`Global`]: Association::Global
    #[default]
    Jpda,
    /// Each detection to its own object's track, when that track is healthy
    /// and the detection within its gate: the simulator's truth, which no
    /// tracker has. Not a tracker but a bound for studies: what the loop
    /// does when association makes no mistake.
    Truth,
}

impl Association {
    /// The command-line and JSON name.
    pub fn name(self) -> &'static str {
        match self {
            Association::Nearest => "nearest",
            Association::Global => "global",
            Association::Jpda => "jpda",
            Association::Truth => "truth",
        }
    }

    /// Every rule, in the order the errors list them.
    pub const ALL: [Association; 4] =
        [Association::Jpda, Association::Global, Association::Nearest, Association::Truth];

    /// The matching of detections `z` to the tracks `predicted` (see
    /// [`associate`]) by this rule; `jpda` gives its most probable
    /// assignment (for a camera of half width 1) and `truth`, which needs
    /// the detections' origins, the global nearest neighbour's.
    pub fn associate(self, z: &[f64], predicted: &[Option<(f64, f64)>], gate: f64) -> Vec<Assignment> {
        match self {
            Association::Nearest => associate(z, predicted, gate),
            Association::Global | Association::Truth => associate_global(z, predicted, gate),
            Association::Jpda => crate::tracking::jpda::associate(z, predicted, gate, 1.0).map,
        }
    }
}

impl std::str::FromStr for Association {
    type Err = crate::Error;
    fn from_str(s: &str) -> crate::Result<Association> {
        Association::ALL.into_iter().find(|a| a.name() == s).ok_or_else(|| {
            crate::Error::invalid("association", format!("unknown rule {s:?}; expected jpda, global, nearest or truth"))
        })
    }
}

/// Global nearest-neighbour association: among the matchings of detections
/// `z` to tracks `predicted` (as in [`associate`]: each at most once, no
/// pair with `μ > gate`), the one that minimises `Σ μ` over the pairs plus
/// `gate` per unmatched detection, so a pair within the gate is never worse
/// than none. Solved as a square assignment problem of size `|z| + N` by the
/// Hungarian method (`O((|z| + N)³)`): detection rows against track
/// columns and one "unmatched" column per detection, with filler rows that
/// absorb the tracks left over at no cost.
pub fn associate_global(z: &[f64], predicted: &[Option<(f64, f64)>], gate: f64) -> Vec<Assignment> {
    let (d, n) = (z.len(), predicted.len());
    let size = d + n;
    // Dearer than every matching without it (all unmatched costs d·gate), so
    // the optimum never takes such an entry.
    let forbidden = 4.0 * gate * (size as f64 + 1.0) + 1.0;
    let mut cost = vec![0.0; size * size];
    for k in 0..d {
        for c in 0..size {
            cost[k * size + c] = if c < n {
                gated_mu(z[k], predicted[c], gate).unwrap_or(forbidden)
            } else if c - n == k {
                gate
            } else {
                forbidden
            };
        }
    }
    let col_of_row = hungarian(&cost, size);
    (0..d).map(|k| Some(col_of_row[k]).filter(|&c| c < n && cost[k * size + c] < forbidden)).collect()
}

/// The Hungarian method (Kuhn–Munkres with potentials, `O(size³)`) on the
/// row-major square `cost`: for each row, its column in a matching of least
/// total cost.
pub(crate) fn hungarian(cost: &[f64], size: usize) -> Vec<usize> {
    // 1-based potentials `u` (rows), `v` (columns); `row[j]`: the row matched
    // to column j (0: none); column 0 is the search's virtual start.
    let (mut u, mut v) = (vec![0.0; size + 1], vec![0.0; size + 1]);
    let (mut row, mut way) = (vec![0usize; size + 1], vec![0usize; size + 1]);
    for i in 1..=size {
        row[0] = i;
        let mut j0 = 0;
        let mut min_v = vec![f64::INFINITY; size + 1];
        let mut used = vec![false; size + 1];
        loop {
            used[j0] = true;
            let i0 = row[j0];
            let (mut delta, mut j1) = (f64::INFINITY, 0);
            for j in 1..=size {
                if !used[j] {
                    let reduced = cost[(i0 - 1) * size + j - 1] - u[i0] - v[j];
                    if reduced < min_v[j] {
                        min_v[j] = reduced;
                        way[j] = j0;
                    }
                    if min_v[j] < delta {
                        delta = min_v[j];
                        j1 = j;
                    }
                }
            }
            for j in 0..=size {
                if used[j] {
                    u[row[j]] += delta;
                    v[j] -= delta;
                } else {
                    min_v[j] -= delta;
                }
            }
            j0 = j1;
            if row[j0] == 0 {
                break;
            }
        }
        // Augment along the alternating path back to the start.
        loop {
            let j1 = way[j0];
            row[j0] = row[j1];
            j0 = j1;
            if j0 == 0 {
                break;
            }
        }
    }
    let mut col_of_row = vec![0; size];
    for j in 1..=size {
        col_of_row[row[j] - 1] = j - 1;
    }
    col_of_row
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scalar_update_matches_hand_computation() {
        // P = I, H = [1, 0, 0, 0], R = 1: K = [1/2, 0, 0, 0], x = z/2, P00 = 1/2.
        let mut t = Track {
            mean: [0.0; 4],
            cov: [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]],
        };
        let at = t.mean;
        t.update_scalar(2.0, 0.0, [1.0, 0.0], 1.0, &at);
        assert!((t.mean[0] - 1.0).abs() < 1e-15 && t.mean[1] == 0.0);
        assert!((t.cov[0][0] - 0.5).abs() < 1e-15 && t.cov[1][1] == 1.0);
        // Correlated prior: the update moves the correlated velocity too.
        let mut t = Track {
            mean: [0.0; 4],
            cov: [[2.0, 0.0, 1.0, 0.0], [0.0, 1.0, 0.0, 0.0], [1.0, 0.0, 2.0, 0.0], [0.0, 0.0, 0.0, 1.0]],
        };
        t.update_scalar(3.0, 0.0, [1.0, 0.0], 1.0, &[0.0; 4]);
        // S = 3, K = [2/3, 0, 1/3, 0]
        assert!((t.mean[0] - 2.0).abs() < 1e-14 && (t.mean[2] - 1.0).abs() < 1e-14);
        assert!((t.cov[0][0] - 2.0 / 3.0).abs() < 1e-14);
        assert!((t.cov[2][2] - (2.0 - 1.0 / 3.0)).abs() < 1e-14);
        assert!((t.cov[0][2] - 1.0 / 3.0).abs() < 1e-14 && t.cov[0][2] == t.cov[2][0]);
    }

    #[test]
    fn two_sequential_updates_equal_the_information_form_of_eq_32() {
        let p0 = [[0.04, 0.01, 0.0, 0.0], [0.01, 0.09, 0.0, 0.0], [0.0, 0.0, 0.5, 0.1], [0.0, 0.0, 0.1, 0.5]];
        let x0 = [0.3, 0.4, 0.1, -0.2];
        let (g1, r1, z1, h1) = ([1.5, -0.5], 0.01, 0.2, 0.1);
        let (g2, r2, z2, h2) = ([0.2, 2.0], 0.02, -0.3, -0.25);
        let mut t = Track { mean: x0, cov: p0 };
        t.update_scalar(z1, h1, g1, r1, &x0);
        t.update_scalar(z2, h2, g2, r2, &x0);
        // Information form: J = P⁻¹ + Σ HᵀH/R; J x = P⁻¹ x0 + Σ Hᵀ (z − h + H x0)/R.
        let (h1v, h2v) = (Vector4::new(g1[0], g1[1], 0.0, 0.0), Vector4::new(g2[0], g2[1], 0.0, 0.0));
        let info = matrix4(&p0).try_inverse().unwrap();
        let j = info + h1v * h1v.transpose() / r1 + h2v * h2v.transpose() / r2;
        let jp = j.try_inverse().unwrap();
        let jp: [[f64; 4]; 4] = std::array::from_fn(|r| std::array::from_fn(|c| jp[(r, c)]));
        for r in 0..4 {
            for c in 0..4 {
                assert!((jp[r][c] - t.cov[r][c]).abs() < 1e-12, "P[{r}][{c}]");
            }
        }
        let mut b = [0.0; 4];
        for r in 0..4 {
            b[r] = (0..4).map(|c| info[(r, c)] * x0[c]).sum();
        }
        for (g, r, z, h) in [(g1, r1, z1, h1), (g2, r2, z2, h2)] {
            let y = z - h + g[0] * x0[0] + g[1] * x0[1];
            b[0] += g[0] * y / r;
            b[1] += g[1] * y / r;
        }
        for r in 0..4 {
            let x: f64 = (0..4).map(|c| jp[r][c] * b[c]).sum();
            assert!((x - t.mean[r]).abs() < 1e-12, "x[{r}]");
        }
    }

    /// Total cost of a matching as [`associate_global`] counts it.
    fn matching_cost(z: &[f64], predicted: &[Option<(f64, f64)>], gate: f64, a: &[Assignment]) -> f64 {
        let mut taken = vec![false; predicted.len()];
        a.iter()
            .enumerate()
            .map(|(k, a)| match *a {
                None => gate,
                Some(i) => {
                    assert!(!taken[i], "track {i} taken twice in {a:?}");
                    taken[i] = true;
                    let (h, s) = predicted[i].expect("only tracks in front of the camera are matched");
                    let mu = (z[k] - h) * (z[k] - h) / s;
                    assert!(mu <= gate, "pair beyond the gate");
                    mu
                }
            })
            .sum()
    }

    /// Every matching of `d` detections to `n` tracks, by counting in base
    /// `n + 1` (digit `n`: unmatched) and keeping the injective ones.
    fn every_matching(d: usize, n: usize) -> Vec<Vec<Assignment>> {
        let mut out = Vec::new();
        for code in 0..(n + 1).pow(d as u32) {
            let a: Vec<Assignment> =
                (0..d).map(|k| Some(code / (n + 1).pow(k as u32) % (n + 1)).filter(|&i| i < n)).collect();
            let mut seen = vec![false; n];
            if a.iter().flatten().all(|&i| !std::mem::replace(&mut seen[i], true)) {
                out.push(a);
            }
        }
        out
    }

    /// The global association's cost is the least over every gated matching
    /// (brute force, fresh random detections and tracks every run, tracks
    /// behind the camera included), and never above the nearest-neighbour
    /// rule's, up to 40 detections and tracks.
    #[test]
    fn global_association_is_the_least_cost_matching() {
        use rand::RngExt;
        use rand_core::SeedableRng;
        let seed = crate::generate::test_seed("global_association_is_the_least_cost_matching");
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        for t in 0..400 {
            let (d, n) = if t < 300 { (rng.random_range(0..5), rng.random_range(0..5)) } else { (40, 40) };
            let predicted: Vec<Option<(f64, f64)>> = (0..n)
                .map(|_| {
                    (rng.random::<f64>() > 0.15).then(|| (rng.random::<f64>(), 0.001 + 0.01 * rng.random::<f64>()))
                })
                .collect();
            let z: Vec<f64> = (0..d).map(|_| rng.random::<f64>()).collect();
            let got = associate_global(&z, &predicted, GATE_CHI2_99);
            let cost = matching_cost(&z, &predicted, GATE_CHI2_99, &got);
            let nearest = matching_cost(&z, &predicted, GATE_CHI2_99, &associate(&z, &predicted, GATE_CHI2_99));
            assert!(cost <= nearest + 1e-9 * nearest, "seed {seed}: {cost} above nearest {nearest}");
            if d <= 4 {
                let best = every_matching(d, n)
                    .iter()
                    .filter(|a| {
                        a.iter().enumerate().all(|(k, a)| {
                            a.is_none_or(|i| {
                                predicted[i].is_some_and(|(h, s)| (z[k] - h) * (z[k] - h) / s <= GATE_CHI2_99)
                            })
                        })
                    })
                    .map(|a| matching_cost(&z, &predicted, GATE_CHI2_99, a))
                    .fold(f64::INFINITY, f64::min);
                assert!((cost - best).abs() <= 1e-9 * best.max(1.0), "seed {seed}: {cost} against the least {best}");
            }
        }
    }

    #[test]
    fn global_association_beats_smallest_distance_first() {
        // Tracks at 0 and 1 (S = 1). Smallest μ first pairs detection 0
        // (0.45) with track 0 (μ 0.2025) and leaves detection 1 (−0.5) track 1
        // (μ 2.25): 2.4525 in all; the global matching crosses them: 0.3025 +
        // 0.25.
        let predicted = [Some((0.0, 1.0)), Some((1.0, 1.0))];
        assert_eq!(associate(&[0.45, -0.5], &predicted, GATE_CHI2_99), vec![Some(0), Some(1)]);
        assert_eq!(associate_global(&[0.45, -0.5], &predicted, GATE_CHI2_99), vec![Some(1), Some(0)]);
        // A detection beyond every gate stays unmatched; so do tracks behind the camera.
        assert_eq!(associate_global(&[5.0, 0.1], &[None, Some((0.1, 0.01))], GATE_CHI2_99), vec![None, Some(1)]);
        assert_eq!(associate_global(&[], &predicted, GATE_CHI2_99), vec![]);
        assert_eq!(associate_global(&[0.3], &[], GATE_CHI2_99), vec![None]);
        assert_eq!("global".parse::<Association>().unwrap(), Association::Global);
        assert!("hungarian".parse::<Association>().unwrap_err().to_string().contains("association"));
        for a in Association::ALL {
            assert_eq!(a.name().parse::<Association>().unwrap(), a);
        }
        assert_eq!(Association::default(), Association::Jpda);
    }

    #[test]
    fn crossing_targets_are_associated_by_smallest_distance_first() {
        // Two tracks close together; detection 0 is nearest to track 1 and
        // detection 1 nearest to track 1 too, but farther: it gets track 0.
        let predicted = [Some((0.0, 0.01)), Some((0.1, 0.01))];
        let a = associate(&[0.09, 0.06], &predicted, GATE_CHI2_99);
        assert_eq!(a, vec![Some(1), Some(0)]);
        // Gate: a detection far from everything is left unassociated.
        let a = associate(&[5.0, 0.0], &predicted, GATE_CHI2_99);
        assert_eq!(a, vec![None, Some(0)]);
        // A track behind the camera takes nothing.
        let a = associate(&[0.1], &[None, Some((0.1, 0.01))], GATE_CHI2_99);
        assert_eq!(a, vec![Some(1)]);
    }
}
