//! Per-submap matchability: the window of the map's size centred on each SLAM submap's track
//! (the mean position of its pings in the session's navigation; a submap's swath is centred on
//! its track), scored like a map window: `matchability_<method>.csv`.

use crate::MatchabilityError;
use crate::metrics::{Model, WindowMetrics, evaluate_window};
use crate::window::{DepthRaster, WindowLattice, window_from_raster};
use seachange_core::atomic::write_atomic_with;
use seachange_core::navtable::NavTable;
use seachange_grid::submaps::SubmapSpan;
use std::io::Write;
use std::path::Path;

/// Header of `matchability_<method>.csv`.
pub const SUBMAPS_HEADER: &str = "id,first_ping_time,last_ping_time,north_m,east_m,easting_m,northing_m,coverage,sigma_weak_m,sigma_strong_m,weak_direction_deg,observed_directions,lattice_weak_m,lattice_strong_m,z_variance_m2,rugosity,normal_weak,normal_strong,ambiguous,distinctiveness";

/// One submap's row.
#[derive(Debug, Clone, PartialEq)]
pub struct SubmapRow {
    /// The submap's id and time span.
    pub span: SubmapSpan,
    /// Mean (north, east) of its pings in site NED, m (NaN without pings).
    pub ned_m: [f64; 2],
    /// The same in the grid's CRS (easting, northing), m.
    pub projected_m: [f64; 2],
    /// The window's metrics (`None` below coverage or without pings).
    pub metrics: Option<WindowMetrics>,
}

/// Mean (north, east) of the navigation samples within the span.
fn mean_position(span: &SubmapSpan, nav: &NavTable) -> Option<[f64; 2]> {
    let (mut n, mut e, mut k) = (0.0, 0.0, 0usize);
    for i in 0..nav.len() {
        let t = nav.time_s[i];
        if t >= span.first_ping_time_s && t <= span.last_ping_time_s {
            n += nav.north_m[i];
            e += nav.east_m[i];
            k += 1;
        }
    }
    (k > 0).then(|| [n / k as f64, e / k as f64])
}

/// Score the window of every submap; `to_projected` maps site (north, east) to the raster's
/// (easting, northing).
pub fn score_submaps(
    spans: &[SubmapSpan],
    nav: &NavTable,
    to_projected: &dyn Fn(f64, f64) -> (f64, f64),
    raster: &DepthRaster<'_>,
    model: &Model,
) -> Vec<SubmapRow> {
    let cell_m = model.params.cell_m.max(raster.spec.cell_m);
    spans
        .iter()
        .map(|span| {
            let Some(ned) = mean_position(span, nav) else {
                return SubmapRow {
                    span: *span,
                    ned_m: [f64::NAN; 2],
                    projected_m: [f64::NAN; 2],
                    metrics: None,
                };
            };
            let (easting, northing) = to_projected(ned[0], ned[1]);
            let lattice = WindowLattice::new(northing, easting, model.params.window_m, cell_m);
            SubmapRow {
                span: *span,
                ned_m: ned,
                projected_m: [easting, northing],
                metrics: evaluate_window(window_from_raster(raster, &lattice), model),
            }
        })
        .collect()
}

fn metric_fields(m: &Option<WindowMetrics>) -> String {
    let Some(m) = m else {
        return [
            "0", "NaN", "NaN", "NaN", "0", "NaN", "NaN", "NaN", "NaN", "NaN", "NaN", "NaN", "NaN",
        ]
        .join(",");
    };
    let i = &m.information;
    format!(
        "{},{},{},{},{},{},{},{},{},{},{},{},{}",
        m.coverage,
        i.sigma_weak_m,
        i.sigma_strong_m,
        i.weak_direction_deg,
        i.observed_directions,
        i.lattice_weak_m,
        i.lattice_strong_m,
        m.z_variance_m2,
        m.rugosity,
        m.normals.axes.weak,
        m.normals.axes.strong,
        u8::from(m.ambiguity.ambiguous),
        m.ambiguity.distinctiveness
    )
}

/// Write the rows to `path`.
pub fn write_submaps_csv(path: &Path, rows: &[SubmapRow]) -> Result<(), MatchabilityError> {
    write_atomic_with(path, |w| {
        writeln!(w, "{SUBMAPS_HEADER}")?;
        for r in rows {
            writeln!(
                w,
                "{},{},{},{},{},{},{},{}",
                r.span.id,
                r.span.first_ping_time_s,
                r.span.last_ping_time_s,
                r.ned_m[0],
                r.ned_m[1],
                r.projected_m[0],
                r.projected_m[1],
                metric_fields(&r.metrics)
            )?;
        }
        Ok(())
    })?;
    Ok(())
}
