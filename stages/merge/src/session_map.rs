//! One session's seafloor map as a registrable surface: its soundings georeferenced with its
//! single-session SLAM navigation, expressed relative to a site centre shared by all
//! sessions (so one [`Pose4`](seachange_slam::pose4::Pose4) about that centre relates any two
//! sessions' maps), gridded into a height-field pyramid.

use crate::MergeError;
use seachange_core::memory::{MemoryBudget, MemoryError, array_bytes};
use seachange_core::navtable::NavTable;
use seachange_slam::heightfield::HeightField;
use seachange_slam::registration::Surface;
use seachange_survey::Bundle;
use seachange_survey::georef::{PoseAtPing, georeference};

/// A session's map.
#[derive(Debug, Clone)]
pub struct SessionMap {
    /// Session name.
    pub name: String,
    /// Soundings relative to the site centre (NED axes), m.
    pub points: Vec<[f32; 3]>,
    /// The full pyramid (level 0 = finest).
    pub surface: Surface,
}

impl SessionMap {
    /// The finest level.
    pub fn finest(&self) -> &HeightField {
        &self.surface.levels[0]
    }

    /// The pyramid built from the soundings whose finest cell is not masked (`mask` on the
    /// finest lattice); `None` when nothing is left.
    pub fn masked_surface(&self, mask: &[bool], levels: usize) -> Option<Surface> {
        let f = self.finest();
        let kept: Vec<[f32; 3]> = self
            .points
            .iter()
            .filter(|p| {
                f.cell_index(f64::from(p[0]), f64::from(p[1]))
                    .is_none_or(|i| !mask.get(i).copied().unwrap_or(false))
            })
            .copied()
            .collect();
        let finest = HeightField::from_points(kept.iter(), f.cell_m)?;
        Some(Surface::from_finest(finest, levels))
    }
}

/// Georeference a session's soundings with `nav` (one pose per ping, interpolated at the
/// ping time) and express them relative to `centre_ned_m`. Pings outside the navigation's
/// time span give no points.
pub fn session_points(
    bundle: &Bundle,
    nav: &NavTable,
    centre_ned_m: [f64; 3],
) -> Result<Vec<[f32; 3]>, MergeError> {
    Ok(session_points_by_ping(bundle, nav, centre_ned_m)?.0)
}

/// [`session_points`] with the ping index of every point.
pub fn session_points_by_ping(
    bundle: &Bundle,
    nav: &NavTable,
    centre_ned_m: [f64; 3],
) -> Result<(Vec<[f32; 3]>, Vec<u32>), MergeError> {
    let poses: Vec<PoseAtPing> = bundle
        .pings
        .ping_time_s
        .iter()
        .map(|&t| nav.pose_at(t).unwrap_or(PoseAtPing::UNKNOWN))
        .collect();
    let s = georeference(&bundle.pings, &bundle.meta.sensors.sonar, &poses)
        .map_err(|e| MergeError::Input(e.to_string()))?;
    let keep: Vec<usize> = (0..s.len())
        .filter(|&i| s.north_m[i].is_finite() && s.east_m[i].is_finite() && s.down_m[i].is_finite())
        .collect();
    let points = keep
        .iter()
        .map(|&i| {
            [
                (s.north_m[i] - centre_ned_m[0]) as f32,
                (s.east_m[i] - centre_ned_m[1]) as f32,
                (s.down_m[i] - centre_ned_m[2]) as f32,
            ]
        })
        .collect();
    let pings = keep
        .iter()
        .map(|&i| s.ping.get(i).copied().unwrap_or(u32::MAX))
        .collect();
    Ok((points, pings))
}

/// Bytes of one height-field cell (z, mean z, mean x, mean y as f64 and a u32 count).
const HEIGHTFIELD_CELL_BYTES: usize = 4 * 8 + 4;

