//! Synthetic seafloor for the validation experiment: seeded height fields of four terrain
//! types and noisy multibeam-like samplings of them.
//!
//! * **texture**: a sum of sinusoids with a power-law spectrum like the simulator's fractal
//!   texture — octaves of wavelength λ = 8 m · 2⁻ᵏ down to 0.125 m, six waves each (random
//!   direction, wavelength λ·U(0.75, 1.5), random phase), amplitude ∝ λ^0.8, scaled to an RMS;
//! * **sediment**: texture of 3 mm RMS (the simulator's low-texture patches: 0.1 × 3 cm);
//! * **ripples**: a 2 cm sinusoid of 0.6 m wavelength (the simulator's `[[site.ripples]]`
//!   defaults) with random crest heading, on sediment texture;
//! * **textured**: texture of 3 cm RMS (the simulator's default);
//! * **wreck**: textured seabed with 8 rectangular blocks (0.2–1.0 m sides, 0.1–0.3 m high,
//!   random orientation, edges rounded over ±10 cm) in the 4 m window: a block field like the
//!   ballast, cannons and frames of the simulated wreck.
//!
//! Heights are z down (a block or crest is a *smaller* z).

use crate::MatchabilityError;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use seachange_core::geodesy::LocalFrame;
use seachange_core::grid::GridSpec;
use seachange_grid::{Band, ProjectedFrame, write_geotiff};
use std::f64::consts::PI;
use std::path::Path;

/// The terrain types of the experiment, from least to most matchable.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum TerrainKind {
    /// Featureless sediment.
    Sediment,
    /// Sand ripples.
    Ripples,
    /// Textured seabed.
    Textured,
    /// A wreck-like block field.
    Wreck,
}

/// Every kind, in the expected order of decreasing weak σ.
pub const TERRAIN_KINDS: [TerrainKind; 4] = [
    TerrainKind::Sediment,
    TerrainKind::Ripples,
    TerrainKind::Textured,
    TerrainKind::Wreck,
];

impl TerrainKind {
    /// Name in tables.
    pub fn name(&self) -> &'static str {
        match self {
            TerrainKind::Sediment => "sediment",
            TerrainKind::Ripples => "ripples",
            TerrainKind::Textured => "textured",
            TerrainKind::Wreck => "wreck",
        }
    }
}

/// Ripple crest-to-crest wavelength, m.
pub const RIPPLE_WAVELENGTH_M: f64 = 0.6;

#[derive(Debug, Clone, Copy)]
struct Wave {
    k: [f64; 2],
    phase: f64,
    amplitude_m: f64,
}

#[derive(Debug, Clone, Copy)]
struct Block {
    centre: [f64; 2],
    half: [f64; 2],
    cos: f64,
    sin: f64,
    height_m: f64,
}

/// A seeded synthetic seafloor.
#[derive(Debug, Clone)]
pub struct Terrain {
    /// Its type.
    pub kind: TerrainKind,
    waves: Vec<Wave>,
    blocks: Vec<Block>,
}

