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

use crate::tracking::problem::Problem;

/// Relative safety margin applied before pruning: a bound computed in f64
/// may sit a few ulps below the true value of the best completion.
pub const PRUNE_MARGIN: f64 = 1e-9;

/// A Pareto set larger than this is replaced by its coordinate-wise maximum
/// (one point, still a valid bound, looser).
const MAX_PARETO: usize = 256;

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
        let e = (0..problem.n_sensors())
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
        Bounder { problem, abs_suffix, e, lambda: cfg.assoc_weight(), log: cfg.log_space() }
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
        };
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
        // The child exactly: ln E_i and det M⁰'_i with sensor j fixed.
        buf.clear();
        buf.resize(3 * n, 0.0);
        let (ln_e, rest) = buf.split_at_mut(n);
        let (det_child, scratch) = rest.split_at_mut(n);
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
        let loose = eval(&relax.pareto_max).min(lagrange);
        if !pareto || relax.pareto.len() == n + 1 || Self::prunes(loose, threshold) {
            return loose;
        }
        relax.pareto.chunks_exact(n + 1).map(eval).fold(f64::NEG_INFINITY, f64::max).min(loose)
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

    #[test]
    fn gain_is_the_determinant_ratio() {
        let m = [2.0, 0.3, 1.5];
        let w = [0.25, -0.1, 0.04]; // w = (0.5, −0.2)
        let after = [m[0] + w[0], m[1] + w[1], m[2] + w[2]];
        assert!((gain(&m, det2(&m), &w) - (det2(&after) / det2(&m)).ln()).abs() < 1e-15);
    }
}
