//! Sparse normal equations: block pattern, parallel linearisation, deterministic assembly,
//! and the faer sparse Cholesky (AMD ordering, symbolic analysis done once per structure).

use crate::error::GraphError;
use crate::graph::{Factor, Graph, Values};
use crate::pattern::{
    apply_order, block_prefix, block_rows, factor_variables, free_layout, scalar_csc,
};
use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::linalg::cholesky::{
    CholeskySymbolicParams, SymbolicCholesky, SymbolicCholeskyRaw, SymmetricOrdering,
    factorize_symbolic_cholesky,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::{Conj, MatMut, Par, Side};
use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;

/// Where one factor's local normal-equation entries go.
#[derive(Debug)]
struct FactorMap {
    /// Per key slot: (column offset in the raw Jacobian, dim, local free offset or None).
    slots: Vec<(usize, usize, Option<usize>)>,
    /// Total raw Jacobian columns.
    raw_cols: usize,
    /// Number of free local coordinates (distinct free variables).
    local: usize,
    /// Local (row, column) of each needed `JᵀJ` entry (global row ≥ column).
    hloc: Vec<(u32, u32)>,
    /// Matching index into the global lower-triangular values.
    hpos: Vec<u32>,
    /// (local index, global row) for the gradient.
    gmap: Vec<(u32, u32)>,
    /// Block layout for the common two-free-pose factor (then `hloc`/`hpos`/`gmap` are empty).
    pair: Option<PairMap>,
}

/// Where the three 6 × 6 blocks of a factor on two free 6-D variables `a` (raw slot 0) and `b`
/// (slot 1) go: entry `(r, c)` of a block is at `start[c] + r` in the lower-triangular values
/// (diagonal blocks: rows `r ≥ c` only).
#[derive(Debug)]
struct PairMap {
    /// Column starts of the blocks `H_aa`, `H_bb` and the off-diagonal block.
    start: [[u32; 6]; 3],
    /// True when the off-diagonal block is `H_ba` (b's rows below a's columns), else `H_ab`.
    off_is_ba: bool,
    /// Global offsets of `a` and `b`.
    ga: u32,
    gb: u32,
}

/// Per-factor linearisation buffers (allocated once per solve).
#[derive(Debug)]
pub(crate) struct Work {
    err: Vec<f64>,
    jac: DMatrix<f64>,
    jw: DMatrix<f64>,
    rw: DVector<f64>,
    /// Needed entries of `JᵀJ`, aligned with the factor map's `hpos`.
    h: Vec<f64>,
    g: DVector<f64>,
    /// Squared norm of the whitened residual (before kernel weighting).
    pub(crate) s: f64,
    /// Kernel weight at the linearisation point.
    pub(crate) weight: f64,
    /// Robust cost `½ ρ(s)` at the linearisation point (NaN when linearisation failed).
    cost: f64,
}

/// Scratch memory for faer (wrapped so the system can derive `Debug`).
struct Scratch(MemBuffer);

impl std::fmt::Debug for Scratch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Scratch")
    }
}

/// The sparse system of a graph structure.
pub(crate) struct System {
    pub(crate) version: u64,
    /// Scalar offset of each variable in the reduced system (None when fixed).
    pub(crate) offsets: Vec<Option<usize>>,
    pub(crate) n: usize,
    pattern: SymbolicSparseColMat<usize>,
    diag_pos: Vec<usize>,
    maps: Vec<FactorMap>,
    symbolic: SymbolicCholesky<usize>,
    l_values: Vec<f64>,
    buffer: Scratch,
    buffer_rhs: usize,
    par: Par,
    pub(crate) parallel: bool,
    /// Assembled `Jᵀ J` (lower triangle, CSC values).
    pub(crate) h: Vec<f64>,
    /// Assembled `Jᵀ r`.
    pub(crate) g: Vec<f64>,
    a: Vec<f64>,
    /// Numeric factorisations since the counter was last reset.
    pub(crate) factorizations: usize,
}

impl std::fmt::Debug for System {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("System")
            .field("n", &self.n)
            .field("nnz_h", &self.h.len())
            .field("nnz_l", &self.symbolic.len_val())
            .finish()
    }
}

