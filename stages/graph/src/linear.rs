//! Sparse normal equations: block pattern, parallel linearisation, deterministic assembly,
//! and the faer sparse Cholesky (AMD ordering, symbolic analysis done once per structure).

use crate::error::GraphError;
use crate::graph::{Factor, Graph, Values};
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
        let values = &graph.values;
        let nv = values.len();
        let mut offsets = vec![None; nv];
        let mut dims = vec![0usize; nv];
        let mut n = 0usize;
        for v in 0..nv {
            let d = values.vals[v].kind().dim();
            dims[v] = d;
            if !graph.fixed[v] {
                offsets[v] = Some(n);
                n += d;
            }
        }
        if n == 0 || graph.factors.is_empty() {
            return Err(GraphError::Empty);
        }
        // block pattern: for each free variable (block column) the block rows below it
        let mut rows_of: Vec<Vec<usize>> = vec![Vec::new(); nv];
        let mut factor_vars: Vec<Vec<usize>> = Vec::with_capacity(graph.factors.len());
        for f in &graph.factors {
            let mut vs: Vec<usize> = f
                .keys()
                .iter()
                .map(|k| k.0)
                .filter(|&v| offsets[v].is_some())
                .collect();
            vs.sort_unstable();
            vs.dedup();
            for (i, &a) in vs.iter().enumerate() {
                for &b in &vs[..i] {
                    rows_of[b].push(a);
                }
            }
            factor_vars.push(vs);
        }
        for r in rows_of.iter_mut() {
            r.sort_unstable();
            r.dedup();
        }
        // Fill-reducing order of the variables (AMD on the block graph); the reduced system is
        // laid out in that order so faer factorises it without permuting every iteration.
        let order = block_amd(&offsets, &rows_of)?;
        let mut rank = vec![usize::MAX; nv];
        n = 0;
        for (k, &v) in order.iter().enumerate() {
            rank[v] = k;
            offsets[v] = Some(n);
            n += dims[v];
        }
        let mut rows_of: Vec<Vec<usize>> = vec![Vec::new(); nv];
        for vs in &factor_vars {
            for (i, &a) in vs.iter().enumerate() {
                for &b in &vs[..i] {
                    let (lo, hi) = if rank[a] < rank[b] { (a, b) } else { (b, a) };
                    rows_of[lo].push(hi);
                }
            }
        }
        for r in rows_of.iter_mut() {
            r.sort_unstable_by_key(|&v| rank[v]);
            r.dedup();
        }
        // scalar CSC (lower triangle)
        let mut col_ptr = Vec::with_capacity(n + 1);
        let mut row_idx = Vec::new();
        let mut diag_pos = Vec::with_capacity(n);
        col_ptr.push(0);
        for &v in &order {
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
        // Within column `gb + cb` of block column `b`: the diagonal block's rows `cb..db`, then
        // each block row of `rows_of[b]` in turn; `prefix[b][k]` = rows before block row k.
        let prefix: Vec<Vec<usize>> = rows_of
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
            .collect();
        // per-factor maps
        let mut maps = Vec::with_capacity(graph.factors.len());
        for (f, vs) in graph.factors.iter().zip(&factor_vars) {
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
                                GraphError::Linear(format!(
                                    "internal pattern miss at block ({a},{b})"
                                ))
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
            maps.push(FactorMap {
                slots,
                raw_cols: col,
                local,
                hloc,
                hpos,
                gmap,
            });
        }
        let pattern = SymbolicSparseColMat::new_checked(n, n, col_ptr, None, row_idx);
        let sym = pattern.as_ref();
        // Supernodal always: faer's automatic choice picks simplicial for pose graphs, which
        // is 3x slower here (dense 6x6 blocks make supernodes profitable).
        let params = CholeskySymbolicParams {
            supernodal_flop_ratio_threshold: SupernodalThreshold::FORCE_SUPERNODAL,
            ..Default::default()
        };
        // The system is already in fill-reducing order; pass it as an explicit identity
        // permutation (faer 0.24's supernodal path with `SymmetricOrdering::Identity` panics).
        let ident: Vec<usize> = (0..n).collect();
        let perm = faer::perm::PermRef::new_checked(&ident, &ident, n);
        let symbolic =
            factorize_symbolic_cholesky(sym, Side::Lower, SymmetricOrdering::Custom(perm), params)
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
                let e = f.error_dim();
                let rows = f.sqrt_information().nrows();
                Work {
                    err: vec![0.0; e],
                    jac: DMatrix::zeros(e, m.raw_cols),
                    jw: DMatrix::zeros(rows, m.local),
                    rw: DVector::zeros(rows),
                    h: vec![0.0; m.hpos.len()],
                    g: DVector::zeros(m.local),
                    s: 0.0,
                    weight: 1.0,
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
        let costs: Vec<Result<f64, GraphError>> = work
            .par_iter_mut()
            .zip(graph.factors.par_iter())
            .zip(maps.par_iter())
            .zip(graph.gnc_weights.par_iter())
            .enumerate()
            .with_min_len(256)
            .map(|(i, (((w, f), m), &gw))| linearize_one(i, f.as_ref(), m, values, w, gw))
            .collect();
        self.h.iter_mut().for_each(|x| *x = 0.0);
        self.g.iter_mut().for_each(|x| *x = 0.0);
        let mut cost = 0.0;
        for ((c, w), m) in costs.into_iter().zip(work.iter()).zip(maps) {
            cost += c?;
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

    /// Diagonal of `H`.
    pub(crate) fn diagonal(&self) -> Vec<f64> {
        self.diag_pos.iter().map(|&p| self.h[p]).collect()
    }

    /// Factorise `H + diag(damping)` (damping may be empty for none).
    pub(crate) fn factorize(&mut self, damping: &[f64]) -> Result<(), GraphError> {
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
    let costs: Vec<Result<(f64, f64), GraphError>> = graph
        .factors
        .par_iter()
        .zip(graph.gnc_weights.par_iter())
        .enumerate()
        .with_min_len(256)
        .map(|(i, (f, &gw))| factor_cost(i, f.as_ref(), values, gw))
        .collect();
    let mut total = 0.0;
    let mut norms = Vec::with_capacity(costs.len());
    for c in costs {
        let (c, s) = c?;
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
