//! The box tree over the last sensor's candidates, and the screen of a
//! node's leaf children by it (module docs of [`super`]).

use super::*;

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
/// bound per box, three multiplications per object. (A table's rank-two
/// entry adds `det W ≤ max v0 · max v2` over the box, [`Problem::rank_two`].) A child whose every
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
pub(super) struct BoxTree {
    data: Vec<f64>,
    /// The first of a box's two children (0 for a leaf box).
    children: Vec<u32>,
    stride: usize,
}

impl BoxTree {
    pub(super) fn new(problem: &Problem, j: usize, e: &[f64]) -> BoxTree {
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
        let mut cands: Vec<(f64, u32)> = (0..allowed.len() as u32).map(|c| (0.0, c)).collect();
        build.push(&cands);
        let root = build.full[0].clone();
        build.split(&mut cands, 0, 0, &root);
        build.tree
    }

    pub(super) fn len(&self) -> usize {
        self.children.len()
    }

    pub(super) fn is_empty(&self) -> bool {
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
    /// Appends the box of `cands` (`.1` the candidates; a leaf until split).
    fn push(&mut self, cands: &[(f64, u32)]) {
        let (mut lo, mut hi) = (vec![f64::INFINITY; self.dim], vec![f64::NEG_INFINITY; self.dim]);
        for &(_, c) in cands {
            let f = &self.feat[c as usize * self.dim..(c as usize + 1) * self.dim];
            for t in 0..self.dim {
                lo[t] = lo[t].min(f[t]);
                hi[t] = hi[t].max(f[t]);
            }
        }
        for i in 0..self.dim / 3 {
            self.tree.data.extend_from_slice(&[hi[3 * i], lo[3 * i + 1], hi[3 * i + 1], hi[3 * i + 2]]);
        }
        self.tree.data.push(cands.iter().map(|&(_, c)| self.e[c as usize]).fold(f64::NEG_INFINITY, f64::max));
        self.tree.children.push(0);
        self.full.push((lo, hi));
    }

    /// Splits box `at` (whose candidates are `cands`) and its halves at the
    /// median of the feature of largest spread relative to the whole set's
    /// (`root`), to `depth`.
    fn split(&mut self, cands: &mut [(f64, u32)], at: usize, depth: usize, root: &(Vec<f64>, Vec<f64>)) {
        if cands.len() <= TREE_LEAF || depth >= MAX_TREE_DEPTH {
            return;
        }
        let (lo, hi) = &self.full[at];
        let axis = widest_feature(lo, hi, Some((&root.0, &root.1)));
        for e in cands.iter_mut() {
            e.0 = self.feat[e.1 as usize * self.dim + axis];
        }
        let (left, right) = median_split(cands, cands.len() / 2);
        let first = self.tree.len();
        self.tree.children[at] = first as u32;
        self.push(left);
        self.push(right);
        self.split(left, first, depth + 1, root);
        self.split(right, first + 1, depth + 1, root);
    }
}

impl<'a> Bounder<'a> {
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
            ln_mid: Vec::new(),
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
            // Rank-two entries: det W ≤ max a₀ · max a₂ over the box (W ⪰ 0).
            let det_w = if p.rank_two() { h0 * h2 } else { 0.0 };
            for (a, s) in sum.iter_mut().enumerate() {
                let (a0, a1, a2) = (m[0] + v0[a], m[1] + v1[a], m[2] + v2[a]);
                let det = a0 * a2 - a1 * a1;
                let sel = if a1 <= 0.0 { h1 } else { l1 };
                let q = a2 * h0 - 2.0 * a1 * sel + a0 * h2 + det_w;
                *s += r / (det + q);
            }
        }
        let with_assoc = self.with_gain;
        let e_box = root[4 * n];
        for (a, (&c, &s)) in allowed.iter().zip(sum.iter()).enumerate() {
            let e = if with_assoc { node.e_assoc + self.e[j][c as usize] + e_box } else { 0.0 };
            let value = if self.log {
                relax.leaf_shift - s.ln() + self.lambda * e
            } else {
                relax.leaf_scale / s + self.lambda * e
            };
            if !self.prunes(value, threshold) {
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

    /// The box tree's bound of the child `node` + (sensor `node.depth` =
    /// `c`), whose children are leaves, when it proves every completion
    /// below `threshold` (the largest bound of the boxes that did), `None`
    /// when a leaf box does not. In the linear domain: with
    /// `D_i = det(M'_i + w wᵀ) = det M'_i + wᵀ adj(M'_i) w`,
    /// `Σ_i 1/E_i = e^{−s} Σ_i relax.leaf_i / D_i`, no logarithm per child.
    pub(super) fn tree_bound(&self, node: &Node, relax: &Relaxation, c: u32, threshold: f64) -> Result<f64, f64> {
        let p = self.problem;
        let j = node.depth;
        let n = p.n_objects();
        let tree = &self.tree;
        let with_assoc = self.with_gain;
        let rank_two = p.rank_two();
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
                let q = if rank_two { q + v[0] * v[3] } else { q };
                sum += relax.leaf[i] / (k[3] + q);
            }
            let e = if with_assoc { e_fixed + bx[4 * n] } else { 0.0 };
            let value = if self.log { s - sum.ln() + self.lambda * e } else { scale / sum + self.lambda * e };
            if whole == f64::INFINITY {
                // The root box: a bound on the whole child.
                whole = value;
            }
            let children = tree.children[at];
            if self.prunes(value, threshold) {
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
}

/// The feature a k-d cell is split along: the one whose range `[lo, hi]`
/// over the cell is widest, relative to its range over the whole set
/// (`whole`; a feature constant over the whole set never) or, without
/// `whole`, absolutely; the first on ties. Both box structures split so:
/// the box tree here and the blocks of the cpu backend's inner loop.
pub(crate) fn widest_feature(lo: &[f64], hi: &[f64], whole: Option<(&[f64], &[f64])>) -> usize {
    let (mut axis, mut widest) = (0, -1.0);
    for t in 0..lo.len() {
        let spread = match whole {
            Some((wlo, whi)) => {
                let full = whi[t] - wlo[t];
                if full > 0.0 { (hi[t] - lo[t]) / full } else { 0.0 }
            }
            None => hi[t] - lo[t],
        };
        if spread > widest {
            (widest, axis) = (spread, t);
        }
    }
    axis
}

/// A candidate with its sort key: `(key, candidate)`.
pub(crate) type Keyed = (f64, u32);

/// Splits a k-d cell at position `at` of its `(key, candidate)` pairs: the
/// `at` pairs of smallest key go left (ties by candidate, so the halves are
/// the same whatever order the cell arrives in), in linear time.
pub(crate) fn median_split(keyed: &mut [Keyed], at: usize) -> (&mut [Keyed], &mut [Keyed]) {
    keyed.select_nth_unstable_by(at, |a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    keyed.split_at_mut(at)
}
