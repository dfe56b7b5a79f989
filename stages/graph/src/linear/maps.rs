//! Where each factor's entries go in the reduced sparse system: per-factor scatter maps,
//! built once per graph structure.
//!
//! The normal matrix `H = Σᵢ JᵢᵀJᵢ` is stored as the lower triangle of a CSC matrix whose
//! columns follow the fill-reducing variable order (module `pattern`). A factor on the free
//! variables `v₀ … v_k` (local offsets `l₀ … l_k`, global offsets `g₀ … g_k`, dims `d₀ … d_k`)
//! contributes the entry `(l_a + r, l_b + c)` of its local `JᵀJ` to the global entry
//! `(g_a + r, g_b + c)` for every `g_a + r ≥ g_b + c`, and its local `Jᵀr` row `l_a + r` to
//! the global row `g_a + r`. Within column `g_b + c` of block column `b`, block row `a` starts
//! `d_b + prefix_b[k] − c` entries after the column start (`k` the position of `a` among `b`'s
//! block rows), so one block-level binary search per variable pair gives every entry of the
//! block by arithmetic.
//!
//! Factors on exactly two free 6-D variables with a 6 × 6 square-root information (g2o edges,
//! registrations) keep only the column starts of their three 6 × 6 blocks ([`PairMap`]).

use crate::error::{GraphError, LinearError};
use crate::graph::Factor;

/// Where one factor's local normal-equation entries go.
#[derive(Debug)]
pub(super) struct FactorMap {
    /// Per key slot: (column offset in the raw Jacobian, dim, local free offset or None).
    pub(super) slots: Vec<(usize, usize, Option<usize>)>,
    /// Total raw Jacobian columns.
    pub(super) raw_cols: usize,
    /// Number of free local coordinates (distinct free variables).
    pub(super) local: usize,
    /// Local (row, column) of each needed `JᵀJ` entry (global row ≥ column).
    pub(super) hloc: Vec<(u32, u32)>,
    /// Matching index into the global lower-triangular values.
    pub(super) hpos: Vec<u32>,
    /// (local index, global row) for the gradient.
    pub(super) gmap: Vec<(u32, u32)>,
    /// Block layout for the common two-free-pose factor (then `hloc`/`hpos`/`gmap` are empty).
    pub(super) pair: Option<PairMap>,
}

/// Where the three 6 × 6 blocks of a factor on two free 6-D variables `a` (raw slot 0) and `b`
/// (slot 1) go: entry `(r, c)` of a block is at `start[c] + r` in the lower-triangular values
/// (diagonal blocks: rows `r ≥ c` only).
#[derive(Debug)]
pub(super) struct PairMap {
    /// Column starts of the blocks `H_aa`, `H_bb` and the off-diagonal block.
    pub(super) start: [[u32; 6]; 3],
    /// True when the off-diagonal block is `H_ba` (b's rows below a's columns), else `H_ab`.
    pub(super) off_is_ba: bool,
    /// Global offsets of `a` and `b`.
    pub(super) ga: u32,
    pub(super) gb: u32,
}

/// Values per two-pose factor: two lower-triangular 6 × 6 blocks and one full block.
pub(super) const PAIR_H: usize = 21 + 21 + 36;

/// The reduced system's pattern, as the per-factor maps read it.
pub(super) struct PatternRefs<'a> {
    pub(super) offsets: &'a [Option<usize>],
    pub(super) dims: &'a [usize],
    pub(super) col_ptr: &'a [usize],
    pub(super) row_idx: &'a [usize],
    pub(super) rows_of: &'a [Vec<usize>],
    pub(super) rank: &'a [usize],
    pub(super) prefix: &'a [Vec<usize>],
}

/// Hessian and gradient scatter slots of a factor with free variables `vs` (local offsets
/// `local_off`): `(local row, local column)` → position in the CSC values (lower triangle), and
/// local → global gradient rows.
#[allow(clippy::type_complexity)]
fn scatter_slots(
    vs: &[usize],
    local_off: &[usize],
    p: &PatternRefs<'_>,
) -> Result<(Vec<(u32, u32)>, Vec<u32>, Vec<(u32, u32)>), GraphError> {
    let PatternRefs {
        offsets,
        dims,
        col_ptr,
        row_idx,
        rows_of,
        rank,
        prefix,
    } = *p;
    let mut hloc = Vec::new();
    let mut hpos = Vec::new();
    let mut gmap = Vec::new();
    for (ia, &a) in vs.iter().enumerate() {
        let (Some(ga), la, da) = (offsets[a], local_off[ia], dims[a]) else {
            continue;
        };
        for ra in 0..da {
            gmap.push(((la + ra) as u32, (ga + ra) as u32));
        }
        for (ib, &b) in vs.iter().enumerate() {
            let (Some(gb), lb, db) = (offsets[b], local_off[ib], dims[b]) else {
                continue;
            };
            if ga < gb {
                continue; // upper triangle
            }
            // Offset of the block's first row from `col_ptr[gb + cb] - cb`; a block-level
            // search, then plain arithmetic per entry (no per-scalar search).
            let skip = if a == b {
                0
            } else {
                let k = rows_of[b]
                    .binary_search_by_key(&rank[a], |&v| rank[v])
                    .map_err(|_| LinearError::PatternMiss {
                        row_var: a,
                        col_var: b,
                    })?;
                db + prefix[b][k]
            };
            for cb in 0..db {
                let base = col_ptr[gb + cb] + skip - cb;
                let first = if a == b { cb } else { 0 };
                for ra in first..da {
                    let pos = base + ra;
                    debug_assert_eq!(row_idx.get(pos), Some(&(ga + ra)));
                    debug_assert!(pos < col_ptr[gb + cb + 1]);
                    hloc.push(((la + ra) as u32, (lb + cb) as u32));
                    hpos.push(pos as u32);
                }
            }
        }
    }
    Ok((hloc, hpos, gmap))
}

