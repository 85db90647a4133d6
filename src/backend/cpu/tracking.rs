//! The fast CPU backend: f64, multi-threaded (rayon), built on the stage-1
//! table of [`Problem`] so that a placement costs only additions and one
//! small determinant per object.
//!
//! Two kernels compute `ln det J_i` with `J_i = P_i⁻¹ + Σ_j A_ij` (eq. 23, 27):
//!
//! * [`Kernel::Lemma`] (default). A camera's information `A_ij` is rank one
//!   and lives in the position block, so with `P_pp = L Lᵀ` and
//!   `w_ij = Lᵀ ∂h/∂o / √R`, Sylvester's identity gives
//!   `det J_i = det P_i⁻¹ · det(I₂ + Σ_j w_ij w_ijᵀ)`.
//!   With every sensor but the innermost fixed to `M₀ = I₂ + Σ w wᵀ`, the
//!   matrix determinant lemma makes the innermost candidate's determinant
//!   `det M₀ + wᵀ adj(M₀) w`: three multiply-adds on the packed `w wᵀ`.
//! * [`Kernel::Factor`], the generic accumulate-and-factor path: add the
//!   packed 4×4 `A_ij` to the prior information and take a 4×4 Cholesky.
//!   It assumes nothing about rank; tests check the two against each other
//!   and against the faer reference.
//!
//! Exhaustive search streams: the placements are enumerated as a mixed-radix
//! number, the outer sensors in parallel chunks and the innermost sensor as a
//! vectorised loop; each thread keeps its own top-k, merged at the end.

use super::{Cpu, Kernel};
use crate::backend::cpu::packed::Sym4;
use crate::backend::{Backend, Batch, Best, Leaves, Progress, Ranked, SearchSpace, TopK, check_best_args};
use crate::error::Result;
use crate::scenario::ScoreForm;
use crate::tracking::problem::Problem;
use crate::tracking::score::{Scores, scores};
use rayon::prelude::*;

/// Searches smaller than this run on the calling thread (thread hand-off
/// would cost more than the work).
const PARALLEL_MIN_PLACEMENTS: u64 = 1 << 16;
/// Outer prefixes per parallel work item.
const OUTER_CHUNK: u64 = 16;

/// The objects' prior information in shifted form: `shift = min_i ln det P_i⁻¹`
/// and `weight_i = exp(shift − ln det P_i⁻¹) ∈ (0, 1]`, so that
/// `1/E_all = e^−shift Σ_i weight_i / det(I + W_i)` never overflows.
struct Prior {
    shift: f64,
    weight: Vec<f64>,
}

impl Prior {
    fn new(problem: &Problem) -> Prior {
        let shift = problem.objects().iter().map(|o| o.ln_det_info).fold(f64::INFINITY, f64::min);
        Prior { shift, weight: problem.objects().iter().map(|o| (shift - o.ln_det_info).exp()).collect() }
    }
}

/// Scores of one placement by the whitened 2×2 form (see the module docs):
/// one `ln` per placement, no 4×4 algebra.
fn lemma_scores(problem: &Problem, prior: &Prior, placement: &[u32]) -> Scores {
    let mut inv = 0.0;
    for (i, wt) in prior.weight.iter().enumerate() {
        let mut w = [0.0; 3];
        for (j, &c) in placement.iter().enumerate() {
            let e = problem.entry(j, c as usize, i).white;
            w = [w[0] + e[0], w[1] + e[1], w[2] + e[2]];
        }
        inv += wt / ((1.0 + w[0]) * (1.0 + w[2]) - w[1] * w[1]);
    }
    let cfg = &problem.scenario().score;
    let e_assoc = if problem.n_objects() > 1 {
        -placement.iter().enumerate().map(|(j, &c)| problem.sensor(j).inv_d[c as usize]).sum::<f64>()
    } else {
        0.0
    };
    let ln_e_all = prior.shift - inv.ln();
    let score = match cfg.form {
        ScoreForm::Paper => prior.shift.exp() / inv + cfg.lambda * e_assoc,
        ScoreForm::Log => ln_e_all + cfg.lambda * e_assoc,
    };
    Scores { score, ln_e_all, e_assoc }
}

