//! `soundings_<method>.laz` / `.las`: the corrected soundings that a bathymetry grid counted, as
//! an ASPRS LAS 1.4 point cloud (point format 6) in the site's projected CRS — one per session
//! and method (`sessions/<s>/`), and one per epoch and method with every session of the epoch
//! (`epochs/<e>/`, the soundings its epoch surface gridded).
//!
//! | LAS field | content |
//! |---|---|
//! | x, y | easting, northing in the site CRS (the grid's affine map of the NED position), scale 1 mm |
//! | z | elevation, m, positive up (= −depth below the vertical datum, as band 1 of the GeoTIFF), scale 1 mm |
//! | gps_time | ping time as adjusted standard GPS time (GPS seconds − 10⁹; global encoding bit 0 set) |
//! | scan_angle | beam angle in the sonar frame, degrees (+ = starboard) |
//! | point_source_id | the session's 1-based position in the config's `[[sessions]]` (= file_source_id of a session's cloud; an epoch's has file_source_id 0) |
//! | return number / of | 1 / 1 |
//! | classification | 40 (bathymetric point, LAS 1.4 R15) |
//! | extra bytes `sigma_m` | float32: the sounding's total vertical 1-σ (slope term included), m |
//! | extra bytes `beam` | uint16: beam number within the ping |
//!
//! The header's system identifier holds `<session> <method>` (`epoch <e> <method>`), its
//! creation day and year are the survey date (the first ping's UTC day, never the clock), the
//! GUID is zero; a VLR (`seachange`, record 1) holds site, session (or `epoch <e>`), the
//! sessions with their point source ids, method and field notes as JSON; the CRS is an
//! OGC WKT VLR (`LASF_Projection`, 2112), the extra bytes are described by the standard VLR
//! (`LASF_Spec`, 4). Points are written in input order (ping by ping, beam by beam), encoded
//! from the soundings in waves of pings ([`records`]), so the same inputs give the same bytes
//! whatever the thread count; the header's bounds are those of the stored (millimetre)
//! coordinates.

mod records;

use crate::GridError;
use crate::projection::ProjectedFrame;
use crate::soundings::Soundings;
use seachange_core::grid::GridSpec;
use seachange_survey::types::Pings;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Which point cloud the grid stage writes per session and method (`[grid] soundings`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum SoundingsFormat {
    /// `soundings_<method>.laz` (LASzip compressed).
    #[default]
    Laz,
    /// `soundings_<method>.las` (uncompressed).
    Las,
    /// No point cloud.
    None,
}

impl SoundingsFormat {
    /// File extension, `None` when nothing is written.
    pub fn extension(self) -> Option<&'static str> {
        match self {
            SoundingsFormat::Laz => Some("laz"),
            SoundingsFormat::Las => Some("las"),
            SoundingsFormat::None => None,
        }
    }
}

/// The pings behind one run of soundings: one session's, in the soundings' order (one
/// sounding per beam sample).
#[derive(Debug, Clone, Copy)]
pub struct CloudSource<'a> {
    /// The pings the run of soundings was georeferenced from.
    pub pings: &'a Pings,
    /// The session's 1-based position in the config (the points' point source id).
    pub session_id: u16,
    /// The session's name.
    pub session: &'a str,
}

/// What the header says about the soundings.
#[derive(Debug, Clone)]
pub struct CloudMeta<'a> {
    /// Site name.
    pub site: &'a str,
    /// What the cloud covers: the session's name, or `epoch <name>` for an epoch surface.
    pub label: &'a str,
    /// Navigation method.
    pub method: &'a str,
    /// LAZ (true) or LAS.
    pub compressed: bool,
}

/// Scale of x, y, z: 1 mm.
pub const SCALE_M: f64 = 0.001;

/// ASPRS class 40: bathymetric point (seafloor).
const CLASS_BATHYMETRY: u8 = 40;

/// UNIX time of the GPS epoch (1980-01-06T00:00:00Z).
const GPS_EPOCH_UNIX_S: f64 = 315_964_800.0;

/// UNIX times at which GPS − UTC grew by one second (leap seconds since the GPS epoch).
const LEAP_SECONDS_UNIX_S: [f64; 18] = [
    362_793_600.0,
    394_329_600.0,
    425_865_600.0,
    489_024_000.0,
    567_993_600.0,
    631_152_000.0,
    662_688_000.0,
    709_948_800.0,
    741_484_800.0,
    773_020_800.0,
    820_454_400.0,
    867_715_200.0,
    915_148_800.0,
    1_136_073_600.0,
    1_230_768_000.0,
    1_341_100_800.0,
    1_435_708_800.0,
    1_483_228_800.0,
];

