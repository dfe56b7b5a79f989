//! The `grid` pipeline stage: per session and navigation method, the bathymetry and
//! self-consistency GeoTIFFs and their summary statistics.

use crate::bathy::GridParams;
use crate::consistency::ConsistencyParams;
use crate::gapfill::FillParams;
use crate::grid_method::{CloudJob, GridSummary, MethodSummaries, grid_and_write};
use crate::point_cloud::{CloudSource, SoundingsFormat};
use crate::projection::ProjectedFrame;
use crate::sounding_sigma::{SigmaModel, soundings_for};
use crate::submaps::{SubmapSpan, read_submaps_csv, submap_of_pings};
use seachange_core::config::{ConfigDoc, ConfigError, SiteConfig};
use seachange_core::layout::slam_submaps;
use seachange_core::methods::{
    MERGED, METHOD_NAMES, NAV_METHODS, NavMethod, epoch_grid_scope, epoch_of_grid_scope,
};
use seachange_core::navtable::NavTable;
use seachange_core::params::{Allowed, check_typed};
use seachange_core::stage::{
    Instance, NodeId, ParamDoc, Stage, StageContext, StageError, Warning, default_typed,
    resolve_checked, typed_checked,
};
use seachange_survey::types::Bundle as IngestedBundle;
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
    /// With `median`: mean of the soundings within this many of their 1-σ of the median.
    pub trim_sigma: f64,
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
            trim_sigma: 3.0,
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

    /// The gridding parameters of these (cell, median and its trim, memory guard).
    pub(crate) fn grid_params(&self) -> GridParams {
        GridParams {
            cell_m: self.cell_m,
            median: self.median,
            trim_sigma: self.trim_sigma,
            max_cells: self.max_cells,
        }
    }

    /// The gap-filling parameters of these (widest gap, cross-validation cells, seed).
    pub(crate) fn fill_params(&self) -> FillParams {
        FillParams {
            max_gap_m: self.fill_max_gap_m,
            cv_cells: self.fill_cv_cells,
            seed: self.seed,
        }
    }
}

