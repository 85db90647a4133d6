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
    detection: u32,       // 0: certain; 1: SPEC 1.8, w scaled by √p; 2: bearing form
    _pad1: u32,
    _pad2: u32,
}

// A sensor's arm and camera (SPEC 1.2); the host twin is
// `backend::gpu::layout::SensorRecord`, and likewise for the others.
struct SensorRecord {
    base_x: f32,
    base_y: f32,
    heading: f32,
    l1: f32,
    l2: f32,
    l3: f32,
    focal_length: f32,
    c1: f32,
    c2: f32,
    half_width: f32,
    min_depth: f32,
    _pad: f32,
}

// An object's predicted position; L = chol(P_pp): l00, l10, l11; P_pp itself.
struct ObjectRecord {
    x: f32,
    y: f32,
    l00: f32,
    l10: f32,
    l11: f32,
    p00: f32,
    p01: f32,
    p11: f32,
}

// A candidate: joint angles and its sensor.
struct CandidateRecord {
    q1: f32,
    q2: f32,
    q3: f32,
    sensor: u32,
}

@group(0) @binding(0) var<uniform> P: Stage1Params;
@group(0) @binding(1) var<storage, read> sensors: array<SensorRecord>;
@group(0) @binding(2) var<storage, read> objects: array<ObjectRecord>;
@group(0) @binding(3) var<storage, read> cands: array<CandidateRecord>;
// Per object pair a < b (row-major): o_b − o_a, computed in f64 on the host.
@group(0) @binding(4) var<storage, read> pair_delta: array<vec2<f32>>;
@group(0) @binding(5) var<storage, read_write> wtab: array<vec2<f32>>;
@group(0) @binding(6) var<storage, read_write> invd: array<f32>;

// Φ(x), the standard normal CDF, from the Chebyshev fit of erfc in
// Numerical Recipes (§6.2, `erfcc`): relative error below 1.2e-7 for every
// z ≥ 0, so the tail Φ(−|x|) = erfc(|x|/√2)/2 keeps f32's relative accuracy
// (Abramowitz & Stegun 7.1.26, used before, has an absolute error of 1.5e-7:
// 7e-4 relative at 4.2σ and 3 % at 11σ, where SPEC 1.8's p of an object far
// out of view still weighs large information). The host uses libm's erfc.
fn normal_cdf(x: f32) -> f32 {
    let z = abs(x) * 0.70710678;
    let t = 1.0 / (1.0 + 0.5 * z);
    let poly = -1.26551223 + t * (1.00002368 + t * (0.37409196 + t * (0.09678418 + t * (-0.18628806
        + t * (0.27886807 + t * (-1.13520398 + t * (1.48851587 + t * (-0.82215223 + t * 0.17087277))))))));
    let tail = 0.5 * t * exp(poly - z * z);
    return select(tail, 1.0 - tail, x >= 0.0);
}

