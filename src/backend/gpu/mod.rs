//! The GPU backend: WGSL compute shaders through wgpu (f32 on the device,
//! f64 on the host for everything that needs it).
//!
//! * **The table** (stage 1): the host's f64 stage 1 (`tracking::stage1`,
//!   SPEC 4.5), each object's whitened information `w = Lᵀ ∂h/∂o / σ` and
//!   each row's gain `−λ/D_j + μ v_j`, rounded once to f32 and uploaded once
//!   per problem. It stays on the device. (The geometry is not redone in
//!   f32: `src/backend/gpu/tracking.rs` says why.) A placement table's
//!   entry of rank two (SPEC 4, m > 1) goes as its two eigen-axes, a
//!   reduced table's entry (k = 3 to 6) as its packed `k × k`
//!   (`det(I + Σ W)` by its pivots, `det3_plus_identity` and
//!   `det_plus_identity` in `shaders/common.wgsl`).
//! * **Stage 2, search** (`shaders/tracking/search.wgsl`): the placements of a search
//!   space in chunks; `det(I₂ + Σ w wᵀ)` (over every axis of the entries) in the cancellation-free
//!   Cauchy–Binet form (see `shaders/common.wgsl`), the score, and a top-k
//!   reduction per workgroup, then a merge pass into a running top-k, so only
//!   k entries ever travel back. The host rescores those in f64.
//! * **Stage 2, batch** (`shaders/tracking/batch.wgsl`): the scores of given placements.
//!
//! The device, queue and pipelines are created once per [`Gpu`]; waits on the
//! device are bounded ([`DEVICE_TIMEOUT`]).
//!
//! Files: this one opens the adapter and holds the limits; `device.rs` the
//! plumbing (buffers, readback, passes, bind groups); `layout.rs` the host
//! twins of the WGSL structs; `tracking.rs` stage 1 and search (the
//! [`Backend`] implementation); `batch.rs` batch scoring into the columns
//! asked for; `tactile.rs` contact selection (the
//! `SubsetScorer` implementation); `check.rs` the test-only linear-algebra
//! kernel.

mod batch;
mod check;
mod device;
pub mod layout;
mod tactile;
mod tracking;

pub use tactile::SUBSET_TRIPS;
use tracking::Prepared;

use super::cpu::Cpu;
use crate::error::{Error, Result};
use crate::progress::Progress;
use crate::tracking::problem::Problem;
use crate::tracking::score::{Scores, with_gain};
use crate::tracking::scorer::{Backend, Batch, Best, Ranked, SearchSpace, check_best_args};
use bytemuck::{bytes_of, cast_slice, pod_collect_to_vec};
use layout::*;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// The shared shader code, prepended to every stage.
pub const COMMON_WGSL: &str = include_str!("../../../shaders/common.wgsl");
/// Stage 2: search with on-device top-k.
pub const SEARCH_WGSL: &str = include_str!("../../../shaders/tracking/search.wgsl");
/// Stage 2: batch scoring.
pub const BATCH_WGSL: &str = include_str!("../../../shaders/tracking/batch.wgsl");
/// A check kernel for the shared small-matrix code.
pub const LINALG_CHECK_WGSL: &str = include_str!("../../../shaders/linalg_check.wgsl");
/// Contact-subset enumeration of the tactile application (eq. 60).
pub const SUBSETS_WGSL: &str = include_str!("../../../shaders/tactile/subsets.wgsl");

