//! Row-band parallelism: split a row-major grid into disjoint bands of rows, one per thread.
//!
//! Each band's worker scans *all* soundings and keeps those whose row falls in its band, so no
//! per-thread partial grids are needed (memory stays one grid, whatever the thread count) and no
//! merge pass follows. The scan of the others' soundings costs one multiply-add and a compare each.

/// Row ranges `[r0, r1)` splitting `rows` into at most `parts` nearly equal bands.
pub(crate) fn row_bands(rows: usize, parts: usize) -> Vec<(usize, usize)> {
    let parts = parts.clamp(1, rows.max(1));
    (0..parts)
        .map(|k| (rows * k / parts, rows * (k + 1) / parts))
        .filter(|(a, b)| b > a)
        .collect()
}

/// Split `data` (row-major, `cols` per row) into mutable slices for the given row bands.
pub(crate) fn split_bands<'a, T>(
    mut data: &'a mut [T],
    cols: usize,
    bands: &[(usize, usize)],
) -> Vec<&'a mut [T]> {
    let mut out = Vec::with_capacity(bands.len());
    for &(r0, r1) in bands {
        let len = ((r1 - r0) * cols).min(data.len());
        let (head, tail) = std::mem::take(&mut data).split_at_mut(len);
        out.push(head);
        data = tail;
    }
    out
}

/// How many bands to use for `n` items of work: one per rayon thread, but one for small inputs.
pub(crate) fn parts_for(n: usize) -> usize {
    if n < 200_000 {
        1
    } else {
        rayon::current_num_threads().max(1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bands_cover_rows_exactly() {
        for rows in [0usize, 1, 2, 7, 100] {
            for parts in [1usize, 2, 3, 8] {
                let b = row_bands(rows, parts);
                let total: usize = b.iter().map(|(a, c)| c - a).sum();
                assert_eq!(total, rows);
                for w in b.windows(2) {
                    assert_eq!(w[0].1, w[1].0);
                }
                let mut data = vec![0u8; rows * 3];
                let s = split_bands(&mut data, 3, &b);
                assert_eq!(s.iter().map(|x| x.len()).sum::<usize>(), rows * 3);
            }
        }
    }
}
