//! The products of one bathymetry GeoTIFF: BAG, hillshade and contours, written into the
//! artifact at the GeoTIFF's published path with the product's file name.

use crate::ExportError;
use crate::bag::{BagMetadata, write_bag};
use crate::contours::{contours, levels};
use crate::gpkg::write_contours;
use crate::hillshade::{Light, write_hillshade};
use crate::params::ExportParams;
use seachange_core::robust::quantile;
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
    let m = &job.method;
    let bag = if p.bag {
        let rel = sibling(&job.published, &format!("bathymetry_{m}.bag"));
        let meta = BagMetadata {
            abstract_text: format!(
                "Bathymetry of site {site}, {} ({}), navigation method {m}, gridded at {} m.",
                job.scope, job.published, grid.spec.cell_m
            ),
            process_step: format!(
                "seachange {}: soundings georeferenced with the {m} navigation and gridded; uncertainty is the 1-sigma of band 4 of the GeoTIFF. Elevation is positive up (= -depth) in the vertical datum of the survey (depth below the sea surface at the time of survey, corrected as configured).",
                env!("CARGO_PKG_VERSION")
            ),
            date: job.date.clone(),
        };
        write_bag(
            &ensure_parent(artifact, &rel)?,
            &grid.spec,
            &grid.crs_wkt,
            elevation,
            uncertainty,
            &meta,
        )?;
        Some(rel)
    } else {
        None
    };
    let hillshade = if p.hillshade {
        let rel = sibling(&job.published, &format!("hillshade_{m}.tif"));
        let light = Light {
            azimuth_deg: p.hillshade_azimuth_deg,
            altitude_deg: p.hillshade_altitude_deg,
            z_factor: p.hillshade_z_factor,
        };
        write_hillshade(
            &ensure_parent(artifact, &rel)?,
            &grid.spec,
            &grid.crs_wkt,
            elevation,
            &light,
        )?;
        Some(rel)
    } else {
        None
    };
    let contour_file = if p.contours {
        let rel = sibling(&job.published, &format!("contours_{m}.gpkg"));
        let lines = contours(
            &grid.spec,
            elevation,
            &levels(elevation, p.contour_interval_m),
        );
        write_contours(&ensure_parent(artifact, &rel)?, &grid.crs_wkt, &lines)?;
        Some((rel, lines.len()))
    } else {
        None
    };
    let as_f64 = |b: &[f32]| b.iter().map(|&v| f64::from(v)).collect::<Vec<f64>>();
    let e = as_f64(elevation);
    Ok(GridProducts {
        elevation_range_m: (quantile(e.iter().copied(), 0.02), quantile(e, 0.98)),
        uncertainty_p98_m: quantile(as_f64(uncertainty), 0.98),
        crs_wkt: grid.crs_wkt.clone(),
        job,
        bag,
        hillshade,
        contours: contour_file,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn products_sit_beside_their_geotiff() {
        assert_eq!(
            sibling("sessions/pre/bathymetry_slam.tif", "hillshade_slam.tif"),
            "sessions/pre/hillshade_slam.tif"
        );
        assert_eq!(sibling("x.tif", "y.bag"), "y.bag");
    }
}
