//! The products of one bathymetry GeoTIFF: BAG, hillshade and contours, written into the
//! artifact at the GeoTIFF's published path with the product's file name.

use crate::ExportError;
use crate::bag::{BagMetadata, write_bag};
use crate::contours::{contours, levels};
use crate::gpkg::write_contours;
use crate::hillshade::{Light, write_hillshade};
use crate::params::ExportParams;
use seachange_core::robust::quantile;
use seachange_grid::RasterBands;
use std::path::{Path, PathBuf};

/// One bathymetry GeoTIFF to export.
#[derive(Debug, Clone)]
pub struct GridJob {
    /// The grid node's scope (`pre`, `pre@merged`, `baseline@epoch`).
    pub scope: String,
    /// Navigation method.
    pub method: String,
    /// The GeoTIFF in its artifact.
    pub source: PathBuf,
    /// Its path in the output tree (`sessions/pre/bathymetry_slam.tif`).
    pub published: String,
    /// The consistency GeoTIFF published beside it, if any.
    pub consistency: Option<String>,
    /// The gap-filled surface published beside it (`surface_<m>.tif`), if any.
    pub surface: Option<String>,
    /// The grid's soundings published beside it (`soundings_<m>.laz` or `.las`), if any.
    pub cloud: Option<String>,
    /// Survey date of the surface (first ping, UTC): `YYYY-MM-DD`, date-time.
    pub date: (String, String),
}

/// What was written for one GeoTIFF (paths relative to the artifact and output tree).
#[derive(Debug, Clone)]
pub struct GridProducts {
    /// The job.
    pub job: GridJob,
    /// `bathymetry_<m>.bag`, if written.
    pub bag: Option<String>,
    /// `hillshade_<m>.tif`, if written.
    pub hillshade: Option<String>,
    /// `contours_<m>.gpkg`, if written, and its line count.
    pub contours: Option<(String, usize)>,
    /// 2nd and 98th percentile of elevation (for styling).
    pub elevation_range_m: (f64, f64),
    /// 98th percentile of the uncertainty band.
    pub uncertainty_p98_m: f64,
    /// The grid's CRS (WKT).
    pub crs_wkt: String,
}

/// `dir/name` of a published path with another file name.
fn sibling(published: &str, name: &str) -> String {
    match published.rsplit_once('/') {
        Some((dir, _)) => format!("{dir}/{name}"),
        None => name.to_string(),
    }
}

fn ensure_parent(artifact: &Path, rel: &str) -> Result<PathBuf, ExportError> {
    let path = artifact.join(rel);
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent).map_err(|source| ExportError::Io {
            path: parent.to_path_buf(),
            source,
        })?;
    }
    Ok(path)
}

/// Write the products of `job` into `artifact`; `site` names the site in the BAG metadata.
pub fn export_grid(
    job: GridJob,
    artifact: &Path,
    p: &ExportParams,
    site: &str,
) -> Result<GridProducts, ExportError> {
    let grid = seachange_grid::read_geotiff(&job.source)?;
    let [elevation, _std, _count, uncertainty] = &grid.bands[..] else {
        return Err(ExportError::Input(format!(
            "{}: {} bands, a bathymetry GeoTIFF has 4",
            job.source.display(),
            grid.bands.len()
        )));
    };
    // The three products side by side (a site's grids are exported in parallel too, and
    // three grids on two cores would leave one idle for a third of the time otherwise).
    let (bag, (hillshade, contour_file)) = rayon::join(
        || {
            p.bag
                .then(|| export_bag(&job, &grid, (elevation, uncertainty), artifact, site))
                .transpose()
        },
        || {
            rayon::join(
                || {
                    p.hillshade
                        .then(|| export_hillshade(&job, &grid, elevation, artifact, &light_of(p)))
                        .transpose()
                },
                || {
                    p.contours
                        .then(|| {
                            export_contours(&job, &grid, elevation, artifact, p.contour_interval_m)
                        })
                        .transpose()
                },
            )
        },
    );
    let (bag, hillshade, contour_file) = (bag?, hillshade?, contour_file?);
    let (elevation_range_m, uncertainty_p98_m) = styling_ranges(elevation, uncertainty);
    Ok(GridProducts {
        elevation_range_m,
        uncertainty_p98_m,
        crs_wkt: grid.crs_wkt.clone(),
        job,
        bag,
        hillshade,
        contours: contour_file,
    })
}

