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

use crate::tracking::problem::Problem;

/// Relative safety margin applied before pruning: a bound computed in f64
/// may sit a few ulps below the true value of the best completion.
pub const PRUNE_MARGIN: f64 = 1e-9;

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
    /// Per object, the packed `w wᵀ` of the candidates at the vertices of
    /// the convex hull of the group's `±w` (empty when none sees it).
    hull: Vec<Vec<[f64; 3]>>,
    /// The group's largest `e_j(c)`.
    e_max: f64,
}

/// The fixed sensors of a branch-and-bound node.
#[derive(Debug, Clone)]
pub struct Node {
    /// Packed `M⁰_i = I + Σ_fixed W_ij`, `[m00, m01, m11]`, per object.
    pub m: Vec<[f64; 3]>,
    /// `ln det J_i` of the fixed sensors: `ln det P_i⁻¹ + ln det M⁰_i`.
    pub ln_e: Vec<f64>,
    /// `Σ_fixed e_j` (`e_j = −1/D_j`; 0 with one object).
    pub e_assoc: f64,
    /// Number of fixed sensors (sensors `0..depth`).
    pub depth: usize,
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
    /// `e_j(c) = −1/D_j(c)` per sensor and candidate (0 with one object).
    e: Vec<Vec<f64>>,
    /// The weight of `E_a` ([`crate::ScoreConfig::assoc_weight`]).
    lambda: f64,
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
    /// `hulls[j][i]`: the packed `w wᵀ` at the hull vertices of sensor
    /// `j`'s allowed candidates' `±w_ij` (module docs, Cauchy–Binet bound).
    hulls: Vec<Vec<Vec<[f64; 3]>>>,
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
}

/// `ln(det(M + w wᵀ) / det M)` for packed `M` and packed `w wᵀ` (the
/// determinant lemma: `det(M + w wᵀ) = det M + wᵀ adj(M) w`).
#[inline(always)]
fn gain(m: &[f64; 3], det: f64, w: &[f64; 3]) -> f64 {
    (1.0 + (m[2] * w[0] - 2.0 * m[1] * w[1] + m[0] * w[2]) / det).ln()
}

#[inline(always)]
fn det2(m: &[f64; 3]) -> f64 {
    m[0] * m[2] - m[1] * m[1]
}

impl<'a> Bounder<'a> {
    /// Prepares the per-candidate association terms.
    pub fn new(problem: &'a Problem) -> Bounder<'a> {
        let with_assoc = problem.n_objects() > 1;
        let e: Vec<Vec<f64>> = (0..problem.n_sensors())
            .map(|j| {
                let t = problem.sensor(j);
                t.inv_d.iter().map(|&v| if with_assoc { -v } else { 0.0 }).collect()
            })
            .collect();
        let cfg = &problem.scenario().score;
        let (n, m) = (problem.n_objects(), problem.n_sensors());
        let mut abs_suffix = vec![vec![0.0; n]; m + 1];
        for j in (0..m).rev() {
            for i in 0..n {
                let best = problem
                    .allowed(j)
                    .iter()
                    .map(|&c| {
                        let w = problem.entry(j, c as usize, i).white;
                        w[0] + w[2]
                    })
                    .fold(0.0, f64::max);
                abs_suffix[j][i] = abs_suffix[j + 1][i] + best;
            }
        }
        let last = if m >= 2 { groups(problem, m - 1, &e[m - 1]) } else { Vec::new() };
        let tree = if m >= 2 { BoxTree::new(problem, m - 1, &e[m - 1]) } else { BoxTree::default() };
        let screen_white = if m >= 2 {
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
        let hulls: Vec<Vec<Vec<[f64; 3]>>> = (0..m)
            .map(|j| {
                (0..if m >= 4 && j >= 1 { n } else { 0 })
                    .map(|i| {
                        let white: Vec<[f64; 3]> =
                            problem.allowed(j).iter().map(|&c| problem.entry(j, c as usize, i).white).collect();
                        hull_vertices(&white).into_iter().map(|k| white[k]).collect()
                    })
                    .collect()
            })
            .collect();
        // max (w × v)² over two sets is attained at hull vertices (|w × v| is
        // linear in each argument), and (w × v)² = w0² v1² − 2 w0w1 v0v1 + w1² v0²
        // in the packed entries.
        let cross_max = |a: &[[f64; 3]], b: &[[f64; 3]]| {
            a.iter()
                .flat_map(|u| b.iter().map(move |v| u[0] * v[2] - 2.0 * u[1] * v[1] + u[2] * v[0]))
                .fold(0.0, f64::max)
        };
        // `cross_suffix[0]` is never read (sensor 0 is fixed at the root's children).
        let mut cross_suffix = vec![vec![0.0; n]; m + 1];
        for a in (1..if m >= 4 { m } else { 0 }).rev() {
            for i in 0..n {
                let with_a: f64 = (a + 1..m)
                    .filter(|&b| !(a + 2 == m && b + 1 == m))
                    .map(|b| cross_max(&hulls[a][i], &hulls[b][i]))
                    .sum();
                cross_suffix[a][i] = cross_suffix[a + 1][i] + with_a;
            }
        }
        let penultimate = if m >= 3 { groups(problem, m - 2, &e[m - 2]) } else { Vec::new() };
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
            lambda: cfg.assoc_weight(),
            log: cfg.log_space(),
            last,
            tree,
            screen_white,
            hulls,
            cross_suffix,
            penultimate,
            pair_cross,
            e_suffix,
        }
    }

    /// The problem bounded.
    pub fn problem(&self) -> &'a Problem {
        self.problem
    }

