//! The kernel of a table reduced to `k > 3` dimensions (SPEC 4, an object
//! whose entries span four to six whitened dimensions, such as a planar
//! radar's range, bearing and range rate on `[x, vx, y, vy]`;
//! [`Problem::dims`]): every inner candidate scored by the placement
//! arithmetic itself.
//!
//! With the outer sensors fixed to the packed sum `S₀ = Σ_outer W` per
//! object, a candidate's `d_i = det(I + S₀ + W)` is taken by the `L D Lᵀ`
//! pivots of [`crate::model::packed::det_spd`] (`k (k + 1) / 2` additions,
//! then about `k³ / 3` multiply-adds and `k (k − 1) / 2` divisions), and
//! `r = 1 / Σ_i wt_i / d_i` by [`Arith::ratio`]. Past three dimensions no
//! expansion of `det(M₀ + W)` is affine in a few terms of `W` (the 3 × 3
//! kernel's is, [`super::WideKernel`]), so there is no box of terms to
//! skip blocks by: the screen scores every candidate, in the arithmetic that
//! decides when the inner sensor is the last.

use super::*;
use crate::backend::cpu::placement::Arith;

/// The order-`k` kernel, `P = k (k + 1) / 2` packed values per object
/// (see the module docs).
pub(crate) struct PivotKernel<'a, const P: usize> {
    pub(crate) c: InnerSpace<'a>,
    /// `[(k · N + i) · P ..][..P]`: the packed `W` of inner candidate `k`
    /// and object `i`, in the inner list's order.
    entries: Vec<f64>,
    /// The placement arithmetic that decides ([`Arith::of`]).
    arith: Arith,
}

impl<'a, const P: usize> PivotKernel<'a, P> {
    pub(crate) fn new(problem: &'a Problem, space: &'a SearchSpace, order: Option<&[usize]>) -> PivotKernel<'a, P> {
        let c = InnerSpace::new(problem, space, order);
        let n = problem.n_objects();
        let entries = c
            .inner
            .iter()
            .flat_map(|&cand| (0..n).flat_map(move |i| problem.wide_entry(c.inner_sensor, cand as usize, i)))
            .copied()
            .collect();
        PivotKernel { c, entries, arith: Arith::new(problem) }
    }

    /// `S₀ = Σ_outer W` of every object after `outer`, in sensor order
    /// (`N · P` values).
    fn prefix(&self, outer: &[u32]) -> Vec<f64> {
        let p = self.c.problem;
        let n = p.n_objects();
        let mut sum = vec![0.0; n * P];
        for (&j, &c) in self.c.outer_sensors.iter().zip(outer) {
            for i in 0..n {
                let at = &mut sum[i * P..(i + 1) * P];
                at.iter_mut().zip(p.wide_entry(j, c as usize, i)).for_each(|(a, &b)| *a += b);
            }
        }
        sum
    }
}

impl<const P: usize> InnerKernel for PivotKernel<'_, P> {
    fn space(&self) -> &InnerSpace<'_> {
        &self.c
    }

    fn score(&self, placement: &[u32]) -> f64 {
        self.arith.of(self.c.problem, placement).score
    }

    fn fill(&self, outer: &[u32], out: &mut [f64], _scratch: &mut Vec<f64>) -> KernelValue {
        let n = self.c.problem.n_objects();
        let prefix = self.prefix(outer);
        let ea0 = self.c.prefix_assoc(outer);
        for (k, (o, &ea)) in out.iter_mut().zip(&self.c.ea).enumerate() {
            let r = self.arith.ratio(n, |i| {
                let (s, w) = (&prefix[i * P..(i + 1) * P], &self.entries[(k * n + i) * P..(k * n + i + 1) * P]);
                let sum: [f64; P] = std::array::from_fn(|t| s[t] + w[t]);
                Arith::det_of::<P>(&sum)
            });
            *o = self.arith.score(r, ea0 + self.c.lambda * ea);
        }
        KernelValue::Score
    }
}
