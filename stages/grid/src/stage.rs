//! The `grid` pipeline stage: per session and navigation method, the bathymetry and
//! self-consistency GeoTIFFs and their summary statistics.

use crate::bathy::{GridParams, grid_soundings};
use crate::consistency::{ConsistencyParams, consistency};
use crate::gapfill::{FillParams, fill_surface};
use crate::geotiff::{write_bathymetry_geotiff, write_consistency_geotiff, write_surface_geotiff};
use crate::point_cloud::{CloudMeta, CloudSource, SoundingsFormat, write_soundings_cloud};
use crate::projection::ProjectedFrame;
use crate::sounding_sigma::{SigmaModel, add_slope_term, soundings_for};
use crate::stats::stats;
use crate::submaps::{read_submaps_csv, submap_of_pings};
use seachange_core::config::{ConfigDoc, ConfigError, SiteConfig};
use seachange_core::methods::{
    MERGED, METHOD_NAMES, NAV_METHODS, NavMethod, epoch_grid_scope, epoch_of_grid_scope,
};
use seachange_core::navtable::NavTable;
use seachange_core::params::{Allowed, check_typed};
use seachange_core::stage::{
    Instance, NodeId, ParamDoc, Stage, StageContext, StageError, Warning, default_typed,
    resolve_checked, typed_checked,
};
use serde::{Deserialize, Serialize};
use serde_json::json;

/// Parameters of `[grid]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GridStageParams {
    /// Cell size, m.
    pub cell_m: f64,
    /// Navigation methods to grid.
    pub methods: Vec<String>,
    /// Elevation band from the per-cell median (else the mean).
    pub median: bool,
    /// Submap length used when the SLAM stage gives no submaps.csv, s.
    pub submap_chunk_s: f64,
    /// Seed of the consistency draws.
    pub seed: u64,
    /// Refuse grids with more cells than this.
    pub max_cells: usize,
    /// Widest run of empty cells filled in `surface_<method>.tif`, m (0: no filling).
    pub fill_max_gap_m: f64,
    /// Observed cells hidden to cross-validate the filled cells' uncertainty.
    pub fill_cv_cells: usize,
    /// Point cloud of the gridded soundings per session and method.
    pub soundings: SoundingsFormat,
    /// The consistency metric.
    pub consistency: ConsistencyParams,
}

impl Default for GridStageParams {
    fn default() -> Self {
        GridStageParams {
            cell_m: 0.05,
            methods: NAV_METHODS.iter().map(|m| m.name.to_string()).collect(),
            median: true,
            submap_chunk_s: 60.0,
            seed: 1,
            max_cells: GridParams::default().max_cells,
            fill_max_gap_m: 0.15,
            fill_cv_cells: 5_000,
            soundings: SoundingsFormat::Laz,
            consistency: ConsistencyParams::default(),
        }
    }
}

impl GridStageParams {
    /// Check every value against its declared range ([`PARAM_DOCS`]) and the methods list
    /// (non-empty, none twice); a message naming the key on failure.
    pub fn check(&self) -> Result<(), String> {
        check_typed(&PARAM_DOCS, self)?;
        NavMethod::check_list(&self.methods)
    }
}

