//! Autoregistration Fisher information: how sharply the registration cost of a window against
//! itself rises when it is moved, at zero offset, under the registration's own cost and noise
//! model (see the crate docs for the formulas).

use crate::gradients::CellSample;
use crate::lattice::Lattice;
use crate::noise::NoiseModel;
use crate::principal::principal;
use nalgebra::{Matrix2, Matrix4, Vector4};
use seachange_slam::registration::{RegistrationParams, Spectrum, horizontal_information};

/// The horizontal information of a window and what it predicts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Information {
    /// Horizontal information `[north, east]` (z and yaw marginalised, directions the
    /// registration's spectrum test would not observe removed), 1/m². A direction is *observed*
    /// when its eigenvalue also exceeds `1/max_sigma_m²` and the terrain holds the estimate
    /// against the lattice lock ([`Lattice::holds`]).
    pub horizontal_per_m2: Matrix2<f64>,
    /// The same before the observability test (the bare Cramér–Rao information), 1/m².
    pub raw_horizontal_per_m2: Matrix2<f64>,
    /// Smaller eigenvalue of `horizontal_per_m2`, 1/m².
    pub weak_per_m2: f64,
    /// Larger eigenvalue, 1/m².
    pub strong_per_m2: f64,
    /// Axis of the weak direction, degrees clockwise from north in [0, 180); NaN when no
    /// direction is observed (every direction is weak).
    pub weak_direction_deg: f64,
    /// Predicted registration 1-σ along the weak axis, `√(1/λ_w + σ²_lattice,w)` (the cap
    /// when unobserved), m.
    pub sigma_weak_m: f64,
    /// Predicted 1-σ along the strong axis (the cap when unobserved), m.
    pub sigma_strong_m: f64,
    /// The lattice-phase part of `sigma_weak_m` ([`crate::lattice`]; 0 when unobserved), m.
    pub lattice_weak_m: f64,
    /// The lattice-phase part of `sigma_strong_m`, m.
    pub lattice_strong_m: f64,
    /// Horizontal directions observed (0, 1 or 2).
    pub observed_directions: usize,
    /// Cells that entered the sum.
    pub cells: usize,
}

/// Jacobian of the residual `r = z + t_z − h(R p + t)` at point (x, y) with gradient `g`, at
/// zero offset, in `[x, y, z, yaw]` (yaw about the window centre; zero unless `yaw`).
fn jacobian(x: f64, y: f64, g: [f64; 2], yaw: bool) -> Vector4<f64> {
    let jy = if yaw { -(g[0] * (-y) + g[1] * x) } else { 0.0 };
    Vector4::new(-g[0], -g[1], 1.0, jy)
}

/// RMS distance of the cells from the window centre, at least 1 m: the registration's scale
/// of yaw in its eigen-decomposition.
fn yaw_scale_m(samples: &[CellSample]) -> f64 {
    let s: f64 = samples.iter().map(|c| c.x_m * c.x_m + c.y_m * c.y_m).sum();
    (s / samples.len().max(1) as f64).sqrt().max(1.0)
}

/// The window's information `Λ = η Σ ½(J_0 J_1ᵀ + J_1 J_0ᵀ) / σ_r²` at zero offset, from the
/// gradients of its two independent halves (so that the window's own gradient noise does not
/// pose as information, as in the registration's cross-gradient normal matrix), its flat-floor noise
/// `√n · v_g · η/σ_r²` per horizontal axis, truncated as the registration truncates a link's
/// information (without `min_sigma_m`'s floor for unmodelled errors), then marginalised to the
/// horizontal. A direction is observed when it also holds against the lattice lock
/// (`A_u > min_lock_ratio·L`, [`Lattice::holds`]); `cap_sigma_m` is reported for unobserved
/// directions.
pub fn autoregistration_information(
    samples: &[CellSample],
    cell_m: f64,
    noise: &NoiseModel,
    p: &RegistrationParams,
    cap_sigma_m: f64,
    min_lock_ratio: f64,
) -> Information {
    let mut h = Matrix4::zeros();
    let mut n = 0usize;
    for (s, [ga, gb]) in samples.iter().filter_map(|s| Some((s, s.halves?))) {
        let ja = jacobian(s.x_m, s.y_m, ga, p.estimate_yaw);
        let jb = jacobian(s.x_m, s.y_m, gb, p.estimate_yaw);
        h += (ja * jb.transpose() + jb * ja.transpose()) * 0.5;
        n += 1;
    }
    let var = noise.residual_variance_m2(0);
    let scale = if var > 0.0 {
        noise.effective_sample_factor() / var
    } else {
        0.0
    };
    let raw = h * scale;
    let fl = (n as f64).sqrt() * noise.gradient_noise_variance(cell_m) * scale;
    let floor = Matrix4::from_diagonal(&Vector4::new(fl, fl, 0.0, fl));
    let spectrum = Spectrum::new(
        &raw,
        yaw_scale_m(samples),
        p.max_sigma_m,
        p.relative_eigen_floor,
        f64::INFINITY,
        Some((&floor, p.min_signal_to_noise)),
    );
    let observed = horizontal_information(&spectrum.information());
    let lattice = Lattice::new(
        n,
        cell_m,
        noise.cell_sigma_m(),
        noise.residual_sigma_m,
        noise.effective_sample_factor(),
    );
    summarise(
        observed,
        horizontal_information(&raw),
        p.max_sigma_m,
        cap_sigma_m,
        n,
        &lattice,
        min_lock_ratio,
    )
}

fn summarise(
    observed: Matrix2<f64>,
    raw: Matrix2<f64>,
    max_sigma_m: f64,
    cap_sigma_m: f64,
    cells: usize,
    lattice: &Lattice,
    min_lock_ratio: f64,
) -> Information {
    let pr = principal(&observed);
    let floor = 1.0 / (max_sigma_m * max_sigma_m);
    let holds = |l: f64| l > floor && lattice.holds(l, min_lock_ratio);
    let observed_directions = [pr.weak, pr.strong].iter().filter(|&&l| holds(l)).count();
    let lattice_of = |l: f64| if holds(l) { lattice.sigma_m(l) } else { 0.0 };
    let sigma = |l: f64| {
        if holds(l) {
            (1.0 / l + lattice.sigma_m(l).powi(2))
                .sqrt()
                .min(cap_sigma_m)
        } else {
            cap_sigma_m
        }
    };
    Information {
        horizontal_per_m2: observed,
        raw_horizontal_per_m2: raw,
        weak_per_m2: pr.weak,
        strong_per_m2: pr.strong,
        weak_direction_deg: if observed_directions > 0 {
            pr.weak_direction_deg
        } else {
            f64::NAN
        },
        sigma_weak_m: sigma(pr.weak),
        sigma_strong_m: sigma(pr.strong),
        lattice_weak_m: lattice_of(pr.weak),
        lattice_strong_m: lattice_of(pr.strong),
        observed_directions,
        cells,
    }
}