impl System {
    /// Analyse the structure of `graph`: ordering, block pattern, symbolic Cholesky.
    pub(crate) fn new(graph: &Graph, parallel: bool) -> Result<System, GraphError> {
        let par = if parallel { Par::rayon(0) } else { Par::Seq };
        let (mut offsets, dims, n) = free_layout(&graph.values, &graph.fixed);
        if n == 0 || graph.factors.is_empty() {
            return Err(GraphError::Empty);
        }
        let factor_vars = factor_variables(graph, &offsets);
        // Fill-reducing order of the variables (AMD on the block graph); the reduced system is
        // laid out in that order so faer factorises it without permuting every iteration.
        let order = block_amd(&offsets, &block_rows(&factor_vars, dims.len(), |v| v))?;
        let (rank, n) = apply_order(&order, &dims, &mut offsets);
        let rows_of = block_rows(&factor_vars, dims.len(), |v| rank[v]);
        let (col_ptr, row_idx, diag_pos) = scalar_csc(&order, &offsets, &dims, &rows_of, n);
        let prefix = block_prefix(&rows_of, &dims);
        let refs = PatternRefs {
            offsets: &offsets,
            dims: &dims,
            col_ptr: &col_ptr,
            row_idx: &row_idx,
            rows_of: &rows_of,
            rank: &rank,
            prefix: &prefix,
        };
        let maps = graph
            .factors
            .iter()
            .zip(&factor_vars)
            .map(|(f, vs)| factor_map(f.as_ref(), vs, &refs))
            .collect::<Result<Vec<_>, _>>()?;
        let pattern = SymbolicSparseColMat::new_checked(n, n, col_ptr, None, row_idx);
        let sym = pattern.as_ref();
        // Supernodal always: faer's automatic choice picks simplicial for pose graphs, which
        // is 3x slower here (dense 6x6 blocks make supernodes profitable).
        let params = CholeskySymbolicParams {
            supernodal_flop_ratio_threshold: SupernodalThreshold::FORCE_SUPERNODAL,
            ..Default::default()
        };
        // The system is already in fill-reducing order. faer analyses the upper triangle when
        // given no ordering (`SymmetricOrdering::Identity`), so it gets the transposed pattern;
        // the numeric factorisation then reads our lower triangle in place, with no per-iteration
        // permutation copy (an explicit identity permutation would make faer permute each time).
        let upper = transpose_pattern(sym);
        let symbolic = factorize_symbolic_cholesky(
            upper.as_ref(),
            Side::Upper,
            SymmetricOrdering::Identity,
            params,
        )
        .map_err(|e| GraphError::Linear(format!("symbolic Cholesky: {e:?}")))?;
        let l_values = vec![0.0; symbolic.len_val()];
        let nnz = pattern.row_idx().len();
        let buffer_rhs = 1;
        let buffer = Scratch(MemBuffer::new(Self::scratch(&symbolic, par, buffer_rhs)));
        Ok(System {
            version: graph.structure_version,
            offsets,
            n,
            pattern,
            diag_pos,
            maps,
            symbolic,
            l_values,
            buffer,
            buffer_rhs,
            par,
            parallel,
            h: vec![0.0; nnz],
            g: vec![0.0; n],
            a: vec![0.0; nnz],
            factorizations: 0,
        })
    }

    fn scratch(symbolic: &SymbolicCholesky<usize>, par: Par, rhs: usize) -> StackReq {
        StackReq::any_of(&[
            symbolic.factorize_numeric_llt_scratch::<f64>(par, Default::default()),
            symbolic.solve_in_place_scratch::<f64>(rhs, par),
        ])
    }

    /// True when faer chose the supernodal factorisation.
    pub(crate) fn supernodal(&self) -> bool {
        matches!(self.symbolic.raw(), SymbolicCholeskyRaw::Supernodal(_))
    }

    /// Number of non-zeros of the Cholesky factor.
    pub(crate) fn factor_nnz(&self) -> usize {
        self.symbolic.len_val()
    }