    /// The node with no sensor fixed.
    pub fn root(&self) -> Node {
        let n = self.problem.n_objects();
        Node {
            m: vec![[1.0, 0.0, 1.0]; n],
            ln_e: self.problem.objects().iter().map(|o| o.ln_det_info).collect(),
            e_assoc: 0.0,
            depth: 0,
        }
    }

    /// `node` with sensor `node.depth` fixed to candidate `c`.
    pub fn child(&self, node: &Node, c: u32) -> Node {
        let j = node.depth;
        let mut out = node.clone();
        for (i, (m, ln_e)) in out.m.iter_mut().zip(out.ln_e.iter_mut()).enumerate() {
            let w = self.problem.entry(j, c as usize, i).white;
            let det = det2(m);
            *ln_e += gain(m, det, &w);
            *m = [m[0] + w[0], m[1] + w[1], m[2] + w[2]];
        }
        out.e_assoc += self.e[j][c as usize];
        out.depth += 1;
        out
    }

    /// The score `I` of per-object `ln E_i` and a total `E_a` (eq. 19–20).
    #[inline]
    fn score(&self, ln_e: &[f64], e_assoc: f64) -> f64 {
        let e_assoc = if ln_e.len() > 1 { e_assoc } else { 0.0 };
        crate::tracking::score::combine(crate::tracking::score::ln_e_all(ln_e), e_assoc, &self.problem.scenario().score)
    }

    /// The box tree's part of [`Bounder::relax`] alone, for a node whose
    /// children are leaves: enough for [`Bounder::leaf_bound`], which
    /// prunes most of them; `None` where there is no box tree.
    pub fn leaf_relax(&self, node: &Node) -> Option<Relaxation> {
        let n = self.problem.n_objects();
        if node.depth + 2 != self.problem.n_sensors() || self.tree.is_empty() {
            return None;
        }
        let s = node.ln_e.iter().fold(f64::INFINITY, |a, &v| a.min(v));
        Some(Relaxation {
            alpha: Vec::new(),
            alpha_const: 0.0,
            alpha_e_rest: 0.0,
            lin: Vec::new(),
            e_assoc: 0.0,
            pareto: Vec::new(),
            pareto_max: Vec::new(),
            leaf: (0..n).map(|i| (s - node.ln_e[i]).exp() * det2(&node.m[i])).collect(),
            leaf_shift: s,
            leaf_scale: s.exp(),
        })
    }

    /// The box tree's root box for every child of `node` (whose children
    /// are leaves) at once, `relax` from [`Bounder::leaf_relax`]: the
    /// positions in `allowed(node.depth)` of the children it does not prove
    /// below `threshold`, in order, into `out` (`sum` is scratch). One
    /// vectorisable pass per object; the same bound as the root box of
    /// [`Bounder::leaf_bound`], which prunes most leaf children alone.
    pub fn leaf_screen(&self, node: &Node, relax: &Relaxation, threshold: f64, sum: &mut Vec<f64>, out: &mut Vec<u32>) {
        let p = self.problem;
        let j = node.depth;
        let n = p.n_objects();
        let allowed = p.allowed(j);
        out.clear();
        sum.clear();
        sum.resize(allowed.len(), 0.0);
        let root = &self.tree.data[..self.tree.stride];
        for i in 0..n {
            let [v0, v1, v2] = &self.screen_white[i];
            let m = node.m[i];
            let (h0, l1, h1, h2) = (root[4 * i], root[4 * i + 1], root[4 * i + 2], root[4 * i + 3]);
            let r = relax.leaf[i];
            for (a, s) in sum.iter_mut().enumerate() {
                let (a0, a1, a2) = (m[0] + v0[a], m[1] + v1[a], m[2] + v2[a]);
                let det = a0 * a2 - a1 * a1;
                let sel = if a1 <= 0.0 { h1 } else { l1 };
                let q = a2 * h0 - 2.0 * a1 * sel + a0 * h2;
                *s += r / (det + q);
            }
        }
        let with_assoc = n > 1;
        let e_box = root[4 * n];
        for (a, (&c, &s)) in allowed.iter().zip(sum.iter()).enumerate() {
            let e = if with_assoc { node.e_assoc + self.e[j][c as usize] + e_box } else { 0.0 };
            let value = if self.log {
                relax.leaf_shift - s.ln() + self.lambda * e
            } else {
                relax.leaf_scale / s + self.lambda * e
            };
            if !Self::prunes(value, threshold) {
                out.push(a as u32);
            }
        }
    }

