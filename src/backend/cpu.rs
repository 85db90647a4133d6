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

use super::{Backend, Batch, Best, Progress, Ranked, SearchSpace, TopK, check_best_args};
use crate::error::Result;
use crate::linalg::Sym4;
use crate::problem::Problem;
use crate::scenario::ScoreForm;
use crate::score::{Scores, scores};
use rayon::prelude::*;

/// Which determinant kernel the CPU backend uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Kernel {
    /// Whitened 2×2 form with the determinant lemma (fast).
    #[default]
    Lemma,
    /// Packed 4×4 accumulate-and-Cholesky (generic).
    Factor,
}

/// The fast CPU backend.
#[derive(Debug, Clone, Copy, Default)]
pub struct Cpu {
    /// The determinant kernel.
    pub kernel: Kernel,
}

/// Searches smaller than this run on the calling thread (thread hand-off
/// would cost more than the work).
const PARALLEL_MIN_PLACEMENTS: u64 = 1 << 16;
/// Outer prefixes per parallel work item.
const OUTER_CHUNK: u64 = 16;

impl Cpu {
    /// A CPU backend with the given kernel.
    pub fn with_kernel(kernel: Kernel) -> Cpu {
        Cpu { kernel }
    }

    /// The f64 scores of one placement with the chosen kernel.
    pub fn score(&self, problem: &Problem, placement: &[u32]) -> Scores {
        let n = problem.n_objects();
        let mut ln_det = Vec::with_capacity(n);
        for i in 0..n {
            ln_det.push(match self.kernel {
                Kernel::Lemma => {
                    let mut w = [0.0; 3];
                    for (j, &c) in placement.iter().enumerate() {
                        let e = problem.entry(j, c as usize, i).white;
                        w = [w[0] + e[0], w[1] + e[1], w[2] + e[2]];
                    }
                    problem.objects()[i].ln_det_info + ((1.0 + w[0]) * (1.0 + w[2]) - w[1] * w[1]).ln()
                }
                Kernel::Factor => {
                    let mut j_i = problem.objects()[i].info;
                    for (j, &c) in placement.iter().enumerate() {
                        j_i = j_i.add(&information(problem, j, c as usize, i));
                    }
                    // A valid prior makes J_i positive definite (SPEC 1.4).
                    j_i.ln_det().unwrap_or(f64::NEG_INFINITY)
                }
            });
        }
        let inv_d = placement.iter().enumerate().map(|(j, &c)| problem.sensor(j).inv_d[c as usize]);
        scores(&ln_det, inv_d, &problem.scenario().score)
    }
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
    inner: &'a [u32],
    lambda: f64,
    form: ScoreForm,
    /// `−1/D_j` per inner candidate (0 with one object).
    ea: Vec<f64>,
    with_assoc: bool,
}

impl<'a> Common<'a> {
    fn new(problem: &'a Problem, space: &'a SearchSpace) -> Common<'a> {
        let inner_sensor = space.sensors.len() - 1;
        let inner = &space.sensors[inner_sensor][..];
        let with_assoc = problem.n_objects() > 1;
        let table = problem.sensor(inner_sensor);
        let ea = inner.iter().map(|&c| if with_assoc { -table.inv_d[c as usize] } else { 0.0 }).collect();
        let cfg = &problem.scenario().score;
        Common { problem, inner_sensor, inner, lambda: cfg.lambda, form: cfg.form, ea, with_assoc }
    }

    /// `E_a` of the outer sensors.
    #[inline]
    fn prefix_assoc(&self, outer: &[u32]) -> f64 {
        if !self.with_assoc {
            return 0.0;
        }
        -outer.iter().enumerate().map(|(j, &c)| self.problem.sensor(j).inv_d[c as usize]).sum::<f64>()
    }
}

/// The determinant-lemma kernel (see the module docs).
struct LemmaKernel<'a> {
    c: Common<'a>,
    /// `[(i·3 + t)·len + k]`: packed `w wᵀ` of inner candidate `k`, object `i`.
    white: Vec<f64>,
    /// `exp(−(ln det P_i⁻¹ − shift))`, with `shift = min_i ln det P_i⁻¹`.
    weight: Vec<f64>,
    shift: f64,
    /// Log form: `exp(λ (ea_k − max ea))` when its range is safe.
    exp_ea: Option<(Vec<f64>, f64)>,
}

impl<'a> LemmaKernel<'a> {
    fn new(problem: &'a Problem, space: &'a SearchSpace) -> LemmaKernel<'a> {
        let c = Common::new(problem, space);
        let (n, len) = (problem.n_objects(), c.inner.len());
        let mut white = vec![0.0; n * 3 * len];
        for (k, &cand) in c.inner.iter().enumerate() {
            for i in 0..n {
                let w = problem.entry(c.inner_sensor, cand as usize, i).white;
                for t in 0..3 {
                    white[(i * 3 + t) * len + k] = w[t];
                }
            }
        }
        let shift = problem.objects().iter().map(|o| o.ln_det_info).fold(f64::INFINITY, f64::min);
        let weight = problem.objects().iter().map(|o| (shift - o.ln_det_info).exp()).collect();
        let exp_ea = match c.form {
            ScoreForm::Paper => None,
            ScoreForm::Log => {
                let hi = c.ea.iter().fold(f64::NEG_INFINITY, |m, &v| m.max(v));
                let lo = c.ea.iter().fold(f64::INFINITY, |m, &v| m.min(v));
                // exp(λ (lo − hi)) must stay far from underflow for the proxy to be exact.
                (c.lambda * (hi - lo) < 600.0).then(|| (c.ea.iter().map(|&v| (c.lambda * (v - hi)).exp()).collect(), hi))
            }
        };
        LemmaKernel { c, white, weight, shift, exp_ea }
    }
}

