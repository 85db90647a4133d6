//! The generic kernel: accumulate each object's packed 4×4 information and
//! factor it (Cholesky), for any object count.

use super::*;

/// The generic accumulate-and-factor kernel.
pub(crate) struct FactorKernel<'a> {
    pub(crate) c: InnerSpace<'a>,
    /// `[i·len + k]`: packed `A_ij` of inner candidate `k`, object `i`.
    pub(crate) info: Vec<Sym4>,
}

impl<'a> FactorKernel<'a> {
    pub(crate) fn new(problem: &'a Problem, space: &'a SearchSpace) -> FactorKernel<'a> {
        let c = InnerSpace::new(problem, space, None);
        let len = c.inner.len();
        let mut info = vec![Sym4::ZERO; problem.n_objects() * len];
        for i in 0..problem.n_objects() {
            for (k, &cand) in c.inner.iter().enumerate() {
                info[i * len + k] = information(problem, c.inner_sensor, cand as usize, i);
            }
        }
        FactorKernel { c, info }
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
        // ln_det[i·len + k] = ln det J_i of inner candidate k.
        ln_det.resize(n * len, 0.0);
        for i in 0..n {
            let mut pre = Sym4::from_matrix(&p.objects()[i].info);
            for (&j, &c) in self.c.outer_sensors.iter().zip(outer) {
                pre = pre.add(&information(p, j, c as usize, i));
            }
            let base = prior_ln_det(p, i);
            for k in 0..len {
                ln_det[i * len + k] = base + pre.add(&self.info[i * len + k]).ln_det().unwrap_or(f64::NEG_INFINITY);
            }
        }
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
