//! The seafloor of one epoch: an analytic height function, its raster (the truth surface the
//! sonar sees), depth and normal queries, and ray casting.
//!
//! Depth below the vertical datum (positive down):
//!
//! d(n, e) = d₀ + s_n·n + s_e·e − f(n, e)·T(n, e) − R(n, e) − M(n, e) − max_i O_i(n, e)
//!           + Σ pits P_j(n, e) − Σ spoil S_k(n, e) − Σ sheets H_l(n, e)
//!
//! with T the fractal texture, f the low-texture factor, R ripples, M the hull mound, O the
//! objects still present in the epoch (draped on the mound), H the scour (negative) and deposit
//! sheets — see [`crate::features`].
//!
//! The raster samples d at cell centres; between centres it is bilinear ([`Terrain::depth`],
//! identical to `Grid::sample_bilinear`). The sonar is ray-cast against this bilinear surface
//! and the truth grids are this raster, so truth and simulation agree exactly.
//!
//! Ray casting (`Terrain::raycast`): along p(t) = o + t·u, the clearance g(t) = d(p_ne(t)) −
//! p_z(t) is positive above the seafloor. March with step max(0.9 g / (u_z⁺ + S·|u_ne|), cell/4),
//! which cannot step through a surface of slope ≤ S (S = 1.5) and shrinks near the surface, so it
//! stays robust at grazing angles; then refine the bracketing interval with the Illinois variant
//! of regula falsi to |g| < 1e-6 m.

use crate::features::{self, Mound, Object, Pit, Sheet, Spoil};
use crate::scenario::Scenario;
use crate::texture::FractalTexture;
use rayon::prelude::*;
use seachange_core::grid::{Grid, GridSpec};

const SLOPE_BOUND: f64 = 1.5;

/// The analytic seafloor of one epoch.
#[derive(Debug, Clone)]
pub struct TerrainModel {
    depth0: f64,
    slope: [f64; 2],
    texture: FractalTexture,
    low_texture: Vec<crate::scenario::PatchSpec>,
    ripples: Vec<crate::scenario::RippleSpec>,
    mound: Option<Mound>,
    objects: Vec<Object>,
    pits: Vec<Pit>,
    spoil: Vec<Spoil>,
    sheets: Vec<Sheet>,
    /// Epoch name.
    pub epoch: String,
}

impl TerrainModel {
    /// The seafloor of epoch `epoch_index` (changes of epochs 0..=index are applied).
    pub fn new(scenario: &Scenario, epoch_index: usize) -> Self {
        let site = &scenario.site;
        let mut objects: Vec<Object> = scenario.cannons.iter().map(features::cannon).collect();
        objects.extend(scenario.anchors.iter().map(features::anchor));
        if let Some(b) = &scenario.ballast {
            objects.extend(features::ballast(
                b,
                scenario.wreck.as_ref(),
                site.terrain_seed,
            ));
        }
        let mut pits = Vec::new();
        let mut spoil = Vec::new();
        let mut sheets = Vec::new();
        let upto = epoch_index.min(scenario.epochs.len().saturating_sub(1));
        for e in scenario.epochs.iter().take(upto + 1) {
            objects.retain(|o| !e.removed.contains(&o.id));
            pits.extend(e.pits.iter().map(Pit::new));
            spoil.extend(e.spoil.iter().map(Spoil::new));
            sheets.extend(e.scour.iter().map(|t| Sheet::new(t, false)));
            sheets.extend(e.deposit.iter().map(|t| Sheet::new(t, true)));
        }
        TerrainModel {
            depth0: site.depth_m,
            slope: site.slope,
            texture: FractalTexture::new(&site.texture, site.terrain_seed),
            low_texture: site.low_texture.clone(),
            ripples: site.ripples.clone(),
            mound: scenario.wreck.as_ref().map(Mound::new),
            objects,
            pits,
            spoil,
            sheets,
            epoch: scenario
                .epochs
                .get(upto)
                .map(|e| e.name.clone())
                .unwrap_or_default(),
        }
    }

    /// Ids of the objects present in this epoch.
    pub fn object_ids(&self) -> Vec<String> {
        self.objects.iter().map(|o| o.id.clone()).collect()
    }

