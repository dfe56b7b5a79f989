//! `merge/mask.tif`: the ground kept out of the alignment, on a site-CRS raster.
//!
//! A cell centre `(E, N)` of the site CRS maps to the common frame (`ProjectedFrame::to_ned`,
//! relative to the site centre `c`: `q = p − c`) and from there into each session's map frame
//! by its anchor (`p_s − c = Rz(ψ)(q) + t`). Band 1 `changed` is 1 where the change mask of a
//! session pair (on the pair's `b` map, without the user's zones) holds the cell, band 2
//! `excluded` is 1 inside the user's zones; both are 0 on ground some session covers and NaN
//! where none does.

use crate::merge::MergeResult;
use crate::session_map::SessionMap;
use rayon::prelude::*;
use seachange_core::grid::GridSpec;
use seachange_core::zones::{Zone, in_any};
use seachange_grid::ProjectedFrame;
use seachange_slam::pose4::Pose4;

/// The two bands on their spec.
#[derive(Debug, Clone, PartialEq)]
pub struct MaskRaster {
    /// Site-CRS lattice (north = northing, east = easting).
    pub spec: GridSpec,
    /// 1 = changed ground (the iteration), 0 = kept, NaN = no data. Row 0 south.
    pub changed: Vec<f32>,
    /// 1 = inside a user zone, 0 = outside, NaN = no data.
    pub excluded: Vec<f32>,
}

impl MaskRaster {
    /// True when the cell holding site-CRS `(easting, northing)` is changed ground or inside
    /// a user zone.
    pub fn flagged(&self, easting: f64, northing: f64) -> bool {
        let fr = (northing - self.spec.north0_m) / self.spec.cell_m;
        let fc = (easting - self.spec.east0_m) / self.spec.cell_m;
        if !(fr >= 0.0 && fc >= 0.0) {
            return false;
        }
        let (r, c) = (fr as usize, fc as usize);
        if r >= self.spec.rows || c >= self.spec.cols {
            return false;
        }
        let i = r * self.spec.cols + c;
        self.changed[i] == 1.0 || self.excluded[i] == 1.0
    }
}

/// The site-CRS box `[min_n, min_e, max_n, max_e]` of every session map's finest extent
/// moved into the common frame.
fn extent(
    maps: &[SessionMap],
    anchors: &[Pose4],
    centre: [f64; 3],
    frame: &ProjectedFrame,
) -> [f64; 4] {
    let mut b = [
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    ];
    for (m, a) in maps.iter().zip(anchors) {
        let f = m.finest();
        let inv = a.inverse();
        let (x1, y1) = (
            f.x0_m + f.rows as f64 * f.cell_m,
            f.y0_m + f.cols as f64 * f.cell_m,
        );
        for (x, y) in [(f.x0_m, f.y0_m), (x1, f.y0_m), (f.x0_m, y1), (x1, y1)] {
            let q = inv.apply(&[x, y, 0.0]);
            let (e, n) = frame.to_projected(centre[0] + q[0], centre[1] + q[1]);
            b = [b[0].min(n), b[1].min(e), b[2].max(n), b[3].max(e)];
        }
    }
    b
}