    /// The box tree's bound of a leaf child (module docs): `Ok(bound)`
    /// when it proves the child below `threshold`, else `Err(bound)` with
    /// the root box's (looser) bound; `relax` from [`Bounder::leaf_relax`]
    /// or [`Bounder::relax`].
    pub fn leaf_bound(&self, node: &Node, relax: &Relaxation, c: u32, threshold: f64) -> Result<f64, f64> {
        self.tree_bound(node, relax, c, threshold)
    }

    /// The relaxation of the sensors after `node.depth` (which must not be
    /// the last sensor): gains relative to the node's `M⁰`. With
    /// `thorough`, `α` comes from mirror descent and the last sensor keeps
    /// its Pareto set; otherwise (nodes whose children are leaves, the most
    /// numerous and the cheapest to score) `α` is one best-response step and
    /// the last sensor is relaxed to one point.
    pub fn relax(&self, node: &Node, thorough: bool) -> Relaxation {
        let p = self.problem;
        let (n, m) = (p.n_objects(), p.n_sensors());
        let dim = n + 1;
        let dets: Vec<f64> = node.m.iter().map(det2).collect();
        // Every free sensor's candidate vectors (g_0..g_{N−1}, e), flat.
        let flat: Vec<Vec<f64>> = (node.depth..m)
            .map(|j| {
                // Only the allowed candidates (SPEC 1.7): the bound is over
                // the placements the search may return.
                let allowed = p.allowed(j);
                let mut v = vec![0.0; allowed.len() * dim];
                for (out, &c) in v.chunks_exact_mut(dim).zip(allowed) {
                    for i in 0..n {
                        out[i] = gain(&node.m[i], dets[i], &p.entry(j, c as usize, i).white);
                    }
                    out[n] = self.e[j][c as usize];
                }
                v
            })
            .collect();
        let maxima: Vec<Vec<f64>> = flat
            .iter()
            .map(|v| {
                (0..dim).map(|t| v.iter().skip(t).step_by(dim).fold(f64::NEG_INFINITY, |a, &b| a.max(b))).collect()
            })
            .collect();
        let mut relax = Relaxation {
            alpha: Vec::new(),
            alpha_const: 0.0,
            alpha_e_rest: 0.0,
            lin: vec![0.0; n],
            e_assoc: 0.0,
            pareto: Vec::new(),
            pareto_max: Vec::new(),
            leaf: Vec::new(),
            leaf_shift: 0.0,
            leaf_scale: 1.0,
        };
        if node.depth + 2 == m && !self.tree.is_empty() {
            let s = node.ln_e.iter().fold(f64::INFINITY, |a, &v| a.min(v));
            relax.leaf = (0..n).map(|i| (s - node.ln_e[i]).exp() * dets[i]).collect();
            relax.leaf_shift = s;
            relax.leaf_scale = s.exp();
        }
        for best in maxima.iter().take(maxima.len().saturating_sub(1)).skip(1) {
            for i in 0..n {
                relax.lin[i] += best[i].exp_m1();
            }
            relax.e_assoc += best[n];
        }
        // Dominance in g is dominance in â = e^g − 1.
        let to_lin = |v: &[f64]| v[..n].iter().map(|g| g.exp_m1()).chain(std::iter::once(v[n])).collect::<Vec<_>>();
        let fronts: Vec<Vec<f64>> =
            if thorough { flat.iter().map(|v| pareto_front(v, dim)).collect() } else { Vec::new() };
        if flat.len() > 1 {
            relax.pareto_max = to_lin(maxima.last().expect("two sensors"));
            relax.pareto = match fronts.last() {
                Some(front) if front.len() <= MAX_PARETO * dim => front.chunks_exact(dim).flat_map(to_lin).collect(),
                _ => relax.pareto_max.clone(),
            };
        }
        let alpha = if thorough {
            self.dual(&node.ln_e, &fronts)
        } else {
            // One best-response step: α = softmax(−ℓ), ℓ the optimistic ln E.
            let ell: Vec<f64> = (0..n).map(|i| node.ln_e[i] + maxima.iter().map(|b| b[i]).sum::<f64>()).collect();
            softmax_neg(&ell)
        };
        let log = self.log;
        relax.alpha_const = lagrangian_const(&alpha, &node.ln_e);
        let sets = if thorough { &fronts[1..] } else { &flat[1..] };
        for (set, best) in sets.iter().zip(&maxima[1..]) {
            relax.alpha_const += set
                .chunks_exact(dim)
                .map(|v| dot(&alpha, &v[..n]) + if log { self.lambda * v[n] } else { 0.0 })
                .fold(f64::NEG_INFINITY, f64::max);
            relax.alpha_e_rest += best[n];
        }
        relax.alpha = alpha;
        relax
    }

