//! The navigation table of the output contract (`navigation_<method>.csv`):
//!
//! ```text
//! time,north_m,east_m,down_m,roll_deg,pitch_deg,heading_deg,sigma_north_m,sigma_east_m,sigma_down_m
//! ```
//!
//! One row per ping time: the pose of the body origin in the site NED frame with 1-σ position
//! uncertainty. Heading in [0, 360). Times are written with full round-trip precision.

use crate::frames::{slerp_rpy, wrap_360_deg};
use crate::series::bracket;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The CSV header, exactly.
pub const HEADER: &str = "time,north_m,east_m,down_m,roll_deg,pitch_deg,heading_deg,sigma_north_m,sigma_east_m,sigma_down_m";

/// Errors reading a navigation table.
#[derive(Debug, thiserror::Error)]
pub enum NavTableError {
    /// I/O failure.
    #[error("{path}: {source}")]
    Io {
        /// File.
        path: PathBuf,
        /// Cause.
        #[source]
        source: std::io::Error,
    },
    /// Malformed content.
    #[error("{path}:{line}: {message}")]
    Parse {
        /// File.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// What is wrong.
        message: String,
    },
}

/// A navigation solution sampled at ping times.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct NavTable {
    /// Time, s (UTC since the UNIX epoch).
    pub time_s: Vec<f64>,
    /// North, m.
    pub north_m: Vec<f64>,
    /// East, m.
    pub east_m: Vec<f64>,
    /// Down (depth below the vertical datum), m.
    pub down_m: Vec<f64>,
    /// Roll, degrees.
    pub roll_deg: Vec<f64>,
    /// Pitch, degrees.
    pub pitch_deg: Vec<f64>,
    /// Heading, degrees in [0, 360).
    pub heading_deg: Vec<f64>,
    /// 1-σ north, m.
    pub sigma_north_m: Vec<f64>,
    /// 1-σ east, m.
    pub sigma_east_m: Vec<f64>,
    /// 1-σ down, m.
    pub sigma_down_m: Vec<f64>,
}

/// One interpolated pose of the vehicle (body origin).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NavPose {
    /// North of the site origin, m.
    pub north_m: f64,
    /// East of the site origin, m.
    pub east_m: f64,
    /// Down (depth below the vertical datum), m.
    pub down_m: f64,
    /// Roll, rad.
    pub roll_rad: f64,
    /// Pitch, rad.
    pub pitch_rad: f64,
    /// Heading (true, clockwise from north), rad.
    pub heading_rad: f64,
}

impl NavPose {
    /// No pose (a time outside the navigation): NaN position, zero attitude, so whatever is
    /// placed with it is NaN.
    pub const UNKNOWN: NavPose = NavPose {
        north_m: f64::NAN,
        east_m: f64::NAN,
        down_m: f64::NAN,
        roll_rad: 0.0,
        pitch_rad: 0.0,
        heading_rad: 0.0,
    };
}

/// The ping-weighted mean of per-session offsets `(mean, pings)`; `None` without pings.
pub fn weighted_mean_offset(offsets: &[([f64; 3], usize)]) -> Option<[f64; 3]> {
    let n: usize = offsets.iter().map(|o| o.1).sum();
    (n > 0).then(|| {
        std::array::from_fn(|k| {
            offsets.iter().map(|(d, c)| d[k] * *c as f64).sum::<f64>() / n as f64
        })
    })
}

impl NavTable {
    /// Mean of `self − other` (north, east, down) over the rows finite in both, with their
    /// count; `None` when the tables' pings differ or no row is finite. (How far one
    /// navigation of a session sits from another, e.g. its dead reckoning from its merged
    /// navigation.)
    pub fn mean_offset_from(&self, other: &NavTable) -> Option<([f64; 3], usize)> {
        if self.len() != other.len() {
            return None;
        }
        let (mut acc, mut n) = ([0.0; 3], 0usize);
        for i in 0..self.len() {
            if (self.time_s[i] - other.time_s[i]).abs() > 1e-6 {
                return None;
            }
            let d = [
                self.north_m[i] - other.north_m[i],
                self.east_m[i] - other.east_m[i],
                self.down_m[i] - other.down_m[i],
            ];
            if d.iter().all(|v| v.is_finite()) {
                for k in 0..3 {
                    acc[k] += d[k];
                }
                n += 1;
            }
        }
        (n > 0).then(|| (acc.map(|v| v / n as f64), n))
    }

    /// Every position moved by `d_ned_m` (σ and attitude unchanged).
    pub fn shifted(&self, d_ned_m: [f64; 3]) -> NavTable {
        let mut out = self.clone();
        out.north_m.iter_mut().for_each(|v| *v += d_ned_m[0]);
        out.east_m.iter_mut().for_each(|v| *v += d_ned_m[1]);
        out.down_m.iter_mut().for_each(|v| *v += d_ned_m[2]);
        out
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.time_s.len()
    }

