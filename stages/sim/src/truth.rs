//! Ground truth of a simulated session, in memory and as the bundle's `truth/` folder.
//!
//! Files (see docs/simulator.md):
//!
//! * `truth.json` — [`TruthMeta`]: scenario, session, epoch, seed, origin, time span, counts,
//!   the noise used, the epoch list.
//! * `biases.json` — [`Biases`]: heading bias, DVL scale and misalignment, depth bias, fault counts.
//! * `trajectory.csv` — the body-origin pose at every ping time, NavTable format, sigmas 0.
//! * `terrain_<epoch>.col` — one per epoch: a `seachange_core::columns` table with column
//!   `depth_m` (f32, row-major, row 0 south) and meta `grid` (GridSpec), `epoch`, `kind`.
//!   Depth is positive down at cell centres; sample it bilinearly.
//! * `change_<from>_<to>.col` — per consecutive epoch pair: column `change_m`, the elevation
//!   change (to − from) = depth(from) − depth(to): positive where material was added (spoil),
//!   negative where removed (pits, recovered artifacts).
//! * `beacons.csv` — `id,north_m,east_m,depth_m,lat_deg,lon_deg,given_north_m,given_east_m,given_depth_m`.

use crate::error::SimError;
use crate::sensors::Biases;
use crate::trajectory::TruthTrajectory;
use seachange_core::columns::{Column, Table};
use seachange_core::geodesy::LocalFrame;
use seachange_core::grid::{Grid, GridSpec};
use seachange_core::navtable::{NavPose, NavTable};
use seachange_survey::Noise;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::Path;

/// Format tag in truth.json.
pub const TRUTH_FORMAT: &str = "seachange-truth/1";

/// truth.json.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TruthMeta {
    /// [`TRUTH_FORMAT`].
    pub format: String,
    /// Scenario name.
    pub scenario: String,
    /// Session name.
    pub session: String,
    /// Epoch surveyed by the session.
    pub epoch: String,
    /// All epochs of the scenario, in order (one terrain file each).
    pub epochs: Vec<String>,
    /// Seed.
    pub seed: u64,
    /// Site origin latitude of the NED frame, degrees.
    pub origin_lat_deg: f64,
    /// Site origin longitude, degrees.
    pub origin_lon_deg: f64,
    /// First truth time, UNIX s.
    pub start_time_s: f64,
    /// Last truth time, UNIX s.
    pub end_time_s: f64,
    /// Pings with at least one sounding.
    pub pings: u64,
    /// Soundings.
    pub soundings: u64,
    /// The white noise the sensors were simulated with (= session.toml `[noise]`).
    pub noise: Noise,
    /// Terrain raster cell, m.
    pub cell_m: f64,
}

/// An LBL beacon: true and given positions (NED).
#[derive(Debug, Clone, PartialEq)]
pub struct BeaconTruth {
    /// Id.
    pub id: String,
    /// True [north, east, depth], m.
    pub true_ned_m: [f64; 3],
    /// Position given in session.toml [north, east, depth], m.
    pub given_ned_m: [f64; 3],
}

/// Everything known about a simulated session. `dense` is only filled in memory.
#[derive(Debug, Clone)]
pub struct Truth {
    /// truth.json.
    pub meta: TruthMeta,
    /// biases.json.
    pub biases: Biases,
    /// Pose at ping times.
    pub trajectory: NavTable,
    /// Terrain per epoch, in `meta.epochs` order.
    pub terrains: Vec<(String, Grid<f64>)>,
    /// Elevation change per consecutive epoch pair: (from, to, grid).
    pub changes: Vec<(String, String, Grid<f64>)>,
    /// Beacons.
    pub beacons: Vec<BeaconTruth>,
    /// The 50 Hz true states (with velocities and rates); in memory only.
    pub dense: Option<TruthTrajectory>,
}

/// The in-memory truth returned by `simulate_session` (the same type as read from disk).
pub type TruthData = Truth;

impl Truth {
    /// Pose at ping times.
    pub fn trajectory(&self) -> &NavTable {
        &self.trajectory
    }

    /// Interpolated true pose at `time_s` (within the ping span).
    pub fn pose_at(&self, time_s: f64) -> Option<NavPose> {
        self.trajectory.pose_at(time_s)
    }

    /// Terrain (depth, positive down) of `epoch`; sample with `Grid::sample_bilinear`.
    pub fn terrain(&self, epoch: &str) -> Result<&Grid<f64>, SimError> {
        self.terrains
            .iter()
            .find(|(e, _)| e == epoch)
            .map(|(_, g)| g)
            .ok_or_else(|| {
                SimError::Evaluate(format!(
                    "truth has no terrain for epoch `{epoch}` (epochs: {})",
                    self.meta.epochs.join(", ")
                ))
            })
    }

    /// Terrain of the session's own epoch.
    pub fn session_terrain(&self) -> Result<&Grid<f64>, SimError> {
        self.terrain(&self.meta.epoch)
    }

    /// Elevation change from `from` to `to` (consecutive epochs).
    pub fn change(&self, from: &str, to: &str) -> Result<&Grid<f64>, SimError> {
        self.changes
            .iter()
            .find(|(a, b, _)| a == from && b == to)
            .map(|(_, _, g)| g)
            .ok_or_else(|| {
                SimError::Evaluate(format!("truth has no change grid `{from}` → `{to}`"))
            })
    }

    /// Deliberate biases.
    pub fn biases(&self) -> &Biases {
        &self.biases
    }

