//! Certified upper bounds on the score `I` (eq. 20) of every completion of a
//! partial placement: the pruning test of exact branch-and-bound search and
//! the `upper_bound` returned with every plan.
//!
//! In whitened form (see [`crate::tracking::problem::ObjectEntry`]) object `i`'s
//! information after a placement is `ln det J_i = ln det P_i⁻¹ + ln det M_i`
//! with `M_i = I₂ + Σ_j W_ij(c_j)`, each `W_ij = w wᵀ ⪰ 0`. Two facts give
//! the bound:
//!
//! 1. **Submodularity of `ln det`.** Adding `W` to `M` gains
//!    `g(W | M) = ln det(M + W) − ln det M = ln(1 + wᵀ M⁻¹ w)`, and this gain
//!    only shrinks as `M` grows (`M ⪯ M'` ⇒ `M'⁻¹ ⪯ M⁻¹`). So with sensors
//!    `F` still free at a node whose fixed sensors give `M⁰`,
//!    `ln det M_i(s) ≤ ln det M⁰_i + Σ_{j∈F} g(W_ij(c_j) | M⁰_i)` for every
//!    completion `s`.
//! 2. **Monotonicity of the score.** `E_all = 1/Σ_i 1/E_i` and `ln E_all`
//!    increase with every `ln E_i` (eq. 19), and `E_a = −Σ_j 1/D_j` is a sum
//!    of one term per sensor (eq. 16), so `I = φ(ln E) + λ Σ_j e_j(c_j)`
//!    increases in every coordinate of the vector
//!    `(g_0j, …, g_{N−1,j}, e_j)` of each free sensor.
//!
//! Two relaxations of a node follow, and a subtree is bounded by the smaller.
//!
//! **Lagrangian (entropy) bound.** `ln E_all = −ln Σ_i e^{−ln E_i}` is a
//! log-sum-exp, so for every weight vector `α` in the simplex
//! `ln E_all ≤ Σ_i α_i ln E_i − H(α)` (`H` the entropy; equality at
//! `α = softmax(−ln E)`). With fixed `α` the right side is a sum of one term
//! per sensor, so its maximum over placements is the sum of per-sensor
//! maxima of `αᵀ g_j(c)` (plus `λ e_j(c)` in the log form). Any `α` gives a
//! valid bound; each node chooses its own by entropic mirror descent, and
//! its children then cost `O(N)` each. In the paper form the association
//! term is bounded separately (`λ Σ_j max_c e_j`).
//!
//! **Pareto bound.** Each free sensor but the last
//! by its coordinate-wise best vector (the best gain for each object and the
//! best `e_j`, possibly from different candidates), and the last free sensor
//! by the exact maximum over its **Pareto set** of such vectors: every
//! candidate not dominated by another in all coordinates. A child (one more
//! sensor fixed) is bounded by fixing that sensor exactly and relaxing the
//! rest with the parent's `M⁰` (valid by fact 1, since the child's `M⁰` is
//! larger).
//!
//! **Exact last-sensor bound.** A child whose subtree is one free sensor
//! (the last) is the most numerous node and the loosest under the two
//! relaxations above: they measure the last sensor's gain against the
//! parent's `M⁰`, so a view that triangulates with the sensor just fixed is
//! counted as if that sensor were absent (sampled on a random four-camera
//! scenario, the surviving leaves' true maxima were 0.1–0.7 of the bound's
//! threshold). For 2 × 2 information the determinant lemma is exact against
//! the child's own `M' = M⁰ + W_j(c)`:
//! `det(M' + w wᵀ) = det M' + wᵀ adj(M') w`, and `q(w) = wᵀ adj(M') w` is a
//! convex quadratic form of `w` (`adj M' ⪰ 0`). Its maximum over a set of
//! candidates is therefore attained at a vertex of the convex hull of their
//! `±w` (a convex function is maximised over a polytope at a vertex), so
//! each object's best gain over a set of candidates costs one quadratic form
//! per hull vertex, the hulls computed once per problem. The last sensor's
//! candidates are grouped by which objects they see (`w ≠ 0`): a group's
//! bound is the score with every object's exact best gain within the group
//! (still possibly from different candidates), and the child's bound is the
//! maximum over groups. It is never above the one-point relaxation (each
//! gain is against the larger `M'`, each maximum over a subset).
//!
//! **Cauchy–Binet bound.** With two or more sensors `F` free after the
//! child, the same exactness extends: for 2 × 2 matrices
//! `det(A + B) = det A + tr(adj(A) B) + det B`, and by Cauchy–Binet
//! `det Σ_j w_j w_jᵀ = Σ_{a<b} (w_a × w_b)²`, so
//! `det(M' + Σ_{j∈F} w_j w_jᵀ) = det M' + Σ_j q(w_j) + Σ_{a<b} (w_a × w_b)²`
//! exactly. Each term is bounded by its own maximum: `q` over sensor `j`'s
//! hull vertices as above, and `(w_a × w_b)²` (`|w_a × w_b|` is linear in
//! each argument) over pairs of the two sensors' hull vertices, once per
//! problem. Unlike the trace bound's cross term it charges the free sensors
//! for triangulating with each other, not for what the fixed sensors
//! already measure.

