// Stage 2, batch: the scores of a given list of placements. Writes, per
// placement, ln(E_all) − shift and E_a; the host adds the shift and combines
// them into I in f64 (eq. 19–20).

struct BatchParams {
    n_objects: u32,
    width: u32,       // sensors per placement
    count: u32,       // placements in this chunk
    with_assoc: u32,
    row: u32,         // invocations per row of the 2-D grid
    rank: u32,        // vectors per entry: 1 (w), 2 (u, v: W = u uᵀ + v vᵀ, SPEC 4's m > 1), or 3, 5, 8, 11 (a reduced table's packed k×k, k = 3..6)
    _pad1: u32,
    _pad2: u32,
}

// The order k of a table reduced to k > 3 whitened dimensions (4 to 6) whose
// pipeline this is, 0 for every other problem (a pipeline-overridable
// constant: the host builds one pipeline per order, src/backend/gpu/mod.rs's
// `Pipelines`, so that each holds only its own branch).
override ORDER: u32 = 0u;

@group(0) @binding(0) var<uniform> B: BatchParams;
// Per (row, object) `rank` vectors: w, the eigen-axes u, v of a rank-two entry,
// or a reduced table's packed k×k W as `rank` vec2 (see `det3_plus_identity`
// and `det_plus_identity`).
@group(0) @binding(1) var<storage, read> wtab: array<vec2<f32>>;
@group(0) @binding(2) var<storage, read> invd: array<f32>;
@group(0) @binding(3) var<storage, read> offsets: array<u32>;    // first table row of each sensor
@group(0) @binding(4) var<storage, read> weight: array<f32>;
@group(0) @binding(5) var<storage, read> placements: array<u32>;
@group(0) @binding(6) var<storage, read_write> out: array<vec2<f32>>;

@compute @workgroup_size(256)
fn batch(@builtin(global_invocation_id) gid: vec3<u32>) {
    let k = gid.x + gid.y * B.row;
    if (k >= B.count) {
        return;
    }
    let n = B.n_objects;
    let m = B.width;
    let first = k * m;
    let r = B.rank;
    var inv = 0.0;
    for (var i = 0u; i < n; i = i + 1u) {
        if (r == 3u) {
            // A 3-D table: det(I + Σ_j W_j) of the packed sum, by its pivots.
            var s0 = vec2<f32>(0.0, 0.0);
            var s1 = vec2<f32>(0.0, 0.0);
            var s2 = vec2<f32>(0.0, 0.0);
            for (var j = 0u; j < m; j = j + 1u) {
                let e = ((offsets[j] + placements[first + j]) * n + i) * 3u;
                s0 = s0 + wtab[e];
                s1 = s1 + wtab[e + 1u];
                s2 = s2 + wtab[e + 2u];
            }
            inv = inv + weight[i] / det3_plus_identity(s0, s1, s2);
            continue;
        }
        if (ORDER > 0u) {
            // A table of k > 3: the packed sum, then its pivots.
            var s: array<f32, 22>;
            for (var j = 0u; j < m; j = j + 1u) {
                let e = ((offsets[j] + placements[first + j]) * n + i) * r;
                for (var q = 0u; q < r; q = q + 1u) {
                    let v = wtab[e + q];
                    s[2u * q] = s[2u * q] + v.x;
                    s[2u * q + 1u] = s[2u * q + 1u] + v.y;
                }
            }
            inv = inv + weight[i] / det_plus_identity(&s, ORDER);
            continue;
        }
        // det(I + Σ_j W_j) = 1 + Σ |x|² + Σ_{pairs} (x × y)² over every
        // vector x of the placement's entries (Cauchy–Binet).
        var d = 1.0;
        for (var j = 0u; j < m; j = j + 1u) {
            let e = ((offsets[j] + placements[first + j]) * n + i) * r;
            let w = wtab[e];
            d = d + dot(w, w);
            var v = vec2<f32>(0.0, 0.0);
            if (r == 2u) {
                v = wtab[e + 1u];
                d = d + dot(v, v) + lemma_term(w, v);
            }
            for (var l = 0u; l < j; l = l + 1u) {
                let f = ((offsets[l] + placements[first + l]) * n + i) * r;
                let x = wtab[f];
                d = d + lemma_term(w, x);
                if (r == 2u) {
                    let y = wtab[f + 1u];
                    d = d + lemma_term(w, y) + lemma_term(v, x) + lemma_term(v, y);
                }
            }
        }
        inv = inv + weight[i] / d;
    }
    var ea = 0.0;
    if (B.with_assoc == 1u) {
        for (var j = 0u; j < m; j = j + 1u) {
            ea = ea - invd[offsets[j] + placements[first + j]];
        }
    }
    out[k] = vec2<f32>(-log(inv), ea);
}
