//! The point records of a soundings cloud: LAS 1.4 point format 6 (30 bytes) with the extra
//! bytes `sigma_m` (float32) and `beam` (uint16), 36 bytes per point, encoded straight from
//! the soundings (no `las::Point` per sounding) in parallel over runs of pings, then handed to
//! the writer in waves of whole LASzip chunks, which its compressor codes in parallel (each
//! chunk is coded on its own, so the bytes do not depend on the number of threads).
//!
//! | bytes | field |
//! |---|---|
//! | 0–11 | x, y, z as i32: `round((v − offset) / scale)` (las's `Transform::inverse`) |
//! | 12–13 | intensity 0 |
//! | 14 | return number 1, number of returns 1 (`0x11`) |
//! | 15 | classification flags, scanner channel, scan direction, edge of flight line: 0 |
//! | 16 | classification 40 (bathymetric point) |
//! | 17 | user data 0 |
//! | 18–19 | scan angle, i16 in 0.006° steps (truncated, as las does) |
//! | 20–21 | point source id |
//! | 22–29 | GPS time, f64 |
//! | 30–33, 34–35 | `sigma_m` f32, `beam` u16 |

use super::{CLASS_BATHYMETRY, adjusted_gps_time, io_err, las_err};
use crate::GridError;
use crate::bathy::Binner;
use crate::point_cloud::CloudSource;
use crate::projection::ProjectedFrame;
use crate::soundings::Soundings;
use rayon::prelude::*;
use seachange_core::grid::GridSpec;
use seachange_survey::types::Pings;
use std::io::{BufWriter, Write};
use std::ops::Range;
use std::path::Path;

/// Bytes per point: format 6 and the two extra-bytes fields.
pub(super) const RECORD_LEN: usize = 30 + 6;

/// Pings encoded per wave (about 2 M soundings of a 256-beam sonar; the wave's bytes are held
/// once, so memory does not grow with the survey).
const WAVE_PINGS: usize = 8192;

/// Pings per parallel encoding task.
const TASK_PINGS: usize = 256;

/// One point, in the units of the LAS fields (before quantization).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Record {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub scan_angle_deg: f32,
    pub point_source_id: u16,
    pub gps_time: f64,
    pub sigma_m: f32,
    pub beam: u16,
}

/// Append `r`'s 36 bytes to `out`, quantized with `t`.
pub(super) fn push_record(
    out: &mut Vec<u8>,
    r: &Record,
    t: &las::Vector<las::Transform>,
) -> las::Result<()> {
    out.extend_from_slice(&t.x.inverse(r.x)?.to_le_bytes());
    out.extend_from_slice(&t.y.inverse(r.y)?.to_le_bytes());
    out.extend_from_slice(&t.z.inverse(r.z)?.to_le_bytes());
    out.extend_from_slice(&[0, 0, 0x11, 0, CLASS_BATHYMETRY, 0]);
    out.extend_from_slice(&((r.scan_angle_deg / 0.006) as i16).to_le_bytes());
    out.extend_from_slice(&r.point_source_id.to_le_bytes());
    out.extend_from_slice(&r.gps_time.to_le_bytes());
    out.extend_from_slice(&r.sigma_m.to_le_bytes());
    out.extend_from_slice(&r.beam.to_le_bytes());
    Ok(())
}