mod box_tree;
mod hull;
mod node;
mod relaxation;
mod wide;

use crate::tracking::problem::Problem;
use box_tree::BoxTree;
pub(crate) use box_tree::{median_split, widest_feature};
use hull::{Hull, groups, pareto_front, patterns};
#[cfg(test)]
use hull::{axes, hull_vertices};
pub use node::Node;
use node::{det2, gain};
use wide::{WideGroup, wide_groups};

/// Relative safety margin applied before pruning: a bound computed in f64
/// may sit a few ulps below the true value of the best completion.
pub const PRUNE_MARGIN: f64 = 1e-9;

/// How far a bound computed in f64 may lie below the best completion's
/// score in any of the project's arithmetics: [`PRUNE_MARGIN`] of `score`,
/// or the problem's [`crate::tracking::problem::Rounding::slack`] where
/// that is more (the leaves' scores and the bound's round differently).
#[inline]
pub fn margin(problem: &Problem, score: f64) -> f64 {
    (PRUNE_MARGIN * score.abs()).max(problem.rounding().slack(score))
}

/// `bound` rounded outward by [`margin`] (at least the smallest positive
/// normal number): a certificate that holds in every arithmetic.
pub fn outward(problem: &Problem, bound: f64) -> f64 {
    bound + margin(problem, bound).max(f64::MIN_POSITIVE)
}

/// A Pareto set larger than this is replaced by its coordinate-wise maximum
/// (one point, still a valid bound, looser).
const MAX_PARETO: usize = 256;

/// More visibility patterns than this among the last sensor's candidates
/// (possible only with many objects) are merged into one group.
const MAX_GROUPS: usize = 16;

/// Candidates of the last sensor that see the same objects (see the module
/// docs, exact last-sensor bound).
#[derive(Debug, Clone)]
struct Group {
    /// Per object, the [`Hull`] of the group's entries (empty when none
    /// sees it).
    hull: Vec<Hull>,
    /// The group's largest `e_j(c)`.
    e_max: f64,
}

/// The relaxation of a node's free sensors after the next one
/// (see the module docs).
#[derive(Debug, Clone)]
pub struct Relaxation {
    /// The node's Lagrangian weights `α`.
    alpha: Vec<f64>,
    /// `Σ_i α_i ln E_i(node) − H(α) + Σ_{j > next} max_c [αᵀ g_j(c) (+ λ e_j(c), log form)]`.
    alpha_const: f64,
    /// Paper form: `Σ_{j > next} max_c e_j(c)`.
    alpha_e_rest: f64,
    /// `Σ_j max_c â_ij(c)` over the free sensors strictly between the next
    /// one and the last, per object (`â = wᵀ M⁰⁻¹ w = e^g − 1`).
    lin: Vec<f64>,
    /// `Σ_j max_c g_ij(c)` over the same sensors, per object (a 3-D
    /// table's product bound).
    ln_mid: Vec<f64>,
    /// `Σ_j max_c e_j(c)` over the same sensors.
    e_assoc: f64,
    /// The last sensor's Pareto points, `N + 1` numbers each: `â_0..â_{N−1}`
    /// and `e`. Empty when the next sensor is the last.
    pareto: Vec<f64>,
    /// The coordinate-wise maximum of `pareto` (a one-point relaxation).
    pareto_max: Vec<f64>,
    /// For a node whose children are leaves: `e^{s − ln E_i} det M⁰_i` per
    /// object with `s = min_i ln E_i` (the box tree's weights, so that a
    /// child needs no logarithm); empty otherwise.
    leaf: Vec<f64>,
    /// That `s`, and `e^s`.
    leaf_shift: f64,
    leaf_scale: f64,
}

