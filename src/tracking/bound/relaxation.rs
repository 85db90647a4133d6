//! The relaxations of a node's free sensors (module docs of
//! [`super`]): the Lagrangian and Pareto bounds, the exact last-sensor
//! bound and the Cauchy–Binet bound.

use super::*;

impl<'a> Bounder<'a> {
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
        let dets = self.node_dets(node);
        // Every free sensor's candidate vectors (g_0..g_{N−1}, e), flat.
        let flat: Vec<Vec<f64>> = (node.depth..m)
            .map(|j| {
                // Only the allowed candidates (SPEC 1.7): the bound is over
                // the placements the search may return.
                let allowed = p.allowed(j);
                let mut v = vec![0.0; allowed.len() * dim];
                for (out, &c) in v.chunks_exact_mut(dim).zip(allowed) {
                    for i in 0..n {
                        out[i] = self.node_gain(node, dets[i], j, c, i);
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
            ln_mid: vec![0.0; n],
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
                relax.ln_mid[i] += best[i];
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
        let with_assoc = self.with_gain;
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
            let g = if p.wide() {
                self.node_gain(node, self.node_det(node, i), j, c, i)
            } else {
                let w = p.entry(j, c as usize, i).white;
                let m = &node.m[i];
                det_child[i] = det2(&[m[0] + w[0], m[1] + w[1], m[2] + w[2]]);
                gain(m, det2(m), &w, p.rank_two())
            };
            ln_e[i] = node.ln_e[i] + g;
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
        if self.prunes(lagrange, threshold) {
            return lagrange;
        }
        if p.dims() == 3 && j + 2 == p.n_sensors() {
            // 2'. Only the last sensor is free: its boxes of mixed terms
            //    against the child's own M' (module docs of `wide`).
            return self.wide_last_bound(node, c, ln_e, e_fixed, scratch).min(lagrange);
        }
        if p.wide() {
            // 3. A reduced table: the free sensors by their best gains against
            //    the node's M⁰ (fact 1), the last one's over its Pareto set
            //    (or its one point).
            let eval = |point: &[f64], scratch: &mut [f64]| {
                for i in 0..n {
                    scratch[i] = ln_e[i] + relax.ln_mid[i] + point[i].ln_1p();
                }
                self.score(scratch, if with_assoc { e_fixed + relax.e_assoc + point[n] } else { 0.0 })
            };
            let loose = eval(&relax.pareto_max, scratch).min(lagrange);
            if !pareto || relax.pareto.len() == n + 1 || self.prunes(loose, threshold) {
                return loose;
            }
            let all = relax.pareto.chunks_exact(n + 1).map(|v| eval(v, scratch));
            return all.fold(f64::NEG_INFINITY, f64::max).min(loose);
        }
        if j + 2 == p.n_sensors() && !self.last.is_empty() {
            // 2'. Only the last sensor is free (and the box tree, above, did
            //    not prove it below the threshold): the exact per-group bound
            //    (module docs), never above the trace bound's.
            return self.last_sensor_bound(node, c, ln_e, e_fixed).min(lagrange);
        }
        // 2''. Two or more free sensors: the Cauchy–Binet bound (module docs).
        let binet = self.binet_bound(node, c, ln_e, e_fixed, extra).min(lagrange);
        if self.prunes(binet, threshold) {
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
        if !pareto || relax.pareto.len() == n + 1 || self.prunes(loose, threshold) {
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
        let with_assoc = self.with_gain;
        // Per object: adj(M') packed as the quadratic form's coefficients,
        // 1/det M', and the weight e^{shift − ln E_i} of 1/E_i.
        let shift = ln_e.iter().fold(f64::INFINITY, |m, &v| m.min(v));
        let mut best = f64::NEG_INFINITY;
        let mut coef = [[0.0; 5]; 8];
        let mut coef_vec;
        let coef: &mut [[f64; 5]] = if n <= 8 {
            &mut coef[..n]
        } else {
            coef_vec = vec![[0.0; 5]; n];
            &mut coef_vec
        };
        for (i, k) in coef.iter_mut().enumerate() {
            let w = p.entry(j, c as usize, i).white;
            let m = &node.m[i];
            let mc = [m[0] + w[0], m[1] + w[1], m[2] + w[2]];
            let inv_det = 1.0 / det2(&mc);
            // q/det M' = (m'11 v0 − 2 m'01 v1 + m'00 v2) / det M' (+ det W / det M').
            *k = [mc[2] * inv_det, -2.0 * mc[1] * inv_det, mc[0] * inv_det, (shift - ln_e[i]).exp(), inv_det];
        }
        for group in &self.last {
            let mut sum = 0.0;
            for (k, hull) in coef.iter().zip(&group.hull) {
                let q = hull.max_linear(|v| k[0] * v[0] + k[1] * v[1] + k[2] * v[2]) + hull.det_max * k[4];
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
                grow += hull[i].max_linear(q) + hull[i].det_max;
            }
            let inv_det = 1.0 / det2(&mc);
            fixed[3 * i] = (shift - ln_e[i]).exp();
            fixed[3 * i + 1] = 1.0 + grow * inv_det;
            fixed[3 * i + 2] = inv_det;
            for (k, g) in self.penultimate.iter().chain(&self.last).enumerate() {
                groups[k * n + i] = g.hull[i].max_linear(q) + g.hull[i].det_max;
            }
        }
        let e_rest = if self.with_gain { e_fixed + self.e_suffix[j + 1] - self.e_suffix[m - 2] } else { 0.0 };
        let mut best = f64::NEG_INFINITY;
        for (a, ga) in self.penultimate.iter().enumerate() {
            for (b, gb) in self.last.iter().enumerate() {
                let cross = &self.pair_cross[a * g3 + b];
                let mut sum = 0.0;
                for i in 0..n {
                    let lin = groups[a * n + i] + groups[(g2 + b) * n + i] + cross[i];
                    sum += fixed[3 * i] / (fixed[3 * i + 1] + lin * fixed[3 * i + 2]);
                }
                let e = if self.with_gain { e_rest + ga.e_max + gb.e_max } else { 0.0 };
                let value =
                    if self.log { shift - sum.ln() + self.lambda * e } else { shift.exp() / sum + self.lambda * e };
                best = best.max(value);
            }
        }
        best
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
