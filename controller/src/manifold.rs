//! Paper 001's "stability on a manifold" diagnostics: quadratic forms `vᵀ·P·v` with the
//! projector `P = I − A⁺·A`, `A⁺ = Aᵀ·(A·Aᵀ)⁻¹` (eqs. 27, 50–52, 79, 86).
//!
//! `vᵀ·P·v` is the squared length of the part of `v` orthogonal to the rows of `A`: it is `|v|²`
//! when `v` is orthogonal to every row and 0 when `v` is a combination of them. Paper 001 uses it
//! as the grade of independence of `e` (or `e_θ`) from the constraint gradients, which bounds
//! the exponential convergence rate (eqs. 45, 58, 82).

use nalgebra::{DMatrix, DVector};

/// `vᵀ·(I − A⁺A)·v = vᵀv − (A·v)ᵀ·(A·Aᵀ)⁻¹·(A·v)`, or `None` when the rows of `A` are
/// dependent (then `A⁺` does not exist: the paper's non-degeneracy assumption fails).
pub(crate) fn projected_square(a: &DMatrix<f64>, v: &DVector<f64>) -> Option<f64> {
    debug_assert_eq!(a.ncols(), v.len());
    let gram = a * a.transpose();
    let av = a * v;
    let chol = gram.cholesky()?;
    let w = chol.solve(&av);
    let value = v.dot(v) - av.dot(&w);
    value.is_finite().then_some(value)
}

/// `A` with one more row `row` appended.
pub(crate) fn with_row(a: &DMatrix<f64>, row: &DVector<f64>) -> DMatrix<f64> {
    let mut b = a.clone().insert_row(a.nrows(), 0.0);
    let last = b.nrows() - 1;
    for (j, x) in row.iter().enumerate() {
        b[(last, j)] = *x;
    }
    b
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Against the projector built explicitly with an SVD pseudo-inverse.
    #[test]
    fn matches_explicit_projector() {
        let a = DMatrix::from_row_slice(2, 4, &[1.0, 2.0, 0.5, -1.0, 0.0, 1.0, 3.0, 0.2]);
        let v = DVector::from_row_slice(&[1.0, 1.0, 1.0, -1.0]);
        let pinv = a.clone().pseudo_inverse(1e-14).unwrap();
        let p = DMatrix::identity(4, 4) - &pinv * &a;
        let expected = (v.transpose() * &p * &v)[(0, 0)];
        let got = projected_square(&a, &v).unwrap();
        assert!((got - expected).abs() < 1e-12, "{got} vs {expected}");
        // A vector in the row space projects to zero, one orthogonal to it keeps its length.
        let in_rows = a.row(0).transpose() * 2.0 - a.row(1).transpose();
        assert!(projected_square(&a, &in_rows).unwrap().abs() < 1e-12);
        let b = with_row(&a, &v);
        assert_eq!(b.nrows(), 3);
        assert!(projected_square(&b, &v).unwrap().abs() < 1e-12);
    }

    #[test]
    fn dependent_rows_give_none() {
        let a = DMatrix::from_row_slice(2, 3, &[1.0, 2.0, 3.0, 2.0, 4.0, 6.0]);
        let v = DVector::from_row_slice(&[1.0, 0.0, 0.0]);
        assert!(projected_square(&a, &v).is_none());
    }
}