/// Computes bounds for one problem.
pub struct Bounder<'a> {
    problem: &'a Problem,
    /// `abs_suffix[j][i] = Σ_{k ≥ j} max_c |w_ik(c)|²` (whitened by the prior).
    abs_suffix: Vec<Vec<f64>>,
    /// The gain `e_j(c) = g_j(c)` per sensor and candidate
    /// ([`crate::tracking::problem::SensorTable::gain`]: `λ(−1/D_j) + μ v_j`;
    /// 0 without a gain).
    e: Vec<Vec<f64>>,
    /// The weight of `e`: 1, the gains carrying λ and μ already.
    lambda: f64,
    /// Whether any gain can be non-zero ([`Problem::has_gain`]).
    with_gain: bool,
    /// Log-space score (log and constrained forms).
    log: bool,
    /// The last sensor's allowed candidates by visibility pattern (empty
    /// with one sensor).
    last: Vec<Group>,
    /// The last sensor's candidates in a tree of boxes (module docs).
    tree: BoxTree,
    /// The second-to-last sensor's allowed candidates' packed `w wᵀ`, one
    /// column per object and entry (`[i][t][position]`), for
    /// [`Bounder::leaf_screen`].
    screen_white: Vec<[Vec<f64>; 3]>,
    /// `hulls[j][i]`: the [`Hull`] of sensor `j`'s allowed candidates'
    /// entries of object `i` (module docs, Cauchy–Binet bound).
    hulls: Vec<Vec<Hull>>,
    /// `cross_suffix[j][i] = Σ_{j ≤ a < b} max_{c, c'} (w_ia(c) × w_ib(c'))²`
    /// over every pair but the last two sensors `(M − 2, M − 1)`, which
    /// [`Bounder::pair_cross`] bounds group by group.
    cross_suffix: Vec<Vec<f64>>,
    /// The second-to-last sensor's candidates by visibility pattern.
    penultimate: Vec<Group>,
    /// `pair_cross[g · |last| + h][i]`: the largest `(w × v)²` of object `i`
    /// over group `g` of the second-to-last sensor and group `h` of the last.
    pair_cross: Vec<Vec<f64>>,
    /// `e_suffix[j] = Σ_{k ≥ j} max_c e_k(c)`.
    e_suffix: Vec<f64>,
    /// A 3-D table's last sensor by visibility pattern, with the boxes of
    /// its mixed terms ([`wide`]); empty otherwise.
    wide_last: Vec<WideGroup>,
}

/// Up to this many sensors the bound takes every pair of sensors' largest
/// cross term; beyond it, the product of their largest norms (linear in M).
const PAIRWISE_SENSORS: usize = 512;