    /// Weights `α` making the Lagrangian bound of a node small: entropic
    /// mirror descent on `F(α) = Σ_i α_i ℓ_i(α) − H(α)`, where `ℓ(α)` adds to
    /// `ln_e` each free sensor's best vector for `α` (`sets[0]` is the next
    /// sensor; flat vectors of `N + 1`). `F` is convex; any `α` is valid,
    /// the best one seen is kept.
    fn dual(&self, ln_e: &[f64], sets: &[Vec<f64>]) -> Vec<f64> {
        let n = ln_e.len();
        if n == 1 {
            return vec![1.0];
        }
        const ITERATIONS: usize = 40;
        const STEP: f64 = 0.5;
        let log = self.log;
        let mut log_alpha = vec![-(n as f64).ln(); n];
        let mut alpha = vec![1.0 / n as f64; n];
        let (mut best, mut best_alpha) = (f64::INFINITY, alpha.clone());
        let mut ell = vec![0.0; n];
        for _ in 0..ITERATIONS {
            ell.copy_from_slice(ln_e);
            let mut value = lagrangian_const(&alpha, ln_e);
            for set in sets {
                let score = |v: &[f64]| dot(&alpha, &v[..n]) + if log { self.lambda * v[n] } else { 0.0 };
                let pick = set.chunks_exact(n + 1).max_by(|a, b| score(a).total_cmp(&score(b))).expect("non-empty set");
                value += score(pick);
                for i in 0..n {
                    ell[i] += pick[i];
                }
            }
            if value < best {
                (best, best_alpha) = (value, alpha.clone());
            }
            // Gradient of F: ℓ_i + ln α_i + 1; a damped step towards softmax(−ℓ).
            for i in 0..n {
                log_alpha[i] = (1.0 - STEP) * log_alpha[i] - STEP * ell[i];
            }
            let top = log_alpha.iter().fold(f64::NEG_INFINITY, |m, &v| m.max(v));
            let z: f64 = log_alpha.iter().map(|&v| (v - top).exp()).sum();
            for i in 0..n {
                log_alpha[i] -= top + z.ln();
                alpha[i] = log_alpha[i].exp();
            }
        }
        best_alpha
    }

    /// An upper bound on `I` over every completion of `node` with sensor
    /// `node.depth` fixed to `c`, given `relax = self.relax(node)`.
    /// When `node.depth` is the last sensor this is the exact score. Once a
    /// cheaper, looser bound already [prunes](Bounder::prunes) against
    /// `threshold`, that one is returned. With `pareto = false` the last
    /// sensor is relaxed to one point (cheaper, looser: for children whose
    /// subtree costs less to score than the Pareto set does to visit).
    pub fn child_bound(
        &self,
        node: &Node,
        relax: &Relaxation,
        c: u32,
        threshold: f64,
        pareto: bool,
        buf: &mut Vec<f64>,
    ) -> f64 {
        let p = self.problem;
        let j = node.depth;
        let n = p.n_objects();
        let with_assoc = n > 1;
        if !relax.leaf.is_empty()
            && let Ok(b) = self.tree_bound(node, relax, c, threshold)
        {
            return b;
        }
        // The child exactly: ln E_i and det M⁰'_i with sensor j fixed.
        buf.clear();
        buf.resize(3 * n + n * (3 + self.penultimate.len() + self.last.len()), 0.0);
        let (ln_e, rest) = buf.split_at_mut(n);
        let (det_child, rest) = rest.split_at_mut(n);
        let (scratch, extra) = rest.split_at_mut(n);
        let mut lagrange = relax.alpha_const;
        for i in 0..n {
            let w = p.entry(j, c as usize, i).white;
            let m = &node.m[i];
            let det = det2(m);
            let g = gain(m, det, &w);
            ln_e[i] = node.ln_e[i] + g;
            det_child[i] = det2(&[m[0] + w[0], m[1] + w[1], m[2] + w[2]]);
            lagrange += relax.alpha[i] * g;
        }
        let e_fixed = if with_assoc { node.e_assoc + self.e[j][c as usize] } else { 0.0 };
        if relax.pareto.is_empty() {
            return self.score(ln_e, e_fixed);
        }
        // 1. The Lagrangian bound, O(N): sensor j exact, the rest relaxed with α.
        let lagrange = if self.log {
            lagrange + self.lambda * e_fixed
        } else {
            lagrange.exp() + self.lambda * if with_assoc { e_fixed + relax.alpha_e_rest } else { 0.0 }
        };
        if Self::prunes(lagrange, threshold) {
            return lagrange;
        }
        if j + 2 == p.n_sensors() && !self.last.is_empty() {
            // 2'. Only the last sensor is free (and the box tree, above, did
            //    not prove it below the threshold): the exact per-group bound
            //    (module docs), never above the trace bound's.
            return self.last_sensor_bound(node, c, ln_e, e_fixed).min(lagrange);
        }
        // 2''. Two or more free sensors: the Cauchy–Binet bound (module docs).
        let binet = self.binet_bound(node, c, ln_e, e_fixed, extra).min(lagrange);
        if Self::prunes(binet, threshold) {
            return binet;
        }
        // 2. The trace bound (module docs): per object
        //    det M(s) / det M⁰' ≤ 1 + X + min(κ X², κ A² / det M⁰'),
        //    X = Σ_free â (relative to the node's M⁰), A = Σ_free |w|².
        let free_after = p.n_sensors() - 1 - j;
        let kappa = if free_after >= 2 { 0.25 } else { 0.0 };
        let shift = ln_e.iter().fold(f64::INFINITY, |m, &v| m.min(v));
        for i in 0..n {
            let a = self.abs_suffix[j + 1][i];
            // Reuse det_child for the cross term and scratch for the weights.
            det_child[i] = kappa * a * a / det_child[i];
            scratch[i] = (shift - ln_e[i]).exp();
        }
        let (cross, weight) = (&*det_child, &*scratch);
        let scale = shift.exp();
        let eval = |point: &[f64]| {
            let mut sum = 0.0;
            for i in 0..n {
                let x = relax.lin[i] + point[i];
                sum += weight[i] / (1.0 + x + (kappa * x * x).min(cross[i]));
            }
            let e = if with_assoc { e_fixed + relax.e_assoc + point[n] } else { 0.0 };
            if self.log { shift - sum.ln() + self.lambda * e } else { scale / sum + self.lambda * e }
        };
        // The one-point relaxation of the last sensor first; the Pareto set
        // only when that does not prune.
        let loose = eval(&relax.pareto_max).min(binet);
        if !pareto || relax.pareto.len() == n + 1 || Self::prunes(loose, threshold) {
            return loose;
        }
        relax.pareto.chunks_exact(n + 1).map(eval).fold(f64::NEG_INFINITY, f64::max).min(loose)
    }

