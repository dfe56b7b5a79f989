//! Navigation: depth from pressure, 12-state DR EKF, aided RTS smoother, conditional DR factors.