    /// True when there are no rows.
    pub fn is_empty(&self) -> bool {
        self.time_s.is_empty()
    }

    /// Append a row.
    #[allow(clippy::too_many_arguments)]
    pub fn push(&mut self, time_s: f64, ned_m: [f64; 3], rpy_rad: [f64; 3], sigma_ned_m: [f64; 3]) {
        self.time_s.push(time_s);
        self.north_m.push(ned_m[0]);
        self.east_m.push(ned_m[1]);
        self.down_m.push(ned_m[2]);
        self.roll_deg.push(rpy_rad[0].to_degrees());
        self.pitch_deg.push(rpy_rad[1].to_degrees());
        self.heading_deg.push(wrap_360_deg(rpy_rad[2].to_degrees()));
        self.sigma_north_m.push(sigma_ned_m[0]);
        self.sigma_east_m.push(sigma_ned_m[1]);
        self.sigma_down_m.push(sigma_ned_m[2]);
    }

    /// The pose of row `i`.
    pub fn pose(&self, i: usize) -> Option<NavPose> {
        Some(NavPose {
            north_m: *self.north_m.get(i)?,
            east_m: *self.east_m.get(i)?,
            down_m: *self.down_m.get(i)?,
            roll_rad: self.roll_deg.get(i)?.to_radians(),
            pitch_rad: self.pitch_deg.get(i)?.to_radians(),
            heading_rad: self.heading_deg.get(i)?.to_radians(),
        })
    }

    /// Pose at time `t`: position linear, attitude spherical (slerp) between rows.
    /// `None` outside the time span.
    pub fn pose_at(&self, t: f64) -> Option<NavPose> {
        if self.len() == 1 && self.time_s[0] == t {
            return self.pose(0);
        }
        let i = bracket(&self.time_s, t)?;
        let (a, b) = (self.pose(i)?, self.pose(i + 1)?);
        let (t0, t1) = (self.time_s[i], self.time_s[i + 1]);
        let s = if t1 > t0 { (t - t0) / (t1 - t0) } else { 0.0 };
        let rpy = slerp_rpy(
            [a.roll_rad, a.pitch_rad, a.heading_rad],
            [b.roll_rad, b.pitch_rad, b.heading_rad],
            s,
        );
        Some(NavPose {
            north_m: a.north_m + s * (b.north_m - a.north_m),
            east_m: a.east_m + s * (b.east_m - a.east_m),
            down_m: a.down_m + s * (b.down_m - a.down_m),
            roll_rad: rpy[0],
            pitch_rad: rpy[1],
            heading_rad: rpy[2],
        })
    }