/// Scores of one placement by accumulating packed 4×4 information and
/// factoring it (the generic path).
fn factor_scores(problem: &Problem, placement: &[u32]) -> Scores {
    let n = problem.n_objects();
    // No allocation for the common small N.
    let mut stack = [0.0; 16];
    let mut heap = Vec::new();
    let ln_det = if n <= stack.len() {
        &mut stack[..n]
    } else {
        heap.resize(n, 0.0);
        &mut heap[..]
    };
    for (i, out) in ln_det.iter_mut().enumerate() {
        let mut j_i = Sym4::from_matrix(&problem.objects()[i].info);
        for (j, &c) in placement.iter().enumerate() {
            j_i = j_i.add(&information(problem, j, c as usize, i));
        }
        // A valid prior makes J_i positive definite (SPEC 1.4).
        *out = j_i.ln_det().unwrap_or(f64::NEG_INFINITY);
    }
    let inv_d = placement.iter().enumerate().map(|(j, &c)| problem.sensor(j).inv_d[c as usize]);
    scores(ln_det, inv_d, &problem.scenario().score)
}

/// Packed 4×4 `A_ij = Hᵀ H / R` of eq. 22 (zero when invisible).
#[inline]
fn information(problem: &Problem, j: usize, c: usize, i: usize) -> Sym4 {
    match &problem.entry(j, c, i).obs {
        Some(o) => Sym4::ZERO.add_outer(&o.jacobian(), 1.0 / o.variance),
        None => Sym4::ZERO,
    }
}

/// How the values a kernel writes relate to the score `I`.
#[derive(Debug, Clone, Copy)]
enum Proxy {
    /// The value is the score.
    Score,
    /// `score = base + ln(value)` (monotone).
    LnPlus(f64),
}

impl Proxy {
    #[inline(always)]
    fn score(self, v: f64) -> f64 {
        match self {
            Proxy::Score => v,
            Proxy::LnPlus(b) => b + v.ln(),
        }
    }
    #[inline(always)]
    fn threshold(self, score: f64) -> f64 {
        match self {
            Proxy::Score => score,
            Proxy::LnPlus(b) => (score - b).exp(),
        }
    }
}

/// One inner loop: all candidates of the innermost sensor for a fixed prefix.
trait InnerKernel: Sync {
    /// Writes one value per inner candidate into `out` and says how it maps to
    /// the score. `outer` holds the candidates of the outer sensors; `scratch`
    /// is the kernel's own reusable buffer.
    fn fill(&self, outer: &[u32], out: &mut [f64], scratch: &mut Vec<f64>) -> Proxy;
}

/// Per-search constants shared by both kernels.
struct Common<'a> {
    problem: &'a Problem,
    /// Innermost sensor and its allowed candidates.
    inner_sensor: usize,
    /// The sensor of each outer position.
    outer_sensors: Vec<usize>,
    inner: &'a [u32],
    lambda: f64,
    form: ScoreForm,
    /// `−1/D_j` per inner candidate (0 with one object).
    ea: Vec<f64>,
    with_assoc: bool,
}

impl<'a> Common<'a> {
    /// `outer_sensors[p]` is the sensor of the space's position `p`, the last
    /// position is the inner sensor (identity order: `None`).
    fn new(problem: &'a Problem, space: &'a SearchSpace, order: Option<&[usize]>) -> Common<'a> {
        let m = space.sensors.len();
        let outer_sensors: Vec<usize> = order.map_or_else(|| (0..m - 1).collect(), |o| o[..m - 1].to_vec());
        let inner_sensor = order.map_or(m - 1, |o| o[m - 1]);
        let inner = &space.sensors[m - 1][..];
        let with_assoc = problem.n_objects() > 1;
        let table = problem.sensor(inner_sensor);
        let ea = inner.iter().map(|&c| if with_assoc { -table.inv_d[c as usize] } else { 0.0 }).collect();
        let cfg = &problem.scenario().score;
        Common { problem, outer_sensors, inner_sensor, inner, lambda: cfg.lambda, form: cfg.form, ea, with_assoc }
    }

    /// `E_a` of the outer sensors.
    #[inline]
    fn prefix_assoc(&self, outer: &[u32]) -> f64 {
        if !self.with_assoc {
            return 0.0;
        }
        -self.outer_sensors.iter().zip(outer).map(|(&j, &c)| self.problem.sensor(j).inv_d[c as usize]).sum::<f64>()
    }
}

