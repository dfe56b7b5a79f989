//! The `navigation` pipeline stage: per session, DR and aided solutions at ping times, the
//! Φ-diagonal table and the depth corrections.

use crate::params::PARAM_DOCS;
use crate::{Mode, NavParams, NavSolution, navtable, phi_table, run_navigation};
use seachange_core::config::{ConfigDoc, ConfigError, SiteConfig};
use seachange_core::geodesy::LocalFrame;
use seachange_core::stage::{
    Instance, NodeId, ParamDoc, Stage, StageContext, StageError, default_typed, resolve_typed,
};
use serde_json::json;
use std::io::Write;

/// The navigation stage.
#[derive(Debug, Clone, Copy, Default)]
pub struct NavigationStage;

/// Files written into the artifact folder.
pub const DR_FILE: &str = seachange_core::methods::DR.nav_file;
/// Aided solution file.
pub const AIDED_FILE: &str = seachange_core::methods::AIDED.nav_file;
/// Φ-diagonal table file.
pub const PHI_FILE: &str = "phi_diagonal.csv";
/// Depth corrections over time.
pub const DEPTH_FILE: &str = "depth_corrections.csv";

fn write_depth_csv(sol: &NavSolution, path: &std::path::Path) -> Result<(), StageError> {
    let d = &sol.depth;
    seachange_core::atomic::write_atomic_with(path, |w| {
        writeln!(
            w,
            "time,depth_m,sensor_depth_m,barometric_m,tide_m,density_m,lever_arm_m"
        )?;
        for i in 0..d.time_s.len() {
            writeln!(
                w,
                "{},{},{},{},{},{},{}",
                d.time_s[i],
                d.depth_m[i],
                d.sensor_depth_m[i],
                d.barometric_m[i],
                d.tide_m[i],
                d.density_m[i],
                d.lever_arm_m[i]
            )?;
        }
        Ok(())
    })?;
    Ok(())
}