/// Every shader as `(name, full source)`, as the device compiles it.
pub fn shader_sources() -> [(&'static str, String); 4] {
    [
        ("search", format!("{COMMON_WGSL}\n{SEARCH_WGSL}")),
        ("batch", format!("{COMMON_WGSL}\n{BATCH_WGSL}")),
        ("linalg_check", format!("{COMMON_WGSL}\n{LINALG_CHECK_WGSL}")),
        ("subsets", format!("{COMMON_WGSL}\n{SUBSETS_WGSL}")),
    ]
}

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
/// loop over the outer sensors (n_outer + 1), and a top-k insertion (k + 1);
/// with a reduced table's entries of more than three vec2 (`rank` > 3),
/// per object the three loads of the slot's and the two inner entries'
/// vectors and the pivots ([`pivot_trips`]).
fn search_trips(n_objects: u64, n_outer: u64, top_k: u64, rank: u64) -> u64 {
    let wide = if rank > 3 { 3 * (rank + 1) + pivot_trips(rank) } else { 0 };
    1 + (n_objects + 1) + n_objects * (n_outer + 1 + wide) + (top_k + 1)
}

/// Loop back-edges of one placement in `batch.wgsl`, counting each loop's
/// exit test as a trip: per object the loop over the sensors and each
/// sensor's loop over the earlier ones (Cauchy–Binet's pairs, `M(M+1)/2`),
/// or a reduced table's loads of each sensor's `rank` vectors and the
/// pivots, then the loop over the sensors' `1/D_j`. Past 254 sensors of two
/// objects this overran [`LOOP_BUDGET`]: lavapipe cut the last loop short
/// and `λ E_a + μ V` was lost, with no error.
fn batch_trips(n_objects: u64, width: u64, rank: u64) -> u64 {
    let wide = if rank > 3 { width * (rank + 1) + pivot_trips(rank) } else { 0 };
    let per_object = (width + 1) + width * (width + 1) / 2 + wide;
    1 + n_objects.saturating_mul(per_object.saturating_add(1)) + (width + 1)
}

/// Loop back-edges of `det_plus_identity` (`common.wgsl`) of the order `k`
/// whose packed values fill `rank` vec2 (0 for the loop-free 3 × 3): per
/// row `r` its loop over the earlier columns (`r + 1`), each column's
/// loop over the earlier pivots (`c + 1`), the diagonal's (`r + 1`), and
/// the row loop's `k + 1`.
fn pivot_trips(rank: u64) -> u64 {
    if rank <= 3 {
        return 0;
    }
    let k = (3..=6u64).find(|&k| (k * (k + 1) / 2).div_ceil(2) >= rank).unwrap_or(6);
    (k + 1) + (0..k).map(|r| 2 * (r + 1) + r * (r + 1) / 2).sum::<u64>()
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

/// The compute pipelines of the tracking stages for one value of the
/// shaders' `ORDER` (0: every problem but a table reduced to k > 3
/// dimensions, created with the device; 4 to 6: such a table's, on first
/// use). `ORDER` is a pipeline-overridable constant, so a pipeline holds
/// only its own branch: lavapipe runs the loops of a branch no lane takes
/// once each (measured: 5–8 more loop trips per object and placement,
/// which overran [`LOOP_BUDGET`] on the paper's problems), where a branch
/// folded away at creation costs nothing.
struct Pipelines {
    search: wgpu::ComputePipeline,
    merge: wgpu::ComputePipeline,
    batch: wgpu::ComputePipeline,
}

impl Pipelines {
    fn new(device: &wgpu::Device, order: u32) -> Pipelines {
        let [(_, search_src), (_, batch_src), _, _] = shader_sources();
        let module = |label: &str, src: &str| {
            device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(label),
                source: wgpu::ShaderSource::Wgsl(std::borrow::Cow::Owned(src.to_string())),
            })
        };
        let search_mod = module("search", &search_src);
        let batch_mod = module("batch", &batch_src);
        let constants = [("ORDER", order as f64)];
        let pipeline = |m: &wgpu::ShaderModule, entry: &str| {
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(entry),
                layout: None,
                module: m,
                entry_point: Some(entry),
                compilation_options: wgpu::PipelineCompilationOptions {
                    constants: &constants,
                    // No shader relies on zeroed workgroup memory.
                    zero_initialize_workgroup_memory: false,
                },
                cache: None,
            })
        };
        Pipelines {
            search: pipeline(&search_mod, "search"),
            merge: pipeline(&search_mod, "merge"),
            batch: pipeline(&batch_mod, "batch"),
        }
    }
}

/// The GPU backend.
pub struct Gpu {
    device: wgpu::Device,
    queue: wgpu::Queue,
    adapter: AdapterReport,
    limits: wgpu::Limits,
    pipelines: Pipelines,
    /// The pipelines of tables reduced to k = 4, 5 and 6 dimensions, built
    /// on first use ([`Pipelines`]).
    ordered: [std::sync::OnceLock<Pipelines>; 3],
    chunk: u64,
    /// Loop back-edges per invocation ([`LOOP_BUDGET`]; smaller in tests).
    loop_budget: u64,
    /// The largest prefix table per dispatch: the device's storage binding
    /// limit, or less in tests.
    max_binding: u64,
    /// Workgroups per search dispatch, when tests force it.
    max_groups: Option<u32>,
    prepared: Mutex<Option<Arc<Prepared>>>,
    /// Queue submissions so far, dispatches and readbacks ([`Gpu::submit`]).
    submits: std::sync::atomic::AtomicU64,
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
        let pipelines = Pipelines::new(&device, 0);
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(backend_error(format!("pipeline creation failed on {}: {e}", info.name)));
        }
        Ok(Gpu {
            device,
            queue,
            adapter: AdapterReport::from_info(&info),
            limits: limits.clone(),
            pipelines,
            ordered: Default::default(),
            chunk: DEFAULT_CHUNK,
            loop_budget: LOOP_BUDGET,
            max_binding: limits.max_storage_buffer_binding_size,
            max_groups: None,
            prepared: Mutex::new(None),
            submits: std::sync::atomic::AtomicU64::new(0),
            lost,
            uncaptured,
            linalg_check: std::sync::OnceLock::new(),
            subsets: std::sync::OnceLock::new(),
            host: Cpu::default(),
        })
    }

    /// The same backend with at most `chunk` placements per search or batch
    /// dispatch (tests use small chunks to exercise the chunked paths).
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
}
