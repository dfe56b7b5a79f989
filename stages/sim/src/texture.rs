//! Fractal sediment texture: octave value noise with a power-law amplitude spectrum.
//!
//! Octave k has lattice spacing λ_k = largest · 2^-k (down to `smallest`) and amplitude
//! λ_k^H (H = Hurst exponent), so the height spectrum falls as a power law like fractional
//! Brownian surfaces. Each octave's lattice is rotated by k·137.5° and offset so lattice axes
//! do not line up. Lattice values are a hash of (seed, octave, i, j) — the field is defined
//! everywhere and is the same for any crop, so every session sees the same seafloor. Values
//! between lattice nodes use the quintic fade 6s⁵ − 15s⁴ + 10s³ (C² continuous).
//!
//! The sum is scaled so its RMS over a fixed reference window (16 × largest around the
//! origin, 256² samples) equals `rms_m`.

use crate::scenario::TextureSpec;

#[derive(Debug, Clone, Copy)]
struct Octave {
    inv_spacing: f64,
    amplitude: f64,
    cos: f64,
    sin: f64,
    offset: [f64; 2],
    seed: u64,
}

/// A seeded fractal height field, zero mean, RMS as configured.
#[derive(Debug, Clone)]
pub struct FractalTexture {
    octaves: Vec<Octave>,
    scale: f64,
}

/// SplitMix64 finaliser: a strong 64-bit mix.
pub(crate) fn mix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Uniform in [0, 1) from a hash.
pub(crate) fn unit(h: u64) -> f64 {
    (h >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

#[inline]
fn lattice(seed: u64, i: i64, j: i64) -> f64 {
    let h = mix64(
        seed ^ mix64((i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (j as u64).rotate_left(32)),
    );
    2.0 * unit(h) - 1.0
}

#[inline]
fn fade(s: f64) -> f64 {
    s * s * s * (s * (s * 6.0 - 15.0) + 10.0)
}

#[inline]
fn value_noise(seed: u64, x: f64, y: f64) -> f64 {
    let (fx, fy) = (x.floor(), y.floor());
    let (i, j) = (fx as i64, fy as i64);
    let (sx, sy) = (fade(x - fx), fade(y - fy));
    let v00 = lattice(seed, i, j);
    let v10 = lattice(seed, i + 1, j);
    let v01 = lattice(seed, i, j + 1);
    let v11 = lattice(seed, i + 1, j + 1);
    let a = v00 + sx * (v10 - v00);
    let b = v01 + sx * (v11 - v01);
    a + sy * (b - a)
}

impl FractalTexture {
    /// Build the texture for `spec` with `seed`.
    pub fn new(spec: &TextureSpec, seed: u64) -> Self {
        let mut octaves = Vec::new();
        let mut spacing = spec.largest_m;
        let mut k = 0u64;
        while spacing >= spec.smallest_m * 0.999 && k < 24 {
            let angle = (k as f64 * 137.507_764f64).to_radians();
            let h = mix64(seed.wrapping_mul(31).wrapping_add(k));
            octaves.push(Octave {
                inv_spacing: 1.0 / spacing,
                amplitude: spacing.powf(spec.hurst),
                cos: angle.cos(),
                sin: angle.sin(),
                offset: [unit(h) * 1000.0, unit(mix64(h)) * 1000.0],
                seed: mix64(h ^ 0x5EED),
            });
            spacing *= 0.5;
            k += 1;
        }
        let mut t = FractalTexture {
            octaves,
            scale: 1.0,
        };
        let w = 16.0 * spec.largest_m;
        let n = 256;
        let mut sum = 0.0;
        let mut sum2 = 0.0;
        for r in 0..n {
            for c in 0..n {
                let jitter = mix64(seed ^ ((r * n + c) as u64));
                let x = (r as f64 + unit(jitter)) / n as f64 * w - w / 2.0;
                let y = (c as f64 + unit(mix64(jitter))) / n as f64 * w - w / 2.0;
                let v = t.raw(x, y);
                sum += v;
                sum2 += v * v;
            }
        }
        let m = (n * n) as f64;
        let var = (sum2 / m - (sum / m).powi(2)).max(0.0);
        t.scale = if var > 0.0 {
            spec.rms_m / var.sqrt()
        } else {
            0.0
        };
        t
    }

    fn raw(&self, north_m: f64, east_m: f64) -> f64 {
        let mut v = 0.0;
        for o in &self.octaves {
            let x = (o.cos * north_m + o.sin * east_m) * o.inv_spacing + o.offset[0];
            let y = (-o.sin * north_m + o.cos * east_m) * o.inv_spacing + o.offset[1];
            v += o.amplitude * value_noise(o.seed, x, y);
        }
        v
    }

    /// Texture height (positive up), m.
    pub fn height(&self, north_m: f64, east_m: f64) -> f64 {
        self.scale * self.raw(north_m, east_m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rms_matches_spec_on_an_independent_window_and_is_seeded() {
        let spec = TextureSpec {
            rms_m: 0.03,
            largest_m: 4.0,
            smallest_m: 0.1,
            hurst: 0.8,
        };
        let t = FractalTexture::new(&spec, 3);
        // A window away from the normalisation window, sampled at 5 cm.
        let mut s2 = 0.0;
        let mut s = 0.0;
        let n = 400;
        for r in 0..n {
            for c in 0..n {
                let v = t.height(200.0 + r as f64 * 0.2, -150.0 + c as f64 * 0.2);
                s += v;
                s2 += v * v;
            }
        }
        let m = (n * n) as f64;
        let rms = (s2 / m - (s / m).powi(2)).sqrt();
        assert!((rms - 0.03).abs() < 0.006, "rms {rms}");
        let same = FractalTexture::new(&spec, 3);
        assert_eq!(t.height(1.23, 4.56), same.height(1.23, 4.56));
        let other = FractalTexture::new(&spec, 4);
        assert!((t.height(1.23, 4.56) - other.height(1.23, 4.56)).abs() > 1e-6);
    }

    #[test]
    fn continuous_at_cm_scale() {
        let spec = TextureSpec::default();
        let t = FractalTexture::new(&spec, 1);
        let mut worst: f64 = 0.0;
        for k in 0..2000 {
            let n = k as f64 * 0.0137;
            let d = (t.height(n + 0.001, 0.3) - t.height(n, 0.3)).abs();
            worst = worst.max(d);
        }
        // 1 mm apart: the surface slope stays physical (< 0.5 here means < 0.5 mm change).
        assert!(worst < 0.0005, "{worst}");
    }
}
