//! The tracking application on the GPU backend (paper Sections II–IV): the
//! host's stage-1 table uploaded once per problem, then searches
//! (`search.wgsl`) and batch scoring (`batch.wgsl`, [`super::batch`]) over
//! that device-resident table.

use super::*;
use crate::tracking::scorer::{Columns, Leaves};
use crate::tracking::sweeps::Sweeps;

/// Sensors past which the gpu backend's greedy stages run on the host
/// ([`Backend::sweeps`]); at or below it each stage is a device search.
pub(crate) const HOST_SWEEPS_FROM: usize = 64;
use crate::tracking::topk::TopK;

/// Device-resident data of one problem.
pub(super) struct Prepared {
    problem_id: u64,
    pub(super) n_objects: usize,
    /// Vectors per (row, object) in `wtab`: 1, 2 where the problem has
    /// rank-two entries ([`Problem::rank_two`]: their eigen-axes), or a
    /// reduced table's packed `k × k` as `⌈k (k + 1) / 4⌉` vec2 (3, 5, 8 or
    /// 11 for k = 3 to 6, [`Problem::wide`], zero-padded to whole vec2).
    pub(super) rank: usize,
    /// The shaders' `ORDER` ([`super::Pipelines`]): a reduced table's k
    /// past three, else 0.
    pub(super) order: u32,
    /// First table row of each sensor.
    offsets: Vec<u32>,
    pub(super) wtab: wgpu::Buffer,
    /// `−g_j(c)` per row (f32): `1/D_j` times λ, less the search term
    /// `μ v_j(c)` ([`crate::tracking::problem::SensorTable::gain`]),
    /// which the kernels read as `1/D_j` with weight 1.
    pub(super) neg_gain: wgpu::Buffer,
    pub(super) weight: wgpu::Buffer,
    pub(super) offsets_buf: wgpu::Buffer,
    /// Host copies of the device's table (for the prefix data).
    wtab_host: Vec<[f32; 2]>,
    neg_gain_host: Vec<f32>,
    /// Whether any gain can be non-zero ([`Problem::has_gain`]).
    pub(super) with_gain: bool,
    /// `min_i ln det P_i⁻¹`, and `weight_i = exp(shift − ln det P_i⁻¹)`.
    pub(super) shift: f64,
}

