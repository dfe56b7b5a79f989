//! Fill-reducing ordering and the pattern faer's symbolic analysis is given.
//!
//! AMD runs on the variable (block) graph — vertex per free variable, edge per pair of free
//! variables sharing a factor — rather than on the scalar graph: the ~n/6 blocks order much
//! faster and each variable's coordinates stay contiguous. The reduced system is laid out in
//! that order; faer then analyses `Lᵀ` (the lower pattern transposed to an upper one) with no
//! ordering of its own.

use crate::error::{GraphError, LinearError};
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::SymbolicSparseColMat;

/// The transposed pattern (the lower triangle's pattern as an upper triangle), rows sorted.
pub(super) fn transpose_pattern(
    a: faer::sparse::SymbolicSparseColMatRef<'_, usize>,
) -> SymbolicSparseColMat<usize> {
    let n = a.ncols();
    let (cp, ri) = (a.col_ptr(), a.row_idx());
    let mut count = vec![0usize; n + 1];
    for &i in ri {
        count[i + 1] += 1;
    }
    for k in 0..n {
        count[k + 1] += count[k];
    }
    let col_ptr = count.clone();
    let mut next = count;
    let mut row_idx = vec![0usize; ri.len()];
    for j in 0..n {
        for &i in &ri[cp[j]..cp[j + 1]] {
            row_idx[next[i]] = j;
            next[i] += 1;
        }
    }
    SymbolicSparseColMat::new_checked(n, n, col_ptr, None, row_idx)
}

/// AMD on the variable (block) graph: the free variables in elimination order. Ordering the
/// ~n/6 blocks is much cheaper than ordering scalars and keeps each variable's coordinates
/// contiguous, which is what the supernodal factorisation wants.
pub(super) fn block_amd(
    offsets: &[Option<usize>],
    rows_of: &[Vec<usize>],
) -> Result<Vec<usize>, GraphError> {
    let free: Vec<usize> = (0..offsets.len())
        .filter(|&v| offsets[v].is_some())
        .collect();
    let mut bidx = vec![usize::MAX; offsets.len()];
    for (b, &v) in free.iter().enumerate() {
        bidx[v] = b;
    }
    let nb = free.len();
    let mut col_ptr = Vec::with_capacity(nb + 1);
    let mut row_idx = Vec::new();
    col_ptr.push(0);
    for &v in &free {
        row_idx.push(bidx[v]);
        row_idx.extend(
            rows_of[v]
                .iter()
                .map(|&a| bidx[a])
                .filter(|&a| a != usize::MAX),
        );
        col_ptr.push(row_idx.len());
    }
    let nnz = row_idx.len();
    let a = faer::sparse::SymbolicSparseColMatRef::new_checked(nb, nb, &col_ptr, None, &row_idx);
    let mut bperm = vec![0usize; nb];
    let mut bperm_inv = vec![0usize; nb];
    let mut mem = MemBuffer::new(faer::sparse::linalg::amd::order_maybe_unsorted_scratch::<
        usize,
    >(nb, nnz));
    faer::sparse::linalg::amd::order_maybe_unsorted(
        &mut bperm,
        &mut bperm_inv,
        a,
        Default::default(),
        MemStack::new(&mut mem),
    )
    .map_err(|source| LinearError::Ordering { blocks: nb, source })?;
    Ok(bperm.iter().map(|&b| free[b]).collect())
}
