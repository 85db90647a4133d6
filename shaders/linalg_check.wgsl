// A check kernel for the shared small-matrix code: ln det of a batch of
// packed symmetric matrices (21 floats each), compared with faer in tests.

struct CheckParams {
    order: u32,
    count: u32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<uniform> C: CheckParams;
@group(0) @binding(1) var<storage, read> mats: array<f32>;
@group(0) @binding(2) var<storage, read_write> ln_dets: array<f32>;

@compute @workgroup_size(64)
fn ln_det_check(@builtin(global_invocation_id) gid: vec3<u32>) {
    let k = gid.x;
    if (k >= C.count) {
        return;
    }
    var a: array<f32, 21>;
    for (var e = 0u; e < 21u; e = e + 1u) {
        a[e] = mats[k * 21u + e];
    }
    ln_dets[k] = chol_ln_det(&a, C.order);
}