    /// The exact last-sensor bound of the child `node` + (sensor
    /// `node.depth` = `c`), whose `ln E_i` are `ln_e` and whose fixed
    /// association terms sum to `e_fixed` (module docs).
    fn last_sensor_bound(&self, node: &Node, c: u32, ln_e: &[f64], e_fixed: f64) -> f64 {
        let p = self.problem;
        let j = node.depth;
        let n = p.n_objects();
        let with_assoc = n > 1;
        // Per object: adj(M') packed as the quadratic form's coefficients,
        // 1/det M', and the weight e^{shift − ln E_i} of 1/E_i.
        let shift = ln_e.iter().fold(f64::INFINITY, |m, &v| m.min(v));
        let mut best = f64::NEG_INFINITY;
        let mut coef = [[0.0; 4]; 8];
        let mut coef_vec;
        let coef: &mut [[f64; 4]] = if n <= 8 {
            &mut coef[..n]
        } else {
            coef_vec = vec![[0.0; 4]; n];
            &mut coef_vec
        };
        for (i, k) in coef.iter_mut().enumerate() {
            let w = p.entry(j, c as usize, i).white;
            let m = &node.m[i];
            let mc = [m[0] + w[0], m[1] + w[1], m[2] + w[2]];
            let inv_det = 1.0 / det2(&mc);
            // q/det M' = (m'11 v0 − 2 m'01 v1 + m'00 v2) / det M'.
            *k = [mc[2] * inv_det, -2.0 * mc[1] * inv_det, mc[0] * inv_det, (shift - ln_e[i]).exp()];
        }
        for group in &self.last {
            let mut sum = 0.0;
            for (k, hull) in coef.iter().zip(&group.hull) {
                let q = hull.iter().map(|v| k[0] * v[0] + k[1] * v[1] + k[2] * v[2]).fold(0.0, f64::max);
                sum += k[3] / (1.0 + q);
            }
            let e = if with_assoc { e_fixed + group.e_max } else { 0.0 };
            let value = if self.log { shift - sum.ln() + self.lambda * e } else { shift.exp() / sum + self.lambda * e };
            best = best.max(value);
        }
        best
    }

    /// The Cauchy–Binet bound of the child `node` + (sensor `node.depth` =
    /// `c`) with two or more sensors free after it (module docs).
    fn binet_bound(&self, node: &Node, c: u32, ln_e: &[f64], e_fixed: f64, scratch: &mut [f64]) -> f64 {
        let p = self.problem;
        let (j, m) = (node.depth, p.n_sensors());
        let n = p.n_objects();
        let shift = ln_e.iter().fold(f64::INFINITY, |m, &v| m.min(v));
        // Per object: the child's M' packed, the weight of 1/E_i, the terms
        // of the free sensors before the last two (hull maxima and cross
        // terms), and per group of the last two sensors its hull maximum.
        let (g2, g3) = (self.penultimate.len(), self.last.len());
        let (fixed, groups) = scratch.split_at_mut(3 * n);
        for i in 0..n {
            let w = p.entry(j, c as usize, i).white;
            let m0 = &node.m[i];
            let mc = [m0[0] + w[0], m0[1] + w[1], m0[2] + w[2]];
            let q = |v: &[f64; 3]| mc[2] * v[0] - 2.0 * mc[1] * v[1] + mc[0] * v[2];
            let mut grow = self.cross_suffix[j + 1][i];
            for hull in &self.hulls[j + 1..m - 2] {
                grow += hull[i].iter().map(q).fold(0.0, f64::max);
            }
            let inv_det = 1.0 / det2(&mc);
            fixed[3 * i] = (shift - ln_e[i]).exp();
            fixed[3 * i + 1] = 1.0 + grow * inv_det;
            fixed[3 * i + 2] = inv_det;
            for (k, g) in self.penultimate.iter().chain(&self.last).enumerate() {
                groups[k * n + i] = g.hull[i].iter().map(q).fold(0.0, f64::max);
            }
        }
        let e_rest = if n > 1 { e_fixed + self.e_suffix[j + 1] - self.e_suffix[m - 2] } else { 0.0 };
        let mut best = f64::NEG_INFINITY;
        for (a, ga) in self.penultimate.iter().enumerate() {
            for (b, gb) in self.last.iter().enumerate() {
                let cross = &self.pair_cross[a * g3 + b];
                let mut sum = 0.0;
                for i in 0..n {
                    let lin = groups[a * n + i] + groups[(g2 + b) * n + i] + cross[i];
                    sum += fixed[3 * i] / (fixed[3 * i + 1] + lin * fixed[3 * i + 2]);
                }
                let e = if n > 1 { e_rest + ga.e_max + gb.e_max } else { 0.0 };
                let value =
                    if self.log { shift - sum.ln() + self.lambda * e } else { shift.exp() / sum + self.lambda * e };
                best = best.max(value);
            }
        }
        best
    }