/// Adjusted standard GPS time (GPS seconds − 10⁹) of a UNIX (UTC) time.
pub fn adjusted_gps_time(unix_s: f64) -> f64 {
    let leaps = LEAP_SECONDS_UNIX_S.iter().filter(|&&t| unix_s >= t).count() as f64;
    unix_s - GPS_EPOCH_UNIX_S + leaps - 1.0e9
}

/// UNIX (UTC) time of an adjusted standard GPS time (inverse of [`adjusted_gps_time`]).
pub fn unix_of_adjusted_gps_time(gps: f64) -> f64 {
    let guess = gps + 1.0e9 + GPS_EPOCH_UNIX_S;
    let leaps = LEAP_SECONDS_UNIX_S
        .iter()
        .enumerate()
        .filter(|&(k, &t)| guess - (k as f64 + 1.0) >= t)
        .count() as f64;
    guess - leaps
}

fn las_err(path: &Path) -> impl Fn(las::Error) -> GridError + '_ {
    move |source| GridError::Las {
        path: path.to_path_buf(),
        source: Box::new(source),
    }
}

fn io_err(path: &Path) -> impl Fn(std::io::Error) -> GridError + '_ {
    move |source| GridError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// One 192-byte extra-bytes descriptor (LAS 1.4 R15, table 24): no no-data, min, max, scale or
/// offset.
fn extra_bytes_descriptor(data_type: u8, name: &str, description: &str) -> Vec<u8> {
    let mut d = vec![0u8; 192];
    d[2] = data_type;
    for (o, b) in d[4..36].iter_mut().zip(name.bytes().take(31)) {
        *o = b;
    }
    for (o, b) in d[160..192].iter_mut().zip(description.bytes().take(31)) {
        *o = b;
    }
    d
}

/// The first `n` bytes of `s` at most, cut at a character boundary.
fn truncated(s: &str, n: usize) -> String {
    let mut end = s.len().min(n);
    while !s.is_char_boundary(end) {
        end -= 1;
    }
    s[..end].to_string()
}