    /// The regional plane d₀ + s·(n, e) (no texture, no features).
    pub fn regional_depth(&self, north_m: f64, east_m: f64) -> f64 {
        self.depth0 + self.slope[0] * north_m + self.slope[1] * east_m
    }

    fn base_depth(&self, n: f64, e: f64) -> f64 {
        let mut f = 1.0;
        for p in &self.low_texture {
            let r = ((n - p.north_m).powi(2) + (e - p.east_m).powi(2)).sqrt();
            let inner = 0.7 * p.radius_m;
            let w = if r <= inner {
                1.0
            } else if r >= p.radius_m {
                0.0
            } else {
                let x = (p.radius_m - r) / (p.radius_m - inner);
                x * x * (3.0 - 2.0 * x)
            };
            f *= 1.0 - (1.0 - p.factor) * w;
        }
        let mut h = f * self.texture.height(n, e);
        for r in &self.ripples {
            let d = ((n - r.north_m).powi(2) + (e - r.east_m).powi(2)).sqrt();
            if d < r.radius_m {
                let a = r.crest_heading_deg.to_radians();
                // Distance across the crests.
                let x = -(n - r.north_m) * a.sin() + (e - r.east_m) * a.cos();
                let fade = (std::f64::consts::PI * d / (2.0 * r.radius_m))
                    .cos()
                    .powi(2);
                h += r.amplitude_m * fade * (std::f64::consts::TAU * x / r.wavelength_m).sin();
            }
        }
        self.regional_depth(n, e) - h
    }

    /// Depth (positive down) of the analytic seafloor at (north, east), m.
    pub fn depth_at(&self, north_m: f64, east_m: f64) -> f64 {
        let (n, e) = (north_m, east_m);
        let mut d = self.base_depth(n, e);
        if let Some(m) = &self.mound {
            d -= m.height(n, e);
        }
        let mut top: f64 = 0.0;
        for o in &self.objects {
            for s in &o.shapes {
                top = top.max(s.height(n, e));
            }
        }
        d -= top;
        for p in &self.pits {
            d += p.deepening(n, e);
        }
        for s in &self.spoil {
            d -= s.height(n, e);
        }
        for s in &self.sheets {
            d -= s.height(n, e);
        }
        d
    }

    /// Raster of [`TerrainModel::depth_at`] at the cell centres of `spec` (row 0 south).
    pub fn rasterize(&self, spec: GridSpec) -> Terrain {
        let mut data = self.base_raster(spec);
        // Features touch small boxes: visit only their cells.
        if let Some(m) = &self.mound {
            for_cells_in(spec, m.bbox(), |i, n, e| data[i] -= m.height(n, e));
        }
        let mut top = vec![0.0f64; spec.len()];
        for o in &self.objects {
            for s in &o.shapes {
                for_cells_in(spec, s.bbox(), |i, n, e| {
                    let t = &mut top[i];
                    *t = t.max(s.height(n, e));
                });
            }
        }
        for (d, t) in data.iter_mut().zip(&top) {
            *d -= t;
        }
        for p in &self.pits {
            for_cells_in(spec, p.bbox(), |i, n, e| data[i] += p.deepening(n, e));
        }
        let raised = self.spoil.iter().map(|s| (s.bbox(), s.height_fn()));
        let sheets = self.sheets.iter().map(|s| (s.bbox(), s.height_fn()));
        for (bbox, height) in raised.chain(sheets) {
            for_cells_in(spec, bbox, |i, n, e| data[i] -= height(n, e));
        }
        Terrain {
            grid: Grid { spec, data },
        }
    }

    /// The base depth (plane, texture, patches, ripples) at every cell centre, rows in parallel.
    fn base_raster(&self, spec: GridSpec) -> Vec<f64> {
        let mut data = vec![0.0f64; spec.len()];
        data.par_chunks_mut(spec.cols.max(1))
            .enumerate()
            .for_each(|(r, row)| {
                for (c, v) in row.iter_mut().enumerate() {
                    let (n, e) = spec.center(r, c);
                    *v = self.base_depth(n, e);
                }
            });
        data
    }
}