impl Gpu {
    /// Uploads `problem`'s table (or returns the cached upload).
    pub(super) fn prepare(&self, problem: &Problem) -> Result<Arc<Prepared>> {
        let mut cache = self.prepared.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(p) = cache.as_ref().filter(|p| p.problem_id == problem.id()) {
            return Ok(p.clone());
        }
        let n = problem.n_objects();
        if problem.wide() {
            // A reduced table's det(I + Σ W) is a product of k pivots on the
            // device, each up to 1 + tr W: past e^MAX_F32_LN_DET it could
            // leave f32 (the 2 × 2 Cauchy–Binet sums stay far inside it).
            if let Some(i) = (0..n).find(|&i| problem.ln_gain_upper_bound(i) > MAX_F32_LN_DET) {
                return Err(backend_error(format!(
                    "objects[{i}]: this table's det(I + Σ W) can reach e^{:.0}, past what the device's f32 \
                     holds (e^{MAX_F32_LN_DET:.0}); use --backend cpu",
                    problem.ln_gain_upper_bound(i)
                )));
            }
        }
        // The table the device scores is the host's stage 1 (SPEC 4.5: the
        // tracking problem as its placement table), each value computed in
        // f64 and rounded once to f32: w = √p Lᵀ ∂h/∂o / σ per (row,
        // object), so that w wᵀ is the entry's whitened information, and
        // the gain per row. The device does not redo the geometry:
        // in f32, η = (o − p)·e_f of an object near the lens loses its
        // digits to cancellation (η = 0.0034 from coordinates near 1: a
        // relative error of 3e-5, and w wᵀ ∝ 1/η⁴ makes ln E_all 1.1e-4 off,
        // past SPEC 3; reliability, fourth round, item 13). From the f64
        // table the worst error there is 1.8e-7. The upload is 8 bytes per
        // (row, object), 35 KiB for 2 × 729 rows of 3 objects, where the
        // device's own stage 1 cost a dispatch and a readback; and with no
        // per-object private array the device takes any number of objects.
        // A table's rank-two entry (SPEC 4, m > 1) goes as its two eigen-axes
        // u, v (W = u uᵀ + v vᵀ, `eigen_axes`), 16 bytes, and the shaders add
        // their Cauchy–Binet terms (`rank` = 2): with rank-one entries only,
        // one vector each and the same arithmetic as before. A reduced
        // table's entry (`Problem::wide`) goes as its packed k × k, three
        // vec2 for k = 3 (`rank` = 3) and up to eleven for k = 6, and the
        // shaders take det(I + Σ W) by its pivots.
        let (packed, rank) = (problem.packed(), entry_vectors(problem));
        let mut offsets = Vec::with_capacity(problem.n_sensors());
        let mut wtab_host: Vec<[f32; 2]> = Vec::new();
        let f32s = |w: [f64; 2]| w.map(|v| v as f32);
        for j in 0..problem.n_sensors() {
            let table = problem.sensor(j);
            offsets.push((wtab_host.len() / (n.max(1) * rank)) as u32);
            if problem.wide() {
                for w in table.wide.chunks(packed) {
                    wtab_host.extend((0..rank).map(|q| f32s([w[2 * q], w.get(2 * q + 1).copied().unwrap_or(0.0)])));
                }
                continue;
            }
            for row in table.entries.chunks(n.max(1)).take(table.candidates.len()) {
                for e in row {
                    match (rank, e.w) {
                        (1, Some(w)) => wtab_host.push(f32s(w)),
                        (2, _) => {
                            let (u, v) = crate::model::packed::eigen_axes(&e.white);
                            wtab_host.extend([f32s(u), f32s(v)]);
                        }
                        _ => unreachable!("a problem without rank-two entries has every w"),
                    }
                }
            }
        }
        let wtab = self.storage("wtab", cast_slice(&wtab_host))?;
        let shift = problem.objects().iter().map(|o| o.ln_det_info).fold(f64::INFINITY, f64::min);
        // −g_j(c) = λ/D_j − μ v_j (λ = 0 with one object or in the
        // constrained form), from the host's f64 gain.
        let neg_gain_host: Vec<f32> =
            (0..problem.n_sensors()).flat_map(|j| problem.sensor(j).gain.iter().map(|&g| (-g) as f32)).collect();
        let weights: Vec<f32> = problem.objects().iter().map(|o| (shift - o.ln_det_info).exp() as f32).collect();
        let prepared = Arc::new(Prepared {
            problem_id: problem.id(),
            n_objects: n,
            rank,
            order: if problem.dims() > 3 { problem.dims() as u32 } else { 0 },
            weight: self.storage("weight", cast_slice(&weights))?,
            offsets_buf: self.storage("offsets", cast_slice(&offsets))?,
            offsets,
            wtab,
            neg_gain: self.storage("gain", cast_slice(&neg_gain_host))?,
            wtab_host,
            neg_gain_host,
            with_gain: problem.has_gain(),
            shift,
        });
        *cache = Some(prepared.clone());
        Ok(prepared)
    }
}

/// The vec2 per (row, object) of `problem`'s table on the device
/// ([`Prepared::rank`]): 1, 2 with rank-two entries, or a reduced table's
/// packed `k × k` in whole vec2.
pub(super) fn entry_vectors(problem: &Problem) -> usize {
    if problem.wide() {
        problem.packed().div_ceil(2)
    } else if problem.rank_two() {
        2
    } else {
        1
    }
}

/// The largest `ln det(I + Σ W)` of an object that a 3-D table may reach
/// on the device: `e^85 ≈ 8·10³⁶`, inside f32's `3.4·10³⁸` with the
/// rounding of three pivots to spare.
const MAX_F32_LN_DET: f64 = 85.0;

/// Placements beyond the top-k that each batch of exact search's leaves
/// brings back from the device to be rescored in f64.
const LEAF_EXTRA: usize = 7;

/// Exact search's leaves on the device ([`Backend::leaves`]): the children
/// of a node whose children are leaves, batched, are one search space (the
/// node's sensors fixed, the surviving candidates of the second-to-last
/// sensor, every allowed candidate of the last), which stage 2 enumerates
/// like any other; its top `k + LEAF_EXTRA`, rescored in f64, goes into the
/// walk's top-k. So the result is exhaustive search's to SPEC 3's f32
/// tolerance, as the device's own exhaustive search is.
/// Single leaves (one or two sensors) stay on the cpu's f64 loop.
pub struct GpuLeaves<'a> {
    gpu: &'a Gpu,
    problem: &'a Problem,
    space: &'a SearchSpace,
    top_k: usize,
    cpu: crate::backend::cpu::tracking::CpuLeaves<'a>,
}

