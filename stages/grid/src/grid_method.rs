//! Gridding one navigation method's soundings into its files: the bathymetry grid, the point
//! cloud of the soundings it counted, the consistency grid and the gap-filled surface, their
//! GeoTIFFs published under the node's output folder, and their summary entries.

use crate::bathy::{BathyGrid, grid_soundings};
use crate::consistency::consistency;
use crate::gapfill::{Surface, fill_surface};
use crate::geotiff::{write_bathymetry_geotiff, write_consistency_geotiff, write_surface_geotiff};
use crate::point_cloud::{CloudMeta, CloudSource, SoundingsFormat, write_soundings_cloud};
use crate::projection::ProjectedFrame;
use crate::sounding_sigma::add_slope_term;
use crate::stage::GridStageParams;
use crate::stats::{GridStats, stats};
use seachange_core::grid::Grid;
use seachange_core::stage::{StageContext, StageError};
use serde_json::json;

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
    let g = grid_soundings(&pts, frame, &p.grid_params()).map_err(StageError::failed)?;
    // The point cloud is written while the other products are computed and written.
    let shared: &StageContext<'_> = ctx;
    let (cloud_points, products) = rayon::join(
        || match cloud {
            Some(job) => write_cloud(shared, &job, &pts, frame, &g, m),
            None => Ok(None),
        },
        || products(shared, &pts, &g, frame, p, m),
    );
    let cloud_points = cloud_points?;
    let (names, c, surface) = products?;
    for name in names.iter().chain(cloud_points.as_ref().map(|(n, _)| n)) {
        ctx.publish(name, &format!("{publish_dir}/{name}"));
    }
    Ok(grid_summary(
        p.fill_max_gap_m,
        &g,
        &stats(&c),
        &surface,
        cloud_points.map(|(_, n)| n),
    ))
}

