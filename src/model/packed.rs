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
        let a = &self.0;
        let mut l = [0.0; 10];
        for r in 0..4 {
            for c in 0..=r {
                let mut s = a[packed_index(r, c)];
                for k in 0..c {
                    s -= l[packed_index(r, k)] * l[packed_index(c, k)];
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
        Some(l)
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
}
