//! The stages this build of seachange knows, in pipeline order. This is the only place that
//! names concrete stages; the engine sees them through the `Stage` trait alone.

use seachange_core::stage::Stage;

/// All stages, in the order ingest → navigation → SLAM → grids → report.
pub fn default_stages() -> Vec<Box<dyn Stage>> {
    vec![]
}