/// The mask raster at `cell_m`; `None` when no map has an extent.
pub fn mask_raster(
    maps: &[SessionMap],
    r: &MergeResult,
    centre: [f64; 3],
    frame: &ProjectedFrame,
    zones: &[Zone],
    cell_m: f64,
) -> Option<MaskRaster> {
    let anchors = &r.solution.anchors;
    let b = extent(maps, anchors, centre, frame);
    if !b.iter().all(|v| v.is_finite()) {
        return None;
    }
    let spec = GridSpec::covering(b[0], b[1], b[2], b[3], cell_m);
    let cells: Vec<(f32, f32)> = (0..spec.len())
        .into_par_iter()
        .map(|i| {
            let (northing, easting) = spec.center(i / spec.cols, i % spec.cols);
            let Some((n, e)) = frame.to_ned(easting, northing) else {
                return (f32::NAN, f32::NAN);
            };
            let q = [n - centre[0], e - centre[1], 0.0];
            let in_session: Vec<[f64; 3]> = anchors.iter().map(|a| a.apply(&q)).collect();
            let covered = maps
                .iter()
                .zip(&in_session)
                .any(|(m, p)| m.finest().covers(p[0], p[1]));
            if !covered {
                return (f32::NAN, f32::NAN);
            }
            let changed = r.links.iter().any(|l| {
                let p = in_session[l.b];
                maps[l.b].finest().cell_index(p[0], p[1]).is_some_and(|k| {
                    l.mask.get(k) == Some(&true) && l.user_mask.get(k) != Some(&true)
                })
            });
            let excluded = in_any(zones, easting, northing);
            (f32::from(u8::from(changed)), f32::from(u8::from(excluded)))
        })
        .collect();
    let (changed, excluded) = cells.into_iter().unzip();
    Some(MaskRaster {
        spec,
        changed,
        excluded,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::anchors::AnchorSolution;
    use crate::pair::{PairLink, register_pair};
    use crate::session_map::session_map;
    use nalgebra::Matrix4;
    use seachange_core::geodesy::LocalFrame;

    fn map(name: &str, shift: [f32; 2]) -> SessionMap {
        let mut pts = Vec::new();
        for i in 0..200 {
            for j in 0..200 {
                let (x, y) = (i as f32 * 0.05 - 5.0, j as f32 * 0.05 - 5.0);
                let z = 0.3 * (0.9 * x).sin() * (0.7 * y).cos();
                pts.push([x + shift[0], y + shift[1], z]);
            }
        }
        session_map(name, pts, 0.1, 3).unwrap()
    }

    #[test]
    fn changed_and_excluded_land_in_the_common_frame() {
        let maps = vec![map("a", [0.0, 0.0]), map("b", [2.0, 0.0])];
        let mut link: PairLink = register_pair(&maps, 0, 1, &crate::MergeParams::default());
        // Mark b's cell at b-frame (2, 0) changed; b's anchor moves b by +2 m north, so the
        // cell sits at common (0, 0).
        let f = maps[1].finest();
        let k = f.cell_index(2.05, 0.05).unwrap();
        link.mask = vec![false; f.count.len()];
        link.mask[k] = true;
        link.user_mask = vec![false; f.count.len()];
        let r = MergeResult {
            links: vec![link],
            link_index: vec![None],
            solution: AnchorSolution {
                anchors: vec![Pose4::default(), Pose4::translation(2.0, 0.0, 0.0)],
                covariance: vec![Matrix4::identity(); 2],
                relative: vec![],
                link_chi2: vec![],
                link_active: vec![],
                beacons_m: vec![],
                beacon_chi2: vec![],
                beacon_residual_m: vec![],
                beacon_active: vec![],
                iterations: 0,
            },
            modes: vec![],
            navigation: vec![],
            prior_sigma: vec![],
        };
        let local = LocalFrame::new(27.52, -93.47);
        let frame = ProjectedFrame::fit(&local, "EPSG:32615", [-10.0, -10.0, 10.0, 10.0]).unwrap();
        let (e0, n0) = frame.to_projected(0.0, 0.0);
        let zone = Zone {
            name: "z".into(),
            polygons: vec![vec![vec![
                [e0 + 1.0, n0 + 1.0],
                [e0 + 2.0, n0 + 1.0],
                [e0 + 2.0, n0 + 2.0],
                [e0 + 1.0, n0 + 2.0],
            ]]],
        };
        let m = mask_raster(&maps, &r, [0.0; 3], &frame, &[zone], 0.1).unwrap();
        let at = |n: f64, e: f64| {
            let (x, y) = frame.to_projected(n, e);
            let row = ((y - m.spec.north0_m) / m.spec.cell_m) as usize;
            let col = ((x - m.spec.east0_m) / m.spec.cell_m) as usize;
            row * m.spec.cols + col
        };
        assert_eq!(m.changed[at(0.05, 0.05)], 1.0);
        assert_eq!(m.changed[at(1.0, 1.0)], 0.0);
        assert_eq!(m.excluded[at(1.5, 1.5)], 1.0);
        assert_eq!(m.excluded[at(0.5, 0.5)], 0.0);
        // Both maps cover the same 10 m square of the common frame (the lattice is its
        // site-CRS bounding box, a little larger for the grid convergence).
        assert!((100..=104).contains(&m.spec.rows), "{:?}", m.spec);
        assert!(
            m.changed.iter().any(|v| v.is_nan()),
            "corners outside the maps"
        );
    }
}