/// Documentation of every key of `[grid]`.
pub const PARAM_DOCS: [ParamDoc; 13] = [
    ParamDoc {
        key: "cell_m",
        unit: "m",
        help: "grid cell size in the site's projected CRS (0.05 default; 0.025 supported)",
        allowed: Allowed::closed(0.001, 100.0),
    },
    ParamDoc {
        key: "methods",
        unit: "",
        help: "navigation methods to grid: any of \"dr\", \"aided\", \"slam\", \"merged\" (merged only where the site has two or more sessions; its grids are separate nodes `<session>@merged`)",
        allowed: Allowed::OneOf(&METHOD_NAMES),
    },
    ParamDoc {
        key: "median",
        unit: "",
        help: "elevation band from the per-cell median (true) or mean (false)",
        allowed: Allowed::Bool,
    },
    ParamDoc {
        key: "submap_chunk_s",
        unit: "s",
        help: "submap length for consistency when the SLAM stage wrote no submaps.csv",
        allowed: Allowed::positive(3600.0),
    },
    ParamDoc {
        key: "seed",
        unit: "",
        help: "seed of the random draws of the consistency metric",
        allowed: Allowed::count(0, u64::MAX),
    },
    ParamDoc {
        key: "max_cells",
        unit: "",
        help: "refuse grids with more cells than this (memory guard)",
        allowed: Allowed::count(1, u32::MAX as u64 - 1),
    },
    ParamDoc {
        key: "fill_max_gap_m",
        unit: "m",
        help: "surface_<method>.tif: fill an empty cell by natural-neighbour interpolation when observed cells bracket it along a row, column or diagonal with a run of empty cells no wider than this (0 disables filling; keep it below the sonar footprint)",
        allowed: Allowed::closed(0.0, 10.0),
    },
    ParamDoc {
        key: "fill_cv_cells",
        unit: "",
        help: "observed cells hidden (seeded by `seed`) to cross-validate and calibrate the uncertainty of filled cells",
        allowed: Allowed::count(0, 10_000_000),
    },
    ParamDoc {
        key: "soundings",
        unit: "",
        help: "sessions/<s>/ and epochs/<e>/soundings_<method>.laz (\"laz\", LASzip), .las (\"las\", uncompressed) or none (\"none\"): every sounding the bathymetry grid counted (an epoch's: all its sessions', point source id = the session), LAS 1.4 point format 6 in the site CRS (1 mm), ping time as adjusted GPS time, extra bytes sigma_m and beam (docs/outputs.md)",
        allowed: Allowed::OneOf(&["laz", "las", "none"]),
    },
    ParamDoc {
        key: "consistency.samples_per_submap",
        unit: "",
        help: "soundings sampled per submap per cell per draw",
        allowed: Allowed::count(1, 10_000),
    },
    ParamDoc {
        key: "consistency.draws",
        unit: "",
        help: "random draws averaged per cell",
        allowed: Allowed::count(1, 1000),
    },
    ParamDoc {
        key: "consistency.min_points",
        unit: "",
        help: "soundings a submap needs in a cell to count as covering it",
        allowed: Allowed::count(1, 10_000),
    },
    ParamDoc {
        key: "consistency.distance",
        unit: "",
        help: "\"vertical\" (|dz| to the horizontally nearest point) or \"3d\" (nearest point in 3-D)",
        allowed: Allowed::OneOf(&["vertical", "3d"]),
    },
];

/// The `grid` stage.
#[derive(Debug, Clone, Copy, Default)]
pub struct GridStage;

fn nav_file(
    ctx: &StageContext<'_>,
    method: &NavMethod,
    session: &str,
) -> Result<std::path::PathBuf, StageError> {
    Ok(ctx
        .input_of(method.stage, &method.nav_scope(session))?
        .join(method.nav_file_in_artifact(session)))
}

/// The methods of `p` that a node of scope `scope` for `session` grids: the per-session
/// methods in the session's own node, each site-wide method in its `<session>@<method>` node.
fn methods_of_node(p: &GridStageParams, session: &str, scope: &str) -> Vec<NavMethod> {
    p.methods
        .iter()
        .filter_map(|m| NavMethod::by_name(m))
        .filter(|m| m.grid_scope(session) == scope)
        .collect()
}

/// The longest finite slant range of a session's pings, m (how far soundings reach from the
/// track).
pub(crate) fn max_range_m(pings: &seachange_survey::types::Pings) -> f64 {
    pings
        .range_m
        .iter()
        .copied()
        .filter(|r| r.is_finite())
        .fold(0.0f32, f32::max) as f64
}

