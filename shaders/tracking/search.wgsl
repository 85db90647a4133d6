// Stage 2, search: scores a chunk of placements of a search space and keeps
// the k best on the device. The last two sensors of the space (A, B) are
// enumerated here; the earlier ("outer") sensors are fixed per prefix slot,
// whose data the host writes in `prefix`. A placement's key inside the chunk
// is `local`, its global mixed-radix index is chunk_start + local.

struct SearchParams {
    n_objects: u32,
    n_outer: u32,     // outer sensors fixed per slot
    has_a: u32,       // 1 when the space has ≥ 2 sensors
    n_b: u32,         // candidates in list B
    inner: u32,       // |A| · |B| (|B| without A)
    k: u32,           // top-k, ≤ K_MAX
    with_assoc: u32,  // N > 1
    log_form: u32,    // 1: ln E_all + λ E_a, 0: E_all + λ E_a (both shifted, see below)
    lambda: f32,      // λ (log form) or λ·e^−shift (paper form)
    slot0: u32,       // slot of the chunk's first placement
    rem0: u32,        // its index within the slot
    count: u32,       // placements in this chunk
    per_thread: u32,  // consecutive placements per invocation
    slot_base: u32,   // slot of prefix[0]
    stride: u32,      // floats per slot in `prefix`
    n_groups: u32,    // workgroups of the search pass
    chunk: u32,       // chunk number (second half of the key)
    row: u32,         // workgroups per row of the 2-D grid
    fused: u32,       // 1: E_all as one running fraction (products within f32, host-checked)
    rank: u32,        // vectors per entry: 1 (w), 2 (u, v: W = u uᵀ + v vᵀ, SPEC 4's m > 1), or 3, 5, 8, 11 (a reduced table's packed k×k, k = 3..6)
}

// The order k of a table reduced to k > 3 whitened dimensions (4 to 6) whose
// pipeline this is, 0 for every other problem (a pipeline-overridable
// constant: the host builds one pipeline per order, src/backend/gpu/mod.rs's
// `Pipelines`, so that each holds only its own branch).
override ORDER: u32 = 0u;

@group(0) @binding(0) var<uniform> S: SearchParams;
@group(0) @binding(1) var<storage, read> wtab: array<vec2<f32>>;
@group(0) @binding(2) var<storage, read> invd: array<f32>;
@group(0) @binding(3) var<storage, read> list_a: array<u32>;
@group(0) @binding(4) var<storage, read> list_b: array<u32>;
@group(0) @binding(5) var<storage, read> weight: array<f32>;
// Per slot: base_i = 1 + Σ|w|² + Σ cross² of the outer sensors' vectors (N
// floats), then their E_a, then their vectors (n_outer · N · rank vec2,
// sensor-major). `wtab` holds `rank` vectors per (row, object). A reduced
// table's (rank ≥ 3): per object the outer sensors' packed Σ W (2·rank
// floats, zero-padded), then their E_a.
@group(0) @binding(6) var<storage, read> prefix: array<f32>;
@group(0) @binding(7) var<storage, read_write> results: array<vec4<u32>>;
@group(0) @binding(8) var<storage, read_write> acc: array<vec4<u32>>;
// status[0] != 0: a loop of this pass ended early (see `loop_cut`).
@group(0) @binding(9) var<storage, read_write> status: array<atomic<u32>>;

// Some drivers end every loop of an invocation once it has taken a fixed
// number of back-edges in all (Mesa's llvmpipe/lavapipe: 65 535, counted over
// nested loops too), silently. The host sizes each invocation's run within
// that budget (`LOOP_BUDGET` in src/backend/gpu/mod.rs); a loop that still ends
// before its own exit condition raises this flag, and the host turns it into
// an error rather than return a score that lost some of its terms.
fn loop_cut() {
    atomicOr(&status[0], 1u);
}

