//! The `matchability` stage: one node per session after its grid. It finds the session's
//! `bathymetry_<method>.tif` in the grid artifact's manifest (its `publish` list), takes the
//! residual σ from the session's SLAM links, and writes `matchability.tif` and the per-submap
//! table `matchability_<method>.csv`, published to `sessions/<s>/`.

use crate::information_view::{
    InformationSummary, LinkModel, RigidModes, information_view, read_accepted_links,
    write_information_csv,
};
use crate::links::accepted_residual_rms;
use crate::map::matchability_map;
use crate::metrics::Model;
use crate::output::write_map;
use crate::params::{MatchabilityParams, PARAM_DOCS};
use crate::source::read_heights;
use crate::submaps::{SubmapRow, score_submaps, write_submaps_csv};
use crate::summary::summarise_map;
use crate::window::{DepthRaster, WindowLattice};
use seachange_core::config::{ConfigDoc, ConfigError, SiteConfig};
use seachange_core::geodesy::LocalFrame;
use seachange_core::layout::{slam_links, slam_submaps};
use seachange_core::navtable::NavTable;
use seachange_core::stage::{
    Instance, Manifest, NodeId, ParamDoc, Stage, StageContext, StageError, Warning, default_typed,
    resolve_checked,
};
use seachange_grid::ProjectedFrame;
use seachange_grid::submaps::read_submaps_csv;
use seachange_survey::artifact::ingested_bundle_dir;
use std::path::{Path, PathBuf};

/// The navigation stage's dead-reckoning table.
const DR_FILE: &str = seachange_core::methods::DR.nav_file;

/// The matchability stage.
#[derive(Debug, Clone, Copy, Default)]
pub struct MatchabilityStage;

/// The artifact file the grid node published as `…/<name>`, if any.
fn published(dir: &Path, name: &str) -> Result<Option<PathBuf>, StageError> {
    let m = Manifest::read(dir).map_err(StageError::failed)?;
    Ok(m.record
        .publish
        .into_iter()
        .find(|p| p.from.rsplit('/').next() == Some(name))
        .map(|p| dir.join(p.from)))
}

/// The residual σ, where it came from, and the accepted links counted.
fn residual_sigma(
    ctx: &StageContext<'_>,
    p: &MatchabilityParams,
) -> Result<(f64, &'static str, usize), StageError> {
    let links = ctx.input("slam")?.join(slam_links::FILE);
    if !p.residual_sigma_from_links || !links.is_file() {
        return Ok((p.residual_sigma_m, "parameter", 0));
    }
    match accepted_residual_rms(&links).map_err(StageError::failed)? {
        (Some(m), n) if n >= p.min_links => Ok((m, "links", n)),
        (_, n) => Ok((p.residual_sigma_m, "parameter", n)),
    }
}

/// Score every submap's window and write `matchability_<method>.csv`; the rows written.
fn submap_table(
    ctx: &mut StageContext<'_>,
    raster: &DepthRaster<'_>,
    model: &Model,
    session: &str,
) -> Result<Vec<SubmapRow>, StageError> {
    let slam = ctx.input("slam")?;
    let (spans_path, nav_path) = (
        slam.join(slam_submaps::FILE),
        slam.join(seachange_core::methods::SLAM.nav_file),
    );
    if !(spans_path.is_file() && nav_path.is_file()) {
        ctx.warn(Warning::new(
            "matchability_no_submaps",
            format!(
                "session {session}: no {} or navigation_slam.csv; no per-submap table",
                slam_submaps::FILE
            ),
        ));
        return Ok(Vec::new());
    }
    let spans = read_submaps_csv(&spans_path).map_err(StageError::failed)?;
    let nav = NavTable::read_csv(&nav_path).map_err(StageError::failed)?;
    let site = &ctx.site.site;
    let reach = model.params.window_m;
    let ext = nav.north_m.iter().zip(&nav.east_m).fold(
        [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ],
        |x, (&n, &e)| [x[0].min(n), x[1].min(e), x[2].max(n), x[3].max(e)],
    );
    let ext = [
        ext[0] - reach,
        ext[1] - reach,
        ext[2] + reach,
        ext[3] + reach,
    ];
    if !ext.iter().all(|v| v.is_finite()) {
        return Ok(Vec::new());
    }
    let local = LocalFrame::new(site.origin_lat_deg, site.origin_lon_deg);
    let frame = ProjectedFrame::fit(&local, &site.crs, ext).map_err(StageError::failed)?;
    let rows = score_submaps(
        &spans,
        &nav,
        &|n, e| frame.to_projected(n, e),
        raster,
        model,
    );
    let name = format!("matchability_{}.csv", model.params.method);
    write_submaps_csv(&ctx.artifact_dir.join(&name), &rows).map_err(StageError::failed)?;
    ctx.publish(&name, &format!("sessions/{session}/{name}"));
    Ok(rows)
}