/// Check that the session map of `points` at `cell_m` (its finest level and the pyramid
/// above it, 4/3 of the finest) fits in `budget`.
pub fn check_map_memory(
    name: &str,
    points: &[[f32; 3]],
    cell_m: f64,
    budget: &MemoryBudget,
) -> Result<(), MemoryError> {
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in points {
        for k in 0..2 {
            lo[k] = lo[k].min(f64::from(p[k]));
            hi[k] = hi[k].max(f64::from(p[k]));
        }
    }
    if points.is_empty() {
        return Ok(());
    }
    let rows = ((hi[0] - lo[0]) / cell_m).floor() + 1.0;
    let cols = ((hi[1] - lo[1]) / cell_m).floor() + 1.0;
    budget.check(
        &format!(
            "merge: session `{name}` map of {rows:.0} × {cols:.0} cells at cell_m = {cell_m} m (with its pyramid)"
        ),
        array_bytes(rows * cols * 4.0 / 3.0, HEIGHTFIELD_CELL_BYTES),
        "use a larger [merge] cell_m",
    )
}

/// Grid the points into a session map; `None` when there are none.
pub fn session_map(
    name: &str,
    points: Vec<[f32; 3]>,
    cell_m: f64,
    levels: usize,
) -> Option<SessionMap> {
    let finest = HeightField::from_points(points.iter(), cell_m)?;
    Some(SessionMap {
        name: name.to_string(),
        points,
        surface: Surface::from_finest(finest, levels),
    })
}

/// The centre shared by all session maps: the mean position of the reference session's
/// navigation (finite rows), so yaw between maps is estimated about the middle of the site.
pub fn site_centre(nav: &NavTable) -> Option<[f64; 3]> {
    let mut s = [0.0; 3];
    let mut n = 0usize;
    for i in 0..nav.len() {
        let p = [nav.north_m[i], nav.east_m[i], nav.down_m[i]];
        if p.iter().all(|v| v.is_finite()) {
            for k in 0..3 {
                s[k] += p[k];
            }
            n += 1;
        }
    }
    (n > 0).then(|| s.map(|v| v / n as f64))
}

#[cfg(test)]
mod memory_tests {
    use super::*;

    #[test]
    fn map_memory_follows_extent_and_cell() {
        let pts = [[0.0f32, 0.0, 10.0], [999.95, 499.95, 10.0]];
        // 20 000 × 10 000 cells × 4/3 × 36 B = 9.6 GB.
        let budget = MemoryBudget::bytes(8 << 30);
        let e = check_map_memory("pre", &pts, 0.05, &budget)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("session `pre` map of 20000 × 10000 cells"),
            "{e}"
        );
        assert!(e.ends_with("use a larger [merge] cell_m"), "{e}");
        assert!(check_map_memory("pre", &pts, 0.1, &budget).is_ok());
        assert!(check_map_memory("pre", &[], 1e-9, &budget).is_ok());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn masked_surface_drops_the_masked_cells_only() {
        let pts: Vec<[f32; 3]> = (0..40)
            .flat_map(|i| (0..40).map(move |j| [i as f32 * 0.1 + 0.05, j as f32 * 0.1 + 0.05, 1.0]))
            .collect();
        let m = session_map("s", pts, 0.1, 2).unwrap();
        let f = m.finest();
        assert_eq!(f.valid_cells(), 1600);
        let mut mask = vec![false; f.count.len()];
        mask[0] = true;
        mask[5] = true;
        let s = m.masked_surface(&mask, 2).unwrap();
        assert_eq!(s.levels[0].valid_cells(), 1598);
        assert_eq!(s.levels.len(), 2);
    }

    #[test]
    fn centre_is_the_mean_of_finite_rows() {
        let mut nav = NavTable::default();
        nav.push(0.0, [1.0, 2.0, 3.0], [0.0; 3], [0.1; 3]);
        nav.push(1.0, [3.0, 4.0, 5.0], [0.0; 3], [0.1; 3]);
        nav.push(2.0, [f64::NAN, 4.0, 5.0], [0.0; 3], [0.1; 3]);
        assert_eq!(site_centre(&nav), Some([2.0, 3.0, 4.0]));
    }
}