/// The determinant-lemma kernel (see the module docs).
struct LemmaKernel<'a> {
    c: Common<'a>,
    /// `[(i·3 + t)·len + k]`: packed `w wᵀ` of inner candidate `k`, object `i`.
    white: std::borrow::Cow<'a, [f64]>,
    prior: Prior,
    /// Log form: `exp(λ (ea_k − max ea))` when its range is safe.
    exp_ea: Option<(Vec<f64>, f64)>,
    /// Whether `Π_i det(I + W_i)` is sure to stay finite, so the fused
    /// single-division loop may be used.
    product_safe: bool,
}

impl<'a> LemmaKernel<'a> {
    fn new(problem: &'a Problem, space: &'a SearchSpace, order: Option<&[usize]>) -> LemmaKernel<'a> {
        let c = Common::new(problem, space, order);
        let (n, len) = (problem.n_objects(), c.inner.len());
        let table = problem.sensor(c.inner_sensor);
        // The full candidate list (sorted and distinct, so of full length)
        // borrows the problem's own table.
        let white = if len == table.candidates.len() {
            std::borrow::Cow::Borrowed(&table.white_soa[..])
        } else {
            let mut white = vec![0.0; n * 3 * len];
            for (k, &cand) in c.inner.iter().enumerate() {
                for i in 0..n {
                    let w = problem.entry(c.inner_sensor, cand as usize, i).white;
                    for t in 0..3 {
                        white[(i * 3 + t) * len + k] = w[t];
                    }
                }
            }
            std::borrow::Cow::Owned(white)
        };
        let exp_ea = match c.form {
            ScoreForm::Paper => None,
            ScoreForm::Log => {
                let hi = c.ea.iter().fold(f64::NEG_INFINITY, |m, &v| m.max(v));
                let lo = c.ea.iter().fold(f64::INFINITY, |m, &v| m.min(v));
                // exp(λ (lo − hi)) must stay far from underflow for the proxy to be exact.
                (c.lambda * (hi - lo) < 600.0)
                    .then(|| (c.ea.iter().map(|&v| (c.lambda * (v - hi)).exp()).collect(), hi))
            }
        };
        let product_safe =
            n <= MAX_FUSED_OBJECTS && (0..n).map(|i| problem.ln_gain_upper_bound(i)).sum::<f64>() < 600.0;
        LemmaKernel { c, white, prior: Prior::new(problem), exp_ea, product_safe }
    }

    /// `det(I + W_i)` of the outer sensors as `(det M₀, adj coefficients)`.
    #[inline(always)]
    fn prefix(&self, outer: &[u32], i: usize) -> (f64, [f64; 3]) {
        let p = self.c.problem;
        let mut w = [0.0; 3];
        for (&j, &c) in self.c.outer_sensors.iter().zip(outer) {
            let e = p.entry(j, c as usize, i).white;
            w = [w[0] + e[0], w[1] + e[1], w[2] + e[2]];
        }
        let (m00, m01, m11) = (1.0 + w[0], w[1], 1.0 + w[2]);
        (m00 * m11 - m01 * m01, [m11, -2.0 * m01, m00])
    }

    /// The fused loop for `N` objects: `out[k] = Π_i d_i / Σ_i wt_i Π_{l≠i} d_l
    /// = e^shift / E_all⁻¹`, one division per placement, everything in registers.
    #[inline(always)]
    fn fused<const N: usize>(&self, outer: &[u32], out: &mut [f64]) {
        let len = out.len();
        let mut det0 = [0.0; N];
        let mut coef = [[0.0; 3]; N];
        let mut wt = [0.0; N];
        let mut a: [[&[f64]; 3]; N] = [[&[]; 3]; N];
        for i in 0..N {
            (det0[i], coef[i]) = self.prefix(outer, i);
            wt[i] = self.prior.weight[i];
            let base = i * 3 * len;
            for t in 0..3 {
                a[i][t] = &self.white[base + t * len..base + (t + 1) * len];
            }
        }
        for k in 0..len {
            let (mut num, mut den) = (0.0, 1.0);
            for i in 0..N {
                // det(M₀ + w wᵀ) = det M₀ + wᵀ adj(M₀) w (determinant lemma)
                let d = det0[i] + coef[i][0] * a[i][0][k] + coef[i][1] * a[i][1][k] + coef[i][2] * a[i][2][k];
                num = num * d + wt[i] * den;
                den *= d;
            }
            out[k] = den / num;
        }
    }

    /// The general loop: `out[k] = 1 / Σ_i wt_i / d_i`, one division per object.
    fn general(&self, outer: &[u32], out: &mut [f64]) {
        let len = out.len();
        out.fill(0.0);
        for i in 0..self.c.problem.n_objects() {
            let (det0, [c0, c1, c2]) = self.prefix(outer, i);
            let wt = self.prior.weight[i];
            let base = i * 3 * len;
            let a0 = &self.white[base..base + len];
            let a1 = &self.white[base + len..base + 2 * len];
            let a2 = &self.white[base + 2 * len..base + 3 * len];
            for k in 0..len {
                let det = det0 + c0 * a0[k] + c1 * a1[k] + c2 * a2[k];
                out[k] += wt / det;
            }
        }
        for o in out.iter_mut() {
            *o = 1.0 / *o;
        }
    }
}

