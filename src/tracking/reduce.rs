//! A placement table (SPEC 4) reduced to the core's whitened form, so that
//! every search, bound and backend of the tracking problem runs on it.
//!
//! With `P_i = L_i L_iᵀ` and `R = C Cᵀ`, an entry's information in the
//! prior's own units is `Lᵀ A L = Wᵀ W`, `W = √p C⁻¹ H L` (m × n), and
//! `det J_i = det P_i⁻¹ · det(I_n + Σ_j W_jᵀ W_j)`. Sylvester's identity
//! says only the subspace spanned by the rows of every `W` of object `i`
//! matters: with `Q_i` (n × k) an orthonormal basis of it,
//! `det(I_n + Σ Wᵀ W) = det(I_k + Σ (W Q)ᵀ (W Q))`. A table whose every
//! object has k ≤ 2 becomes the packed 2 × 2 `Vᵀ V` (`V = W Q_i`) the
//! core's cameras use (a camera of SPEC 1.2 is k = 2: its `H` touches the
//! position only; so is a planar radar on `[x, vx, y, vy]`). A sensor of
//! m > 1 components (range and bearing) gives each entry a `Vᵀ V` of rank
//! two, kept packed: the fast loops and the bound then keep the `det W`
//! term of `det(M + W) = det M + tr(adj(M) W) + det W`
//! ([`Problem::rank_two`], `ObjectEntry::w` is `None`); the GPU receives
//! each entry's two eigen-axes. A table with an object of k ≥ 3 (a camera
//! or radar in 3-D: 3; a planar radar with range rate on `[x, vx, y, vy]`:
//! 4; up to the state's n ≤ 6) is reduced whole to the packed `k × k`
//! `Vᵀ V` of the largest such k ([`SensorTable::wide`], [`Problem::wide`],
//! [`Problem::dims`]), scored by the 3 × 3 kernels (k = 3) or the order-k
//! ones. Nothing is refused for its dimensions: `k = n` keeps everything.
//!
//! `Q_i` is the leading eigenvectors of `Σ Wᵀ W`. The problem's k is the
//! smallest with which every entry's residual `W − W Q Qᵀ` vanishes to
//! rounding (squared norm at most [`RESIDUAL`] `· max(1, |W|²)`, where f64
//! leaves about `ε² |W|²`), so nothing of the table is dropped beyond its
//! last bits.

use crate::error::{Error, Result};
use crate::model::motion::Predicted;
use crate::placement::Tables;
use crate::placement::tables::wrap_angle;
use crate::scenario::Candidate;
#[cfg(doc)]
use crate::tracking::problem::Problem;
use crate::tracking::stage1::{ObjectEntry, SensorTable};
use nalgebra::{DMatrix, DVector, Matrix4};

/// The largest relative squared residual of an entry outside its object's
/// leading whitened dimensions that counts as rounding (about 10⁶ ε²).
pub const RESIDUAL: f64 = 1e-24;

/// The largest `|ln det P_i⁻¹|` of a table's object: the reduced prior
/// carries `e^{ln det P⁻¹ / 2}` as a number.
pub const MAX_LN_DET: f64 = 1000.0;

/// `√p C⁻¹ H L` of one entry (m × n).
fn whitened(jacobian: &[f64], noise: &[f64], weight: f64, l: &DMatrix<f64>, m: usize, n: usize) -> DMatrix<f64> {
    let h = DMatrix::from_row_slice(m, n, jacobian);
    let c = DMatrix::from_row_slice(m, m, noise).cholesky().expect("a table's R is checked").unpack();
    let w = c.solve_lower_triangular(&(h * l)).expect("a Cholesky factor is invertible");
    w * weight.sqrt()
}

