//! Contact selection of the tactile application (paper Section V,
//! eq. 60) on the GPU backend: `shaders/tactile/subsets.wgsl`.

use super::*;

/// Items (outer sites or pairs × blocks of last sites) per subset dispatch.
const SUBSET_CHUNK: u32 = 1 << 16;
/// Loop trips per last site in `subsets.wgsl`, rounded up: the site loop (1),
/// `chol_update` (4 columns × (6 loads + 6 pivots + 15 rotations) + 4 = 112)
/// and `factor_ln_det` (6): 119. A test runs blocks at llvmpipe's real limit.
pub const SUBSET_TRIPS: u64 = 128;
/// The largest whitened site factor entry the device takes: its square,
/// 10³⁶, stays below f32's largest, 3.4·10³⁸.
const MAX_WHITENED_FACTOR: f64 = 1e18;

impl crate::tactile::scorer::SubsetScorer for Gpu {
    fn name(&self) -> &'static str {
        "gpu"
    }

    /// The k-subset enumeration and the 6×6 log-determinants in
    /// `shaders/tactile/subsets.wgsl` (f32, Jacobi-scaled), the argmax reduced on the
    /// device; the host merges the dispatches' winners and rescales nothing:
    /// the subset is what the device chose.
    fn best_subset_with(
        &self,
        problem: &crate::tactile::problem::ContactProblem,
        base: &[usize],
        k: usize,
        progress: &dyn Progress,
    ) -> Result<(Vec<usize>, u64)> {
        use crate::tactile::problem::{binomial, free_sites};
        let free = free_sites(problem, base, k)?;
        let n = free.len();
        if k > 3 {
            return Err(backend_error(format!(
                "the gpu backend enumerates subsets of up to 3 sites, not {k}; use cpu"
            )));
        }
        if n > 65_535 {
            return Err(backend_error(format!("{n} free sites exceed the gpu backend's 65 535")));
        }
        let (pipeline, reduce) = self.subsets.get_or_init(|| {
            let mut p = self.lazy_pipeline("subsets", SUBSETS_WGSL, &["subsets", "reduce_partials"]);
            let reduce = p.pop().expect("two pipelines");
            (p.pop().expect("two pipelines"), reduce)
        });
        let sites = whitened_sites(problem, base, &free)?;
        let site_buf = self.storage("site factors", cast_slice(&sites))?;
        let outer_items = match k {
            1 | 2 => n as u64,
            _ => (n * (n - 1) / 2) as u64,
        };
        // Each invocation scores at most `block` last sites (a 6×6 Cholesky
        // and a site addition each, SUBSET_TRIPS loop trips), within the loop budget.
        let block = if k == 1 { 1 } else { ((self.loop_budget - LOOP_MARGIN) / SUBSET_TRIPS).clamp(1, n as u64) };
        let blocks = if k == 1 { 1 } else { (n as u64).div_ceil(block) };
        let items = outer_items * blocks;
        if items >= u32::MAX as u64 {
            return Err(backend_error(format!(
                "{} subsets of {k} of {n} sites exceed the device's 32-bit indexing; use cpu",
                binomial(n, k)
            )));
        }
        let outer = items as u32;
        let status = self.storage("status", &[0u8; 16])?;
        let mut best: Option<SubsetResult> = None;
        let better =
            |x: &SubsetResult, y: &SubsetResult| x.score > y.score || (x.score == y.score && x.sites < y.sites);
        let mut offset = 0u32;
        while offset < outer {
            let items = (outer - offset).min(SUBSET_CHUNK);
            let groups = items.div_ceil(64);
            let params = self.uniform(
                "subset params",
                &SubsetParams {
                    n: n as u32,
                    k: k as u32,
                    outer: offset + items,
                    offset,
                    block: block as u32,
                    blocks: blocks as u32,
                    ..Default::default()
                },
            )?;
            let partials = self.storage("partials", &vec![0u8; groups as usize * 16])?;
            let result = self.storage("result", &[0u8; 16])?;
            let reduce_params = self.uniform(
                "reduce params",
                &SubsetParams {
                    n: n as u32,
                    k: k as u32,
                    outer: groups,
                    offset: 0,
                    block: 1,
                    blocks: 1,
                    ..Default::default()
                },
            )?;
            let bind = self.bind(pipeline, &[(0, &params), (2, &site_buf), (3, &partials), (5, &status)]);
            let bind_reduce = self.bind(reduce, &[(0, &reduce_params), (3, &partials), (4, &result)]);
            let mut enc =
                self.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("subsets") });
            self.pass(&mut enc, pipeline, &bind, self.dispatch_grid(groups));
            self.pass(&mut enc, reduce, &bind_reduce, (1, 1));
            self.wait(self.submit(enc.finish()))?;
            let r: SubsetResult = pod_collect_to_vec::<u8, SubsetResult>(&self.read(&result, 16)?)[0];
            if best.as_ref().is_none_or(|b| better(&r, b)) {
                best = Some(r);
            }
            offset += items;
            // The subsets of the items dispatched so far, pro rata.
            let done = |o: u32| (binomial(n, k) as u128 * o as u128 / outer as u128) as u64;
            progress.advance(done(offset) - done(offset - items));
        }
        if self.read(&status, 4)? != [0, 0, 0, 0] {
            return Err(backend_error(format!(
                "{} ended a subset loop early (a driver limit on loop iterations per invocation); \
                 the result would have been wrong, so none is returned: use --backend cpu",
                self.adapter.name
            )));
        }
        let r = best.expect("at least one dispatch");
        if !r.score.is_finite() || r.score == f32::MIN || r.sites[0] == u32::MAX {
            return Err(backend_error("no subset had a finite ln det on the device"));
        }
        let positions: Vec<usize> = r.sites.iter().take(k).map(|&p| p as usize).collect();
        Ok((positions.into_iter().map(|p| free[p]).collect(), binomial(n, k)))
    }
}