    /// Fresh per-factor buffers.
    pub(crate) fn work(&self, graph: &Graph) -> Vec<Work> {
        graph
            .factors
            .iter()
            .zip(&self.maps)
            .map(|(f, m)| {
                // the two-pose path works in fixed-size locals and stores only its blocks
                let (e, rows, raw, local) = if m.pair.is_some() {
                    (0, 0, 0, 0)
                } else {
                    (
                        f.error_dim(),
                        f.sqrt_information().nrows(),
                        m.raw_cols,
                        m.local,
                    )
                };
                Work {
                    err: vec![0.0; e],
                    jac: DMatrix::zeros(e, raw),
                    jw: DMatrix::zeros(rows, local),
                    rw: DVector::zeros(rows),
                    h: vec![
                        0.0;
                        if m.pair.is_some() {
                            PAIR_H
                        } else {
                            m.hpos.len()
                        }
                    ],
                    g: DVector::zeros(if m.pair.is_some() { 12 } else { local }),
                    s: 0.0,
                    weight: 1.0,
                    cost: 0.0,
                }
            })
            .collect()
    }

    /// Linearise every factor in parallel and assemble `H = JᵀJ`, `g = Jᵀr` (weighted,
    /// whitened) in factor order. Returns the (robust) cost `½ Σ ρ(|r|²)`.
    pub(crate) fn linearize(
        &mut self,
        graph: &Graph,
        values: &Values,
        work: &mut [Work],
    ) -> Result<f64, GraphError> {
        let maps = &self.maps;
        // Each factor's cost goes into its work buffer (NaN on error: the first failing factor
        // is re-run below for its error), so no per-call result vector is allocated.
        work.par_iter_mut()
            .zip(graph.factors.par_iter())
            .zip(maps.par_iter())
            .zip(graph.gnc_weights.par_iter())
            .enumerate()
            .with_min_len(256)
            .for_each(|(i, (((w, f), m), &gw))| {
                w.cost = linearize_one(i, f.as_ref(), m, values, w, gw).unwrap_or(f64::NAN);
            });
        self.h.iter_mut().for_each(|x| *x = 0.0);
        self.g.iter_mut().for_each(|x| *x = 0.0);
        let mut cost = 0.0;
        for (i, (w, m)) in work.iter_mut().zip(maps).enumerate() {
            if w.cost.is_nan() {
                let (f, gw) = (&graph.factors[i], graph.gnc_weights[i]);
                linearize_one(i, f.as_ref(), m, values, w, gw)?;
                return Err(GraphError::NonFinite {
                    factor_id: i,
                    factor: f.name(),
                });
            }
            cost += w.cost;
            if let Some(p) = &m.pair {
                scatter_pair(p, &w.h, w.g.as_slice(), &mut self.h, &mut self.g);
                continue;
            }
            for (&p, &v) in m.hpos.iter().zip(&w.h) {
                self.h[p as usize] += v;
            }
            let gs = w.g.as_slice();
            for &(l, r) in &m.gmap {
                self.g[r as usize] += gs[l as usize];
            }
        }
        Ok(cost)
    }

    /// `H x` from the stored lower triangle.
    pub(crate) fn h_mul(&self, x: &[f64]) -> Vec<f64> {
        let mut y = vec![0.0; self.n];
        let cp = self.pattern.col_ptr();
        let ri = self.pattern.row_idx();
        for j in 0..self.n {
            let xj = x[j];
            let mut acc = 0.0;
            for (&i, &a) in ri[cp[j]..cp[j + 1]].iter().zip(&self.h[cp[j]..cp[j + 1]]) {
                y[i] += a * xj;
                if i != j {
                    acc += a * x[i];
                }
            }
            y[j] += acc;
        }
        y
    }

    /// Diagonal of `H`.
    pub(crate) fn diagonal(&self) -> Vec<f64> {
        self.diag_pos.iter().map(|&p| self.h[p]).collect()
    }

    /// Factorise `H + diag(damping)` (damping may be empty for none).
    pub(crate) fn factorize(&mut self, damping: &[f64]) -> Result<(), GraphError> {
        self.factorizations += 1;
        self.a.copy_from_slice(&self.h);
        for (i, d) in damping.iter().enumerate() {
            self.a[self.diag_pos[i]] += d;
        }
        let a = SparseColMatRef::new(self.pattern.as_ref(), &self.a);
        let stack = MemStack::new(&mut self.buffer.0);
        self.symbolic
            .factorize_numeric_llt::<f64>(
                &mut self.l_values,
                a,
                Side::Lower,
                LltRegularization::default(),
                self.par,
                stack,
                Default::default(),
            )
            .map(|_| ())
            .map_err(|e| GraphError::Singular {
                detail: format!("{e:?}"),
            })
    }