/// The true trajectory of the session's bundle, when it is simulated.
fn truth_trajectory(
    ctx: &mut StageContext<'_>,
    session: &str,
) -> Result<Option<NavTable>, StageError> {
    let Ok(bundle) = ingested_bundle_dir(ctx.input("ingest")?) else {
        return Ok(None);
    };
    let dir = bundle.join("truth");
    if !dir.is_dir() {
        return Ok(None);
    }
    match seachange_sim::Truth::read(&dir) {
        Ok(t) => Ok(Some(t.trajectory)),
        Err(e) => {
            ctx.warn(Warning::new(
                "matchability_truth_unreadable",
                format!(
                    "session {session}: {}: {e}; no errors in the information view",
                    dir.display()
                ),
            ));
            Ok(None)
        }
    }
}

/// Slam's link noise parameters for this session: the smallest 1-σ a link reports (its
/// `[slam]` registration floor or the sonar range noise,
/// [`seachange_slam::slam::link_sigma_floor_m`]), the DVL yaw-misalignment 1-σ
/// ([`seachange_slam::slam::link_misalignment_sigma_rad`]), and the session-wide rotation
/// (heading σ and misalignment σ in quadrature) and scale (`noise.dvl_scale`) no link observes.
fn link_noise(ctx: &StageContext<'_>) -> Result<(f64, f64, RigidModes), StageError> {
    let v = seachange_slam::SlamStage
        .resolve_params(&ctx.site.doc)
        .map_err(|e| StageError::Params(e.to_string()))?;
    let slam: seachange_slam::slam::SlamParams =
        serde_json::from_value(v).map_err(|e| StageError::Params(e.to_string()))?;
    let noise = seachange_survey::artifact::read_ingested_meta(ctx.input("ingest")?)
        .map_err(StageError::failed)?
        .noise;
    let misalignment = seachange_slam::slam::link_misalignment_sigma_rad(&slam, noise.heading_deg);
    let modes = RigidModes {
        rotation_sigma_rad: noise.heading_deg.to_radians().hypot(misalignment),
        scale_sigma: noise.dvl_scale,
    };
    Ok((
        seachange_slam::slam::link_sigma_floor_m(&slam, noise.range_m),
        misalignment,
        modes,
    ))
}

/// The information view (`information_<method>.csv`) of the session; its summary.
fn information_table(
    ctx: &mut StageContext<'_>,
    windows: &[SubmapRow],
    raster: &DepthRaster<'_>,
    model: &Model,
    session: &str,
) -> Result<Option<InformationSummary>, StageError> {
    let slam = ctx.input("slam")?;
    let (links_path, slam_path) = (
        slam.join(slam_links::FILE),
        slam.join(seachange_core::methods::SLAM.nav_file),
    );
    let dr_path = ctx.input("navigation")?.join(DR_FILE);
    if windows.is_empty() || !(links_path.is_file() && dr_path.is_file()) {
        return Ok(None);
    }
    let links = read_accepted_links(&links_path).map_err(StageError::failed)?;
    let slam_nav = NavTable::read_csv(&slam_path).map_err(StageError::failed)?;
    let dr = NavTable::read_csv(&dr_path).map_err(StageError::failed)?;
    let truth = truth_trajectory(ctx, session)?;
    let cell_m = model.params.cell_m.max(raster.spec.cell_m);
    let side = WindowLattice::new(0.0, 0.0, model.params.window_m, cell_m).cells as f64;
    let (sigma_floor_m, misalignment_sigma_rad, rigid_modes) = link_noise(ctx)?;
    let link_model = LinkModel {
        dr: &dr,
        sigma_floor_m,
        window_cells: side * side,
        misalignment_sigma_rad,
        rigid_modes,
    };
    let (rows, summary) = information_view(windows, &links, &link_model, &slam_nav, truth.as_ref())
        .map_err(StageError::failed)?;
    let name = format!("information_{}.csv", model.params.method);
    write_information_csv(&ctx.artifact_dir.join(&name), &rows).map_err(StageError::failed)?;
    ctx.publish(&name, &format!("sessions/{session}/{name}"));
    Ok(Some(summary))
}

