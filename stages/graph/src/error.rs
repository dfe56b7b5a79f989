//! Errors of the graph solver.

use std::path::PathBuf;

/// Everything that can go wrong while building, solving or reading a graph.
#[derive(Debug, thiserror::Error)]
pub enum GraphError {
    /// A factor refers to a variable id that does not exist.
    #[error(
        "factor `{factor}` refers to variable {var}, but the graph has only {count} variables; add the variable before the factor"
    )]
    UnknownVariable {
        /// Factor type.
        factor: &'static str,
        /// Offending id.
        var: usize,
        /// Number of variables in the graph.
        count: usize,
    },
    /// A factor connects a variable of the wrong kind.
    #[error("factor `{factor}` expects variable {var} to be a {expected}, but it is a {found}")]
    WrongKind {
        /// Factor type.
        factor: &'static str,
        /// Offending id.
        var: usize,
        /// Expected kind.
        expected: &'static str,
        /// Actual kind.
        found: &'static str,
    },
    /// A covariance or information matrix is unusable.
    #[error(
        "factor `{factor}`: {what}; supply a symmetric positive (semi-)definite matrix with finite entries"
    )]
    BadNoise {
        /// Factor type.
        factor: &'static str,
        /// Description.
        what: String,
    },
    /// A non-finite value appeared in a residual or Jacobian.
    #[error(
        "factor {factor_id} (`{factor}`) produced a non-finite residual or Jacobian; check its inputs and the initial values"
    )]
    NonFinite {
        /// Factor index.
        factor_id: usize,
        /// Factor type.
        factor: &'static str,
    },
    /// The graph has nothing to optimise.
    #[error("the graph has no free variables or no factors")]
    Empty,
    /// The normal equations could not be factorised.
    #[error(
        "normal equations are not positive definite ({detail}); the problem is under-constrained — add a prior or fix a variable (gauge freedom)"
    )]
    Singular {
        /// Details from the factorisation.
        detail: String,
    },
    /// A sparse-linear-algebra failure that is not a numerical one.
    #[error(transparent)]
    Linear(#[from] LinearError),
    /// Variable requested for marginals is unknown.
    #[error("marginals requested for variable {var}, but the graph has only {count} variables")]
    MarginalVariable {
        /// Offending id.
        var: usize,
        /// Number of variables.
        count: usize,
    },
    /// Reading or parsing a g2o file failed.
    #[error("{path}:{line}: {message}")]
    G2oParse {
        /// File.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong and how to fix it.
        message: String,
    },
    /// File I/O.
    #[error("{path}: {source}")]
    Io {
        /// File.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
}

/// A sparse-linear-algebra failure that is not a numerical one ([`GraphError::Linear`]): the
/// structure of a system could not be built or analysed, or an internal invariant broke.
#[derive(Debug, thiserror::Error)]
pub enum LinearError {
    /// faer's fill-reducing (AMD) ordering of the normal equations' block pattern failed.
    #[error(
        "fill-reducing (AMD) ordering of the normal equations ({blocks} variable blocks) failed: {source}; the graph is too large for the index type or memory ran out — solve a smaller graph or free memory"
    )]
    Ordering {
        /// Free variables (blocks) ordered.
        blocks: usize,
        /// faer's error.
        #[source]
        source: faer::sparse::FaerError,
    },
    /// faer's symbolic Cholesky analysis of the normal equations failed.
    #[error(
        "symbolic Cholesky analysis of the {dim}×{dim} normal equations failed: {source}; the graph is too large for the index type or memory ran out — solve a smaller graph or free memory"
    )]
    Symbolic {
        /// Scalar unknowns.
        dim: usize,
        /// faer's error.
        #[source]
        source: faer::sparse::FaerError,
    },
    /// The chordal initialisation's rotation system could not be assembled.
    #[error(
        "chordal initialisation: assembling its {dim}×{dim} rotation system failed: {source}; check that every edge's pose indices are in range, or free memory"
    )]
    ChordalSystem {
        /// Scalar unknowns.
        dim: usize,
        /// faer's error.
        #[source]
        source: faer::sparse::CreationError,
    },
    /// The chordal initialisation was given no anchor (or anchor flags that do not match).
    #[error(
        "chordal initialisation needs at least one anchored pose, got {flags} anchor flags ({anchored} set) for {poses} poses; give one flag per pose and anchor at least one pose per connected component"
    )]
    NoAnchor {
        /// Poses.
        poses: usize,
        /// Anchor flags given.
        flags: usize,
        /// Flags set.
        anchored: usize,
    },
    /// A right-hand side of the wrong length was passed to a solve (a bug).
    #[error(
        "internal: a right-hand side of {len} values was passed for {n} unknowns × {k} columns; this is a bug, please report it"
    )]
    RhsLength {
        /// Values given.
        len: usize,
        /// Unknowns.
        n: usize,
        /// Columns.
        k: usize,
    },
    /// A factor's block is missing from the normal equations' sparsity pattern (a bug).
    #[error(
        "internal: block (variable {row_var}, variable {col_var}) is not in the normal equations' sparsity pattern; this is a bug, please report it with the graph"
    )]
    PatternMiss {
        /// Row variable.
        row_var: usize,
        /// Column variable.
        col_var: usize,
    },
    /// A requested marginal was not computed (a bug).
    #[error(
        "internal: the marginal of variable {var} was not computed; this is a bug, please report it with the graph"
    )]
    MarginalMissing {
        /// Variable id.
        var: usize,
    },
}
