//! The GPU backend: WGSL compute shaders through wgpu (f32 on the device,
//! f64 on the host for everything that needs it).
//!
//! * **Stage 1** (`shaders/stage1.wgsl`), one invocation per (sensor,
//!   candidate): forward kinematics, camera frame, visibility, `h`, Jacobian,
//!   noise, the whitened information `w = Lᵀ ∂h/∂o / σ` of every object and
//!   `1/D_j`. The table stays on the device; run once per problem.
//! * **Stage 2, search** (`shaders/search.wgsl`): the placements of a search
//!   space in chunks; `det(I₂ + Σ w wᵀ)` in the cancellation-free
//!   Cauchy–Binet form (see `shaders/common.wgsl`), the score, and a top-k
//!   reduction per workgroup, then a merge pass into a running top-k, so only
//!   k entries ever travel back. The host rescores those in f64.
//! * **Stage 2, batch** (`shaders/batch.wgsl`): the scores of given placements.
//!
//! The device, queue and pipelines are created once per [`Gpu`]; waits on the
//! device are bounded ([`DEVICE_TIMEOUT`]).

pub mod layout;

use super::cpu::Cpu;
use super::{Backend, Batch, Best, Progress, Ranked, SearchSpace, check_best_args};
use crate::error::{Error, Result};
use crate::linalg::cholesky2;
use crate::problem::Problem;
use crate::scenario::{AssociationNoise, ScoreForm};
use crate::score::{Scores, combine};
use bytemuck::{bytes_of, cast_slice, pod_collect_to_vec};
use layout::*;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use wgpu::util::DeviceExt;

/// The shared shader code, prepended to every stage.
pub const COMMON_WGSL: &str = include_str!("../../../shaders/common.wgsl");
/// Stage 1: the per-candidate table.
pub const STAGE1_WGSL: &str = include_str!("../../../shaders/stage1.wgsl");
/// Stage 2: search with on-device top-k.
pub const SEARCH_WGSL: &str = include_str!("../../../shaders/search.wgsl");
/// Stage 2: batch scoring.
pub const BATCH_WGSL: &str = include_str!("../../../shaders/batch.wgsl");
/// A check kernel for the shared small-matrix code.
pub const LINALG_CHECK_WGSL: &str = include_str!("../../../shaders/linalg_check.wgsl");
/// Contact-subset enumeration of the tactile application (eq. 60).
pub const SUBSETS_WGSL: &str = include_str!("../../../shaders/subsets.wgsl");