/// Write the points of `pts` the grid counts (see [`super::write_soundings_cloud`]) into the
/// file `tmp` with `header`; returns the number of points written.
pub(super) fn write_points(
    tmp: &Path,
    header: las::Header,
    pts: &Soundings,
    sources: &[CloudSource<'_>],
    frame: &ProjectedFrame,
    spec: &GridSpec,
) -> Result<u64, GridError> {
    let file = std::fs::File::create(tmp).map_err(io_err(tmp))?;
    let mut w = las::Writer::new(BufWriter::new(file), header).map_err(las_err(tmp))?;
    let binner = Binner::new(frame, spec);
    let enc = Encoder {
        pts,
        frame,
        binner: &binner,
        transforms: *w.header().transforms(),
        tmp,
    };
    let mut written = 0u64;
    let mut base = 0usize;
    for src in sources {
        let n_pings = src.pings.ping_time_s.len();
        for wave in (0..n_pings).step_by(WAVE_PINGS) {
            let wave = wave..(wave + WAVE_PINGS).min(n_pings);
            let bytes = enc.wave(src, base, wave)?;
            written += write_bytes(&mut w, bytes, tmp)?;
        }
        base += src.pings.beam.len();
    }
    let buf = w.into_inner().map_err(las_err(tmp))?;
    let mut file = buf.into_inner().map_err(|e| io_err(tmp)(e.into_error()))?;
    file.flush().map_err(io_err(tmp))?;
    file.sync_all().map_err(io_err(tmp))?;
    Ok(written)
}

/// Hand `bytes` (whole records) to the writer; returns the number of points.
fn write_bytes<W>(w: &mut las::Writer<W>, bytes: Vec<u8>, tmp: &Path) -> Result<u64, GridError>
where
    W: Write + std::io::Seek + Send + Sync + std::fmt::Debug + 'static,
{
    let n = (bytes.len() / RECORD_LEN) as u64;
    let data = las::PointDataBuilder::new()
        .for_header(w.header())
        .build_from_bytes(bytes)
        .map_err(las_err(tmp))?;
    w.write_points(&data).map_err(las_err(tmp))?;
    Ok(n)
}

/// What encoding a point needs besides its source.
struct Encoder<'a> {
    pts: &'a Soundings,
    frame: &'a ProjectedFrame,
    binner: &'a Binner,
    transforms: las::Vector<las::Transform>,
    tmp: &'a Path,
}