// det(I + S + W_b + W_a) of object i of a reduced table's placement: the
// slot's packed sum S of the outer sensors plus the inner candidates' entries.
fn det_wide(base: u32, i: u32, ga: u32, gb: u32) -> f32 {
    let n = S.n_objects;
    let r = S.rank;
    let o = base + 2u * r * i;
    let eb = (gb * n + i) * r;
    let ea = (ga * n + i) * r;
    if (ORDER > 0u) {
        var s: array<f32, 22>;
        for (var q = 0u; q < r; q = q + 1u) {
            var v = vec2<f32>(prefix[o + 2u * q], prefix[o + 2u * q + 1u]) + wtab[eb + q];
            if (S.has_a == 1u) {
                v = v + wtab[ea + q];
            }
            s[2u * q] = v.x;
            s[2u * q + 1u] = v.y;
        }
        return det_plus_identity(&s, ORDER);
    }
    var s0 = vec2<f32>(prefix[o], prefix[o + 1u]);
    var s1 = vec2<f32>(prefix[o + 2u], prefix[o + 3u]);
    var s2 = vec2<f32>(prefix[o + 4u], prefix[o + 5u]);
    s0 = s0 + wtab[eb];
    s1 = s1 + wtab[eb + 1u];
    s2 = s2 + wtab[eb + 2u];
    if (S.has_a == 1u) {
        s0 = s0 + wtab[ea];
        s1 = s1 + wtab[ea + 1u];
        s2 = s2 + wtab[ea + 2u];
    }
    return det3_plus_identity(s0, s1, s2);
}

// The parts of the shifted score of placement (slot, a_pos, b_pos):
// (den, num, E_a) with e^−shift E_all = den / num. With `fused`, den = Π_i d_i
// and num = Σ_i weight_i Π_{l≠i} d_l, accumulated without dividing (d_i ≥ 1
// and the host bounds Π_i d_i below e^80, so both stay finite in f32);
// otherwise den = 1 and num = Σ_i weight_i / d_i.
fn score_parts(slot: u32, a_pos: u32, b_pos: u32) -> vec3<f32> {
    let n = S.n_objects;
    let gb = list_b[b_pos];
    var ga = 0u;
    if (S.has_a == 1u) {
        ga = list_a[a_pos];
    }
    let base = (slot - S.slot_base) * S.stride;
    var num = 0.0;
    var den = 1.0;
    var i = 0u;
    for (; i < n; i = i + 1u) {
        var d = 0.0;
        if (S.rank >= 3u) {
            d = det_wide(base, i, ga, gb);
        } else {
            d = det_flat(base, i, ga, gb);
        }
        if (S.fused == 1u) {
            num = num * d + weight[i] * den;
            den = den * d;
        } else {
            num = num + weight[i] / d;
        }
    }
    if (i != n) {
        loop_cut();
    }
    var ea = 0.0;
    if (S.with_assoc == 1u) {
        ea = prefix[base + select(n, 2u * S.rank * n, S.rank >= 3u)] - invd[gb];
        if (S.has_a == 1u) {
            ea = ea - invd[ga];
        }
    }
    return vec3<f32>(den, num, ea);
}

// det(I + Σ_j W_j) of object i of the placement, one rank-one term at a time
// (Cauchy–Binet): a rank-two entry is its two axes (vb, va, vj below; zero
// for rank one); the slot holds the outer sensors' base and vectors.
fn det_flat(base: u32, i: u32, ga: u32, gb: u32) -> f32 {
    let n = S.n_objects;
    let wbase = base + n + 1u;
    let r = S.rank;
    let eb = (gb * n + i) * r;
    let wb = wtab[eb];
    var d = prefix[base + i] + dot(wb, wb);
    var vb = vec2<f32>(0.0, 0.0);
    if (r == 2u) {
        vb = wtab[eb + 1u];
        d = d + dot(vb, vb) + lemma_term(wb, vb);
    }
    var wa = vec2<f32>(0.0, 0.0);
    var va = vec2<f32>(0.0, 0.0);
    if (S.has_a == 1u) {
        let ea = (ga * n + i) * r;
        wa = wtab[ea];
        d = d + dot(wa, wa) + lemma_term(wb, wa);
        if (r == 2u) {
            va = wtab[ea + 1u];
            d = d + dot(va, va) + lemma_term(wa, va) + lemma_term(wb, va) + lemma_term(vb, wa)
                + lemma_term(vb, va);
        }
    }
    var j = 0u;
    for (; j < S.n_outer; j = j + 1u) {
        let o = wbase + (j * n + i) * r * 2u;
        let wj = vec2<f32>(prefix[o], prefix[o + 1u]);
        d = d + lemma_term(wb, wj) + lemma_term(wa, wj);
        if (r == 2u) {
            let vj = vec2<f32>(prefix[o + 2u], prefix[o + 3u]);
            d = d + lemma_term(vb, wj) + lemma_term(va, wj) + lemma_term(wb, vj) + lemma_term(wa, vj)
                + lemma_term(vb, vj) + lemma_term(va, vj);
        }
    }
    if (j != S.n_outer) {
        loop_cut();
    }
    return d;
}