impl<'a> Bounder<'a> {
    /// Prepares the per-candidate association terms.
    pub fn new(problem: &'a Problem) -> Bounder<'a> {
        let with_gain = problem.has_gain();
        let e: Vec<Vec<f64>> = (0..problem.n_sensors())
            .map(|j| {
                let t = problem.sensor(j);
                t.gain.iter().map(|&v| if with_gain { v } else { 0.0 }).collect()
            })
            .collect();
        let cfg = problem.score();
        let (n, m) = (problem.n_objects(), problem.n_sensors());
        let mut abs_suffix = vec![vec![0.0; n]; m + 1];
        for j in (0..m).rev() {
            for i in 0..n {
                let best =
                    problem.allowed(j).iter().map(|&c| problem.entry_trace(j, c as usize, i)).fold(0.0, f64::max);
                abs_suffix[j][i] = abs_suffix[j + 1][i] + best;
            }
        }
        // A reduced table is bounded by the relaxations of its gains alone
        // (the groups, box tree, hulls and cross terms below are 2 × 2
        // algebra), and for k = 3 by its last sensor's boxes of terms.
        let flat = !problem.wide();
        let last = if m >= 2 && flat { groups(problem, m - 1, &e[m - 1]) } else { Vec::new() };
        let tree = if m >= 2 && flat { BoxTree::new(problem, m - 1, &e[m - 1]) } else { BoxTree::default() };
        let screen_white = if m >= 2 && flat {
            (0..n)
                .map(|i| {
                    let col = |t: usize| {
                        problem.allowed(m - 2).iter().map(|&c| problem.entry(m - 2, c as usize, i).white[t]).collect()
                    };
                    [col(0), col(1), col(2)]
                })
                .collect()
        } else {
            Vec::new()
        };
        // Only the Cauchy–Binet bound (children with two or more free
        // sensors, M ≥ 3) needs hulls, and only from four sensors on any
        // but the last two's groups: sensors 1..M when M ≥ 4.
        let hulls: Vec<Vec<Hull>> = (0..m)
            .map(|j| {
                (0..if m >= 4 && j >= 1 && flat { n } else { 0 })
                    .map(|i| {
                        let white: Vec<[f64; 3]> =
                            problem.allowed(j).iter().map(|&c| problem.entry(j, c as usize, i).white).collect();
                        Hull::of(&white, problem.rank_two())
                    })
                    .collect()
            })
            .collect();
        let cross_max = Hull::cross_max;
        // `cross_suffix[0]` is never read (sensor 0 is fixed at the root's children).
        let mut cross_suffix = vec![vec![0.0; n]; m + 1];
        // Beyond PAIRWISE_SENSORS the pairs would cost O(M²): each pair's
        // max (w × v)² is bounded by max |w|² · max |v|² (Cauchy–Schwarz),
        // summed in O(M) through per-object suffix sums of the maxima.
        let norm = Hull::norm;
        let pairwise = m <= PAIRWISE_SENSORS;
        let mut norm_suffix = vec![vec![0.0; n]; m + 1];
        if !pairwise {
            for a in (1..m).rev() {
                for i in 0..n {
                    norm_suffix[a][i] = norm_suffix[a + 1][i] + norm(&hulls[a][i]);
                }
            }
        }
        for a in (1..if m >= 4 && flat { m } else { 0 }).rev() {
            for i in 0..n {
                let with_a: f64 = if pairwise {
                    (a + 1..m)
                        .filter(|&b| !(a + 2 == m && b + 1 == m))
                        .map(|b| cross_max(&hulls[a][i], &hulls[b][i]))
                        .sum()
                } else {
                    let last = if a + 2 == m { norm(&hulls[m - 1][i]) } else { 0.0 };
                    norm(&hulls[a][i]) * (norm_suffix[a + 1][i] - last).max(0.0)
                };
                cross_suffix[a][i] = cross_suffix[a + 1][i] + with_a;
            }
        }
        // (The last sensor's boxes of mixed terms: 3 × 3 algebra.)
        let wide_last = if m >= 2 && problem.dims() == 3 { wide_groups(problem, m - 1, &e[m - 1]) } else { Vec::new() };
        let penultimate = if m >= 3 && flat { groups(problem, m - 2, &e[m - 2]) } else { Vec::new() };
        let pair_cross = penultimate
            .iter()
            .flat_map(|g| last.iter().map(move |h| (g, h)))
            .map(|(g, h)| (0..n).map(|i| cross_max(&g.hull[i], &h.hull[i])).collect())
            .collect();
        let mut e_suffix = vec![0.0; m + 1];
        for j in (0..m).rev() {
            let best = problem.allowed(j).iter().map(|&c| e[j][c as usize]).fold(f64::NEG_INFINITY, f64::max);
            e_suffix[j] = e_suffix[j + 1] + best;
        }
        Bounder {
            problem,
            abs_suffix,
            e,
            lambda: 1.0,
            with_gain,
            log: cfg.log_space(),
            last,
            tree,
            screen_white,
            hulls,
            cross_suffix,
            penultimate,
            pair_cross,
            e_suffix,
            wide_last,
        }
    }

    /// The problem bounded.
    pub fn problem(&self) -> &'a Problem {
        self.problem
    }

