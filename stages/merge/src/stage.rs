//! The `merge` pipeline stage: one instance over all sessions of a site with two or more
//! sessions, reading each session's `ingest` (soundings) and `slam` (navigation) artifacts in
//! config order; writes `merge/anchors.csv`, `merge/links.csv` and
//! `sessions/<session>/navigation_merged.csv`.

use crate::MergeError;
use crate::mask_raster::{MaskRaster, mask_raster};
use crate::merge::{Exclusion, MergeResult, merge_sessions};
use crate::output::{AnchorMode, link_status, write_anchors, write_links};
use crate::params::{MergeParams, PARAM_DOCS};
use crate::session_map::{SessionMap, check_map_memory, session_map, session_points, site_centre};
use rayon::prelude::*;
use seachange_core::config::{ConfigDoc, ConfigError, SiteConfig};
use seachange_core::geodesy::LocalFrame;
use seachange_core::memory::MemoryBudget;
use seachange_core::methods::{MERGED, SLAM};
use seachange_core::navtable::NavTable;
use seachange_core::stage::{
    Instance, NodeId, ParamDoc, Stage, StageContext, StageError, Warning, default_typed,
    resolve_checked, typed_checked,
};
use seachange_core::zones::in_any;
use seachange_grid::site_zones::read_site_zones;
use seachange_grid::{Band, ProjectedFrame, write_geotiff};
use serde_json::json;

/// The merge stage.
#[derive(Debug, Clone, Copy, Default)]
pub struct MergeStage;

/// Index of the reference session (`""` = the first).
pub fn reference_index(site: &SiteConfig, p: &MergeParams) -> Result<usize, String> {
    if p.reference.is_empty() {
        return Ok(0);
    }
    site.sessions
        .iter()
        .position(|s| s.name() == p.reference)
        .ok_or_else(|| {
            let names: Vec<&str> = site.sessions.iter().map(|s| s.name()).collect();
            format!(
                "reference = \"{}\": no such session (sessions: {})",
                p.reference,
                names.join(", ")
            )
        })
}

impl Stage for MergeStage {
    fn package(&self) -> &'static str {
        env!("CARGO_PKG_NAME")
    }
    fn name(&self) -> &'static str {
        "merge"
    }
    fn version(&self) -> u32 {
        2
    }
    fn about(&self) -> &'static str {
        "All sessions in one frame: session maps registered with a change mask, one anchor per session, merged navigation."
    }
    fn section(&self) -> Option<&'static str> {
        Some("merge")
    }
    fn default_params(&self) -> serde_json::Value {
        default_typed::<MergeParams>()
    }
    fn param_docs(&self) -> &'static [ParamDoc] {
        PARAM_DOCS
    }
    fn resolve_params(&self, doc: &ConfigDoc) -> Result<serde_json::Value, ConfigError> {
        resolve_checked::<MergeParams, _>(doc, "merge", PARAM_DOCS, |p| p.check())
    }
    fn instances(&self, site: &SiteConfig) -> Result<Vec<Instance>, ConfigError> {
        if site.sessions.len() < 2 {
            return Ok(Vec::new());
        }
        let p: MergeParams =
            typed_checked(&site.doc, "merge", PARAM_DOCS, |p: &MergeParams| p.check())?;
        reference_index(site, &p).map_err(|message| ConfigError::File {
            file: site.doc.path.clone(),
            message: format!("[merge] {message}"),
        })?;
        let mut inputs = Vec::new();
        for s in &site.sessions {
            inputs.push(NodeId::new("ingest", s.name()));
            inputs.push(NodeId::new(SLAM.stage, s.name()));
        }
        let mut instance = Instance::site(inputs);
        if !p.exclude.is_empty() {
            instance.input_files = vec![site.doc.base_dir().join(&p.exclude)];
        }
        Ok(vec![instance])
    }
    fn run(&self, ctx: &mut StageContext<'_>) -> Result<(), StageError> {
        let p: MergeParams = ctx.params()?;
        p.check().map_err(StageError::Params)?;
        let reference = reference_index(ctx.site, &p).map_err(StageError::Params)?;
        let names: Vec<String> = ctx
            .site
            .sessions
            .iter()
            .map(|s| s.name().to_string())
            .collect();
        let mut navs = Vec::with_capacity(names.len());
        for n in &names {
            let path = ctx
                .input_of(SLAM.stage, n)?
                .join(SLAM.nav_file_in_artifact(n));
            navs.push(NavTable::read_csv(&path).map_err(StageError::failed)?);
        }
        let centre = site_centre(&navs[reference]).ok_or_else(|| {
            StageError::failed(MergeError::Input(format!(
                "reference session `{}` has no finite navigation row",
                names[reference]
            )))
        })?;
        let ingest: Vec<&std::path::Path> = names
            .iter()
            .map(|n| ctx.input_of("ingest", n))
            .collect::<Result<_, _>>()?;
        let budget = MemoryBudget::from_env().map_err(StageError::failed)?;
        let maps: Vec<SessionMap> = names
            .par_iter()
            .zip(&ingest)
            .zip(&navs)
            .map(|((name, dir), nav)| {
                let bundle = seachange_survey::artifact::read_ingested(dir)
                    .map_err(|e| MergeError::Input(format!("session {name}: {e}")))?;
                let pts = session_points(&bundle, nav, centre)?;
                check_map_memory(name, &pts, p.cell_m, &budget)?;
                session_map(name, pts, p.cell_m, p.levels).ok_or_else(|| {
                    MergeError::Input(format!(
                        "session {name}: no sounding falls inside its slam navigation"
                    ))
                })
            })
            .collect::<Result<_, MergeError>>()
            .map_err(StageError::failed)?;
        let frame = site_frame(ctx.site, &navs, p.search_radius_m).map_err(StageError::failed)?;
        let zones = match p.exclude.as_str() {
            "" => Vec::new(),
            f => read_site_zones(&ctx.site.doc.base_dir().join(f), &ctx.site.site.crs)
                .map_err(StageError::failed)?,
        };
        let in_zone = |n: f64, e: f64| {
            let (x, y) = frame.to_projected(n, e);
            in_any(&zones, x, y)
        };
        let exclude: Option<Exclusion<'_>> = (!zones.is_empty()).then_some(&in_zone);
        let r = merge_sessions(&maps, &navs, reference, centre, &p, exclude);
        let mask = mask_raster(&maps, &r, centre, &frame, &zones, p.cell_m);
        drop(maps);
        write_outputs(ctx, &names, &r, &p)?;
        let areas = write_mask(ctx, mask.as_ref(), &frame)?;
        record(ctx, &names, reference, centre, &r, &p, areas);
        Ok(())
    }
}

