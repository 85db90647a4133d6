//! The geometry of the bounds: visibility groups, convex hulls of `±w`
//! and Pareto sets.

use super::*;

/// The hull of a set of candidates' packed entries for one object (module
/// docs of [`super`]): the packed `w wᵀ` at the vertices of the convex hull
/// of their `±w`, over which a convex quadratic form `q(w) = wᵀ B w`
/// (`B ⪰ 0`, linear in the packed `w wᵀ`) takes its maximum.
///
/// A placement table's entry of rank two (SPEC 4, m > 1) is `W = u uᵀ + v vᵀ`
/// by its eigen-decomposition (`u` the major axis), so the linear form
/// `tr(B W) = q(u) + q(v)` is at most the maximum over the major axes' hull
/// plus that over the minor axes' hull, and `det W = (u × v)²`, the
/// Cauchy–Binet term of the pair, is at most `det_max`. For rank-one
/// entries (every camera) `minor` is empty and `det_max` is 0, so the bounds
/// add exact zeros.
#[derive(Debug, Clone, Default)]
pub(super) struct Hull {
    pub(super) major: Vec<[f64; 3]>,
    pub(super) minor: Vec<[f64; 3]>,
    pub(super) det_max: f64,
}

impl Hull {
    /// The hull of `white` (packed entries, of rank two where `rank_two`).
    pub(super) fn of(white: &[[f64; 3]], rank_two: bool) -> Hull {
        let vertices = |pts: &[[f64; 3]]| hull_vertices(pts).into_iter().map(|k| pts[k]).collect::<Vec<_>>();
        if !rank_two {
            return Hull { major: vertices(white), minor: Vec::new(), det_max: 0.0 };
        }
        let (major, minor): (Vec<[f64; 3]>, Vec<[f64; 3]>) = white.iter().map(axes).unzip();
        let det_max = white.iter().map(|w| det2(w).max(0.0)).fold(0.0, f64::max);
        Hull { major: vertices(&major), minor: vertices(&minor), det_max }
    }

    /// The largest linear form `q` (of a packed `w wᵀ`) over the hull's
    /// entries: `max q(u) + max q(v)`, each at least 0.
    #[inline]
    pub(super) fn max_linear(&self, q: impl Fn(&[f64; 3]) -> f64) -> f64 {
        let top = |pts: &[[f64; 3]]| pts.iter().map(&q).fold(0.0, f64::max);
        top(&self.major) + top(&self.minor)
    }

    /// The largest `tr W` of the hull's entries, or more.
    pub(super) fn norm(&self) -> f64 {
        self.max_linear(|v| v[0] + v[2])
    }

    /// The largest `Σ (x × y)²` over one entry of each hull, `x` and `y`
    /// running over the entries' axes (Cauchy–Binet: the cross part of
    /// `det(W_a + W_b)`): `max (w × v)²` over two sets is attained at hull
    /// vertices (`|w × v|` is linear in each argument), and
    /// `(w × v)² = w0² v1² − 2 w0w1 v0v1 + w1² v0²` in the packed entries.
    pub(super) fn cross_max(a: &Hull, b: &Hull) -> f64 {
        let pair = |x: &[[f64; 3]], y: &[[f64; 3]]| {
            x.iter()
                .flat_map(|u| y.iter().map(move |v| u[0] * v[2] - 2.0 * u[1] * v[1] + u[2] * v[0]))
                .fold(0.0, f64::max)
        };
        pair(&a.major, &b.major) + pair(&a.major, &b.minor) + pair(&a.minor, &b.major) + pair(&a.minor, &b.minor)
    }
}

/// The packed `u uᵀ` and `v vᵀ` of a packed PSD `W`'s eigen-axes
/// ([`crate::model::packed::eigen_axes`]), whose sum is `W` to rounding.
pub(super) fn axes(w: &[f64; 3]) -> ([f64; 3], [f64; 3]) {
    let (u, v) = crate::model::packed::eigen_axes(w);
    let packed = |x: [f64; 2]| [x[0] * x[0], x[0] * x[1], x[1] * x[1]];
    (packed(u), packed(v))
}

/// The allowed candidates of sensor `j` grouped by the set of objects they
/// see, each group with its per-object hull vertices and its largest `e`.
pub(super) fn groups(problem: &Problem, j: usize, e: &[f64]) -> Vec<Group> {
    let n = problem.n_objects();
    patterns(problem, j)
        .into_iter()
        .map(|list| Group {
            hull: (0..n)
                .map(|i| {
                    let white: Vec<[f64; 3]> = list.iter().map(|&c| problem.entry(j, c as usize, i).white).collect();
                    Hull::of(&white, problem.rank_two())
                })
                .collect(),
            e_max: list.iter().map(|&c| e[c as usize]).fold(f64::NEG_INFINITY, f64::max),
        })
        .collect()
}

/// Sensor `j`'s allowed candidates grouped by the set of objects they see
/// (`tr W > 0`), in order of first appearance; one group of all of them
/// past [`MAX_GROUPS`] patterns.
pub(super) fn patterns(problem: &Problem, j: usize) -> Vec<Vec<u32>> {
    let n = problem.n_objects();
    let mut members: Vec<(Vec<bool>, Vec<u32>)> = Vec::new();
    for &c in problem.allowed(j) {
        let pattern: Vec<bool> = (0..n).map(|i| problem.entry_trace(j, c as usize, i) > 0.0).collect();
        match members.iter_mut().find(|(p, _)| *p == pattern) {
            Some((_, list)) => list.push(c),
            None => members.push((pattern, vec![c])),
        }
    }
    if members.len() > MAX_GROUPS {
        return vec![problem.allowed(j).to_vec()];
    }
    members.into_iter().map(|(_, list)| list).collect()
}

/// The indices of the packed `w wᵀ` in `white` whose `±w` are vertices of
/// the convex hull of all of them (`w = (√v0, sgn(v1)·√v2)`; zero vectors
/// are left out, their quadratic form is 0). Andrew's monotone chain; a
/// point dropped by a rounded orientation test lies within a few ulps of a
/// hull edge, so its quadratic form exceeds the vertices' maximum by a few
/// ulps at most, far inside [`PRUNE_MARGIN`]. Each index appears once.
pub(super) fn hull_vertices(white: &[[f64; 3]]) -> Vec<usize> {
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
pub(super) fn pareto_front(points: &[f64], dim: usize) -> Vec<f64> {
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
