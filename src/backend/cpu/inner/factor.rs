//! The generic kernel: accumulate each object's packed information and
//! factor it (Cholesky), for any object count: the 4×4 `J_i` of eq. 22, or
//! a reduced table's `I + Σ W` of order `k ≥ 3` (its `ln det P_i⁻¹` added).

use super::*;
use crate::model::packed::{ln_det_cholesky, packed_index};

/// The generic accumulate-and-factor kernel.
pub(crate) struct FactorKernel<'a> {
    pub(crate) c: InnerSpace<'a>,
    /// `[i·len + k]`: packed `A_ij` of inner candidate `k`, object `i`
    /// (empty for a reduced table, whose entries the kernel reads in place).
    pub(crate) info: Vec<Sym4>,
}

/// `ln det J_i = ln det P_i⁻¹ + ln det(I + S)` of object `i` of a table
/// reduced to `k ≥ 3` dimensions, `S` the packed sum of its entries
/// ([`Problem::wide`]); −∞ where the factor fails (it cannot, `I + S ⪰ I`,
/// but for non-finite sums).
#[inline]
pub(crate) fn wide_ln_det(problem: &Problem, i: usize, sum: &[f64]) -> f64 {
    let mut m = [0.0; 21];
    let m = &mut m[..sum.len()];
    m.copy_from_slice(sum);
    for r in 0..problem.dims() {
        m[packed_index(r, r)] += 1.0;
    }
    problem.objects()[i].ln_det_info + ln_det_cholesky(m).unwrap_or(f64::NEG_INFINITY)
}

/// `out = Σ_j W` of object `i` over `(sensor, candidate)` pairs, in order.
#[inline]
pub(crate) fn wide_sum(problem: &Problem, i: usize, fixed: impl Iterator<Item = (usize, u32)>, out: &mut [f64]) {
    out.fill(0.0);
    for (j, c) in fixed {
        out.iter_mut().zip(problem.wide_entry(j, c as usize, i)).for_each(|(a, &b)| *a += b);
    }
}

impl<'a> FactorKernel<'a> {
    pub(crate) fn new(problem: &'a Problem, space: &'a SearchSpace) -> FactorKernel<'a> {
        let c = InnerSpace::new(problem, space, None);
        let len = c.inner.len();
        let mut info = vec![Sym4::ZERO; if problem.wide() { 0 } else { problem.n_objects() * len }];
        for i in 0..if problem.wide() { 0 } else { problem.n_objects() } {
            for (k, &cand) in c.inner.iter().enumerate() {
                info[i * len + k] = information(problem, c.inner_sensor, cand as usize, i);
            }
        }
        FactorKernel { c, info }
    }

    /// `ln_det[i·len + k] = ln det J_i` of inner candidate `k` after `outer`.
    fn ln_dets(&self, outer: &[u32], len: usize, ln_det: &mut [f64]) {
        let p = self.c.problem;
        let prefix = || self.c.outer_sensors.iter().copied().zip(outer.iter().copied());
        for i in 0..p.n_objects() {
            let out = &mut ln_det[i * len..(i + 1) * len];
            if p.wide() {
                let size = p.packed();
                let (mut pre, mut sum) = ([0.0; 21], [0.0; 21]);
                wide_sum(p, i, prefix(), &mut pre[..size]);
                for (o, &cand) in out.iter_mut().zip(self.c.inner) {
                    let w = p.wide_entry(self.c.inner_sensor, cand as usize, i);
                    sum[..size].iter_mut().zip(&pre[..size]).zip(w).for_each(|((s, &a), &b)| *s = a + b);
                    *o = wide_ln_det(p, i, &sum[..size]);
                }
                continue;
            }
            let mut pre = Sym4::from_matrix(&p.objects()[i].info);
            for (j, c) in prefix() {
                pre = pre.add(&information(p, j, c as usize, i));
            }
            for (k, o) in out.iter_mut().enumerate() {
                *o = pre.add(&self.info[i * len + k]).ln_det().unwrap_or(f64::NEG_INFINITY);
            }
        }
    }
}

impl InnerKernel for FactorKernel<'_> {
    fn space(&self) -> &InnerSpace<'_> {
        &self.c
    }

    fn score(&self, placement: &[u32]) -> f64 {
        crate::backend::cpu::tracking::factor_scores(self.c.problem, placement).score
    }

    fn fill(&self, outer: &[u32], out: &mut [f64], ln_det: &mut Vec<f64>) -> KernelValue {
        let p = self.c.problem;
        let len = out.len();
        let n = p.n_objects();
        ln_det.resize(n * len, 0.0);
        self.ln_dets(outer, len, ln_det);
        let ea0 = self.c.prefix_assoc(outer);
        let cfg = p.score();
        let mut per = vec![0.0; n];
        for k in 0..len {
            for i in 0..n {
                per[i] = ln_det[i * len + k];
            }
            out[k] = crate::tracking::score::with_gain(crate::tracking::score::ln_e_all(&per), ea0 + self.c.ea[k], cfg);
        }
        KernelValue::Score
    }
}