impl InnerKernel for LemmaKernel<'_> {
    fn fill(&self, outer: &[u32], out: &mut [f64], _: &mut Vec<f64>) -> Proxy {
        let p = self.c.problem;
        let len = out.len();
        // out[k] accumulates Σ_i weight_i / det(I + W_i) = e^shift / E_all.
        out.fill(0.0);
        for i in 0..p.n_objects() {
            let mut w = [0.0; 3];
            for (j, &c) in outer.iter().enumerate() {
                let e = p.entry(j, c as usize, i).white;
                w = [w[0] + e[0], w[1] + e[1], w[2] + e[2]];
            }
            let (m00, m01, m11) = (1.0 + w[0], w[1], 1.0 + w[2]);
            let det0 = m00 * m11 - m01 * m01;
            let (c0, c1, c2) = (m11, -2.0 * m01, m00);
            let wt = self.weight[i];
            let base = i * 3 * len;
            let a0 = &self.white[base..base + len];
            let a1 = &self.white[base + len..base + 2 * len];
            let a2 = &self.white[base + 2 * len..base + 3 * len];
            for k in 0..len {
                // det(M₀ + w wᵀ) = det M₀ + wᵀ adj(M₀) w
                let det = det0 + c0 * a0[k] + c1 * a1[k] + c2 * a2[k];
                out[k] += wt / det;
            }
        }
        let ea0 = self.c.prefix_assoc(outer);
        let lam = self.c.lambda;
        match (self.c.form, &self.exp_ea) {
            (ScoreForm::Paper, _) => {
                let scale = self.shift.exp();
                for (o, &ea) in out.iter_mut().zip(&self.c.ea) {
                    *o = scale / *o + lam * (ea0 + ea);
                }
                Proxy::Score
            }
            (ScoreForm::Log, Some((exp_ea, hi))) => {
                for (o, &e) in out.iter_mut().zip(exp_ea) {
                    *o = e / *o;
                }
                Proxy::LnPlus(self.shift + lam * (ea0 + hi))
            }
            (ScoreForm::Log, None) => {
                for (o, &ea) in out.iter_mut().zip(&self.c.ea) {
                    *o = self.shift - o.ln() + lam * (ea0 + ea);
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
        let c = Common::new(problem, space);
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
            let mut pre = p.objects()[i].info;
            for (j, &c) in outer.iter().enumerate() {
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
            out[k] = crate::score::combine(crate::score::ln_e_all(&per), ea0 + self.c.ea[k], cfg);
        }
        Proxy::Score
    }
}

/// The streaming exhaustive enumeration shared by both kernels.
fn enumerate<K: InnerKernel>(kernel: &K, space: &SearchSpace, top_k: usize, total: u64, progress: &dyn Progress) -> TopK {
    let m = space.sensors.len();
    let inner_len = space.sensors[m - 1].len();
    let outer_space = SearchSpace { sensors: space.sensors[..m - 1].to_vec() };
    let n_outer = total / inner_len as u64;
    let run = |range: std::ops::Range<u64>, top: &mut TopK, buf: &mut Vec<f64>, scratch: &mut Vec<f64>| {
        let mut outer = vec![0u32; m - 1];
        for okey in range {
            outer_space.decode_into(okey, &mut outer);
            let proxy = kernel.fill(&outer, buf, scratch);
            let thr = if top.items().len() < top_k { f64::NEG_INFINITY } else { proxy.threshold(top.threshold()) };
            let base_key = okey * inner_len as u64;
            for (k, &v) in buf.iter().enumerate() {
                if v >= thr {
                    top.offer(proxy.score(v), base_key + k as u64);
                }
            }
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
        Ok((0..batch.len()).into_par_iter().with_min_len(4096).map(|k| self.score(problem, batch.get(k))).collect())
    }

    fn best(&self, problem: &Problem, space: &SearchSpace, top_k: usize, progress: &dyn Progress) -> Result<Best> {
        let total = check_best_args(problem, space, top_k)?;
        let top = match self.kernel {
            Kernel::Lemma => enumerate(&LemmaKernel::new(problem, space), space, top_k, total, progress),
            Kernel::Factor => enumerate(&FactorKernel::new(problem, space), space, top_k, total, progress),
        };
        let ranked = top
            .items()
            .iter()
            .map(|&(_, key)| {
                let placement = space.decode(key);
                Ranked { scores: self.score(problem, &placement), placement }
            })
            .collect();
        Ok(Best { ranked, evaluated: total })
    }
}
