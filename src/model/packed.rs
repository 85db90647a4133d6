//! The packed kernels of the cpu backend's hot loops: a symmetric 4×4 in
//! packed lower-triangular storage (10 numbers), its unrolled Cholesky and
//! log-determinant, and the 2×2 factor of a position block.
//!
//! Why not nalgebra here, as on the rest of the host side: these run once
//! per placement and object, up to 10⁹ times a second, inside loops the
//! compiler vectorises across candidates. Packed storage is 10 numbers
//! instead of 16, the loops are fully unrolled with no bounds or dimension
//! checks, and a non-positive or NaN pivot returns `None` instead of a
//! factor. faer is the reference linear algebra (see
//! [`crate::backend::reference`]); the tests check this code against it.

/// Index of element `(r, c)`, `r ≥ c`, in packed lower-triangular storage.
#[inline(always)]
pub const fn packed_index(r: usize, c: usize) -> usize {
    r * (r + 1) / 2 + c
}

/// A symmetric 4×4 matrix in packed lower-triangular storage
/// (`[a00, a10, a11, a20, a21, a22, a30, a31, a32, a33]`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Sym4(pub [f64; 10]);

impl Sym4 {
    /// The zero matrix.
    pub const ZERO: Sym4 = Sym4([0.0; 10]);

    /// Packs the lower triangle of a matrix.
    pub fn from_matrix(m: &nalgebra::Matrix4<f64>) -> Sym4 {
        let mut p = [0.0; 10];
        for r in 0..4 {
            for c in 0..=r {
                p[packed_index(r, c)] = m[(r, c)];
            }
        }
        Sym4(p)
    }

    /// Packs the lower triangle of a row-major matrix.
    pub fn from_rows(m: &[[f64; 4]; 4]) -> Sym4 {
        let mut p = [0.0; 10];
        for r in 0..4 {
            for c in 0..=r {
                p[packed_index(r, c)] = m[r][c];
            }
        }
        Sym4(p)
    }

    /// The full row-major matrix.
    pub fn to_rows(&self) -> [[f64; 4]; 4] {
        let mut m = [[0.0; 4]; 4];
        for r in 0..4 {
            for c in 0..=r {
                m[r][c] = self.0[packed_index(r, c)];
                m[c][r] = self.0[packed_index(r, c)];
            }
        }
        m
    }

    /// Element `(r, c)`.
    #[inline(always)]
    pub fn get(&self, r: usize, c: usize) -> f64 {
        if r >= c { self.0[packed_index(r, c)] } else { self.0[packed_index(c, r)] }
    }

    /// `self + s·v vᵀ` (a rank-one update).
    #[inline(always)]
    pub fn add_outer(&self, v: &[f64; 4], s: f64) -> Sym4 {
        let mut p = self.0;
        for r in 0..4 {
            for c in 0..=r {
                p[packed_index(r, c)] += s * v[r] * v[c];
            }
        }
        Sym4(p)
    }

    /// Element-wise sum.
    #[inline(always)]
    pub fn add(&self, o: &Sym4) -> Sym4 {
        let mut p = self.0;
        for (a, b) in p.iter_mut().zip(o.0.iter()) {
            *a += b;
        }
        Sym4(p)
    }

    /// Cholesky factor `L` (packed lower, `self = L Lᵀ`), or `None` when the
    /// matrix is not positive definite (or holds a non-finite value).
    #[inline(always)]
    pub fn cholesky(&self) -> Option<[f64; 10]> {
        let mut l = [0.0; 21];
        cholesky_packed(&self.0, &mut l)?;
        Some(std::array::from_fn(|q| l[q]))
    }

    /// `ln det` through the Cholesky factor, `2 Σ ln L_kk` (SPEC 1.4).
    #[inline(always)]
    pub fn ln_det(&self) -> Option<f64> {
        let l = self.cholesky()?;
        Some(2.0 * (l[0] * l[2] * l[5] * l[9]).ln())
    }

    /// `vᵀ self v`.
    #[inline(always)]
    pub fn quad(&self, v: &[f64; 4]) -> f64 {
        let mut s = 0.0;
        for r in 0..4 {
            for c in 0..4 {
                s += v[r] * self.get(r, c) * v[c];
            }
        }
        s
    }
}