impl Encoder<'_> {
    /// The records of pings `wave` of `src` (its soundings start at `base` in `pts`), encoded
    /// in parallel tasks of [`TASK_PINGS`] pings, in ping order.
    fn wave(
        &self,
        src: &CloudSource<'_>,
        base: usize,
        wave: Range<usize>,
    ) -> Result<Vec<u8>, GridError> {
        let tasks: Vec<Range<usize>> = wave
            .clone()
            .step_by(TASK_PINGS)
            .map(|p| p..(p + TASK_PINGS).min(wave.end))
            .collect();
        let parts: Vec<Result<Vec<u8>, GridError>> = tasks
            .into_par_iter()
            .map(|pings| self.pings(src, base, pings))
            .collect();
        let mut bytes = Vec::new();
        for part in parts {
            bytes.extend_from_slice(&part?);
        }
        Ok(bytes)
    }

    /// The records of pings `range` of `src`, beam by beam.
    fn pings(
        &self,
        src: &CloudSource<'_>,
        base: usize,
        range: Range<usize>,
    ) -> Result<Vec<u8>, GridError> {
        let pings = src.pings;
        let mut out = Vec::new();
        for p in range {
            let (Some(&lo), Some(&hi), Some(&t)) = (
                pings.ping_start.get(p),
                pings.ping_start.get(p + 1),
                pings.ping_time_s.get(p),
            ) else {
                continue;
            };
            let ping = (src.session_id, adjusted_gps_time(t));
            for i in lo as usize..hi as usize {
                let Some(r) = self.record(base + i, pings, i, ping)? else {
                    continue;
                };
                push_record(&mut out, &r, &self.transforms).map_err(las_err(self.tmp))?;
            }
        }
        Ok(out)
    }

    /// Sounding `k` of `pts` (beam sample `i` of `pings`, of the ping with point source id and
    /// GPS time `ping`) as a record, or `None` when the grid does not count it.
    fn record(
        &self,
        k: usize,
        pings: &Pings,
        i: usize,
        (point_source_id, gps_time): (u16, f64),
    ) -> Result<Option<Record>, GridError> {
        let pts = self.pts;
        let (Some(&n), Some(&e), Some(&d), Some(&s), Some(&beam)) = (
            pts.north_m.get(k),
            pts.east_m.get(k),
            pts.down_m.get(k),
            pts.sigma_m.get(k),
            pings.beam.get(i),
        ) else {
            return Err(GridError::Input(format!(
                "{}: ping offsets run past the {} soundings",
                self.tmp.display(),
                pts.len()
            )));
        };
        if !self.binner.gridded(n, e, d) {
            return Ok(None);
        }
        let beam = u16::try_from(beam).map_err(|_| {
            GridError::Input(format!(
                "{}: beam number {beam} does not fit the uint16 `beam` attribute",
                self.tmp.display()
            ))
        })?;
        let (x, y) = self.frame.to_projected(n, e);
        let angle = pings.angle_deg.get(i).copied().unwrap_or(0.0);
        Ok(Some(Record {
            x,
            y,
            z: -d,
            scan_angle_deg: if angle.is_finite() {
                angle.clamp(-180.0, 180.0)
            } else {
                0.0
            },
            point_source_id,
            gps_time,
            sigma_m: s,
            beam,
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The oracle: las's own encoder of a `las::Point` with the same fields.
    fn las_bytes(r: &Record, t: &las::Vector<las::Transform>) -> Vec<u8> {
        let mut format = las::point::Format::new(6).unwrap();
        format.extra_bytes = 6;
        let mut extra = r.sigma_m.to_le_bytes().to_vec();
        extra.extend_from_slice(&r.beam.to_le_bytes());
        let p = las::Point {
            x: r.x,
            y: r.y,
            z: r.z,
            return_number: 1,
            number_of_returns: 1,
            classification: las::point::Classification::new(CLASS_BATHYMETRY).unwrap(),
            scan_angle: r.scan_angle_deg,
            point_source_id: r.point_source_id,
            gps_time: Some(r.gps_time),
            extra_bytes: extra,
            ..Default::default()
        };
        let mut out = Vec::new();
        p.into_raw(t).unwrap().write_to(&mut out, &format).unwrap();
        out
    }

    #[test]
    fn records_are_the_bytes_las_writes() {
        let t = las::Vector {
            x: las::Transform {
                scale: 0.001,
                offset: 612_000.0,
            },
            y: las::Transform {
                scale: 0.001,
                offset: 3_456_000.0,
            },
            z: las::Transform {
                scale: 0.001,
                offset: 0.0,
            },
        };
        let mut x = 0.123_456_7f64;
        for k in 0..2000u32 {
            // A deterministic spread of values, rounding halves and negative angles included.
            x = (x * 3.9 * (1.0 - x)).clamp(1e-6, 1.0 - 1e-6);
            let r = Record {
                x: 612_345.0 + 1000.0 * x + if k % 7 == 0 { 0.0005 } else { 0.0 },
                y: 3_456_789.0 - 500.0 * x,
                z: -1300.0 + x,
                scan_angle_deg: (x as f32 - 0.5) * 360.0,
                point_source_id: (k % 5) as u16,
                gps_time: 1.4e9 * x,
                sigma_m: 0.01 + x as f32,
                beam: (k % 256) as u16,
            };
            let mut mine = Vec::new();
            push_record(&mut mine, &r, &t).unwrap();
            assert_eq!(mine.len(), RECORD_LEN);
            assert_eq!(mine, las_bytes(&r, &t), "record {k}: {r:?}");
        }
        // Out of the i32 range: an error, as from las.
        let far = Record {
            x: 1e12,
            ..Record {
                x: 0.0,
                y: 0.0,
                z: 0.0,
                scan_angle_deg: 0.0,
                point_source_id: 0,
                gps_time: 0.0,
                sigma_m: 0.0,
                beam: 0,
            }
        };
        assert!(push_record(&mut Vec::new(), &far, &t).is_err());
    }
}