/// The free sites' factors whitened by the base information, in f64 on the
/// host, rounded to f32 once (24 floats a site, row-major 6×4).
fn whitened_sites(
    problem: &crate::tactile::problem::ContactProblem,
    base: &[usize],
    free: &[usize],
) -> Result<Vec<f32>> {
    // Whitening by the base information (f64, on the host): with
    // J_base = L Lᵀ and V_s = L⁻¹ U_s, det(J_base + Σ A_s) =
    // det J_base · det(I + Σ V_s V_sᵀ). The device updates the factor I
    // by the columns of the V_s (`chol_update` in subsets.wgsl), so f32
    // never has to hold I + Σ V_s V_sᵀ, whose identity part a strongly
    // informative site buries: an edge whose whitened information
    // reached 4·10⁶ made the f32 Cholesky of the summed matrix fail,
    // and the best site was never offered.
    let j = problem.information_with(base);
    let l = nalgebra::Cholesky::new(nalgebra::Matrix6::from_row_slice(&j))
        .ok_or_else(|| Error::Numerical("the information before these contacts is not positive definite".into()))?
        .unpack();
    let whiten = |s: usize| -> Result<[f32; 24]> {
        // V = L⁻¹ U by forward substitution (row-major 6×4).
        let u = nalgebra::Matrix6x4::from_row_slice(&problem.factors[s]);
        let v = l.solve_lower_triangular(&u).expect("a Cholesky factor has a non-zero diagonal");
        let v: [f64; 24] = std::array::from_fn(|t| v[(t / 4, t % 4)]);
        // Squares and hypotenuses of these must stay finite in f32.
        if v.iter().any(|x| !(x.abs() <= MAX_WHITENED_FACTOR)) {
            return Err(backend_error(format!(
                "contact site {} ({}) is more than 10³⁶ times as informative as the prior \
                 in some direction, beyond f32 on the device; use --backend cpu",
                s, problem.sites[s].label
            )));
        }
        Ok(v.map(|x| x as f32))
    };
    let mut sites: Vec<f32> = Vec::with_capacity(24 * free.len());
    for &s in free {
        sites.extend_from_slice(&whiten(s)?);
    }
    Ok(sites)
}