/// The BAG's metadata for `job` of `site` gridded at `cell_m`: abstract, processing step and
/// the survey date.
fn bag_metadata(job: &GridJob, site: &str, cell_m: f64) -> BagMetadata {
    let m = &job.method;
    BagMetadata {
        abstract_text: format!(
            "Bathymetry of site {site}, {} ({}), navigation method {m}, gridded at {} m.",
            job.scope, job.published, cell_m
        ),
        process_step: format!(
            "seachange {}: soundings georeferenced with the {m} navigation and gridded; uncertainty is the 1-sigma of band 4 of the GeoTIFF. Elevation is positive up (= -depth) in the vertical datum of the survey (depth below the sea surface at the time of survey, corrected as configured).",
            env!("CARGO_PKG_VERSION")
        ),
        date: job.date.clone(),
    }
}

/// Write `bathymetry_<m>.bag` (elevation and uncertainty) beside the job's GeoTIFF; returns
/// its path relative to the artifact.
fn export_bag(
    job: &GridJob,
    grid: &RasterBands,
    (elevation, uncertainty): (&[f32], &[f32]),
    artifact: &Path,
    site: &str,
) -> Result<String, ExportError> {
    let rel = sibling(&job.published, &format!("bathymetry_{}.bag", job.method));
    write_bag(
        &ensure_parent(artifact, &rel)?,
        &grid.spec,
        &grid.crs_wkt,
        elevation,
        uncertainty,
        &bag_metadata(job, site, grid.spec.cell_m),
    )?;
    Ok(rel)
}

/// The hillshade light of `[export]`.
fn light_of(p: &ExportParams) -> Light {
    Light {
        azimuth_deg: p.hillshade_azimuth_deg,
        altitude_deg: p.hillshade_altitude_deg,
        z_factor: p.hillshade_z_factor,
    }
}

/// Write `hillshade_<m>.tif` of `elevation` beside the job's GeoTIFF; returns its path
/// relative to the artifact.
fn export_hillshade(
    job: &GridJob,
    grid: &RasterBands,
    elevation: &[f32],
    artifact: &Path,
    light: &Light,
) -> Result<String, ExportError> {
    let rel = sibling(&job.published, &format!("hillshade_{}.tif", job.method));
    write_hillshade(
        &ensure_parent(artifact, &rel)?,
        &grid.spec,
        &grid.crs_wkt,
        elevation,
        light,
    )?;
    Ok(rel)
}

/// Write `contours_<m>.gpkg` of `elevation` every `interval_m` beside the job's GeoTIFF;
/// returns its path relative to the artifact and the number of lines.
fn export_contours(
    job: &GridJob,
    grid: &RasterBands,
    elevation: &[f32],
    artifact: &Path,
    interval_m: f64,
) -> Result<(String, usize), ExportError> {
    let rel = sibling(&job.published, &format!("contours_{}.gpkg", job.method));
    let lines = contours(&grid.spec, elevation, &levels(elevation, interval_m));
    write_contours(&ensure_parent(artifact, &rel)?, &grid.crs_wkt, &lines)?;
    Ok((rel, lines.len()))
}

