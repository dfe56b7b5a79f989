//! The ingest stage's artifact: the validated [`Bundle`] as column files
//! (`seachange_core::columns::Table`), so later stages load it without re-parsing text.
//!
//! ```text
//! attitude.col   time_s, roll_deg, pitch_deg, heading_deg                 (f64)
//! dvl.col        time_s, vx_mps, vy_mps, vz_mps (f64), bottom_lock (u8 0/1)
//! depth.col      time_s, pressure_dbar                                    (f64)
//! usbl.col       time_s, lat_deg, lon_deg, depth_m                  (only when present)
//! lbl.col        time_s (f64), beacon (u32), range_m (f64); meta beacon_ids   (when present)
//! pings.col      ping_time_s (f64), ping_start (u32, pings+1), beam (u32), angle_deg, range_m (f32)
//! tide.col, barometer.col, ctd.col                                  (only when present)
//! session.toml   the session metadata (TOML keeps every float exact)
//! warnings.json  the ingest warnings
//! source.json    {"bundle_dir": "<the bundle folder that was read>"}
//! ```

use crate::error::SurveyError;
use crate::types::*;
use seachange_core::atomic::{read_json, write_json_atomic};
use seachange_core::columns::{Column, Table};
use seachange_core::stage::Warning;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// `source.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Source {
    /// The bundle folder the artifact was read from.
    pub bundle_dir: PathBuf,
}

/// A record type stored as one column file `<FILE>.col` of the artifact. The column names
/// of each file are one constant array, destructured by both [`ColumnFile::to_table`] and
/// [`ColumnFile::from_table`], so the writer and the reader cannot disagree.
trait ColumnFile: Sized {
    /// The file stem (`attitude` → `attitude.col`).
    const FILE: &'static str;
    /// The record as a table, columns in file order.
    fn to_table(&self) -> Table;
    /// The record from the table read from `path`, every column checked.
    fn from_table(t: Table, path: &Path) -> Result<Self, SurveyError>;
}

/// Columns of `attitude.col`.
const ATTITUDE_COLS: [&str; 4] = ["time_s", "roll_deg", "pitch_deg", "heading_deg"];
/// Columns of `dvl.col`.
const DVL_COLS: [&str; 5] = ["time_s", "vx_mps", "vy_mps", "vz_mps", "bottom_lock"];
/// Columns of `depth.col`.
const DEPTH_COLS: [&str; 2] = ["time_s", "pressure_dbar"];
/// Columns of `usbl.col`.
const USBL_COLS: [&str; 4] = ["time_s", "lat_deg", "lon_deg", "depth_m"];
/// Columns of `lbl.col`.
const LBL_COLS: [&str; 3] = ["time_s", "beacon", "range_m"];
/// Table metadata key of `lbl.col` holding the beacon ids.
const LBL_BEACON_IDS: &str = "beacon_ids";
/// Columns of `pings.col`.
const PINGS_COLS: [&str; 5] = ["ping_time_s", "ping_start", "beam", "angle_deg", "range_m"];
/// Columns of `tide.col`.
const TIDE_COLS: [&str; 2] = ["time_s", "height_m"];
/// Columns of `barometer.col`.
const BAROMETER_COLS: [&str; 2] = ["time_s", "pressure_hpa"];
/// Columns of `ctd.col`.
const CTD_COLS: [&str; 3] = ["pressure_dbar", "temperature_c", "salinity_psu"];
/// The session metadata file.
const SESSION_FILE: &str = "session.toml";
/// The ingest warnings file.
const WARNINGS_FILE: &str = "warnings.json";
/// The provenance file.
const SOURCE_FILE: &str = "source.json";

fn f64c(v: &[f64]) -> Column {
    Column::F64(v.to_vec())
}