impl Leaves for GpuLeaves<'_> {
    fn len(&self) -> usize {
        self.cpu.len()
    }

    fn offer(&self, outer: &[u32], outer_key: u64, top: &mut TopK, floor: f64, buf: &mut Vec<f64>) -> u64 {
        self.cpu.offer(outer, outer_key, top, floor, buf)
    }

    fn ranked(&self, top: &TopK) -> Vec<Ranked> {
        self.cpu.ranked(top)
    }

    fn batches(&self) -> bool {
        self.top_k <= MAX_TOP_K
    }

    fn offer_children(
        &self,
        prefix: &mut Vec<u32>,
        node_key: u64,
        children: &[(u32, u32)],
        radix: u64,
        top: &mut TopK,
        floor: f64,
        _buf: &mut Vec<f64>,
    ) -> Result<u64> {
        if children.is_empty() {
            return Ok(0);
        }
        let m = self.space.sensors.len();
        let mut sensors: Vec<Vec<u32>> = prefix.iter().map(|&c| vec![c]).collect();
        sensors.push(children.iter().map(|&(_, c)| c).collect());
        sensors.push(self.space.sensors[m - 1].clone());
        let batch = SearchSpace { sensors };
        // A few more than k from the device: its f32 ranking may order
        // near-ties differently, and the f64 rescores decide among them.
        let k = (self.top_k + LEAF_EXTRA).min(MAX_TOP_K);
        let best = self.gpu.best(self.problem, &batch, k, &crate::progress::NoProgress)?;
        let last = &self.space.sensors[m - 1];
        for r in best.ranked {
            let (c_mid, c_last) = (r.placement[m - 2], r.placement[m - 1]);
            let mid = children.iter().find(|&&(_, c)| c == c_mid).map(|&(pos, _)| pos as u64);
            let pos_last = last.iter().position(|&c| c == c_last).map(|q| q as u64);
            let (Some(mid), Some(pos_last)) = (mid, pos_last) else {
                return Err(backend_error("the device returned a placement outside the batch".to_string()));
            };
            if r.scores.score >= floor {
                top.offer(r.scores.score, (node_key * radix + mid) * last.len() as u64 + pos_last);
            }
        }
        // (The device scored every placement of the batch.)
        Ok(best.scored)
    }
}

impl Backend for Gpu {
    fn submits(&self) -> Option<u64> {
        Some(self.submitted())
    }