/// Rows `r0..=r1` and columns `c0..=c1` of the cells of `spec` whose centres lie in the box
/// `b = [north_min, east_min, north_max, east_max]`; `None` when there are none.
fn cell_range(spec: GridSpec, b: [f64; 4]) -> Option<(usize, usize, usize, usize)> {
    let r0 = ((b[0] - spec.north0_m) / spec.cell_m - 0.5).ceil().max(0.0);
    let r1 = ((b[2] - spec.north0_m) / spec.cell_m - 0.5).floor();
    let c0 = ((b[1] - spec.east0_m) / spec.cell_m - 0.5).ceil().max(0.0);
    let c1 = ((b[3] - spec.east0_m) / spec.cell_m - 0.5).floor();
    if r1 < r0 || c1 < c0 || spec.rows == 0 || spec.cols == 0 {
        return None;
    }
    let r1 = (r1 as usize).min(spec.rows - 1);
    let c1 = (c1 as usize).min(spec.cols - 1);
    let (r0, c0) = (r0 as usize, c0 as usize);
    if r0 > r1 || c0 > c1 {
        return None;
    }
    Some((r0, r1, c0, c1))
}

/// Call `f(index, north, east)` for every cell of [`cell_range`] (row by row, south first).
fn for_cells_in(spec: GridSpec, b: [f64; 4], mut f: impl FnMut(usize, f64, f64)) {
    if let Some((r0, r1, c0, c1)) = cell_range(spec, b) {
        for r in r0..=r1 {
            for c in c0..=c1 {
                let (n, e) = spec.center(r, c);
                f(r * spec.cols + c, n, e);
            }
        }
    }
}

/// A rasterised seafloor: depth at cell centres, bilinear in between.
#[derive(Debug, Clone, PartialEq)]
pub struct Terrain {
    /// Depth (positive down) at cell centres, m.
    pub grid: Grid<f64>,
}

impl Terrain {
    /// Bilinear depth at (north, east); NaN outside the centre-to-centre area.
    #[inline]
    pub fn depth(&self, north_m: f64, east_m: f64) -> f64 {
        let s = &self.grid.spec;
        let fr = (north_m - s.north0_m) / s.cell_m - 0.5;
        let fc = (east_m - s.east0_m) / s.cell_m - 0.5;
        if !(fr >= 0.0 && fc >= 0.0) {
            return f64::NAN;
        }
        let (r0, c0) = (fr as usize, fc as usize);
        if r0 + 1 >= s.rows || c0 + 1 >= s.cols {
            return f64::NAN;
        }
        let (dr, dc) = (fr - r0 as f64, fc - c0 as f64);
        let i = r0 * s.cols + c0;
        let d = &self.grid.data;
        match (
            d.get(i),
            d.get(i + 1),
            d.get(i + s.cols),
            d.get(i + s.cols + 1),
        ) {
            (Some(&a), Some(&b), Some(&c), Some(&e)) => {
                let top = a + dc * (b - a);
                let bot = c + dc * (e - c);
                top + dr * (bot - top)
            }
            _ => f64::NAN,
        }
    }

    /// Unit normal pointing up (toward −z) in NED, from central differences over one cell.
    pub fn normal(&self, north_m: f64, east_m: f64) -> Option<[f64; 3]> {
        let h = 0.5 * self.grid.spec.cell_m;
        let dn = (self.depth(north_m + h, east_m) - self.depth(north_m - h, east_m)) / (2.0 * h);
        let de = (self.depth(north_m, east_m + h) - self.depth(north_m, east_m - h)) / (2.0 * h);
        if !(dn.is_finite() && de.is_finite()) {
            return None;
        }
        // Surface z = d(n, e): gradient of z − d is (−dn, −de, 1); the upward normal is its negative.
        let v = [dn, de, -1.0];
        let l = (v[0] * v[0] + v[1] * v[1] + 1.0).sqrt();
        Some([v[0] / l, v[1] / l, v[2] / l])
    }

