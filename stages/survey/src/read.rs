//! Reading and validating a bundle folder into a [`Bundle`].
//!
//! Each file goes through the same steps: parse (CSV or Parquet) into raw columns; drop rows
//! with missing values (warning); check value rules (error naming file, line/row, column);
//! sort by time and drop repeated times (warnings); list time gaps longer than the sensor's
//! threshold (warning). See docs/bundle-format.md for the rules.

use crate::csv_read::read_csv_file;
use crate::error::SurveyError;
use crate::layout::*;
use crate::parquet_io::read_pings_parquet_raw;
use crate::repair::{FIRST_LINES, Rule, check, drop_missing, gaps, sort_dedupe};
use crate::session::read_session;
use crate::table::RawTable;
use crate::types::*;
use seachange_core::stage::Warning;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Time-gap thresholds, s: a gap between consecutive records longer than this is listed
/// as a `time_gaps` warning. These are also the `[ingest]` parameters of the ingest stage.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IngestOptions {
    /// nav/attitude.csv, s.
    pub attitude_gap_s: f64,
    /// nav/dvl.csv, s.
    pub dvl_gap_s: f64,
    /// nav/depth.csv, s.
    pub depth_gap_s: f64,
    /// nav/usbl.csv, s.
    pub usbl_gap_s: f64,
    /// nav/lbl.csv, s.
    pub lbl_gap_s: f64,
    /// Between consecutive pings, s.
    pub pings_gap_s: f64,
    /// env/tide.csv, s.
    pub tide_gap_s: f64,
    /// env/barometer.csv, s.
    pub barometer_gap_s: f64,
}

impl Default for IngestOptions {
    fn default() -> Self {
        IngestOptions {
            attitude_gap_s: 1.0,
            dvl_gap_s: 2.0,
            depth_gap_s: 5.0,
            usbl_gap_s: 60.0,
            lbl_gap_s: 60.0,
            pings_gap_s: 2.0,
            tide_gap_s: 3600.0,
            barometer_gap_s: 3600.0,
        }
    }
}

impl IngestOptions {
    /// Check every threshold against its declared range (`[ingest]` docs).
    pub fn check(&self) -> Result<(), String> {
        seachange_core::params::check_typed(&crate::stage::PARAM_DOCS, self)
    }
}

/// Read and validate the bundle folder `dir` with the default gap thresholds.
///
/// # Examples
///
/// ```
/// use seachange_survey::{PingFormat, read_bundle, sample::small_bundle, write_bundle};
/// let dir = tempfile::tempdir()?;
/// let bundle = small_bundle();
/// write_bundle(&bundle, dir.path(), PingFormat::Csv)?;
/// let back = read_bundle(dir.path())?;
/// assert!(back.warnings.is_empty()); // a valid bundle reads without repairs
/// assert_eq!(back.pings.len(), bundle.pings.len());
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn read_bundle(dir: &Path) -> Result<Bundle, SurveyError> {
    read_bundle_with(dir, &IngestOptions::default())
}

/// Read and validate the bundle folder `dir`. Errors name the file, line (CSV) or row
/// (Parquet) and column; repaired problems are returned in `Bundle::warnings`.
pub fn read_bundle_with(dir: &Path, opts: &IngestOptions) -> Result<Bundle, SurveyError> {
    opts.check().map_err(SurveyError::Invalid)?;
    if !dir.is_dir() {
        return Err(SurveyError::file(
            dir,
            "not a bundle folder (it does not exist or is not a folder)",
        ));
    }
    let meta = read_session(dir)?;
    let mut w = Vec::new();
    let attitude = read_attitude(dir, opts, &mut w)?;
    let dvl = read_dvl(dir, opts, &mut w)?;
    let depth = read_depth(dir, opts, &mut w)?;
    let usbl = read_usbl(dir, opts, &mut w)?;
    let lbl = read_lbl(dir, &meta, opts, &mut w)?;
    let pings = read_pings_with(dir, opts, &mut w)?;
    let tide = read_tide(dir, opts, &mut w)?;
    let barometer = read_barometer(dir, opts, &mut w)?;
    let ctd = read_ctd(dir, &mut w)?;
    Ok(Bundle {
        meta,
        attitude,
        dvl,
        depth,
        usbl,
        lbl,
        pings,
        tide,
        barometer,
        ctd,
        warnings: w,
    })
}

