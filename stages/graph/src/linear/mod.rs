//! Sparse normal equations: the reduced system of a graph structure (block pattern, faer's
//! sparse Cholesky with AMD ordering, symbolic analysis done once per structure), parallel
//! linearisation and deterministic assembly.
//!
//! For the free coordinates `δ` the system is `H δ = −g` with `H = Σᵢ JᵢᵀJᵢ` and
//! `g = Σᵢ Jᵢᵀrᵢ` over the whitened, kernel-weighted factor Jacobians `Jᵢ` and residuals `rᵢ`
//! (module `linearize`). Each factor's local entries are summed into the lower triangle of `H`
//! in factor order through its scatter map (module `maps`), so the assembly is deterministic
//! whatever the number of threads. `factorize` computes `L Lᵀ = H + diag(d)` (LM damping `d`),
//! `solve_in_place` back-substitutes.
//!
//! Submodules: `ordering` (block AMD, transposed pattern), `maps` (scatter maps), `linearize`
//! (one factor), `cost` (cost without linearisation).

mod cost;
mod linearize;
mod maps;
mod ordering;

pub(crate) use cost::{set_norms, total_cost, total_cost_with_norms};

use crate::error::{GraphError, LinearError};
use crate::graph::{Graph, Values};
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
use linearize::linearize_one;
use maps::{FactorMap, PAIR_H, PatternRefs, factor_map, scatter_pair};
use nalgebra::{DMatrix, DVector};
use ordering::{block_amd, transpose_pattern};
use rayon::prelude::*;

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
        .map_err(|source| LinearError::Symbolic { dim: n, source })?;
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

    /// Solve with the last factorisation on scratch of its own, sequentially, in place (`rhs`
    /// column-major n × k): the factor is only read, so solves of independent right-hand sides
    /// can run in parallel, each with the bits of a sequential solve.
    pub(crate) fn solve_detached(&self, rhs: &mut [f64], k: usize) -> Result<(), GraphError> {
        let mut buffer = MemBuffer::new(self.symbolic.solve_in_place_scratch::<f64>(k, Par::Seq));
        let stack = MemStack::new(&mut buffer);
        llt_solve(
            (&self.symbolic, &self.l_values, self.n),
            rhs,
            k,
            Par::Seq,
            stack,
        )
    }

    /// Solve with the last factorisation, in place; `rhs` is column-major n × k.
    pub(crate) fn solve_in_place(&mut self, rhs: &mut [f64], k: usize) -> Result<(), GraphError> {
        if k > self.buffer_rhs {
            self.buffer = Scratch(MemBuffer::new(Self::scratch(&self.symbolic, self.par, k)));
            self.buffer_rhs = k;
        }
        let stack = MemStack::new(&mut self.buffer.0);
        llt_solve(
            (&self.symbolic, &self.l_values, self.n),
            rhs,
            k,
            self.par,
            stack,
        )
    }
}

/// `H X = rhs` in place with the factor (`symbolic`, `l_values`) of the n-unknown system,
/// `rhs` column-major n × k, on `stack`.
fn llt_solve(
    (symbolic, l_values, n): (&SymbolicCholesky<usize>, &[f64], usize),
    rhs: &mut [f64],
    k: usize,
    par: Par,
    stack: &mut MemStack,
) -> Result<(), GraphError> {
    if rhs.len() != n * k {
        return Err(LinearError::RhsLength {
            len: rhs.len(),
            n,
            k,
        }
        .into());
    }
    let llt = faer::sparse::linalg::cholesky::LltRef::<'_, usize, f64>::new(symbolic, l_values);
    let m = MatMut::from_column_major_slice_mut(rhs, n, k);
    llt.solve_in_place_with_conj(Conj::No, m, par, stack);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::factors::{BetweenPose, PriorPose, RelativePose};
    use crate::graph::Factor;
    use crate::kernel::Kernel;
    use crate::se3::Pose3;
    use nalgebra::{SMatrix, Vector6};

    pub(super) fn info() -> SMatrix<f64, 6, 6> {
        // full (non-diagonal) information so every block entry is exercised
        let a = SMatrix::<f64, 6, 6>::from_fn(|r, c| ((r * 7 + c * 3) % 5) as f64 * 0.1);
        a * a.transpose() + SMatrix::<f64, 6, 6>::identity() * 2.0
    }

    /// Poses, one fixed; pair-path factors in both block orders (a before / after b in the
    /// elimination order), a robust one, and generic-path factors (prior, fixed neighbour).
    pub(super) fn graph() -> Graph {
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
    pub(super) struct Generic(pub(super) Box<dyn Factor>);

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