    /// Solve with the last factorisation, in place; `rhs` is column-major n × k.
    pub(crate) fn solve_in_place(&mut self, rhs: &mut [f64], k: usize) -> Result<(), GraphError> {
        if rhs.len() != self.n * k {
            return Err(GraphError::Linear(format!(
                "rhs length {} != {}·{k}",
                rhs.len(),
                self.n
            )));
        }
        if k > self.buffer_rhs {
            self.buffer = Scratch(MemBuffer::new(Self::scratch(&self.symbolic, self.par, k)));
            self.buffer_rhs = k;
        }
        let llt = faer::sparse::linalg::cholesky::LltRef::<'_, usize, f64>::new(
            &self.symbolic,
            &self.l_values,
        );
        let m = MatMut::from_column_major_slice_mut(rhs, self.n, k);
        llt.solve_in_place_with_conj(Conj::No, m, self.par, MemStack::new(&mut self.buffer.0));
        Ok(())
    }
}

/// The transposed pattern (the lower triangle's pattern as an upper triangle), rows sorted.
fn transpose_pattern(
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
fn block_amd(offsets: &[Option<usize>], rows_of: &[Vec<usize>]) -> Result<Vec<usize>, GraphError> {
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
    .map_err(|e| GraphError::Linear(format!("AMD ordering: {e:?}")))?;
    Ok(bperm.iter().map(|&b| free[b]).collect())
}

fn linearize_one(
    i: usize,
    f: &dyn Factor,
    m: &FactorMap,
    values: &Values,
    w: &mut Work,
    gnc_weight: f64,
) -> Result<f64, GraphError> {
    let sw = f.sqrt_information();
    let kernel = f.kernel();
    if let Some(p) = &m.pair {
        let (e, ja, jb) = match f.evaluate_pose_pair(values) {
            Some(r) => r?,
            None => {
                // a factor without the fixed-size evaluation (e.g. a user-defined one)
                let mut err = [0.0; 6];
                let mut jac = DMatrix::zeros(6, 12);
                f.evaluate(values, &mut err, Some(&mut jac))?;
                (
                    nalgebra::Vector6::from(err),
                    jac.fixed_view::<6, 6>(0, 0).into_owned(),
                    jac.fixed_view::<6, 6>(0, 6).into_owned(),
                )
            }
        };
        let wf = nalgebra::Matrix6::<f64>::from_column_slice(sw.as_slice());
        return linearize_pair(i, f, p, w, &wf, &e, &ja, &jb, kernel, gnc_weight);
    }
    // Fixed-size path: two plain poses, full-rank 6 × 6 square-root information.
    if m.raw_cols == 12
        && m.slots.len() == 2
        && sw.nrows() == 6
        && sw.ncols() == 6
        && let Some(r) = f.evaluate_pose_pair(values)
    {
        let (e, ja, jb) = r?;
        let wf = nalgebra::Matrix6::<f64>::from_column_slice(sw.as_slice());
        let rw = wf * e;
        w.rw.copy_from_slice(rw.as_slice());
        w.s = rw.norm_squared();
        w.weight = kernel.weight(w.s, gnc_weight);
        let cost = 0.5 * kernel.rho(w.s, gnc_weight);
        w.jw.fill(0.0);
        for (&(_, _, lo), j) in m.slots.iter().zip([ja, jb]) {
            if let Some(lo) = lo {
                let wj = wf * j;
                let dst = &mut w.jw.as_mut_slice()[lo * 6..(lo + 6) * 6];
                for (o, x) in dst.iter_mut().zip(wj.as_slice()) {
                    *o += x;
                }
            }
        }
        return finish(i, f, m, w, cost);
    }
    w.jac.fill(0.0);
    f.evaluate(values, &mut w.err, Some(&mut w.jac))?;
    let e = nalgebra::DVectorView::from_slice(&w.err, w.err.len());
    w.rw.gemv(1.0, sw, &e, 0.0);
    w.s = w.rw.norm_squared();
    w.weight = kernel.weight(w.s, gnc_weight);
    let cost = 0.5 * kernel.rho(w.s, gnc_weight);
    w.jw.fill(0.0);
    // jw[:, lo + j] += W · jac[:, c0 + j]  (plain loops over column-major storage: much
    // cheaper than generic dynamic-size gemm calls for these tiny blocks)
    let (wr, wc) = (sw.nrows(), sw.ncols());
    let ws = sw.as_slice();
    let jr = w.jac.nrows();
    let js = w.jac.as_slice();
    let jws = w.jw.as_mut_slice();
    for &(c0, d, lo) in &m.slots {
        if let Some(lo) = lo {
            for j in 0..d {
                let src = &js[(c0 + j) * jr..(c0 + j + 1) * jr];
                let dst = &mut jws[(lo + j) * wr..(lo + j + 1) * wr];
                for (k, &x) in src.iter().enumerate().take(wc) {
                    if x != 0.0 {
                        let wcol = &ws[k * wr..(k + 1) * wr];
                        for (o, &a) in dst.iter_mut().zip(wcol) {
                            *o += a * x;
                        }
                    }
                }
            }
        }
    }
    finish(i, f, m, w, cost)
}

/// Kernel weighting, finiteness check and the factor's `JᵀJ` entries and `Jᵀr`.
fn finish(
    i: usize,
    f: &dyn Factor,
    m: &FactorMap,
    w: &mut Work,
    cost: f64,
) -> Result<f64, GraphError> {
    let sq = w.weight.sqrt();
    if sq != 1.0 {
        w.rw *= sq;
        w.jw *= sq;
    }
    if !(cost.is_finite() && w.jw.iter().all(|x| x.is_finite())) {
        return Err(GraphError::NonFinite {
            factor_id: i,
            factor: f.name(),
        });
    }
    let rows = w.jw.nrows();
    let js = w.jw.as_slice();
    for (h, &(r, c)) in w.h.iter_mut().zip(&m.hloc) {
        let a = &js[r as usize * rows..(r as usize + 1) * rows];
        let b = &js[c as usize * rows..(c as usize + 1) * rows];
        *h = a.iter().zip(b).map(|(x, y)| x * y).sum();
    }
    let rws = w.rw.as_slice();
    for (j, g) in w.g.iter_mut().enumerate() {
        *g = js_col(w.jw.as_slice(), rows, j)
            .iter()
            .zip(rws)
            .map(|(a, b)| a * b)
            .sum();
    }
    Ok(cost)
}

/// Values per two-pose factor: two lower-triangular 6 × 6 blocks and one full block.
const PAIR_H: usize = 21 + 21 + 36;

/// The reduced system's pattern, as the per-factor maps read it.
struct PatternRefs<'a> {
    offsets: &'a [Option<usize>],
    dims: &'a [usize],
    col_ptr: &'a [usize],
    row_idx: &'a [usize],
    rows_of: &'a [Vec<usize>],
    rank: &'a [usize],
    prefix: &'a [Vec<usize>],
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
                    .map_err(|_| {
                        GraphError::Linear(format!("internal pattern miss at block ({a},{b})"))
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
fn factor_map(f: &dyn Factor, vs: &[usize], p: &PatternRefs<'_>) -> Result<FactorMap, GraphError> {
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
        .map_err(|_| {
            GraphError::Linear(format!("internal pattern miss at block ({row_v},{col_v})"))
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

/// Linearise a two-pose factor into its three blocks (layout of [`PAIR_H`]) and `[g_a; g_b]`.
#[allow(clippy::too_many_arguments)]
fn linearize_pair(
    i: usize,
    f: &dyn Factor,
    p: &PairMap,
    w: &mut Work,
    wf: &nalgebra::Matrix6<f64>,
    e: &nalgebra::Vector6<f64>,
    ja: &nalgebra::Matrix6<f64>,
    jb: &nalgebra::Matrix6<f64>,
    kernel: crate::kernel::Kernel,
    gnc_weight: f64,
) -> Result<f64, GraphError> {
    let mut rw = wf * e;
    w.s = rw.norm_squared();
    w.weight = kernel.weight(w.s, gnc_weight);
    let cost = 0.5 * kernel.rho(w.s, gnc_weight);
    let mut wa = wf * ja;
    let mut wb = wf * jb;
    let sq = w.weight.sqrt();
    if sq != 1.0 {
        rw *= sq;
        wa *= sq;
        wb *= sq;
    }
    if !(cost.is_finite() && wa.iter().chain(wb.iter()).all(|x| x.is_finite())) {
        return Err(GraphError::NonFinite {
            factor_id: i,
            factor: f.name(),
        });
    }
    let haa = wa.tr_mul(&wa);
    let hbb = wb.tr_mul(&wb);
    let off = if p.off_is_ba {
        wb.tr_mul(&wa)
    } else {
        wa.tr_mul(&wb)
    };
    let mut k = 0;
    for blk in [&haa, &hbb] {
        for c in 0..6 {
            for r in c..6 {
                w.h[k] = blk[(r, c)];
                k += 1;
            }
        }
    }
    w.h[k..k + 36].copy_from_slice(off.as_slice());
    let g = w.g.as_mut_slice();
    g[..6].copy_from_slice(wa.tr_mul(&rw).as_slice());
    g[6..12].copy_from_slice(wb.tr_mul(&rw).as_slice());
    Ok(cost)
}

/// Add a two-pose factor's blocks and gradient into the global system.
fn scatter_pair(p: &PairMap, hv: &[f64], gv: &[f64], h: &mut [f64], g: &mut [f64]) {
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

fn js_col(s: &[f64], rows: usize, j: usize) -> &[f64] {
    &s[j * rows..(j + 1) * rows]
}

/// Cost `½ Σ ρ(|W e|²)` at `values` (parallel, summed in factor order).
pub(crate) fn total_cost(graph: &Graph, values: &Values) -> Result<f64, GraphError> {
    let costs: Vec<Result<f64, GraphError>> = graph
        .factors
        .par_iter()
        .zip(graph.gnc_weights.par_iter())
        .enumerate()
        .with_min_len(256)
        .map(|(i, (f, &gw))| factor_cost(i, f.as_ref(), values, gw).map(|(c, _)| c))
        .collect();
    let mut s = 0.0;
    for c in costs {
        s += c?;
    }
    Ok(s)
}

/// Cost and the per-factor squared whitened norms at `values`.
pub(crate) fn total_cost_with_norms(
    graph: &Graph,
    values: &Values,
) -> Result<(f64, Vec<f64>), GraphError> {
    // (cost, norm) per factor, NaN on error (the first failing factor is re-run for its error)
    let mut cn = Vec::with_capacity(graph.factors.len());
    graph
        .factors
        .par_iter()
        .zip(graph.gnc_weights.par_iter())
        .enumerate()
        .with_min_len(256)
        .map(|(i, (f, &gw))| factor_cost(i, f.as_ref(), values, gw).unwrap_or((f64::NAN, f64::NAN)))
        .collect_into_vec(&mut cn);
    let mut total = 0.0;
    let mut norms = Vec::with_capacity(cn.len());
    for (i, &(c, s)) in cn.iter().enumerate() {
        if c.is_nan() {
            let (f, gw) = (&graph.factors[i], graph.gnc_weights[i]);
            factor_cost(i, f.as_ref(), values, gw)?;
            return Err(GraphError::NonFinite {
                factor_id: i,
                factor: f.name(),
            });
        }
        total += c;
        norms.push(s);
    }
    Ok((total, norms))
}

/// Record squared norms computed elsewhere (keeps kernel weights current without relinearising).
pub(crate) fn set_norms(work: &mut [Work], norms: &[f64]) {
    for (w, s) in work.iter_mut().zip(norms) {
        w.s = *s;
    }
}

/// Cost and squared whitened norm of one factor.
pub(crate) fn factor_cost(
    i: usize,
    f: &dyn Factor,
    values: &Values,
    gnc_weight: f64,
) -> Result<(f64, f64), GraphError> {
    let dim = f.error_dim();
    let mut stack = [0.0; 16];
    let mut heap = Vec::new();
    let e: &mut [f64] = if dim <= 16 {
        &mut stack[..dim]
    } else {
        heap.resize(dim, 0.0);
        &mut heap
    };
    f.evaluate(values, e, None)?;
    let w = f.sqrt_information();
    let mut s = 0.0;
    for r in 0..w.nrows() {
        let mut acc = 0.0;
        for (c, ec) in e.iter().enumerate() {
            acc += w[(r, c)] * ec;
        }
        s += acc * acc;
    }
    let c = 0.5 * f.kernel().rho(s, gnc_weight);
    if !c.is_finite() {
        return Err(GraphError::NonFinite {
            factor_id: i,
            factor: f.name(),
        });
    }
    Ok((c, s))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::factors::{BetweenPose, PriorPose, RelativePose};
    use crate::kernel::Kernel;
    use crate::se3::Pose3;
    use nalgebra::{SMatrix, Vector6};

    fn info() -> SMatrix<f64, 6, 6> {
        // full (non-diagonal) information so every block entry is exercised
        let a = SMatrix::<f64, 6, 6>::from_fn(|r, c| ((r * 7 + c * 3) % 5) as f64 * 0.1);
        a * a.transpose() + SMatrix::<f64, 6, 6>::identity() * 2.0
    }

    /// Poses, one fixed; pair-path factors in both block orders (a before / after b in the
    /// elimination order), a robust one, and generic-path factors (prior, fixed neighbour).
    fn graph() -> Graph {
        let mut g = Graph::new();
        let ids: Vec<_> = (0..7)
            .map(|i| {
                let t = i as f64;
                g.add_pose(Pose3::exp(&Vector6::new(
                    0.1 * t.sin(),
                    0.05 * t,
                    0.3 * t,
                    t,
                    0.5 * t.cos(),
                    0.2,
                )))
            })
            .collect();
        g.set_fixed(ids[0], true);
        let meas = |k: f64| Pose3::exp(&Vector6::new(0.01 * k, -0.02, 0.3, 1.0, 0.1 * k, -0.05));
        for i in 0..6 {
            g.add_factor(BetweenPose {
                a: ids[i],
                b: ids[i + 1],
                measured: meas(i as f64),
                information: info(),
            })
            .unwrap_or_else(|e| panic!("{e}"));
            g.add_factor(BetweenPose {
                a: ids[(i + 3) % 7],
                b: ids[i],
                measured: meas(-(i as f64)),
                information: info(),
            })
            .unwrap_or_else(|e| panic!("{e}"));
        }
        g.add_factor(RelativePose {
            a: ids[5],
            b: ids[2],
            measured_a_from_b: meas(9.0),
            information: info() * 50.0,
            kernel: Kernel::Huber(1.0),
        })
        .unwrap_or_else(|e| panic!("{e}"));
        let inner = crate::factors::IntoFactor::into_factor(BetweenPose {
            a: ids[6],
            b: ids[3],
            measured: meas(4.0),
            information: info(),
        })
        .unwrap_or_else(|e| panic!("{e}"));
        g.add_factor(Box::new(Generic(inner)) as Box<dyn Factor>)
            .unwrap_or_else(|e| panic!("{e}"));
        g.add_factor(PriorPose {
            var: ids[4],
            mean: meas(2.0),
            information: info(),
        })
        .unwrap_or_else(|e| panic!("{e}"));
        g
    }

    /// A between factor seen only through the generic [`Factor`] interface (no fixed-size
    /// evaluation), to exercise the pair layout's fallback.
    #[derive(Debug)]
    struct Generic(Box<dyn Factor>);

    impl Factor for Generic {
        fn name(&self) -> &'static str {
            "Generic"
        }
        fn keys(&self) -> Vec<crate::graph::VarId> {
            self.0.keys()
        }
        fn slot_kinds(&self) -> Vec<crate::graph::SlotKind> {
            self.0.slot_kinds()
        }
        fn error_dim(&self) -> usize {
            self.0.error_dim()
        }
        fn evaluate(
            &self,
            values: &Values,
            error: &mut [f64],
            jacobian: Option<&mut DMatrix<f64>>,
        ) -> Result<(), GraphError> {
            self.0.evaluate(values, error, jacobian)
        }
        fn sqrt_information(&self) -> &DMatrix<f64> {
            self.0.sqrt_information()
        }
    }

    /// Dense `H = Σ wJᵀΩJ`, `g = Σ wJᵀΩe` over the free coordinates from the generic
    /// `Factor::evaluate` Jacobians (the oracle for the assembled sparse system).
    fn dense_normal(g: &Graph, sys: &System) -> (DMatrix<f64>, DVector<f64>) {
        let n = sys.n;
        let mut h = DMatrix::zeros(n, n);
        let mut gv = DVector::zeros(n);
        for f in &g.factors {
            let keys = f.keys();
            let cols: usize = keys.iter().map(|k| g.values.vals[k.0].kind().dim()).sum();
            let mut e = vec![0.0; f.error_dim()];
            let mut j = DMatrix::zeros(f.error_dim(), cols);
            f.evaluate(&g.values, &mut e, Some(&mut j)).unwrap();
            let w = f.sqrt_information();
            let r = w * DVector::from_vec(e);
            let wt = f.kernel().weight(r.norm_squared(), 1.0);
            let wj = w * j;
            // raw columns → global coordinates
            let mut map = Vec::new();
            for k in &keys {
                let d = g.values.vals[k.0].kind().dim();
                for c in 0..d {
                    map.push(sys.offsets[k.0].map(|o| o + c));
                }
            }
            for (ca, ga) in map.iter().enumerate() {
                let Some(ga) = ga else { continue };
                gv[*ga] += wt * wj.column(ca).dot(&r);
                for (cb, gb) in map.iter().enumerate() {
                    let Some(gb) = gb else { continue };
                    h[(*ga, *gb)] += wt * wj.column(ca).dot(&wj.column(cb));
                }
            }
        }
        (h, gv)
    }

    #[test]
    fn assembled_system_matches_dense_oracle() {
        let g = graph();
        let mut sys = System::new(&g, false).unwrap();
        assert!(sys.maps.iter().any(|m| m.pair.is_some()));
        assert!(sys.maps.iter().any(|m| m.pair.is_none()));
        let offs_a: Vec<bool> = sys
            .maps
            .iter()
            .filter_map(|m| m.pair.as_ref().map(|p| p.off_is_ba))
            .collect();
        assert!(offs_a.contains(&true) && offs_a.contains(&false));
        let mut work = sys.work(&g);
        let values = g.values.clone();
        sys.linearize(&g, &values, &mut work).unwrap();
        let (h_ref, g_ref) = dense_normal(&g, &sys);
        let n = sys.n;
        let mut h = DMatrix::zeros(n, n);
        let cp = sys.pattern.col_ptr();
        let ri = sys.pattern.row_idx();
        for jc in 0..n {
            for p in cp[jc]..cp[jc + 1] {
                h[(ri[p], jc)] = sys.h[p];
                h[(jc, ri[p])] = sys.h[p];
            }
        }
        let scale = h_ref.amax();
        assert!((&h - &h_ref).amax() < 1e-12 * scale, "H differs");
        let gs = DVector::from_column_slice(&sys.g);
        assert!(
            (&gs - &g_ref).amax() < 1e-12 * g_ref.amax().max(1.0),
            "g differs"
        );
        // symmetric product from the stored lower triangle
        let x = DVector::from_fn(n, |i, _| (i as f64 * 0.37).sin());
        let hx = DVector::from_vec(sys.h_mul(x.as_slice()));
        assert!((hx - &h_ref * &x).amax() < 1e-12 * scale * n as f64);
    }

    #[test]
    fn factorization_solves_the_assembled_system() {
        let g = graph();
        let mut sys = System::new(&g, false).unwrap();
        let mut work = sys.work(&g);
        let values = g.values.clone();
        sys.linearize(&g, &values, &mut work).unwrap();
        let (h_ref, g_ref) = dense_normal(&g, &sys);
        sys.factorize(&[]).unwrap();
        let mut x = sys.g.clone();
        sys.solve_in_place(&mut x, 1).unwrap();
        let x = DVector::from_vec(x);
        let dense = h_ref.clone().cholesky().unwrap().solve(&g_ref);
        assert!((&x - &dense).amax() < 1e-9 * dense.amax().max(1.0));
    }
}