    /// The score `I` of per-object `ln E_i` and a total `E_a` (eq. 19–20).
    #[inline]
    fn score(&self, ln_e: &[f64], gain: f64) -> f64 {
        let gain = if self.with_gain { gain } else { 0.0 };
        crate::tracking::score::with_gain(crate::tracking::score::ln_e_all(ln_e), gain, self.problem.score())
    }

    /// Whether `bound` proves that no completion beats `threshold`: it
    /// lies below it by more than [`margin`].
    #[inline]
    pub fn prunes(&self, bound: f64, threshold: f64) -> bool {
        bound < threshold - margin(self.problem, threshold)
    }

    /// A certified upper bound on the best full placement's score: the
    /// maximum over sensor 0's candidates of their child bounds (exact when
    /// there is one sensor). Costs about `M·K·N` gains and
    /// `K·|Pareto|·N` score evaluations.
    pub fn upper_bound(&self) -> f64 {
        let root = self.root();
        let relax = self.relax(&root, true);
        let mut buf = Vec::new();
        // The cheap bounds first, best first; a child's Pareto bound is only
        // worth computing while its cheap bound exceeds the maximum so far.
        let mut cheap: Vec<(f64, u32)> = (self.problem.allowed(0).iter().copied())
            .map(|c| (self.child_bound(&root, &relax, c, f64::NEG_INFINITY, false, &mut buf), c))
            .collect();
        cheap.sort_unstable_by(|a, b| b.0.total_cmp(&a.0));
        let mut best = f64::NEG_INFINITY;
        for (loose, c) in cheap {
            if loose <= best {
                break;
            }
            best = best.max(self.child_bound(&root, &relax, c, best, true, &mut buf));
        }
        // Rounded outward by the same margin branch and bound prunes with:
        // the bound is evaluated in f64 and may sit a few ulps below the
        // true optimum (2.3e-13 relative with every covariance at 1e-12·I).
        outward(self.problem, best)
    }