/// Where factor `f` (free variables `vs`) scatters its Jacobian columns, its Hessian block
/// entries and its gradient rows in the reduced system.
pub(super) fn factor_map(
    f: &dyn Factor,
    vs: &[usize],
    p: &PatternRefs<'_>,
) -> Result<FactorMap, GraphError> {
    let PatternRefs {
        offsets,
        dims,
        col_ptr,
        rows_of,
        rank,
        prefix,
        ..
    } = *p;
    let keys = f.keys();
    // local offsets of the distinct free variables
    let mut local_off = Vec::with_capacity(vs.len());
    let mut local = 0;
    for &v in vs {
        local_off.push(local);
        local += dims[v];
    }
    let mut slots = Vec::with_capacity(keys.len());
    let mut col = 0;
    for k in &keys {
        let d = dims[k.0];
        let lo = vs.iter().position(|&v| v == k.0).map(|p| local_off[p]);
        slots.push((col, d, lo));
        col += d;
    }
    let pair = pair_map(
        &keys,
        vs,
        offsets,
        dims,
        col_ptr,
        rows_of,
        rank,
        prefix,
        f.sqrt_information().shape(),
        f.error_dim(),
    )?;
    if let Some(pair) = pair {
        return Ok(FactorMap {
            slots,
            raw_cols: col,
            local,
            hloc: Vec::new(),
            hpos: Vec::new(),
            gmap: Vec::new(),
            pair: Some(pair),
        });
    }
    let (hloc, hpos, gmap) = scatter_slots(vs, &local_off, p)?;
    Ok(FactorMap {
        slots,
        raw_cols: col,
        local,
        hloc,
        hpos,
        gmap,
        pair: None,
    })
}

/// The pair layout of a factor, when it has exactly two distinct free 6-D variables in raw
/// slots 0 and 1 and a 6 × 6 square-root information.
#[allow(clippy::too_many_arguments)]
fn pair_map(
    keys: &[crate::graph::VarId],
    vs: &[usize],
    offsets: &[Option<usize>],
    dims: &[usize],
    col_ptr: &[usize],
    rows_of: &[Vec<usize>],
    rank: &[usize],
    prefix: &[Vec<usize>],
    sqrt_info_shape: (usize, usize),
    error_dim: usize,
) -> Result<Option<PairMap>, GraphError> {
    let [ka, kb] = keys else { return Ok(None) };
    let (a, b) = (ka.0, kb.0);
    if a == b || vs.len() != 2 || sqrt_info_shape != (6, 6) || error_dim != 6 {
        return Ok(None);
    }
    let (Some(ga), Some(gb)) = (offsets[a], offsets[b]) else {
        return Ok(None);
    };
    if dims[a] != 6 || dims[b] != 6 {
        return Ok(None);
    }
    let diag = |g: usize| -> [u32; 6] { std::array::from_fn(|c| (col_ptr[g + c] - c) as u32) };
    // off-diagonal block: rows of the later variable below the columns of the earlier one
    let (row_v, col_v, gc) = if ga < gb { (b, a, ga) } else { (a, b, gb) };
    let k = rows_of[col_v]
        .binary_search_by_key(&rank[row_v], |&v| rank[v])
        .map_err(|_| LinearError::PatternMiss {
            row_var: row_v,
            col_var: col_v,
        })?;
    let skip = 6 + prefix[col_v][k];
    let off: [u32; 6] = std::array::from_fn(|c| (col_ptr[gc + c] + skip - c) as u32);
    Ok(Some(PairMap {
        start: [diag(ga), diag(gb), off],
        off_is_ba: ga < gb,
        ga: ga as u32,
        gb: gb as u32,
    }))
}

/// Add a two-pose factor's blocks and gradient into the global system.
pub(super) fn scatter_pair(p: &PairMap, hv: &[f64], gv: &[f64], h: &mut [f64], g: &mut [f64]) {
    let mut k = 0;
    for st in &p.start[..2] {
        for (c, &s0) in st.iter().enumerate() {
            let n = 6 - c;
            let s0 = s0 as usize + c;
            for (d, v) in h[s0..s0 + n].iter_mut().zip(&hv[k..k + n]) {
                *d += v;
            }
            k += n;
        }
    }
    for &s0 in &p.start[2] {
        let s0 = s0 as usize;
        for (d, v) in h[s0..s0 + 6].iter_mut().zip(&hv[k..k + 6]) {
            *d += v;
        }
        k += 6;
    }
    let (ga, gb) = (p.ga as usize, p.gb as usize);
    for (d, v) in g[ga..ga + 6].iter_mut().zip(&gv[..6]) {
        *d += v;
    }
    for (d, v) in g[gb..gb + 6].iter_mut().zip(&gv[6..12]) {
        *d += v;
    }
}