impl ColumnFile for Attitude {
    const FILE: &'static str = "attitude";
    fn to_table(&self) -> Table {
        let [time, roll, pitch, heading] = ATTITUDE_COLS;
        Table::new()
            .with(time, f64c(&self.time_s))
            .with(roll, f64c(&self.roll_deg))
            .with(pitch, f64c(&self.pitch_deg))
            .with(heading, f64c(&self.heading_deg))
    }
    fn from_table(mut t: Table, p: &Path) -> Result<Self, SurveyError> {
        let [time, roll, pitch, heading] = ATTITUDE_COLS;
        let a = Attitude {
            time_s: t.take_f64(time, p)?,
            roll_deg: t.take_f64(roll, p)?,
            pitch_deg: t.take_f64(pitch, p)?,
            heading_deg: t.take_f64(heading, p)?,
        };
        same_len(
            p,
            &[
                a.time_s.len(),
                a.roll_deg.len(),
                a.pitch_deg.len(),
                a.heading_deg.len(),
            ],
        )?;
        Ok(a)
    }
}

impl ColumnFile for Dvl {
    const FILE: &'static str = "dvl";
    fn to_table(&self) -> Table {
        let [time, vx, vy, vz, lock] = DVL_COLS;
        Table::new()
            .with(time, f64c(&self.time_s))
            .with(vx, f64c(&self.vx_mps))
            .with(vy, f64c(&self.vy_mps))
            .with(vz, f64c(&self.vz_mps))
            .with(
                lock,
                Column::U8(self.bottom_lock.iter().map(|&b| u8::from(b)).collect()),
            )
    }
    fn from_table(mut t: Table, p: &Path) -> Result<Self, SurveyError> {
        let [time, vx, vy, vz, lock] = DVL_COLS;
        let dvl = Dvl {
            time_s: t.take_f64(time, p)?,
            vx_mps: t.take_f64(vx, p)?,
            vy_mps: t.take_f64(vy, p)?,
            vz_mps: t.take_f64(vz, p)?,
            bottom_lock: t.take_u8(lock, p)?.into_iter().map(|b| b != 0).collect(),
        };
        same_len(
            p,
            &[
                dvl.time_s.len(),
                dvl.vx_mps.len(),
                dvl.vy_mps.len(),
                dvl.vz_mps.len(),
                dvl.bottom_lock.len(),
            ],
        )?;
        Ok(dvl)
    }
}

impl ColumnFile for Depth {
    const FILE: &'static str = "depth";
    fn to_table(&self) -> Table {
        let [time, pressure] = DEPTH_COLS;
        Table::new()
            .with(time, f64c(&self.time_s))
            .with(pressure, f64c(&self.pressure_dbar))
    }
    fn from_table(mut t: Table, p: &Path) -> Result<Self, SurveyError> {
        let [time, pressure] = DEPTH_COLS;
        let depth = Depth {
            time_s: t.take_f64(time, p)?,
            pressure_dbar: t.take_f64(pressure, p)?,
        };
        same_len(p, &[depth.time_s.len(), depth.pressure_dbar.len()])?;
        Ok(depth)
    }
}

impl ColumnFile for Usbl {
    const FILE: &'static str = "usbl";
    fn to_table(&self) -> Table {
        let [time, lat, lon, depth] = USBL_COLS;
        Table::new()
            .with(time, f64c(&self.time_s))
            .with(lat, f64c(&self.lat_deg))
            .with(lon, f64c(&self.lon_deg))
            .with(depth, f64c(&self.depth_m))
    }
    fn from_table(mut t: Table, p: &Path) -> Result<Self, SurveyError> {
        let [time, lat, lon, depth] = USBL_COLS;
        let u = Usbl {
            time_s: t.take_f64(time, p)?,
            lat_deg: t.take_f64(lat, p)?,
            lon_deg: t.take_f64(lon, p)?,
            depth_m: t.take_f64(depth, p)?,
        };
        same_len(
            p,
            &[
                u.time_s.len(),
                u.lat_deg.len(),
                u.lon_deg.len(),
                u.depth_m.len(),
            ],
        )?;
        Ok(u)
    }
}

