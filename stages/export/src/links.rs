//! Registration links as GeoPackage lines in the site CRS, read from the slam and merge
//! stages' CSVs (never recomputed), for checking in a GIS which parts of a survey the terrain
//! tied together and which registrations were refused:
//!
//! * `sessions/<s>/links_slam.gpkg`, layer `links`: every row of the session's slam
//!   `links.csv`, a segment from the origin of submap `a` to that of submap `b` at their solved
//!   positions (`north_after_m`, `east_after_m` of `submaps.csv`);
//! * `merge/links.gpkg`, layer `links`: every session-pair link of `merge/links.csv`, a
//!   segment between the two sessions' map centres (the mean of each session's submap origins
//!   under its merged navigation);
//! * `merge/submap_links.gpkg`, layer `submap_links`: every inter-session submap link of
//!   `merge/submap_links.csv`, a segment between the two submap origins under the merged
//!   navigation (each origin is the vehicle's position at the submap's first ping).
//!
//! Every layer has a text `status` (`accepted`, or why not: `rejected` for slam,
//! `rejected_gate` / `rejected_registration` for the merge) that the QGIS project styles by
//! category, and the link's σ (m; null where the terrain does not constrain a direction).

use crate::ExportError;
use crate::gpkg::{Kind, LineFeature, Value, write_lines};
use seachange_core::csv_columns::{number, read_csv_columns};
use seachange_core::geodesy::LocalFrame;
use seachange_core::layout::{merge_links as ml, merge_submap_links as msl};
use seachange_core::layout::{slam_links as sl, slam_submaps as ss};
use seachange_core::navtable::NavTable;
use seachange_grid::ProjectedFrame;
use std::collections::BTreeMap;
use std::path::Path;

/// A segment in the local site frame: `(north, east)` of both ends, and its attribute values.
#[derive(Debug, Clone, PartialEq)]
pub struct LocalLink {
    /// `(north, east)` of the two ends, m.
    pub ends: [(f64, f64); 2],
    /// One value per field of the layer.
    pub values: Vec<Value>,
}

/// Fields of `links_slam.gpkg`.
pub const SLAM_FIELDS: &[(&str, Kind)] = &[
    ("session", Kind::Text),
    ("a", Kind::Integer),
    ("b", Kind::Integer),
    ("status", Kind::Text),
    ("reason", Kind::Text),
    ("round", Kind::Integer),
    ("sigma_north_m", Kind::Real),
    ("sigma_east_m", Kind::Real),
    ("sigma_down_m", Kind::Real),
    ("residual_rms_m", Kind::Real),
    ("overlap_fraction", Kind::Real),
];

/// Fields of `merge/links.gpkg`.
pub const MERGE_FIELDS: &[(&str, Kind)] = &[
    ("session_a", Kind::Text),
    ("session_b", Kind::Text),
    ("status", Kind::Text),
    ("reason", Kind::Text),
    ("sigma_north_m", Kind::Real),
    ("sigma_east_m", Kind::Real),
    ("sigma_down_m", Kind::Real),
    ("residual_rms_m", Kind::Real),
    ("chi2", Kind::Real),
];

/// Fields of `merge/submap_links.gpkg`.
pub const SUBMAP_FIELDS: &[(&str, Kind)] = &[
    ("session_a", Kind::Text),
    ("submap_a", Kind::Integer),
    ("session_b", Kind::Text),
    ("submap_b", Kind::Integer),
    ("status", Kind::Text),
    ("sigma_north_m", Kind::Real),
    ("sigma_east_m", Kind::Real),
    ("residual_north_m", Kind::Real),
    ("residual_east_m", Kind::Real),
    ("chi2", Kind::Real),
];

/// A submap of `submaps.csv`: its first ping time and solved origin `(north, east)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Origin {
    /// UNIX time of the first ping, s.
    pub first_ping_time: f64,
    /// Solved origin (after the slam solve), m.
    pub after: (f64, f64),
}

fn input(e: String) -> ExportError {
    ExportError::Input(e)
}

fn integer(path: &Path, cell: &str) -> Result<i64, ExportError> {
    cell.trim()
        .parse()
        .map_err(|_| input(format!("{}: `{cell}` is not an integer", path.display())))
}