// The shifted score from its parts: for the log form ln E_all − shift + λ E_a,
// for the paper form (E_all + λ E_a)·e^−shift, both monotone in I (the host
// adds the shift back in f64).
fn shifted_score(p: vec3<f32>) -> f32 {
    if (S.log_form == 1u) {
        return log(p.x / p.y) + S.lambda * p.z;
    }
    return p.x / p.y + S.lambda * p.z;
}

// Whether a placement can reach `threshold`, without dividing where the
// score allows it: the paper form's den/num + λ E_a ≥ t is
// den + (λ E_a − t)·num ≥ 0 (num > 0); the log form needs its logarithm.
fn may_reach(p: vec3<f32>, threshold: f32) -> bool {
    if (S.log_form == 1u || threshold == LOWEST) {
        return true;
    }
    let margin = p.x + (S.lambda * p.z - threshold) * p.y;
    // A rounding slack of a few ulps of the larger term; the score decides.
    return margin >= -1e-6 * abs(p.x);
}

// Each thread scores a contiguous run of `per_thread` placements, walking the
// mixed-radix index (slot, a, b) incrementally: no integer division in the loop.
// The run's loop trips (placements × (objects × outer sensors + …)) stay
// within the driver's loop budget: the host chooses `per_thread` so.
@compute @workgroup_size(256)
fn search(@builtin(local_invocation_index) lid: u32, @builtin(workgroup_id) wid: vec3<u32>) {
    let group = wid.x + wid.y * S.row;
    var top = topk_empty();
    if (group < S.n_groups) {
        var local = (group * WG + lid) * S.per_thread;
        let end = min(local + S.per_thread, S.count);
        if (local < end) {
            let r = S.rem0 + local;
            var slot = S.slot0 + r / S.inner;
            let rem = r % S.inner;
            var a_pos = rem / S.n_b;
            var b_pos = rem % S.n_b;
            let n_a = S.inner / S.n_b;
            var threshold = LOWEST;
            loop {
                let parts = score_parts(slot, a_pos, b_pos);
                if (may_reach(parts, threshold)) {
                    let s = shifted_score(parts);
                    // `s == s`: a NaN can never win (and never occurs for valid input).
                    if (s >= threshold && s == s) {
                        topk_offer(&top, S.k, s, vec2<u32>(local, S.chunk));
                        threshold = top.score[S.k - 1u];
                    }
                }
                local = local + 1u;
                if (local >= end) { break; }
                b_pos = b_pos + 1u;
                if (b_pos == S.n_b) {
                    b_pos = 0u;
                    a_pos = a_pos + 1u;
                    if (a_pos == n_a) {
                        a_pos = 0u;
                        slot = slot + 1u;
                    }
                }
            }
            if (local != end) {
                loop_cut();
            }
        }
    }
    workgroup_merge(lid, &top, S.k);
    if (lid == 0u && group < S.n_groups) {
        for (var r = 0u; r < S.k; r = r + 1u) {
            results[group * S.k + r] = merged[r];
        }
    }
}

// Merges the chunk's workgroup lists into the running top-k `acc`
// (one workgroup; `acc` is read before the first barrier and written after).
@compute @workgroup_size(256)
fn merge(@builtin(local_invocation_index) lid: u32) {
    var top = topk_empty();
    let total = S.n_groups * S.k;
    for (var e = lid; e < total; e = e + WG) {
        let v = results[e];
        topk_offer(&top, S.k, bitcast<f32>(v.x), v.yz);
    }
    if (lid < S.k) {
        let v = acc[lid];
        topk_offer(&top, S.k, bitcast<f32>(v.x), v.yz);
    }
    storageBarrier();
    workgroup_merge(lid, &top, S.k);
    if (lid == 0u) {
        for (var r = 0u; r < S.k; r = r + 1u) {
            acc[r] = merged[r];
        }
    }
}