/// Every shader as `(name, full source)`, as the device compiles it.
pub fn shader_sources() -> [(&'static str, String); 5] {
    [
        ("stage1", format!("{COMMON_WGSL}\n{STAGE1_WGSL}")),
        ("search", format!("{COMMON_WGSL}\n{SEARCH_WGSL}")),
        ("batch", format!("{COMMON_WGSL}\n{BATCH_WGSL}")),
        ("linalg_check", format!("{COMMON_WGSL}\n{LINALG_CHECK_WGSL}")),
        ("subsets", format!("{COMMON_WGSL}\n{SUBSETS_WGSL}")),
    ]
}

/// The most objects the GPU backend handles (private arrays of stage 1).
pub const MAX_OBJECTS: usize = 32;
/// The largest top-k the device reduction keeps.
pub const MAX_TOP_K: usize = 16;
/// The longest the host waits for the device before giving up.
pub const DEVICE_TIMEOUT: Duration = Duration::from_secs(120);
/// Default placements per search dispatch.
pub const DEFAULT_CHUNK: u64 = 1 << 26;
/// Loop back-edges one shader invocation may take in all, over every loop it
/// runs, nested ones included. Mesa's llvmpipe (lavapipe) ends every loop of
/// an invocation silently past 65 535 (gallivm's
/// `LP_MAX_TGSI_LOOP_ITERATIONS`); a search thread scoring 1 638 placements
/// of 12 objects there lost the later objects' terms of eq. 17 and returned a
/// placement 22–72 % below the optimum. Every kernel's work per invocation
/// is sized within this budget (less [`LOOP_MARGIN`] for the fixed loops of
/// set-up and reduction), on every adapter: a hardware GPU runs short loops
/// anyway. The kernels also flag any loop that still ends early, and the
/// host reports that as an error.
pub const LOOP_BUDGET: u64 = 65_535;
/// Back-edges kept aside for an invocation's fixed loops (top-k set-up, the
/// workgroup merge's k rounds of an 8-level tree, the matrix copies).
const LOOP_MARGIN: u64 = 1_024;

/// Loop back-edges of one placement in `search.wgsl`, counting each loop's
/// exit test as a trip: the walk (1), the object loop (N + 1), each object's
/// loop over the outer sensors (n_outer + 1), and a top-k insertion (k + 1).
fn search_trips(n_objects: u64, n_outer: u64, top_k: u64) -> u64 {
    1 + (n_objects + 1) + n_objects * (n_outer + 1) + (top_k + 1)
}

/// Workgroups of one search dispatch, at most (each thread loops over a run
/// of placements): 1024 × 256 threads fill a datacentre GPU, while a
/// software rasterizer runs fastest with few long-running workgroups
/// (measured on lavapipe: 64 groups 3–5× faster than 1024 on the paper scenario).
const MAX_SEARCH_GROUPS: u32 = 1024;
const MAX_SEARCH_GROUPS_SOFTWARE: u32 = 64;
/// Placements per batch dispatch.
const BATCH_CHUNK: usize = 1 << 22;

pub use super::AdapterReport;

impl AdapterReport {
    fn from_info(info: &wgpu::AdapterInfo) -> AdapterReport {
        AdapterReport {
            name: info.name.clone(),
            driver: format!("{} {}", info.driver, info.driver_info).trim().to_string(),
            backend: format!("{:?}", info.backend),
            device_type: format!("{:?}", info.device_type),
            software: info.device_type == wgpu::DeviceType::Cpu,
        }
    }
}

fn instance() -> wgpu::Instance {
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
    if std::env::var_os("WGPU_BACKEND").is_none() {
        // Vulkan, Metal, DX12: not GL, whose compute support is partial.
        desc.backends = wgpu::Backends::PRIMARY;
    }
    wgpu::Instance::new(desc)
}

/// Every adapter wgpu can see (respecting `WGPU_BACKEND`).
pub fn adapters() -> Vec<AdapterReport> {
    let inst = instance();
    pollster::block_on(inst.enumerate_adapters(wgpu::Backends::all()))
        .iter()
        .map(|a| AdapterReport::from_info(&a.get_info()))
        .collect()
}

/// The compute pipelines, created once.
struct Pipelines {
    stage1: wgpu::ComputePipeline,
    search: wgpu::ComputePipeline,
    merge: wgpu::ComputePipeline,
    batch: wgpu::ComputePipeline,
}

/// Device-resident data of one problem.
struct Prepared {
    problem_id: u64,
    n_objects: usize,
    /// First table row of each sensor.
    offsets: Vec<u32>,
    wtab: wgpu::Buffer,
    invd: wgpu::Buffer,
    weight: wgpu::Buffer,
    offsets_buf: wgpu::Buffer,
    /// Host copies of the device's stage-1 table (for the prefix data).
    wtab_host: Vec<[f32; 2]>,
    invd_host: Vec<f32>,
    /// `min_i ln det P_i⁻¹`, and `weight_i = exp(shift − ln det P_i⁻¹)`.
    shift: f64,
}

/// The device's stage-1 table, read back (for tests and inspection).
#[derive(Debug, Clone)]
pub struct Stage1Table {
    /// `w[(row) * N + i]`, row = sensor offset + candidate; zero when invisible.
    pub w: Vec<[f32; 2]>,
    /// `1/D_j` per row.
    pub inv_d: Vec<f32>,
    /// First row of each sensor.
    pub offsets: Vec<u32>,
}

/// The GPU backend.
pub struct Gpu {
    device: wgpu::Device,
    queue: wgpu::Queue,
    adapter: AdapterReport,
    limits: wgpu::Limits,
    pipelines: Pipelines,
    chunk: u64,
    /// Loop back-edges per invocation ([`LOOP_BUDGET`]; smaller in tests).
    loop_budget: u64,
    /// The largest prefix table per dispatch: the device's storage binding
    /// limit, or less in tests.
    max_binding: u64,
    /// Workgroups per search dispatch, when tests force it.
    max_groups: Option<u32>,
    prepared: Mutex<Option<Arc<Prepared>>>,
    lost: Arc<AtomicBool>,
    uncaptured: Arc<Mutex<Option<String>>>,
    /// The check pipeline of the shared matrix code, built on first use.
    linalg_check: std::sync::OnceLock<wgpu::ComputePipeline>,
    /// The contact-subset pipelines (`subsets`, `reduce_partials`), built on first use.
    subsets: std::sync::OnceLock<(wgpu::ComputePipeline, wgpu::ComputePipeline)>,
    /// The f64 rescoring of the device's top-k.
    host: Cpu,
}

fn backend_error(message: impl Into<String>) -> Error {
    Error::Backend { backend: "gpu".into(), message: message.into() }
}

impl Gpu {
    /// Opens the best adapter (discrete, then integrated, then virtual, then
    /// software) and builds the pipelines. `allow_software: false` skips
    /// software rasterizers such as lavapipe.
    pub fn new(allow_software: bool) -> Result<Gpu> {
        let inst = instance();
        let mut candidates = pollster::block_on(inst.enumerate_adapters(wgpu::Backends::all()));
        let rank = |t: wgpu::DeviceType| match t {
            wgpu::DeviceType::DiscreteGpu => 0,
            wgpu::DeviceType::IntegratedGpu => 1,
            wgpu::DeviceType::VirtualGpu => 2,
            wgpu::DeviceType::Other => 3,
            wgpu::DeviceType::Cpu => 4,
        };
        candidates.retain(|a| allow_software || a.get_info().device_type != wgpu::DeviceType::Cpu);
        candidates.sort_by_key(|a| (rank(a.get_info().device_type), a.get_info().backend != wgpu::Backend::Vulkan));
        let adapter = candidates.into_iter().next().ok_or_else(|| {
            backend_error(if allow_software {
                "no GPU adapter found (on Debian, `apt-get install mesa-vulkan-drivers libvulkan1` provides lavapipe)"
            } else {
                "no hardware GPU adapter found"
            })
        })?;
        Gpu::from_adapter(adapter)
    }

    fn from_adapter(adapter: wgpu::Adapter) -> Result<Gpu> {
        let info = adapter.get_info();
        let limits = adapter.limits();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("activesense"),
            required_features: wgpu::Features::empty(),
            required_limits: limits.clone(),
            ..Default::default()
        }))
        .map_err(|e| backend_error(format!("cannot open {}: {e}", info.name)))?;
        let lost = Arc::new(AtomicBool::new(false));
        let flag = lost.clone();
        device.set_device_lost_callback(move |_, _| flag.store(true, Ordering::SeqCst));
        let uncaptured = Arc::new(Mutex::new(None));
        let sink = uncaptured.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            let mut s = sink.lock().unwrap_or_else(|p| p.into_inner());
            s.get_or_insert_with(|| e.to_string());
        }));
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let [(_, stage1_src), (_, search_src), (_, batch_src), _, _] = shader_sources();
        let module = |label: &str, src: &str| {
            device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(label),
                source: wgpu::ShaderSource::Wgsl(std::borrow::Cow::Owned(src.to_string())),
            })
        };
        let stage1_mod = module("stage1", &stage1_src);
        let search_mod = module("search", &search_src);
        let batch_mod = module("batch", &batch_src);
        let pipeline = |m: &wgpu::ShaderModule, entry: &str| {
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(entry),
                layout: None,
                module: m,
                entry_point: Some(entry),
                compilation_options: wgpu::PipelineCompilationOptions {
                    constants: &[],
                    // No shader relies on zeroed workgroup memory.
                    zero_initialize_workgroup_memory: false,
                },
                cache: None,
            })
        };
        let pipelines = Pipelines {
            stage1: pipeline(&stage1_mod, "stage1"),
            search: pipeline(&search_mod, "search"),
            merge: pipeline(&search_mod, "merge"),
            batch: pipeline(&batch_mod, "batch"),
        };
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(backend_error(format!("pipeline creation failed on {}: {e}", info.name)));
        }
        Ok(Gpu {
            device,
            queue,
            adapter: AdapterReport::from_info(&info),
            limits: limits.clone(),
            pipelines,
            chunk: DEFAULT_CHUNK,
            loop_budget: LOOP_BUDGET,
            max_binding: limits.max_storage_buffer_binding_size,
            max_groups: None,
            prepared: Mutex::new(None),
            lost,
            uncaptured,
            linalg_check: std::sync::OnceLock::new(),
            subsets: std::sync::OnceLock::new(),
            host: Cpu::default(),
        })
    }

    /// The same backend with at most `chunk` placements per search dispatch
    /// (tests use small chunks to exercise the chunked path).
    pub fn with_chunk(mut self, chunk: u64) -> Gpu {
        self.chunk = chunk.clamp(1, DEFAULT_CHUNK);
        self
    }

    /// The same backend with another loop budget per invocation (at least
    /// [`LOOP_MARGIN`] + 1). Tests use a small one to force many short runs,
    /// many workgroups and small chunks, and one above [`LOOP_BUDGET`] to
    /// provoke a driver's loop limit and check that it is reported.
    pub fn with_loop_budget(mut self, budget: u64) -> Gpu {
        self.loop_budget = budget.max(LOOP_MARGIN + 1);
        self
    }

    /// The same backend with a prefix table of at most `bytes` per search
    /// dispatch (tests use it to force large tables past the binding limit).
    pub fn with_max_binding(mut self, bytes: u64) -> Gpu {
        self.max_binding = bytes.clamp(1 << 10, self.limits.max_storage_buffer_binding_size);
        self
    }

    /// The same backend with at most `groups` workgroups per search dispatch
    /// (tests use it to force long runs per thread).
    pub fn with_max_groups(mut self, groups: u32) -> Gpu {
        self.max_groups = Some(groups.clamp(1, MAX_SEARCH_GROUPS));
        self
    }

    /// The adapter in use.
    pub fn adapter(&self) -> &AdapterReport {
        &self.adapter
    }

    fn check_device(&self) -> Result<()> {
        if self.lost.load(Ordering::SeqCst) {
            return Err(backend_error(format!("device {} was lost", self.adapter.name)));
        }
        if let Some(e) = self.uncaptured.lock().unwrap_or_else(|p| p.into_inner()).take() {
            return Err(backend_error(format!("device error on {}: {e}", self.adapter.name)));
        }
        Ok(())
    }

    fn wait(&self, submission: wgpu::SubmissionIndex) -> Result<()> {
        self.device
            .poll(wgpu::PollType::Wait { submission_index: Some(submission), timeout: Some(DEVICE_TIMEOUT) })
            .map_err(|e| backend_error(format!("waiting for {}: {e}", self.adapter.name)))?;
        self.check_device()
    }

    fn buffer(&self, label: &str, bytes: &[u8], usage: wgpu::BufferUsages) -> Result<wgpu::Buffer> {
        if bytes.len() as u64 > self.limits.max_storage_buffer_binding_size {
            return Err(backend_error(format!(
                "{label}: {} bytes exceed the device's largest storage binding ({} bytes)",
                bytes.len(),
                self.limits.max_storage_buffer_binding_size
            )));
        }
        // Zero-sized bindings are invalid: pad empty data.
        let padded;
        let contents = if bytes.is_empty() {
            padded = [0u8; 16];
            &padded[..]
        } else {
            bytes
        };
        Ok(self.device.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: Some(label), contents, usage }))
    }

    fn storage(&self, label: &str, bytes: &[u8]) -> Result<wgpu::Buffer> {
        self.buffer(
            label,
            bytes,
            wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
        )
    }

    fn uniform<T: bytemuck::Pod>(&self, label: &str, params: &T) -> Result<wgpu::Buffer> {
        self.buffer(label, bytes_of(params), wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST)
    }

    /// Copies `size` bytes of `src` back to the host (bounded wait).
    fn read(&self, src: &wgpu::Buffer, size: u64) -> Result<Vec<u8>> {
        let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: size.max(4),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut enc = self.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("readback") });
        enc.copy_buffer_to_buffer(src, 0, &staging, 0, size);
        let idx = self.queue.submit([enc.finish()]);
        let status = Arc::new(Mutex::new(None));
        let s = status.clone();
        staging.slice(..size).map_async(wgpu::MapMode::Read, move |r| *s.lock().unwrap() = Some(r));
        self.wait(idx)?;
        // Another thread's poll may be the one that runs our callback: wait for it, bounded.
        let start = std::time::Instant::now();
        loop {
            match status.lock().unwrap_or_else(|p| p.into_inner()).take() {
                Some(Ok(())) => break,
                Some(Err(e)) => return Err(backend_error(format!("mapping a result buffer failed: {e}"))),
                None if start.elapsed() > DEVICE_TIMEOUT => {
                    return Err(backend_error("result buffer was not mapped in time"));
                }
                None => {
                    let _ = self.device.poll(wgpu::PollType::Wait {
                        submission_index: None,
                        timeout: Some(Duration::from_millis(10)),
                    });
                    std::thread::yield_now();
                }
            }
        }
        let bytes = staging
            .slice(..size)
            .get_mapped_range()
            .map_err(|e| backend_error(format!("reading a result buffer failed: {e}")))?
            .to_vec();
        staging.unmap();
        Ok(bytes)
    }

    fn dispatch_grid(&self, groups: u32) -> (u32, u32) {
        let max = self.limits.max_compute_workgroups_per_dimension.max(1);
        if groups <= max { (groups.max(1), 1) } else { (max, groups.div_ceil(max)) }
    }

    fn pass(
        &self,
        enc: &mut wgpu::CommandEncoder,
        pipeline: &wgpu::ComputePipeline,
        bind: &wgpu::BindGroup,
        grid: (u32, u32),
    ) {
        let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: None, timestamp_writes: None });
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, bind, &[]);
        pass.dispatch_workgroups(grid.0, grid.1, 1);
    }

    fn bind(&self, pipeline: &wgpu::ComputePipeline, buffers: &[(u32, &wgpu::Buffer)]) -> wgpu::BindGroup {
        let entries: Vec<wgpu::BindGroupEntry> = buffers
            .iter()
            .map(|&(binding, b)| wgpu::BindGroupEntry { binding, resource: b.as_entire_binding() })
            .collect();
        self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: None,
            layout: &pipeline.get_bind_group_layout(0),
            entries: &entries,
        })
    }

    /// Runs stage 1 for `problem` (or returns the cached result).
    fn prepare(&self, problem: &Problem) -> Result<Arc<Prepared>> {
        let mut cache = self.prepared.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(p) = cache.as_ref().filter(|p| p.problem_id == problem.id()) {
            return Ok(p.clone());
        }
        let n = problem.n_objects();
        if n > MAX_OBJECTS {
            return Err(backend_error(format!("{n} objects; the GPU backend handles at most {MAX_OBJECTS}")));
        }
        let scenario = problem.scenario();
        let mut sensors = Vec::with_capacity(problem.n_sensors());
        let mut cands: Vec<CandidateRecord> = Vec::new();
        let mut offsets = Vec::with_capacity(problem.n_sensors());
        for (j, s) in scenario.sensors.iter().enumerate() {
            let c = &s.camera;
            // The same heading in [−π, π): f32 angles near 0 keep more digits.
            let heading =
                (s.base_heading + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
            sensors.push(SensorRecord {
                base_x: s.base[0] as f32,
                base_y: s.base[1] as f32,
                heading: heading as f32,
                l1: s.links[0] as f32,
                l2: s.links[1] as f32,
                l3: s.links[2] as f32,
                focal_length: c.focal_length as f32,
                c1: c.c1 as f32,
                c2: c.c2 as f32,
                half_width: c.half_width as f32,
                min_depth: c.min_depth as f32,
                _pad: 0.0,
            });
            offsets.push(cands.len() as u32);
            for cand in &problem.sensor(j).candidates {
                let [q1, q2, q3] = cand.joints.map(|q| q as f32);
                cands.push(CandidateRecord { q1, q2, q3, sensor: j as u32 });
            }
        }
        let total = cands.len() as u32;
        let mut objects = Vec::with_capacity(n);
        for (i, o) in problem.objects().iter().enumerate() {
            let l = cholesky2(o.cov[0][0], o.cov[0][1], o.cov[1][1]).ok_or_else(|| {
                Error::invalid(
                    format!("objects[{i}].covariance"),
                    "predicted position covariance is not positive definite",
                )
            })?;
            let [x, y, l00, l10, l11, p00, p01, p11] =
                [o.mean[0], o.mean[1], l[0], l[1], l[2], o.cov[0][0], o.cov[0][1], o.cov[1][1]].map(|v| v as f32);
            objects.push(ObjectRecord { x, y, l00, l10, l11, p00, p01, p11 });
        }
        let mut pairs = Vec::new();
        for a in 0..n {
            for b in a + 1..n {
                let (oa, ob) = (problem.objects()[a].position(), problem.objects()[b].position());
                pairs.extend([(ob[0] - oa[0]) as f32, (ob[1] - oa[1]) as f32]);
            }
        }
        let groups = total.div_ceil(64);
        let grid = self.dispatch_grid(groups);
        let innovation = (scenario.score.association_noise == AssociationNoise::Innovation) as u32;
        let params = self.uniform(
            "stage1 params",
            &Stage1Params {
                n_objects: n as u32,
                n_candidates: total,
                innovation,
                row: grid.0 * 64,
                d_floor: scenario.score.d_floor as f32,
                ..Default::default()
            },
        )?;
        let table_bytes = total as usize * n * 8;
        let wtab = self.storage("wtab", &vec![0u8; table_bytes])?;
        let invd = self.storage("invd", &vec![0u8; total as usize * 4])?;
        let inputs = [
            self.storage("sensors", cast_slice(&sensors))?,
            self.storage("objects", cast_slice(&objects))?,
            self.storage("cands", cast_slice(&cands))?,
            self.storage("pairs", cast_slice(&pairs))?,
        ];
        let bind = self.bind(
            &self.pipelines.stage1,
            &[(0, &params), (1, &inputs[0]), (2, &inputs[1]), (3, &inputs[2]), (4, &inputs[3]), (5, &wtab), (6, &invd)],
        );
        let mut enc = self.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("stage1") });
        self.pass(&mut enc, &self.pipelines.stage1, &bind, grid);
        self.wait(self.queue.submit([enc.finish()]))?;
        let w_bytes = self.read(&wtab, table_bytes as u64)?;
        let d_bytes = self.read(&invd, total as u64 * 4)?;
        let wtab_host = pod_collect_to_vec::<u8, [f32; 2]>(&w_bytes);
        let invd_host = pod_collect_to_vec::<u8, f32>(&d_bytes);
        let shift = problem.objects().iter().map(|o| o.ln_det_info).fold(f64::INFINITY, f64::min);
        let weights: Vec<f32> = problem.objects().iter().map(|o| (shift - o.ln_det_info).exp() as f32).collect();
        let prepared = Arc::new(Prepared {
            problem_id: problem.id(),
            n_objects: n,
            weight: self.storage("weight", cast_slice(&weights))?,
            offsets_buf: self.storage("offsets", cast_slice(&offsets))?,
            offsets,
            wtab,
            invd,
            wtab_host,
            invd_host,
            shift,
        });
        *cache = Some(prepared.clone());
        Ok(prepared)
    }

    /// `ln det` of packed symmetric matrices of order `order` ≤ 6 (21 floats
    /// each, see `shaders/common.wgsl`), computed on the device by the shared
    /// Cholesky code: a check of that code against the host.
    pub fn ln_det_packed(&self, order: u32, mats: &[[f32; 21]]) -> Result<Vec<f32>> {
        if !(1..=6).contains(&order) {
            return Err(backend_error(format!("matrix order {order} not in 1..=6")));
        }
        let pipeline = self
            .linalg_check
            .get_or_init(|| self.lazy_pipeline("linalg_check", LINALG_CHECK_WGSL, &["ln_det_check"]).remove(0));
        let count = mats.len() as u32;
        let flat: Vec<f32> = mats.iter().flatten().copied().collect();
        let params = self.uniform("check params", &CheckParams { order, count, ..Default::default() })?;
        let input = self.storage("mats", cast_slice(&flat))?;
        let output = self.storage("ln dets", &vec![0u8; mats.len() * 4])?;
        let bind = self.bind(pipeline, &[(0, &params), (1, &input), (2, &output)]);
        let mut enc = self.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("check") });
        self.pass(&mut enc, pipeline, &bind, self.dispatch_grid(count.div_ceil(64)));
        self.wait(self.queue.submit([enc.finish()]))?;
        let bytes = self.read(&output, mats.len() as u64 * 4)?;
        Ok(pod_collect_to_vec::<u8, f32>(&bytes))
    }

    /// Compute pipelines of `entries` of one shader (with common.wgsl), for
    /// the stages built on first use.
    fn lazy_pipeline(&self, label: &str, source: &str, entries: &[&str]) -> Vec<wgpu::ComputePipeline> {
        let module = self.device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some(label),
            source: wgpu::ShaderSource::Wgsl(std::borrow::Cow::Owned(format!("{COMMON_WGSL}\n{source}"))),
        });
        entries
            .iter()
            .map(|entry| {
                self.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                    label: Some(entry),
                    layout: None,
                    module: &module,
                    entry_point: Some(entry),
                    compilation_options: wgpu::PipelineCompilationOptions {
                        constants: &[],
                        zero_initialize_workgroup_memory: false,
                    },
                    cache: None,
                })
            })
            .collect()
    }

    /// Runs stage 1 on the device and reads its table back.
    pub fn stage1(&self, problem: &Problem) -> Result<Stage1Table> {
        let p = self.prepare(problem)?;
        Ok(Stage1Table { w: p.wtab_host.clone(), inv_d: p.invd_host.clone(), offsets: p.offsets.clone() })
    }
}

