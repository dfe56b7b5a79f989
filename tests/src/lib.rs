//! Workspace-level end-to-end tests on simulated surveys.