impl ColumnFile for Lbl {
    const FILE: &'static str = "lbl";
    fn to_table(&self) -> Table {
        let [time, beacon, range] = LBL_COLS;
        let mut t = Table::new()
            .with(time, f64c(&self.time_s))
            .with(beacon, Column::U32(self.beacon.clone()))
            .with(range, f64c(&self.range_m));
        t.meta
            .insert(LBL_BEACON_IDS.into(), serde_json::json!(self.beacon_ids));
        t
    }
    fn from_table(mut t: Table, p: &Path) -> Result<Self, SurveyError> {
        let [time, beacon, range] = LBL_COLS;
        let beacon_ids: Vec<String> = t
            .meta
            .get(LBL_BEACON_IDS)
            .cloned()
            .map(serde_json::from_value)
            .transpose()
            .map_err(|e| SurveyError::file(p, format!("meta beacon_ids: {e}")))?
            .unwrap_or_default();
        let l = Lbl {
            time_s: t.take_f64(time, p)?,
            beacon: t.take_u32(beacon, p)?,
            range_m: t.take_f64(range, p)?,
            beacon_ids,
        };
        same_len(p, &[l.time_s.len(), l.beacon.len(), l.range_m.len()])?;
        if l.beacon.iter().any(|&b| b as usize >= l.beacon_ids.len()) {
            return Err(SurveyError::file(p, "a beacon index is out of range"));
        }
        Ok(l)
    }
}

impl ColumnFile for Pings {
    const FILE: &'static str = "pings";
    fn to_table(&self) -> Table {
        let [time, start, beam, angle, range] = PINGS_COLS;
        Table::new()
            .with(time, f64c(&self.ping_time_s))
            .with(start, Column::U32(self.ping_start.clone()))
            .with(beam, Column::U32(self.beam.clone()))
            .with(angle, Column::F32(self.angle_deg.clone()))
            .with(range, Column::F32(self.range_m.clone()))
    }
    fn from_table(mut t: Table, p: &Path) -> Result<Self, SurveyError> {
        let [time, start, beam, angle, range] = PINGS_COLS;
        let pings = Pings {
            ping_time_s: t.take_f64(time, p)?,
            ping_start: t.take_u32(start, p)?,
            beam: t.take_u32(beam, p)?,
            angle_deg: t.take_f32(angle, p)?,
            range_m: t.take_f32(range, p)?,
        };
        pings
            .check_layout()
            .map_err(|m| SurveyError::file(p, format!("inconsistent pings: {m}")))?;
        Ok(pings)
    }
}

impl ColumnFile for Tide {
    const FILE: &'static str = "tide";
    fn to_table(&self) -> Table {
        let [time, height] = TIDE_COLS;
        Table::new()
            .with(time, f64c(&self.time_s))
            .with(height, f64c(&self.height_m))
    }
    fn from_table(mut t: Table, p: &Path) -> Result<Self, SurveyError> {
        let [time, height] = TIDE_COLS;
        let x = Tide {
            time_s: t.take_f64(time, p)?,
            height_m: t.take_f64(height, p)?,
        };
        same_len(p, &[x.time_s.len(), x.height_m.len()])?;
        Ok(x)
    }
}

impl ColumnFile for Barometer {
    const FILE: &'static str = "barometer";
    fn to_table(&self) -> Table {
        let [time, pressure] = BAROMETER_COLS;
        Table::new()
            .with(time, f64c(&self.time_s))
            .with(pressure, f64c(&self.pressure_hpa))
    }
    fn from_table(mut t: Table, p: &Path) -> Result<Self, SurveyError> {
        let [time, pressure] = BAROMETER_COLS;
        let x = Barometer {
            time_s: t.take_f64(time, p)?,
            pressure_hpa: t.take_f64(pressure, p)?,
        };
        same_len(p, &[x.time_s.len(), x.pressure_hpa.len()])?;
        Ok(x)
    }
}