    /// Write the CSV atomically.
    ///
    /// # Errors
    ///
    /// [`crate::CoreError::Io`] as [`crate::atomic::write_atomic_with`], and (kind
    /// `InvalidInput`, nothing written) when the columns do not all have the same length.
    ///
    /// # Examples
    ///
    /// ```
    /// use seachange_core::navtable::NavTable;
    /// let mut t = NavTable::default();
    /// t.push(10.0, [1.0, 2.0, 1300.0], [0.0, 0.0, 1.5], [0.5, 0.5, 0.02]);
    /// let dir = tempfile::tempdir()?;
    /// let path = dir.path().join("navigation_dr.csv");
    /// t.write_csv(&path)?;
    /// let back = NavTable::read_csv(&path)?;
    /// assert_eq!(back.len(), 1);
    /// assert_eq!(back.down_m[0], 1300.0);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn write_csv(&self, path: &Path) -> Result<(), crate::CoreError> {
        let n = self.len();
        let lengths = [
            self.north_m.len(),
            self.east_m.len(),
            self.down_m.len(),
            self.roll_deg.len(),
            self.pitch_deg.len(),
            self.heading_deg.len(),
            self.sigma_north_m.len(),
            self.sigma_east_m.len(),
            self.sigma_down_m.len(),
        ];
        if lengths.iter().any(|&l| l != n) {
            let message = format!("columns differ in length ({n} times, others {lengths:?})");
            return Err(crate::CoreError::io(
                path,
                "writing a navigation table",
                std::io::Error::new(std::io::ErrorKind::InvalidInput, message),
            ));
        }
        crate::atomic::write_atomic_with(path, |w| {
            writeln!(w, "{HEADER}")?;
            for i in 0..self.len() {
                writeln!(
                    w,
                    "{},{},{},{},{},{},{},{},{},{}",
                    self.time_s[i],
                    self.north_m[i],
                    self.east_m[i],
                    self.down_m[i],
                    self.roll_deg[i],
                    self.pitch_deg[i],
                    self.heading_deg[i],
                    self.sigma_north_m[i],
                    self.sigma_east_m[i],
                    self.sigma_down_m[i]
                )?;
            }
            Ok(())
        })
    }

    /// Read a navigation CSV (columns by header name, any order, extra columns ignored).
    ///
    /// # Errors
    ///
    /// [`NavTableError::Io`] when the file cannot be read; [`NavTableError::Parse`] at the
    /// offending line when the file is empty, a required column is missing or a value is not a
    /// number.
    pub fn read_csv(path: &Path) -> Result<NavTable, NavTableError> {
        let text = std::fs::read_to_string(path).map_err(|source| NavTableError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let perr = |line: usize, message: String| NavTableError::Parse {
            path: path.to_path_buf(),
            line,
            message,
        };
        let mut lines = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty() && !l.starts_with('#'));
        let Some((hline, header)) = lines.next() else {
            return Err(perr(1, "empty file: expected a header row".into()));
        };
        let names: Vec<&str> = header.split(',').map(str::trim).collect();
        let wanted: Vec<&str> = HEADER.split(',').collect();
        let mut idx = Vec::with_capacity(wanted.len());
        for w in &wanted {
            match names.iter().position(|n| n == w) {
                Some(i) => idx.push(i),
                None => return Err(perr(hline + 1, format!("missing column `{w}`"))),
            }
        }
        let mut t = NavTable::default();
        for (ln, line) in lines {
            let fields: Vec<&str> = line.split(',').map(str::trim).collect();
            let mut v = [0.0f64; 10];
            for (k, &i) in idx.iter().enumerate() {
                let f = fields
                    .get(i)
                    .ok_or_else(|| perr(ln + 1, format!("missing field `{}`", wanted[k])))?;
                v[k] = f.parse::<f64>().map_err(|_| {
                    perr(
                        ln + 1,
                        format!("column `{}`: cannot parse `{f}` as a number", wanted[k]),
                    )
                })?;
            }
            t.time_s.push(v[0]);
            t.north_m.push(v[1]);
            t.east_m.push(v[2]);
            t.down_m.push(v[3]);
            t.roll_deg.push(v[4]);
            t.pitch_deg.push(v[5]);
            t.heading_deg.push(v[6]);
            t.sigma_north_m.push(v[7]);
            t.sigma_east_m.push(v[8]);
            t.sigma_down_m.push(v[9]);
        }
        Ok(t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn write_csv_refuses_ragged_columns_and_writes_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("navigation.csv");
        let mut t = NavTable::default();
        t.push(0.0, [1.0, 2.0, 3.0], [0.0; 3], [0.1; 3]);
        t.sigma_down_m.pop();
        let err = t.write_csv(&path).unwrap_err().to_string();
        assert!(err.contains("columns differ in length"), "{err}");
        assert!(!path.exists());
    }

    #[test]
    fn offsets_between_navigations() {
        let mut a = NavTable::default();
        for i in 0..4 {
            a.push(f64::from(i), [f64::from(i), 2.0, 100.0], [0.0; 3], [0.1; 3]);
        }
        let b = a.shifted([0.5, -1.0, 0.02]);
        let (d, n) = a.mean_offset_from(&b).unwrap();
        assert_eq!(n, 4);
        assert!((d[0] + 0.5).abs() < 1e-12 && (d[1] - 1.0).abs() < 1e-12);
        assert!((d[2] + 0.02).abs() < 1e-12);
        let mut c = b.clone();
        c.time_s[1] += 1.0;
        assert!(a.mean_offset_from(&c).is_none(), "different pings");
        let w = weighted_mean_offset(&[([1.0, 0.0, 0.0], 1), ([4.0, 3.0, 0.0], 2)]).unwrap();
        assert_eq!(w, [3.0, 2.0, 0.0]);
        assert!(weighted_mean_offset(&[]).is_none());
    }

    #[test]
    fn csv_round_trip_is_exact() {
        let mut t = NavTable::default();
        t.push(
            1.7e9 + 0.123456789,
            [1.0 / 3.0, -2.5, 1300.25],
            [0.01, -0.02, 6.2],
            [0.1, 0.2, 0.01],
        );
        t.push(
            1.7e9 + 1.0,
            [1.0, -2.0, 1300.0],
            [0.0, 0.0, 0.1],
            [0.1, 0.2, 0.01],
        );
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("n.csv");
        t.write_csv(&p).unwrap();
        let back = NavTable::read_csv(&p).unwrap();
        assert_eq!(back, t);
        let mid = back.pose_at(1.7e9 + 0.5).unwrap();
        assert!(mid.north_m > 0.3 && mid.north_m < 1.0);
        assert!(back.pose_at(1.7e9 + 2.0).is_none());
    }

    #[test]
    fn bad_number_names_line_and_column() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("n.csv");
        std::fs::write(
            &p,
            format!("{HEADER}\n1,2,3,4,5,6,7,8,9,10\n1,x,3,4,5,6,7,8,9,10\n"),
        )
        .unwrap();
        let e = NavTable::read_csv(&p).unwrap_err().to_string();
        assert!(e.contains(":3:") && e.contains("north_m"), "{e}");
    }
}