/// The objects (in the reduced coordinates: the prior's position block is
/// `I₂`, its `ln det P⁻¹` kept) and every sensor's table.
pub fn reduce(t: &Tables) -> Result<(Vec<Predicted>, Vec<SensorTable>)> {
    let (n, big) = (t.n(), t.n_objects());
    let mut chol = Vec::with_capacity(big);
    let mut objects: Vec<Predicted> = Vec::with_capacity(big);
    for i in 0..big {
        let p = DMatrix::from_row_slice(n, n, t.covariance(i));
        let l = p.cholesky().expect("a table's priors are checked").unpack();
        let ln_det_info = -(0..n).map(|k| 2.0 * l[(k, k)].ln()).sum::<f64>();
        if !(ln_det_info.abs() <= MAX_LN_DET) {
            return Err(Error::invalid(
                format!("objects[{i}].covariance"),
                format!("ln det P⁻¹ = {ln_det_info:.1}, beyond the ±{MAX_LN_DET} a table's prior may have"),
            ));
        }
        // diag(1, 1, c, c) with c² = det P⁻¹: the 4×4 path's prior, whose
        // position block is the whitened I₂.
        let c = (ln_det_info / 2.0).exp();
        let info = Matrix4::from_diagonal(&nalgebra::Vector4::new(1.0, 1.0, c, c));
        let cov = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0 / c, 0.0], [0.0, 0.0, 0.0, 1.0 / c]];
        objects.push(Predicted { mean: [0.0; 4], cov, info, ln_det_info });
        chol.push(l);
    }
    // Every entry's W (kept for the reduction below), and each object's
    // basis Q_i (n × k) from Σ Wᵀ W over every entry.
    let mut gram = vec![DMatrix::<f64>::zeros(n, n); big];
    let mut white: Vec<Vec<Option<DMatrix<f64>>>> = Vec::with_capacity(t.n_sensors());
    for j in 0..t.n_sensors() {
        let s = t.sensor(j);
        let mut of_sensor = Vec::with_capacity(s.candidates * big);
        for c in 0..s.candidates {
            for (i, g) in gram.iter_mut().enumerate() {
                let e = t.entry(j, c, i);
                let w = (e.weight > 0.0).then(|| whitened(e.jacobian, e.noise, e.weight, &chol[i], s.m, n));
                if let Some(w) = &w {
                    *g += w.transpose() * w;
                }
                of_sensor.push(w);
            }
        }
        white.push(of_sensor);
    }
    // Each object's eigenvectors of Σ Wᵀ W, largest eigenvalue first (n < 2:
    // the missing direction is a zero column).
    let columns = n.max(2);
    let eigen: Vec<DMatrix<f64>> = gram
        .into_iter()
        .map(|g| {
            let eig = nalgebra::SymmetricEigen::new(g);
            let mut order: Vec<usize> = (0..n).collect();
            order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
            DMatrix::from_fn(n, columns, |r, k| order.get(k).map_or(0.0, |&o| eig.eigenvectors[(r, o)]))
        })
        .collect();
    // The problem's k: the fewest leading directions of every object that
    // hold every entry (2 for the 2 × 2 kernels, else 3 to n). What lies in
    // k directions lies in k + 1, and n directions hold everything (up to
    // the rounding of the eigenvectors, which `RESIDUAL` allows).
    let dims = (2..columns).find(|&k| holds(&white, &eigen, k)).unwrap_or(columns);
    let basis: Vec<DMatrix<f64>> = eigen.iter().map(|q| q.columns(0, dims).into_owned()).collect();
    if dims >= 3 {
        // The 4×4 path's prior of an object of k ≥ 3 dimensions: I₄, the
        // whitened identity on its k dimensions (its `ln det P⁻¹` kept as
        // a number, which the order-k paths add: `e^{ln det P⁻¹}` itself
        // may overflow).
        for o in &mut objects {
            o.info = Matrix4::identity();
            o.cov = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]];
        }
    }
    let cfg = t.score().config(1);
    let mut sensors = Vec::with_capacity(t.n_sensors());
    for j in 0..t.n_sensors() {
        let s = t.sensor(j);
        let m = s.m;
        let mut entries = vec![ObjectEntry::default(); s.candidates * big];
        let per = crate::model::packed::packed_len(dims);
        let mut wide = if dims >= 3 { vec![0.0; s.candidates * big * per] } else { Vec::new() };
        let mut d_min = Vec::with_capacity(s.candidates);
        for c in 0..s.candidates {
            for i in 0..big {
                let out = &mut entries[c * big + i];
                out.w = Some([0.0; 2]);
                let Some(w) = white[j][c * big + i].take() else { continue };
                // Vᵀ V packed (V = W Q), each sum over the m rows in order.
                let v = &w * &basis[i];
                let dot = |a: usize, b: usize| v.column(a).dot(&v.column(b));
                if dims >= 3 {
                    // Row by row, the lower triangle: (0,0), (1,0), (1,1), (2,0), …
                    let at = &mut wide[(c * big + i) * per..(c * big + i + 1) * per];
                    for r in 0..dims {
                        for q in 0..=r {
                            at[crate::model::packed::packed_index(r, q)] = dot(r, q);
                        }
                    }
                    continue;
                }
                let packed = [dot(0, 0), dot(0, 1), dot(1, 1)];
                out.white = packed;
                out.info = packed;
                out.w = (m == 1).then(|| [v[(0, 0)], v[(0, 1)]]);
            }
            d_min.push(min_distance(t, j, c));
        }
        let candidates = vec![Candidate { steps: [0; 3], joints: [0.0; 3] }; s.candidates];
        sensors.push(SensorTable::assemble(candidates, entries, (wide, dims), d_min, s.search.clone(), big, &cfg));
    }
    Ok((objects, sensors))
}