/// The submaps of a slam `submaps.csv` by id.
pub fn read_origins(path: &Path) -> Result<BTreeMap<i64, Origin>, ExportError> {
    let rows = read_csv_columns(
        path,
        &[
            ss::ID,
            ss::FIRST_PING_TIME,
            ss::NORTH_AFTER_M,
            ss::EAST_AFTER_M,
        ],
    )
    .map_err(input)?;
    rows.iter()
        .map(|r| {
            let o = Origin {
                first_ping_time: number(&r[1]),
                after: (number(&r[2]), number(&r[3])),
            };
            Ok((integer(path, &r[0])?, o))
        })
        .collect()
}

/// The links of a slam `links.csv` between the solved origins of `origins`; links whose
/// submaps are unknown or unplaced are left out (their count is returned).
pub fn slam_links(
    session: &str,
    links_csv: &Path,
    origins: &BTreeMap<i64, Origin>,
) -> Result<(Vec<LocalLink>, usize), ExportError> {
    let cols = [
        sl::A,
        sl::B,
        sl::ACCEPTED,
        sl::REASON,
        sl::ROUND,
        sl::SIGMA_X_M,
        sl::SIGMA_Y_M,
        sl::SIGMA_Z_M,
        sl::RESIDUAL_RMS_M,
        sl::OVERLAP_FRACTION,
    ];
    let rows = read_csv_columns(links_csv, &cols).map_err(input)?;
    let mut out = Vec::new();
    let mut skipped = 0;
    for r in &rows {
        let (a, b) = (integer(links_csv, &r[0])?, integer(links_csv, &r[1])?);
        let ends = match (origins.get(&a), origins.get(&b)) {
            (Some(p), Some(q)) if finite(p.after) && finite(q.after) => [p.after, q.after],
            _ => {
                skipped += 1;
                continue;
            }
        };
        let status = if r[2].trim() == "1" {
            "accepted"
        } else {
            "rejected"
        };
        out.push(LocalLink {
            ends,
            values: vec![
                Value::Text(session.to_string()),
                Value::Integer(a),
                Value::Integer(b),
                Value::Text(status.into()),
                Value::Text(r[3].clone()),
                Value::Integer(integer(links_csv, &r[4])?),
                Value::Real(number(&r[5])),
                Value::Real(number(&r[6])),
                Value::Real(number(&r[7])),
                Value::Real(number(&r[8])),
                Value::Real(number(&r[9])),
            ],
        });
    }
    Ok((out, skipped))
}

fn finite(p: (f64, f64)) -> bool {
    p.0.is_finite() && p.1.is_finite()
}

/// Where the submaps of one session are under the merged navigation: `(north, east)` of the
/// vehicle at each submap's first ping, by submap id.
pub fn merged_origins(
    origins: &BTreeMap<i64, Origin>,
    merged: &NavTable,
) -> BTreeMap<i64, (f64, f64)> {
    origins
        .iter()
        .filter_map(|(&id, o)| {
            let p = merged.pose_at(o.first_ping_time)?;
            finite((p.north_m, p.east_m)).then_some((id, (p.north_m, p.east_m)))
        })
        .collect()
}

/// The mean of a session's placed origins (its map centre), `None` without any.
pub fn centre(placed: &BTreeMap<i64, (f64, f64)>) -> Option<(f64, f64)> {
    let n = placed.len() as f64;
    (n > 0.0).then(|| {
        let (s0, s1) = placed
            .values()
            .fold((0.0, 0.0), |(a, b), (n, e)| (a + n, b + e));
        (s0 / n, s1 / n)
    })
}