    fn name(&self) -> &'static str {
        "gpu"
    }

    fn leaves<'a>(&'a self, problem: &'a Problem, space: &'a SearchSpace, top_k: usize) -> Box<dyn Leaves + 'a> {
        let cpu = crate::backend::cpu::tracking::CpuLeaves::new(problem, space, top_k);
        Box::new(GpuLeaves { gpu: self, problem, space, top_k, cpu })
    }

    /// Past [`HOST_SWEEPS_FROM`] sensors, greedy stages and ascent moves
    /// run on the host's running sums (the cpu backend's, f64): a device
    /// stage uploads and sums every held sensor again, so greedy on the
    /// device would cost `O(M²)`.
    fn sweeps<'a>(&'a self, problem: &'a Problem, placement: &[u32]) -> Option<Box<dyn Sweeps + 'a>> {
        (problem.n_sensors() > HOST_SWEEPS_FROM)
            .then(|| crate::backend::cpu::tracking::lemma_sweeps(problem, placement))
    }

    fn describe(&self) -> String {
        let a = &self.adapter;
        format!("gpu ({}, {}, {}, {})", a.name, a.backend, a.device_type, a.driver)
    }

    /// Its searches decide in f32 (SPEC 3).
    fn score_tolerance(&self, problem: &Problem, scores: &Scores) -> f64 {
        crate::tracking::scorer::f32_tolerance(problem, scores)
    }

    fn score_batch(&self, problem: &Problem, batch: Batch<'_>) -> Result<Vec<Scores>> {
        let (mut score, mut ln_e_all, mut e_assoc) =
            (vec![0.0; batch.len()], vec![0.0; batch.len()], vec![0.0; batch.len()]);
        self.batch_into(
            problem,
            batch,
            Columns { score: &mut score, ln_e_all: Some(&mut ln_e_all), e_assoc: Some(&mut e_assoc) },
        )?;
        Ok(score
            .into_iter()
            .zip(ln_e_all)
            .zip(e_assoc)
            .map(|((score, ln_e_all), e_assoc)| Scores { score, ln_e_all, e_assoc })
            .collect())
    }

    fn score_into(&self, problem: &Problem, batch: Batch<'_>, out: Columns<'_>) -> Result<()> {
        self.batch_into(problem, batch, out)
    }

    fn best(&self, problem: &Problem, space: &SearchSpace, top_k: usize, progress: &dyn Progress) -> Result<Best> {
        let total = check_best_args(problem, space, top_k)?;
        if top_k > MAX_TOP_K {
            return Err(backend_error(format!("top-k of {top_k} exceeds the device reduction's {MAX_TOP_K}")));
        }
        let p = self.prepare(problem)?;
        let plan = self.search_plan(problem, &p, space, top_k, total)?;
        let list_a_buf = self.storage("list a", cast_slice(&plan.list_a))?;
        let list_b_buf = self.storage("list b", cast_slice(&plan.list_b))?;
        let prefix_buf = self.storage("prefix", &vec![0u8; plan.max_slots * plan.stride * 4])?;
        let results = self.storage("results", &vec![0u8; MAX_SEARCH_GROUPS as usize * MAX_TOP_K * 16])?;
        // The running top-k, then one entry that receives the status word
        // (copied there after each chunk), so one readback brings both.
        let empty: Vec<TopKEntry> = (0..MAX_TOP_K)
            .map(|_| TopKEntry { score: f32::MIN, local: u32::MAX, chunk: u32::MAX, status: 0 })
            .chain([TopKEntry::default()])
            .collect();
        let acc = self.storage("acc", cast_slice(&empty))?;
        let status = self.storage("status", &[0u8; 16])?;
        let params = self.uniform("search params", &SearchParams::default())?;
        let search_bind = self.bind(
            &self.pipelines_of(p.order).search,
            &[
                (0, &params),
                (1, &p.wtab),
                (2, &p.neg_gain),
                (3, &list_a_buf),
                (4, &list_b_buf),
                (5, &p.weight),
                (6, &prefix_buf),
                (7, &results),
                (9, &status),
            ],
        );
        let merge_bind = self.bind(&self.pipelines_of(p.order).merge, &[(0, &params), (7, &results), (8, &acc)]);
        let (chunk, inner) = (plan.chunk, plan.inner);
        let mut outer = vec![0u32; plan.n_outer];
        let mut last = None;
        for c in 0..total.div_ceil(chunk) {
            let start = c * chunk;
            let count = chunk.min(total - start);
            let (slot0, rem0) = (start / inner, start % inner);
            let slot_end = (start + count - 1) / inner;
            if slot_end >= u32::MAX as u64 || c >= u32::MAX as u64 {
                return Err(backend_error("search space too large for 32-bit chunk indexing"));
            }
            let prefix = prefix_data(&p, &plan, slot0..=slot_end, &mut outer);
            let per_thread = count.div_ceil(plan.max_groups as u64 * 256).max(1);
            debug_assert!(per_thread <= plan.per_thread_max);
            let groups = count.div_ceil(256 * per_thread) as u32;
            let grid = self.dispatch_grid(groups);
            let params_now = SearchParams {
                slot0: slot0 as u32,
                rem0: rem0 as u32,
                count: count as u32,
                per_thread: per_thread as u32,
                slot_base: slot0 as u32,
                n_groups: groups,
                chunk: c as u32,
                row: grid.0,
                ..plan.params
            };
            self.queue.write_buffer(&params, 0, bytes_of(&params_now));
            self.queue.write_buffer(&prefix_buf, 0, cast_slice(&prefix));
            let mut enc = self.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("search") });
            self.pass(&mut enc, &self.pipelines_of(p.order).search, &search_bind, grid);
            self.pass(&mut enc, &self.pipelines_of(p.order).merge, &merge_bind, (1, 1));
            enc.copy_buffer_to_buffer(&status, 0, &acc, MAX_TOP_K as u64 * 16, 16);
            let idx = self.submit(enc.finish());
            // Bound the staging memory of queued writes.
            if c % 16 == 15 {
                self.wait(idx)?;
            } else {
                last = Some(idx);
            }
            progress.advance(count);
        }
        if let Some(idx) = last {
            self.wait(idx)?;
        }
        let ranked = self.read_top(&acc, problem, space, top_k, chunk)?;
        // The device scores every placement of the space.
        Ok(Best { ranked, evaluated: total, scored: total })
    }
}