fn required(
    dir: &Path,
    rel: &str,
    names: &'static [&'static str],
    text_col: Option<usize>,
    hint: &str,
) -> Result<RawTable, SurveyError> {
    let t = read_csv_file(dir, rel, names, text_col)?.ok_or_else(|| SurveyError::MissingFile {
        file: dir.join(rel),
        hint: format!("{hint}; columns: {}", names.join(",")),
    })?;
    if !t.has_header {
        return Err(SurveyError::file(
            &t.path,
            format!(
                "no header row; the first line that is not a comment must name the columns: {}",
                names.join(",")
            ),
        ));
    }
    if t.rows() == 0 {
        return Err(SurveyError::file(&t.path, "no data rows after the header"));
    }
    Ok(t)
}

fn optional(
    dir: &Path,
    rel: &str,
    names: &'static [&'static str],
    text_col: Option<usize>,
    w: &mut Vec<Warning>,
) -> Result<Option<RawTable>, SurveyError> {
    match read_csv_file(dir, rel, names, text_col)? {
        None => {
            w.push(
                Warning::new(
                    "optional_file_absent",
                    format!("{rel}: optional file is absent"),
                )
                .in_file(rel)
                .with_lines(1, vec![]),
            );
            Ok(None)
        }
        Some(t) if !t.has_header || t.rows() == 0 => {
            w.push(
                Warning::new(
                    "optional_file_empty",
                    format!("{rel}: optional file holds no data rows; it is ignored"),
                )
                .in_file(rel)
                .with_lines(1, vec![]),
            );
            Ok(None)
        }
        Some(t) => Ok(Some(t)),
    }
}

/// Shared time-series repair: drop missing, run rules, sort/dedupe, gaps; fail if nothing is
/// left.
fn finish(
    t: &mut RawTable,
    rules: &[(usize, Rule)],
    gap_s: Option<f64>,
    w: &mut Vec<Warning>,
) -> Result<(), SurveyError> {
    finish_keyed(t, rules, gap_s, TIME_KEY, w)
}

