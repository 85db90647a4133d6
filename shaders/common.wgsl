// Shared code of every activesense shader: prepended to each stage at load
// time (src/backend/gpu/mod.rs), so the small-matrix algebra and the top-k
// reduction are written once.

// The most entries of an on-device top-k list.
const K_MAX: u32 = 16u;
// Threads per workgroup of the search, merge and batch passes.
const WG: u32 = 256u;
// "Minus infinity" for empty top-k slots (f32 lowest).
const LOWEST: f32 = -3.4028235e38;

// 2-D cross product (signed area).
fn cross2(a: vec2<f32>, b: vec2<f32>) -> f32 {
    return a.x * b.y - a.y * b.x;
}

// Rank-one determinant update in cancellation-free form. For the 2×2
// whitened information W = Σ_j w_j w_jᵀ (see src/tracking/problem.rs),
// Cauchy–Binet gives det(I + W) = 1 + Σ_j |w_j|² + Σ_{j<k} (w_j × w_k)²:
// adding one more rank-one term w wᵀ to I + W (the matrix determinant lemma)
// adds |w|² + Σ_j (w_j × w)². Every term is non-negative, so f32 loses no
// digits to cancellation (the expanded det M + wᵀ adj(M) w would).
fn lemma_term(w: vec2<f32>, wj: vec2<f32>) -> f32 {
    let c = cross2(wj, w);
    return c * c;
}

// det(I + S) of a packed symmetric 3×3 S = [s00, s10, s11, s20, s21, s22] ⪰ 0
// (a 3-D table's whitened information, SPEC 4 with k = 3), as three vec2
// (s0 = (s00, s10), s1 = (s11, s20), s2 = (s21, s22)), by the L D Lᵀ pivots
// of I + S, each at least 1 (the Schur complements of a matrix ⪰ I). Backward
// stable as a Cholesky factor is: its relative error is a few ε (1 + tr S),
// the cofactors' would be ε (1 + tr S)². The host's twin is
// `model::packed::det3_spd`.
fn det3_plus_identity(s0: vec2<f32>, s1: vec2<f32>, s2: vec2<f32>) -> f32 {
    let a = 1.0 + s0.x;
    let b = s0.y;
    let c = 1.0 + s1.x;
    let d = s1.y;
    let e = s2.x;
    let f = 1.0 + s2.y;
    let l10 = b / a;
    let l20 = d / a;
    let p1 = c - l10 * b;
    let t = e - l20 * b;
    let p2 = f - l20 * d - t * t / p1;
    return a * p1 * p2;
}

// det(I + S) of a packed symmetric k×k S ⪰ 0, k = 4 to 6 (a table reduced to
// k whitened dimensions, SPEC 4: a planar radar with range rate is k = 4), its
// packed lower triangle row by row in s[0 .. k(k+1)/2], by the L D Lᵀ pivots
// of I + S as `det3_plus_identity` takes k = 3: u_rc = m_rc − Σ_{q<c} l_rq u_cq,
// l_rc = u_rc / d_c, d_r = m_rr − Σ_{q<r} l_rq u_rq, every pivot at least 1.
// The host's twin is `model::packed::det_spd_plus_identity`.
fn det_plus_identity(s: ptr<function, array<f32, 22>>, k: u32) -> f32 {
    var l: array<f32, 21>;
    var u: array<f32, 21>;
    var d: array<f32, 6>;
    var det = 1.0;
    for (var r = 0u; r < k; r = r + 1u) {
        for (var c = 0u; c < r; c = c + 1u) {
            var x = (*s)[packed(r, c)];
            for (var q = 0u; q < c; q = q + 1u) {
                x = x - l[packed(r, q)] * u[packed(c, q)];
            }
            u[packed(r, c)] = x;
            l[packed(r, c)] = x / d[c];
        }
        var x = 1.0 + (*s)[packed(r, r)];
        for (var q = 0u; q < r; q = q + 1u) {
            x = x - l[packed(r, q)] * u[packed(r, q)];
        }
        d[r] = x;
        det = det * x;
    }
    return det;
}

// ---- top-k lists -----------------------------------------------------------
// An entry is (score, key) with key = (placement index within its chunk,
// chunk number). "Better" is a higher score, then a smaller key (the
// lexicographic tie rule of SPEC 1.5).

