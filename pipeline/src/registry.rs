//! The stages this build of seachange knows, in pipeline order. This is the only place that
//! names concrete stages; the engine sees them through the `Stage` trait alone.

use seachange_core::stage::Stage;

/// All stages, in the order simulate → ingest → navigation → SLAM → merge → grids → matchability → change → export → report.
pub fn default_stages() -> Vec<Box<dyn Stage>> {
    vec![
        Box::new(seachange_sim::SimulateStage),
        Box::new(seachange_survey::stage::IngestStage),
        Box::new(seachange_nav::stage::NavigationStage),
        Box::new(seachange_slam::SlamStage),
        Box::new(seachange_merge::MergeStage),
        Box::new(seachange_grid::stage::GridStage),
        Box::new(seachange_matchability::MatchabilityStage),
        Box::new(seachange_change::ChangeStage),
        Box::new(seachange_export::ExportStage),
        Box::new(seachange_report::ReportStage),
    ]
}
