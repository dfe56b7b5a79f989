//! Writing a [`Bundle`] as a bundle folder (docs/bundle-format.md).
//!
//! Numbers are written with Rust's `Display` for floats, which prints the shortest decimal
//! that parses back to the same value, so a written bundle reads back bit-for-bit (times
//! included). DVL velocities that are NaN are written as empty fields.

use crate::error::SurveyError;
use crate::layout;
use crate::parquet_io;
use crate::types::{Bundle, Pings};
use seachange_core::atomic::write_atomic_with;
use std::io::Write;
use std::path::Path;

/// How to write the pings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PingFormat {
    /// sonar/pings.csv.
    Csv,
    /// sonar/pings.parquet.
    Parquet,
}

/// Write `bundle` as a bundle folder at `dir` (created if needed). Optional files are written
/// only when present; the pings file of the other format is removed if it exists, so the
/// folder is unambiguous. `truth/` is not touched. Warnings are not written.
pub fn write_bundle(bundle: &Bundle, dir: &Path, pings: PingFormat) -> Result<(), SurveyError> {
    check_lengths(bundle)?;
    let toml_text = toml::to_string(&bundle.meta).map_err(|e| {
        SurveyError::file(dir.join(layout::SESSION), format!("cannot serialise: {e}"))
    })?;
    seachange_core::atomic::write_atomic(&dir.join(layout::SESSION), toml_text.as_bytes())?;

    let a = &bundle.attitude;
    write_csv(
        dir,
        layout::ATTITUDE,
        &layout::ATTITUDE_COLS,
        a.time_s.len(),
        |w, i| {
            write!(
                w,
                "{},{},{},{}",
                a.time_s[i], a.roll_deg[i], a.pitch_deg[i], a.heading_deg[i]
            )
        },
    )?;
    let d = &bundle.dvl;
    write_csv(
        dir,
        layout::DVL,
        &layout::DVL_COLS,
        d.time_s.len(),
        |w, i| {
            write!(w, "{},", d.time_s[i])?;
            for v in [d.vx_mps[i], d.vy_mps[i], d.vz_mps[i]] {
                if v.is_nan() {
                    w.write_all(b",")?;
                } else {
                    write!(w, "{v},")?;
                }
            }
            w.write_all(if d.bottom_lock[i] { b"1" } else { b"0" })
        },
    )?;
    let p = &bundle.depth;
    write_csv(
        dir,
        layout::DEPTH,
        &layout::DEPTH_COLS,
        p.time_s.len(),
        |w, i| write!(w, "{},{}", p.time_s[i], p.pressure_dbar[i]),
    )?;
    if let Some(u) = &bundle.usbl {
        write_csv(
            dir,
            layout::USBL,
            &layout::USBL_COLS,
            u.time_s.len(),
            |w, i| {
                write!(
                    w,
                    "{},{},{},{}",
                    u.time_s[i], u.lat_deg[i], u.lon_deg[i], u.depth_m[i]
                )
            },
        )?;
    }
    if let Some(l) = &bundle.lbl {
        write_csv(
            dir,
            layout::LBL,
            &layout::LBL_COLS,
            l.time_s.len(),
            |w, i| {
                let id = l
                    .beacon_ids
                    .get(l.beacon[i] as usize)
                    .map(String::as_str)
                    .unwrap_or("");
                write!(w, "{},{},{}", l.time_s[i], id, l.range_m[i])
            },
        )?;
    }
    if let Some(t) = &bundle.tide {
        write_csv(
            dir,
            layout::TIDE,
            &layout::TIDE_COLS,
            t.time_s.len(),
            |w, i| write!(w, "{},{}", t.time_s[i], t.height_m[i]),
        )?;
    }
    if let Some(b) = &bundle.barometer {
        write_csv(
            dir,
            layout::BAROMETER,
            &layout::BAROMETER_COLS,
            b.time_s.len(),
            |w, i| write!(w, "{},{}", b.time_s[i], b.pressure_hpa[i]),
        )?;
    }
    if let Some(c) = &bundle.ctd {
        write_csv(
            dir,
            layout::CTD,
            &layout::CTD_COLS,
            c.pressure_dbar.len(),
            |w, i| {
                write!(
                    w,
                    "{},{},{}",
                    c.pressure_dbar[i], c.temperature_c[i], c.salinity_psu[i]
                )
            },
        )?;
    }
    let (file, other) = match pings {
        PingFormat::Csv => (layout::PINGS_CSV, layout::PINGS_PARQUET),
        PingFormat::Parquet => (layout::PINGS_PARQUET, layout::PINGS_CSV),
    };
    match pings {
        PingFormat::Csv => write_pings_csv(&dir.join(file), &bundle.pings)?,
        PingFormat::Parquet => parquet_io::write_pings_parquet(&dir.join(file), &bundle.pings)?,
    }
    let other = dir.join(other);
    if other.exists() {
        std::fs::remove_file(&other).map_err(|e| SurveyError::io(&other, "removing", e))?;
    }
    Ok(())
}