fn better(sa: f32, ka: vec2<u32>, sb: f32, kb: vec2<u32>) -> bool {
    if (sa != sb) {
        return sa > sb;
    }
    if (ka.y != kb.y) {
        return ka.y < kb.y;
    }
    return ka.x < kb.x;
}

struct TopK {
    score: array<f32, K_MAX>,
    key: array<vec2<u32>, K_MAX>,
}

fn topk_empty() -> TopK {
    var t: TopK;
    for (var i = 0u; i < K_MAX; i = i + 1u) {
        t.score[i] = LOWEST;
        t.key[i] = vec2<u32>(0xffffffffu, 0xffffffffu);
    }
    return t;
}

// Inserts (s, key) into the sorted list of length k.
fn topk_offer(t: ptr<function, TopK>, k: u32, s: f32, key: vec2<u32>) {
    if (!better(s, key, (*t).score[k - 1u], (*t).key[k - 1u])) {
        return;
    }
    var pos = k - 1u;
    loop {
        if (pos == 0u) { break; }
        if (!better(s, key, (*t).score[pos - 1u], (*t).key[pos - 1u])) { break; }
        (*t).score[pos] = (*t).score[pos - 1u];
        (*t).key[pos] = (*t).key[pos - 1u];
        pos = pos - 1u;
    }
    (*t).score[pos] = s;
    (*t).key[pos] = key;
}

var<workgroup> red_score: array<f32, WG>;
var<workgroup> red_key: array<vec2<u32>, WG>;
var<workgroup> red_lane: array<u32, WG>;
var<workgroup> merged: array<vec4<u32>, K_MAX>;

// Merges the workgroup's per-thread lists into `merged` (k rounds of a tree
// argmax over the threads' current heads). Must be called by every thread.
fn workgroup_merge(lid: u32, t: ptr<function, TopK>, k: u32) {
    var head = 0u;
    for (var r = 0u; r < k; r = r + 1u) {
        if (head < k) {
            red_score[lid] = (*t).score[head];
            red_key[lid] = (*t).key[head];
        } else {
            red_score[lid] = LOWEST;
            red_key[lid] = vec2<u32>(0xffffffffu, 0xffffffffu);
        }
        red_lane[lid] = lid;
        workgroupBarrier();
        for (var stride = WG / 2u; stride > 0u; stride = stride / 2u) {
            if (lid < stride) {
                let o = lid + stride;
                if (better(red_score[o], red_key[o], red_score[lid], red_key[lid])) {
                    red_score[lid] = red_score[o];
                    red_key[lid] = red_key[o];
                    red_lane[lid] = red_lane[o];
                }
            }
            workgroupBarrier();
        }
        if (lid == 0u) {
            merged[r] = vec4<u32>(bitcast<u32>(red_score[0]), red_key[0].x, red_key[0].y, 0u);
        }
        if (lid == red_lane[0]) {
            head = head + 1u;
        }
        workgroupBarrier();
    }
}

// ---- packed symmetric matrices -------------------------------------------
// Element (r, c), r ≥ c, of a symmetric matrix in packed lower-triangular
// storage (the layout of src/model/packed.rs). Order ≤ 6: 21 entries.

fn packed(r: u32, c: u32) -> u32 {
    return r * (r + 1u) / 2u + c;
}

// ln det of a symmetric positive definite matrix of order n ≤ 6 through its
// Cholesky factor, 2 Σ ln L_kk; LOWEST when it is not positive definite.
// The 4×4 posterior information of a tracked object and the 6×6 pose
// information of the tactile application use it.
fn chol_ln_det(a: ptr<function, array<f32, 21>>, n: u32) -> f32 {
    var l: array<f32, 21>;
    var ln_det = 0.0;
    for (var r = 0u; r < n; r = r + 1u) {
        for (var c = 0u; c <= r; c = c + 1u) {
            var s = (*a)[packed(r, c)];
            for (var k = 0u; k < c; k = k + 1u) {
                s = s - l[packed(r, k)] * l[packed(c, k)];
            }
            if (r == c) {
                if (!(s > 0.0)) {
                    return LOWEST;
                }
                let d = sqrt(s);
                l[packed(r, r)] = d;
                ln_det = ln_det + 2.0 * log(d);
            } else {
                l[packed(r, c)] = s / l[packed(c, c)];
            }
        }
    }
    return ln_det;
}
