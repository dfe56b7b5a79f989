//! The `slam` pipeline stage: one instance per session, reading that session's `ingest`
//! artifact (the validated bundle) and depending on its `navigation` artifact; writes
//! `navigation_slam.csv`, `submaps.csv`, `links.csv` and (with LBL) `beacons.csv`, published
//! to `sessions/<session>/`.

use crate::output;
use crate::slam::{SlamParams, run_slam};
use seachange_core::config::{ConfigDoc, ConfigError, SiteConfig};
use seachange_core::geodesy::LocalFrame;
use seachange_core::layout::{slam_beacons, slam_links, slam_submaps};
use seachange_core::params::{Allowed, Bound};
use seachange_core::stage::{
    Instance, NodeId, ParamDoc, Stage, StageContext, StageError, Warning, default_typed,
    resolve_typed,
};
use seachange_nav::NavParams;
use seachange_nav::params::PARAM_DOCS as NAV_PARAM_DOCS;

/// The slam stage.
#[derive(Debug, Clone, Copy, Default)]
pub struct SlamStage;

/// Documentation of every `[slam]` key.
pub const PARAM_DOCS: &[ParamDoc] = &[
    ParamDoc {
        key: "submaps.max_duration_s",
        unit: "s",
        help: "Maximum duration of a submap.",
        allowed: Allowed::positive(3600.0),
    },
    ParamDoc {
        key: "submaps.max_distance_m",
        unit: "m",
        help: "Maximum distance travelled inside a submap.",
        allowed: Allowed::positive(1000.0),
    },
    ParamDoc {
        key: "submaps.max_heading_change_deg",
        unit: "deg",
        help: "A heading change from the submap origin beyond this ends the submap (turns).",
        allowed: Allowed::positive(360.0),
    },
    ParamDoc {
        key: "submaps.max_sigma_growth_m",
        unit: "m",
        help: "Maximum growth of the horizontal dead-reckoning 1-sigma inside a submap.",
        allowed: Allowed::positive(100.0),
    },
    ParamDoc {
        key: "submaps.max_gap_s",
        unit: "s",
        help: "A gap between pings longer than this ends the submap.",
        allowed: Allowed::positive(3600.0),
    },
    ParamDoc {
        key: "submaps.split_at_dvl_dropouts",
        unit: "",
        help: "End submaps at DVL bottom-lock dropouts and bridge the dropouts' navigation (default true; false only to compare with the behaviour before).",
        allowed: Allowed::Bool,
    },
    ParamDoc {
        key: "submaps.max_dvl_gap_s",
        unit: "s",
        help: "A gap in the DVL records longer than this counts as a bottom-lock loss. Submaps end where a DVL dropout starts and where it ends; the dropout's pings are never registered and their navigation is bridged between the corrected states on both sides (docs/slam.md).",
        allowed: Allowed::positive(3600.0),
    },
    ParamDoc {
        key: "submaps.min_soundings",
        unit: "",
        help: "Submaps with fewer soundings are not registered (their pings are still corrected).",
        allowed: Allowed::count(1, 1_000_000_000),
    },
    ParamDoc {
        key: "submaps.cell_m",
        unit: "m",
        help: "Finest cell of the submap height field used for registration.",
        allowed: Allowed::closed(0.005, 10.0),
    },
    ParamDoc {
        key: "submaps.levels",
        unit: "",
        help: "Pyramid levels of the height field (each twice coarser); the coarsest is used for the global search.",
        allowed: Allowed::count(1, 6),
    },
    ParamDoc {
        key: "registration.search_radius_m",
        unit: "m",
        help: "Half-width of the exhaustive horizontal search around the current estimate.",
        allowed: Allowed::positive(50.0),
    },
    ParamDoc {
        key: "registration.max_iterations",
        unit: "",
        help: "Gauss-Newton iterations per pyramid level.",
        allowed: Allowed::count(1, 1000),
    },
    ParamDoc {
        key: "registration.huber_k",
        unit: "sigma",
        help: "Huber threshold of the height residuals in robust sigmas.",
        allowed: Allowed::positive(100.0),
    },
    ParamDoc {
        key: "registration.min_overlap_fraction",
        unit: "",
        help: "Reject links whose aligned overlap is below this fraction of the smaller submap.",
        allowed: Allowed::closed(0.0, 1.0),
    },
    ParamDoc {
        key: "registration.min_overlap_cells",
        unit: "",
        help: "Reject links with fewer overlapping finest cells.",
        allowed: Allowed::count(1, 1_000_000_000),
    },
    ParamDoc {
        key: "registration.max_residual_rms_m",
        unit: "m",
        help: "Reject links whose robust residual RMS after alignment exceeds this.",
        allowed: Allowed::positive(100.0),
    },
    ParamDoc {
        key: "registration.min_distinctiveness",
        unit: "",
        help: "Reject as ambiguous when (s2 - s1)/s2 of the best and second search minima is below this.",
        allowed: Allowed::Number {
            min: Bound::Closed(0.0),
            max: Bound::Open(1.0),
        },
    },
    ParamDoc {
        key: "registration.max_sigma_m",
        unit: "m",
        help: "Directions whose 1-sigma exceeds this are treated as unobserved (zero information).",
        allowed: Allowed::positive(1000.0),
    },
    ParamDoc {
        key: "registration.relative_eigen_floor",
        unit: "",
        help: "Information eigenvalues below this fraction of the largest are treated as unobserved.",
        allowed: Allowed::open(0.0, 1.0),
    },
    ParamDoc {
        key: "registration.fine_ambiguity_radius_m",
        unit: "m",
        help: "Half-width of a second ambiguity search at the finest level around the refined offset (0: off); catches pairs refined onto the wrong crest of short-wavelength texture that the coarse level aliases.",
        allowed: Allowed::closed(0.0, 20.0),
    },
    ParamDoc {
        key: "registration.min_sigma_m",
        unit: "m",
        help: "No direction of a link is reported more certain than this 1-sigma, or than the sonar's range noise (session.toml noise.range_m) if that is larger.",
        allowed: Allowed::positive(10.0),
    },
    ParamDoc {
        key: "registration.min_signal_to_noise",
        unit: "",
        help: "A direction is observed only when its terrain information exceeds this many standard deviations of that information on a featureless floor.",
        allowed: Allowed::closed(0.0, 1000.0),
    },
    ParamDoc {
        key: "registration.estimate_yaw",
        unit: "",
        help: "Estimate yaw from terrain (4-DoF links); by default links are 3-DoF translations and heading comes from the attitude sensor.",
        allowed: Allowed::Bool,
    },
    ParamDoc {
        key: "registration.gate_probability",
        unit: "",
        help: "Probability of the Mahalanobis gate against dead reckoning: a link is rejected when its squared Mahalanobis distance exceeds the exact chi-square quantile of this probability for the link's rank (any value in (0, 1); 0.999 → 13.82 at rank 2).",
        allowed: Allowed::PROBABILITY,
    },
    ParamDoc {
        key: "pairs.min_overlap_fraction",
        unit: "",
        help: "Candidate pairs need at least this footprint overlap under the current estimate.",
        allowed: Allowed::closed(0.0, 1.0),
    },
    ParamDoc {
        key: "pairs.sigma_multiplier",
        unit: "sigma",
        help: "Footprints are dilated by this many relative 1-sigma when testing overlap.",
        allowed: Allowed::closed(0.0, 100.0),
    },
    ParamDoc {
        key: "pairs.max_dilation_m",
        unit: "m",
        help: "Upper bound of the footprint dilation.",
        allowed: Allowed::closed(0.0, 1000.0),
    },
    ParamDoc {
        key: "max_rounds",
        unit: "",
        help: "Maximum register -> solve -> re-detect rounds (stops earlier when the link set is unchanged).",
        allowed: Allowed::count(1, 100),
    },
    ParamDoc {
        key: "link_kernel",
        unit: "",
        help: "Robust kernel of registration links: cauchy, huber, gnc or none.",
        allowed: Allowed::OneOf(&["cauchy", "huber", "gnc", "none"]),
    },
    ParamDoc {
        key: "link_kernel_scale",
        unit: "sigma",
        help: "Scale of the link kernel on the whitened residual.",
        allowed: Allowed::positive(1000.0),
    },
    ParamDoc {
        key: "use_usbl",
        unit: "",
        help: "Use USBL fixes as absolute position factors.",
        allowed: Allowed::Bool,
    },
    ParamDoc {
        key: "use_lbl",
        unit: "",
        help: "Use LBL ranges, with beacon positions estimated jointly from the session.toml prior.",
        allowed: Allowed::Bool,
    },
    ParamDoc {
        key: "absolute_kernel_scale",
        unit: "sigma",
        help: "Huber threshold of USBL and LBL factors.",
        allowed: Allowed::positive(1000.0),
    },
    ParamDoc {
        key: "usbl_gate_chi2",
        unit: "",
        help: "USBL fixes farther from the dead-reckoned track than this chi-square value (2 dof, horizontal; 13.82 = 99.9 %) are left out of the graph.",
        allowed: Allowed::positive(10_000.0),
    },
    ParamDoc {
        key: "alignment_uncertainty",
        unit: "",
        help: "Add to every 3-DoF link the offset uncertainty of a DVL yaw misalignment of 1-sigma = session.toml noise.heading_deg.",
        allowed: Allowed::Bool,
    },
    ParamDoc {
        key: "depth_gate_chi2",
        unit: "",
        help: "A registration is refused when its vertical offset disagrees with the dead-reckoned (pressure) depth difference of the two submap origins beyond this chi-square value (1 dof, the two origins' DR depth variances; 9 = 3 sigma): the clouds overlay at a depth the depth sensor contradicts, so it matched the wrong place. 0 = off.",
        allowed: Allowed::closed(0.0, 10_000.0),
    },
    ParamDoc {
        key: "solution_gate",
        unit: "",
        help: "After each solve, reject the accepted links whose residual at the solution is beyond the chi-square 99.73 % point of their rank (the robust kernel's outliers), worst first, and solve again.",
        allowed: Allowed::Bool,
    },
];

