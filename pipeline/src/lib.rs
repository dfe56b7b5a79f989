//! The pipeline engine and CLI.