/// Object counts with a fused, register-resident inner loop.
const MAX_FUSED_OBJECTS: usize = 4;

impl InnerKernel for LemmaKernel<'_> {
    fn fill(&self, outer: &[u32], out: &mut [f64], _: &mut Vec<f64>) -> Proxy {
        // out[k] = E_all · e^−shift, the shifted estimate term of eq. 19.
        match (self.product_safe, self.c.problem.n_objects()) {
            (true, 1) => self.fused::<1>(outer, out),
            (true, 2) => self.fused::<2>(outer, out),
            (true, 3) => self.fused::<3>(outer, out),
            (true, 4) => self.fused::<4>(outer, out),
            _ => self.general(outer, out),
        }
        let ea0 = self.c.prefix_assoc(outer);
        let lam = self.c.lambda;
        match (self.c.form, &self.exp_ea) {
            (ScoreForm::Paper, _) => {
                let scale = self.prior.shift.exp();
                for (o, &ea) in out.iter_mut().zip(&self.c.ea) {
                    *o = scale * *o + lam * (ea0 + ea);
                }
                Proxy::Score
            }
            (ScoreForm::Log, Some((exp_ea, hi))) => {
                for (o, &e) in out.iter_mut().zip(exp_ea) {
                    *o *= e;
                }
                Proxy::LnPlus(self.prior.shift + lam * (ea0 + hi))
            }
            (ScoreForm::Log, None) => {
                for (o, &ea) in out.iter_mut().zip(&self.c.ea) {
                    *o = self.prior.shift + o.ln() + lam * (ea0 + ea);
                }
                Proxy::Score
            }
        }
    }
}

/// The generic accumulate-and-factor kernel.
struct FactorKernel<'a> {
    c: Common<'a>,
    /// `[i·len + k]`: packed `A_ij` of inner candidate `k`, object `i`.
    info: Vec<Sym4>,
}

impl<'a> FactorKernel<'a> {
    fn new(problem: &'a Problem, space: &'a SearchSpace) -> FactorKernel<'a> {
        let c = Common::new(problem, space, None);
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
    fn fill(&self, outer: &[u32], out: &mut [f64], ln_det: &mut Vec<f64>) -> Proxy {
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
            for k in 0..len {
                ln_det[i * len + k] = pre.add(&self.info[i * len + k]).ln_det().unwrap_or(f64::NEG_INFINITY);
            }
        }
        let ea0 = self.c.prefix_assoc(outer);
        let cfg = &p.scenario().score;
        let mut per = vec![0.0; n];
        for k in 0..len {
            for i in 0..n {
                per[i] = ln_det[i * len + k];
            }
            out[k] = crate::tracking::score::combine(crate::tracking::score::ln_e_all(&per), ea0 + self.c.ea[k], cfg);
        }
        Proxy::Score
    }
}

/// Scores every innermost candidate after the outer sensors `outer` and
/// offers to `top` those that can enter it and reach `floor` (a score every
/// placement worth keeping reaches; −∞ for none). `base_key` is the key of
/// the first inner candidate.
#[inline]
#[allow(clippy::too_many_arguments)]
fn offer_inner<K: InnerKernel>(
    kernel: &K,
    outer: &[u32],
    base_key: u64,
    top: &mut TopK,
    top_k: usize,
    floor: f64,
    buf: &mut [f64],
    scratch: &mut Vec<f64>,
) {
    let proxy = kernel.fill(outer, buf, scratch);
    let need = if top.len() < top_k { floor } else { top.threshold().max(floor) };
    let thr = if need == f64::NEG_INFINITY { f64::NEG_INFINITY } else { proxy.threshold(need) };
    for (k, &v) in buf.iter().enumerate() {
        if v >= thr {
            top.offer(proxy.score(v), base_key + k as u64);
        }
    }
}