    /// The box tree's bound of the child `node` + (sensor `node.depth` =
    /// `c`), whose children are leaves, when it proves every completion
    /// below `threshold` (the largest bound of the boxes that did), `None`
    /// when a leaf box does not. In the linear domain: with
    /// `D_i = det(M'_i + w wᵀ) = det M'_i + wᵀ adj(M'_i) w`,
    /// `Σ_i 1/E_i = e^{−s} Σ_i relax.leaf_i / D_i`, no logarithm per child.
    fn tree_bound(&self, node: &Node, relax: &Relaxation, c: u32, threshold: f64) -> Result<f64, f64> {
        let p = self.problem;
        let j = node.depth;
        let n = p.n_objects();
        let tree = &self.tree;
        let with_assoc = n > 1;
        let s = relax.leaf_shift;
        let scale = relax.leaf_scale;
        let e_fixed = if with_assoc { node.e_assoc + self.e[j][c as usize] } else { 0.0 };
        // Per object: the form's coefficients (m'11, −2 m'01, m'00), the
        // column of the box's v1 (lower or upper end) and det M'.
        let mut coef = [[0.0; 4]; MAX_TREE_OBJECTS];
        let mut col = [0usize; MAX_TREE_OBJECTS];
        for i in 0..n {
            let w = p.entry(j, c as usize, i).white;
            let m = &node.m[i];
            let mc = [m[0] + w[0], m[1] + w[1], m[2] + w[2]];
            coef[i] = [mc[2], -2.0 * mc[1], mc[0], det2(&mc)];
            col[i] = if mc[1] <= 0.0 { 2 } else { 1 };
        }
        let stride = tree.stride;
        let mut stack = [0u32; 2 * MAX_TREE_DEPTH + 2];
        let mut top = 1;
        let mut proved = f64::NEG_INFINITY;
        let mut whole = f64::INFINITY;
        while top > 0 {
            top -= 1;
            let at = stack[top] as usize;
            let bx = &tree.data[at * stride..(at + 1) * stride];
            let mut sum = 0.0;
            for i in 0..n {
                let (v, k) = (&bx[4 * i..4 * i + 4], &coef[i]);
                let q = k[0] * v[0] + k[1] * v[col[i]] + k[2] * v[3];
                sum += relax.leaf[i] / (k[3] + q);
            }
            let e = if with_assoc { e_fixed + bx[4 * n] } else { 0.0 };
            let value = if self.log { s - sum.ln() + self.lambda * e } else { scale / sum + self.lambda * e };
            if whole == f64::INFINITY {
                // The root box: a bound on the whole child.
                whole = value;
            }
            let children = tree.children[at];
            if Self::prunes(value, threshold) {
                proved = proved.max(value);
            } else if children == 0 {
                return Err(whole);
            } else {
                stack[top] = children;
                stack[top + 1] = children + 1;
                top += 2;
            }
        }
        Ok(proved)
    }

    /// Whether `bound` proves that no completion beats `threshold`.
    #[inline]
    pub fn prunes(bound: f64, threshold: f64) -> bool {
        bound < threshold - PRUNE_MARGIN * threshold.abs()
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
        best + PRUNE_MARGIN * best.abs().max(f64::MIN_POSITIVE)
    }

    /// Whether scores are logarithmic (log and constrained forms) rather
    /// than `E_all`-scaled (paper).
    pub fn log_space(&self) -> bool {
        self.log
    }

    /// The weight of `E_a` in the score (0 in the constrained form).
    pub fn lambda(&self) -> f64 {
        self.lambda
    }
}

#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// `Σ_i α_i ℓ_i − H(α)` (with `0 ln 0 = 0`).
fn lagrangian_const(alpha: &[f64], ell: &[f64]) -> f64 {
    alpha.iter().zip(ell).map(|(&a, &l)| a * l + if a > 0.0 { a * a.ln() } else { 0.0 }).sum()
}

