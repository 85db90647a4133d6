// Stage 1: one invocation per (sensor, candidate). Forward kinematics, the
// camera frame, visibility, the predicted measurement h, the Jacobian, the
// noise (SPEC 1.2, eq. 34), the whitened information w = Lᵀ ∂h/∂o / σ of
// eq. 22 (src/problem.rs) and 1/D_j of eq. 15–16.

struct Stage1Params {
    n_objects: u32,
    n_candidates: u32,
    innovation: u32,      // 1: S = H P Hᵀ + R, 0: S = H P Hᵀ
    row: u32,             // invocations per row of the 2-D grid
    d_floor: f32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<uniform> P: Stage1Params;
// Per sensor, 12 floats: base x, y, heading, l1, l2, l3, f, c1, c2, half_width, min_depth, 0.
@group(0) @binding(1) var<storage, read> sensors: array<f32>;
// Per object, 8 floats: o x, y; L = chol(P_pp): l00, l10, l11; then 3 unused.
@group(0) @binding(2) var<storage, read> objects: array<f32>;
// Per candidate: joint angles q1, q2, q3 and the sensor index (bit pattern).
@group(0) @binding(3) var<storage, read> cands: array<vec4<f32>>;
// Per object pair a < b (row-major): o_b − o_a, computed in f64 on the host.
@group(0) @binding(4) var<storage, read> pair_delta: array<vec2<f32>>;
@group(0) @binding(5) var<storage, read_write> wtab: array<vec2<f32>>;
@group(0) @binding(6) var<storage, read_write> invd: array<f32>;

@compute @workgroup_size(64)
fn stage1(@builtin(global_invocation_id) gid: vec3<u32>) {
    let g = gid.x + gid.y * P.row;
    if (g >= P.n_candidates) {
        return;
    }
    let cand = cands[g];
    let s = bitcast<u32>(cand.w) * 12u;
    // Forward kinematics (SPEC 1.2).
    var theta = sensors[s + 2u];
    var p = vec2<f32>(sensors[s], sensors[s + 1u]);
    theta = theta + cand.x;
    var sc = sincos(theta);
    p = p + sensors[s + 3u] * vec2<f32>(sc.y, sc.x);
    theta = theta + cand.y;
    sc = sincos(theta);
    p = p + sensors[s + 4u] * vec2<f32>(sc.y, sc.x);
    theta = theta + cand.z;
    sc = sincos(theta);
    p = p + sensors[s + 5u] * vec2<f32>(sc.y, sc.x);
    let e_f = vec2<f32>(sc.y, sc.x);
    let e_l = vec2<f32>(-sc.x, sc.y);
    let f = sensors[s + 6u];
    let c1 = sensors[s + 7u];
    let c2 = sensors[s + 8u];
    let half_width = sensors[s + 9u];
    let min_depth = sensors[s + 10u];

    var vis: array<bool, N_MAX>;
    var eta: array<f32, N_MAX>;
    var dvec: array<vec2<f32>, N_MAX>;
    var var_s: array<f32, N_MAX>;
    let n = P.n_objects;
    for (var i = 0u; i < n; i = i + 1u) {
        let ob = i * 8u;
        let d = vec2<f32>(objects[ob], objects[ob + 1u]) - p;
        let depth = dot(d, e_f);
        let xi = dot(d, e_l);
        let h = -f * xi / depth;
        let visible = depth > min_depth && abs(h) <= half_width;
        vis[i] = visible;
        eta[i] = depth;
        dvec[i] = d;
        var w = vec2<f32>(0.0, 0.0);
        if (visible) {
            let grad = (-f / (depth * depth)) * (depth * e_l - xi * e_f);
            let sigma = c1 + c2 * h * h;
            w = vec2<f32>(objects[ob + 2u] * grad.x + objects[ob + 3u] * grad.y, objects[ob + 4u] * grad.y) / sigma;
            // H P Hᵀ = |Lᵀ ∂h/∂o|² = σ² |w|², free of the cancellation of the expanded form.
            var_s[i] = sigma * sigma * (dot(w, w) + select(0.0, 1.0, P.innovation == 1u));
        }
        wtab[g * n + i] = w;
    }
    // D_j: the smallest pair distance among visible objects (eq. 15–16), with
    // h_a − h_b = f ((o_a − p) × (o_b − o_a)) / (η_a η_b) to avoid cancellation.
    var found = false;
    var dmin = 3.4028235e38;
    var q = 0u;
    for (var a = 0u; a < n; a = a + 1u) {
        for (var b = a + 1u; b < n; b = b + 1u) {
            if (vis[a] && vis[b]) {
                let dh = f * cross2(dvec[a], pair_delta[q]) / (eta[a] * eta[b]);
                dmin = min(dmin, dh * dh / (var_s[a] + var_s[b]));
                found = true;
            }
            q = q + 1u;
        }
    }
    invd[g] = select(1.0 / P.d_floor, 1.0 / max(dmin, P.d_floor), found);
}
