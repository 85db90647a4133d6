//! Fixed-size symmetric matrices for the fast paths: packed lower-triangular
//! 4×4 storage, Cholesky, log-determinant and inverse.
//!
//! faer is the reference linear algebra (see [`crate::backend::reference`]);
//! it is built for large matrices, so the hot paths use this small code, which
//! the tests check against faer.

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

    /// The inverse of a positive definite matrix, through its Cholesky factor.
    pub fn inverse(&self) -> Option<Sym4> {
        let l = self.cholesky()?;
        // Solve L Lᵀ X = I column by column.
        let mut inv = [[0.0; 4]; 4];
        for col in 0..4 {
            let mut y = [0.0; 4];
            for r in 0..4 {
                let mut s = if r == col { 1.0 } else { 0.0 };
                for k in 0..r {
                    s -= l[packed_index(r, k)] * y[k];
                }
                y[r] = s / l[packed_index(r, r)];
            }
            let mut x = [0.0; 4];
            for r in (0..4).rev() {
                let mut s = y[r];
                for k in r + 1..4 {
                    s -= l[packed_index(k, r)] * x[k];
                }
                x[r] = s / l[packed_index(r, r)];
            }
            for r in 0..4 {
                inv[r][col] = x[r];
            }
        }
        Some(Sym4::from_rows(&inv))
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

/// A row-major 4×4 matrix.
pub type Mat4 = [[f64; 4]; 4];

/// `A B Aᵀ` for row-major 4×4 matrices (covariance propagation).
pub fn sandwich(a: &Mat4, b: &Mat4) -> Mat4 {
    let mut ab = [[0.0; 4]; 4];
    for r in 0..4 {
        for c in 0..4 {
            ab[r][c] = (0..4).map(|k| a[r][k] * b[k][c]).sum();
        }
    }
    let mut out = [[0.0; 4]; 4];
    for r in 0..4 {
        for c in 0..4 {
            out[r][c] = (0..4).map(|k| ab[r][k] * a[c][k]).sum();
        }
    }
    out
}

/// Replaces `m` by `(m + mᵀ)/2`, exactly symmetric.
pub fn symmetrise(m: &mut Mat4) {
    for r in 0..4 {
        for c in 0..r {
            let v = 0.5 * (m[r][c] + m[c][r]);
            m[r][c] = v;
            m[c][r] = v;
        }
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

/// The Cholesky factor `L` (row-major `n × n`, lower triangular, `A = L Lᵀ`)
/// of a dense symmetric matrix given row-major; `None` unless it is
/// positive definite. For the small dense matrices of the tactile
/// application (orders 2–6) and of input validation.
pub fn cholesky(a: &[f64], n: usize) -> Option<Vec<f64>> {
    let mut l = vec![0.0; n * n];
    for r in 0..n {
        for c in 0..=r {
            let s = a[r * n + c] - (0..c).map(|k| l[r * n + k] * l[c * n + k]).sum::<f64>();
            if r == c {
                if !(s > 0.0) {
                    return None;
                }
                l[r * n + r] = s.sqrt();
            } else {
                l[r * n + c] = s / l[c * n + c];
            }
        }
    }
    Some(l)
}

/// `ln det A = 2 Σ ln L_kk` from the factor of [`cholesky`].
pub fn ln_det_cholesky(l: &[f64], n: usize) -> f64 {
    2.0 * (0..n).map(|k| l[k * n + k].ln()).sum::<f64>()
}

/// `A⁻¹` (row-major, exactly symmetric) of a dense symmetric positive
/// definite `A`, through its Cholesky factor; `None` unless positive definite.
pub fn spd_inverse(a: &[f64], n: usize) -> Option<Vec<f64>> {
    let li = lower_inverse(&cholesky(a, n)?, n);
    // A⁻¹ = L⁻ᵀ L⁻¹.
    let mut inv = vec![0.0; n * n];
    for r in 0..n {
        for c in 0..=r {
            let v: f64 = (r..n).map(|k| li[k * n + r] * li[k * n + c]).sum();
            inv[r * n + c] = v;
            inv[c * n + r] = v;
        }
    }
    Some(inv)
}

/// `L⁻¹` of a lower-triangular row-major `n × n` matrix with a non-zero
/// diagonal, by forward substitution.
pub fn lower_inverse(l: &[f64], n: usize) -> Vec<f64> {
    let mut li = vec![0.0; n * n];
    for c in 0..n {
        for r in c..n {
            let s = if r == c { 1.0 } else { 0.0 } - (c..r).map(|k| l[r * n + k] * li[k * n + c]).sum::<f64>();
            li[r * n + c] = s / l[r * n + r];
        }
    }
    li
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
    fn inverse_times_matrix_is_identity() {
        let a = Sym4::from_rows(&spd());
        let inv = a.inverse().unwrap().to_rows();
        let m = spd();
        for r in 0..4 {
            for c in 0..4 {
                let s: f64 = (0..4).map(|k| m[r][k] * inv[k][c]).sum();
                assert!((s - if r == c { 1.0 } else { 0.0 }).abs() < 1e-14);
            }
        }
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
