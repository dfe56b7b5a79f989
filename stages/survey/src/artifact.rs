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

fn f64c(v: &[f64]) -> Column {
    Column::F64(v.to_vec())
}

fn write_table(dir: &Path, name: &str, t: Table) -> Result<(), SurveyError> {
    t.write(&dir.join(format!("{name}.col")))?;
    Ok(())
}

/// Write `bundle` into the artifact folder `dir`, recording that it came from `bundle_dir`.
pub fn write_ingested(bundle: &Bundle, dir: &Path, bundle_dir: &Path) -> Result<(), SurveyError> {
    let a = &bundle.attitude;
    write_table(
        dir,
        "attitude",
        Table::new()
            .with("time_s", f64c(&a.time_s))
            .with("roll_deg", f64c(&a.roll_deg))
            .with("pitch_deg", f64c(&a.pitch_deg))
            .with("heading_deg", f64c(&a.heading_deg)),
    )?;
    let d = &bundle.dvl;
    write_table(
        dir,
        "dvl",
        Table::new()
            .with("time_s", f64c(&d.time_s))
            .with("vx_mps", f64c(&d.vx_mps))
            .with("vy_mps", f64c(&d.vy_mps))
            .with("vz_mps", f64c(&d.vz_mps))
            .with(
                "bottom_lock",
                Column::U8(d.bottom_lock.iter().map(|&b| u8::from(b)).collect()),
            ),
    )?;
    write_table(
        dir,
        "depth",
        Table::new()
            .with("time_s", f64c(&bundle.depth.time_s))
            .with("pressure_dbar", f64c(&bundle.depth.pressure_dbar)),
    )?;
    if let Some(u) = &bundle.usbl {
        write_table(
            dir,
            "usbl",
            Table::new()
                .with("time_s", f64c(&u.time_s))
                .with("lat_deg", f64c(&u.lat_deg))
                .with("lon_deg", f64c(&u.lon_deg))
                .with("depth_m", f64c(&u.depth_m)),
        )?;
    }
    if let Some(l) = &bundle.lbl {
        let mut t = Table::new()
            .with("time_s", f64c(&l.time_s))
            .with("beacon", Column::U32(l.beacon.clone()))
            .with("range_m", f64c(&l.range_m));
        t.meta
            .insert("beacon_ids".into(), serde_json::json!(l.beacon_ids));
        write_table(dir, "lbl", t)?;
    }
    let p = &bundle.pings;
    write_table(
        dir,
        "pings",
        Table::new()
            .with("ping_time_s", f64c(&p.ping_time_s))
            .with("ping_start", Column::U32(p.ping_start.clone()))
            .with("beam", Column::U32(p.beam.clone()))
            .with("angle_deg", Column::F32(p.angle_deg.clone()))
            .with("range_m", Column::F32(p.range_m.clone())),
    )?;
    if let Some(t) = &bundle.tide {
        write_table(
            dir,
            "tide",
            Table::new()
                .with("time_s", f64c(&t.time_s))
                .with("height_m", f64c(&t.height_m)),
        )?;
    }
    if let Some(b) = &bundle.barometer {
        write_table(
            dir,
            "barometer",
            Table::new()
                .with("time_s", f64c(&b.time_s))
                .with("pressure_hpa", f64c(&b.pressure_hpa)),
        )?;
    }
    if let Some(c) = &bundle.ctd {
        write_table(
            dir,
            "ctd",
            Table::new()
                .with("pressure_dbar", f64c(&c.pressure_dbar))
                .with("temperature_c", f64c(&c.temperature_c))
                .with("salinity_psu", f64c(&c.salinity_psu)),
        )?;
    }
    let toml_text = toml::to_string(&bundle.meta).map_err(|e| {
        SurveyError::file(dir.join("session.toml"), format!("cannot serialise: {e}"))
    })?;
    seachange_core::atomic::write_atomic(&dir.join("session.toml"), toml_text.as_bytes())?;
    write_json_atomic(&dir.join("warnings.json"), &bundle.warnings)?;
    write_json_atomic(
        &dir.join("source.json"),
        &Source {
            bundle_dir: bundle_dir.to_path_buf(),
        },
    )?;
    Ok(())
}

/// The bundle folder an ingest artifact was read from (`source.json`).
pub fn ingested_bundle_dir(dir: &Path) -> Result<PathBuf, SurveyError> {
    let s: Source = read_json(&dir.join("source.json"))?;
    Ok(s.bundle_dir)
}

fn read_table(dir: &Path, name: &str) -> Result<(Table, PathBuf), SurveyError> {
    let path = dir.join(format!("{name}.col"));
    Ok((Table::read(&path)?, path))
}