/// Lower Cholesky factor `[l00, l10, l11]` of the 2×2 SPD matrix `[[a, b], [b, c]]`.
#[inline(always)]
pub fn cholesky2(a: f64, b: f64, c: f64) -> Option<[f64; 3]> {
    if !(a > 0.0) {
        return None;
    }
    let l00 = a.sqrt();
    let l10 = b / l00;
    let d = c - l10 * l10;
    if !(d > 0.0) || !d.is_finite() {
        return None;
    }
    Some([l00, l10, d.sqrt()])
}

/// The eigen-axes `u = √λ₁ e₁`, `v = √λ₂ e₂` of a packed 2×2 positive
/// semidefinite `W = [w₀₀, w₀₁, w₁₁]` (`λ₁ ≥ λ₂ ≥ 0`), so that
/// `W = u uᵀ + v vᵀ` to rounding and `det W = (u × v)²`: a rank-two entry of
/// a placement table (SPEC 4, m > 1) as two rank-one terms, for the
/// Cauchy–Binet forms of the bound and the GPU. `v = 0` when `W` has rank
/// one (to rounding).
pub fn eigen_axes(w: &[f64; 3]) -> ([f64; 2], [f64; 2]) {
    let (a, b, c) = (w[0], w[1], w[2]);
    let mean = 0.5 * (a + c);
    let r = (0.5 * (a - c)).hypot(b);
    let (l1, l2) = (mean + r, (mean - r).max(0.0));
    // The major eigenvector, from the row of `W − λ₂ I` that keeps its length.
    let e = if a >= c { [l1 - c, b] } else { [b, l1 - a] };
    let len = e[0].hypot(e[1]);
    if !(len > 0.0) {
        // W = λ I (or 0): any orthonormal pair.
        return ([l1.sqrt(), 0.0], [0.0, l2.sqrt()]);
    }
    let (x, y) = (e[0] / len, e[1] / len);
    let (s1, s2) = (l1.sqrt(), l2.sqrt());
    ([s1 * x, s1 * y], [-s2 * y, s2 * x])
}

/// A symmetric 3×3 in packed lower-triangular storage, row-major:
/// `[m₀₀, m₁₀, m₁₁, m₂₀, m₂₁, m₂₂]` (the order of [`Sym4`]'s first six, so
/// that its leading 2×2 is the packed 2×2 of the rest of the crate). The
/// whitened information of an object whose table entries span three
/// dimensions (SPEC 4, a camera in 3-D).
pub type Packed3 = [f64; 6];

/// A reduced table's packed entry of order 3 as a [`Packed3`] (its
/// [`packed_len`]`(3)` values).
#[inline(always)]
pub fn as_packed3(m: &[f64]) -> &Packed3 {
    m.try_into().expect("a packed 3 × 3 has six values")
}

/// `det M` of a packed 3×3 (cofactor expansion along the first row).
#[inline(always)]
pub fn det3(m: &Packed3) -> f64 {
    let [a, b, c, d, e, f] = *m;
    a * (c * f - e * e) - b * (b * f - e * d) + d * (b * e - c * d)
}

/// `det M` of a packed symmetric positive definite 3×3 as the product of
/// its `L D Lᵀ` pivots ([`det_spd`] of order 3). Backward stable (as
/// Cholesky is), so its relative error is a few `ε κ(M)`, where [`det3`]'s
/// cofactors lose `ε κ(M)²` to cancellation (for `M = I + λ u uᵀ` the 2 × 2
/// minors cancel `λ²` down to `λ`): the arithmetic that decides a 3-D
/// table's scores.
#[inline(always)]
pub fn det3_spd(m: &Packed3) -> f64 {
    det_spd(m)
}

/// Values of a packed symmetric `k × k`: `k (k + 1) / 2`.
#[inline(always)]
pub const fn packed_len(k: usize) -> usize {
    k * (k + 1) / 2
}