/// How a search is cut into dispatches: the last two sensors' candidate
/// lists (enumerated on the device), the outer prefixes (one slot each, built
/// on the host), and the chunk size that keeps every invocation within the
/// loop budget and every binding within the device's limit.
struct SearchPlan {
    list_a: Vec<u32>,
    list_b: Vec<u32>,
    outer_space: SearchSpace,
    n_outer: usize,
    /// Placements under one prefix slot.
    inner: u64,
    /// Floats of one prefix slot.
    stride: usize,
    max_groups: u32,
    per_thread_max: u64,
    chunk: u64,
    max_slots: usize,
    with_assoc: bool,
    /// The parameters every chunk shares.
    params: SearchParams,
}

impl Gpu {
    fn search_plan(
        &self,
        problem: &Problem,
        p: &Prepared,
        space: &SearchSpace,
        top_k: usize,
        total: u64,
    ) -> Result<SearchPlan> {
        let n = p.n_objects;
        let cfg = problem.score();
        let m = space.sensors.len();
        let (b_sensor, a_sensor) = (m - 1, m.checked_sub(2));
        let n_outer = m.saturating_sub(2);
        let list = |j: usize| -> Vec<u32> { space.sensors[j].iter().map(|&c| p.offsets[j] + c).collect() };
        let list_b = list(b_sensor);
        let list_a = a_sensor.map(list).unwrap_or_else(|| vec![0]);
        let inner = list_b.len() as u64 * a_sensor.map_or(1, |j| space.sensors[j].len() as u64);
        // (A reduced table's slot: per object the outer sensors' packed Σ W,
        // zero-padded to whole vec2, then E_a.)
        let stride = if p.rank >= 3 { 2 * p.rank * n + 1 } else { n + 1 + 2 * n_outer * n * p.rank };
        let max_groups = self.max_groups.unwrap_or(if self.adapter.software {
            MAX_SEARCH_GROUPS_SOFTWARE
        } else {
            MAX_SEARCH_GROUPS
        });
        // A thread's run stays within the loop budget, so a chunk holds at
        // most max_groups · 256 such runs.
        let per_thread_max =
            (self.loop_budget - LOOP_MARGIN) / search_trips(n as u64, n_outer as u64, top_k as u64, p.rank as u64);
        let per_thread_max = per_thread_max.min(u32::MAX as u64 / (256 * max_groups as u64));
        if per_thread_max == 0 {
            return Err(backend_error(format!(
                "one placement of {n} objects and {m} sensors needs more shader loop trips than the budget of {}",
                self.loop_budget
            )));
        }
        // The chunk's prefix slots (at most chunk / inner + 2, as a chunk need
        // not start on a slot) fit one storage binding, and at most 2^16.
        let slots_cap = (self.max_binding / (stride as u64 * 4)).min((1 << 16) + 2);
        if slots_cap < 3 {
            return Err(backend_error(format!(
                "a prefix slot of {stride} floats does not fit the device's storage binding of {} bytes",
                self.max_binding
            )));
        }
        let chunk = self.chunk.min(max_groups as u64 * 256 * per_thread_max).min(inner * (slots_cap - 2));
        if inner + chunk >= u32::MAX as u64 {
            return Err(backend_error(format!("{inner} placements per prefix exceed the device's 32-bit indexing")));
        }
        let max_slots = (chunk.div_ceil(inner) + 1).min(total / inner) as usize;
        // The gains carry λ and μ; the paper form's E_all is scaled by e^−shift.
        let lambda = if cfg.log_space() { 1.0 } else { (-p.shift).exp() } as f32;
        let with_assoc = p.with_gain;
        let params = SearchParams {
            n_objects: n as u32,
            n_outer: n_outer as u32,
            has_a: a_sensor.is_some() as u32,
            n_b: list_b.len() as u32,
            inner: inner as u32,
            k: top_k as u32,
            with_assoc: with_assoc as u32,
            log_form: cfg.log_space() as u32,
            lambda,
            stride: stride as u32,
            // Π_i det(I + W_i) < e^80 < f32::MAX over every placement.
            fused: ((0..n).map(|i| problem.ln_gain_upper_bound(i)).sum::<f64>() < 80.0) as u32,
            rank: p.rank as u32,
            ..Default::default()
        };
        Ok(SearchPlan {
            list_a,
            list_b,
            outer_space: SearchSpace { sensors: space.sensors[..n_outer].to_vec() },
            n_outer,
            inner,
            stride,
            max_groups,
            per_thread_max,
            chunk,
            max_slots,
            with_assoc,
            params,
        })
    }