/// The record key for ordering and duplicates: the first `.0` columns, described as `.1`.
type Key = (usize, &'static str);
const TIME_KEY: Key = (1, "time");

fn finish_keyed(
    t: &mut RawTable,
    rules: &[(usize, Rule)],
    gap_s: Option<f64>,
    key: Key,
    w: &mut Vec<Warning>,
) -> Result<(), SurveyError> {
    drop_missing(t, w, |_, _, _| false);
    validate(t, rules, gap_s, key, w)
}

fn validate(
    t: &mut RawTable,
    rules: &[(usize, Rule)],
    gap_s: Option<f64>,
    key: Key,
    w: &mut Vec<Warning>,
) -> Result<(), SurveyError> {
    for &(c, r) in rules {
        check(t, c, r)?;
    }
    sort_dedupe(t, key.0, key.1, true, w);
    if let Some(g) = gap_s {
        gaps(t, g, w);
    }
    if t.rows() == 0 {
        return Err(SurveyError::file(
            &t.path,
            "no usable rows remain after dropping rows with missing values",
        ));
    }
    Ok(())
}

fn take(t: &mut RawTable, c: usize) -> Vec<f64> {
    t.cols.get_mut(c).map(std::mem::take).unwrap_or_default()
}

fn read_attitude(
    dir: &Path,
    o: &IngestOptions,
    w: &mut Vec<Warning>,
) -> Result<Attitude, SurveyError> {
    let mut t = required(
        dir,
        ATTITUDE,
        &ATTITUDE_COLS,
        None,
        "vehicle roll, pitch and heading",
    )?;
    finish(
        &mut t,
        &[
            (0, Rule::Time),
            (1, Rule::Within(-90.0, 90.0, "roll", "degrees")),
            (2, Rule::Within(-90.0, 90.0, "pitch", "degrees")),
            (3, Rule::Within(0.0, 360.0, "heading", "degrees")),
        ],
        Some(o.attitude_gap_s),
        w,
    )?;
    Ok(Attitude {
        time_s: take(&mut t, 0),
        roll_deg: take(&mut t, 1),
        pitch_deg: take(&mut t, 2),
        heading_deg: take(&mut t, 3),
    })
}

fn read_dvl(dir: &Path, o: &IngestOptions, w: &mut Vec<Warning>) -> Result<Dvl, SurveyError> {
    let mut t = required(
        dir,
        DVL,
        &DVL_COLS,
        None,
        "DVL bottom-track velocity in the DVL frame",
    )?;
    // A NaN velocity with bottom lock is a missing value like an empty field.
    let mut extra = Vec::new();
    for i in 0..t.rows() {
        if t.cols[4][i] == 1.0 {
            let m = (1..4).fold(0u64, |m, c| m | (u64::from(t.cols[c][i].is_nan()) << c));
            if m != 0 {
                extra.push((i, m));
            }
        }
    }
    if !extra.is_empty() {
        t.missing.extend(extra);
        t.missing.sort_unstable();
        t.missing.dedup_by(|b, a| {
            if a.0 == b.0 {
                a.1 |= b.1;
                true
            } else {
                false
            }
        });
    }
    // Without bottom lock, missing velocities are allowed (kept as NaN).
    drop_missing(&mut t, w, |t, row, mask| {
        mask & (1 << 4) == 0 && t.cols[4].get(row) == Some(&0.0)
    });
    validate(
        &mut t,
        &[
            (0, Rule::Time),
            (1, Rule::FiniteOrNan),
            (2, Rule::FiniteOrNan),
            (3, Rule::FiniteOrNan),
            (4, Rule::Flag),
        ],
        Some(o.dvl_gap_s),
        TIME_KEY,
        w,
    )?;
    Ok(Dvl {
        time_s: take(&mut t, 0),
        vx_mps: take(&mut t, 1),
        vy_mps: take(&mut t, 2),
        vz_mps: take(&mut t, 3),
        bottom_lock: take(&mut t, 4).into_iter().map(|v| v == 1.0).collect(),
    })
}

fn read_depth(dir: &Path, o: &IngestOptions, w: &mut Vec<Warning>) -> Result<Depth, SurveyError> {
    let mut t = required(
        dir,
        DEPTH,
        &DEPTH_COLS,
        None,
        "absolute pressure at the depth sensor",
    )?;
    finish(
        &mut t,
        &[
            (0, Rule::Time),
            (1, Rule::NonNegative(f64::MAX, "pressure", "dbar")),
        ],
        Some(o.depth_gap_s),
        w,
    )?;
    Ok(Depth {
        time_s: take(&mut t, 0),
        pressure_dbar: take(&mut t, 1),
    })
}

fn read_usbl(
    dir: &Path,
    o: &IngestOptions,
    w: &mut Vec<Warning>,
) -> Result<Option<Usbl>, SurveyError> {
    let Some(mut t) = optional(dir, USBL, &USBL_COLS, None, w)? else {
        return Ok(None);
    };
    finish(
        &mut t,
        &[
            (0, Rule::Time),
            (1, Rule::Within(-90.0, 90.0, "latitude", "degrees")),
            (2, Rule::Within(-180.0, 360.0, "longitude", "degrees")),
            (3, Rule::Finite),
        ],
        Some(o.usbl_gap_s),
        w,
    )?;
    Ok(Some(Usbl {
        time_s: take(&mut t, 0),
        lat_deg: take(&mut t, 1),
        lon_deg: take(&mut t, 2),
        depth_m: take(&mut t, 3),
    }))
}

fn read_lbl(
    dir: &Path,
    meta: &SessionMeta,
    o: &IngestOptions,
    w: &mut Vec<Warning>,
) -> Result<Option<Lbl>, SurveyError> {
    let Some(mut t) = optional(dir, LBL, &LBL_COLS, Some(1), w)? else {
        return Ok(None);
    };
    // Interned ids → sorted ids.
    let mut order: Vec<usize> = (0..t.texts.len()).collect();
    order.sort_by(|&a, &b| t.texts[a].cmp(&t.texts[b]));
    let mut remap = vec![0u32; t.texts.len()];
    for (new, &old) in order.iter().enumerate() {
        remap[old] = new as u32;
    }
    let ids: Vec<String> = order.iter().map(|&i| t.texts[i].clone()).collect();
    for v in &mut t.cols[1] {
        if v.is_finite()
            && let Some(&r) = remap.get(*v as usize)
        {
            *v = f64::from(r);
        }
    }
    // Ranges to several beacons at the same time are normal: a record is (time, beacon).
    finish_keyed(
        &mut t,
        &[
            (0, Rule::Time),
            (2, Rule::NonNegative(f64::MAX, "range", "m")),
        ],
        Some(o.lbl_gap_s),
        (2, "time and beacon"),
        w,
    )?;
    let beacon: Vec<u32> = take(&mut t, 1).into_iter().map(|v| v as u32).collect();
    let known: Vec<bool> = ids
        .iter()
        .map(|id| meta.lbl.beacons.iter().any(|b| &b.id == id))
        .collect();
    let unknown_rows: Vec<u32> = beacon
        .iter()
        .zip(&t.lines)
        .filter(|(b, _)| !known.get(**b as usize).copied().unwrap_or(false))
        .map(|(_, l)| *l)
        .collect();
    if !unknown_rows.is_empty() {
        let names: Vec<&str> = ids
            .iter()
            .zip(&known)
            .filter(|(_, k)| !**k)
            .map(|(i, _)| i.as_str())
            .collect();
        let mut first: Vec<u64> = unknown_rows.iter().map(|&l| u64::from(l)).collect();
        first.sort_unstable();
        first.truncate(FIRST_LINES);
        w.push(
            Warning::new(
                "unknown_beacon",
                format!(
                    "{LBL}: {} rows name beacons not listed in session.toml [[lbl.beacons]] ({}); they are kept, with no prior position",
                    unknown_rows.len(),
                    names.join(", ")
                ),
            )
            .in_file(LBL)
            .with_lines(unknown_rows.len() as u64, first),
        );
    }
    Ok(Some(Lbl {
        time_s: take(&mut t, 0),
        beacon,
        range_m: take(&mut t, 2),
        beacon_ids: ids,
    }))
}

fn read_tide(
    dir: &Path,
    o: &IngestOptions,
    w: &mut Vec<Warning>,
) -> Result<Option<Tide>, SurveyError> {
    let Some(mut t) = optional(dir, TIDE, &TIDE_COLS, None, w)? else {
        return Ok(None);
    };
    finish(
        &mut t,
        &[(0, Rule::Time), (1, Rule::Finite)],
        Some(o.tide_gap_s),
        w,
    )?;
    Ok(Some(Tide {
        time_s: take(&mut t, 0),
        height_m: take(&mut t, 1),
    }))
}

fn read_barometer(
    dir: &Path,
    o: &IngestOptions,
    w: &mut Vec<Warning>,
) -> Result<Option<Barometer>, SurveyError> {
    let Some(mut t) = optional(dir, BAROMETER, &BAROMETER_COLS, None, w)? else {
        return Ok(None);
    };
    finish(
        &mut t,
        &[
            (0, Rule::Time),
            (1, Rule::NonNegative(f64::MAX, "pressure", "hPa")),
        ],
        Some(o.barometer_gap_s),
        w,
    )?;
    Ok(Some(Barometer {
        time_s: take(&mut t, 0),
        pressure_hpa: take(&mut t, 1),
    }))
}

fn read_ctd(dir: &Path, w: &mut Vec<Warning>) -> Result<Option<Ctd>, SurveyError> {
    let Some(mut t) = optional(dir, CTD, &CTD_COLS, None, w)? else {
        return Ok(None);
    };
    drop_missing(&mut t, w, |_, _, _| false);
    check(&t, 0, Rule::NonNegative(f64::MAX, "pressure", "dbar"))?;
    check(&t, 1, Rule::Finite)?;
    check(&t, 2, Rule::NonNegative(f64::MAX, "salinity", "PSU"))?;
    sort_dedupe(&mut t, 1, "pressure", false, w);
    if t.rows() == 0 {
        return Ok(None);
    }
    Ok(Some(Ctd {
        pressure_dbar: take(&mut t, 0),
        temperature_c: take(&mut t, 1),
        salinity_psu: take(&mut t, 2),
    }))
}

/// Read and validate only the pings of bundle folder `dir` (Parquet preferred; both present
/// is an error), returning them with the warnings.
pub fn read_pings(dir: &Path, opts: &IngestOptions) -> Result<(Pings, Vec<Warning>), SurveyError> {
    let mut w = Vec::new();
    let p = read_pings_with(dir, opts, &mut w)?;
    Ok((p, w))
}

fn read_pings_with(
    dir: &Path,
    o: &IngestOptions,
    w: &mut Vec<Warning>,
) -> Result<Pings, SurveyError> {
    let pq = dir.join(PINGS_PARQUET);
    let csv = dir.join(PINGS_CSV);
    let t = match (pq.exists(), csv.exists()) {
        (true, true) => {
            return Err(SurveyError::file(
                dir.join("sonar"),
                "both pings.parquet and pings.csv exist; keep one",
            ));
        }
        (true, false) => read_pings_parquet_raw(&pq, PINGS_PARQUET)?,
        (false, true) => required(dir, PINGS_CSV, &PINGS_COLS, None, "multibeam soundings")?,
        (false, false) => {
            return Err(SurveyError::MissingFile {
                file: pq,
                hint: format!(
                    "multibeam soundings as sonar/pings.parquet or sonar/pings.csv; columns: {}",
                    PINGS_COLS.join(",")
                ),
            });
        }
    };
    pings_from_raw(t, o.pings_gap_s, w)
}

fn pings_from_raw(mut t: RawTable, gap_s: f64, w: &mut Vec<Warning>) -> Result<Pings, SurveyError> {
    if t.rows() == 0 {
        return Err(SurveyError::file(&t.path, "no soundings"));
    }
    drop_missing(&mut t, w, |_, _, _| false);
    check(&t, 0, Rule::Time)?;
    check(&t, 1, Rule::Index)?;
    check(&t, 2, Rule::Within(-180.0, 180.0, "beam angle", "degrees"))?;
    check(&t, 3, Rule::NonNegative(f64::from(f32::MAX), "range", "m"))?;
    sort_dedupe(&mut t, 2, "time and beam", true, w);
    gaps(&t, gap_s, w);
    if t.rows() == 0 {
        return Err(SurveyError::file(
            &t.path,
            "no usable soundings remain after dropping rows with missing values",
        ));
    }
    let n = t.rows();
    if u32::try_from(n).is_err() {
        return Err(SurveyError::file(
            &t.path,
            format!("{n} soundings is more than one file may hold (2^32 - 1); split the session"),
        ));
    }
    let time = take(&mut t, 0);
    let mut ping_time_s = Vec::new();
    let mut ping_start = Vec::new();
    for (i, &ti) in time.iter().enumerate() {
        if i == 0 || ti != time[i - 1] {
            ping_time_s.push(ti);
            ping_start.push(i as u32);
        }
    }
    ping_start.push(n as u32);
    let beam = t.cols[1].iter().map(|&b| b as u32).collect();
    let angle_deg = t.cols[2].iter().map(|&a| a as f32).collect();
    let range_m = t.cols[3].iter().map(|&r| r as f32).collect();
    Ok(Pings {
        ping_time_s,
        ping_start,
        beam,
        angle_deg,
        range_m,
    })
}