impl ColumnFile for Ctd {
    const FILE: &'static str = "ctd";
    fn to_table(&self) -> Table {
        let [pressure, temperature, salinity] = CTD_COLS;
        Table::new()
            .with(pressure, f64c(&self.pressure_dbar))
            .with(temperature, f64c(&self.temperature_c))
            .with(salinity, f64c(&self.salinity_psu))
    }
    fn from_table(mut t: Table, p: &Path) -> Result<Self, SurveyError> {
        let [pressure, temperature, salinity] = CTD_COLS;
        let x = Ctd {
            pressure_dbar: t.take_f64(pressure, p)?,
            temperature_c: t.take_f64(temperature, p)?,
            salinity_psu: t.take_f64(salinity, p)?,
        };
        same_len(
            p,
            &[
                x.pressure_dbar.len(),
                x.temperature_c.len(),
                x.salinity_psu.len(),
            ],
        )?;
        Ok(x)
    }
}

/// The path of record type `R`'s column file in `dir`.
fn col_path<R: ColumnFile>(dir: &Path) -> PathBuf {
    dir.join(format!("{}.col", R::FILE))
}

/// Write `record` as its column file in `dir`.
fn write_record<R: ColumnFile>(dir: &Path, record: &R) -> Result<(), SurveyError> {
    record.to_table().write(&col_path::<R>(dir))?;
    Ok(())
}

/// Read record type `R` from its column file in `dir`.
fn read_record<R: ColumnFile>(dir: &Path) -> Result<R, SurveyError> {
    let path = col_path::<R>(dir);
    R::from_table(Table::read(&path)?, &path)
}

/// Read record type `R` when its column file exists in `dir`.
fn read_optional<R: ColumnFile>(dir: &Path) -> Result<Option<R>, SurveyError> {
    if col_path::<R>(dir).exists() {
        read_record(dir).map(Some)
    } else {
        Ok(None)
    }
}

fn same_len(path: &Path, lens: &[usize]) -> Result<(), SurveyError> {
    if lens.windows(2).any(|w| w[0] != w[1]) {
        return Err(SurveyError::file(path, "columns have different lengths"));
    }
    Ok(())
}

/// Write `bundle` into the artifact folder `dir`, recording that it came from `bundle_dir`.
pub fn write_ingested(bundle: &Bundle, dir: &Path, bundle_dir: &Path) -> Result<(), SurveyError> {
    write_record(dir, &bundle.attitude)?;
    write_record(dir, &bundle.dvl)?;
    write_record(dir, &bundle.depth)?;
    if let Some(u) = &bundle.usbl {
        write_record(dir, u)?;
    }
    if let Some(l) = &bundle.lbl {
        write_record(dir, l)?;
    }
    write_record(dir, &bundle.pings)?;
    if let Some(t) = &bundle.tide {
        write_record(dir, t)?;
    }
    if let Some(b) = &bundle.barometer {
        write_record(dir, b)?;
    }
    if let Some(c) = &bundle.ctd {
        write_record(dir, c)?;
    }
    let session = dir.join(SESSION_FILE);
    let toml_text = toml::to_string(&bundle.meta)
        .map_err(|e| SurveyError::file(&session, format!("cannot serialise: {e}")))?;
    seachange_core::atomic::write_atomic(&session, toml_text.as_bytes())?;
    write_json_atomic(&dir.join(WARNINGS_FILE), &bundle.warnings)?;
    write_json_atomic(
        &dir.join(SOURCE_FILE),
        &Source {
            bundle_dir: bundle_dir.to_path_buf(),
        },
    )?;
    Ok(())
}

/// The bundle folder an ingest artifact was read from (`source.json`).
pub fn ingested_bundle_dir(dir: &Path) -> Result<PathBuf, SurveyError> {
    let s: Source = read_json(&dir.join(SOURCE_FILE))?;
    Ok(s.bundle_dir)
}

/// The session metadata (`session.toml`: sensors, noise, …) of an ingest artifact, without
/// reading its records.
///
/// # Errors
///
/// [`SurveyError`] when `session.toml` is missing or does not parse.
pub fn read_ingested_meta(dir: &Path) -> Result<crate::types::SessionMeta, SurveyError> {
    let session = dir.join(SESSION_FILE);
    crate::session::parse_session(
        &std::fs::read_to_string(&session).map_err(|e| SurveyError::io(&session, "reading", e))?,
        &session,
    )
}