/// The order `k` of a packed symmetric matrix of `len` values (the `k`
/// with [`packed_len`]`(k) = len`, `len` ≤ 21; 0 for any other length).
#[inline(always)]
pub const fn order_of(len: usize) -> usize {
    match len {
        1 => 1,
        3 => 2,
        6 => 3,
        10 => 4,
        15 => 5,
        21 => 6,
        _ => 0,
    }
}

/// `det M` of a packed symmetric positive definite `k × k` (`k` ≤ 6,
/// [`order_of`] its length) as the product of its `L D Lᵀ` pivots, row by
/// row: `u_rc = m_rc − Σ_{q<c} l_rq u_cq`, `l_rc = u_rc / d_c`,
/// `d_r = m_rr − Σ_{q<r} l_rq u_rq`. Without pivoting, which a positive
/// definite matrix does not need: the factorisation is Cholesky's with
/// `D` the squares of its diagonal, backward stable, so the determinant's
/// relative error is about `k² ε κ(M)` where cofactor expansions lose
/// `ε κ(M)²` and more. For `M = I + W`, `W ⪰ 0`, every pivot is at least 1
/// (a Schur complement of a matrix ⪰ I) and `κ(M) ≤ 1 + tr W`. Written
/// once for every order: inlined on a fixed-size array, `k` is a constant
/// and the loops unroll. Order 3 is [`det3_spd`], the same operations in
/// the same order.
#[inline(always)]
pub fn det_spd(m: &[f64]) -> f64 {
    let k = order_of(m.len());
    let (mut l, mut u, mut d) = ([0.0; 21], [0.0; 21], [0.0; 6]);
    let mut det = 1.0;
    for r in 0..k {
        for c in 0..r {
            let mut s = m[packed_index(r, c)];
            for q in 0..c {
                s -= l[packed_index(r, q)] * u[packed_index(c, q)];
            }
            u[packed_index(r, c)] = s;
            l[packed_index(r, c)] = s / d[c];
        }
        let mut s = m[packed_index(r, r)];
        for q in 0..r {
            s -= l[packed_index(r, q)] * u[packed_index(r, q)];
        }
        d[r] = s;
        det *= s;
    }
    det
}

/// `det(I + W)` of a packed positive semidefinite `k × k` `W` ([`det_spd`]).
#[inline(always)]
pub fn det_spd_plus_identity(w: &[f64]) -> f64 {
    let mut m = [0.0; 21];
    let m = &mut m[..w.len()];
    m.copy_from_slice(w);
    for r in 0..order_of(w.len()) {
        m[packed_index(r, r)] += 1.0;
    }
    det_spd(m)
}

/// `tr M` of a packed symmetric `k × k`.
#[inline(always)]
pub fn trace_packed(m: &[f64]) -> f64 {
    (0..order_of(m.len())).map(|r| m[packed_index(r, r)]).sum()
}

/// `ln det M` of a packed symmetric `k × k` (`k` ≤ 6) through its Cholesky
/// factor, `2 Σ ln L_rr`; `None` when it is not positive definite (or
/// holds a non-finite value). The order-`k` counterpart of
/// [`Sym4::ln_det`], for the factor kernel of a table reduced to `k`
/// dimensions.
#[inline(always)]
pub fn ln_det_cholesky(a: &[f64]) -> Option<f64> {
    let mut l = [0.0; 21];
    cholesky_packed(a, &mut l)?;
    // (A sum of logarithms: the product of six pivots of I + W may leave
    // f64 where its logarithm does not.)
    Some((0..order_of(a.len())).map(|r| 2.0 * l[packed_index(r, r)].ln()).sum())
}

/// The Cholesky factor `L` of a packed symmetric `k × k` (`k` ≤ 6, `a =
/// L Lᵀ`) into `l`'s first `k (k + 1) / 2` values; `None` when it is not
/// positive definite (or holds a non-finite value). Unrolled where `a` is
/// a fixed-size array and this is inlined.
#[inline(always)]
pub fn cholesky_packed(a: &[f64], l: &mut [f64; 21]) -> Option<()> {
    for r in 0..order_of(a.len()) {
        for c in 0..=r {
            let mut s = a[packed_index(r, c)];
            for q in 0..c {
                s -= l[packed_index(r, q)] * l[packed_index(c, q)];
            }
            if r == c {
                // `!(s > 0)` also rejects NaN.
                if !(s > 0.0) || !s.is_finite() {
                    return None;
                }
                l[packed_index(r, r)] = s.sqrt();
            } else {
                l[packed_index(r, c)] = s / l[packed_index(c, c)];
            }
        }
    }
    Some(())
}

