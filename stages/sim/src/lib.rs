//! Survey simulator with ground truth: terrain, trajectory, sensors, multibeam ray casting.