fn read_opt(dir: &Path, name: &str) -> Result<Option<(Table, PathBuf)>, SurveyError> {
    if dir.join(format!("{name}.col")).exists() {
        read_table(dir, name).map(Some)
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

/// Read an ingest artifact folder back into the [`Bundle`] that was written.
pub fn read_ingested(dir: &Path) -> Result<Bundle, SurveyError> {
    let meta = crate::session::parse_session(
        &std::fs::read_to_string(dir.join("session.toml"))
            .map_err(|e| SurveyError::io(dir.join("session.toml"), "reading", e))?,
        &dir.join("session.toml"),
    )?;
    let warnings: Vec<Warning> = read_json(&dir.join("warnings.json"))?;

    let (mut t, p) = read_table(dir, "attitude")?;
    let attitude = Attitude {
        time_s: t.take_f64("time_s", &p)?,
        roll_deg: t.take_f64("roll_deg", &p)?,
        pitch_deg: t.take_f64("pitch_deg", &p)?,
        heading_deg: t.take_f64("heading_deg", &p)?,
    };
    let a = &attitude;
    same_len(
        &p,
        &[
            a.time_s.len(),
            a.roll_deg.len(),
            a.pitch_deg.len(),
            a.heading_deg.len(),
        ],
    )?;
    let (mut t, p) = read_table(dir, "dvl")?;
    let dvl = Dvl {
        time_s: t.take_f64("time_s", &p)?,
        vx_mps: t.take_f64("vx_mps", &p)?,
        vy_mps: t.take_f64("vy_mps", &p)?,
        vz_mps: t.take_f64("vz_mps", &p)?,
        bottom_lock: t
            .take_u8("bottom_lock", &p)?
            .into_iter()
            .map(|b| b != 0)
            .collect(),
    };
    same_len(
        &p,
        &[
            dvl.time_s.len(),
            dvl.vx_mps.len(),
            dvl.vy_mps.len(),
            dvl.vz_mps.len(),
            dvl.bottom_lock.len(),
        ],
    )?;
    let (mut t, p) = read_table(dir, "depth")?;
    let depth = Depth {
        time_s: t.take_f64("time_s", &p)?,
        pressure_dbar: t.take_f64("pressure_dbar", &p)?,
    };
    same_len(&p, &[depth.time_s.len(), depth.pressure_dbar.len()])?;
    let usbl = match read_opt(dir, "usbl")? {
        None => None,
        Some((mut t, p)) => {
            let u = Usbl {
                time_s: t.take_f64("time_s", &p)?,
                lat_deg: t.take_f64("lat_deg", &p)?,
                lon_deg: t.take_f64("lon_deg", &p)?,
                depth_m: t.take_f64("depth_m", &p)?,
            };
            same_len(
                &p,
                &[
                    u.time_s.len(),
                    u.lat_deg.len(),
                    u.lon_deg.len(),
                    u.depth_m.len(),
                ],
            )?;
            Some(u)
        }
    };
    let lbl = match read_opt(dir, "lbl")? {
        None => None,
        Some((mut t, p)) => {
            let beacon_ids: Vec<String> = t
                .meta
                .get("beacon_ids")
                .cloned()
                .map(serde_json::from_value)
                .transpose()
                .map_err(|e| SurveyError::file(&p, format!("meta beacon_ids: {e}")))?
                .unwrap_or_default();
            let l = Lbl {
                time_s: t.take_f64("time_s", &p)?,
                beacon: t.take_u32("beacon", &p)?,
                range_m: t.take_f64("range_m", &p)?,
                beacon_ids,
            };
            same_len(&p, &[l.time_s.len(), l.beacon.len(), l.range_m.len()])?;
            if l.beacon.iter().any(|&b| b as usize >= l.beacon_ids.len()) {
                return Err(SurveyError::file(&p, "a beacon index is out of range"));
            }
            Some(l)
        }
    };
    let (mut t, p) = read_table(dir, "pings")?;
    let pings = Pings {
        ping_time_s: t.take_f64("ping_time_s", &p)?,
        ping_start: t.take_u32("ping_start", &p)?,
        beam: t.take_u32("beam", &p)?,
        angle_deg: t.take_f32("angle_deg", &p)?,
        range_m: t.take_f32("range_m", &p)?,
    };
    pings
        .check_layout()
        .map_err(|m| SurveyError::file(&p, format!("inconsistent pings: {m}")))?;
    let tide = match read_opt(dir, "tide")? {
        None => None,
        Some((mut t, p)) => {
            let x = Tide {
                time_s: t.take_f64("time_s", &p)?,
                height_m: t.take_f64("height_m", &p)?,
            };
            same_len(&p, &[x.time_s.len(), x.height_m.len()])?;
            Some(x)
        }
    };
    let barometer = match read_opt(dir, "barometer")? {
        None => None,
        Some((mut t, p)) => {
            let x = Barometer {
                time_s: t.take_f64("time_s", &p)?,
                pressure_hpa: t.take_f64("pressure_hpa", &p)?,
            };
            same_len(&p, &[x.time_s.len(), x.pressure_hpa.len()])?;
            Some(x)
        }
    };
    let ctd = match read_opt(dir, "ctd")? {
        None => None,
        Some((mut t, p)) => {
            let x = Ctd {
                pressure_dbar: t.take_f64("pressure_dbar", &p)?,
                temperature_c: t.take_f64("temperature_c", &p)?,
                salinity_psu: t.take_f64("salinity_psu", &p)?,
            };
            same_len(
                &p,
                &[
                    x.pressure_dbar.len(),
                    x.temperature_c.len(),
                    x.salinity_psu.len(),
                ],
            )?;
            Some(x)
        }
    };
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
    fn missing_artifact_file_is_an_error() {
        let d = tempfile::tempdir().unwrap();
        let b = crate::sample::small_bundle();
        write_ingested(&b, d.path(), Path::new("/x")).unwrap();
        std::fs::remove_file(d.path().join("pings.col")).unwrap();
        let e = read_ingested(d.path()).unwrap_err().to_string();
        assert!(e.contains("pings.col"), "{e}");
    }
}
