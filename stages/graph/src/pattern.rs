//! The sparsity pattern of the reduced normal equations, in steps: the free variables'
//! layout, each factor's free variables, the block pattern (for every block column the block
//! rows below it, in a given order), the fill-reducing order applied to the layout, the
//! scalar lower-triangle CSC structure, and each block column's row prefix.

use crate::graph::{Graph, Values};

/// Offset of every free variable in the reduced system (`None` for fixed ones), every
/// variable's dimension, and the system's size, in variable order.
pub(crate) fn free_layout(
    values: &Values,
    fixed: &[bool],
) -> (Vec<Option<usize>>, Vec<usize>, usize) {
    let nv = values.len();
    let mut offsets = vec![None; nv];
    let mut dims = vec![0usize; nv];
    let mut n = 0usize;
    for v in 0..nv {
        let d = values.vals[v].kind().dim();
        dims[v] = d;
        if !fixed.get(v).copied().unwrap_or(false) {
            offsets[v] = Some(n);
            n += d;
        }
    }
    (offsets, dims, n)
}

/// The distinct free variables of every factor, sorted by index.
pub(crate) fn factor_variables(graph: &Graph, offsets: &[Option<usize>]) -> Vec<Vec<usize>> {
    graph
        .factors
        .iter()
        .map(|f| {
            let mut vs: Vec<usize> = f
                .keys()
                .iter()
                .map(|k| k.0)
                .filter(|&v| offsets.get(v).is_some_and(|o| o.is_some()))
                .collect();
            vs.sort_unstable();
            vs.dedup();
            vs
        })
        .collect()
}

/// For every variable (block column) the variables (block rows) sharing a factor with it that
/// come after it by `key`, sorted by `key`, each once.
pub(crate) fn block_rows(
    factor_vars: &[Vec<usize>],
    nv: usize,
    key: impl Fn(usize) -> usize,
) -> Vec<Vec<usize>> {
    let mut rows_of: Vec<Vec<usize>> = vec![Vec::new(); nv];
    for vs in factor_vars {
        for (i, &a) in vs.iter().enumerate() {
            for &b in &vs[..i] {
                let (lo, hi) = if key(a) < key(b) { (a, b) } else { (b, a) };
                rows_of[lo].push(hi);
            }
        }
    }
    for r in rows_of.iter_mut() {
        r.sort_unstable_by_key(|&v| key(v));
        r.dedup();
    }
    rows_of
}

/// Lay the free variables out in `order`: each variable's rank in it, and the system size.
pub(crate) fn apply_order(
    order: &[usize],
    dims: &[usize],
    offsets: &mut [Option<usize>],
) -> (Vec<usize>, usize) {
    let mut rank = vec![usize::MAX; dims.len()];
    let mut n = 0;
    for (k, &v) in order.iter().enumerate() {
        rank[v] = k;
        offsets[v] = Some(n);
        n += dims[v];
    }
    (rank, n)
}

/// The lower triangle's scalar CSC structure (column pointers, row indices) and the position of
/// every diagonal entry: per scalar column, its own block's rows from the diagonal down, then
/// each block row of `rows_of` in turn.
pub(crate) fn scalar_csc(
    order: &[usize],
    offsets: &[Option<usize>],
    dims: &[usize],
    rows_of: &[Vec<usize>],
    n: usize,
) -> (Vec<usize>, Vec<usize>, Vec<usize>) {
    let mut col_ptr = Vec::with_capacity(n + 1);
    let mut row_idx = Vec::new();
    let mut diag_pos = Vec::with_capacity(n);
    col_ptr.push(0);
    for &v in order {
        let Some(off) = offsets[v] else { continue };
        let d = dims[v];
        for k in 0..d {
            diag_pos.push(row_idx.len());
            row_idx.extend(off + k..off + d);
            for &a in &rows_of[v] {
                if let Some(oa) = offsets[a] {
                    row_idx.extend(oa..oa + dims[a]);
                }
            }
            col_ptr.push(row_idx.len());
        }
    }
    (col_ptr, row_idx, diag_pos)
}

/// Within a scalar column of block column `b`, the rows before block row `k` of `rows_of[b]`
/// (after the diagonal block).
pub(crate) fn block_prefix(rows_of: &[Vec<usize>], dims: &[usize]) -> Vec<Vec<usize>> {
    rows_of
        .iter()
        .map(|r| {
            let mut acc = 0;
            r.iter()
                .map(|&a| {
                    let p = acc;
                    acc += dims[a];
                    p
                })
                .collect()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Three variables of dims 2, 3, 1; factors {0, 1}, {1, 2}, {0, 2} (a triangle).
    fn triangle() -> (Vec<Vec<usize>>, Vec<usize>) {
        (vec![vec![0, 1], vec![1, 2], vec![0, 2]], vec![2, 3, 1])
    }

    #[test]
    fn block_rows_follow_the_key_order() {
        let (fv, _) = triangle();
        assert_eq!(block_rows(&fv, 3, |v| v), vec![vec![1, 2], vec![2], vec![]]);
        // Reversed order: 2 first, then 1, then 0.
        let rank = [2usize, 1, 0];
        assert_eq!(
            block_rows(&fv, 3, |v| rank[v]),
            vec![vec![], vec![0], vec![1, 0]]
        );
    }

    #[test]
    fn csc_of_a_full_triangle_by_hand() {
        let (fv, dims) = triangle();
        let mut offsets = vec![Some(0), Some(0), Some(0)];
        let (rank, n) = apply_order(&[0, 1, 2], &dims, &mut offsets);
        assert_eq!((rank, n), (vec![0, 1, 2], 6));
        assert_eq!(offsets, vec![Some(0), Some(2), Some(5)]);
        let rows = block_rows(&fv, 3, |v| v);
        let (col_ptr, row_idx, diag) = scalar_csc(&[0, 1, 2], &offsets, &dims, &rows, n);
        // A dense 6 × 6 lower triangle: 6 + 5 + … + 1 = 21 entries, diagonals first in each column.
        assert_eq!(col_ptr, vec![0, 6, 11, 15, 18, 20, 21]);
        assert_eq!(diag, vec![0, 6, 11, 15, 18, 20]);
        assert_eq!(&row_idx[..6], &[0, 1, 2, 3, 4, 5]);
        assert_eq!(
            block_prefix(&rows, &dims),
            vec![vec![0, 3], vec![0], vec![]]
        );
    }
}