/// Read an ingest artifact folder back into the [`Bundle`] that was written.
pub fn read_ingested(dir: &Path) -> Result<Bundle, SurveyError> {
    let meta = read_ingested_meta(dir)?;
    let warnings: Vec<Warning> = read_json(&dir.join(WARNINGS_FILE))?;
    Ok(Bundle {
        meta,
        attitude: read_record(dir)?,
        dvl: read_record(dir)?,
        depth: read_record(dir)?,
        usbl: read_optional(dir)?,
        lbl: read_optional(dir)?,
        pings: read_record(dir)?,
        tide: read_optional(dir)?,
        barometer: read_optional(dir)?,
        ctd: read_optional(dir)?,
        warnings,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_is_bitwise() {
        let mut b = crate::sample::small_bundle();
        b.warnings.push(
            Warning::new("time_gaps", "x: 1 gap")
                .in_file("nav/x.csv")
                .with_lines(1, vec![7]),
        );
        b.tide = None;
        let d = tempfile::tempdir().unwrap();
        write_ingested(&b, d.path(), Path::new("/data/bundle")).unwrap();
        let back = read_ingested(d.path()).unwrap();
        assert_eq!(format!("{b:?}"), format!("{back:?}"));
        assert!(back.dvl.vx_mps[3].is_nan());
        assert_eq!(
            ingested_bundle_dir(d.path()).unwrap(),
            PathBuf::from("/data/bundle")
        );
    }

    #[test]
    fn each_column_file_reads_back_what_it_wrote_under_the_shared_names() {
        let b = crate::sample::small_bundle();
        let p = Path::new("x.col");
        let t = b.attitude.to_table();
        let names: Vec<&str> = t.columns.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(names, ATTITUDE_COLS);
        assert_eq!(Attitude::from_table(t, p).unwrap(), b.attitude);
        let t = b.pings.to_table();
        let names: Vec<&str> = t.columns.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(names, PINGS_COLS);
        assert_eq!(Pings::from_table(t, p).unwrap(), b.pings);
        let depth = Depth::from_table(b.depth.to_table(), p).unwrap();
        assert_eq!(depth.pressure_dbar, b.depth.pressure_dbar);
        if let Some(l) = &b.lbl {
            let t = l.to_table();
            assert!(t.meta.contains_key(LBL_BEACON_IDS));
            assert_eq!(Lbl::from_table(t, p).unwrap().beacon_ids, l.beacon_ids);
        }
    }

    #[test]
    fn column_file_errors_name_the_problem() {
        let p = Path::new("dir/depth.col");
        let t = Table::new()
            .with("time_s", Column::F64(vec![0.0, 1.0]))
            .with("pressure_dbar", Column::F64(vec![5.0]));
        let e = Depth::from_table(t, p).unwrap_err().to_string();
        assert!(
            e.contains("depth.col") && e.contains("different lengths"),
            "{e}"
        );
        let mut t = Table::new()
            .with("time_s", Column::F64(vec![0.0]))
            .with("beacon", Column::U32(vec![1]))
            .with("range_m", Column::F64(vec![10.0]));
        t.meta
            .insert(LBL_BEACON_IDS.into(), serde_json::json!(["B1"]));
        let e = Lbl::from_table(t, p).unwrap_err().to_string();
        assert!(e.contains("beacon index is out of range"), "{e}");
        let t = Table::new().with("time_s", Column::F64(vec![0.0]));
        assert!(
            Tide::from_table(t, p)
                .unwrap_err()
                .to_string()
                .contains("height_m")
        );
    }

    #[test]
    fn missing_artifact_file_is_an_error() {
        let d = tempfile::tempdir().unwrap();
        let b = crate::sample::small_bundle();
        write_ingested(&b, d.path(), Path::new("/x")).unwrap();
        std::fs::remove_file(d.path().join("pings.col")).unwrap();
        let e = read_ingested(d.path()).unwrap_err().to_string();
        assert!(e.contains("pings.col"), "{e}");
    }
}