/// `L⁻¹` (packed lower triangular, order `k` ≤ 6) of a packed lower
/// triangular factor `l` with a non-zero diagonal, by forward substitution
/// column by column: row `r` of the result is the `u_r` with
/// `u_rᵀ A u_r = (L⁻¹ A L⁻ᵀ)_rr` for any `A`.
#[inline(always)]
pub fn lower_inverse(l: &[f64; 21], k: usize) -> [f64; 21] {
    let mut inv = [0.0; 21];
    for c in 0..k {
        inv[packed_index(c, c)] = 1.0 / l[packed_index(c, c)];
        for r in c + 1..k {
            let mut s = 0.0;
            for q in c..r {
                s -= l[packed_index(r, q)] * inv[packed_index(q, c)];
            }
            inv[packed_index(r, c)] = s / l[packed_index(r, r)];
        }
    }
    inv
}

/// `det(I + W)` of a packed positive semidefinite 3×3 `W` ([`det3_spd`]).
#[inline(always)]
pub fn det3_plus_identity(w: &Packed3) -> f64 {
    det_spd_plus_identity(w)
}

/// The adjugate (transposed cofactors, symmetric here) of a packed 3×3:
/// `adj M = det M · M⁻¹` where `M` is invertible.
#[inline(always)]
pub fn adj3(m: &Packed3) -> Packed3 {
    let [a, b, c, d, e, f] = *m;
    [c * f - e * e, d * e - b * f, a * f - d * d, b * e - c * d, b * d - a * e, a * c - b * b]
}

/// `⟨A, B⟩ = tr(A B)` of two packed symmetric 3×3 (off-diagonal terms twice).
#[inline(always)]
pub fn dot3(a: &Packed3, b: &Packed3) -> f64 {
    a[0] * b[0] + a[2] * b[2] + a[5] * b[5] + 2.0 * (a[1] * b[1] + a[3] * b[3] + a[4] * b[4])
}

/// `tr M` of a packed 3×3.
#[inline(always)]
pub fn trace3(m: &Packed3) -> f64 {
    m[0] + m[2] + m[5]
}

/// The coefficients of `det(M + W)` as an affine function of a candidate's
/// [`mixed_terms`]: for symmetric 3×3 matrices
/// `det(M + W) = det M + tr(adj(M) W) + tr(M adj(W)) + det W` exactly (the
/// expansion of `det(M + tW)` in `t`, evaluated at 1), so with `M` fixed
/// (a prefix of sensors) each candidate costs one 13-term dot product.
/// Returns `[adj M, M, 1]`, off-diagonal coefficients doubled (the
/// constant `det M` is the caller's: [`det3_spd`] for a positive definite `M`).
#[inline(always)]
pub fn mixed_coefficients(m: &Packed3) -> [f64; 13] {
    let adj = adj3(m);
    let twice = |x: &Packed3| [x[0], 2.0 * x[1], x[2], 2.0 * x[3], 2.0 * x[4], x[5]];
    let (a, b) = (twice(&adj), twice(m));
    let mut c = [0.0; 13];
    c[..6].copy_from_slice(&a);
    c[6..12].copy_from_slice(&b);
    c[12] = 1.0;
    c
}