/// The streaming exhaustive enumeration shared by both kernels.
fn enumerate<K: InnerKernel>(
    kernel: &K,
    space: &SearchSpace,
    top_k: usize,
    total: u64,
    progress: &dyn Progress,
) -> TopK {
    let m = space.sensors.len();
    let inner_len = space.sensors[m - 1].len();
    let outer_space = SearchSpace { sensors: space.sensors[..m - 1].to_vec() };
    let n_outer = total / inner_len as u64;
    let run = |range: std::ops::Range<u64>, top: &mut TopK, buf: &mut Vec<f64>, scratch: &mut Vec<f64>| {
        let mut outer = vec![0u32; m - 1];
        for okey in range {
            outer_space.decode_into(okey, &mut outer);
            offer_inner(kernel, &outer, okey * inner_len as u64, top, top_k, f64::NEG_INFINITY, buf, scratch);
        }
    };
    let fresh = || (TopK::new(top_k), vec![0.0; inner_len], Vec::new());
    if total < PARALLEL_MIN_PLACEMENTS {
        let (mut top, mut buf, mut scratch) = fresh();
        run(0..n_outer, &mut top, &mut buf, &mut scratch);
        progress.advance(total);
        return top;
    }
    let chunks = n_outer.div_ceil(OUTER_CHUNK);
    (0..chunks)
        .into_par_iter()
        .fold(fresh, |(mut top, mut buf, mut scratch), ch| {
            let lo = ch * OUTER_CHUNK;
            let hi = (lo + OUTER_CHUNK).min(n_outer);
            run(lo..hi, &mut top, &mut buf, &mut scratch);
            progress.advance((hi - lo) * inner_len as u64);
            (top, buf, scratch)
        })
        .map(|(top, _, _)| top)
        .reduce(|| TopK::new(top_k), TopK::merge)
}

/// The cpu backend's [`Leaves`]: the lemma kernel's loop over the last
/// sensor, in f64.
pub struct CpuLeaves<'a> {
    kernel: LemmaKernel<'a>,
    space: SearchSpace,
    top_k: usize,
}

impl<'a> CpuLeaves<'a> {
    /// The last sensor's loop over all its candidates.
    pub fn new(problem: &'a Problem, space: &'a SearchSpace, top_k: usize) -> CpuLeaves<'a> {
        CpuLeaves { kernel: LemmaKernel::new(problem, space, None), space: space.clone(), top_k }
    }
}

impl Leaves for CpuLeaves<'_> {
    fn len(&self) -> usize {
        self.kernel.c.inner.len()
    }

    fn offer(&self, outer: &[u32], outer_key: u64, top: &mut TopK, floor: f64, buf: &mut Vec<f64>) {
        buf.resize(self.len(), 0.0);
        let key = outer_key * self.len() as u64;
        offer_inner(&self.kernel, outer, key, top, self.top_k, floor, buf, &mut Vec::new());
    }

    fn ranked(&self, top: &TopK) -> Vec<Ranked> {
        ranked(&self.space, top, Cpu::default().scorer(self.kernel.c.problem))
    }
}

/// The one sensor of `space` with several candidates, when every other has
/// exactly one and it is not the last (then a key is its candidate's position).
fn single_free_inner(space: &SearchSpace) -> Option<usize> {
    let m = space.sensors.len();
    let mut free = (0..m).filter(|&j| space.sensors[j].len() > 1);
    match (free.next(), free.next()) {
        (Some(j), None) if j + 1 < m => Some(j),
        _ => None,
    }
}

/// Decodes and rescores the keys of `top`.
fn ranked(space: &SearchSpace, top: &TopK, score: impl Fn(&[u32]) -> Scores) -> Vec<Ranked> {
    top.sorted()
        .iter()
        .map(|&(_, key)| {
            let placement = space.decode(key);
            Ranked { scores: score(&placement), placement }
        })
        .collect()
}