/// Documentation of every key of `[grid]`.
pub const PARAM_DOCS: [ParamDoc; 14] = [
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
        help: "elevation band from the per-cell median, refined by trim_sigma (true), or the plain mean of all soundings (false)",
        allowed: Allowed::Bool,
    },
    ParamDoc {
        key: "trim_sigma",
        unit: "σ",
        help: "with median = true: the elevation is the mean of the cell's soundings within trim_sigma × their own 1-σ of the cell median (a median-anchored trimmed mean: a spike does not move the cell, and the rest average with the mean's efficiency, ≈ 15 % less noise than the median at 3–4 soundings a cell); 0 gives the plain median",
        allowed: Allowed::closed(0.0, 100.0),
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

/// The navigation tables of the node's methods present for `session` (method name, table),
/// in method order; a missing one is warned about and skipped.
fn present_navs(
    ctx: &mut StageContext<'_>,
    p: &GridStageParams,
    session: &str,
) -> Result<Vec<(String, NavTable)>, StageError> {
    let mut navs: Vec<(String, NavTable)> = Vec::new();
    for method in methods_of_node(p, session, ctx.scope) {
        let m = method.name;
        let path = nav_file(ctx, &method, session)?;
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
    Ok(navs)
}

/// The session's submaps from slam's `submaps.csv`; none (with a warning: consistency then
/// uses fixed-length submaps) when the file is missing.
fn submap_spans(
    ctx: &mut StageContext<'_>,
    p: &GridStageParams,
    session: &str,
) -> Result<Vec<SubmapSpan>, StageError> {
    let submaps_path = ctx.input("slam")?.join(slam_submaps::FILE);
    if submaps_path.exists() {
        read_submaps_csv(&submaps_path).map_err(StageError::failed)
    } else {
        ctx.warn(
            Warning::new(
                "submaps_missing",
                format!(
                    "session {session}: no {}; consistency uses fixed {} s submaps",
                    slam_submaps::FILE,
                    p.submap_chunk_s
                ),
            )
            .in_file(submaps_path.display().to_string()),
        );
        Ok(Vec::new())
    }
}

/// The warning for `outside` pings of a method that fall outside its navigation's time span;
/// `what` names the session and method (`session s1, dr`).
pub(crate) fn outside_navigation_warning(what: &str, outside: usize) -> Warning {
    Warning::new(
        "pings_outside_navigation",
        format!(
            "{what}: {outside} pings fall outside the navigation time span and are not gridded"
        ),
    )
    .with_lines(outside as u64, Vec::new())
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

/// The 1-based position of `session` in the config's `[[sessions]]` (the LAS point source id).
pub(crate) fn session_id(site: &SiteConfig, session: &str) -> u16 {
    site.sessions
        .iter()
        .position(|s| s.name() == session)
        .map_or(0, |k| u16::try_from(k + 1).unwrap_or(u16::MAX))
}

/// The noise model of a session's soundings from its ingested `[noise]`.
pub(crate) fn sigma_model(bundle: &IngestedBundle) -> SigmaModel {
    SigmaModel {
        range_m: bundle.meta.noise.range_m,
        roll_pitch_deg: bundle.meta.noise.roll_pitch_deg,
        heading_deg: bundle.meta.noise.heading_deg,
    }
}

/// One session's input to [`grid_session_method`]: its name, ingested bundle, 1-based id
/// (point source id) and the submap of each of its pings.
struct SessionInput<'a> {
    name: &'a str,
    bundle: &'a IngestedBundle,
    id: u16,
    ping_submap: &'a [u32],
}

/// Georeference the session's soundings under method `m`'s navigation `nav` (warning about
/// pings outside it) and grid and write them on `frame` under `sessions/<session>/`.
fn grid_session_method(
    ctx: &mut StageContext<'_>,
    s: &SessionInput<'_>,
    (m, nav): (&str, &NavTable),
    frame: &ProjectedFrame,
    p: &GridStageParams,
) -> Result<GridSummary, StageError> {
    let pings = &s.bundle.pings;
    let noise = sigma_model(s.bundle);
    let (pts, sigma_h, outside) = soundings_for(
        pings,
        &s.bundle.meta.sensors.sonar,
        nav,
        &noise,
        s.ping_submap,
    )
    .map_err(StageError::failed)?;
    if outside > 0 {
        ctx.warn(outside_navigation_warning(
            &format!("session {}, {m}", s.name),
            outside,
        ));
    }
    let cloud = CloudJob {
        sources: vec![CloudSource {
            pings,
            session_id: s.id,
            session: s.name,
        }],
        label: s.name.to_string(),
        format: p.soundings,
    };
    let publish_dir = format!("sessions/{}", s.name);
    grid_and_write(ctx, pts, &sigma_h, frame, p, m, &publish_dir, Some(cloud))
}

impl Stage for GridStage {
    fn package(&self) -> &'static str {
        env!("CARGO_PKG_NAME")
    }
    fn name(&self) -> &'static str {
        "grid"
    }

    fn version(&self) -> u32 {
        10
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
        let navs = present_navs(ctx, &p, &session)?;
        let spans = submap_spans(ctx, &p, &session)?;
        let ping_submap = submap_of_pings(&bundle.pings.ping_time_s, &spans, p.submap_chunk_s);
        // One projected frame for all methods: the extent of all tracks ± the longest range.
        let reach = max_range_m(&bundle.pings);
        let tracks: Vec<&NavTable> = navs.iter().map(|(_, n)| n).collect();
        let mut sums = MethodSummaries::default();
        let Some(frame) = frame_for(ctx, &tracks, reach)? else {
            ctx.warn(Warning::new(
                "grid_nothing",
                format!("session {session}: no navigation to grid with"),
            ));
            ctx.summary("consistency_m", json!(sums.consistency));
            return Ok(());
        };
        ctx.summary("grid_projection", projection_summary(&frame));
        let input = SessionInput {
            name: &session,
            bundle: &bundle,
            id: session_id(ctx.site, &session),
            ping_submap: &ping_submap,
        };
        let total = navs.len() as u64;
        for (done, (m, nav)) in navs.iter().enumerate() {
            ctx.progress(done as u64, total);
            let out = grid_session_method(ctx, &input, (m, nav), &frame, &p)?;
            sums.insert(m, out);
        }
        ctx.progress(total, total);
        ctx.summary("consistency_m", serde_json::Value::Object(sums.consistency));
        ctx.summary("grid_cells", serde_json::Value::Object(sums.cells));
        ctx.summary("surface", serde_json::Value::Object(sums.surface));
        Ok(())
    }
}

#[cfg(test)]
pub(crate) mod tests {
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

    /// Sessions `a` and `b` of epoch `pre`, `c` of epoch `post`.
    pub(crate) fn three_session_site() -> SiteConfig {
        let mut text = String::from(
            "[site]\nname = \"t\"\norigin_lat_deg = 27.52\norigin_lon_deg = -93.47\ncrs = \"EPSG:32615\"\n\n[output]\ndir = \"out\"\n",
        );
        for (s, e) in [("a", "pre"), ("b", "pre"), ("c", "post")] {
            text += &format!(
                "\n[[sessions]]\nname = \"{s}\"\npath = \"/nowhere/{s}\"\nepoch = \"{e}\"\n"
            );
        }
        let doc = ConfigDoc::from_text(Path::new("site.toml"), &text);
        SiteConfig::from_doc(&doc).unwrap()
    }