/// The header: point format 6 with 6 extra bytes, 1 mm scale, offsets at the grid's south-west
/// corner rounded down to the kilometre, survey date from the first ping of `sources`.
fn header(
    frame: &ProjectedFrame,
    spec: &GridSpec,
    meta: &CloudMeta<'_>,
    sources: &[CloudSource<'_>],
    path: &Path,
) -> Result<las::Header, GridError> {
    let mut format = las::point::Format::new(6).map_err(las_err(path))?;
    format.extra_bytes = 6;
    format.is_compressed = meta.compressed;
    let mut b = las::Builder::from((1, 4));
    b.point_format = format;
    b.gps_time_type = las::GpsTimeType::Standard;
    b.date = survey_date(sources);
    // One session: its id; several (an epoch): 0, "not assigned" (LAS 1.4 R15).
    b.file_source_id = match sources {
        [one] => one.session_id,
        _ => 0,
    };
    b.system_identifier = truncated(&format!("{} {}", meta.label, meta.method), 31);
    b.generating_software = truncated(&format!("seachange {}", env!("CARGO_PKG_VERSION")), 31);
    b.transforms = millimetre_transforms(spec);
    b.vlrs.push(extra_bytes_vlr());
    b.vlrs.push(info_vlr(frame, meta, sources));
    let mut h = b.into_header().map_err(las_err(path))?;
    let mut wkt = frame.crs_wkt.clone().into_bytes();
    wkt.push(0);
    h.set_wkt_crs(wkt).map_err(las_err(path))?;
    Ok(h)
}

/// The survey date: the UTC day of the earliest finite ping time of `sources` (never the
/// clock); `None` without one.
fn survey_date(sources: &[CloudSource<'_>]) -> Option<chrono::NaiveDate> {
    let first_ping_unix_s = sources
        .iter()
        .flat_map(|s| s.pings.ping_time_s.iter().copied())
        .filter(|t| t.is_finite())
        .fold(f64::INFINITY, f64::min);
    if first_ping_unix_s.is_finite() {
        chrono::DateTime::from_timestamp(first_ping_unix_s.floor() as i64, 0)
            .map(|d| d.date_naive())
    } else {
        None
    }
}

/// x, y, z at [`SCALE_M`] (1 mm); x and y offset to the grid's south-west corner rounded down
/// to the kilometre, z not offset.
fn millimetre_transforms(spec: &GridSpec) -> las::Vector<las::Transform> {
    let km = |v: f64| (v / 1000.0).floor() * 1000.0;
    las::Vector {
        x: las::Transform {
            scale: SCALE_M,
            offset: km(spec.east0_m),
        },
        y: las::Transform {
            scale: SCALE_M,
            offset: km(spec.north0_m),
        },
        z: las::Transform {
            scale: SCALE_M,
            offset: 0.0,
        },
    }
}

/// The standard extra-bytes VLR (`LASF_Spec`, 4) describing `sigma_m` (float32) and `beam`
/// (uint16).
fn extra_bytes_vlr() -> las::Vlr {
    let mut eb = extra_bytes_descriptor(9, "sigma_m", "vertical 1-sigma (TPU), m");
    eb.extend(extra_bytes_descriptor(
        3,
        "beam",
        "beam number within the ping",
    ));
    las::Vlr {
        user_id: "LASF_Spec".to_string(),
        record_id: 4,
        description: "extra bytes".to_string(),
        data: eb,
    }
}

/// The `seachange` VLR (record 1): site, label, the sessions with their point source ids,
/// method, software, CRS and field notes as JSON.
fn info_vlr(frame: &ProjectedFrame, meta: &CloudMeta<'_>, sources: &[CloudSource<'_>]) -> las::Vlr {
    let info = serde_json::json!({
        "site": meta.site,
        "session": meta.label,
        "sessions": sources
            .iter()
            .map(|s| (s.session.to_string(), serde_json::json!(s.session_id)))
            .collect::<serde_json::Map<String, serde_json::Value>>(),
        "method": meta.method,
        "software": format!("seachange {}", env!("CARGO_PKG_VERSION")),
        "crs": frame.crs,
        "z": "elevation, m, positive up (= -depth below the vertical datum)",
        "gps_time": "ping time, adjusted standard GPS time (GPS seconds - 1e9)",
        "point_source_id": "1-based position of the session in [[sessions]] (see sessions)",
        "scan_angle": "beam angle in the sonar frame, degrees, + = starboard",
        "extra_bytes": ["sigma_m (float32, vertical 1-sigma, m)", "beam (uint16)"],
    });
    las::Vlr {
        user_id: "seachange".to_string(),
        record_id: 1,
        description: "site, session, method".to_string(),
        data: info.to_string().into_bytes(),
    }
}

/// Write the soundings of `pts` that [`crate::grid_soundings_on`] counts on `spec` (the same
/// acceptance test) to `path` atomically (a sibling temporary file renamed into place).
/// `sources` are the pings the soundings were georeferenced from, in order: the first
/// source's beam samples are the first soundings, and so on (one session for a session grid,
/// every session of the epoch for an epoch grid). Returns the number of points written.
pub fn write_soundings_cloud(
    path: &Path,
    pts: &Soundings,
    sources: &[CloudSource<'_>],
    frame: &ProjectedFrame,
    spec: &GridSpec,
    meta: &CloudMeta<'_>,
) -> Result<u64, GridError> {
    pts.check()?;
    let samples: usize = sources.iter().map(|s| s.pings.beam.len()).sum();
    let bad_offsets = sources
        .iter()
        .find(|s| s.pings.ping_start.len() != s.pings.ping_time_s.len() + 1);
    if pts.len() != samples || bad_offsets.is_some() {
        return Err(GridError::Input(format!(
            "{}: {} soundings for {samples} beam samples of {} session(s){}",
            path.display(),
            pts.len(),
            sources.len(),
            bad_offsets.map_or(String::new(), |s| format!(
                "; session {}: {} pings but {} ping offsets",
                s.session,
                s.pings.ping_time_s.len(),
                s.pings.ping_start.len()
            ))
        )));
    }
    let header = header(frame, spec, meta, sources, path)?;
    if let Some(parent) = path.parent()
        && !parent.as_os_str().is_empty()
    {
        std::fs::create_dir_all(parent).map_err(io_err(parent))?;
    }
    seachange_core::atomic::write_via_temp(
        path,
        |tmp| records::write_points(tmp, header, pts, sources, frame, spec),
        io_err(path),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    const WKT: &str = "PROJCS[\"WGS 84 / UTM zone 15N\",GEOGCS[\"WGS 84\",DATUM[\"WGS_1984\",SPHEROID[\"WGS 84\",6378137,298.257223563]],PRIMEM[\"Greenwich\",0],UNIT[\"degree\",0.0174532925199433]],PROJECTION[\"Transverse_Mercator\"],PARAMETER[\"latitude_of_origin\",0],PARAMETER[\"central_meridian\",-93],PARAMETER[\"scale_factor\",0.9996],PARAMETER[\"false_easting\",500000],PARAMETER[\"false_northing\",0],UNIT[\"metre\",1],AUTHORITY[\"EPSG\",\"32615\"]]";

    /// Three pings of four beams; the last beam of ping 1 has no depth (never gridded).
    fn fixture() -> (Soundings, Pings, ProjectedFrame, GridSpec) {
        let mut pings = Pings::default();
        let mut pts = Soundings::default();
        pings.ping_start.push(0);
        for p in 0..3 {
            pings.ping_time_s.push(1_781_654_400.0 + 0.125 * p as f64);
            for b in 0..4u32 {
                pings.beam.push(b * 100);
                pings.angle_deg.push(-45.0 + 30.0 * b as f32);
                pings.range_m.push(10.0);
                let d = if p == 1 && b == 3 {
                    f64::NAN
                } else {
                    30.0 + 0.0123 * f64::from(b) + 0.1 * p as f64
                };
                pts.push(
                    [1.0 + 0.2 * p as f64, -2.0 + 1.0004 * f64::from(b), d],
                    0.05 + 0.001 * b as f32,
                    p,
                );
            }
            pings.ping_start.push(pings.beam.len() as u32);
        }
        // easting = 612 345.678 + east, northing = 3 456 789.012 + north.
        let frame = ProjectedFrame::from_affine(
            "EPSG:32615",
            WKT,
            [612_345.678, 0.0, 1.0, 3_456_789.012, 1.0, 0.0],
        );
        let spec = GridSpec::covering(
            3_456_789.012 + 1.0,
            612_345.678 - 2.0,
            3_456_789.012 + 1.4,
            612_345.678 + 1.1,
            0.05,
        );
        (pts, pings, frame, spec)
    }

    #[test]
    fn gps_time_round_trip_and_known_offset() {
        // 2017-01-01 and later: GPS = UTC + 18 s.
        let t = 1_781_654_400.25;
        let g = adjusted_gps_time(t);
        assert!((g - (t - 315_964_800.0 + 18.0 - 1e9)).abs() < 1e-6);
        assert!((unix_of_adjusted_gps_time(g) - t).abs() < 1e-6);
        let t = 1_000_000_000.0; // 2001: 13 leap seconds.
        assert!((adjusted_gps_time(t) - (t - 315_964_800.0 + 13.0 - 1e9)).abs() < 1e-6);
        assert!((unix_of_adjusted_gps_time(adjusted_gps_time(t)) - t).abs() < 1e-6);
    }

    #[test]
    fn round_trip_las_and_laz() {
        let (pts, pings, frame, spec) = fixture();
        let dir = tempfile::tempdir().unwrap();
        let mut bytes = Vec::new();
        for compressed in [false, true] {
            let path = dir.path().join(if compressed { "s.laz" } else { "s.las" });
            let meta = CloudMeta {
                site: "wreck",
                label: "2026a",
                method: "slam",
                compressed,
            };
            let src = [CloudSource {
                pings: &pings,
                session_id: 2,
                session: "2026a",
            }];
            let n = write_soundings_cloud(&path, &pts, &src, &frame, &spec, &meta).unwrap();
            assert_eq!(n, 11);
            let mut r = las::Reader::from_path(&path).unwrap();
            let h = r.header().clone();
            assert_eq!(h.number_of_points(), 11);
            assert_eq!(h.version(), las::Version::new(1, 4));
            assert_eq!(h.point_format().to_u8().unwrap(), 6);
            assert_eq!(h.point_format().extra_bytes, 6);
            assert_eq!(h.system_identifier(), "2026a slam");
            assert_eq!(h.file_source_id(), 2);
            assert_eq!(h.gps_time_type(), las::GpsTimeType::Standard);
            // Survey date (2026-06-17), never the clock.
            let date = h.date().unwrap();
            assert_eq!(date.to_string(), "2026-06-17");
            let wkt = h.get_wkt_crs_bytes().unwrap();
            assert!(String::from_utf8_lossy(wkt).contains("UTM zone 15N"));
            assert!(h.vlrs().iter().any(|v| v.user_id == "LASF_Spec"
                && v.record_id == 4
                && v.data.len() == 384
                && v.data[4..11] == *b"sigma_m"));
            let info = h.vlrs().iter().find(|v| v.user_id == "seachange").unwrap();
            let info: serde_json::Value = serde_json::from_slice(&info.data).unwrap();
            assert_eq!(info["session"], "2026a");
            assert_eq!(info["method"], "slam");
            let got: Vec<las::Point> = r.read_all().unwrap().points().map(|p| p.unwrap()).collect();
            assert_eq!(got.len(), 11);
            let mut k = 0;
            for p in 0..3usize {
                for b in 0..4usize {
                    let i = p * 4 + b;
                    if !pts.down_m[i].is_finite() {
                        continue;
                    }
                    let q = &got[k];
                    k += 1;
                    let (x, y) = frame.to_projected(pts.north_m[i], pts.east_m[i]);
                    assert!((q.x - x).abs() <= 0.0005 + 1e-9, "{} {x}", q.x);
                    assert!((q.y - y).abs() <= 0.0005 + 1e-9, "{} {y}", q.y);
                    assert!((q.z + pts.down_m[i]).abs() <= 0.0005 + 1e-9);
                    let t = unix_of_adjusted_gps_time(q.gps_time.unwrap());
                    assert!((t - pings.ping_time_s[p]).abs() < 1e-5);
                    let s = f32::from_le_bytes(q.extra_bytes[0..4].try_into().unwrap());
                    assert_eq!(s, pts.sigma_m[i]);
                    let beam = u16::from_le_bytes(q.extra_bytes[4..6].try_into().unwrap());
                    assert_eq!(u32::from(beam), pings.beam[i]);
                    assert_eq!(q.point_source_id, 2);
                    assert_eq!(u8::from(q.classification), 40);
                    assert!((q.scan_angle - pings.angle_deg[i]).abs() < 0.01);
                }
            }
            // Deterministic bytes: the same inputs write the same file.
            let a = std::fs::read(&path).unwrap();
            write_soundings_cloud(&path, &pts, &src, &frame, &spec, &meta).unwrap();
            assert_eq!(a, std::fs::read(&path).unwrap());
            bytes.push(a.len());
            // No temporary file left behind.
            let names: Vec<_> = std::fs::read_dir(dir.path())
                .unwrap()
                .map(|e| e.unwrap().file_name())
                .collect();
            assert!(names.iter().all(|n| !n.to_string_lossy().contains(".tmp-")));
        }
    }

    #[test]
    fn mismatched_pings_are_a_typed_error() {
        let (pts, mut pings, frame, spec) = fixture();
        pings.beam.pop();
        let dir = tempfile::tempdir().unwrap();
        let meta = CloudMeta {
            site: "s",
            label: "a",
            method: "dr",
            compressed: false,
        };
        let src = [CloudSource {
            pings: &pings,
            session_id: 1,
            session: "a",
        }];
        let e = write_soundings_cloud(&dir.path().join("x.las"), &pts, &src, &frame, &spec, &meta)
            .unwrap_err();
        assert!(e.to_string().contains("beam samples"), "{e}");
    }

    /// An epoch: two sessions' soundings in one file, each point tagged with its session, the
    /// file with the epoch's label, no single file source and the earlier session's date.
    #[test]
    fn several_sessions_share_one_cloud_with_their_own_source_ids() {
        let (pts_a, pings_a, frame, spec) = fixture();
        let (pts_b, mut pings_b, _, _) = fixture();
        for t in &mut pings_b.ping_time_s {
            *t -= 86_400.0;
        }
        let mut pts = pts_a.clone();
        pts.append(pts_b);
        let src = [
            CloudSource {
                pings: &pings_a,
                session_id: 3,
                session: "a",
            },
            CloudSource {
                pings: &pings_b,
                session_id: 5,
                session: "b",
            },
        ];
        let meta = CloudMeta {
            site: "wreck",
            label: "epoch e",
            method: "merged",
            compressed: true,
        };
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("e.laz");
        let n = write_soundings_cloud(&path, &pts, &src, &frame, &spec, &meta).unwrap();
        assert_eq!(n, 22);
        let mut r = las::Reader::from_path(&path).unwrap();
        let h = r.header().clone();
        assert_eq!(h.number_of_points(), 22);
        assert_eq!(h.file_source_id(), 0);
        assert_eq!(h.system_identifier(), "epoch e merged");
        assert_eq!(h.date().unwrap().to_string(), "2026-06-16");
        let info = h.vlrs().iter().find(|v| v.user_id == "seachange").unwrap();
        let info: serde_json::Value = serde_json::from_slice(&info.data).unwrap();
        assert_eq!(info["sessions"], serde_json::json!({"a": 3, "b": 5}));
        let ids: Vec<u16> = r
            .read_all()
            .unwrap()
            .points()
            .map(|p| p.unwrap().point_source_id)
            .collect();
        assert_eq!(ids, [vec![3; 11], vec![5; 11]].concat());
        // A source whose samples do not add up to the soundings is a typed error.
        let short = &src[..1];
        let e = write_soundings_cloud(&path, &pts, short, &frame, &spec, &meta).unwrap_err();
        assert!(
            e.to_string().contains("24 soundings for 12 beam samples"),
            "{e}"
        );
    }

    #[test]
    fn survey_date_is_the_utc_day_of_the_earliest_finite_ping() {
        let (_, a, _, _) = fixture();
        let mut b = a.clone();
        // 2026-06-16T23:59:59.5Z, before a's 2026-06-17 pings; a NaN time is skipped.
        b.ping_time_s = vec![f64::NAN, 1_781_654_399.5, 1_781_654_500.0];
        fn src(pings: &Pings) -> CloudSource<'_> {
            CloudSource {
                pings,
                session_id: 1,
                session: "s",
            }
        }
        let day = |d: Option<chrono::NaiveDate>| d.map(|d| d.to_string());
        assert_eq!(day(survey_date(&[src(&a)])).as_deref(), Some("2026-06-17"));
        assert_eq!(
            day(survey_date(&[src(&a), src(&b)])).as_deref(),
            Some("2026-06-16")
        );
        let mut none = a.clone();
        none.ping_time_s = vec![f64::NAN; 3];
        assert_eq!(survey_date(&[src(&none)]), None);
        assert_eq!(survey_date(&[]), None);
    }

    #[test]
    fn millimetre_transforms_offset_to_the_kilometre_below_the_corner() {
        let (_, _, _, spec) = fixture();
        // Corner at easting 612 343.65, northing 3 456 790.0 (to the cell).
        let t = millimetre_transforms(&spec);
        assert_eq!(
            (t.x.offset, t.y.offset, t.z.offset),
            (612_000.0, 3_456_000.0, 0.0)
        );
        assert_eq!((t.x.scale, t.y.scale, t.z.scale), (0.001, 0.001, 0.001));
        let neg = GridSpec::at_origin(2, 2, 1.0);
        let neg = GridSpec {
            north0_m: -0.5,
            east0_m: -1500.0,
            ..neg
        };
        let t = millimetre_transforms(&neg);
        assert_eq!((t.x.offset, t.y.offset), (-2000.0, -1000.0));
    }

    #[test]
    fn extra_bytes_vlr_describes_sigma_then_beam() {
        let v = extra_bytes_vlr();
        assert_eq!((v.user_id.as_str(), v.record_id), ("LASF_Spec", 4));
        assert_eq!(v.data.len(), 2 * 192);
        // data type 9 = float32, 3 = uint16 (LAS 1.4 R15 table 24), then the names.
        assert_eq!((v.data[2], v.data[192 + 2]), (9, 3));
        assert_eq!(&v.data[4..12], b"sigma_m\0");
        assert_eq!(&v.data[196..201], b"beam\0");
    }

    #[test]
    fn info_vlr_lists_site_label_method_and_session_ids() {
        let (_, pings, frame, _) = fixture();
        let meta = CloudMeta {
            site: "wreck",
            label: "epoch e",
            method: "merged",
            compressed: true,
        };
        let src = [
            CloudSource {
                pings: &pings,
                session_id: 3,
                session: "a",
            },
            CloudSource {
                pings: &pings,
                session_id: 5,
                session: "b",
            },
        ];
        let v = info_vlr(&frame, &meta, &src);
        assert_eq!((v.user_id.as_str(), v.record_id), ("seachange", 1));
        let j: serde_json::Value = serde_json::from_slice(&v.data).unwrap();
        assert_eq!(j["site"], "wreck");
        assert_eq!(j["session"], "epoch e");
        assert_eq!(j["method"], "merged");
        assert_eq!(j["crs"], "EPSG:32615");
        assert_eq!(j["sessions"], serde_json::json!({"a": 3, "b": 5}));
    }
}