    /// Write the `truth/` folder.
    pub fn write(&self, dir: &Path) -> Result<(), SimError> {
        std::fs::create_dir_all(dir).map_err(|source| SimError::Io {
            path: dir.to_path_buf(),
            action: "creating the truth folder",
            source,
        })?;
        seachange_core::atomic::write_json_atomic(&dir.join("truth.json"), &self.meta)?;
        seachange_core::atomic::write_json_atomic(&dir.join("biases.json"), &self.biases)?;
        self.trajectory.write_csv(&dir.join("trajectory.csv"))?;
        for (epoch, g) in &self.terrains {
            grid_table(g, "depth_m", "terrain", &[("epoch", epoch)])
                .write(&dir.join(format!("terrain_{epoch}.col")))?;
        }
        for (a, b, g) in &self.changes {
            grid_table(g, "change_m", "change", &[("from", a), ("to", b)])
                .write(&dir.join(format!("change_{a}_{b}.col")))?;
        }
        let frame = LocalFrame::new(self.meta.origin_lat_deg, self.meta.origin_lon_deg);
        seachange_core::atomic::write_atomic_with(&dir.join("beacons.csv"), |w| {
            writeln!(
                w,
                "id,north_m,east_m,depth_m,lat_deg,lon_deg,given_north_m,given_east_m,given_depth_m"
            )?;
            for b in &self.beacons {
                let g = frame.to_geodetic(b.true_ned_m);
                writeln!(
                    w,
                    "{},{},{},{},{},{},{},{},{}",
                    b.id,
                    b.true_ned_m[0],
                    b.true_ned_m[1],
                    b.true_ned_m[2],
                    g[0],
                    g[1],
                    b.given_ned_m[0],
                    b.given_ned_m[1],
                    b.given_ned_m[2]
                )?;
            }
            Ok(())
        })?;
        Ok(())
    }

    /// Read a `truth/` folder written by [`Truth::write`].
    pub fn read(dir: &Path) -> Result<Truth, SimError> {
        let meta: TruthMeta = seachange_core::atomic::read_json(&dir.join("truth.json"))?;
        if meta.format != TRUTH_FORMAT {
            return Err(SimError::truth(
                dir.join("truth.json"),
                format!("format `{}` is not `{TRUTH_FORMAT}`", meta.format),
            ));
        }
        let biases: Biases = seachange_core::atomic::read_json(&dir.join("biases.json"))?;
        let trajectory = NavTable::read_csv(&dir.join("trajectory.csv"))?;
        let mut terrains = Vec::new();
        for e in &meta.epochs {
            terrains.push((
                e.clone(),
                read_grid(&dir.join(format!("terrain_{e}.col")), "depth_m")?,
            ));
        }
        let mut changes = Vec::new();
        for w in meta.epochs.windows(2) {
            let p = dir.join(format!("change_{}_{}.col", w[0], w[1]));
            changes.push((w[0].clone(), w[1].clone(), read_grid(&p, "change_m")?));
        }
        let beacons = read_beacons(&dir.join("beacons.csv"))?;
        Ok(Truth {
            meta,
            biases,
            trajectory,
            terrains,
            changes,
            beacons,
            dense: None,
        })
    }
}

fn grid_table(g: &Grid<f64>, column: &str, kind: &str, extra: &[(&str, &str)]) -> Table {
    let mut t = Table::new().with(
        column,
        Column::F32(g.data.iter().map(|&v| v as f32).collect()),
    );
    t.meta.insert(
        "grid".into(),
        serde_json::to_value(g.spec).unwrap_or(serde_json::Value::Null),
    );
    t.meta
        .insert("kind".into(), serde_json::Value::String(kind.into()));
    for (k, v) in extra {
        t.meta
            .insert((*k).into(), serde_json::Value::String((*v).into()));
    }
    t
}

fn read_grid(path: &Path, column: &str) -> Result<Grid<f64>, SimError> {
    let mut t = Table::read(path)?;
    let spec: GridSpec = t
        .meta
        .get("grid")
        .cloned()
        .and_then(|v| serde_json::from_value(v).ok())
        .ok_or_else(|| {
            SimError::truth(
                path,
                "missing or invalid `grid` spec in the column-file meta",
            )
        })?;
    let data = t.take_f32(column, path)?;
    if data.len() != spec.len() {
        return Err(SimError::truth(
            path,
            format!(
                "column `{column}` has {} values for a {}×{} grid",
                data.len(),
                spec.rows,
                spec.cols
            ),
        ));
    }
    Ok(Grid {
        spec,
        data: data.into_iter().map(f64::from).collect(),
    })
}

fn read_beacons(path: &Path) -> Result<Vec<BeaconTruth>, SimError> {
    let text = std::fs::read_to_string(path).map_err(|source| SimError::Io {
        path: path.to_path_buf(),
        action: "reading",
        source,
    })?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate().skip(1) {
        if line.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != 9 {
            return Err(SimError::truth(
                path,
                format!("line {}: expected 9 fields, found {}", i + 1, f.len()),
            ));
        }
        let num = |k: usize| -> Result<f64, SimError> {
            f[k].trim().parse::<f64>().map_err(|_| {
                SimError::truth(
                    path,
                    format!("line {}: field {} `{}` is not a number", i + 1, k + 1, f[k]),
                )
            })
        };
        out.push(BeaconTruth {
            id: f[0].to_string(),
            true_ned_m: [num(1)?, num(2)?, num(3)?],
            given_ned_m: [num(6)?, num(7)?, num(8)?],
        });
    }
    Ok(out)
}
