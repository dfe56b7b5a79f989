//! GeoTIFF export through GDAL: named float32 bands, NaN nodata, north-up, CRS from OSR, in
//! the Cloud-Optimized GeoTIFF layout (256 × 256 tiles, DEFLATE, overviews averaged down to a
//! tile by crate::overviews). DEFLATE alone, without the floating-point predictor: on the
//! pipeline's grids the predictor made most files larger (bathymetry 25.4 → 23.4 MB without it,
//! consistency 6.7 → 5.3, difference 27.9 → 23.5) and cost a fifth of a write; the MDC and
//! occupancy maps, smooth or mostly constant, are smaller with it ([`Encoding`]).
//!
//! Grids in this crate are row-major with row 0 at the *south* edge; GeoTIFFs are north-up, so
//! rows are written in reverse. The geotransform is
//! `[east0, cell, 0, north0 + rows·cell, 0, −cell]` (pixel corners, `AREA_OR_POINT=Area`).
//! Files are written under a temporary name in the same folder and renamed into place, so a
//! crash never leaves a half-written `.tif` under the final name.

use crate::GridError;
use crate::bathy::BathyGrid;
use crate::projection::ProjectedFrame;
use gdal::raster::{Buffer, RasterCreationOptions};
use gdal::spatial_ref::SpatialRef;
use gdal::{DriverManager, Metadata};
use seachange_core::grid::{Grid, GridSpec};
use std::path::Path;

/// One band to write: a description (shown by QGIS/gdalinfo), a unit and south-first data.
#[derive(Debug, Clone, Copy)]
pub struct Band<'a> {
    /// Band description, e.g. `elevation_m (positive up, = -depth)`.
    pub description: &'a str,
    /// Unit written as band metadata `UNIT` (e.g. `m`, `count`).
    pub unit: &'a str,
    /// Values, row-major, row 0 south, `rows × cols` of them; NaN = no data.
    pub data: &'a [f32],
}

/// Descriptions of the bathymetry bands, in band order.
pub const BATHY_BANDS: [&str; 4] = [
    "elevation_m (positive up = -depth, vertical datum of the survey)",
    "std_m (standard deviation of soundings)",
    "count (soundings per cell)",
    "uncertainty_m (1-sigma: max(rms sounding sigma, std))",
];

/// How a GeoTIFF's tiles are encoded.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Encoding {
    /// The floating-point predictor (TIFF predictor 3) before DEFLATE: smaller files for
    /// smooth fields (MDC maps), larger and slower ones for noisy ones (elevations, Δ).
    pub float_predictor: bool,
}

/// Side of a GeoTIFF tile, cells.
pub const TILE_CELLS: usize = 256;

