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
    #[error("sparse linear algebra failed: {0}")]
    Linear(String),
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