impl Stage for NavigationStage {
    fn package(&self) -> &'static str {
        env!("CARGO_PKG_NAME")
    }
    fn name(&self) -> &'static str {
        "navigation"
    }

    fn version(&self) -> u32 {
        4
    }

    fn about(&self) -> &'static str {
        "depth from pressure, dead-reckoning EKF and USBL/LBL-aided RTS smoother at ping times"
    }

    fn section(&self) -> Option<&'static str> {
        Some("navigation")
    }

    fn default_params(&self) -> serde_json::Value {
        default_typed::<NavParams>()
    }

    fn param_docs(&self) -> &'static [ParamDoc] {
        PARAM_DOCS
    }

    fn resolve_params(&self, doc: &ConfigDoc) -> Result<serde_json::Value, ConfigError> {
        resolve_typed::<NavParams>(doc, "navigation", PARAM_DOCS)
    }

    fn instances(&self, site: &SiteConfig) -> Result<Vec<Instance>, ConfigError> {
        Ok(site
            .sessions
            .iter()
            .map(|s| Instance::session(s.name(), vec![NodeId::new("ingest", s.name())], vec![]))
            .collect())
    }

    fn run(&self, ctx: &mut StageContext<'_>) -> Result<(), StageError> {
        let session = ctx.session()?.name().to_string();
        let params: NavParams = ctx.params()?;
        let dir = ctx.input("ingest")?;
        ctx.progress(0, 4);
        let bundle = seachange_survey::artifact::read_ingested(dir).map_err(StageError::failed)?;
        let frame = LocalFrame::new(ctx.site.site.origin_lat_deg, ctx.site.site.origin_lon_deg);
        // The DR and aided filters and the Φ table are independent runs over the bundle.
        let (dr, (aided, table)) = rayon::join(
            || run_navigation(&bundle, &frame, &params, Mode::Dr),
            || {
                rayon::join(
                    || run_navigation(&bundle, &frame, &params, Mode::Aided),
                    || phi_table(&bundle, &frame, &params, &params.phi_table_intervals_s),
                )
            },
        );
        let (dr, aided, table) = (
            dr.map_err(StageError::failed)?,
            aided.map_err(StageError::failed)?,
            table.map_err(StageError::failed)?,
        );
        ctx.progress(2, 4);
        let art = ctx.artifact_dir;
        navtable(&dr).write_csv(&art.join(DR_FILE))?;
        navtable(&aided).write_csv(&art.join(AIDED_FILE))?;
        write_depth_csv(&dr, &art.join(DEPTH_FILE))?;
        seachange_core::atomic::write_atomic(&art.join(PHI_FILE), table.to_csv().as_bytes())?;
        ctx.progress(3, 4);
        for f in [DR_FILE, AIDED_FILE, PHI_FILE] {
            ctx.publish(f, &format!("sessions/{session}/{f}"));
        }
        // Warnings: the DR run's (depth fallbacks, dropouts) plus the aided-only ones.
        let mut seen = Vec::new();
        for w in dr.warnings.iter().chain(aided.warnings.iter()) {
            if !seen.contains(&w.code) {
                seen.push(w.code.clone());
                ctx.warn(w.clone());
            }
        }
        let d = &dr.depth;
        ctx.summary(
            "navigation",
            json!({
                "outliers_rejected": {
                    "usbl": aided.stats.usbl_rejected,
                    "lbl": aided.stats.lbl_rejected,
                },
                "used": {
                    "attitude": dr.stats.attitude_used,
                    "dvl": dr.stats.dvl_used,
                    "depth": dr.stats.depth_used,
                    "usbl": aided.stats.usbl_used,
                    "lbl": aided.stats.lbl_used,
                },
                "dvl_no_bottom_lock": dr.stats.dvl_no_bottom_lock,
                "longest_dvl_gap_s": dr.stats.longest_dvl_gap_s,
                "initial_usbl_fixes": dr.stats.init_usbl_fixes,
                "depth_corrections_m": {
                    "barometric": d.barometric_range,
                    "tide": d.tide_range,
                    "density": d.density_range,
                    "lever_arm": d.lever_arm_range,
                },
            }),
        );
        ctx.progress(4, 4);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use seachange_core::navtable::NavTable;
    use std::path::{Path, PathBuf};

    fn site(dir: &Path) -> SiteConfig {
        let text = r#"
[site]
name = "t"
origin_lat_deg = 27.52
origin_lon_deg = -93.47
crs = "EPSG:32615"

[[sessions]]
name = "s1"
path = "bundle"
epoch = "pre"

[navigation]
phi_table_intervals_s = [1.0, 10.0]

[output]
dir = "out"
"#;
        SiteConfig::from_doc(&ConfigDoc::from_text(&dir.join("site.toml"), text)).unwrap()
    }

    #[test]
    fn stage_runs_on_an_ingested_bundle() {
        let d = tempfile::tempdir().unwrap();
        let site = site(d.path());
        let st = NavigationStage;
        let inst = st.instances(&site).unwrap();
        assert_eq!(inst.len(), 1);
        assert_eq!(inst[0].inputs, vec![NodeId::new("ingest", "s1")]);
        let params = st.resolve_params(&site.doc).unwrap();
        assert_eq!(params["phi_table_intervals_s"], json!([1.0, 10.0]));
        // bad key → error naming it
        let bad = ConfigDoc::from_text(
            &d.path().join("b.toml"),
            "[navigation]\ngate_chi2_usb = 3\n",
        );
        assert!(
            st.resolve_params(&bad)
                .unwrap_err()
                .to_string()
                .contains("gate_chi2_usb")
        );

        let (bundle, _) =
            seachange_nav_testkit::synth::generate(&seachange_nav_testkit::synth::SynthConfig {
                duration_s: 120.0,
                ..Default::default()
            });
        let ing = d.path().join("ingest");
        std::fs::create_dir_all(&ing).unwrap();
        seachange_survey::artifact::write_ingested(&bundle, &ing, &d.path().join("bundle"))
            .unwrap();
        let art = d.path().join("art");
        std::fs::create_dir_all(&art).unwrap();
        let inputs: Vec<(NodeId, PathBuf)> = vec![(NodeId::new("ingest", "s1"), ing)];
        let session = &site.sessions[0];
        let progress = |_: u64, _: u64| {};
        let mut ctx = StageContext::new(
            &site,
            "s1",
            Some(session),
            &params,
            &inputs,
            &[],
            &art,
            &progress,
        );
        st.run(&mut ctx).unwrap();
        let rec = ctx.into_record();
        let dr = NavTable::read_csv(&art.join(DR_FILE)).unwrap();
        let ai = NavTable::read_csv(&art.join(AIDED_FILE)).unwrap();
        assert_eq!(dr.len(), bundle.pings.len());
        assert_eq!(ai.len(), bundle.pings.len());
        let phi = std::fs::read_to_string(art.join(PHI_FILE)).unwrap();
        assert_eq!(phi.lines().count(), 3);
        assert!(art.join(DEPTH_FILE).exists());
        assert_eq!(rec.publish.len(), 3);
        assert_eq!(rec.publish[0].to, "sessions/s1/navigation_dr.csv");
        let nav = &rec.summary["navigation"];
        assert!(nav["outliers_rejected"]["usbl"].as_u64().is_some());
        assert!(
            nav["depth_corrections_m"]["tide"]["min_m"]
                .as_f64()
                .unwrap()
                < 0.0
        );
    }
}