impl Cpu {
    /// A CPU backend with the given kernel.
    pub fn with_kernel(kernel: Kernel) -> Cpu {
        Cpu { kernel }
    }

    /// The f64 scores of one placement with the chosen kernel.
    pub fn score(&self, problem: &Problem, placement: &[u32]) -> Scores {
        match self.kernel {
            Kernel::Lemma => lemma_scores(problem, &Prior::new(problem), placement),
            Kernel::Factor => factor_scores(problem, placement),
        }
    }

    fn scorer<'a>(&self, problem: &'a Problem) -> impl Fn(&[u32]) -> Scores + Sync + 'a {
        let kernel = self.kernel;
        let prior = Prior::new(problem);
        move |placement| match kernel {
            Kernel::Lemma => lemma_scores(problem, &prior, placement),
            Kernel::Factor => factor_scores(problem, placement),
        }
    }
}

impl Backend for Cpu {
    fn name(&self) -> &'static str {
        "cpu"
    }

    fn describe(&self) -> String {
        let kernel = match self.kernel {
            Kernel::Lemma => "determinant lemma",
            Kernel::Factor => "4×4 Cholesky",
        };
        format!("cpu (f64, {kernel}, {} threads)", rayon::current_num_threads())
    }

    fn score_batch(&self, problem: &Problem, batch: Batch<'_>) -> Result<Vec<Scores>> {
        batch.validate(problem)?;
        let score = self.scorer(problem);
        Ok((0..batch.len()).into_par_iter().with_min_len(4096).map(|k| score(batch.get(k))).collect())
    }

    fn best(&self, problem: &Problem, space: &SearchSpace, top_k: usize, progress: &dyn Progress) -> Result<Best> {
        let total = check_best_args(problem, space, top_k)?;
        if let Some(j) = single_free_inner(space).filter(|_| self.kernel == Kernel::Lemma) {
            // One free sensor that is not the innermost (coordinate ascent):
            // make it the inner loop. With every other sensor fixed, the keys
            // of both orders are the free candidate's position.
            let m = space.sensors.len();
            let order: Vec<usize> = (0..m).filter(|&l| l != j).chain(std::iter::once(j)).collect();
            let permuted = SearchSpace { sensors: order.iter().map(|&l| space.sensors[l].clone()).collect() };
            let kernel = LemmaKernel::new(problem, &permuted, Some(&order));
            let top = enumerate(&kernel, &permuted, top_k, total, progress);
            return Ok(Best { ranked: ranked(space, &top, self.scorer(problem)), evaluated: total });
        }
        let top = match self.kernel {
            Kernel::Lemma => enumerate(&LemmaKernel::new(problem, space, None), space, top_k, total, progress),
            Kernel::Factor => enumerate(&FactorKernel::new(problem, space), space, top_k, total, progress),
        };
        Ok(Best { ranked: ranked(space, &top, self.scorer(problem)), evaluated: total })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::generate::{RandomSpec, random_scenario};

    /// The fused single-division loop and the general loop are the same function.
    #[test]
    fn fused_and_general_lemma_loops_agree() {
        for objects in 1..=4 {
            for seed in 0..20u64 {
                let form = if seed % 2 == 0 { ScoreForm::Paper } else { ScoreForm::Log };
                let s = random_scenario(
                    seed * 7 + objects as u64,
                    &RandomSpec { sensors: 2, objects, max_pitches: 2, form },
                );
                let p = Problem::new(&s).unwrap();
                let space = SearchSpace::full(&p);
                let k = LemmaKernel::new(&p, &space, None);
                assert!(k.product_safe);
                let len = space.sensors[1].len();
                let (mut a, mut b) = (vec![0.0; len], vec![0.0; len]);
                for outer in [0u32, 17, 124] {
                    let outer = [outer];
                    match objects {
                        1 => k.fused::<1>(&outer, &mut a),
                        2 => k.fused::<2>(&outer, &mut a),
                        3 => k.fused::<3>(&outer, &mut a),
                        _ => k.fused::<4>(&outer, &mut a),
                    }
                    k.general(&outer, &mut b);
                    for (x, y) in a.iter().zip(&b) {
                        assert!((x - y).abs() <= 1e-13 * y.abs(), "{x} vs {y}");
                    }
                }
            }
        }
    }
}