/// `softmax(−ℓ)`.
fn softmax_neg(ell: &[f64]) -> Vec<f64> {
    let lo = ell.iter().fold(f64::INFINITY, |m, &v| m.min(v));
    let w: Vec<f64> = ell.iter().map(|&v| (lo - v).exp()).collect();
    let z: f64 = w.iter().sum();
    w.into_iter().map(|v| v / z).collect()
}

/// The box tree is built for at most this many objects (its per-child
/// coefficients live on the stack).
const MAX_TREE_OBJECTS: usize = 8;
/// Candidates per leaf box.
const TREE_LEAF: usize = 2;
/// Depth limit of the box tree (a split halves a box: 2^24 candidates).
const MAX_TREE_DEPTH: usize = 24;

/// The last sensor's allowed candidates split recursively in halves along
/// the packed coordinate (of any object) they spread most in. The gain of
/// a candidate over the child's `M'` is a linear form in its packed `w wᵀ`
/// (`q = adj(M') · v`), so its maximum over a box is at a corner: one
/// bound per box, three multiplications per object. A child whose every
/// completion is proved below the threshold by the boxes (most of them
/// after the first levels) is pruned without its inner loop; where a leaf
/// box (at most [`TREE_LEAF`] candidates) does not prove it, the inner loop
/// scores the child.
///
/// Of the form's coefficients `(m'11, −2 m'01, m'00)` the first and last
/// are positive (`M'` is SPD), so the corner takes the box's upper `v0` and
/// `v2`, and `v1`'s upper or lower end by the sign of `m'01`: a box keeps
/// per object `[hi v0, lo v1, hi v1, hi v2]`, then its largest `e`
/// (`stride = 4N + 1` numbers, flat).
#[derive(Debug, Clone, Default)]
struct BoxTree {
    data: Vec<f64>,
    /// The first of a box's two children (0 for a leaf box).
    children: Vec<u32>,
    stride: usize,
}

impl BoxTree {
    fn new(problem: &Problem, j: usize, e: &[f64]) -> BoxTree {
        let n = problem.n_objects();
        let allowed = problem.allowed(j);
        if n > MAX_TREE_OBJECTS || allowed.is_empty() {
            return BoxTree::default();
        }
        // Each allowed candidate's packed w wᵀ for every object, flat (3N per candidate).
        let feat: Vec<f64> =
            allowed.iter().flat_map(|&c| (0..n).flat_map(move |i| problem.entry(j, c as usize, i).white)).collect();
        let e: Vec<f64> = allowed.iter().map(|&c| e[c as usize]).collect();
        let mut build = Build { feat: &feat, e: &e, dim: 3 * n, tree: BoxTree::default(), full: Vec::new() };
        build.tree.stride = 4 * n + 1;
        let mut cands: Vec<u32> = (0..allowed.len() as u32).collect();
        build.push(&cands);
        let root = build.full[0].clone();
        build.split(&mut cands, 0, 0, &root);
        build.tree
    }

    fn len(&self) -> usize {
        self.children.len()
    }

    fn is_empty(&self) -> bool {
        self.children.is_empty()
    }
}

/// A [`BoxTree`] under construction.
struct Build<'a> {
    /// Packed `w wᵀ` per candidate (`dim = 3N` numbers each).
    feat: &'a [f64],
    /// `e` per candidate.
    e: &'a [f64],
    dim: usize,
    tree: BoxTree,
    /// Per box, the lower and upper bounds of every feature.
    full: Vec<(Vec<f64>, Vec<f64>)>,
}

impl Build<'_> {
    /// Appends the box of `cands` (a leaf until split).
    fn push(&mut self, cands: &[u32]) {
        let (mut lo, mut hi) = (vec![f64::INFINITY; self.dim], vec![f64::NEG_INFINITY; self.dim]);
        for &c in cands {
            let f = &self.feat[c as usize * self.dim..(c as usize + 1) * self.dim];
            for t in 0..self.dim {
                lo[t] = lo[t].min(f[t]);
                hi[t] = hi[t].max(f[t]);
            }
        }
        for i in 0..self.dim / 3 {
            self.tree.data.extend_from_slice(&[hi[3 * i], lo[3 * i + 1], hi[3 * i + 1], hi[3 * i + 2]]);
        }
        self.tree.data.push(cands.iter().map(|&c| self.e[c as usize]).fold(f64::NEG_INFINITY, f64::max));
        self.tree.children.push(0);
        self.full.push((lo, hi));
    }

    /// Splits box `at` (whose candidates are `cands`) and its halves at the
    /// median of the feature of largest spread relative to the whole set's
    /// (`root`), to `depth`.
    fn split(&mut self, cands: &mut [u32], at: usize, depth: usize, root: &(Vec<f64>, Vec<f64>)) {
        if cands.len() <= TREE_LEAF || depth >= MAX_TREE_DEPTH {
            return;
        }
        let (lo, hi) = &self.full[at];
        let mut axis = 0;
        let mut widest = -1.0;
        for t in 0..self.dim {
            let full = root.1[t] - root.0[t];
            let spread = if full > 0.0 { (hi[t] - lo[t]) / full } else { 0.0 };
            if spread > widest {
                (widest, axis) = (spread, t);
            }
        }
        let (feat, dim) = (self.feat, self.dim);
        let key = |c: u32| feat[c as usize * dim + axis];
        let half = cands.len() / 2;
        cands.select_nth_unstable_by(half, |&a, &b| key(a).total_cmp(&key(b)).then(a.cmp(&b)));
        let (left, right) = cands.split_at_mut(half);
        let first = self.tree.len();
        self.tree.children[at] = first as u32;
        self.push(left);
        self.push(right);
        self.split(left, first, depth + 1, root);
        self.split(right, first + 1, depth + 1, root);
    }
}

