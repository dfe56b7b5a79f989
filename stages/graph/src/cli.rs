//! `seachange graph solve IN.g2o --output OUT.g2o [--init odometry|chordal] [--solver lm|gn]`.

use crate::chordal::{ChordalEdge, chordal_initialize};
use crate::error::GraphError;
use crate::factors::BetweenPose;
use crate::g2o::{G2oGraph, read_g2o, write_g2o};
use crate::graph::{Graph, VarId};
use crate::se3::Pose3;
use crate::solve::{Method, SolverOptions, Termination, solve};
use std::path::Path;
use std::time::Instant;

/// Initial values for a g2o solve.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub enum Init {
    /// The vertex values stored in the file.
    #[default]
    Odometry,
    /// Chordal rotation averaging, then translations ([`crate::chordal`]).
    Chordal,
}

/// What the CLI prints.
#[derive(Debug, Clone, serde::Serialize)]
pub struct CliReport {
    /// Number of vertices.
    pub vertices: usize,
    /// Number of edges.
    pub edges: usize,
    /// Initialisation used.
    pub init: Init,
    /// Method used.
    pub method: Method,
    /// Linearisations.
    pub iterations: usize,
    /// Cost `½ Σ rᵀΩr` of the file's values.
    pub file_cost: f64,
    /// Cost at the start of the optimisation (after initialisation).
    pub initial_cost: f64,
    /// Final cost.
    pub final_cost: f64,
    /// Termination reason.
    pub termination: Termination,
    /// Initialisation time, seconds.
    pub init_s: f64,
    /// Optimisation time, seconds.
    pub solve_s: f64,
    /// Initialisation + optimisation, seconds (excludes file I/O).
    pub wall_s: f64,
    /// Solver time breakdown.
    pub timing: crate::solve::Timing,
    /// Non-zeros of the Cholesky factor.
    pub factor_nnz: usize,
    /// Numeric factorisations.
    pub factorizations: usize,
}

impl std::fmt::Display for CliReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(f, "vertices      {}", self.vertices)?;
        writeln!(f, "edges         {}", self.edges)?;
        writeln!(f, "init          {:?} ({:.3} s)", self.init, self.init_s)?;
        writeln!(f, "solver        {:?}", self.method)?;
        writeln!(f, "iterations    {}", self.iterations)?;
        writeln!(f, "initial cost  {:.10e}", self.initial_cost)?;
        writeln!(f, "final cost    {:.10e}", self.final_cost)?;
        writeln!(f, "termination   {:?}", self.termination)?;
        write!(f, "wall time     {:.3} s", self.wall_s)
    }
}

/// A graph with one pose per vertex (in `g2o.vertices` order) and a [`BetweenPose`] per edge.
/// Vertices named in `FIX` records are held fixed; if there are none, the first vertex is.
///
/// # Errors
///
/// [`GraphError::UnknownVariable`] for an edge on a vertex id without a vertex;
/// [`GraphError::BadNoise`] for an edge whose information is not symmetric positive semi-
/// definite.
pub fn build_pose_graph(g2o: &G2oGraph) -> Result<(Graph, Vec<VarId>), GraphError> {
    let mut g = Graph::new();
    let ids: Vec<VarId> = g2o.vertices.iter().map(|v| g.add_pose(v.pose)).collect();
    for e in &g2o.edges {
        let (Some(a), Some(b)) = (g2o.index_of(e.from), g2o.index_of(e.to)) else {
            return Err(GraphError::UnknownVariable {
                factor: "BetweenPose",
                var: e.from.max(e.to).max(0) as usize,
                count: ids.len(),
            });
        };
        g.add_factor(BetweenPose {
            a: ids[a],
            b: ids[b],
            measured: e.measured,
            information: e.information,
        })?;
    }
    let mut any = false;
    for f in &g2o.fixed {
        if let Some(i) = g2o.index_of(*f) {
            g.set_fixed(ids[i], true);
            any = true;
        }
    }
    if !any && let Some(first) = ids.first() {
        g.set_fixed(*first, true);
    }
    Ok((g, ids))
}

/// Chordal initial values for a pose graph built by [`build_pose_graph`].
///
/// # Errors
///
/// As [`chordal_initialize`].
pub fn chordal_values(
    g2o: &G2oGraph,
    graph: &Graph,
    ids: &[VarId],
) -> Result<Vec<Pose3>, GraphError> {
    let poses: Vec<Pose3> = ids
        .iter()
        .map(|v| graph.pose(*v).unwrap_or_default())
        .collect();
    let anchored: Vec<bool> = ids.iter().map(|v| graph.is_fixed(*v)).collect();
    let mut edges = Vec::with_capacity(g2o.edges.len());
    for e in &g2o.edges {
        if let (Some(a), Some(b)) = (g2o.index_of(e.from), g2o.index_of(e.to)) {
            edges.push(ChordalEdge {
                from: a,
                to: b,
                measured: e.measured,
                information: e.information,
            });
        }
    }
    chordal_initialize(&poses, &anchored, &edges)
}

/// Read `input`, initialise, optimise, write `output` (optimised vertices, original edges).
///
/// # Errors
///
/// As [`solve_g2o_with`].
pub fn solve_g2o_cli(
    input: &Path,
    output: &Path,
    init: Init,
    solver: Method,
) -> Result<CliReport, GraphError> {
    let options = SolverOptions {
        method: solver,
        verbose: std::env::var_os("SEACHANGE_GRAPH_VERBOSE").is_some(),
        ..SolverOptions::default()
    };
    solve_g2o_with(input, output, init, &options)
}

/// [`solve_g2o_cli`] with explicit solver settings (e.g. GTSAM's stopping rule,
/// `relative_cost_tol = 1e-5`, for a like-for-like benchmark).
///
/// # Errors
///
/// [`GraphError::Io`] or [`GraphError::G2oParse`] reading `input`, the graph-building and
/// initialisation errors ([`build_pose_graph`], [`chordal_values`]), the solver's ([`solve()`])
/// and [`GraphError::Io`] writing `output`.
pub fn solve_g2o_with(
    input: &Path,
    output: &Path,
    init: Init,
    options: &SolverOptions,
) -> Result<CliReport, GraphError> {
    let solver = options.method;
    let g2o = read_g2o(input)?;
    let (mut graph, ids) = build_pose_graph(&g2o)?;
    let file_cost = crate::linear::total_cost(&graph, graph.values())?;
    let t0 = Instant::now();
    if init == Init::Chordal {
        let poses = chordal_values(&g2o, &graph, &ids)?;
        for (v, p) in ids.iter().zip(poses) {
            graph.set_value(*v, crate::graph::Value::Pose(p));
        }
    }
    let init_s = t0.elapsed().as_secs_f64();
    let rep = solve(&mut graph, options)?;
    let wall_s = t0.elapsed().as_secs_f64();
    let poses: Vec<Pose3> = ids
        .iter()
        .map(|v| graph.pose(*v).unwrap_or_default())
        .collect();
    write_g2o(output, &g2o, &poses)?;
    Ok(CliReport {
        vertices: g2o.vertices.len(),
        edges: g2o.edges.len(),
        init,
        method: solver,
        iterations: rep.iterations,
        file_cost,
        initial_cost: rep.initial_cost,
        final_cost: rep.final_cost,
        termination: rep.termination,
        init_s,
        solve_s: rep.wall_s,
        wall_s,
        timing: rep.timing,
        factor_nnz: rep.factor_nnz,
        factorizations: rep.factorizations,
    })
}