impl Backend for Gpu {
    fn name(&self) -> &'static str {
        "gpu"
    }

    fn describe(&self) -> String {
        let a = &self.adapter;
        format!("gpu ({}, {}, {}, {})", a.name, a.backend, a.device_type, a.driver)
    }

    fn score_batch(&self, problem: &Problem, batch: Batch<'_>) -> Result<Vec<Scores>> {
        batch.validate(problem)?;
        let p = self.prepare(problem)?;
        let cfg = problem.scenario().score;
        let with_assoc = p.n_objects > 1;
        let mut out = Vec::with_capacity(batch.len());
        for chunk in batch.indices.chunks(BATCH_CHUNK * batch.width) {
            let count = (chunk.len() / batch.width) as u32;
            let grid = self.dispatch_grid(count.div_ceil(256));
            let params = self.uniform(
                "batch params",
                &BatchParams {
                    n_objects: p.n_objects as u32,
                    width: batch.width as u32,
                    count,
                    with_assoc: with_assoc as u32,
                    row: grid.0 * 256,
                    ..Default::default()
                },
            )?;
            let placements = self.storage("placements", cast_slice(chunk))?;
            let result = self.storage("batch out", &vec![0u8; count as usize * 8])?;
            let bind = self.bind(
                &self.pipelines.batch,
                &[
                    (0, &params),
                    (1, &p.wtab),
                    (2, &p.invd),
                    (3, &p.offsets_buf),
                    (4, &p.weight),
                    (5, &placements),
                    (6, &result),
                ],
            );
            let mut enc = self.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("batch") });
            self.pass(&mut enc, &self.pipelines.batch, &bind, grid);
            self.wait(self.queue.submit([enc.finish()]))?;
            let bytes = self.read(&result, count as u64 * 8)?;
            out.extend(pod_collect_to_vec::<u8, [f32; 2]>(&bytes).into_iter().map(|[ln, ea]| {
                let ln_e_all = p.shift + ln as f64;
                let e_assoc = if with_assoc { ea as f64 } else { 0.0 };
                Scores { score: combine(ln_e_all, e_assoc, &cfg), ln_e_all, e_assoc }
            }));
        }
        Ok(out)
    }

    fn best(&self, problem: &Problem, space: &SearchSpace, top_k: usize, progress: &dyn Progress) -> Result<Best> {
        let total = check_best_args(problem, space, top_k)?;
        if top_k > MAX_TOP_K {
            return Err(backend_error(format!("top-k of {top_k} exceeds the device reduction's {MAX_TOP_K}")));
        }
        let p = self.prepare(problem)?;
        let n = p.n_objects;
        let cfg = problem.scenario().score;
        let with_assoc = n > 1;
        let m = space.sensors.len();
        let (b_sensor, a_sensor) = (m - 1, m.checked_sub(2));
        let n_outer = m.saturating_sub(2);
        let list = |j: usize| -> Vec<u32> { space.sensors[j].iter().map(|&c| p.offsets[j] + c).collect() };
        let list_b = list(b_sensor);
        let list_a = a_sensor.map(list).unwrap_or_else(|| vec![0]);
        let inner = list_b.len() as u64 * a_sensor.map_or(1, |j| space.sensors[j].len() as u64);
        let outer_space = SearchSpace { sensors: space.sensors[..n_outer].to_vec() };
        let stride = n + 1 + 2 * n_outer * n;
        let max_groups = self.max_groups.unwrap_or(if self.adapter.software {
            MAX_SEARCH_GROUPS_SOFTWARE
        } else {
            MAX_SEARCH_GROUPS
        });
        // A thread's run stays within the loop budget, so a chunk holds at
        // most max_groups · 256 such runs.
        let per_thread_max = (self.loop_budget - LOOP_MARGIN) / search_trips(n as u64, n_outer as u64, top_k as u64);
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
        let lambda = match cfg.form {
            ScoreForm::Log => cfg.lambda,
            ScoreForm::Paper => cfg.lambda * (-p.shift).exp(),
        } as f32;
        let list_a_buf = self.storage("list a", cast_slice(&list_a))?;
        let list_b_buf = self.storage("list b", cast_slice(&list_b))?;
        let prefix_buf = self.storage("prefix", &vec![0u8; max_slots * stride * 4])?;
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
        let weight = &p.weight;
        let search_bind = self.bind(
            &self.pipelines.search,
            &[
                (0, &params),
                (1, &p.wtab),
                (2, &p.invd),
                (3, &list_a_buf),
                (4, &list_b_buf),
                (5, weight),
                (6, &prefix_buf),
                (7, &results),
                (9, &status),
            ],
        );
        let merge_bind = self.bind(&self.pipelines.merge, &[(0, &params), (7, &results), (8, &acc)]);
        let n_chunks = total.div_ceil(chunk);
        let mut outer = vec![0u32; n_outer];
        let mut last = None;
        for c in 0..n_chunks {
            let start = c * chunk;
            let count = chunk.min(total - start);
            let (slot0, rem0) = (start / inner, start % inner);
            let slot_end = (start + count - 1) / inner;
            // Prefix data of the outer sensors, in f64 from the device's own table.
            let mut prefix = Vec::with_capacity((slot_end - slot0 + 1) as usize * stride);
            for slot in slot0..=slot_end {
                outer_space.decode_into(slot, &mut outer);
                let row =
                    |j: usize, i: usize| p.wtab_host[(p.offsets[j] + outer[j]) as usize * n + i].map(|v| v as f64);
                let mut base = vec![1.0f64; n];
                for (i, b) in base.iter_mut().enumerate() {
                    for j in 0..n_outer {
                        let w = row(j, i);
                        *b += w[0] * w[0] + w[1] * w[1];
                        for l in 0..j {
                            let v = row(l, i);
                            let x = v[0] * w[1] - v[1] * w[0];
                            *b += x * x;
                        }
                    }
                }
                prefix.extend(base.iter().map(|&v| v as f32));
                let ea: f64 = if with_assoc {
                    -(0..n_outer).map(|j| p.invd_host[(p.offsets[j] + outer[j]) as usize] as f64).sum::<f64>()
                } else {
                    0.0
                };
                prefix.push(ea as f32);
                for j in 0..n_outer {
                    for i in 0..n {
                        prefix.extend(p.wtab_host[(p.offsets[j] + outer[j]) as usize * n + i]);
                    }
                }
            }
            if slot_end >= u32::MAX as u64 || c >= u32::MAX as u64 {
                return Err(backend_error("search space too large for 32-bit chunk indexing"));
            }
            let per_thread = count.div_ceil(max_groups as u64 * 256).max(1);
            debug_assert!(per_thread <= per_thread_max);
            let groups = count.div_ceil(256 * per_thread) as u32;
            let grid = self.dispatch_grid(groups);
            let params_now = SearchParams {
                n_objects: n as u32,
                n_outer: n_outer as u32,
                has_a: a_sensor.is_some() as u32,
                n_b: list_b.len() as u32,
                inner: inner as u32,
                k: top_k as u32,
                with_assoc: with_assoc as u32,
                log_form: (cfg.form == ScoreForm::Log) as u32,
                lambda,
                slot0: slot0 as u32,
                rem0: rem0 as u32,
                count: count as u32,
                per_thread: per_thread as u32,
                slot_base: slot0 as u32,
                stride: stride as u32,
                n_groups: groups,
                chunk: c as u32,
                row: grid.0,
                ..Default::default()
            };
            self.queue.write_buffer(&params, 0, bytes_of(&params_now));
            self.queue.write_buffer(&prefix_buf, 0, cast_slice(&prefix));
            let mut enc = self.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("search") });
            self.pass(&mut enc, &self.pipelines.search, &search_bind, grid);
            self.pass(&mut enc, &self.pipelines.merge, &merge_bind, (1, 1));
            enc.copy_buffer_to_buffer(&status, 0, &acc, MAX_TOP_K as u64 * 16, 16);
            let idx = self.queue.submit([enc.finish()]);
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
        let entries = pod_collect_to_vec::<u8, TopKEntry>(&self.read(&acc, (MAX_TOP_K as u64 + 1) * 16)?);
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
        // The device ranked in f32; report in f64 order (ties: smaller placement).
        ranked.sort_by(|a, b| b.scores.score.total_cmp(&a.scores.score).then_with(|| a.placement.cmp(&b.placement)));
        if ranked.is_empty() {
            return Err(backend_error("the device returned no placement"));
        }
        Ok(Best { ranked, evaluated: total })
    }
}