/// Whether every entry of `white` lies in its object's `k` leading
/// directions (`eigen`'s first `k` columns) up to rounding ([`RESIDUAL`]).
fn holds(white: &[Vec<Option<DMatrix<f64>>>], eigen: &[DMatrix<f64>], k: usize) -> bool {
    let big = eigen.len().max(1);
    white.iter().flatten().enumerate().all(|(q, w)| {
        let Some(w) = w else { return true };
        let basis = eigen[q % big].columns(0, k);
        let residual = (w - (w * basis) * basis.transpose()).norm_squared();
        residual <= RESIDUAL * w.norm_squared().max(1.0)
    })
}

/// `D_j(c)` of SPEC 4.2 without the floor: the smallest `Δᵀ (S_a + S_b)⁻¹ Δ`
/// over pairs of objects visible to sensor `j` at `c`, `+∞` with fewer
/// than two (SPEC 1.7).
fn min_distance(t: &Tables, j: usize, c: usize) -> f64 {
    let (n, m) = (t.n(), t.sensor(j).m);
    let innovation = t.score().association_noise == crate::scenario::AssociationNoise::Innovation;
    let seen: Vec<(usize, DMatrix<f64>)> = (0..t.n_objects())
        .filter(|&i| t.entry(j, c, i).visible)
        .map(|i| {
            let e = t.entry(j, c, i);
            let h = DMatrix::from_row_slice(m, n, e.jacobian);
            let p = DMatrix::from_row_slice(n, n, t.covariance(i));
            let mut s = &h * p * h.transpose();
            if innovation {
                s += DMatrix::from_row_slice(m, m, e.noise);
            }
            (i, s)
        })
        .collect();
    let mut d = f64::INFINITY;
    for (k, (a, sa)) in seen.iter().enumerate() {
        for (b, sb) in &seen[k + 1..] {
            let (ha, hb) = (t.entry(j, c, *a).h, t.entry(j, c, *b).h);
            let delta =
                DVector::from_fn(
                    m,
                    |q, _| if t.sensor(j).angular[q] { wrap_angle(ha[q] - hb[q]) } else { ha[q] - hb[q] },
                );
            // Singular S_a + S_b ("prediction", rank-deficient H): separable.
            if let Some(chol) = (sa + sb).cholesky() {
                d = d.min(delta.dot(&chol.solve(&delta)));
            }
        }
    }
    d
}