    fn two_point_nav(north_m: f64) -> NavTable {
        let mut nav = NavTable::default();
        nav.push(0.0, [north_m, 2.0, 30.0], [0.0; 3], [0.1; 3]);
        nav.push(1.0, [north_m + 0.5, 2.0, 30.0], [0.0; 3], [0.1; 3]);
        nav
    }

    #[test]
    fn present_navs_reads_the_methods_present_and_warns_about_the_rest() {
        let (navd, slamd, art) = (
            tempfile::tempdir().unwrap(),
            tempfile::tempdir().unwrap(),
            tempfile::tempdir().unwrap(),
        );
        two_point_nav(1.0)
            .write_csv(&navd.path().join("navigation_dr.csv"))
            .unwrap();
        let site = three_session_site();
        let inputs = vec![
            (NodeId::new("navigation", "a"), navd.path().to_path_buf()),
            (NodeId::new("slam", "a"), slamd.path().to_path_buf()),
        ];
        let params = json!({});
        let progress = |_: u64, _: u64| {};
        let mut ctx = StageContext::new(
            &site,
            "a",
            Some(&site.sessions[0]),
            &params,
            &inputs,
            &[],
            art.path(),
            &progress,
        );
        // merged is gridded in node `a@merged`, not here.
        let p = GridStageParams::default();
        let navs = present_navs(&mut ctx, &p, "a").unwrap();
        assert_eq!(navs.len(), 1);
        assert_eq!(navs[0].0, "dr");
        assert_eq!(navs[0].1.north_m, [1.0, 1.5]);
        let rec = ctx.into_record();
        let codes: Vec<(&str, bool)> = rec
            .warnings
            .iter()
            .map(|w| {
                (
                    w.code.as_str(),
                    w.message.contains("no aided") || w.message.contains("no slam"),
                )
            })
            .collect();
        assert_eq!(
            codes,
            [("grid_method_missing", true), ("grid_method_missing", true)]
        );
    }

    #[test]
    fn submap_spans_reads_submaps_csv_or_warns_without_it() {
        let (slamd, art) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
        let site = three_session_site();
        let inputs = vec![(NodeId::new("slam", "a"), slamd.path().to_path_buf())];
        let params = json!({});
        let progress = |_: u64, _: u64| {};
        let p = GridStageParams::default();
        let mut ctx = StageContext::new(
            &site,
            "a",
            Some(&site.sessions[0]),
            &params,
            &inputs,
            &[],
            art.path(),
            &progress,
        );
        assert!(submap_spans(&mut ctx, &p, "a").unwrap().is_empty());
        std::fs::write(
            slamd.path().join("submaps.csv"),
            "id,first_ping_time,last_ping_time,soundings\n0,1.0,2.0,5\n3,2.5,4.0,7\n",
        )
        .unwrap();
        let spans = submap_spans(&mut ctx, &p, "a").unwrap();
        let got: Vec<(u32, f64, f64)> = spans
            .iter()
            .map(|s| (s.id, s.first_ping_time_s, s.last_ping_time_s))
            .collect();
        assert_eq!(got, [(0, 1.0, 2.0), (3, 2.5, 4.0)]);
        let rec = ctx.into_record();
        assert_eq!(rec.warnings.len(), 1);
        assert_eq!(rec.warnings[0].code, "submaps_missing");
        assert!(
            rec.warnings[0].message.contains("fixed 60 s submaps"),
            "{}",
            rec.warnings[0].message
        );
    }

    #[test]
    fn outside_navigation_warning_counts_the_pings() {
        let w = outside_navigation_warning("session a, dr", 7);
        assert_eq!(w.code, "pings_outside_navigation");
        assert_eq!(
            w.message,
            "session a, dr: 7 pings fall outside the navigation time span and are not gridded"
        );
        assert_eq!(w.count, 7);
    }

    #[test]
    fn grid_and_fill_params_copy_the_stage_keys() {
        let p = GridStageParams {
            cell_m: 0.25,
            median: false,
            trim_sigma: 2.5,
            max_cells: 99,
            fill_max_gap_m: 0.5,
            fill_cv_cells: 12,
            seed: 7,
            ..GridStageParams::default()
        };
        let g = p.grid_params();
        assert_eq!((g.cell_m, g.median, g.max_cells), (0.25, false, 99));
        assert_eq!(g.trim_sigma, 2.5);
        let f = p.fill_params();
        assert_eq!((f.max_gap_m, f.cv_cells, f.seed), (0.5, 12, 7));
    }

    #[test]
    fn sigma_model_takes_the_sonar_and_attitude_noise() {
        let mut b = seachange_survey::sample::small_bundle();
        b.meta.noise.range_m = 0.02;
        b.meta.noise.roll_pitch_deg = 0.05;
        b.meta.noise.heading_deg = 0.3;
        let m = sigma_model(&b);
        assert_eq!(
            (m.range_m, m.roll_pitch_deg, m.heading_deg),
            (0.02, 0.05, 0.3)
        );
    }
}