/// Write pings as CSV (one row per sounding) to `path`, atomically.
pub fn write_pings_csv(path: &Path, pings: &Pings) -> Result<(), SurveyError> {
    check_pings(pings, path)?;
    write_atomic_with(path, |w| {
        w.write_all(b"time,beam,angle_deg,range_m\n")?;
        for (p, &t) in pings.ping_time_s.iter().enumerate() {
            for i in pings.range_of(p) {
                writeln!(
                    w,
                    "{t},{},{},{}",
                    pings.beam[i], pings.angle_deg[i], pings.range_m[i]
                )?;
            }
        }
        Ok(())
    })?;
    Ok(())
}

/// Check the ping layout (offsets consistent with the arrays) so writers can index freely.
pub(crate) fn check_pings(p: &Pings, path: &Path) -> Result<(), SurveyError> {
    p.check_layout()
        .map_err(|m| SurveyError::file(path, format!("inconsistent Pings: {m}")))
}

fn write_csv(
    dir: &Path,
    rel: &str,
    cols: &[&str],
    rows: usize,
    mut row: impl FnMut(&mut std::io::BufWriter<std::fs::File>, usize) -> std::io::Result<()>,
) -> Result<(), SurveyError> {
    write_atomic_with(&dir.join(rel), |w| {
        w.write_all(cols.join(",").as_bytes())?;
        w.write_all(b"\n")?;
        for i in 0..rows {
            row(w, i)?;
            w.write_all(b"\n")?;
        }
        Ok(())
    })?;
    Ok(())
}

fn same(file: &str, n: usize, cols: &[(&str, usize)]) -> Result<(), SurveyError> {
    for (name, len) in cols {
        if *len != n {
            return Err(SurveyError::Invalid(format!(
                "{file}: column `{name}` has {len} values but `time` has {n}; all columns of a series must have the same length"
            )));
        }
    }
    Ok(())
}

fn check_lengths(b: &Bundle) -> Result<(), SurveyError> {
    let a = &b.attitude;
    same(
        layout::ATTITUDE,
        a.time_s.len(),
        &[
            ("roll_deg", a.roll_deg.len()),
            ("pitch_deg", a.pitch_deg.len()),
            ("heading_deg", a.heading_deg.len()),
        ],
    )?;
    let d = &b.dvl;
    same(
        layout::DVL,
        d.time_s.len(),
        &[
            ("vx_mps", d.vx_mps.len()),
            ("vy_mps", d.vy_mps.len()),
            ("vz_mps", d.vz_mps.len()),
            ("bottom_lock", d.bottom_lock.len()),
        ],
    )?;
    same(
        layout::DEPTH,
        b.depth.time_s.len(),
        &[("pressure_dbar", b.depth.pressure_dbar.len())],
    )?;
    if let Some(u) = &b.usbl {
        same(
            layout::USBL,
            u.time_s.len(),
            &[
                ("lat_deg", u.lat_deg.len()),
                ("lon_deg", u.lon_deg.len()),
                ("depth_m", u.depth_m.len()),
            ],
        )?;
    }
    if let Some(l) = &b.lbl {
        same(
            layout::LBL,
            l.time_s.len(),
            &[("beacon", l.beacon.len()), ("range_m", l.range_m.len())],
        )?;
        if let Some(bad) = l.beacon.iter().find(|&&i| i as usize >= l.beacon_ids.len()) {
            return Err(SurveyError::Invalid(format!(
                "{}: beacon index {bad} is not below beacon_ids.len() = {}",
                layout::LBL,
                l.beacon_ids.len()
            )));
        }
    }
    if let Some(t) = &b.tide {
        same(
            layout::TIDE,
            t.time_s.len(),
            &[("height_m", t.height_m.len())],
        )?;
    }
    if let Some(p) = &b.barometer {
        same(
            layout::BAROMETER,
            p.time_s.len(),
            &[("pressure_hpa", p.pressure_hpa.len())],
        )?;
    }
    if let Some(c) = &b.ctd {
        same(
            layout::CTD,
            c.pressure_dbar.len(),
            &[
                ("temperature_c", c.temperature_c.len()),
                ("salinity_psu", c.salinity_psu.len()),
            ],
        )?;
    }
    b.pings
        .check_layout()
        .map_err(|m| SurveyError::Invalid(format!("pings: {m}")))
}