/// Items (outer sites or pairs × blocks of last sites) per subset dispatch.
const SUBSET_CHUNK: u32 = 1 << 16;
/// Loop trips per last site in `subsets.wgsl`, rounded up: the site loop (1),
/// `chol_update` (4 columns × (6 loads + 6 pivots + 15 rotations) + 4 = 112)
/// and `factor_ln_det` (6): 119. A test runs blocks at llvmpipe's real limit.
pub const SUBSET_TRIPS: u64 = 128;
/// The largest whitened site factor entry the device takes: its square,
/// 10³⁶, stays below f32's largest, 3.4·10³⁸.
const MAX_WHITENED_FACTOR: f64 = 1e18;

impl crate::fusion::select::SubsetScorer for Gpu {
    fn name(&self) -> &'static str {
        "gpu"
    }

    /// The k-subset enumeration and the 6×6 log-determinants in
    /// `shaders/subsets.wgsl` (f32, Jacobi-scaled), the argmax reduced on the
    /// device; the host merges the dispatches' winners and rescales nothing:
    /// the subset is what the device chose.
    fn best_subset_with(
        &self,
        problem: &crate::fusion::sites::ContactProblem,
        base: &[usize],
        k: usize,
        progress: &dyn Progress,
    ) -> Result<(Vec<usize>, u64)> {
        use crate::fusion::select::{binomial, free_sites};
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
        // Whitening by the base information (f64, on the host): with
        // J_base = L Lᵀ and V_s = L⁻¹ U_s, det(J_base + Σ A_s) =
        // det J_base · det(I + Σ V_s V_sᵀ). The device updates the factor I
        // by the columns of the V_s (`chol_update` in subsets.wgsl), so f32
        // never has to hold I + Σ V_s V_sᵀ, whose identity part a strongly
        // informative site buries: an edge whose whitened information
        // reached 4·10⁶ made the f32 Cholesky of the summed matrix fail,
        // and the best site was never offered.
        let j = problem.information_with(base);
        let l = crate::linalg::cholesky(&j, 6)
            .ok_or_else(|| Error::Numerical("the information before these contacts is not positive definite".into()))?;
        let whiten = |s: usize| -> Result<[f32; 24]> {
            let u = &problem.factors[s];
            // V = L⁻¹ U by forward substitution, column by column.
            let mut v = [0.0f64; 24];
            for c in 0..4 {
                for r in 0..6 {
                    let sum: f64 = (0..r).map(|k| l[r * 6 + k] * v[k * 4 + c]).sum();
                    v[r * 4 + c] = (u[r * 4 + c] - sum) / l[r * 6 + r];
                }
            }
            // Squares and hypotenuses of these must stay finite in f32.
            if v.iter().any(|x| !(x.abs() <= MAX_WHITENED_FACTOR)) {
                return Err(backend_error(format!(
                    "contact site {} ({}) is more than 10³⁶ times as informative as the prior                      in some direction, beyond f32 on the device; use --backend cpu",
                    s, problem.sites[s].label
                )));
            }
            Ok(v.map(|x| x as f32))
        };
        let mut sites: Vec<f32> = Vec::with_capacity(24 * n);
        for &s in &free {
            sites.extend_from_slice(&whiten(s)?);
        }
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
            self.wait(self.queue.submit([enc.finish()]))?;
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
