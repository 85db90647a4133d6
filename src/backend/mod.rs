//! The backends: implementations of both applications' scorer contracts
//! ([`crate::tracking::scorer`], [`crate::tactile::scorer`]), one file per
//! backend per application, and the one place a backend is chosen and
//! created ([`create`]):
//!
//! * [`reference`](mod@reference) — f64 through faer, the oracle of the tests;
//! * [`cpu`] — the fast multi-threaded path;
//! * `gpu` — WGSL compute shaders through wgpu (feature `gpu`).

pub mod cpu;
#[cfg(feature = "gpu")]
pub mod gpu;
pub mod reference;

use crate::error::{Error, Result};
use crate::tactile::scorer::SubsetScorer;
use crate::tracking::scorer::Backend;
use serde::Serialize;
use std::str::FromStr;

/// A backend of both applications: every backend here is one, and
/// [`create`] makes one.
pub trait Scorer: Backend + SubsetScorer {}

impl<T: Backend + SubsetScorer> Scorer for T {}

/// Which backend to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum BackendChoice {
    /// A hardware GPU adapter when one exists, otherwise `cpu`.
    Auto,
    /// WGSL compute shaders on any adapter, software (lavapipe) included.
    Gpu,
    /// The fast multi-threaded CPU path.
    Cpu,
    /// The f64 faer reference.
    Reference,
}

impl FromStr for BackendChoice {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "auto" => Ok(BackendChoice::Auto),
            "gpu" => Ok(BackendChoice::Gpu),
            "cpu" => Ok(BackendChoice::Cpu),
            "reference" => Ok(BackendChoice::Reference),
            other => Err(Error::invalid(
                "backend",
                format!("unknown backend {other:?}; expected auto, gpu, cpu or reference"),
            )),
        }
    }
}

/// A created backend, and why `auto` fell back to `cpu` if it did.
pub struct Created {
    /// The backend (of both applications: use it as a [`Backend`] or a
    /// [`SubsetScorer`]).
    pub backend: Box<dyn Scorer>,
    /// `Some(reason)` when `auto` found no usable GPU and chose `cpu`.
    pub fallback: Option<String>,
}

/// Creates the chosen backend. `auto` takes a hardware GPU adapter when one
/// exists and builds its pipelines, and otherwise falls back to `cpu` (saying
/// why); software adapters such as lavapipe are only used when `gpu` is asked
/// for, since on a machine without a GPU they are slower than `cpu`.
pub fn create(choice: BackendChoice) -> Result<Created> {
    let made = |backend: Box<dyn Scorer>| Created { backend, fallback: None };
    Ok(match choice {
        BackendChoice::Cpu => made(Box::<cpu::Cpu>::default()),
        BackendChoice::Reference => made(Box::new(reference::Reference)),
        BackendChoice::Gpu => made(open_gpu(true)?),
        BackendChoice::Auto => match open_gpu(false) {
            Ok(g) => made(g),
            Err(e) => Created { backend: Box::new(cpu::Cpu::default()), fallback: Some(e.to_string()) },
        },
    })
}

/// The GPU backend (`software`: lavapipe and the like are accepted).
#[cfg(feature = "gpu")]
pub fn open_gpu(software: bool) -> Result<Box<gpu::Gpu>> {
    Ok(Box::new(gpu::Gpu::new(software)?))
}

/// The GPU backend: this build has none.
#[cfg(not(feature = "gpu"))]
pub fn open_gpu(_software: bool) -> Result<Box<cpu::Cpu>> {
    Err(Error::Backend {
        backend: "gpu".into(),
        message: "this build has no GPU backend (built without the `gpu` feature)".into(),
    })
}

/// What `activesense` knows about a GPU adapter.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct AdapterReport {
    /// Adapter name, e.g. "llvmpipe (LLVM 15.0.6, 256 bits)".
    pub name: String,
    /// Driver and driver info.
    pub driver: String,
    /// Graphics API, e.g. "Vulkan".
    pub backend: String,
    /// Discrete, integrated, virtual or CPU (software).
    pub device_type: String,
    /// Whether this is a software rasterizer (lavapipe, SwiftShader, WARP).
    pub software: bool,
}
