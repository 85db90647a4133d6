// Contact selection (paper eq. 60) on the device: the best k-subset
// (k ≤ 3) of candidate sites by ln det(J + Σ A_s), and the argmax reduced on
// the device: per workgroup by `subsets`, then over the workgroups by
// `reduce_partials`.
//
// Numerics. The host whitens every site by the base information
// J = L Lᵀ (f64): V_s = L⁻¹ U_s (6×4, A_s = U_s U_sᵀ), so that
// ln det(J + Σ A_s) = ln det J + ln det(I + Σ V_s V_sᵀ). The device never
// forms I + Σ V_s V_sᵀ: rounded to f32, a site whose whitened information
// reaches 10⁶ would bury the identity (the 1 in 1 + 10⁶ is below f32's
// spacing there) and its Cholesky could fail outright. Instead it starts
// from the factor I and applies each column v of each V_s as a rank-one
// update of the Cholesky factor by Givens rotations of [Lᵀ; vᵀ]
// (`chol_update`): orthogonal, so the rounding error is relative to the
// factor, whose diagonal only grows from 1. The information stays positive
// definite by construction and ln det = 2 Σ ln L_kk.
//
// Invocation g of a dispatch (g = offset + global index) handles outer item
// o = g / blocks and the block q = g % blocks of last sites c ∈ [q·block,
// (q+1)·block), so that its loop trips stay within the driver's loop budget
// (`LOOP_BUDGET` in src/backend/gpu/mod.rs; a loop that still ends early raises
// `status`, and the host reports an error):
//   k = 1: the site o (blocks = 1);
//   k = 2: the pairs (o, c), c > o;
//   k = 3: the pair (a, b) of colex rank o (o = b(b−1)/2 + a, a < b) and
//          the triples (a, b, c), c > b.
// A result is (score bits, a, b, c) with unused positions NONE; ties go to the
// lexicographically smallest subset.

struct SubsetParams {
    n: u32,       // free sites
    k: u32,       // subset size, 1..3
    outer: u32,   // items in all (outer items · blocks); partial count for reduce_partials
    offset: u32,  // first item of this dispatch
    block: u32,   // last sites per invocation
    blocks: u32,  // blocks per outer item
    _pad0: u32,
    _pad1: u32,
}

const SUB_WG: u32 = 64u;
const NONE: u32 = 0xffffffffu;

@group(0) @binding(0) var<uniform> S: SubsetParams;
// V_s of each free site, row-major 6×4 (24 floats; points leave column 3 zero).
@group(0) @binding(2) var<storage, read> site_factor: array<f32>;
@group(0) @binding(3) var<storage, read_write> partials: array<vec4<u32>>;
@group(0) @binding(4) var<storage, read_write> result: array<vec4<u32>>;
@group(0) @binding(5) var<storage, read_write> status: array<atomic<u32>>;

var<workgroup> sub_red: array<vec4<u32>, SUB_WG>;

// Whether result x beats result y.
fn subset_better(x: vec4<u32>, y: vec4<u32>) -> bool {
    let sx = bitcast<f32>(x.x);
    let sy = bitcast<f32>(y.x);
    if (sx != sy) {
        return sx > sy;
    }
    if (x.y != y.y) {
        return x.y < y.y;
    }
    if (x.z != y.z) {
        return x.z < y.z;
    }
    return x.w < y.w;
}

// L ← chol(L Lᵀ + V_s V_sᵀ) for the packed lower factor L (index
// r(r+1)/2 + c): for each column v of V_s, the Givens rotations that zero v
// against the rows of Lᵀ, L_kk' = hypot(L_kk, v_k).
fn chol_update(l: ptr<function, array<f32, 21>>, s: u32) {
    for (var col = 0u; col < 4u; col = col + 1u) {
        var v: array<f32, 6>;
        var nonzero = false;
        for (var r = 0u; r < 6u; r = r + 1u) {
            v[r] = site_factor[s * 24u + r * 4u + col];
            nonzero = nonzero || v[r] != 0.0;
        }
        // A point's fourth column is zero: its rotations would be identities.
        if (!nonzero) {
            continue;
        }
        for (var k = 0u; k < 6u; k = k + 1u) {
            let kk = k * (k + 1u) / 2u + k;
            let lkk = (*l)[kk];
            let h = length(vec2<f32>(lkk, v[k]));
            let cs = lkk / h;
            let sn = v[k] / h;
            (*l)[kk] = h;
            for (var i = k + 1u; i < 6u; i = i + 1u) {
                let ik = i * (i + 1u) / 2u + k;
                let li = (*l)[ik];
                (*l)[ik] = cs * li + sn * v[i];
                v[i] = cs * v[i] - sn * li;
            }
        }
    }
}

