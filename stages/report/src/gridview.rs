//! A north-up raster view of one grid band (what the maps draw), read from a GeoTIFF.

use crate::ReportError;
use std::path::Path;

/// One band of a north-up grid: row 0 is the **north** edge (raster order), NaN = no data.
#[derive(Debug, Clone, PartialEq)]
pub struct GridView {
    /// Columns.
    pub cols: usize,
    /// Rows.
    pub rows: usize,
    /// Easting of the west edge, m (projected CRS).
    pub west_m: f64,
    /// Northing of the north edge, m (projected CRS).
    pub north_m: f64,
    /// Cell size, m.
    pub cell_m: f64,
    /// Values, row-major, `rows × cols`.
    pub values: Vec<f32>,
}

impl GridView {
    /// The value at (row, col), `None` outside or when not finite.
    pub fn get(&self, row: usize, col: usize) -> Option<f32> {
        if row >= self.rows || col >= self.cols {
            return None;
        }
        self.values
            .get(row * self.cols + col)
            .copied()
            .filter(|v| v.is_finite())
    }

    /// Easting of the east edge, m.
    pub fn east_m(&self) -> f64 {
        self.west_m + self.cols as f64 * self.cell_m
    }

    /// Northing of the south edge, m.
    pub fn south_m(&self) -> f64 {
        self.north_m - self.rows as f64 * self.cell_m
    }

    /// The value of the cell containing (east, north), `None` outside or no data.
    pub fn at(&self, east_m: f64, north_m: f64) -> Option<f32> {
        let c = (east_m - self.west_m) / self.cell_m;
        let r = (self.north_m - north_m) / self.cell_m;
        if !(c >= 0.0 && r >= 0.0) {
            return None;
        }
        self.get(r as usize, c as usize)
    }

    /// The finite values, sorted ascending.
    pub fn sorted_finite(&self) -> Vec<f64> {
        let mut v: Vec<f64> = self
            .values
            .iter()
            .filter(|x| x.is_finite())
            .map(|&x| x as f64)
            .collect();
        v.sort_by(f64::total_cmp);
        v
    }

    /// Read `band` (1-based) of a north-up GeoTIFF.
    pub fn read_geotiff(path: &Path, band: usize) -> Result<GridView, ReportError> {
        let gerr = |m: String| ReportError::Gdal {
            path: path.to_path_buf(),
            message: m,
        };
        if !path.is_file() {
            return Err(ReportError::Data {
                path: path.to_path_buf(),
                message: "no such file".into(),
            });
        }
        let ds = gdal::Dataset::open(path).map_err(|e| gerr(format!("cannot open: {e}")))?;
        let gt = ds
            .geo_transform()
            .map_err(|e| gerr(format!("no geotransform: {e}")))?;
        if gt[2] != 0.0 || gt[4] != 0.0 || gt[1] <= 0.0 || (gt[5] + gt[1]).abs() > 1e-9 * gt[1] {
            return Err(ReportError::Data {
                path: path.to_path_buf(),
                message: format!(
                    "not a north-up grid with square cells (geotransform {gt:?}); re-export it north-up"
                ),
            });
        }
        let count = ds.raster_count();
        if band == 0 || band > count {
            return Err(ReportError::Data {
                path: path.to_path_buf(),
                message: format!("band {band} requested, the file has {count}"),
            });
        }
        let rb = ds
            .rasterband(band)
            .map_err(|e| gerr(format!("band {band}: {e}")))?;
        let (cols, rows) = rb.size();
        let nodata = rb.no_data_value();
        let buf = rb
            .read_as::<f32>((0, 0), (cols, rows), (cols, rows), None)
            .map_err(|e| gerr(format!("reading band {band}: {e}")))?;
        let mut values = buf.data().to_vec();
        if let Some(nd) = nodata.filter(|v| v.is_finite()) {
            for v in &mut values {
                if (*v as f64) == nd {
                    *v = f32::NAN;
                }
            }
        }
        Ok(GridView {
            cols,
            rows,
            west_m: gt[0],
            north_m: gt[3],
            cell_m: gt[1],
            values,
        })
    }
}

/// The `q` quantile (0–1) of sorted values (the core definition).
pub use seachange_core::robust::quantile_sorted as quantile;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_and_lookup() {
        let v = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert_eq!(quantile(&v, 0.5), 3.0);
        assert_eq!(quantile(&v, 0.25), 2.0);
        assert_eq!(quantile(&v, 0.1), 1.4);
        assert!(quantile(&[], 0.5).is_nan());
        let g = GridView {
            cols: 2,
            rows: 2,
            west_m: 10.0,
            north_m: 20.0,
            cell_m: 1.0,
            values: vec![1.0, 2.0, f32::NAN, 4.0],
        };
        assert_eq!(g.at(10.5, 19.5), Some(1.0));
        assert_eq!(g.at(11.5, 19.5), Some(2.0));
        assert_eq!(g.at(10.5, 18.5), None);
        assert_eq!(g.at(11.5, 18.5), Some(4.0));
        assert_eq!(g.at(9.5, 19.5), None);
        assert_eq!(g.south_m(), 18.0);
        assert_eq!(g.sorted_finite(), vec![1.0, 2.0, 4.0]);
    }
}
