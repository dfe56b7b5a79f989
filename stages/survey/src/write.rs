//! Writing a [`Bundle`] as a bundle folder (docs/bundle-format.md).
//!
//! Numbers are written with Rust's `Display` for floats, which prints the shortest decimal
//! that parses back to the same value, so a written bundle reads back bit-for-bit (times
//! included). DVL velocities that are NaN are written as empty fields.

use crate::error::SurveyError;
use crate::layout;
use crate::parquet_io;
use crate::types::{Attitude, Bundle, Dvl, Lbl, Pings};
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
    write_navigation(bundle, dir)?;
    write_environment(bundle, dir)?;
    write_pings(bundle, dir, pings)
}

/// nav/: attitude, DVL and depth, and USBL and LBL when present.
fn write_navigation(bundle: &Bundle, dir: &Path) -> Result<(), SurveyError> {
    let a = &bundle.attitude;
    write_csv(
        dir,
        layout::ATTITUDE,
        &layout::ATTITUDE_COLS,
        a.time_s.len(),
        |w, i| attitude_row(w, a, i),
    )?;
    let d = &bundle.dvl;
    write_csv(
        dir,
        layout::DVL,
        &layout::DVL_COLS,
        d.time_s.len(),
        |w, i| dvl_row(w, d, i),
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
            |w, i| lbl_row(w, l, i),
        )?;
    }
    Ok(())
}

/// env/: tide, barometer and CTD, each when present.
fn write_environment(bundle: &Bundle, dir: &Path) -> Result<(), SurveyError> {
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
    Ok(())
}

/// sonar/: the pings in `format`, removing the other format's file if it exists.
fn write_pings(bundle: &Bundle, dir: &Path, format: PingFormat) -> Result<(), SurveyError> {
    let (file, other) = match format {
        PingFormat::Csv => (layout::PINGS_CSV, layout::PINGS_PARQUET),
        PingFormat::Parquet => (layout::PINGS_PARQUET, layout::PINGS_CSV),
    };
    match format {
        PingFormat::Csv => write_pings_csv(&dir.join(file), &bundle.pings)?,
        PingFormat::Parquet => parquet_io::write_pings_parquet(&dir.join(file), &bundle.pings)?,
    }
    let other = dir.join(other);
    if other.exists() {
        std::fs::remove_file(&other).map_err(|e| SurveyError::io(&other, "removing", e))?;
    }
    Ok(())
}

/// Row `i` of nav/attitude.csv.
fn attitude_row(w: &mut impl Write, a: &Attitude, i: usize) -> std::io::Result<()> {
    write!(
        w,
        "{},{},{},{}",
        a.time_s[i], a.roll_deg[i], a.pitch_deg[i], a.heading_deg[i]
    )
}

/// Row `i` of nav/dvl.csv: NaN velocities as empty fields, bottom lock as 1/0.
fn dvl_row(w: &mut impl Write, d: &Dvl, i: usize) -> std::io::Result<()> {
    write!(w, "{},", d.time_s[i])?;
    for v in [d.vx_mps[i], d.vy_mps[i], d.vz_mps[i]] {
        if v.is_nan() {
            w.write_all(b",")?;
        } else {
            write!(w, "{v},")?;
        }
    }
    w.write_all(if d.bottom_lock[i] { b"1" } else { b"0" })
}

/// Row `i` of nav/lbl.csv: the beacon by its text id.
fn lbl_row(w: &mut impl Write, l: &Lbl, i: usize) -> std::io::Result<()> {
    let id = l
        .beacon_ids
        .get(l.beacon[i] as usize)
        .map(String::as_str)
        .unwrap_or("");
    write!(w, "{},{},{}", l.time_s[i], id, l.range_m[i])
}

/// Write pings as CSV (one row per sounding) to `path`, atomically.
pub fn write_pings_csv(path: &Path, pings: &Pings) -> Result<(), SurveyError> {
    check_pings(pings, path)?;
    write_atomic_with(path, |w| {
        w.write_all(layout::PINGS_COLS.join(",").as_bytes())?;
        w.write_all(b"\n")?;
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

#[cfg(test)]
mod tests {
    use super::*;

    fn row(f: impl FnOnce(&mut Vec<u8>) -> std::io::Result<()>) -> String {
        let mut w = Vec::new();
        f(&mut w).unwrap();
        String::from_utf8(w).unwrap()
    }

    #[test]
    fn dvl_rows_write_nan_as_empty_and_lock_as_a_digit() {
        let d = Dvl {
            time_s: vec![1.5, 2.0],
            vx_mps: vec![0.25, f64::NAN],
            vy_mps: vec![-0.1, f64::NAN],
            vz_mps: vec![0.0, 0.125],
            bottom_lock: vec![true, false],
        };
        assert_eq!(row(|w| dvl_row(w, &d, 0)), "1.5,0.25,-0.1,0,1");
        assert_eq!(row(|w| dvl_row(w, &d, 1)), "2,,,0.125,0");
    }

    #[test]
    fn attitude_and_lbl_rows() {
        let a = Attitude {
            time_s: vec![0.1],
            roll_deg: vec![1.0],
            pitch_deg: vec![-2.5],
            heading_deg: vec![359.75],
        };
        assert_eq!(row(|w| attitude_row(w, &a, 0)), "0.1,1,-2.5,359.75");
        let l = Lbl {
            time_s: vec![3.0, 4.0],
            beacon: vec![1, 0],
            range_m: vec![10.5, 20.0],
            beacon_ids: vec!["A".into(), "B".into()],
        };
        assert_eq!(row(|w| lbl_row(w, &l, 0)), "3,B,10.5");
        assert_eq!(row(|w| lbl_row(w, &l, 1)), "4,A,20");
    }

    #[test]
    fn a_bundle_writes_its_files_and_only_one_pings_format() {
        let b = crate::sample::small_bundle();
        let d = tempfile::tempdir().unwrap();
        write_bundle(&b, d.path(), PingFormat::Parquet).unwrap();
        assert!(d.path().join(layout::PINGS_PARQUET).exists());
        write_bundle(&b, d.path(), PingFormat::Csv).unwrap();
        assert!(!d.path().join(layout::PINGS_PARQUET).exists());
        let csv = std::fs::read_to_string(d.path().join(layout::PINGS_CSV)).unwrap();
        assert!(csv.starts_with("time,beam,angle_deg,range_m\n"), "{csv}");
        let att = std::fs::read_to_string(d.path().join(layout::ATTITUDE)).unwrap();
        assert_eq!(att.lines().count(), b.attitude.time_s.len() + 1);
        assert_eq!(b.tide.is_some(), d.path().join(layout::TIDE).exists());
    }
}
