//! The files of a pair (output contract, docs/outputs.md): `difference_<method>.tif`,
//! `histogram_<method>.csv`, `budget_<method>.json`, `statistics.csv`.

use crate::budget::{Budget, Part};
use crate::difference::MethodResult;
use crate::stats::Bin;
use seachange_core::CoreError;
use seachange_core::atomic::{write_atomic_with, write_json_atomic};
use seachange_grid::{
    Band, Encoding, GridError, ProjectedFrame, write_geotiff, write_geotiff_with,
};
use serde_json::{Value, json};
use std::io::Write;
use std::path::Path;

/// The encoding of the smooth or mostly constant maps (MDC, occupancy).
const SMOOTH: Encoding = Encoding {
    float_predictor: true,
};

/// Band descriptions of `difference_<method>.tif`, in band order.
pub const DIFFERENCE_BANDS: [&str; 5] = [
    "change_m (elevation to - from; + = raising)",
    "sigma_m (1-sigma of change_m)",
    "significance (-1 lowering, 0 none, +1 raising; per-cell or any block scale)",
    "probability (posterior probability of real change, per-cell test)",
    "detection_scale_m (finest scale that flagged the cell; cell size = per-cell test; 0 none)",
];

/// Header of `histogram_<method>.csv`.
pub const HISTOGRAM_HEADER: &str =
    "bin_low_m,bin_high_m,area_raw_m2,volume_raw_m3,area_thresholded_m2,volume_thresholded_m3";

/// Header of `statistics.csv`.
pub const STATISTICS_HEADER: &str = "method,shift_north_m,shift_east_m,shift_down_m,alignment,compared_cells,flagged_cells,flagged_fraction,stable_cells,stable_mean_m,stable_median_m,stable_std_m,stable_rms_m,stable_nmad_m,stable_abs_median_m,stable_abs_p95_m,stable_sigma_median_m,beyond_1_96_sigma,beyond_1_96_sigma_model,within_tvu,lowering_m3,lowering_sigma_m3,raising_m3,raising_sigma_m3,net_m3,net_sigma_m3";

/// Write the difference GeoTIFF.
pub fn write_difference(
    path: &Path,
    r: &MethodResult,
    frame: &ProjectedFrame,
) -> Result<(), GridError> {
    let bands = [
        Band {
            description: DIFFERENCE_BANDS[0],
            unit: "m",
            data: &r.change_m,
        },
        Band {
            description: DIFFERENCE_BANDS[1],
            unit: "m",
            data: &r.sigma_m,
        },
        Band {
            description: DIFFERENCE_BANDS[2],
            unit: "class",
            data: &r.multiscale.class,
        },
        Band {
            description: DIFFERENCE_BANDS[3],
            unit: "probability",
            data: &r.significance.probability,
        },
        Band {
            description: DIFFERENCE_BANDS[4],
            unit: "m",
            data: &r.multiscale.scale_m,
        },
    ];
    write_geotiff(path, &r.spec, frame, &bands)
}

/// Band descriptions of `mdc_<method>.tif`: the cell scale, then one per block scale.
pub fn mdc_bands(r: &MethodResult) -> Vec<String> {
    let mut out = vec![format!(
        "mdc_cell_m (per-cell test, {:.2} m cell)",
        r.spec.cell_m
    )];
    out.extend(
        r.multiscale
            .tests
            .iter()
            .map(|t| format!("mdc_{:.2}m_m (blocks of {:.2} m)", t.scale_m, t.scale_m)),
    );
    out
}

/// Write the minimum-detectable-change GeoTIFF.
pub fn write_mdc(path: &Path, r: &MethodResult, frame: &ProjectedFrame) -> Result<(), GridError> {
    let names = mdc_bands(r);
    let bands: Vec<Band<'_>> = names
        .iter()
        .zip(&r.multiscale.mdc_m)
        .map(|(d, data)| Band {
            description: d,
            unit: "m",
            data,
        })
        .collect();
    // Smooth maps: the floating-point predictor makes them smaller (crate docs of
    // seachange_grid::geotiff).
    write_geotiff_with(path, &r.spec, frame, &bands, SMOOTH)
}

/// Band descriptions of `occupancy_<method>.tif`, in band order.
pub const OCCUPANCY_BANDS: [&str; 2] = [
    "from_s (seconds the vehicle of `from` spent over the cell near the seabed)",
    "to_s (seconds the vehicle of `to` spent over the cell near the seabed)",
];

/// Write the occupancy GeoTIFF (`from`, `to` in seconds).
pub fn write_occupancy(
    path: &Path,
    spec: &seachange_core::grid::GridSpec,
    frame: &ProjectedFrame,
    seconds: &[Vec<f32>; 2],
) -> Result<(), GridError> {
    let bands = [0, 1].map(|k| Band {
        description: OCCUPANCY_BANDS[k],
        unit: "s",
        data: &seconds[k],
    });
    write_geotiff_with(path, spec, frame, &bands, SMOOTH)
}

/// Write a histogram CSV.
pub fn write_histogram(path: &Path, bins: &[Bin]) -> Result<(), CoreError> {
    write_atomic_with(path, |w| {
        writeln!(w, "{HISTOGRAM_HEADER}")?;
        for b in bins {
            writeln!(
                w,
                "{:.6},{:.6},{},{},{},{}",
                b.low_m,
                b.high_m,
                b.area_raw_m2,
                b.volume_raw_m3,
                b.area_thresholded_m2,
                b.volume_thresholded_m3
            )?;
        }
        Ok(())
    })
}

