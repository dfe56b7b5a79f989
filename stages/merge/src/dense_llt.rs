//! Cholesky factorisation `H = L Lᵀ` of the non-rigid solve's dense normal matrix, by faer's
//! blocked left-looking algorithm (cache-blocked, SIMD), about 10× faster than an unblocked
//! factorisation at the 2 000–5 000 unknowns of a ten-session site. Run sequentially
//! (`Par::Seq`): the factor, hence every output, is the same bits on any machine, whatever its
//! core count.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::{
    LltRegularization, cholesky_in_place, cholesky_in_place_scratch,
};
use faer::linalg::cholesky::llt::solve::solve_in_place_with_conj;
use faer::{Conj, Mat, Par};
use nalgebra::{DMatrix, DVector};

/// The lower Cholesky factor of a symmetric positive definite matrix.
#[derive(Debug, Clone)]
pub struct DenseLlt {
    l: Mat<f64>,
}

impl DenseLlt {
    /// Factor `h` (its lower triangle is read); `None` when it is not positive definite or not
    /// square.
    pub fn new(h: &DMatrix<f64>) -> Option<DenseLlt> {
        let n = h.nrows();
        if h.ncols() != n {
            return None;
        }
        let mut l = Mat::<f64>::from_fn(n, n, |i, j| if i >= j { h[(i, j)] } else { 0.0 });
        let mut mem = MemBuffer::new(cholesky_in_place_scratch::<f64>(
            n,
            Par::Seq,
            Default::default(),
        ));
        cholesky_in_place(
            l.as_mut(),
            LltRegularization::default(),
            Par::Seq,
            MemStack::new(&mut mem),
            Default::default(),
        )
        .ok()?;
        // The factor lives in the lower triangle; clear what the algorithm left above it.
        for j in 0..n {
            for i in 0..j {
                l[(i, j)] = 0.0;
            }
        }
        Some(DenseLlt { l })
    }

    /// `H⁻¹ B` for every column of `b`.
    pub fn solve(&self, b: &DMatrix<f64>) -> DMatrix<f64> {
        let (n, k) = (self.l.nrows(), b.ncols());
        if b.nrows() != n {
            return DMatrix::from_element(b.nrows(), k, f64::NAN);
        }
        let mut x = Mat::<f64>::from_fn(n, k, |i, j| b[(i, j)]);
        solve_in_place_with_conj(
            self.l.as_ref(),
            Conj::No,
            x.as_mut(),
            Par::Seq,
            MemStack::new(&mut []),
        );
        DMatrix::from_fn(n, k, |i, j| x[(i, j)])
    }

    /// `H⁻¹ g`.
    pub fn solve_vector(&self, g: &DVector<f64>) -> DVector<f64> {
        let b = DMatrix::from_column_slice(g.len(), 1, g.as_slice());
        let x = self.solve(&b);
        DVector::from_column_slice(x.as_slice())
    }

    /// Number of unknowns.
    pub fn dim(&self) -> usize {
        self.l.nrows()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spd(n: usize) -> DMatrix<f64> {
        let a = DMatrix::<f64>::from_fn(n, n, |i, j| (((i * 13 + j * 7) % 11) as f64 - 5.0) / 3.0);
        &a * a.transpose() + DMatrix::<f64>::identity(n, n) * 0.5
    }

    #[test]
    fn matches_nalgebra_on_a_blocked_size() {
        // Larger than faer's block size, so the blocked path runs.
        let n = 300;
        let h = spd(n);
        let g = DVector::<f64>::from_fn(n, |i, _| (i as f64 * 0.37).sin());
        let ours = DenseLlt::new(&h).unwrap().solve_vector(&g);
        let oracle = h.clone().cholesky().unwrap().solve(&g);
        let rel = (&ours - &oracle).norm() / oracle.norm();
        assert!(rel < 1e-9, "{rel}");
        // H x = g to rounding.
        assert!((&h * &ours - &g).norm() / g.norm() < 1e-9);
    }

    #[test]
    fn refuses_indefinite_and_non_square() {
        let mut h = spd(5);
        h[(2, 2)] = -100.0;
        assert!(DenseLlt::new(&h).is_none());
        assert!(DenseLlt::new(&DMatrix::zeros(2, 3)).is_none());
    }

    #[test]
    fn same_bits_every_time() {
        let h = spd(200);
        let b = DMatrix::<f64>::identity(200, 3);
        let x1 = DenseLlt::new(&h).unwrap().solve(&b);
        let x2 = DenseLlt::new(&h).unwrap().solve(&b);
        assert!(
            x1.iter()
                .zip(x2.iter())
                .all(|(a, b)| a.to_bits() == b.to_bits())
        );
    }
}