/// The allowed candidates of sensor `j` grouped by the set of objects they
/// see, each group with its per-object hull vertices and its largest `e`.
fn groups(problem: &Problem, j: usize, e: &[f64]) -> Vec<Group> {
    let n = problem.n_objects();
    let sees = |c: u32, i: usize| {
        let w = problem.entry(j, c as usize, i).white;
        w[0] + w[2] > 0.0
    };
    let mut members: Vec<(Vec<bool>, Vec<u32>)> = Vec::new();
    for &c in problem.allowed(j) {
        let pattern: Vec<bool> = (0..n).map(|i| sees(c, i)).collect();
        match members.iter_mut().find(|(p, _)| *p == pattern) {
            Some((_, list)) => list.push(c),
            None => members.push((pattern, vec![c])),
        }
    }
    if members.len() > MAX_GROUPS {
        let all = problem.allowed(j).to_vec();
        members = vec![(vec![true; n], all)];
    }
    members
        .into_iter()
        .map(|(_, list)| Group {
            hull: (0..n)
                .map(|i| {
                    let white: Vec<[f64; 3]> = list.iter().map(|&c| problem.entry(j, c as usize, i).white).collect();
                    hull_vertices(&white).into_iter().map(|k| white[k]).collect()
                })
                .collect(),
            e_max: list.iter().map(|&c| e[c as usize]).fold(f64::NEG_INFINITY, f64::max),
        })
        .collect()
}

/// The indices of the packed `w wᵀ` in `white` whose `±w` are vertices of
/// the convex hull of all of them (`w = (√v0, sgn(v1)·√v2)`; zero vectors
/// are left out, their quadratic form is 0). Andrew's monotone chain; a
/// point dropped by a rounded orientation test lies within a few ulps of a
/// hull edge, so its quadratic form exceeds the vertices' maximum by a few
/// ulps at most, far inside [`PRUNE_MARGIN`]. Each index appears once.
fn hull_vertices(white: &[[f64; 3]]) -> Vec<usize> {
    let mut pts: Vec<([f64; 2], usize)> = Vec::with_capacity(2 * white.len());
    for (k, v) in white.iter().enumerate() {
        if v[0] + v[2] > 0.0 {
            let w = [v[0].sqrt(), if v[1] < 0.0 { -v[2].sqrt() } else { v[2].sqrt() }];
            pts.push((w, k));
            pts.push(([-w[0], -w[1]], k));
        }
    }
    pts.sort_unstable_by(|a, b| a.0[0].total_cmp(&b.0[0]).then(a.0[1].total_cmp(&b.0[1])));
    if pts.len() <= 2 {
        let mut ks: Vec<usize> = pts.iter().map(|p| p.1).collect();
        ks.dedup();
        return ks;
    }
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
    let mut chain: Vec<([f64; 2], usize)> = Vec::with_capacity(pts.len());
    for pass in 0..2 {
        let start = chain.len();
        let iter: Box<dyn Iterator<Item = &([f64; 2], usize)>> =
            if pass == 0 { Box::new(pts.iter()) } else { Box::new(pts.iter().rev()) };
        for &p in iter {
            while chain.len() >= start + 2 && cross(chain[chain.len() - 2].0, chain[chain.len() - 1].0, p.0) <= 0.0 {
                chain.pop();
            }
            chain.push(p);
        }
        chain.pop();
    }
    let mut ks: Vec<usize> = chain.into_iter().map(|p| p.1).collect();
    ks.sort_unstable();
    ks.dedup();
    ks
}

/// The points of `points` (flat, `dim` numbers each) not dominated by
/// another (`a` dominates `b` when `a ≥ b` in every coordinate); of equal
/// points one is kept. Flat output.
fn pareto_front(points: &[f64], dim: usize) -> Vec<f64> {
    // A point can only be dominated by one with a larger or equal coordinate sum.
    let mut order: Vec<(f64, usize)> = points.chunks_exact(dim).map(|p| p.iter().sum::<f64>()).zip(0..).collect();
    order.sort_unstable_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    let mut front: Vec<f64> = Vec::new();
    for &(_, k) in &order {
        let p = &points[k * dim..(k + 1) * dim];
        if !front.chunks_exact(dim).any(|f| f.iter().zip(p).all(|(x, y)| x >= y)) {
            front.extend_from_slice(p);
        }
    }
    front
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
        assert!((gain(&m, det2(&m), &w) - (det2(&after) / det2(&m)).ln()).abs() < 1e-15);
    }
}