/// Write named float32 bands on `spec` (projected coordinates of `frame`) to `path`
/// (DEFLATE without a predictor, [`Encoding::default`]).
pub fn write_geotiff(
    path: &Path,
    spec: &GridSpec,
    frame: &ProjectedFrame,
    bands: &[Band<'_>],
) -> Result<(), GridError> {
    write_geotiff_with(path, spec, frame, bands, Encoding::default())
}

/// [`write_geotiff`] with a chosen [`Encoding`].
pub fn write_geotiff_with(
    path: &Path,
    spec: &GridSpec,
    frame: &ProjectedFrame,
    bands: &[Band<'_>],
    encoding: Encoding,
) -> Result<(), GridError> {
    let shown = path.display().to_string();
    if bands.is_empty() {
        return Err(GridError::Input(format!("{shown}: no bands to write")));
    }
    if spec.rows == 0 || spec.cols == 0 {
        return Err(GridError::Input(format!("{shown}: empty grid")));
    }
    for b in bands {
        if b.data.len() != spec.len() {
            return Err(GridError::Input(format!(
                "{shown}: band `{}` has {} values, the grid {} × {} = {}",
                b.description,
                b.data.len(),
                spec.rows,
                spec.cols,
                spec.len()
            )));
        }
    }
    seachange_core::atomic::write_via_temp(
        path,
        |tmp| write_to(tmp, &shown, (spec, frame), bands, encoding),
        |source| GridError::Io {
            path: path.to_path_buf(),
            source,
        },
    )
}

/// An in-memory float32 GDAL dataset of `bands` (row-major, row 0 south, as this crate's
/// grids) on `spec`, north-up, in `srs`. Every band's no-data value is `nodata`, and NaN cells
/// are written as `nodata`. Both the GeoTIFF writer and the export products start from it.
pub fn mem_dataset(
    spec: &GridSpec,
    srs: &SpatialRef,
    bands: &[&[f32]],
    nodata: f32,
) -> Result<gdal::Dataset, GridError> {
    if let Some(b) = bands.iter().find(|b| b.len() != spec.len()) {
        return Err(GridError::Input(format!(
            "a band has {} values, the grid {} × {} = {}",
            b.len(),
            spec.rows,
            spec.cols,
            spec.len()
        )));
    }
    let mem = DriverManager::get_driver_by_name("MEM")
        .map_err(GridError::gdal("MEM driver not available"))?;
    let mut ds = mem
        .create_with_band_type::<f32, _>("", spec.cols, spec.rows, bands.len())
        .map_err(GridError::gdal("creating an in-memory raster"))?;
    ds.set_spatial_ref(srs)
        .map_err(GridError::gdal("setting the CRS of an in-memory raster"))?;
    let top = spec.north0_m + spec.rows as f64 * spec.cell_m;
    ds.set_geo_transform(&[spec.east0_m, spec.cell_m, 0.0, top, 0.0, -spec.cell_m])
        .map_err(GridError::gdal(
            "setting the geotransform of an in-memory raster",
        ))?;
    for (i, data) in bands.iter().enumerate() {
        let mut band = ds
            .rasterband(i + 1)
            .map_err(GridError::gdal(format!("in-memory band {}", i + 1)))?;
        band.set_no_data_value(Some(f64::from(nodata)))
            .map_err(GridError::gdal(format!("in-memory band {} nodata", i + 1)))?;
        let mut north_up = Vec::with_capacity(spec.len());
        for r in (0..spec.rows).rev() {
            let row = &data[r * spec.cols..(r + 1) * spec.cols];
            if nodata.is_nan() {
                // NaN payloads are written as they are (the files stay byte-identical).
                north_up.extend_from_slice(row);
            } else {
                north_up.extend(row.iter().map(|&v| if v.is_nan() { nodata } else { v }));
            }
        }
        let mut buf = Buffer::new((spec.cols, spec.rows), north_up);
        band.write((0, 0), (spec.cols, spec.rows), &mut buf)
            .map_err(GridError::gdal(format!("writing in-memory band {}", i + 1)))?;
    }
    Ok(ds)
}

/// Allocate the overviews of `ds` (crate::overviews' factors) and fill them with the means of
/// `bands` (south-first).
fn add_overviews(
    ds: &mut gdal::Dataset,
    spec: &GridSpec,
    bands: &[Band<'_>],
    shown: &str,
) -> Result<(), GridError> {
    use crate::overviews::{overview_factors, overviews_north_up};
    use rayon::prelude::*;
    let factors = overview_factors(spec.rows, spec.cols, TILE_CELLS);
    if factors.is_empty() {
        return Ok(());
    }
    let levels: Vec<i32> = factors.iter().map(|&f| f as i32).collect();
    ds.build_overviews("NONE", &levels, &[])
        .map_err(GridError::gdal(format!("overviews of {shown}")))?;
    let pyramids: Vec<Vec<Vec<f32>>> = bands
        .par_iter()
        .map(|b| overviews_north_up(b.data, spec.rows, spec.cols, factors.len()))
        .collect();
    // Every allocated level is written, or GDAL averages them all itself (a pyramid short of
    // levels, or a GDAL that sizes overviews otherwise than ⌈n/f⌉).
    let gdal_average = |ds: &mut gdal::Dataset| {
        ds.build_overviews("AVERAGE", &levels, &[])
            .map_err(GridError::gdal(format!("overviews of {shown}")))
    };
    if pyramids.iter().any(|p| p.len() != factors.len()) {
        return gdal_average(ds);
    }
    for (b, pyramid) in pyramids.into_iter().enumerate() {
        for (k, data) in pyramid.into_iter().enumerate() {
            if !write_overview(ds, (b, k, factors[k]), data, spec, shown)? {
                return gdal_average(ds);
            }
        }
    }
    Ok(())
}

/// Write overview `k` (factor `f`) of band `b` (0-based), north-up `data`; false (nothing
/// written) when GDAL allocated it with another size than ⌈cols/f⌉ × ⌈rows/f⌉.
fn write_overview(
    ds: &gdal::Dataset,
    (b, k, f): (usize, usize, usize),
    data: Vec<f32>,
    spec: &GridSpec,
    shown: &str,
) -> Result<bool, GridError> {
    let context = || format!("overview {} of band {} of {shown}", k + 1, b + 1);
    let band = ds.rasterband(b + 1).map_err(GridError::gdal(context()))?;
    let mut ov = band.overview(k).map_err(GridError::gdal(context()))?;
    let (w, h) = ov.size();
    if (w, h) != (spec.cols.div_ceil(f), spec.rows.div_ceil(f)) || data.len() != w * h {
        return Ok(false);
    }
    let mut buf = Buffer::new((w, h), data);
    ov.write((0, 0), (w, h), &mut buf)
        .map_err(GridError::gdal(context()))?;
    Ok(true)
}

fn write_to(
    tmp: &Path,
    shown: &str,
    (spec, frame): (&GridSpec, &ProjectedFrame),
    bands: &[Band<'_>],
    encoding: Encoding,
) -> Result<(), GridError> {
    // Bands are assembled in memory with their overviews and copied out as a Cloud-Optimized
    // GeoTIFF (tiles and overviews, so large grids open fast in GIS and over HTTP).
    let srs = SpatialRef::from_wkt(&frame.crs_wkt).map_err(|e| GridError::Crs {
        crs: frame.crs.clone(),
        message: format!("WKT does not parse: {e}"),
    })?;
    let data: Vec<&[f32]> = bands.iter().map(|b| b.data).collect();
    let mut ds = mem_dataset(spec, &srs, &data, f32::NAN)
        .map_err(|e| GridError::Input(format!("{shown}: {e}")))?;
    ds.set_metadata_item("AREA_OR_POINT", "Area", "")
        .map_err(GridError::gdal(format!("metadata of {shown}")))?;
    for (i, b) in bands.iter().enumerate() {
        let mut band = ds
            .rasterband(i + 1)
            .map_err(GridError::gdal(format!("band {} of {shown}", i + 1)))?;
        band.set_description(b.description)
            .map_err(GridError::gdal(format!(
                "band {} description of {shown}",
                i + 1
            )))?;
        band.set_metadata_item("UNIT", b.unit, "")
            .map_err(GridError::gdal(format!("band {} unit of {shown}", i + 1)))?;
    }
    add_overviews(&mut ds, spec, bands, shown)?;
    let cog = DriverManager::get_driver_by_name("COG").map_err(GridError::gdal(
        "COG driver not available (GDAL ≥ 3.1 is needed)",
    ))?;
    let predictor = if encoding.float_predictor {
        "PREDICTOR=YES"
    } else {
        "PREDICTOR=NO"
    };
    let options: RasterCreationOptions = [
        "COMPRESS=DEFLATE",
        predictor,
        "LEVEL=1",
        "BLOCKSIZE=256",
        "OVERVIEWS=FORCE_USE_EXISTING",
        "BIGTIFF=IF_SAFER",
    ]
    .into_iter()
    .collect();
    let out = ds
        .create_copy(&cog, tmp, &options)
        .map_err(GridError::gdal(format!("writing {shown}")))?;
    out.close()
        .map_err(GridError::gdal(format!("closing {shown}")))?;
    Ok(())
}

/// A GeoTIFF read back: its geometry, CRS and every band, south row first (as written).
#[derive(Debug, Clone, PartialEq)]
pub struct RasterBands {
    /// Geometry in projected coordinates: `north0_m`/`east0_m` are the south-west corner.
    pub spec: GridSpec,
    /// The CRS as WKT (empty when the file has none).
    pub crs_wkt: String,
    /// Band descriptions, in band order.
    pub descriptions: Vec<String>,
    /// Band values, row-major, row 0 south; NaN = no data.
    pub bands: Vec<Vec<f32>>,
}

/// Read every band of a north-up GeoTIFF with square cells (as [`write_geotiff`] writes),
/// nodata values as NaN.
pub fn read_geotiff(path: &Path) -> Result<RasterBands, GridError> {
    read_geotiff_first(path, usize::MAX)
}

/// [`read_geotiff`] of the file's `first` bands only (all when it has fewer): a reader
/// that needs some bands does not decode the others.
pub fn read_geotiff_first(path: &Path, first: usize) -> Result<RasterBands, GridError> {
    let shown = path.display().to_string();
    if !path.is_file() {
        return Err(GridError::Input(format!("{shown}: no such file")));
    }
    let ds = gdal::Dataset::open(path).map_err(GridError::gdal(format!("opening {shown}")))?;
    let gt = ds
        .geo_transform()
        .map_err(GridError::gdal(format!("geotransform of {shown}")))?;
    if gt[2] != 0.0 || gt[4] != 0.0 || gt[1] <= 0.0 || (gt[5] + gt[1]).abs() > 1e-9 * gt[1] {
        return Err(GridError::Input(format!(
            "{shown}: not a north-up grid with square cells (geotransform {gt:?}); re-export it north-up"
        )));
    }
    let (cols, rows) = ds.raster_size();
    let spec = GridSpec {
        north0_m: gt[3] - rows as f64 * gt[1],
        east0_m: gt[0],
        cell_m: gt[1],
        rows,
        cols,
    };
    let crs_wkt = ds
        .spatial_ref()
        .ok()
        .and_then(|s| s.to_wkt().ok())
        .unwrap_or_default();
    let mut descriptions = Vec::new();
    let mut bands = Vec::new();
    for i in 1..=ds.raster_count().min(first) {
        let rb = ds
            .rasterband(i)
            .map_err(GridError::gdal(format!("band {i} of {shown}")))?;
        descriptions.push(rb.description().unwrap_or_default());
        let nodata = rb.no_data_value().filter(|v| v.is_finite());
        let buf = rb
            .read_as::<f32>((0, 0), (cols, rows), (cols, rows), None)
            .map_err(GridError::gdal(format!("reading band {i} of {shown}")))?;
        let north_up = buf.data();
        let mut south_first = Vec::with_capacity(spec.len());
        for r in (0..rows).rev() {
            if let Some(row) = north_up.get(r * cols..(r + 1) * cols) {
                south_first.extend(row.iter().map(|&v| match nodata {
                    Some(nd) if f64::from(v) == nd => f32::NAN,
                    _ => v,
                }));
            }
        }
        bands.push(south_first);
    }
    Ok(RasterBands {
        spec,
        crs_wkt,
        descriptions,
        bands,
    })
}

/// Write `bathymetry_<method>.tif`: elevation (−depth; the robust per-cell elevation if computed, else the mean), std,
/// count and uncertainty as float32 bands.
pub fn write_bathymetry_geotiff(
    path: &Path,
    grid: &BathyGrid,
    frame: &ProjectedFrame,
) -> Result<(), GridError> {
    let elevation = grid.elevation_m();
    let count: Vec<f32> = grid
        .count
        .iter()
        .map(|&c| if c == 0 { f32::NAN } else { c as f32 })
        .collect();
    let bands = [
        Band {
            description: BATHY_BANDS[0],
            unit: "m",
            data: &elevation,
        },
        Band {
            description: BATHY_BANDS[1],
            unit: "m",
            data: &grid.std_m,
        },
        Band {
            description: BATHY_BANDS[2],
            unit: "count",
            data: &count,
        },
        Band {
            description: BATHY_BANDS[3],
            unit: "m",
            data: &grid.uncertainty_m,
        },
    ];
    write_geotiff(path, &grid.spec, frame, &bands)
}

/// Description of the consistency band.
pub const CONSISTENCY_BAND: &str =
    "consistency_m (worst-case disagreement between submaps, Roman & Singh)";

/// Write `consistency_<method>.tif`: one float32 band in metres.
pub fn write_consistency_geotiff(
    path: &Path,
    grid: &Grid<f32>,
    frame: &ProjectedFrame,
) -> Result<(), GridError> {
    write_geotiff(
        path,
        &grid.spec,
        frame,
        &[Band {
            description: CONSISTENCY_BAND,
            unit: "m",
            data: &grid.data,
        }],
    )
}

/// Descriptions of the surface bands, in band order.
pub const SURFACE_BANDS: [&str; 3] = [
    "elevation_m (positive up = -depth; observed cells and gap-filled cells)",
    "uncertainty_m (1-sigma; filled cells: sqrt(sum w_i u_i^2 + (k d)^2))",
    "interpolated (0 observed, 1 gap-filled by natural-neighbour interpolation)",
];

/// Write `surface_<method>.tif`: elevation (observed + filled), 1-σ uncertainty and the
/// interpolated flag as float32 bands, NaN where the surface has no value.
pub fn write_surface_geotiff(
    path: &Path,
    surface: &crate::gapfill::Surface,
    frame: &ProjectedFrame,
) -> Result<(), GridError> {
    let flag = surface.interpolated_band();
    let bands = [
        Band {
            description: SURFACE_BANDS[0],
            unit: "m",
            data: &surface.elevation_m,
        },
        Band {
            description: SURFACE_BANDS[1],
            unit: "m",
            data: &surface.uncertainty_m,
        },
        Band {
            description: SURFACE_BANDS[2],
            unit: "flag",
            data: &flag,
        },
    ];
    write_geotiff(path, &surface.spec, frame, &bands)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bathy::{GridParams, grid_soundings};
    use crate::soundings::Soundings;
    use gdal::Dataset;
    use seachange_core::geodesy::LocalFrame;

    #[test]
    fn bathymetry_round_trip_through_gdal() {
        let local = LocalFrame::new(27.52, -93.47);
        let frame = ProjectedFrame::fit(&local, "EPSG:32615", [-5.0, -5.0, 5.0, 5.0]).unwrap();
        let mut pts = Soundings::default();
        // A ramp in north so that north-up ordering is visible: depth = 100 − 0.1·n.
        for i in 0..40 {
            for j in 0..30 {
                let (n, e) = (-1.0 + i as f64 * 0.05 + 0.01, -0.7 + j as f64 * 0.05 + 0.01);
                pts.push([n, e, 100.0 - 0.1 * n], 0.02, 0);
            }
        }
        let g = grid_soundings(
            &pts,
            &frame,
            &GridParams {
                cell_m: 0.1,
                ..GridParams::default()
            },
        )
        .unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bathymetry_dr.tif");
        write_bathymetry_geotiff(&path, &g, &frame).unwrap();
        let leftovers: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(leftovers.len(), 1, "temp file left behind");
        // Byte-identical when written again (no timestamps in the file).
        let again = dir.path().join("again.tif");
        write_bathymetry_geotiff(&again, &g, &frame).unwrap();
        assert_eq!(
            std::fs::read(&path).unwrap(),
            std::fs::read(&again).unwrap()
        );
        std::fs::remove_file(&again).unwrap();

        let ds = Dataset::open(&path).unwrap();
        assert_eq!(ds.raster_count(), 4);
        assert_eq!(ds.raster_size(), (g.spec.cols, g.spec.rows));
        let srs = ds.spatial_ref().unwrap();
        assert_eq!(srs.auth_code().unwrap(), 32615);
        let gt = ds.geo_transform().unwrap();
        assert!((gt[0] - g.spec.east0_m).abs() < 1e-9);
        assert!((gt[1] - 0.1).abs() < 1e-12 && gt[2] == 0.0 && gt[4] == 0.0);
        assert!((gt[5] + 0.1).abs() < 1e-12);
        assert!((gt[3] - (g.spec.north0_m + g.spec.rows as f64 * 0.1)).abs() < 1e-9);
        for (i, d) in BATHY_BANDS.iter().enumerate() {
            let b = ds.rasterband(i + 1).unwrap();
            assert_eq!(&b.description().unwrap(), d);
            assert!(b.no_data_value().unwrap().is_nan());
        }
        let elev = ds
            .rasterband(1)
            .unwrap()
            .read_as::<f32>((0, 0), ds.raster_size(), ds.raster_size(), None)
            .unwrap();
        let count = ds
            .rasterband(3)
            .unwrap()
            .read_as::<f32>((0, 0), ds.raster_size(), ds.raster_size(), None)
            .unwrap();
        let want = g.elevation_m();
        let (cols, rows) = ds.raster_size();
        let mut finite = 0;
        for r in 0..rows {
            for c in 0..cols {
                let file = elev.data()[r * cols + c];
                let mem = want[(rows - 1 - r) * cols + c];
                assert!(file.to_bits() == mem.to_bits(), "row {r} col {c}");
                let n = count.data()[r * cols + c];
                let m = g.count[(rows - 1 - r) * cols + c];
                assert!((m == 0 && n.is_nan()) || n == m as f32);
                if file.is_finite() {
                    finite += 1;
                }
            }
        }
        assert!(finite > 50);
        // North-up: the top row is shallower (elevation higher) than the bottom row, and the
        // top-left pixel's centre maps to a geographic point north of the bottom-left one.
        let top: Vec<f32> = elev.data()[..cols]
            .iter()
            .copied()
            .filter(|v| v.is_finite())
            .collect();
        let bot: Vec<f32> = elev.data()[(rows - 1) * cols..]
            .iter()
            .copied()
            .filter(|v| v.is_finite())
            .collect();
        assert!(!top.is_empty() && !bot.is_empty());
        assert!(top[0] > bot[0], "{} {}", top[0], bot[0]);
    }

    #[test]
    fn large_grids_are_cloud_optimized_with_averaged_overviews() {
        let frame = ProjectedFrame::fit(
            &LocalFrame::new(27.52, -93.47),
            "EPSG:32615",
            [0.0, 0.0, 1.0, 1.0],
        )
        .unwrap();
        let spec = GridSpec {
            north0_m: 3_044_000.0,
            east0_m: 452_000.0,
            cell_m: 0.05,
            rows: 700,
            cols: 600,
        };
        let d: Vec<f32> = (0..spec.len())
            .map(|i| {
                if i % 7 == 0 {
                    f32::NAN
                } else {
                    (i % 600) as f32 * 0.01
                }
            })
            .collect();
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("big.tif");
        let band = Band {
            description: "elevation_m",
            unit: "m",
            data: &d,
        };
        write_geotiff(&p, &spec, &frame, &[band]).unwrap();
        let ds = Dataset::open(&p).unwrap();
        assert_eq!(
            ds.metadata_item("LAYOUT", "IMAGE_STRUCTURE").as_deref(),
            Some("COG")
        );
        let b = ds.rasterband(1).unwrap();
        assert_eq!(b.block_size(), (256, 256));
        // 700 rows → 350 → 175: two levels, the last within one tile.
        assert_eq!(b.overview_count().unwrap(), 2);
        let ov = b.overview(0).unwrap();
        assert_eq!(ov.size(), (300, 350));
        let got = ov
            .read_as::<f32>((0, 0), (300, 350), (300, 350), None)
            .unwrap();
        // Overview cell (row 0 = north, col c) averages base rows 699, 698 (south-first), cols
        // 2c, 2c + 1, skipping NaN.
        for c in [0usize, 1, 77, 299] {
            let vals: Vec<f32> = [699usize, 698]
                .iter()
                .flat_map(|r| [2 * c, 2 * c + 1].map(|k| d[r * 600 + k]))
                .filter(|v| v.is_finite())
                .collect();
            let want = vals.iter().sum::<f32>() / vals.len() as f32;
            assert!((got.data()[c] - want).abs() < 1e-6, "{c}");
        }
        // With the predictor: a different file, the same values.
        let pred = dir.path().join("pred.tif");
        let smooth = Encoding {
            float_predictor: true,
        };
        write_geotiff_with(&pred, &spec, &frame, &[band], smooth).unwrap();
        assert_eq!(read_geotiff(&pred).unwrap().bands[0].len(), d.len());
        assert!(std::fs::read(&p).unwrap() != std::fs::read(&pred).unwrap());
        // Read back unchanged, and deterministic.
        let back = read_geotiff(&p).unwrap();
        let same = back.bands[0]
            .iter()
            .zip(&d)
            .all(|(a, b)| a == b || (a.is_nan() && b.is_nan()));
        assert!(same && back.descriptions[0] == "elevation_m");
        let q = dir.path().join("again.tif");
        write_geotiff(&q, &spec, &frame, &[band]).unwrap();
        assert!(std::fs::read(&p).unwrap() == std::fs::read(&q).unwrap());
    }

    #[test]
    fn generic_bands_and_bad_sizes() {
        let frame = ProjectedFrame::fit(
            &LocalFrame::new(-33.0, 151.0),
            "EPSG:32756",
            [0.0, 0.0, 1.0, 1.0],
        )
        .unwrap();
        let spec = GridSpec {
            north0_m: 6_347_000.0,
            east0_m: 334_000.0,
            cell_m: 0.5,
            rows: 2,
            cols: 3,
        };
        let d = [1.0f32, 2.0, 3.0, 4.0, f32::NAN, -6.0];
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("change.tif");
        write_geotiff(
            &p,
            &spec,
            &frame,
            &[Band {
                description: "change_m",
                unit: "m",
                data: &d,
            }],
        )
        .unwrap();
        let ds = Dataset::open(&p).unwrap();
        let b = ds.rasterband(1).unwrap();
        assert_eq!(b.description().unwrap(), "change_m");
        assert_eq!(b.metadata_item("UNIT", "").as_deref(), Some("m"));
        let v = b.read_as::<f32>((0, 0), (3, 2), (3, 2), None).unwrap();
        // row 0 of the file is the north row = data row 1.
        assert_eq!(v.data()[0], 4.0);
        assert!(v.data()[1].is_nan() && v.data()[2] == -6.0 && v.data()[3] == 1.0);
        let bad = write_geotiff(
            &dir.path().join("bad.tif"),
            &spec,
            &frame,
            &[Band {
                description: "x",
                unit: "m",
                data: &d[..5],
            }],
        );
        assert!(matches!(bad, Err(GridError::Input(_))));
        assert!(!dir.path().join("bad.tif").exists());
    }

    #[test]
    fn surface_bands_round_trip_and_same_bytes_twice() {
        let frame = ProjectedFrame::fit(
            &LocalFrame::new(-33.0, 151.0),
            "EPSG:32756",
            [0.0, 0.0, 1.0, 1.0],
        )
        .unwrap();
        let spec = GridSpec {
            north0_m: 6_347_000.0,
            east0_m: 334_000.0,
            cell_m: 0.05,
            rows: 30,
            cols: 20,
        };
        // A tilted plane with every other row empty and a 6-column hole.
        let z: Vec<f32> = (0..spec.len())
            .map(|i| {
                let (r, c) = (i / 20, i % 20);
                if r % 2 == 1 || (8..14).contains(&c) && (10..20).contains(&r) {
                    f32::NAN
                } else {
                    -50.0 + 0.01 * r as f32 + 0.02 * c as f32
                }
            })
            .collect();
        let u = vec![0.02f32; spec.len()];
        let p = crate::gapfill::FillParams {
            max_gap_m: 0.15,
            cv_cells: 100,
            seed: 1,
        };
        let surface = crate::gapfill::fill_surface(&spec, &z, &u, &p).unwrap();
        assert!(surface.filled_cells > 100);
        let dir = tempfile::tempdir().unwrap();
        let (a, b) = (dir.path().join("a.tif"), dir.path().join("b.tif"));
        write_surface_geotiff(&a, &surface, &frame).unwrap();
        write_surface_geotiff(&b, &surface, &frame).unwrap();
        assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
        let back = read_geotiff(&a).unwrap();
        assert_eq!(back.spec, spec);
        assert_eq!(back.descriptions, SURFACE_BANDS);
        let same = |x: &[f32], y: &[f32]| {
            x.iter()
                .zip(y)
                .all(|(p, q)| p.to_bits() == q.to_bits() || p.is_nan() && q.is_nan())
        };
        assert!(same(&back.bands[0], &surface.elevation_m));
        assert!(same(&back.bands[1], &surface.uncertainty_m));
        assert!(same(&back.bands[2], &surface.interpolated_band()));
        let flagged = back.bands[2].iter().filter(|&&f| f == 1.0).count();
        assert_eq!(flagged, surface.filled_cells);
    }
}