    /// Whether scores are logarithmic (log and constrained forms) rather
    /// than `E_all`-scaled (paper).
    pub fn log_space(&self) -> bool {
        self.log
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pareto_front_keeps_exactly_the_undominated() {
        let pts = [1.0, 0.0, 0.0, 1.0, 0.5, 0.5, 0.4, 0.4, 1.0, 0.0];
        let mut front: Vec<Vec<f64>> = pareto_front(&pts, 2).chunks(2).map(|c| c.to_vec()).collect();
        front.sort_by(|a, b| a[0].total_cmp(&b[0]));
        assert_eq!(front, vec![vec![0.0, 1.0], vec![0.5, 0.5], vec![1.0, 0.0]]);
    }

    /// The maximum of a PSD quadratic form over the hull vertices is its
    /// maximum over every point, by brute force, on random point sets
    /// (duplicates, zeros, collinear and sign-flipped points included).
    #[test]
    fn hull_vertices_carry_every_quadratic_maximum() {
        use rand::RngExt;
        use rand_core::SeedableRng;
        let seed = crate::generate::test_seed("hull_vertices_carry_every_quadratic_maximum");
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        for trial in 0..300 {
            let n = 1 + trial % 40;
            let white: Vec<[f64; 3]> = (0..n)
                .map(|k| {
                    let (a, b): (f64, f64) = match k % 7 {
                        0 => (0.0, 0.0),
                        1 => (1.0, 2.0),
                        2 => (-1.0, -2.0),
                        3 => (2.0, 4.0),
                        _ => (rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0)),
                    };
                    [a * a, a * b, b * b]
                })
                .collect();
            let hull = hull_vertices(&white);
            assert!(hull.windows(2).all(|w| w[0] < w[1]), "indices once each");
            for _ in 0..20 {
                let (x, y, z): (f64, f64, f64) =
                    (rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0));
                // adj of an SPD matrix is SPD: B = L Lᵀ + ε I, packed as the form's coefficients.
                let b = [x * x + 1e-3, x * y, y * y + z * z + 1e-3];
                let q = |v: &[f64; 3]| b[0] * v[0] + 2.0 * b[1] * v[1] + b[2] * v[2];
                let all = white.iter().map(q).fold(0.0, f64::max);
                let top = hull.iter().map(|&k| q(&white[k])).fold(0.0, f64::max);
                assert!(top >= all * (1.0 - 1e-14), "seed {seed} trial {trial}: hull max {top} < max {all}");
            }
        }
    }

    #[test]
    fn gain_is_the_determinant_ratio() {
        let m = [2.0, 0.3, 1.5];
        let w = [0.25, -0.1, 0.04]; // w = (0.5, −0.2)
        let after = [m[0] + w[0], m[1] + w[1], m[2] + w[2]];
        assert!((gain(&m, det2(&m), &w, false) - (det2(&after) / det2(&m)).ln()).abs() < 1e-15);
        assert!((gain(&m, det2(&m), &w, true) - (det2(&after) / det2(&m)).ln()).abs() < 1e-15);
        // A rank-two W: only the full 2 × 2 identity gives the ratio.
        let w = [0.5, 0.1, 0.3];
        let after = [m[0] + w[0], m[1] + w[1], m[2] + w[2]];
        assert!((gain(&m, det2(&m), &w, true) - (det2(&after) / det2(&m)).ln()).abs() < 1e-15);
        assert!(gain(&m, det2(&m), &w, false) < (det2(&after) / det2(&m)).ln() - 1e-3);
    }

    /// The axes of a packed PSD `W` sum to it, each of rank one, the major
    /// carrying the larger eigenvalue; and the two-hull bound of a set of
    /// rank-two entries holds every linear form and cross term, by brute
    /// force on random sets.
    #[test]
    fn axes_and_rank_two_hulls_bound_every_entry() {
        use rand::RngExt;
        use rand_core::SeedableRng;
        let seed = crate::generate::test_seed("axes_and_rank_two_hulls_bound_every_entry");
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let random_psd = |rng: &mut rand_chacha::ChaCha8Rng| -> [f64; 3] {
            let v = |r: &mut rand_chacha::ChaCha8Rng| [r.random_range(-2.0..2.0), r.random_range(-2.0..2.0)];
            let (x, y) = (v(rng), v(rng));
            let t = rng.random_range(0..5);
            // Rank two, rank one (y = 0), a multiple of I, and zero.
            match t {
                0 => [x[0] * x[0], x[0] * x[1], x[1] * x[1]],
                1 => [1.5, 0.0, 1.5],
                2 => [0.0; 3],
                _ => [x[0] * x[0] + y[0] * y[0], x[0] * x[1] + y[0] * y[1], x[1] * x[1] + y[1] * y[1]],
            }
        };
        for trial in 0..200 {
            let w = random_psd(&mut rng);
            let (u, v) = axes(&w);
            for t in 0..3 {
                assert!((u[t] + v[t] - w[t]).abs() <= 1e-14 * (1.0 + w[0] + w[2]), "seed {seed} trial {trial}");
            }
            assert!(u[0] * u[2] - u[1] * u[1] <= 1e-14 * (1.0 + u[0] * u[2]) && u[0] + u[2] >= v[0] + v[2]);
            let k = 1 + trial % 30;
            let a: Vec<[f64; 3]> = (0..k).map(|_| random_psd(&mut rng)).collect();
            let b: Vec<[f64; 3]> = (0..k).map(|_| random_psd(&mut rng)).collect();
            let (ha, hb) = (Hull::of(&a, true), Hull::of(&b, true));
            let (x, y, z): (f64, f64, f64) =
                (rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0));
            let q = |v: &[f64; 3]| (x * x + 1e-3) * v[0] + 2.0 * x * y * v[1] + (y * y + z * z + 1e-3) * v[2];
            let slack = 1e-12 * (1.0 + a.iter().chain(&b).map(|v| v[0] + v[2]).fold(0.0, f64::max)).powi(2);
            for (p, wa) in a.iter().enumerate() {
                assert!(q(wa) <= ha.max_linear(q) + slack, "seed {seed} trial {trial}: linear form of entry {p}");
                assert!(wa[0] * wa[2] - wa[1] * wa[1] <= ha.det_max + slack);
                assert!(wa[0] + wa[2] <= ha.norm() + slack);
                for wb in &b {
                    let s = [wa[0] + wb[0], wa[1] + wb[1], wa[2] + wb[2]];
                    let cross = det2(&s) - det2(wa) - det2(wb);
                    assert!(cross <= Hull::cross_max(&ha, &hb) + slack, "seed {seed} trial {trial}: cross term");
                }
            }
        }
    }
}