/// Write `soundings_<m>.<ext>` of `job` into the artifact (nothing when its format writes no
/// cloud), checked to hold as many points as `g` counted; returns its name and point count.
fn write_cloud(
    ctx: &StageContext<'_>,
    job: &CloudJob<'_>,
    pts: &crate::soundings::Soundings,
    frame: &ProjectedFrame,
    g: &BathyGrid,
    m: &str,
) -> Result<Option<(String, u64)>, StageError> {
    let Some(ext) = job.format.extension() else {
        return Ok(None);
    };
    let name = format!("soundings_{m}.{ext}");
    let meta = CloudMeta {
        site: &ctx.site.site.name,
        label: &job.label,
        method: m,
        compressed: job.format == SoundingsFormat::Laz,
    };
    let n = write_soundings_cloud(
        &ctx.artifact_dir.join(&name),
        pts,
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
    Ok(Some((name, n)))
}

/// The consistency grid of `pts` on `g`'s cells and `g`'s gap-filled surface, with
/// `bathymetry_<m>.tif`, `consistency_<m>.tif` and `surface_<m>.tif` written into the artifact
/// (the bathymetry's while the consistency is computed, the other two side by side); returns
/// the three names in that order, the consistency grid and the surface.
fn products(
    ctx: &StageContext<'_>,
    pts: &crate::soundings::Soundings,
    g: &BathyGrid,
    frame: &ProjectedFrame,
    p: &GridStageParams,
    m: &str,
) -> Result<([String; 3], Grid<f32>, Surface), StageError> {
    let bathy_name = seachange_core::layout::products::bathymetry_tif(m);
    let cons_name = seachange_core::layout::products::consistency_tif(m);
    let surface_name = seachange_core::layout::products::surface_tif(m);
    let (bathy, rest) = rayon::join(
        || write_bathymetry_geotiff(&ctx.artifact_dir.join(&bathy_name), g, frame),
        || -> Result<_, StageError> {
            let c = consistency(pts, frame, &g.spec, &p.consistency, p.seed)
                .map_err(StageError::failed)?;
            let surface = fill_surface(
                &g.spec,
                &g.elevation_m(),
                &g.uncertainty_m,
                &p.fill_params(),
            )
            .map_err(StageError::failed)?;
            let (cons, surf) = rayon::join(
                || write_consistency_geotiff(&ctx.artifact_dir.join(&cons_name), &c, frame),
                || write_surface_geotiff(&ctx.artifact_dir.join(&surface_name), &surface, frame),
            );
            cons.map_err(StageError::failed)?;
            surf.map_err(StageError::failed)?;
            Ok((c, surface))
        },
    );
    bathy.map_err(StageError::failed)?;
    let (c, surface) = rest?;
    Ok(([bathy_name, cons_name, surface_name], c, surface))
}

/// A number for summary.json: `v`, or null when it is not finite.
fn finite_or_null(v: f64) -> serde_json::Value {
    if v.is_finite() {
        json!(v)
    } else {
        serde_json::Value::Null
    }
}

/// The summary entries of one gridded method: consistency statistics `st`, the gap filling of
/// `surface` (filled up to `fill_max_gap_m`), and the cells of `g` with the soundings exported
/// to the point cloud (`None` without one).
fn grid_summary(
    fill_max_gap_m: f64,
    g: &BathyGrid,
    st: &GridStats,
    surface: &Surface,
    soundings_exported: Option<u64>,
) -> GridSummary {
    let num = finite_or_null;
    let cal = &surface.calibration;
    GridSummary {
        consistency: json!({ "median": num(st.median), "rms": num(st.rms), "p95": num(st.p95) }),
        surface: json!({
            "fill_max_gap_m": fill_max_gap_m,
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
            "soundings_exported": soundings_exported,
        }),
    }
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

/// The [`GridSummary`] entries of a node's methods, each keyed by method name.
#[derive(Debug, Default)]
pub(crate) struct MethodSummaries {
    /// Consistency statistics per method.
    pub(crate) consistency: serde_json::Map<String, serde_json::Value>,
    /// Grid size and occupancy per method.
    pub(crate) cells: serde_json::Map<String, serde_json::Value>,
    /// Gap filling per method.
    pub(crate) surface: serde_json::Map<String, serde_json::Value>,
}

impl MethodSummaries {
    /// File the entries of method `m`.
    pub(crate) fn insert(&mut self, m: &str, out: GridSummary) {
        self.consistency.insert(m.to_string(), out.consistency);
        self.cells.insert(m.to_string(), out.cells);
        self.surface.insert(m.to_string(), out.surface);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bathy::GridParams;
    use crate::consistency::ConsistencyParams;
    use crate::stage::tests::three_session_site;

    #[test]
    fn finite_or_null_keeps_numbers_and_nulls_the_rest() {
        assert_eq!(finite_or_null(1.5), json!(1.5));
        assert_eq!(finite_or_null(f64::NAN), serde_json::Value::Null);
        assert_eq!(finite_or_null(f64::INFINITY), serde_json::Value::Null);
    }

    #[test]
    fn grid_summary_reports_cells_consistency_and_surface() {
        let spec = seachange_core::grid::GridSpec::at_origin(2, 3, 0.1);
        let g = BathyGrid {
            spec,
            count: vec![0, 1, 2, 0, 0, 3],
            mean_depth_m: vec![f32::NAN; 6],
            robust_depth_m: None,
            std_m: vec![f32::NAN; 6],
            min_depth_m: vec![f32::NAN; 6],
            max_depth_m: vec![f32::NAN; 6],
            uncertainty_m: vec![f32::NAN; 6],
            soundings_used: 6,
        };
        let st = GridStats {
            median: 0.01,
            rms: f64::NAN,
            p95: 0.02,
            cells: 4,
        };
        let surface = Surface {
            spec,
            elevation_m: Vec::new(),
            uncertainty_m: Vec::new(),
            interpolated: Vec::new(),
            observed_cells: 3,
            filled_cells: 1,
            fillable_cells: 2,
            calibration: crate::gapfill::Calibration {
                roughness_rate_m_per_m: 0.5,
                fit_cells: 10,
                test_cells: 5,
                coverage: f64::NAN,
                rms_error_m: 0.003,
            },
        };
        let out = grid_summary(0.15, &g, &st, &surface, Some(6));
        assert_eq!(
            out.consistency,
            json!({"median": 0.01, "rms": null, "p95": 0.02})
        );
        assert_eq!(
            out.cells,
            json!({"rows": 2, "cols": 3, "cell_m": 0.1, "occupied": 3, "consistency_cells": 4,
                   "soundings_gridded": 6, "soundings_exported": 6})
        );
        assert_eq!(
            out.surface,
            json!({"fill_max_gap_m": 0.15, "observed_cells": 3, "filled_cells": 1,
                   "fillable_cells": 2, "roughness_rate_m_per_m": 0.5, "cv_fit_cells": 10,
                   "cv_test_cells": 5, "cv_coverage_1_96_sigma": null, "cv_rms_error_m": 0.003})
        );
        let none = grid_summary(0.15, &g, &st, &surface, None);
        assert_eq!(none.cells["soundings_exported"], serde_json::Value::Null);
    }

    #[test]
    fn method_summaries_file_each_entry_under_its_method() {
        let mut sums = MethodSummaries::default();
        for (m, v) in [("dr", 1), ("slam", 2)] {
            sums.insert(
                m,
                GridSummary {
                    consistency: json!(v),
                    cells: json!(10 * v),
                    surface: json!(100 * v),
                },
            );
        }
        assert_eq!(json!(sums.consistency), json!({"dr": 1, "slam": 2}));
        assert_eq!(json!(sums.cells), json!({"dr": 10, "slam": 20}));
        assert_eq!(json!(sums.surface), json!({"dr": 100, "slam": 200}));
    }

    /// One ping of three beams whose soundings sit in a 1 m grid, as a frame in UTM 15N.
    fn gridded_ping() -> (
        seachange_survey::types::Pings,
        crate::soundings::Soundings,
        ProjectedFrame,
        BathyGrid,
    ) {
        let mut pings = seachange_survey::types::Pings::default();
        let mut pts = crate::soundings::Soundings::default();
        pings.ping_start.push(0);
        pings.ping_time_s.push(1_781_654_400.0);
        for b in 0..3u32 {
            pings.beam.push(b);
            pings.angle_deg.push(0.0);
            pings.range_m.push(10.0);
            pts.push([0.25 + 0.25 * f64::from(b), 0.5, 30.0], 0.05, 0);
        }
        pings.ping_start.push(3);
        let wkt = gdal::spatial_ref::SpatialRef::from_epsg(32615)
            .unwrap()
            .to_wkt()
            .unwrap();
        let frame = ProjectedFrame::from_affine(
            "EPSG:32615",
            &wkt,
            [500_000.0, 0.0, 1.0, 3_000_000.0, 1.0, 0.0],
        );
        let g = grid_soundings(
            &pts,
            &frame,
            &GridParams {
                cell_m: 1.0,
                median: true,
                trim_sigma: 3.0,
                max_cells: 100,
            },
        )
        .unwrap();
        (pings, pts, frame, g)
    }

    #[test]
    fn write_cloud_writes_the_counted_soundings_and_checks_the_count() {
        let (pings, pts, frame, g) = gridded_ping();
        let art = tempfile::tempdir().unwrap();
        let site = three_session_site();
        let params = json!({});
        let progress = |_: u64, _: u64| {};
        let ctx = StageContext::new(
            &site,
            "a",
            Some(&site.sessions[0]),
            &params,
            &[],
            &[],
            art.path(),
            &progress,
        );
        let job = |format| CloudJob {
            sources: vec![CloudSource {
                pings: &pings,
                session_id: 1,
                session: "a",
            }],
            label: "a".into(),
            format,
        };
        assert_eq!(
            write_cloud(&ctx, &job(SoundingsFormat::None), &pts, &frame, &g, "dr").unwrap(),
            None
        );
        assert_eq!(std::fs::read_dir(art.path()).unwrap().count(), 0);
        let got = write_cloud(&ctx, &job(SoundingsFormat::Las), &pts, &frame, &g, "dr").unwrap();
        assert_eq!(got, Some(("soundings_dr.las".to_string(), 3)));
        assert!(art.path().join("soundings_dr.las").is_file());
        let wrong = BathyGrid {
            soundings_used: 4,
            ..g
        };
        let e =
            write_cloud(&ctx, &job(SoundingsFormat::Laz), &pts, &frame, &wrong, "dr").unwrap_err();
        assert!(
            e.to_string()
                .contains("3 points written but the grid counted 4"),
            "{e}"
        );
    }

    #[test]
    fn products_computes_and_writes_the_three_grids_under_the_method_names() {
        let (_, pts, frame, g) = gridded_ping();
        let art = tempfile::tempdir().unwrap();
        let site = three_session_site();
        let params = json!({});
        let progress = |_: u64, _: u64| {};
        let ctx = StageContext::new(
            &site,
            "a",
            Some(&site.sessions[0]),
            &params,
            &[],
            &[],
            art.path(),
            &progress,
        );
        let c = consistency(&pts, &frame, &g.spec, &ConsistencyParams::default(), 1).unwrap();
        let p = GridStageParams::default();
        let surface = fill_surface(
            &g.spec,
            &g.elevation_m(),
            &g.uncertainty_m,
            &p.fill_params(),
        )
        .unwrap();
        let (names, got_c, got_surface) = products(&ctx, &pts, &g, &frame, &p, "slam").unwrap();
        // The consistency and surface are those computed on their own.
        let same = |a: &[f32], b: &[f32]| a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits());
        assert!(same(&got_c.data, &c.data));
        assert!(same(&got_surface.elevation_m, &surface.elevation_m));
        assert_eq!(
            names,
            [
                "bathymetry_slam.tif",
                "consistency_slam.tif",
                "surface_slam.tif"
            ]
        );
        for n in &names {
            let r = crate::read_geotiff(&art.path().join(n)).unwrap();
            assert_eq!(r.spec, g.spec, "{n}");
        }
    }
}
