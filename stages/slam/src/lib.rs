//! Submap SLAM: georeferencing, submaps, terrain registration, graph assembly and solve.