impl Stage for MatchabilityStage {
    fn name(&self) -> &'static str {
        "matchability"
    }
    fn version(&self) -> u32 {
        4
    }
    fn package(&self) -> &'static str {
        env!("CARGO_PKG_NAME")
    }
    fn about(&self) -> &'static str {
        "Terrain matchability per session: predicted registration 1-sigma per direction, z-variance, rugosity and ambiguity of submap-sized windows (matchability.tif) and of each submap; the information view (predicted SLAM sigma per submap)"
    }
    fn section(&self) -> Option<&'static str> {
        Some("matchability")
    }
    fn default_params(&self) -> serde_json::Value {
        default_typed::<MatchabilityParams>()
    }
    fn param_docs(&self) -> &'static [ParamDoc] {
        PARAM_DOCS
    }
    fn resolve_params(&self, doc: &ConfigDoc) -> Result<serde_json::Value, ConfigError> {
        resolve_checked::<MatchabilityParams, _>(doc, "matchability", PARAM_DOCS, |p| p.check())
    }
    fn instances(&self, site: &SiteConfig) -> Result<Vec<Instance>, ConfigError> {
        Ok(site
            .sessions
            .iter()
            .map(|s| {
                let n = s.name();
                Instance::session(
                    n,
                    vec![
                        NodeId::new("ingest", n),
                        NodeId::new("navigation", n),
                        NodeId::new("slam", n),
                        NodeId::new("grid", n),
                    ],
                    Vec::new(),
                )
            })
            .collect())
    }
    fn run(&self, ctx: &mut StageContext<'_>) -> Result<(), StageError> {
        let p: MatchabilityParams = ctx.params()?;
        p.check().map_err(StageError::Params)?;
        let session = ctx.session()?.name().to_string();
        let tif = seachange_core::layout::products::bathymetry_tif(&p.method);
        let Some(grid) = published(ctx.input("grid")?, &tif)? else {
            ctx.warn(Warning::new(
                "matchability_no_grid",
                format!("session {session}: the grid stage wrote no {tif}; no matchability map"),
            ));
            return Ok(());
        };
        let (sigma, source, links) = residual_sigma(ctx, &p)?;
        let src = read_heights(&grid).map_err(StageError::failed)?;
        let raster = DepthRaster {
            spec: src.meta.spec,
            depth_m: &src.heights_m,
        };
        let model = Model::new(&p, sigma);
        let map = matchability_map(&raster, &model).map_err(StageError::failed)?;
        let out = ctx
            .artifact_dir
            .join(seachange_core::layout::products::MATCHABILITY_TIF);
        write_map(&out, &map, &ctx.site.site.crs, &src.meta.crs_wkt).map_err(StageError::failed)?;
        ctx.publish(
            "matchability.tif",
            &format!("sessions/{session}/matchability.tif"),
        );
        let windows = submap_table(ctx, &raster, &model, &session)?;
        let information = information_table(ctx, &windows, &raster, &model, &session)?;
        let mut summary =
            serde_json::to_value(summarise_map(&map, sigma)).map_err(StageError::failed)?;
        if let Some(o) = summary.as_object_mut() {
            o.insert("method".into(), p.method.clone().into());
            o.insert("residual_sigma_source".into(), source.into());
            o.insert("accepted_links".into(), links.into());
            o.insert("submaps".into(), windows.len().into());
            if let Some(i) = information {
                o.insert(
                    "information".into(),
                    serde_json::to_value(i).map_err(StageError::failed)?,
                );
            }
        }
        ctx.summary("matchability", summary);
        Ok(())
    }
}