    /// Distance along the unit ray `dir` (NED) from `origin` to the seafloor, if hit within
    /// `max_range_m` inside the raster.
    pub fn raycast(&self, origin: [f64; 3], dir: [f64; 3], max_range_m: f64) -> Option<f64> {
        let g = |t: f64| {
            self.depth(origin[0] + t * dir[0], origin[1] + t * dir[1]) - (origin[2] + t * dir[2])
        };
        let horiz = (dir[0] * dir[0] + dir[1] * dir[1]).sqrt();
        let denom = dir[2].max(0.0) + SLOPE_BOUND * horiz;
        if !(denom > 0.0) {
            return None;
        }
        let min_step = 0.25 * self.grid.spec.cell_m;
        let mut t0 = 0.0;
        let mut g0 = g(0.0);
        if !(g0 > 0.0) {
            return None;
        }
        loop {
            let step = (0.9 * g0 / denom).max(min_step);
            let t1 = (t0 + step).min(max_range_m);
            let g1 = g(t1);
            if g1.is_nan() {
                return None;
            }
            if g1 <= 0.0 {
                return Some(refine(&g, t0, g0, t1, g1));
            }
            if t1 >= max_range_m {
                return None;
            }
            t0 = t1;
            g0 = g1;
        }
    }
}

/// Illinois regula falsi on a bracket with g(a) > 0 ≥ g(b).
fn refine(g: &impl Fn(f64) -> f64, mut a: f64, mut ga: f64, mut b: f64, mut gb: f64) -> f64 {
    let mut side = 0i8;
    for _ in 0..60 {
        let denom = ga - gb;
        let m = if denom.abs() > 0.0 {
            b - gb * (b - a) / (gb - ga)
        } else {
            0.5 * (a + b)
        };
        let m = if m > a && m < b { m } else { 0.5 * (a + b) };
        let gm = g(m);
        if !gm.is_finite() || gm.abs() < 1e-7 || (b - a) < 1e-7 {
            return m;
        }
        if gm > 0.0 {
            a = m;
            ga = gm;
            if side == 1 {
                gb *= 0.5;
            }
            side = 1;
        } else {
            b = m;
            gb = gm;
            if side == -1 {
                ga *= 0.5;
            }
            side = -1;
        }
    }
    0.5 * (a + b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::Scenario;

    #[test]
    fn cell_range_holds_the_cells_whose_centres_are_in_the_box() {
        // 10 × 10 cells of 1 m from (0, 0): centres at 0.5, 1.5, ...
        let spec = GridSpec {
            north0_m: 0.0,
            east0_m: 0.0,
            cell_m: 1.0,
            rows: 10,
            cols: 10,
        };
        assert_eq!(cell_range(spec, [1.5, 2.0, 3.5, 2.9]), Some((1, 3, 2, 2)));
        // Clipped to the raster.
        assert_eq!(cell_range(spec, [-5.0, 8.2, 3.0, 50.0]), Some((0, 2, 8, 9)));
        // Between two centres, or off the raster: none.
        assert_eq!(cell_range(spec, [1.6, 1.6, 2.4, 2.4]), None);
        assert_eq!(cell_range(spec, [20.0, 20.0, 30.0, 30.0]), None);
        let mut seen = Vec::new();
        for_cells_in(spec, [1.5, 2.0, 2.5, 3.5], |i, n, e| seen.push((i, n, e)));
        assert_eq!(
            seen,
            vec![
                (12, 1.5, 2.5),
                (13, 1.5, 3.5),
                (22, 2.5, 2.5),
                (23, 2.5, 3.5)
            ]
        );
    }

    fn plane(spec: GridSpec, d0: f64, sn: f64, se: f64) -> Terrain {
        let mut data = vec![0.0; spec.len()];
        for r in 0..spec.rows {
            for c in 0..spec.cols {
                let (n, e) = spec.center(r, c);
                data[r * spec.cols + c] = d0 + sn * n + se * e;
            }
        }
        Terrain {
            grid: Grid { spec, data },
        }
    }

    fn spec() -> GridSpec {
        GridSpec {
            north0_m: -20.0,
            east0_m: -20.0,
            cell_m: 0.05,
            rows: 800,
            cols: 800,
        }
    }

    #[test]
    fn raycast_hits_a_sloped_plane_analytically() {
        // Plane z = d0 + a n + b e; ray o + t u: t = (d0 + a o_n + b o_e − o_z) / (u_z − a u_n − b u_e).
        let (d0, a, b) = (1300.0, 0.05, -0.1);
        let t = plane(spec(), d0, a, b);
        let o = [1.0, -2.0, 1296.0];
        for k in 0..=60 {
            // From nadir to 80° off nadir (grazing on the rising side).
            let ang = (k as f64 * (80.0 / 60.0)).to_radians();
            for sgn in [-1.0, 1.0] {
                let u = [0.3 * ang.sin() * sgn, 0.954 * ang.sin() * sgn, ang.cos()];
                let l = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
                let u = [u[0] / l, u[1] / l, u[2] / l];
                let den = u[2] - a * u[0] - b * u[1];
                let exact = (d0 + a * o[0] + b * o[1] - o[2]) / den;
                let got = t.raycast(o, u, 30.0);
                let hit = [o[0] + exact * u[0], o[1] + exact * u[1]];
                let inside = hit[0].abs() < 19.9 && hit[1].abs() < 19.9;
                if den > 0.0 && exact < 29.0 && exact > 0.0 && inside {
                    let got = got.unwrap_or_else(|| panic!("miss at {ang} {sgn}"));
                    assert!((got - exact).abs() < 1e-5, "{ang}: {got} vs {exact}");
                } else {
                    assert!(got.is_none() || exact > 29.0 || !inside);
                }
            }
        }
        // Starting below the seafloor or pointing up: no hit.
        assert!(
            t.raycast([0.0, 0.0, 1301.0], [0.0, 0.0, 1.0], 10.0)
                .is_none()
        );
        assert!(t.raycast(o, [0.0, 0.0, -1.0], 10.0).is_none());
    }

    #[test]
    fn normal_of_plane() {
        let t = plane(spec(), 100.0, 0.1, 0.0);
        let nrm = t.normal(0.0, 0.0).unwrap();
        let l = (1.0f64 + 0.01).sqrt();
        assert!(
            (nrm[0] - 0.1 / l).abs() < 1e-9
                && nrm[1].abs() < 1e-9
                && (nrm[2] + 1.0 / l).abs() < 1e-9
        );
    }

    #[test]
    fn raster_equals_analytic_at_centres_and_epochs_differ_by_the_excavation() {
        let s = Scenario::builtin("demo").unwrap();
        let pre = TerrainModel::new(&s, 0);
        let post = TerrainModel::new(&s, 1);
        let spec = GridSpec::covering(-6.0, -6.0, 6.0, 6.0, 0.05);
        let rp = pre.rasterize(spec);
        let rq = post.rasterize(spec);
        for (r, c) in [(0, 0), (17, 100), (120, 33), (200, 200), (239, 239)] {
            let (n, e) = spec.center(r, c);
            assert!((rp.grid.data[r * spec.cols + c] - pre.depth_at(n, e)).abs() < 1e-9);
            assert!((rq.grid.data[r * spec.cols + c] - post.depth_at(n, e)).abs() < 1e-9);
        }
        // Inside the first pit the post seafloor is deeper by the pit depth (0.25 m).
        let pit = &s.epochs[1].pits[0];
        let dd = post.depth_at(pit.north_m, pit.east_m) - pre.depth_at(pit.north_m, pit.east_m);
        assert!((dd - pit.depth_m).abs() < 1e-9, "{dd}");
        // The recovered cannon is gone: seafloor drops at its centre.
        let c2 = s.cannons.iter().find(|c| c.id == "cannon-2").unwrap();
        assert!(post.depth_at(c2.north_m, c2.east_m) - pre.depth_at(c2.north_m, c2.east_m) > 0.2);
        // The hull rises ~0.8 m above the regional plane.
        let rise = pre.regional_depth(0.0, 0.0) - pre.depth_at(0.0, 0.0);
        assert!(rise > 0.6 && rise < 1.5, "{rise}");
        // Away from the wreck the difference is zero.
        assert_eq!(pre.depth_at(-15.0, 15.0), post.depth_at(-15.0, 15.0));
    }
}
