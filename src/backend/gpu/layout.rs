//! The host side of every WGSL struct the GPU backend shares with its
//! shaders: one `#[repr(C)]` [`Pod`] struct per WGSL struct, field for field
//! in the same order, so buffers are filled with `bytemuck::bytes_of` /
//! `cast_slice` and read back with `pod_collect_to_vec`, with no hand-packed
//! word arrays and no `unsafe`. `tests/integration/gpu/mod.rs::host_structs_match_the_wgsl_layouts`
//! checks each one's size and field offsets against naga's layout of the
//! shader source.

use bytemuck::{Pod, Zeroable};

/// `BatchParams` of `shaders/tracking/batch.wgsl` (uniform).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct BatchParams {
    /// Objects N.
    pub n_objects: u32,
    /// Sensors per placement.
    pub width: u32,
    /// Placements in this chunk.
    pub count: u32,
    /// 1 when N > 1 (E_a is scored).
    pub with_assoc: u32,
    /// Invocations per row of the 2-D grid.
    pub row: u32,
    /// Vectors per table entry: 1, 2 for rank-two entries (SPEC 4, m > 1), or
    /// a reduced table's packed `k × k` as 3, 5, 8 or 11 vec2 (k = 3 to 6).
    pub rank: u32,
    /// Padding.
    pub _pad1: u32,
    /// Padding.
    pub _pad2: u32,
}

/// `SearchParams` of `shaders/tracking/search.wgsl` (uniform); see the shader for
/// each field's meaning.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct SearchParams {
    /// Objects N.
    pub n_objects: u32,
    /// Outer sensors fixed per slot.
    pub n_outer: u32,
    /// 1 when the space has ≥ 2 sensors.
    pub has_a: u32,
    /// Candidates in list B.
    pub n_b: u32,
    /// `|A| · |B|`.
    pub inner: u32,
    /// Top-k.
    pub k: u32,
    /// 1 when N > 1.
    pub with_assoc: u32,
    /// 1: `ln E_all + λ E_a`, 0: `E_all + λ E_a` (shifted).
    pub log_form: u32,
    /// λ (log form) or `λ·e^−shift` (paper form).
    pub lambda: f32,
    /// Slot of the chunk's first placement.
    pub slot0: u32,
    /// Its index within the slot.
    pub rem0: u32,
    /// Placements in this chunk.
    pub count: u32,
    /// Consecutive placements per invocation.
    pub per_thread: u32,
    /// Slot of `prefix[0]`.
    pub slot_base: u32,
    /// Floats per slot in `prefix`.
    pub stride: u32,
    /// Workgroups of the search pass.
    pub n_groups: u32,
    /// Chunk number (second half of the key).
    pub chunk: u32,
    /// Workgroups per row of the 2-D grid.
    pub row: u32,
    /// 1: `E_all` as one running fraction, compared without dividing (the
    /// host has shown that its products stay within f32).
    pub fused: u32,
    /// Vectors per table entry: 1, 2 for rank-two entries (SPEC 4, m > 1), or
    /// a reduced table's packed `k × k` as 3, 5, 8 or 11 vec2 (k = 3 to 6).
    pub rank: u32,
}

/// `SubsetParams` of `shaders/tactile/subsets.wgsl` (uniform).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct SubsetParams {
    /// Free sites.
    pub n: u32,
    /// Subset size, 1..3.
    pub k: u32,
    /// Items in all (outer items · blocks); the partial count for `reduce_partials`.
    pub outer: u32,
    /// First item of this dispatch.
    pub offset: u32,
    /// Last sites per invocation.
    pub block: u32,
    /// Blocks per outer item.
    pub blocks: u32,
    /// Padding to 32 bytes.
    pub _pad0: u32,
    /// Padding.
    pub _pad1: u32,
}

/// `CheckParams` of `shaders/linalg_check.wgsl` (uniform).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct CheckParams {
    /// Matrix order.
    pub order: u32,
    /// Matrices.
    pub count: u32,
    /// Padding to 16 bytes.
    pub _pad0: u32,
    /// Padding.
    pub _pad1: u32,
}

/// One entry of a top-k list, `vec4<u32>` in `shaders/tracking/search.wgsl`
/// (`results`, `acc`; the workgroup merge of `common.wgsl` keeps them as
/// vectors): the f32 score's bits, then the key (placement within its chunk,
/// chunk). An unused entry has `chunk == u32::MAX`. The slot after the last
/// entry of `acc` holds the loop-cut status in its first word.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct TopKEntry {
    /// The score (f32, shifted; see `search.wgsl`).
    pub score: f32,
    /// Placement within its chunk.
    pub local: u32,
    /// Chunk number.
    pub chunk: u32,
    /// Unused (the status word in the slot after the list).
    pub status: u32,
}

/// One result of `shaders/tactile/subsets.wgsl` (`vec4<u32>`): the f32 score's bits
/// and the subset's positions, unused ones `u32::MAX`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct SubsetResult {
    /// `ln det(I + Σ V_s V_sᵀ)` (f32).
    pub score: f32,
    /// The sites' positions among the free sites.
    pub sites: [u32; 3],
}