fn write_outputs(
    ctx: &mut StageContext<'_>,
    names: &[String],
    r: &MergeResult,
    p: &MergeParams,
) -> Result<(), StageError> {
    let dir = ctx.artifact_dir.to_path_buf();
    write_anchors(&dir.join("anchors.csv"), names, &r.modes, &r.solution)?;
    write_links(
        &dir.join("links.csv"),
        names,
        &r.links,
        &r.solution,
        &r.link_index,
        p.cell_m,
    )?;
    ctx.publish("anchors.csv", "merge/anchors.csv");
    ctx.publish("links.csv", "merge/links.csv");
    for (name, nav) in names.iter().zip(&r.navigation) {
        let rel = MERGED.nav_file_in_artifact(name);
        let path = dir.join(&rel);
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent).map_err(|e| {
                StageError::Core(seachange_core::CoreError::io(
                    parent,
                    "creating a folder",
                    e,
                ))
            })?;
        }
        nav.write_csv(&path)?;
        let rel = rel.to_string_lossy().into_owned();
        ctx.publish(&rel, &rel);
    }
    Ok(())
}

/// The projected frame over every session's navigation, padded by the search radius (maps
/// move by up to that much).
fn site_frame(
    site: &SiteConfig,
    navs: &[NavTable],
    pad_m: f64,
) -> Result<ProjectedFrame, MergeError> {
    let mut b = [
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    ];
    for nav in navs {
        for (n, e) in nav.north_m.iter().zip(&nav.east_m) {
            if n.is_finite() && e.is_finite() {
                b = [b[0].min(*n), b[1].min(*e), b[2].max(*n), b[3].max(*e)];
            }
        }
    }
    let ext = [b[0] - pad_m, b[1] - pad_m, b[2] + pad_m, b[3] + pad_m];
    let local = LocalFrame::new(site.site.origin_lat_deg, site.site.origin_lon_deg);
    ProjectedFrame::fit(&local, &site.site.crs, ext).map_err(|e| MergeError::Input(e.to_string()))
}

/// Areas of the mask raster, m²: changed ground and user zones, over covered ground.
#[derive(Debug, Clone, Copy, Default)]
struct MaskAreas {
    changed_m2: f64,
    excluded_m2: f64,
}