/// For styling: the 2nd and 98th percentile of `elevation` and the 98th of `uncertainty`
/// (finite values; NaN when there are none).
fn styling_ranges(elevation: &[f32], uncertainty: &[f32]) -> ((f64, f64), f64) {
    let as_f64 = |b: &[f32]| b.iter().map(|&v| f64::from(v)).collect::<Vec<f64>>();
    let e = as_f64(elevation);
    (
        (quantile(e.iter().copied(), 0.02), quantile(e, 0.98)),
        quantile(as_f64(uncertainty), 0.98),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use seachange_core::grid::GridSpec;

    #[test]
    fn products_sit_beside_their_geotiff() {
        assert_eq!(
            sibling("sessions/pre/bathymetry_slam.tif", "hillshade_slam.tif"),
            "sessions/pre/hillshade_slam.tif"
        );
        assert_eq!(sibling("x.tif", "y.bag"), "y.bag");
    }

    fn job(published: &str) -> GridJob {
        GridJob {
            scope: "pre".into(),
            method: "slam".into(),
            source: PathBuf::from("unused.tif"),
            published: published.into(),
            consistency: None,
            surface: None,
            cloud: None,
            date: ("2026-06-17".into(), "2026-06-17T00:00:00Z".into()),
        }
    }

    /// 3 × 4 cells of 1 m in UTM 15N, elevation rising 1 m per column eastward from −9.75 m.
    fn ramp() -> RasterBands {
        let spec = GridSpec {
            north0_m: 3_000_000.0,
            east0_m: 500_000.0,
            cell_m: 1.0,
            rows: 3,
            cols: 4,
        };
        let elevation: Vec<f32> = (0..12).map(|k| -9.75 + (k % 4) as f32).collect();
        RasterBands {
            spec,
            crs_wkt: gdal::spatial_ref::SpatialRef::from_epsg(32615)
                .unwrap()
                .to_wkt()
                .unwrap(),
            descriptions: Vec::new(),
            bands: vec![elevation, vec![0.1; 12], vec![1.0; 12], vec![0.05; 12]],
        }
    }

    #[test]
    fn bag_metadata_names_site_scope_method_cell_and_date() {
        let m = bag_metadata(&job("sessions/pre/bathymetry_slam.tif"), "wreck", 0.05);
        assert_eq!(
            m.abstract_text,
            "Bathymetry of site wreck, pre (sessions/pre/bathymetry_slam.tif), navigation method slam, gridded at 0.05 m."
        );
        assert!(
            m.process_step.contains("with the slam navigation"),
            "{}",
            m.process_step
        );
        assert_eq!(m.date.0, "2026-06-17");
    }

    #[test]
    fn light_of_copies_the_hillshade_keys() {
        let p = ExportParams {
            hillshade_azimuth_deg: 10.0,
            hillshade_altitude_deg: 20.0,
            hillshade_z_factor: 3.0,
            ..ExportParams::default()
        };
        let l = light_of(&p);
        assert_eq!(
            (l.azimuth_deg, l.altitude_deg, l.z_factor),
            (10.0, 20.0, 3.0)
        );
    }

    #[test]
    fn styling_ranges_are_percentiles_of_the_finite_cells() {
        // 0, 1, …, 100 and a NaN: the 2nd and 98th percentile are 2 and 98.
        let mut e: Vec<f32> = (0..=100).map(|v| v as f32).collect();
        e.push(f32::NAN);
        let u: Vec<f32> = (0..=50).map(|v| 2.0 * v as f32).collect();
        let ((lo, hi), u98) = styling_ranges(&e, &u);
        assert_eq!((lo, hi), (2.0, 98.0));
        assert!((u98 - 98.0).abs() < 1e-12, "{u98}");
        let ((lo, _), u98) = styling_ranges(&[f32::NAN], &[]);
        assert!(lo.is_nan() && u98.is_nan());
    }

    #[test]
    fn export_contours_writes_beside_the_geotiff_one_line_per_level() {
        let dir = tempfile::tempdir().unwrap();
        let grid = ramp();
        let (rel, n) = export_contours(
            &job("epochs/e/bathymetry_slam.tif"),
            &grid,
            &grid.bands[0],
            dir.path(),
            1.0,
        )
        .unwrap();
        assert_eq!(rel, "epochs/e/contours_slam.gpkg");
        assert!(dir.path().join(&rel).is_file());
        // Levels −9, −8 and −7 each cross the ramp once, south to north between two columns.
        assert_eq!(levels(&grid.bands[0], 1.0), [-9.0, -8.0, -7.0]);
        assert_eq!(n, 3);
    }

    #[test]
    fn export_hillshade_and_bag_write_beside_the_geotiff() {
        let dir = tempfile::tempdir().unwrap();
        let grid = ramp();
        let j = job("sessions/pre/bathymetry_slam.tif");
        let rel = export_hillshade(
            &j,
            &grid,
            &grid.bands[0],
            dir.path(),
            &light_of(&ExportParams::default()),
        )
        .unwrap();
        assert_eq!(rel, "sessions/pre/hillshade_slam.tif");
        assert!(dir.path().join(&rel).is_file());
        let rel = export_bag(
            &j,
            &grid,
            (&grid.bands[0], &grid.bands[3]),
            dir.path(),
            "wreck",
        )
        .unwrap();
        assert_eq!(rel, "sessions/pre/bathymetry_slam.bag");
        assert!(dir.path().join(&rel).is_file());
    }
}