fn num(v: f64) -> Value {
    if v.is_finite() { json!(v) } else { Value::Null }
}

fn part_json(p: &Part) -> Value {
    json!({
        "cells": p.cells,
        "area_m2": num(p.area_m2),
        "volume_m3": num(p.volume_m3),
        "volume_sigma_m3": num(p.volume_sigma_m3),
    })
}

/// A budget as JSON.
pub fn budget_json(b: &Budget) -> Value {
    json!({
        "lowering": part_json(&b.lowering),
        "raising": part_json(&b.raising),
        "net_m3": num(b.net_m3),
        "net_sigma_m3": num(b.net_sigma_m3),
    })
}

/// The content of `budget_<method>.json`.
pub fn method_json(r: &MethodResult) -> Value {
    let a = &r.alignment;
    let zones: serde_json::Map<String, Value> = r
        .zones
        .iter()
        .map(|(n, b)| (n.clone(), budget_json(b)))
        .collect();
    let mut out = json!({
        "alignment": {
            "status": a.status,
            "shift_north_m": num(a.shift_ned_m[0]),
            "shift_east_m": num(a.shift_ned_m[1]),
            "shift_down_m": num(a.shift_ned_m[2]),
            "sigma_north_m": num(a.sigma_ned_m[0]),
            "sigma_east_m": num(a.sigma_ned_m[1]),
            "sigma_down_m": num(a.sigma_ned_m[2]),
            "residual_sigma_m": num(a.residual_sigma_m),
            "masked_area_m2": num(a.masked_area_m2),
            "local_shift_median_m": num(r.local_shift_median_m),
        },
        "error_model": {
            "relative_horizontal_sigma_m": num(r.relative.horizontal_m),
            "relative_vertical_sigma_m": num(r.relative.vertical_m),
            "environment_sigma_m": num(r.relative.environment_m),
            "slope_class_upper": r.slope_class_upper.iter().map(|&u| num(f64::from(u))).collect::<Vec<_>>(),
            "calibration": r.calibration.iter().map(|&k| num(k)).collect::<Vec<_>>(),
            "variogram": {
                "nugget_m2": num(r.variogram.nugget_m2),
                "correlated_m2": num(r.variogram.correlated_m2),
                "range_m": num(r.variogram.range_m),
                "pairs": r.variogram.pairs,
            },
        },
        "cell_m": r.spec.cell_m,
        "raw": budget_json(&r.budget_raw),
        "thresholded": budget_json(&r.budget_thresholded),
        "regions": budget_json(&r.budget_regions),
        "strong_cells": {
            "z_threshold": num(r.significance.strong.z_threshold),
            "patches_kept": r.significance.strong.patches,
            "cells_kept": r.significance.strong.cells,
        },
        "multiscale": serde_json::to_value(&r.multiscale.tests).unwrap_or(Value::Null),
        "zones": zones,
        "statistics": serde_json::to_value(r.statistics).unwrap_or(Value::Null),
    });
    // Only when gap-filled cells were allowed: default outputs keep their bytes.
    if let (Some(u), Some(obj)) = (r.interpolated, out.as_object_mut()) {
        obj.insert(
            "interpolated".into(),
            serde_json::to_value(u).unwrap_or(Value::Null),
        );
    }
    out
}

/// Write `budget_<method>.json`.
pub fn write_method_json(path: &Path, r: &MethodResult) -> Result<(), CoreError> {
    write_json_atomic(path, &method_json(r))
}

/// The column `statistics.csv` gains when gap-filled cells were allowed.
pub const INTERPOLATED_COLUMN: &str = "interpolated_cells";

/// Write `statistics.csv` (one row per method, in the order given); with an
/// [`INTERPOLATED_COLUMN`] last when any method was allowed gap-filled cells.
pub fn write_statistics(path: &Path, rows: &[(String, &MethodResult)]) -> Result<(), CoreError> {
    let with_fill = rows.iter().any(|(_, r)| r.interpolated.is_some());
    write_atomic_with(path, |w| {
        if with_fill {
            writeln!(w, "{STATISTICS_HEADER},{INTERPOLATED_COLUMN}")?;
        } else {
            writeln!(w, "{STATISTICS_HEADER}")?;
        }
        for (m, r) in rows {
            let s = &r.statistics;
            let a = &r.alignment;
            let b = &r.budget_thresholded;
            write!(
                w,
                "{m},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                a.shift_ned_m[0],
                a.shift_ned_m[1],
                a.shift_ned_m[2],
                a.status,
                s.compared_cells,
                s.flagged_cells,
                s.flagged_fraction,
                s.stable_cells,
                s.stable_mean_m,
                s.stable_median_m,
                s.stable_std_m,
                s.stable_rms_m,
                s.stable_nmad_m,
                s.stable_abs_median_m,
                s.stable_abs_p95_m,
                s.stable_sigma_median_m,
                s.beyond_1_96_sigma,
                s.beyond_1_96_sigma_model,
                s.within_tvu,
                b.lowering.volume_m3,
                b.lowering.volume_sigma_m3,
                b.raising.volume_m3,
                b.raising.volume_sigma_m3,
                b.net_m3,
                b.net_sigma_m3
            )?;
            if with_fill {
                write!(w, ",{}", r.interpolated_cells())?;
            }
            writeln!(w)?;
        }
        Ok(())
    })
}
