//! The geometry of the bounds: visibility groups, convex hulls of `±w`
//! and Pareto sets.

use super::*;

/// The allowed candidates of sensor `j` grouped by the set of objects they
/// see, each group with its per-object hull vertices and its largest `e`.
pub(super) fn groups(problem: &Problem, j: usize, e: &[f64]) -> Vec<Group> {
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