/// A candidate's side of [`mixed_coefficients`]: `[W, adj W, det W]`.
#[inline(always)]
pub fn mixed_terms(w: &Packed3) -> [f64; 13] {
    let mut x = [0.0; 13];
    x[..6].copy_from_slice(w);
    x[6..12].copy_from_slice(&adj3(w));
    x[12] = det3(w);
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spd() -> [[f64; 4]; 4] {
        [[4.0, 1.0, 0.5, 0.2], [1.0, 3.0, 0.3, 0.1], [0.5, 0.3, 2.0, 0.4], [0.2, 0.1, 0.4, 1.5]]
    }

    #[test]
    fn cholesky_residual_is_tiny() {
        let a = Sym4::from_rows(&spd());
        let l = a.cholesky().unwrap();
        for r in 0..4 {
            for c in 0..=r {
                let s: f64 = (0..=c).map(|k| l[packed_index(r, k)] * l[packed_index(c, k)]).sum();
                assert!((s - a.get(r, c)).abs() < 1e-14, "({r},{c})");
            }
        }
    }

    #[test]
    fn ln_det_matches_faer_lu_determinant() {
        let m = spd();
        let f = faer::Mat::<f64>::from_fn(4, 4, |r, c| m[r][c]);
        let det = f.determinant();
        assert!((Sym4::from_rows(&m).ln_det().unwrap() - det.ln()).abs() < 1e-13);
    }

    #[test]
    fn indefinite_and_nan_are_rejected() {
        let mut m = spd();
        m[3][3] = -1.0;
        assert!(Sym4::from_rows(&m).ln_det().is_none());
        m[3][3] = f64::NAN;
        assert!(Sym4::from_rows(&m).ln_det().is_none());
        assert!(cholesky2(1.0, 2.0, 1.0).is_none());
        let l = cholesky2(4.0, 1.0, 3.0).unwrap();
        assert!((l[0] * l[0] - 4.0).abs() < 1e-15 && (l[1] * l[0] - 1.0).abs() < 1e-15);
        assert!((l[1] * l[1] + l[2] * l[2] - 3.0).abs() < 1e-15);
    }

    #[test]
    fn rank_one_update_and_quad() {
        let a = Sym4::from_rows(&spd());
        let v = [0.3, -0.7, 0.0, 0.2];
        let b = a.add_outer(&v, 2.0);
        let w = [1.0, 0.5, -0.25, 2.0];
        let dv: f64 = v.iter().zip(&w).map(|(x, y)| x * y).sum();
        assert!((b.quad(&w) - (a.quad(&w) + 2.0 * dv * dv)).abs() < 1e-13);
    }

    /// The 3×3 helpers against faer on random symmetric matrices, and the
    /// mixed expansion of `det(M + W)` against the determinant of the sum.
    #[test]
    fn packed_3x3_determinant_adjugate_and_mixed_expansion() {
        use rand::RngExt;
        use rand_core::SeedableRng;
        let seed = crate::generate::test_seed("packed_3x3_determinant_adjugate_and_mixed_expansion");
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let full = |m: &Packed3| {
            let ix = [[0, 1, 3], [1, 2, 4], [3, 4, 5]];
            faer::Mat::<f64>::from_fn(3, 3, |r, c| m[ix[r][c]])
        };
        for trial in 0..200 {
            let mut m: Packed3 = [0.0; 6];
            let mut w: Packed3 = [0.0; 6];
            m.iter_mut().chain(w.iter_mut()).for_each(|x| *x = rng.random_range(-2.0..2.0));
            let (fm, fw) = (full(&m), full(&w));
            let det = fm.determinant();
            assert!((det3(&m) - det).abs() <= 1e-12 * (1.0 + det.abs()), "seed {seed} trial {trial}");
            // adj M · M = det M · I.
            let adj = full(&adj3(&m)) * &fm;
            for r in 0..3 {
                for c in 0..3 {
                    let want = if r == c { det } else { 0.0 };
                    assert!((adj[(r, c)] - want).abs() <= 1e-12 * 30.0, "seed {seed} trial {trial} ({r},{c})");
                }
            }
            assert!((dot3(&m, &w) - (&fm * &fw).diagonal().column_vector().sum()).abs() <= 1e-12 * 30.0);
            let sum = (&fm + &fw).determinant();
            let (d0, coef) = (det3(&m), mixed_coefficients(&m));
            let x = mixed_terms(&w);
            let affine = d0 + coef.iter().zip(&x).map(|(a, b)| a * b).sum::<f64>();
            assert!((affine - sum).abs() <= 1e-11 * (1.0 + sum.abs()), "seed {seed} trial {trial}: {affine} vs {sum}");
            let spd = [m[0] * m[0] + 1.0, 0.0, 1.0, 0.0, 0.0, 1.0];
            let chol = |x: &Packed3| {
                full(x)
                    .llt(faer::Side::Lower)
                    .unwrap()
                    .L()
                    .diagonal()
                    .column_vector()
                    .iter()
                    .map(|v| v * v)
                    .product::<f64>()
            };
            assert!((det3_spd(&spd) - chol(&spd)).abs() <= 1e-13 * chol(&spd));
            let psd = [w[0] * w[0], w[0] * w[1], w[1] * w[1], w[0] * w[3], w[1] * w[3], w[3] * w[3] + w[5] * w[5]];
            let plus = det3_plus_identity(&psd);
            let want = (faer::Mat::<f64>::identity(3, 3) + full(&psd)).determinant();
            assert!((plus - want).abs() <= 1e-12 * want, "seed {seed} trial {trial}: {plus} vs {want}");
            assert_eq!(trace3(&w), w[0] + w[2] + w[5]);
        }
    }

    /// The order-k helpers (k = 1–6) against faer on random positive
    /// semidefinite `W = B Bᵀ` of every rank up to k, weak to strong:
    /// `det(I + W)` by the pivots, `ln det` by Cholesky, the trace, the
    /// inverse factor; and
    /// an indefinite or NaN matrix refused by the Cholesky.
    #[test]
    fn packed_order_k_determinants_match_faer() {
        use rand::RngExt;
        use rand_core::SeedableRng;
        let seed = crate::generate::test_seed("packed_order_k_determinants_match_faer");
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        for trial in 0..600 {
            let k = 1 + trial % 6;
            let rank = 1 + (trial / 6) % k;
            let scale = [1e-3, 1.0, 30.0, 1e4][(trial / 36) % 4];
            let b = faer::Mat::<f64>::from_fn(k, rank, |_, _| scale * rng.random_range(-1.0..1.0));
            let w = &b * b.transpose();
            let packed: Vec<f64> = (0..packed_len(k))
                .map(|q| {
                    let r = (0..k).rfind(|&r| packed_index(r, 0) <= q).unwrap();
                    w[(r, q - packed_index(r, 0))]
                })
                .collect();
            assert_eq!(order_of(packed.len()), k);
            let plus = faer::Mat::<f64>::identity(k, k) + &w;
            let want = plus.determinant();
            let got = det_spd_plus_identity(&packed);
            // Backward stable: a few k² ε κ, κ ≤ 1 + tr W.
            let tr: f64 = (0..k).map(|r| w[(r, r)]).sum();
            let tol = 64.0 * (k * k) as f64 * f64::EPSILON * (1.0 + tr);
            assert!((got - want).abs() <= tol * want, "seed {seed} trial {trial} k {k}: {got} vs {want}");
            assert!((trace_packed(&packed) - tr).abs() <= 1e-15 * tr.max(1.0));
            let mut plus_packed = packed.clone();
            (0..k).for_each(|r| plus_packed[packed_index(r, r)] += 1.0);
            let ln = ln_det_cholesky(&plus_packed).unwrap();
            assert!((ln - want.ln()).abs() <= tol, "seed {seed} trial {trial} k {k}: {ln} vs {}", want.ln());
            assert_eq!(det_spd(&plus_packed), got);
            // L⁻¹ (I + W) L⁻ᵀ = I.
            let mut l = [0.0; 21];
            cholesky_packed(&plus_packed, &mut l).unwrap();
            let inv = lower_inverse(&l, k);
            let lower = faer::Mat::<f64>::from_fn(k, k, |r, c| if r >= c { inv[packed_index(r, c)] } else { 0.0 });
            let eye = &lower * &plus * lower.transpose();
            for r in 0..k {
                for c in 0..k {
                    let want = if r == c { 1.0 } else { 0.0 };
                    assert!(
                        (eye[(r, c)] - want).abs() <= tol,
                        "seed {seed} trial {trial} k {k}: ({r},{c}) {}",
                        eye[(r, c)]
                    );
                }
            }
        }
        let mut bad = vec![1.0, 2.0, 1.0, 0.0, 0.0, 1.0];
        assert!(ln_det_cholesky(&bad).is_none());
        bad[1] = f64::NAN;
        assert!(ln_det_cholesky(&bad).is_none());
    }
}
