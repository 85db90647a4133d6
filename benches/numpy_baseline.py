"""A plain numpy exhaustive search of a scenario, vectorised over the last
sensor: the baseline the README compares the `cpu` backend with.

    python3 benches/numpy_baseline.py scenarios/paper_tracking.json

Same model as SPEC 1.1-1.5 (2 sensors); prints the best placement, its score
and the median time of 5 runs.
"""
import json, sys, time
import numpy as np

s = json.load(open(sys.argv[1]))
dt, a, q = s["dt"], s["motion"]["damping"], s["motion"]["velocity_noise"]
walls = s["walls"]
cfg = {"form": "paper", "lambda": 1.0, "d_floor": 1e-3, "association_noise": "innovation", **s.get("score", {})}
F = np.array([[1, 0, dt, 0], [0, 1, 0, dt], [0, 0, a, 0], [0, 0, 0, a]], float)
objs = []
for o in s["objects"]:
    x = F @ np.array(o["mean"]); P = F @ np.array(o["covariance"]) @ F.T + np.diag([0, 0, q * q, q * q])
    J = np.ones(4)
    for ax in range(2):
        lo, hi = walls[ax], walls[ax + 2]
        if x[ax] < lo or x[ax] > hi:
            x[ax] = 2 * lo - x[ax] if x[ax] < lo else 2 * hi - x[ax]; x[ax + 2] *= -1; J[ax + 2] = -1
    P = P * np.outer(J, J)
    objs.append((x, P, np.linalg.inv(P)))

def table(sen):
    K, pitch = s["candidates"]["max_pitches"], np.radians(s["candidates"]["pitch_deg"])
    k = np.array(np.meshgrid(*[np.arange(-K, K + 1)] * 3, indexing="ij")).reshape(3, -1).T
    q = np.array(sen["joints"]) + k * pitch
    lim = sen.get("joint_limits")
    if lim is not None:
        lim = np.array(lim); q = q[np.all((q >= lim[:, 0]) & (q <= lim[:, 1]), axis=1)]
    th = sen["base_heading"] + np.cumsum(q, axis=1)
    L = np.array(sen["links"])
    p = np.array(sen["base"]) + np.stack([(L * np.cos(th)).sum(1), (L * np.sin(th)).sum(1)], 1)
    t3 = th[:, 2]; ef = np.stack([np.cos(t3), np.sin(t3)], 1); el = np.stack([-np.sin(t3), np.cos(t3)], 1)
    cam = sen["camera"]; f = cam["focal_length"]
    A = np.zeros((len(q), len(objs), 4, 4)); hs = []; Ss = []; vis = []
    for i, (x, P, _) in enumerate(objs):
        d = x[:2] - p; eta = (d * ef).sum(1); xi = (d * el).sum(1)
        h = -f * xi / eta
        v = (eta > cam["min_depth"]) & (np.abs(h) <= cam["half_width"])
        g = -(f / eta ** 2)[:, None] * (eta[:, None] * el - xi[:, None] * ef)
        R = (cam["c1"] + cam["c2"] * h * h) ** 2
        H = np.zeros((len(q), 4)); H[:, :2] = g
        A[:, i] = np.where(v[:, None, None], H[:, :, None] * H[:, None, :] / R[:, None, None], 0)
        S = np.einsum("ka,ab,kb->k", H, P, H) + (R if cfg["association_noise"] == "innovation" else 0)
        hs.append(h); Ss.append(S); vis.append(v)
    hs, Ss, vis = map(np.array, (hs, Ss, vis))
    dmin = np.full(len(q), np.inf)  # min D over pairs visible to this camera (eq. 15-16)
    for a_ in range(len(objs)):
        for b in range(a_ + 1, len(objs)):
            D = (hs[a_] - hs[b]) ** 2 / (Ss[a_] + Ss[b])
            dmin = np.where(vis[a_] & vis[b], np.minimum(dmin, D), dmin)
    invd = np.where(np.isinf(dmin), 1 / cfg["d_floor"], 1 / np.maximum(dmin, cfg["d_floor"]))
    return A, invd

def search(tabs):
    (A0, d0), (A1, d1) = tabs
    lam, best = cfg["lambda"], (-np.inf, None)
    Lam = np.array([o[2] for o in objs])
    for c0 in range(len(A0)):
        J = Lam[None] + A0[c0][None] + A1                      # (K1, N, 4, 4)
        ln_det = np.linalg.slogdet(J)[1]                       # (K1, N)
        m = ln_det.min(1, keepdims=True)
        ln_e_all = (m - np.log(np.exp(m - ln_det).sum(1, keepdims=True)))[:, 0]
        ea = -(d0[c0] + d1) if len(objs) > 1 else 0 * d1
        sc = (np.exp(ln_e_all) if cfg["form"] == "paper" else ln_e_all) + lam * ea
        k = int(np.argmax(sc))
        if sc[k] > best[0]:
            best = (sc[k], (c0, k))
    return best

tabs = [table(sen) for sen in s["sensors"]]
times = []
for _ in range(5):
    t = time.perf_counter(); best = search(tabs); times.append(time.perf_counter() - t)
print(f"best {best[1]} score {best[0]:.6e} median {np.median(times):.3f} s")