/// Write `mask.tif` (published as `merge/mask.tif`).
fn write_mask(
    ctx: &mut StageContext<'_>,
    mask: Option<&MaskRaster>,
    frame: &ProjectedFrame,
) -> Result<MaskAreas, StageError> {
    let Some(m) = mask else {
        return Ok(MaskAreas::default());
    };
    let path = ctx.artifact_dir.join("mask.tif");
    write_geotiff(
        &path,
        &m.spec,
        frame,
        &[
            Band {
                description: "changed (1: kept out of the alignment as changed ground by the iterative change mask)",
                unit: "flag",
                data: &m.changed,
            },
            Band {
                description: "excluded (1: inside a [merge] exclude zone)",
                unit: "flag",
                data: &m.excluded,
            },
        ],
    )
    .map_err(StageError::failed)?;
    ctx.publish("mask.tif", "merge/mask.tif");
    let area =
        |v: &[f32]| v.iter().filter(|&&x| x == 1.0).count() as f64 * m.spec.cell_m * m.spec.cell_m;
    Ok(MaskAreas {
        changed_m2: area(&m.changed),
        excluded_m2: area(&m.excluded),
    })
}

fn record(
    ctx: &mut StageContext<'_>,
    names: &[String],
    reference: usize,
    centre: [f64; 3],
    r: &MergeResult,
    p: &MergeParams,
    areas: MaskAreas,
) {
    for (i, m) in r.modes.iter().enumerate() {
        if *m == AnchorMode::Unaligned {
            ctx.warn(Warning::new(
                "session_unaligned",
                format!(
                    "session {}: no accepted link to the reference session {}; its merged navigation is its own absolute estimate",
                    names[i], names[reference]
                ),
            ));
        }
    }
    let mut links = Vec::new();
    let mut excluded = 0.0;
    for (k, l) in r.links.iter().enumerate() {
        let active = r.link_index[k].is_some_and(|j| r.solution.link_active[j]);
        let area = l.masked_cells() as f64 * p.cell_m * p.cell_m;
        excluded += area;
        if l.registration.accepted() && !l.mask_stable {
            ctx.warn(Warning::new(
                "change_mask_not_stable",
                format!(
                    "sessions {} and {}: the change mask still grew after {} rounds (raise [merge] max_rounds)",
                    names[l.a], names[l.b], l.rounds
                ),
            ));
        }
        links.push(json!({
            "a": names[l.a],
            "b": names[l.b],
            "status": link_status(l, active),
            "reason": l.registration.reason.as_str(),
            "rounds": l.rounds,
            "masked_area_m2": area,
            "user_masked_area_m2": l.user_masked_cells() as f64 * p.cell_m * p.cell_m,
            "residual_sigma_m": finite(l.residual_sigma_m),
        }));
    }
    let mut anchors = serde_json::Map::new();
    for (i, n) in names.iter().enumerate() {
        let a = &r.solution.anchors[i];
        let c = &r.solution.covariance[i];
        anchors.insert(
            n.clone(),
            json!({
                "mode": r.modes[i].as_str(),
                "north_m": a.x_m, "east_m": a.y_m, "down_m": a.z_m,
                "heading_deg": a.yaw_rad.to_degrees(),
                "sigma_north_m": c[(0, 0)].sqrt(), "sigma_east_m": c[(1, 1)].sqrt(),
                "sigma_down_m": c[(2, 2)].sqrt(), "sigma_heading_deg": c[(3, 3)].sqrt().to_degrees(),
            }),
        );
    }
    ctx.summary(
        "merge",
        json!({
            "reference": names[reference],
            "centre_ned_m": centre,
            "links": links,
            "anchors": anchors,
            "excluded_area_m2": excluded,
            "mask": {
                "changed_area_m2": areas.changed_m2,
                "user_excluded_area_m2": areas.excluded_m2,
                "user_zones": p.exclude,
            },
        }),
    );
}

fn finite(v: f64) -> serde_json::Value {
    if v.is_finite() {
        json!(v)
    } else {
        serde_json::Value::Null
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_default_key_is_documented() {
        let v = MergeStage.default_params();
        let keys: Vec<&String> = v
            .as_object()
            .map(|m| m.keys().collect())
            .unwrap_or_default();
        for k in &keys {
            assert!(
                PARAM_DOCS.iter().any(|d| d.key == k.as_str()),
                "undocumented key {k}"
            );
        }
        assert_eq!(keys.len(), PARAM_DOCS.len());
    }
}
