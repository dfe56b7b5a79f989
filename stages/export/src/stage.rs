//! The `export` stage: one site node after the grids and change maps. It reads the grid and
//! change artifacts' manifests to find every published bathymetry and difference GeoTIFF, and
//! writes beside each (same output folder) its BAG, hillshade and contours, then `site.qgs` at the
//! root of the output folder.

use crate::link_layers::{LinkLayer, write_link_layers};
use crate::params::{ExportParams, PARAM_DOCS};
use crate::products::{GridJob, GridProducts, export_grid};
use crate::project::{ChangeLayer, TrackLayer, groups};
use crate::qgis::project_xml;
use crate::{ExportError, date::utc_date_time};
use rayon::prelude::*;
use seachange_core::change_pairs::SERIES_SCOPE;
use seachange_core::config::{ConfigDoc, ConfigError, SiteConfig};
use seachange_core::geodesy::LocalFrame;
use seachange_core::methods::{DR, NAV_METHODS, SITE_METHOD_SEPARATOR, epoch_grid_scope};
use seachange_core::navtable::NavTable;
use seachange_core::stage::{
    Instance, Manifest, NodeId, ParamDoc, Stage, StageContext, StageError, default_typed,
    resolve_typed,
};
use std::collections::BTreeMap;
use std::path::Path;

/// The export stage.
#[derive(Debug, Clone, Copy, Default)]
pub struct ExportStage;

/// Every session's DR navigation (read once: its first ping dates the surfaces, and it is the
/// `dr` trajectory).
fn dr_tables(ctx: &StageContext<'_>) -> Result<BTreeMap<String, NavTable>, StageError> {
    let mut out = BTreeMap::new();
    for (scope, dir) in ctx.inputs_of("navigation") {
        let nav = NavTable::read_csv(&dir.join(seachange_core::methods::DR.nav_file))
            .map_err(StageError::failed)?;
        out.insert(scope.to_string(), nav);
    }
    Ok(out)
}

/// The first ping time (UNIX s) of every session.
fn first_pings(dr: &BTreeMap<String, NavTable>) -> BTreeMap<String, f64> {
    dr.iter()
        .map(|(s, nav)| {
            let t = nav.time_s.iter().copied().fold(f64::INFINITY, f64::min);
            (s.clone(), t)
        })
        .collect()
}

/// Sessions a grid scope is made of: `s`, `s@<method>` → s; `<epoch>@epoch` → the epoch's.
fn sessions_of(site: &SiteConfig, scope: &str) -> Vec<String> {
    match scope.split_once(SITE_METHOD_SEPARATOR) {
        Some((e, "epoch")) => site
            .epoch_sessions(e)
            .iter()
            .map(|s| s.name().to_string())
            .collect(),
        Some((s, _)) => vec![s.to_string()],
        None => vec![scope.to_string()],
    }
}

/// Published files of an artifact whose name is `<prefix><method>.tif`: (from, to, method).
fn published_tifs(dir: &Path, prefix: &str) -> Result<Vec<(String, String, String)>, StageError> {
    published_with(dir, prefix, &[".tif"])
}

/// Published files of an artifact whose name is `<prefix><method><suffix>` for one of
/// `suffixes`: (from, to, method).
fn published_with(
    dir: &Path,
    prefix: &str,
    suffixes: &[&str],
) -> Result<Vec<(String, String, String)>, StageError> {
    let m = Manifest::read(dir).map_err(StageError::failed)?;
    Ok(m.record
        .publish
        .into_iter()
        .filter_map(|p| {
            let name = p.from.rsplit('/').next().unwrap_or(&p.from).to_string();
            let rest = name.strip_prefix(prefix)?;
            let method = suffixes
                .iter()
                .find_map(|s| rest.strip_suffix(s))?
                .to_string();
            Some((p.from, p.to, method))
        })
        .collect())
}

