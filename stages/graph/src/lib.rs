//! Factor-graph solver: sparse Levenberg-Marquardt on faer, factors, robust kernels, marginals, g2o.