/// One projected frame for all methods of a node: fitted over the extent of all `tracks`
/// widened by `reach_m`; `None` when no track has a finite position.
pub(crate) fn frame_for(
    ctx: &StageContext<'_>,
    tracks: &[&NavTable],
    reach_m: f64,
) -> Result<Option<ProjectedFrame>, StageError> {
    ProjectedFrame::over_tracks(&ctx.site.site, tracks, reach_m).map_err(StageError::failed)
}

/// The summary entry `grid_projection` of a frame.
pub(crate) fn projection_summary(frame: &ProjectedFrame) -> serde_json::Value {
    json!({
        "crs": frame.crs,
        "affine_residual_m": frame.residual_m,
        "true_north_azimuth_deg": frame.true_north_azimuth_deg(),
        "scale_factor": frame.scale_factor(),
    })
}

/// Grid one method's soundings (slope term added to their σ first), compute the consistency
/// between their submap ids and the gap-filled surface, write `bathymetry_<m>.tif`,
/// `consistency_<m>.tif` and `surface_<m>.tif`, publish them under `publish_dir`, and return
/// the summary entries (consistency statistics, cells, surface). With `cloud` also
/// `soundings_<m>.laz`/`.las`: the soundings the grid counted, with their final σ (checked:
/// as many points as the grid counted).
#[allow(clippy::too_many_arguments)]
pub(crate) fn grid_and_write(
    ctx: &mut StageContext<'_>,
    mut pts: crate::soundings::Soundings,
    sigma_h: &[[f32; 2]],
    frame: &ProjectedFrame,
    p: &GridStageParams,
    m: &str,
    publish_dir: &str,
    cloud: Option<CloudJob<'_>>,
) -> Result<GridSummary, StageError> {
    add_slope_term(&mut pts, sigma_h, frame, p.cell_m, p.max_cells).map_err(StageError::failed)?;
    let g = grid_soundings(
        &pts,
        frame,
        &GridParams {
            cell_m: p.cell_m,
            median: p.median,
            max_cells: p.max_cells,
        },
    )
    .map_err(StageError::failed)?;
    let mut cloud_points = None;
    if let Some(job) = cloud
        && let Some(ext) = job.format.extension()
    {
        let name = format!("soundings_{m}.{ext}");
        let meta = CloudMeta {
            site: &ctx.site.site.name,
            label: &job.label,
            method: m,
            compressed: job.format == SoundingsFormat::Laz,
        };
        let n = write_soundings_cloud(
            &ctx.artifact_dir.join(&name),
            &pts,
            &job.sources,
            frame,
            &g.spec,
            &meta,
        )
        .map_err(StageError::failed)?;
        if n != g.soundings_used {
            return Err(StageError::failed(crate::GridError::Input(format!(
                "{name}: {n} points written but the grid counted {} soundings",
                g.soundings_used
            ))));
        }
        cloud_points = Some((name, n));
    }
    let c =
        consistency(&pts, frame, &g.spec, &p.consistency, p.seed).map_err(StageError::failed)?;
    let surface = fill_surface(
        &g.spec,
        &g.elevation_m(),
        &g.uncertainty_m,
        &FillParams {
            max_gap_m: p.fill_max_gap_m,
            cv_cells: p.fill_cv_cells,
            seed: p.seed,
        },
    )
    .map_err(StageError::failed)?;
    let bathy_name = format!("bathymetry_{m}.tif");
    let cons_name = format!("consistency_{m}.tif");
    let surface_name = format!("surface_{m}.tif");
    write_bathymetry_geotiff(&ctx.artifact_dir.join(&bathy_name), &g, frame)
        .map_err(StageError::failed)?;
    write_consistency_geotiff(&ctx.artifact_dir.join(&cons_name), &c, frame)
        .map_err(StageError::failed)?;
    write_surface_geotiff(&ctx.artifact_dir.join(&surface_name), &surface, frame)
        .map_err(StageError::failed)?;
    ctx.publish(&bathy_name, &format!("{publish_dir}/{bathy_name}"));
    ctx.publish(&cons_name, &format!("{publish_dir}/{cons_name}"));
    ctx.publish(&surface_name, &format!("{publish_dir}/{surface_name}"));
    if let Some((name, _)) = &cloud_points {
        ctx.publish(name, &format!("{publish_dir}/{name}"));
    }
    let st = stats(&c);
    let num = |v: f64| {
        if v.is_finite() {
            json!(v)
        } else {
            serde_json::Value::Null
        }
    };
    let cal = surface.calibration;
    Ok(GridSummary {
        consistency: json!({ "median": num(st.median), "rms": num(st.rms), "p95": num(st.p95) }),
        surface: json!({
            "fill_max_gap_m": p.fill_max_gap_m,
            "observed_cells": surface.observed_cells,
            "filled_cells": surface.filled_cells,
            "fillable_cells": surface.fillable_cells,
            "roughness_rate_m_per_m": num(cal.roughness_rate_m_per_m),
            "cv_fit_cells": cal.fit_cells,
            "cv_test_cells": cal.test_cells,
            "cv_coverage_1_96_sigma": num(cal.coverage),
            "cv_rms_error_m": num(cal.rms_error_m),
        }),
        cells: json!({
            "rows": g.spec.rows,
            "cols": g.spec.cols,
            "cell_m": g.spec.cell_m,
            "occupied": g.occupied_cells(),
            "consistency_cells": st.cells,
            "soundings_gridded": g.soundings_used,
            "soundings_exported": cloud_points.map(|(_, n)| n),
        }),
    })
}