fn grid_jobs(
    ctx: &StageContext<'_>,
    firsts: &BTreeMap<String, f64>,
) -> Result<Vec<GridJob>, StageError> {
    let mut jobs = Vec::new();
    for (scope, dir) in ctx.inputs_of("grid") {
        let consistency =
            published_tifs(dir, seachange_core::layout::products::CONSISTENCY_PREFIX)?;
        let surfaces = published_tifs(dir, seachange_core::layout::products::SURFACE_PREFIX)?;
        let clouds = published_with(dir, "soundings_", &[".laz", ".las"])?;
        let t = sessions_of(ctx.site, scope)
            .iter()
            .filter_map(|s| firsts.get(s).copied())
            .fold(f64::INFINITY, f64::min);
        for (from, to, method) in
            published_tifs(dir, seachange_core::layout::products::BATHYMETRY_PREFIX)?
        {
            jobs.push(GridJob {
                scope: scope.to_string(),
                consistency: consistency
                    .iter()
                    .find(|c| c.2 == method)
                    .map(|c| c.1.clone()),
                surface: surfaces.iter().find(|c| c.2 == method).map(|c| c.1.clone()),
                cloud: clouds.iter().find(|c| c.2 == method).map(|c| c.1.clone()),
                source: dir.join(from),
                published: to,
                method,
                date: utc_date_time(t),
            });
        }
    }
    Ok(jobs)
}

fn change_layers(ctx: &StageContext<'_>) -> Result<Vec<ChangeLayer>, StageError> {
    let mut out = Vec::new();
    for (scope, dir) in ctx.inputs_of("change") {
        if scope == SERIES_SCOPE {
            continue;
        }
        for (from, to, method) in
            published_tifs(dir, seachange_core::layout::products::DIFFERENCE_PREFIX)?
        {
            let d = seachange_grid::read_geotiff(&dir.join(from)).map_err(StageError::failed)?;
            let abs = d.bands.first().map_or(Vec::new(), |b| {
                b.iter().map(|&v| f64::from(v).abs()).collect::<Vec<f64>>()
            });
            out.push(ChangeLayer {
                pair: scope.to_string(),
                method,
                published: to,
                range_m: seachange_core::robust::quantile(abs, 0.99).max(0.01),
            });
        }
    }
    Ok(out)
}

/// Every session's track of every navigation method present, written into the artifact.
fn write_tracks(
    ctx: &StageContext<'_>,
    dr: &BTreeMap<String, NavTable>,
) -> Result<Vec<TrackLayer>, StageError> {
    let local = LocalFrame::new(ctx.site.site.origin_lat_deg, ctx.site.site.origin_lon_deg);
    let mut out = Vec::new();
    for s in &ctx.site.sessions {
        for m in NAV_METHODS {
            let Ok(dir) = ctx.input_of(m.stage, &m.nav_scope(s.name())) else {
                continue;
            };
            let file = dir.join(m.nav_file_in_artifact(s.name()));
            if !file.is_file() {
                continue;
            }
            let read;
            let nav = match dr.get(s.name()) {
                Some(t) if m.name == DR.name => t,
                _ => {
                    read = NavTable::read_csv(&file).map_err(StageError::failed)?;
                    &read
                }
            };
            let rel = format!("sessions/{}/trajectory_{}.gpkg", s.name(), m.name);
            let path = ctx.artifact_dir.join(&rel);
            if let Some(parent) = path.parent() {
                std::fs::create_dir_all(parent)
                    .map_err(|e| StageError::msg(format!("{}: {e}", parent.display())))?;
            }
            crate::trajectory::write_trajectory(
                &path,
                nav,
                &local,
                &ctx.site.site.crs,
                s.name(),
                m.name,
            )
            .map_err(StageError::failed)?;
            out.push(TrackLayer {
                session: s.name().to_string(),
                method: m.name.to_string(),
                published: rel,
            });
        }
    }
    Ok(out)
}

fn write_project(
    ctx: &mut StageContext<'_>,
    grids: &[GridProducts],
    (tracks, links): (&[TrackLayer], &[LinkLayer]),
    changes: &[ChangeLayer],
) -> Result<usize, StageError> {
    let crs_wkt = grids.first().map_or(String::new(), |g| g.crs_wkt.clone());
    let gs = groups(grids, tracks, links, changes);
    let xml = project_xml(&ctx.site.site.name, &crs_wkt, &ctx.site.site.crs, &gs);
    let path = ctx.artifact_dir.join("site.qgs");
    seachange_core::atomic::write_via_temp(&path, |tmp| std::fs::write(tmp, xml.as_bytes()), |e| e)
        .map_err(|e| StageError::msg(format!("{}: {e}", path.display())))?;
    ctx.publish("site.qgs", "site.qgs");
    Ok(gs.iter().map(|g| g.layers.len()).sum())
}