// ln det(L Lᵀ) = 2 Σ ln L_kk.
fn factor_ln_det(l: ptr<function, array<f32, 21>>) -> f32 {
    var s = 0.0;
    for (var k = 0u; k < 6u; k = k + 1u) {
        s = s + log((*l)[k * (k + 1u) / 2u + k]);
    }
    return 2.0 * s;
}

// Tree argmax of sub_red; every thread must call it.
fn reduce_workgroup(lid: u32) -> vec4<u32> {
    workgroupBarrier();
    for (var stride = SUB_WG / 2u; stride > 0u; stride = stride / 2u) {
        if (lid < stride && subset_better(sub_red[lid + stride], sub_red[lid])) {
            sub_red[lid] = sub_red[lid + stride];
        }
        workgroupBarrier();
    }
    return sub_red[0];
}

@compute @workgroup_size(64)
fn subsets(
    @builtin(local_invocation_id) lid3: vec3<u32>,
    @builtin(workgroup_id) wg: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
) {
    let lid = lid3.x;
    let group = wg.x + wg.y * nwg.x;
    let item = S.offset + group * SUB_WG + lid;
    let o = item / S.blocks;
    let q = item % S.blocks;
    var best = vec4<u32>(bitcast<u32>(LOWEST), NONE, NONE, NONE);
    if (item < S.outer) {
        // The factor of the whitened base information: I.
        var m: array<f32, 21>;
        for (var k = 0u; k < 6u; k = k + 1u) {
            m[k * (k + 1u) / 2u + k] = 1.0;
        }
        if (S.k == 1u) {
            chol_update(&m, o);
            best = vec4<u32>(bitcast<u32>(factor_ln_det(&m)), o, NONE, NONE);
        } else {
            var a = o;
            var b = NONE;
            var start = o + 1u;
            if (S.k == 3u) {
                // Colex pair rank: o = b(b−1)/2 + a.
                var bb = u32((1.0 + sqrt(1.0 + 8.0 * f32(o))) * 0.5);
                while (bb > 1u && bb * (bb - 1u) / 2u > o) {
                    bb = bb - 1u;
                }
                while ((bb + 1u) * bb / 2u <= o) {
                    bb = bb + 1u;
                }
                b = bb;
                a = o - bb * (bb - 1u) / 2u;
                chol_update(&m, b);
                start = b + 1u;
            }
            chol_update(&m, a);
            let end = min(S.n, (q + 1u) * S.block);
            var c = max(start, q * S.block);
            for (; c < end; c = c + 1u) {
                var t = m;
                chol_update(&t, c);
                let v = factor_ln_det(&t);
                var cand = vec4<u32>(bitcast<u32>(v), a, c, NONE);
                if (S.k == 3u) {
                    cand = vec4<u32>(bitcast<u32>(v), a, b, c);
                }
                if (subset_better(cand, best)) {
                    best = cand;
                }
            }
            if (c < end) {
                atomicOr(&status[0], 1u);
            }
        }
    }
    sub_red[lid] = best;
    let r = reduce_workgroup(lid);
    if (lid == 0u) {
        partials[group] = r;
    }
}

// One workgroup: the best of S.outer partial results into result[0].
@compute @workgroup_size(64)
fn reduce_partials(@builtin(local_invocation_id) lid3: vec3<u32>) {
    let lid = lid3.x;
    var best = vec4<u32>(bitcast<u32>(LOWEST), NONE, NONE, NONE);
    for (var i = lid; i < S.outer; i = i + SUB_WG) {
        if (subset_better(partials[i], best)) {
            best = partials[i];
        }
    }
    sub_red[lid] = best;
    let r = reduce_workgroup(lid);
    if (lid == 0u) {
        result[0] = r;
    }
}