fn texture(rng: &mut ChaCha8Rng, rms_m: f64) -> Vec<Wave> {
    let mut waves = Vec::new();
    let mut lambda = 8.0;
    while lambda >= 0.125 {
        for _ in 0..6 {
            let dir = rng.r#gen::<f64>() * PI;
            let l = lambda * (0.75 + 0.75 * rng.r#gen::<f64>());
            let k = 2.0 * PI / l;
            waves.push(Wave {
                k: [k * dir.cos(), k * dir.sin()],
                phase: rng.r#gen::<f64>() * 2.0 * PI,
                amplitude_m: lambda.powf(0.8),
            });
        }
        lambda /= 2.0;
    }
    let power: f64 = waves.iter().map(|w| 0.5 * w.amplitude_m.powi(2)).sum();
    let s = rms_m / power.sqrt();
    for w in &mut waves {
        w.amplitude_m *= s;
    }
    waves
}

fn blocks(rng: &mut ChaCha8Rng, count: usize, half_extent_m: f64) -> Vec<Block> {
    (0..count)
        .map(|_| {
            let a = rng.r#gen::<f64>() * PI;
            Block {
                centre: [
                    (2.0 * rng.r#gen::<f64>() - 1.0) * half_extent_m,
                    (2.0 * rng.r#gen::<f64>() - 1.0) * half_extent_m,
                ],
                half: [
                    0.1 + 0.4 * rng.r#gen::<f64>(),
                    0.1 + 0.4 * rng.r#gen::<f64>(),
                ],
                cos: a.cos(),
                sin: a.sin(),
                height_m: 0.1 + 0.2 * rng.r#gen::<f64>(),
            }
        })
        .collect()
}

/// Smooth step from 0 (outside) to 1 (inside) across an edge of width 2·e at signed distance
/// `d` (negative inside).
fn edge(d: f64, e: f64) -> f64 {
    let t = (0.5 - 0.5 * d / e).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

impl Terrain {
    /// A terrain of `kind` from `seed`.
    pub fn new(kind: TerrainKind, seed: u64) -> Terrain {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (rms, n_blocks) = match kind {
            TerrainKind::Sediment | TerrainKind::Ripples => (0.003, 0),
            TerrainKind::Textured => (0.03, 0),
            TerrainKind::Wreck => (0.03, 8),
        };
        let mut waves = texture(&mut rng, rms);
        if kind == TerrainKind::Ripples {
            let dir = rng.r#gen::<f64>() * PI;
            let k = 2.0 * PI / RIPPLE_WAVELENGTH_M;
            waves.push(Wave {
                k: [k * dir.cos(), k * dir.sin()],
                phase: rng.r#gen::<f64>() * 2.0 * PI,
                amplitude_m: 0.02,
            });
        }
        let blocks = blocks(&mut rng, n_blocks, 2.0);
        Terrain {
            kind,
            waves,
            blocks,
        }
    }

    /// Height (down, about 20 m) at (x north, y east).
    pub fn height_m(&self, x: f64, y: f64) -> f64 {
        let mut z = 20.0;
        for w in &self.waves {
            z += w.amplitude_m * (w.k[0] * x + w.k[1] * y + w.phase).sin();
        }
        let mut top = 0.0f64;
        for b in &self.blocks {
            let (dx, dy) = (x - b.centre[0], y - b.centre[1]);
            let u = (b.cos * dx + b.sin * dy).abs() - b.half[0];
            let v = (-b.sin * dx + b.cos * dy).abs() - b.half[1];
            top = top.max(b.height_m * edge(u.max(v), 0.1));
        }
        z - top
    }

    /// A 5 cm raster of the heights over a `side_m` square whose south-west corner is at
    /// `origin` (the terrain's origin at the corner), row 0 south; the first `empty_cols`
    /// columns are NaN.
    pub fn raster(&self, origin: [f64; 2], side_m: f64, empty_cols: usize) -> (GridSpec, Vec<f32>) {
        let n = (side_m / 0.05).round() as usize;
        let spec = GridSpec {
            north0_m: origin[0],
            east0_m: origin[1],
            cell_m: 0.05,
            rows: n,
            cols: n,
        };
        let heights = (0..spec.len())
            .map(|i| {
                let (r, c) = (i / n, i % n);
                let (x, y) = spec.center(r, c);
                if c < empty_cols {
                    f32::NAN
                } else {
                    self.height_m(x - origin[0], y - origin[1]) as f32
                }
            })
            .collect();
        (spec, heights)
    }

    /// Points `[x, y, z]` of a survey of the square `[−half_m, half_m]²`: a lattice of
    /// `spacing_m` jittered within each lattice cell, heights with Gaussian noise of
    /// `sigma_m`, returned in a frame shifted by `frame_offset_m` (`p_frame = p − offset`).
    pub fn survey(
        &self,
        half_m: f64,
        spacing_m: f64,
        sigma_m: f64,
        frame_offset_m: [f64; 2],
        seed: u64,
    ) -> Vec<[f32; 3]> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let noise = Normal::new(0.0, sigma_m.max(0.0)).ok();
        let n = (2.0 * half_m / spacing_m).round() as usize;
        let mut v = Vec::with_capacity(n * n);
        for i in 0..n {
            for j in 0..n {
                let x = -half_m + (i as f64 + rng.r#gen::<f64>()) * spacing_m;
                let y = -half_m + (j as f64 + rng.r#gen::<f64>()) * spacing_m;
                let e = noise.map_or(0.0, |d| d.sample(&mut rng));
                let z = self.height_m(x, y) + e;
                v.push([
                    (x - frame_offset_m[0]) as f32,
                    (y - frame_offset_m[1]) as f32,
                    (z - 20.0) as f32,
                ]);
            }
        }
        v
    }
}

/// The projected frame of the examples: EPSG:32615 at the simulator's tiny site.
pub fn example_frame() -> Result<ProjectedFrame, MatchabilityError> {
    let local = LocalFrame::new(27.52, -93.47);
    Ok(ProjectedFrame::fit(
        &local,
        "EPSG:32615",
        [0.0, 0.0, 1.0, 1.0],
    )?)
}

/// Write a synthetic bathymetry GeoTIFF (band 1 elevation = −height, 5 cm cells) of a
/// `side_m` square of `kind` at (452 000 E, 3 044 000 N) in EPSG:32615, for demos and tests.
pub fn write_example_geotiff(
    path: &Path,
    kind: TerrainKind,
    seed: u64,
    side_m: f64,
) -> Result<GridSpec, MatchabilityError> {
    let (spec, heights) = Terrain::new(kind, seed).raster([3_044_000.0, 452_000.0], side_m, 0);
    let elevation: Vec<f32> = heights.iter().map(|h| -h).collect();
    let band = Band {
        description: "elevation_m",
        unit: "m",
        data: &elevation,
    };
    write_geotiff(path, &spec, &example_frame()?, &[band])?;
    Ok(spec)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rms(t: &Terrain) -> f64 {
        let mut s = 0.0;
        let n = 100;
        for i in 0..n {
            for j in 0..n {
                let z = t.height_m(i as f64 * 0.37, j as f64 * 0.41) - 20.0;
                s += z * z;
            }
        }
        (s / (n * n) as f64).sqrt()
    }

    #[test]
    fn kinds_have_their_roughness_and_are_seeded() {
        let sed = rms(&Terrain::new(TerrainKind::Sediment, 1));
        let tex = rms(&Terrain::new(TerrainKind::Textured, 1));
        assert!(sed > 0.0015 && sed < 0.006, "{sed}");
        assert!(tex > 0.015 && tex < 0.06, "{tex}");
        let a = Terrain::new(TerrainKind::Wreck, 3).height_m(0.1, 0.2);
        assert_eq!(a, Terrain::new(TerrainKind::Wreck, 3).height_m(0.1, 0.2));
        let pts = Terrain::new(TerrainKind::Ripples, 2).survey(1.0, 0.05, 0.01, [0.5, 0.0], 9);
        assert_eq!(pts.len(), 1600);
        assert!(pts.iter().all(|p| p[0] >= -1.5 && p[0] <= 0.5));
        // Blocks stand above the seabed (smaller z, down).
        let w = Terrain::new(TerrainKind::Wreck, 4);
        let b = w.blocks[0];
        let top = w.height_m(b.centre[0], b.centre[1]);
        let w0 = Terrain {
            blocks: Vec::new(),
            ..w.clone()
        };
        assert!(top < w0.height_m(b.centre[0], b.centre[1]) - 0.05);
    }
}