@compute @workgroup_size(64)
fn stage1(@builtin(global_invocation_id) gid: vec3<u32>) {
    let g = gid.x + gid.y * P.row;
    if (g >= P.n_candidates) {
        return;
    }
    let cand = cands[g];
    let sensor = sensors[cand.sensor];
    // Forward kinematics (SPEC 1.2).
    var theta = sensor.heading;
    var p = vec2<f32>(sensor.base_x, sensor.base_y);
    theta = theta + cand.q1;
    var sc = sincos(theta);
    p = p + sensor.l1 * vec2<f32>(sc.y, sc.x);
    theta = theta + cand.q2;
    sc = sincos(theta);
    p = p + sensor.l2 * vec2<f32>(sc.y, sc.x);
    theta = theta + cand.q3;
    sc = sincos(theta);
    p = p + sensor.l3 * vec2<f32>(sc.y, sc.x);
    let e_f = vec2<f32>(sc.y, sc.x);
    let e_l = vec2<f32>(-sc.x, sc.y);
    let f = sensor.focal_length;
    let c1 = sensor.c1;
    let c2 = sensor.c2;
    let half_width = sensor.half_width;
    let min_depth = sensor.min_depth;

    var vis: array<bool, N_MAX>;
    var eta: array<f32, N_MAX>;
    var dvec: array<vec2<f32>, N_MAX>;
    var var_s: array<f32, N_MAX>;
    let n = P.n_objects;
    for (var i = 0u; i < n; i = i + 1u) {
        let ob = objects[i];
        let d = vec2<f32>(ob.x, ob.y) - p;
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
            w = vec2<f32>(ob.l00 * grad.x + ob.l10 * grad.y, ob.l11 * grad.y) / sigma;
            // H P Hᵀ = |Lᵀ ∂h/∂o|² = σ² |w|², free of the cancellation of the expanded form.
            var_s[i] = sigma * sigma * (dot(w, w) + select(0.0, 1.0, P.innovation == 1u));
        }
        if (P.detection == 2u) {
            // The bearing form (model::camera::expected_bearing): p from the
            // bearing α = atan2(ξ, η), H and R at the clamped bearing.
            w = vec2<f32>(0.0, 0.0);
            if (depth > min_depth) {
                let r2 = depth * depth + xi * xi;
                let ga = (depth * e_l - xi * e_f) / r2;
                let lga = vec2<f32>(ob.l00 * ga.x + ob.l10 * ga.y, ob.l11 * ga.y);
                let sigma_a = length(lga);
                let sigma_eta = sqrt(ob.p00 * e_f.x * e_f.x + 2.0 * ob.p01 * e_f.x * e_f.y + ob.p11 * e_f.y * e_f.y);
                let alpha = atan2(xi, depth);
                let a_w = atan(half_width / f);
                let a = (-a_w - alpha) / sigma_a;
                let b = (a_w - alpha) / sigma_a;
                let in_image = select(normal_cdf(b) - normal_cdf(a), normal_cdf(-a) - normal_cdf(-b), a > 0.0);
                let p = clamp(in_image * normal_cdf((depth - min_depth) / sigma_eta), 0.0, 1.0);
                let a_c = clamp(alpha, -a_w, a_w);
                let c = cos(a_c);
                let h_c = -f * tan(a_c);
                // w = Lᵀ ∂h/∂o / σ · √p with ∂h/∂o = −f sec²α_c ∇α.
                w = lga * (-f / (c * c)) * (sqrt(p) / (c1 + c2 * h_c * h_c));
            }
        }
        if (P.detection == 1u) {
            // SPEC 1.8: at the mean whenever η > min_depth (the host's
            // model::camera::expected says why not η > 0), R at the clamped h,
            // and the information scaled by p (so w by √p).
            w = vec2<f32>(0.0, 0.0);
            if (depth > min_depth) {
                let grad = (-f / (depth * depth)) * (depth * e_l - xi * e_f);
                let lg = vec2<f32>(ob.l00 * grad.x + ob.l10 * grad.y, ob.l11 * grad.y);
                let sigma_h = length(lg);
                let sigma_eta = sqrt(ob.p00 * e_f.x * e_f.x + 2.0 * ob.p01 * e_f.x * e_f.y + ob.p11 * e_f.y * e_f.y);
                // Φ(b) − Φ(a), from the two upper tails when a > 0 (no cancellation).
                let a = (-half_width - h) / sigma_h;
                let b = (half_width - h) / sigma_h;
                let in_image = select(normal_cdf(b) - normal_cdf(a), normal_cdf(-a) - normal_cdf(-b), a > 0.0);
                let p = clamp(in_image * normal_cdf((depth - min_depth) / sigma_eta), 0.0, 1.0);
                let hc = clamp(h, -half_width, half_width);
                w = lg * (sqrt(p) / (c1 + c2 * hc * hc));
            }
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