impl Stage for SlamStage {
    fn package(&self) -> &'static str {
        env!("CARGO_PKG_NAME")
    }
    fn name(&self) -> &'static str {
        "slam"
    }
    fn version(&self) -> u32 {
        18
    }
    fn about(&self) -> &'static str {
        "Submap SLAM: terrain-registered submaps + DR, USBL and LBL factors, solved per session."
    }
    fn section(&self) -> Option<&'static str> {
        Some("slam")
    }
    fn default_params(&self) -> serde_json::Value {
        default_typed::<SlamParams>()
    }
    fn param_docs(&self) -> &'static [ParamDoc] {
        PARAM_DOCS
    }
    fn resolve_params(&self, doc: &ConfigDoc) -> Result<serde_json::Value, ConfigError> {
        resolve_typed::<SlamParams>(doc, "slam", PARAM_DOCS)
    }
    fn instances(&self, site: &SiteConfig) -> Result<Vec<Instance>, ConfigError> {
        Ok(site
            .sessions
            .iter()
            .map(|s| {
                Instance::session(
                    s.name(),
                    vec![
                        NodeId::new("ingest", s.name()),
                        NodeId::new("navigation", s.name()),
                    ],
                    Vec::new(),
                )
            })
            .collect())
    }
    fn run(&self, ctx: &mut StageContext<'_>) -> Result<(), StageError> {
        let params: SlamParams = ctx.params()?;
        let session = ctx.session()?.name().to_string();
        let ingest = ctx.input("ingest")?;
        let _navigation = ctx.input("navigation")?;
        let bundle =
            seachange_survey::artifact::read_ingested(ingest).map_err(StageError::failed)?;
        let nav_json = resolve_typed::<NavParams>(&ctx.site.doc, "navigation", NAV_PARAM_DOCS)
            .map_err(|e| StageError::Params(e.to_string()))?;
        let nav_params: NavParams =
            serde_json::from_value(nav_json).map_err(|e| StageError::Params(e.to_string()))?;
        let frame = LocalFrame::new(ctx.site.site.origin_lat_deg, ctx.site.site.origin_lon_deg);
        let r = run_slam(&bundle, &frame, &nav_params, &params).map_err(StageError::failed)?;
        let dir = ctx.artifact_dir.to_path_buf();
        r.navigation
            .write_csv(&dir.join(seachange_core::methods::SLAM.nav_file))?;
        output::write_submaps(&dir.join(slam_submaps::FILE), &r)?;
        output::write_links(&dir.join(slam_links::FILE), &r)?;
        let mut files = vec![
            seachange_core::methods::SLAM.nav_file,
            slam_submaps::FILE,
            slam_links::FILE,
        ];
        if bundle.lbl.is_some() && !r.beacons.is_empty() {
            output::write_beacons(&dir.join(slam_beacons::FILE), &r)?;
            files.push(slam_beacons::FILE);
        }
        for f in files {
            ctx.publish(f, &format!("sessions/{session}/{f}"));
        }
        let accepted = r.links.iter().filter(|l| l.registration.accepted()).count();
        let rejected = r.links.len() - accepted;
        let registrable = r.submaps.iter().filter(|m| m.surface.is_some()).count();
        if registrable < r.submaps.len() {
            ctx.warn(Warning::new(
                "submaps_not_registrable",
                format!(
                    "{} of {} submaps have fewer than {} soundings and are not registered",
                    r.submaps.len() - registrable,
                    r.submaps.len(),
                    params.submaps.min_soundings
                ),
            ));
        }
        if accepted == 0 {
            ctx.warn(Warning::new(
                "no_links",
                "no registration link was accepted: the SLAM solution is dead reckoning plus USBL/LBL",
            ));
        }
        if let Some(s) = &r.solve
            && !s.termination.converged()
        {
            ctx.warn(Warning::new(
                "solver_not_converged",
                format!("graph solver stopped with {:?}", s.termination),
            ));
        }
        ctx.summary("pings", serde_json::json!(bundle.pings.len()));
        ctx.summary("soundings", serde_json::json!(bundle.pings.soundings()));
        ctx.summary("submaps", serde_json::json!(r.submaps.len()));
        ctx.summary("links_accepted", serde_json::json!(accepted));
        ctx.summary("links_rejected", serde_json::json!(rejected));
        let reports = crate::dropouts::reports(&r.dropouts, &r.navigation, &r.dead_reckoning);
        ctx.summary("dvl_dropouts", serde_json::json!(reports));
        ctx.summary("usbl_used", serde_json::json!(r.usbl_used));
        ctx.summary("usbl_rejected", serde_json::json!(r.usbl_rejected));
        if r.dvl_misalignment_deg.is_finite() {
            ctx.summary(
                "dvl_misalignment_suggested_deg",
                serde_json::json!([r.dvl_misalignment_deg, r.dvl_misalignment_sigma_deg]),
            );
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    #[test]
    fn params_resolve_with_defaults_and_reject_unknown_keys() {
        let st = SlamStage;
        let doc = ConfigDoc::from_text(
            Path::new("c.toml"),
            "[slam.submaps]\nmax_distance_m = 8.0\n",
        );
        let v = st.resolve_params(&doc).unwrap();
        assert_eq!(v["submaps"]["max_distance_m"], 8.0);
        assert_eq!(v["registration"]["search_radius_m"], 3.0);
        let bad = ConfigDoc::from_text(
            Path::new("c.toml"),
            "[slam.submaps]\nmax_distanse_m = 8.0\n",
        );
        assert!(st.resolve_params(&bad).is_err());
        let bad = ConfigDoc::from_text(Path::new("c.toml"), "[slam.submaps]\ncell_m = -1.0\n");
        assert!(
            st.resolve_params(&bad)
                .unwrap_err()
                .to_string()
                .contains("cell_m")
        );
    }

    #[test]
    fn every_default_key_is_documented() {
        let v = SlamStage.default_params();
        let mut keys = Vec::new();
        if let Some(m) = v.as_object() {
            for (k, x) in m {
                match x.as_object() {
                    Some(inner) => keys.extend(inner.keys().map(|i| format!("{k}.{i}"))),
                    None => keys.push(k.clone()),
                }
            }
        }
        for k in &keys {
            assert!(
                PARAM_DOCS.iter().any(|d| d.key == k),
                "undocumented key {k}"
            );
        }
        assert_eq!(keys.len(), PARAM_DOCS.len());
    }
}