/// The point cloud a grid node writes beside its grids.
#[derive(Debug, Clone)]
pub(crate) struct CloudJob<'a> {
    /// The pings the soundings come from, in the soundings' order (one session's for a
    /// session node, every session of the epoch for an epoch node).
    pub(crate) sources: Vec<CloudSource<'a>>,
    /// The session's name, or `epoch <name>`.
    pub(crate) label: String,
    /// LAZ, LAS or none.
    pub(crate) format: SoundingsFormat,
}

/// The 1-based position of `session` in the config's `[[sessions]]` (the LAS point source id).
pub(crate) fn session_id(site: &SiteConfig, session: &str) -> u16 {
    site.sessions
        .iter()
        .position(|s| s.name() == session)
        .map_or(0, |k| u16::try_from(k + 1).unwrap_or(u16::MAX))
}

/// The summary entries of one gridded method.
#[derive(Debug)]
pub(crate) struct GridSummary {
    /// Consistency statistics.
    pub(crate) consistency: serde_json::Value,
    /// Grid size and occupancy.
    pub(crate) cells: serde_json::Value,
    /// Gap filling: cells filled and the calibration.
    pub(crate) surface: serde_json::Value,
}

impl Stage for GridStage {
    fn package(&self) -> &'static str {
        env!("CARGO_PKG_NAME")
    }
    fn name(&self) -> &'static str {
        "grid"
    }

    fn version(&self) -> u32 {
        8
    }

    fn about(&self) -> &'static str {
        "bathymetry and self-consistency GeoTIFFs per session and navigation method, and per epoch (all its sessions together), each with the gridded soundings as LAZ"
    }

    fn section(&self) -> Option<&'static str> {
        Some("grid")
    }

    fn default_params(&self) -> serde_json::Value {
        default_typed::<GridStageParams>()
    }

    fn param_docs(&self) -> &'static [ParamDoc] {
        &PARAM_DOCS
    }

    fn resolve_params(&self, doc: &ConfigDoc) -> Result<serde_json::Value, ConfigError> {
        resolve_checked::<GridStageParams, _>(doc, "grid", &PARAM_DOCS, |p| p.check())
    }

    fn instances(&self, site: &SiteConfig) -> Result<Vec<Instance>, ConfigError> {
        let p: GridStageParams =
            typed_checked(&site.doc, "grid", &PARAM_DOCS, |p: &GridStageParams| {
                p.check()
            })?;
        let mut out = Vec::new();
        for s in &site.sessions {
            let n = s.name();
            out.push(Instance::session(
                n,
                vec![
                    NodeId::new("ingest", n),
                    NodeId::new("navigation", n),
                    NodeId::new("slam", n),
                ],
                Vec::new(),
            ));
            if site.sessions.len() < 2 {
                continue;
            }
            for m in p.methods.iter().filter_map(|m| NavMethod::by_name(m)) {
                if m.site_wide {
                    out.push(Instance {
                        scope: m.grid_scope(n),
                        session: Some(n.to_string()),
                        inputs: vec![
                            NodeId::new("ingest", n),
                            NodeId::new("slam", n),
                            NodeId::new(m.stage, &m.nav_scope(n)),
                        ],
                        optional_inputs: Vec::new(),
                        input_files: Vec::new(),
                    });
                }
            }
        }
        if site.sessions.len() >= 2 {
            for epoch in site.epochs() {
                let names: Vec<&str> = site
                    .epoch_sessions(&epoch)
                    .iter()
                    .map(|s| s.name())
                    .collect();
                let inputs = crate::epoch::epoch_inputs(&p, &names);
                // The merge places the sessions of an epoch for the single-session methods.
                let merge = NodeId::new(MERGED.stage, &MERGED.nav_scope(""));
                let optional_inputs = if names.len() > 1 && !inputs.contains(&merge) {
                    vec![merge]
                } else {
                    Vec::new()
                };
                out.push(Instance {
                    scope: epoch_grid_scope(&epoch),
                    session: None,
                    inputs,
                    optional_inputs,
                    input_files: Vec::new(),
                });
            }
        }
        Ok(out)
    }

    fn run(&self, ctx: &mut StageContext<'_>) -> Result<(), StageError> {
        let p: GridStageParams = ctx.params()?;
        p.check().map_err(StageError::Params)?;
        if let Some(epoch) = epoch_of_grid_scope(ctx.scope) {
            let epoch = epoch.to_string();
            return crate::epoch::run_epoch(ctx, &p, &epoch);
        }
        let session = ctx.session()?.name().to_string();
        let bundle = seachange_survey::artifact::read_ingested(ctx.input("ingest")?)
            .map_err(StageError::failed)?;
        // Navigation tables of the methods present.
        let mut navs: Vec<(String, NavTable)> = Vec::new();
        for method in methods_of_node(&p, &session, ctx.scope) {
            let m = method.name;
            let path = nav_file(ctx, &method, &session)?;
            if !path.exists() {
                ctx.warn(
                    Warning::new(
                        "grid_method_missing",
                        format!("session {session}: no {m} navigation; its grids are skipped"),
                    )
                    .in_file(path.display().to_string()),
                );
                continue;
            }
            let nav = NavTable::read_csv(&path).map_err(StageError::failed)?;
            navs.push((m.to_string(), nav));
        }
        // Submap of each ping.
        let submaps_path = ctx.input("slam")?.join("submaps.csv");
        let spans = if submaps_path.exists() {
            read_submaps_csv(&submaps_path).map_err(StageError::failed)?
        } else {
            ctx.warn(
                Warning::new(
                    "submaps_missing",
                    format!(
                        "session {session}: no submaps.csv; consistency uses fixed {} s submaps",
                        p.submap_chunk_s
                    ),
                )
                .in_file(submaps_path.display().to_string()),
            );
            Vec::new()
        };
        let ping_submap = submap_of_pings(&bundle.pings.ping_time_s, &spans, p.submap_chunk_s);
        // One projected frame for all methods: the extent of all tracks ± the longest range.
        let reach = max_range_m(&bundle.pings);
        let tracks: Vec<&NavTable> = navs.iter().map(|(_, n)| n).collect();
        let mut summary_cons = serde_json::Map::new();
        let mut summary_cells = serde_json::Map::new();
        let mut summary_surface = serde_json::Map::new();
        let Some(frame) = frame_for(ctx, &tracks, reach)? else {
            ctx.warn(Warning::new(
                "grid_nothing",
                format!("session {session}: no navigation to grid with"),
            ));
            ctx.summary("consistency_m", json!(summary_cons));
            return Ok(());
        };
        ctx.summary("grid_projection", projection_summary(&frame));
        let noise = SigmaModel {
            range_m: bundle.meta.noise.range_m,
            roll_pitch_deg: bundle.meta.noise.roll_pitch_deg,
            heading_deg: bundle.meta.noise.heading_deg,
        };
        let session_id = session_id(ctx.site, &session);
        let total = navs.len() as u64;
        for (done, (m, nav)) in navs.iter().enumerate() {
            ctx.progress(done as u64, total);
            let (pts, sigma_h, outside) = soundings_for(
                &bundle.pings,
                &bundle.meta.sensors.sonar,
                nav,
                &noise,
                &ping_submap,
            )
            .map_err(StageError::failed)?;
            if outside > 0 {
                ctx.warn(Warning::new(
                    "pings_outside_navigation",
                    format!(
                        "session {session}, {m}: {outside} pings fall outside the navigation time span and are not gridded"
                    ),
                ).with_lines(outside as u64, Vec::new()));
            }
            let out = grid_and_write(
                ctx,
                pts,
                &sigma_h,
                &frame,
                &p,
                m,
                &format!("sessions/{session}"),
                Some(CloudJob {
                    sources: vec![CloudSource {
                        pings: &bundle.pings,
                        session_id,
                        session: &session,
                    }],
                    label: session.clone(),
                    format: p.soundings,
                }),
            )?;
            summary_cons.insert(m.clone(), out.consistency);
            summary_cells.insert(m.clone(), out.cells);
            summary_surface.insert(m.clone(), out.surface);
        }
        ctx.progress(total, total);
        ctx.summary("consistency_m", serde_json::Value::Object(summary_cons));
        ctx.summary("grid_cells", serde_json::Value::Object(summary_cells));
        ctx.summary("surface", serde_json::Value::Object(summary_surface));
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::consistency::Distance;
    use std::path::Path;

    fn resolve(extra: &str) -> Result<GridStageParams, ConfigError> {
        let text = format!("[site]\nname = \"x\"\n\n{extra}");
        let doc = ConfigDoc::from_text(Path::new("site.toml"), &text);
        let v = GridStage.resolve_params(&doc)?;
        Ok(serde_json::from_value(v).unwrap())
    }

    #[test]
    fn params_defaults_nested_keys_and_errors() {
        let p = resolve("").unwrap();
        assert_eq!(p, GridStageParams::default());
        let p = resolve("[grid]\ncell_m = 0.025\nmethods = [\"slam\"]\n\n[grid.consistency]\ndistance = \"3d\"\ndraws = 2\n").unwrap();
        assert_eq!(p.cell_m, 0.025);
        assert_eq!(p.methods, vec!["slam"]);
        assert_eq!(p.consistency.distance, Distance::ThreeD);
        assert_eq!(p.consistency.draws, 2);
        let e = resolve("[grid]\nmethods = [\"gps\"]\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("gps"), "{e}");
        let e = resolve("[grid]\ncell_m = -1.0\n").unwrap_err().to_string();
        assert!(e.contains("cell_m"), "{e}");
        let e = resolve("[grid.consistency]\ndrows = 2\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("drows"), "{e}");
        // Every key of the defaults is documented.
        let v = GridStage.default_params();
        let mut keys = Vec::new();
        for (k, val) in v.as_object().unwrap() {
            match val.as_object() {
                Some(o) => keys.extend(o.keys().map(|s| format!("{k}.{s}"))),
                None => keys.push(k.clone()),
            }
        }
        for k in keys {
            assert!(
                PARAM_DOCS.iter().any(|d| d.key == k),
                "undocumented key {k}"
            );
        }
    }
}