impl Stage for ExportStage {
    fn name(&self) -> &'static str {
        "export"
    }
    fn version(&self) -> u32 {
        3
    }
    fn package(&self) -> &'static str {
        env!("CARGO_PKG_NAME")
    }
    fn about(&self) -> &'static str {
        "Products for GIS and hydrographic tools beside every bathymetry GeoTIFF (BAG, hillshade, contours), trajectories and registration links as GeoPackage lines, and a styled QGIS project of the run (point clouds included)"
    }
    fn section(&self) -> Option<&'static str> {
        Some("export")
    }
    fn default_params(&self) -> serde_json::Value {
        default_typed::<ExportParams>()
    }
    fn param_docs(&self) -> &'static [ParamDoc] {
        PARAM_DOCS
    }
    fn resolve_params(&self, doc: &ConfigDoc) -> Result<serde_json::Value, ConfigError> {
        resolve_typed::<ExportParams>(doc, "export", PARAM_DOCS)
    }
    fn instances(&self, site: &SiteConfig) -> Result<Vec<Instance>, ConfigError> {
        let mut inputs = Vec::new();
        let mut optional = Vec::new();
        for s in &site.sessions {
            inputs.push(NodeId::new("navigation", s.name()));
            inputs.push(NodeId::new("grid", s.name()));
            for m in NAV_METHODS.iter().filter(|m| m.site_wide) {
                optional.push(NodeId::new("grid", &m.grid_scope(s.name())));
            }
            for m in &NAV_METHODS {
                let producer = NodeId::new(m.stage, &m.nav_scope(s.name()));
                if !inputs.contains(&producer) && !optional.contains(&producer) {
                    optional.push(producer);
                }
            }
        }
        for e in site.epochs() {
            optional.push(NodeId::new("grid", &epoch_grid_scope(&e)));
        }
        for c in &site.changes {
            optional.push(NodeId::new("change", &c.scope()));
        }
        Ok(vec![Instance::site(inputs).with_optional(optional)])
    }
    fn run(&self, ctx: &mut StageContext<'_>) -> Result<(), StageError> {
        let p: ExportParams = ctx.params()?;
        let dr = dr_tables(ctx)?;
        let jobs = grid_jobs(ctx, &first_pings(&dr))?;
        let dir = ctx.artifact_dir.to_path_buf();
        let site = ctx.site.site.name.clone();
        let done: Vec<Result<GridProducts, ExportError>> = jobs
            .into_par_iter()
            .map(|j| export_grid(j, &dir, &p, &site))
            .collect();
        let grids: Vec<GridProducts> = done
            .into_iter()
            .collect::<Result<_, _>>()
            .map_err(StageError::failed)?;
        for g in &grids {
            for f in [
                &g.bag,
                &g.hillshade,
                &g.contours.as_ref().map(|c| c.0.clone()),
            ]
            .into_iter()
            .flatten()
            {
                ctx.publish(f, f);
            }
        }
        let tracks = if p.trajectories {
            write_tracks(ctx, &dr)?
        } else {
            Vec::new()
        };
        for t in &tracks {
            ctx.publish(&t.published, &t.published);
        }
        let links = if p.links {
            write_link_layers(ctx)?
        } else {
            Vec::new()
        };
        let changes = change_layers(ctx)?;
        let layers = if p.qgis_project {
            write_project(ctx, &grids, (&tracks, &links), &changes)?
        } else {
            0
        };
        let count = |f: fn(&GridProducts) -> bool| grids.iter().filter(|g| f(g)).count();
        ctx.summary(
            "export",
            serde_json::json!({
                "bag_files": count(|g| g.bag.is_some()),
                "hillshades": count(|g| g.hillshade.is_some()),
                "contour_files": count(|g| g.contours.is_some()),
                "contour_lines": grids.iter().filter_map(|g| g.contours.as_ref().map(|c| c.1)).sum::<usize>(),
                "trajectories": tracks.len(),
                "point_clouds": count(|g| g.job.cloud.is_some()),
                "link_files": links.len(),
                "links": links.iter().map(|l| l.links).sum::<usize>(),
                "links_accepted": links.iter().map(|l| l.accepted).sum::<usize>(),
                "qgis_layers": layers,
            }),
        );
        Ok(())
    }
}