    /// Reads the device's top-k back, fails on a cut loop, and rescores the
    /// placements in f64 (ranked by those scores; ties: smaller placement).
    fn read_top(
        &self,
        acc: &wgpu::Buffer,
        problem: &Problem,
        space: &SearchSpace,
        top_k: usize,
        chunk: u64,
    ) -> Result<Vec<Ranked>> {
        let entries = pod_collect_to_vec::<u8, TopKEntry>(&self.read(acc, (MAX_TOP_K as u64 + 1) * 16)?);
        let (entries, cut) = entries.split_at(MAX_TOP_K);
        // The status word rides in the slot after the list.
        if cut[0].score.to_bits() != 0 {
            return Err(backend_error(format!(
                "{} ended a search loop early (a driver limit on loop iterations per invocation); \
                 the result would have been wrong, so none is returned: use --backend cpu",
                self.adapter.name
            )));
        }
        let mut ranked = Vec::with_capacity(top_k);
        for e in entries.iter().take(top_k) {
            if e.chunk == u32::MAX {
                continue; // fewer placements than k
            }
            let (local, c) = (e.local as u64, e.chunk as u64);
            let placement = space.decode(c * chunk + local);
            ranked.push(Ranked { scores: self.host.score(problem, &placement), placement });
        }
        ranked.sort_by(|a, b| b.scores.score.total_cmp(&a.scores.score).then_with(|| a.placement.cmp(&b.placement)));
        if ranked.is_empty() {
            return Err(backend_error("the device returned no placement"));
        }
        Ok(ranked)
    }
}

/// The prefix data of slots `slots` (outer sensors fixed), in f64 from the
/// device's own f32 table, rounded once: per object the Cauchy–Binet base
/// `1 + Σ |x|² + Σ_{pairs} (x × y)²` over the outer sensors' vectors (one per
/// entry, or a rank-two entry's two axes), then `−Σ_j 1/D_j`, then the outer
/// sensors' vectors; a reduced table's: per object the outer sensors'
/// packed `Σ W` (`2 · rank` values, zero-padded), then `−Σ_j 1/D_j`.
fn prefix_data(p: &Prepared, plan: &SearchPlan, slots: std::ops::RangeInclusive<u64>, outer: &mut [u32]) -> Vec<f32> {
    let (n, n_outer, rank) = (p.n_objects, plan.n_outer, p.rank);
    let mut prefix = Vec::with_capacity((slots.end() - slots.start() + 1) as usize * plan.stride);
    for slot in slots {
        plan.outer_space.decode_into(slot, outer);
        // Vector q of object i: entry q / rank's axis q % rank.
        let first = |j: usize, i: usize| ((p.offsets[j] + outer[j]) as usize * n + i) * rank;
        let wide = rank >= 3;
        if wide {
            // A reduced table: per object the outer sensors' packed Σ W.
            for i in 0..n {
                let mut sum = [0.0f64; 22];
                let sum = &mut sum[..2 * rank];
                for j in 0..n_outer {
                    let e = &p.wtab_host[first(j, i)..first(j, i) + rank];
                    for (t, v) in e.iter().flatten().enumerate() {
                        sum[t] += *v as f64;
                    }
                }
                prefix.extend(sum.iter().map(|&v| v as f32));
            }
        }
        let vector = |q: usize, i: usize| p.wtab_host[first(q / rank, i) + q % rank].map(|v| v as f64);
        let mut base = vec![1.0f64; if wide { 0 } else { n }];
        for (i, b) in base.iter_mut().enumerate() {
            for q in 0..n_outer * rank {
                let w = vector(q, i);
                *b += w[0] * w[0] + w[1] * w[1];
                for l in 0..q {
                    let v = vector(l, i);
                    let x = v[0] * w[1] - v[1] * w[0];
                    *b += x * x;
                }
            }
        }
        prefix.extend(base.iter().map(|&v| v as f32));
        let ea: f64 = if plan.with_assoc {
            -(0..n_outer).map(|j| p.neg_gain_host[(p.offsets[j] + outer[j]) as usize] as f64).sum::<f64>()
        } else {
            0.0
        };
        prefix.push(ea as f32);
        for j in 0..if wide { 0 } else { n_outer } {
            for i in 0..n {
                prefix.extend(p.wtab_host[first(j, i)..first(j, i) + rank].iter().flatten());
            }
        }
    }
    prefix
}