/// The session-pair links of `merge/links.csv` between the sessions' map centres.
pub fn merge_links(
    links_csv: &Path,
    centres: &BTreeMap<String, (f64, f64)>,
) -> Result<(Vec<LocalLink>, usize), ExportError> {
    let cols = [
        ml::SESSION_A,
        ml::SESSION_B,
        ml::STATUS,
        ml::REASON,
        ml::SIGMA_NORTH_M,
        ml::SIGMA_EAST_M,
        ml::SIGMA_DOWN_M,
        ml::RESIDUAL_RMS_M,
        ml::CHI2,
    ];
    let rows = read_csv_columns(links_csv, &cols).map_err(input)?;
    let mut out = Vec::new();
    let mut skipped = 0;
    for r in &rows {
        let (Some(&p), Some(&q)) = (centres.get(&r[0]), centres.get(&r[1])) else {
            skipped += 1;
            continue;
        };
        let mut values: Vec<Value> = r[..4].iter().map(|t| Value::Text(t.clone())).collect();
        values.extend(r[4..].iter().map(|t| Value::Real(number(t))));
        out.push(LocalLink {
            ends: [p, q],
            values,
        });
    }
    Ok((out, skipped))
}

/// 1-σ (north, east) of a 2 × 2 information matrix `[nn, ne; ne, ee]` (NaN when singular).
pub fn sigma_of_information(nn: f64, ne: f64, ee: f64) -> (f64, f64) {
    let det = nn * ee - ne * ne;
    if !(det.is_finite() && det > 0.0) {
        return (f64::NAN, f64::NAN);
    }
    ((ee / det).sqrt(), (nn / det).sqrt())
}

/// The inter-session submap links of `merge/submap_links.csv` between the submap origins
/// under the merged navigation (`placed`: session → submap id → position).
pub fn submap_links(
    links_csv: &Path,
    placed: &BTreeMap<String, BTreeMap<i64, (f64, f64)>>,
) -> Result<(Vec<LocalLink>, usize), ExportError> {
    let cols = [
        msl::SESSION_A,
        msl::SUBMAP_A,
        msl::SESSION_B,
        msl::SUBMAP_B,
        msl::STATUS,
        msl::INFO_NN,
        msl::INFO_NE,
        msl::INFO_EE,
        msl::RESIDUAL_NORTH_M,
        msl::RESIDUAL_EAST_M,
        msl::CHI2,
    ];
    let rows = read_csv_columns(links_csv, &cols).map_err(input)?;
    let mut out = Vec::new();
    let mut skipped = 0;
    for r in &rows {
        let (ka, kb) = (integer(links_csv, &r[1])?, integer(links_csv, &r[3])?);
        let at = |s: &String, k: i64| placed.get(s).and_then(|m| m.get(&k)).copied();
        let (Some(p), Some(q)) = (at(&r[0], ka), at(&r[2], kb)) else {
            skipped += 1;
            continue;
        };
        let (sn, se) = sigma_of_information(number(&r[5]), number(&r[6]), number(&r[7]));
        out.push(LocalLink {
            ends: [p, q],
            values: vec![
                Value::Text(r[0].clone()),
                Value::Integer(ka),
                Value::Text(r[2].clone()),
                Value::Integer(kb),
                Value::Text(r[4].clone()),
                Value::Real(sn),
                Value::Real(se),
                Value::Real(number(&r[8])),
                Value::Real(number(&r[9])),
                Value::Real(number(&r[10])),
            ],
        });
    }
    Ok((out, skipped))
}

/// Write `links` to a GeoPackage layer in the site CRS (`ProjectedFrame::fit` over their
/// extent, as the trajectories); an empty set writes an empty layer.
pub fn write_links(
    path: &Path,
    layer: &str,
    fields: &[(&str, Kind)],
    links: &[LocalLink],
    local: &LocalFrame,
    crs: &str,
) -> Result<(), ExportError> {
    let (mut n0, mut e0, mut n1, mut e1) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for &(n, e) in links.iter().flat_map(|l| l.ends.iter()) {
        (n0, n1, e0, e1) = (n0.min(n), n1.max(n), e0.min(e), e1.max(e));
    }
    let frame = ProjectedFrame::fit(local, crs, [n0 - 1.0, e0 - 1.0, n1 + 1.0, e1 + 1.0])?;
    let features: Vec<LineFeature> = links
        .iter()
        .map(|l| LineFeature {
            points: l
                .ends
                .iter()
                .map(|&(n, e)| frame.to_projected(n, e))
                .collect(),
            values: l.values.clone(),
        })
        .collect();
    write_lines(path, &frame.crs_wkt, layer, fields, &features)
}

#[cfg(test)]
#[path = "links_tests.rs"]
mod tests;
