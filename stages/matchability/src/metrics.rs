//! Every metric of one window, from its cell sums.

use crate::ambiguity::{Ambiguity, ambiguity};
use crate::gradients::cell_samples;
use crate::information::{Information, autoregistration_information};
use crate::noise::NoiseModel;
use crate::normals::{NormalProjection, normal_projection};
use crate::params::MatchabilityParams;
use crate::rugosity::rugosity;
use crate::window::WindowSums;
use crate::zvariance::{detrended_variance_m2, fit_plane};
use nalgebra::Vector2;
use seachange_slam::heightfield::HeightField;
use seachange_slam::registration::{RegistrationParams, Surface};

/// What a window is scored with: the parameters, the registration they mirror and the noise.
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    /// The `[matchability]` parameters.
    pub params: MatchabilityParams,
    /// The registration parameters mirrored.
    pub registration: RegistrationParams,
    /// The residual noise model.
    pub noise: NoiseModel,
}

impl Model {
    /// The model of `params` with a residual 1-σ of `residual_sigma_m`.
    pub fn new(params: &MatchabilityParams, residual_sigma_m: f64) -> Model {
        Model {
            params: params.clone(),
            registration: params.registration(),
            noise: params.noise(residual_sigma_m),
        }
    }
}

/// The metrics of one window.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindowMetrics {
    /// Fraction of the window's cells observed.
    pub coverage: f64,
    /// Autoregistration information and the predicted 1-σ.
    pub information: Information,
    /// Detrended z-variance, m².
    pub z_variance_m2: f64,
    /// Normal projection.
    pub normals: NormalProjection,
    /// Surface area over planar area.
    pub rugosity: f64,
    /// The ambiguity test.
    pub ambiguity: Ambiguity,
}

/// Unit vectors of the observed horizontal directions of `info`.
pub fn informative_directions(info: &Information) -> Vec<Vector2<f64>> {
    let t = info.weak_direction_deg.to_radians();
    let weak = Vector2::new(t.cos(), t.sin());
    let strong = Vector2::new(-t.sin(), t.cos());
    match info.observed_directions {
        0 => Vec::new(),
        1 => vec![strong],
        _ => vec![strong, weak],
    }
}

/// The metrics of the window whose cells are `sums`; `None` when less than `min_coverage` of
/// its cells are observed or the sums are inconsistent.
pub fn evaluate_window(sums: WindowSums, model: &Model) -> Option<WindowMetrics> {
    let total = sums.all.rows * sums.all.cols;
    let cell_m = sums.all.cell_m;
    let all = HeightField::from_sums(sums.all)?;
    let coverage = all.valid_cells() as f64 / total.max(1) as f64;
    if coverage < model.params.min_coverage || all.valid_cells() < 3 {
        return None;
    }
    let [h0, h1] = sums.halves;
    let levels = model.params.levels;
    let halves = [
        Surface::from_finest(HeightField::from_sums(h0)?, levels),
        Surface::from_finest(HeightField::from_sums(h1)?, levels),
    ];
    let samples = cell_samples(&all, [halves[0].finest()?, halves[1].finest()?]);
    let information = autoregistration_information(
        &samples,
        cell_m,
        &model.noise,
        &model.registration,
        model.params.unconstrained_sigma_m,
        model.params.min_lock_ratio,
    );
    let points: Vec<[f64; 3]> = all.cell_points().iter().map(|(p, _)| *p).collect();
    let plane = fit_plane(&points)?;
    let ambiguity = ambiguity(
        [&halves[0], &halves[1]],
        &informative_directions(&information),
        &model.noise,
        &model.registration,
    );
    Some(WindowMetrics {
        coverage,
        information,
        z_variance_m2: detrended_variance_m2(&points, &plane),
        normals: normal_projection(&samples),
        rugosity: rugosity(&samples, &plane),
        ambiguity,
    })
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::window::WindowLattice;
    use std::f64::consts::PI;

    /// Sums of `f` (height, down) sampled at four points per cell (a 2 × 2 sub-lattice,
    /// halves in a checkerboard) of a window at the origin.
    pub(crate) fn sums_of(f: &dyn Fn(f64, f64) -> f64, window_m: f64, cell_m: f64) -> WindowSums {
        let lattice = WindowLattice::new(0.0, 0.0, window_m, cell_m);
        let mut sums = lattice.empty_window();
        let h = lattice.half_m();
        let n = 2 * lattice.cells;
        for r in 0..n {
            for c in 0..n {
                let x = -h + (r as f64 + 0.5) * cell_m / 2.0;
                let y = -h + (c as f64 + 0.5) * cell_m / 2.0;
                sums.add(&lattice, x, y, f(x, y), r + c);
            }
        }
        sums
    }

    pub(crate) fn model() -> Model {
        Model::new(&MatchabilityParams::default(), 0.015)
    }

    #[test]
    fn a_plane_gives_no_horizontal_information() {
        let m = model();
        let w = evaluate_window(sums_of(&|x, y| 20.0 + 0.1 * x - 0.05 * y, 4.0, 0.1), &m).unwrap();
        let i = &w.information;
        assert_eq!(i.observed_directions, 0, "{i:?}");
        assert_eq!(i.sigma_weak_m, m.params.unconstrained_sigma_m);
        assert_eq!(i.sigma_strong_m, m.params.unconstrained_sigma_m);
        assert!(i.weak_direction_deg.is_nan());
        // Even the raw information vanishes once z is marginalised.
        assert!(i.raw_horizontal_per_m2.norm() < 1e-6, "{i:?}");
        assert!(!w.ambiguity.ambiguous);
        assert!(w.z_variance_m2 < 1e-20 && (w.rugosity - 1.0).abs() < 1e-12);
        assert!(w.normals.axes.strong < 1e-20);
    }

    #[test]
    fn a_sinusoid_constrains_only_across_its_crests_and_is_ambiguous_at_its_wavelength() {
        let m = model();
        let wavelength_m = 0.8;
        // Height varies with x (north): crests run east.
        let f = |x: f64, _y: f64| 20.0 + 0.02 * (2.0 * PI * x / wavelength_m).sin();
        let w = evaluate_window(sums_of(&f, 4.0, 0.1), &m).unwrap();
        let i = &w.information;
        assert_eq!(i.observed_directions, 1, "{i:?}");
        assert!((i.weak_direction_deg - 90.0).abs() < 1e-6, "{i:?}");
        assert_eq!(i.sigma_weak_m, m.params.unconstrained_sigma_m);
        // Cramér–Rao part below 5 mm; the lattice term (1.5 cm residual σ) adds ≈ 1.8 cm.
        assert!(1.0 / i.strong_per_m2.sqrt() < 0.005, "{i:?}");
        assert!(i.sigma_strong_m > i.lattice_strong_m && i.sigma_strong_m < 0.025);
        assert!(i.horizontal_per_m2[(1, 1)].abs() < 1e-9 * i.horizontal_per_m2[(0, 0)]);
        // The second minimum lies a whole number of wavelengths across the crests.
        assert!(w.ambiguity.ambiguous, "{:?}", w.ambiguity);
        let k = w.ambiguity.second_offset_m[0].abs() / wavelength_m;
        assert!(
            k.round() >= 1.0 && (k - k.round()).abs() < 0.13,
            "{:?}",
            w.ambiguity
        );
        // The finest-level search alone finds the next crest.
        let fine_only = Model::new(
            &MatchabilityParams {
                search_radius_m: 0.0,
                ..m.params.clone()
            },
            0.015,
        );
        let a = evaluate_window(sums_of(&f, 4.0, 0.1), &fine_only)
            .unwrap()
            .ambiguity;
        assert!(a.ambiguous, "{a:?}");
        assert!(
            (a.second_offset_m[0].abs() - wavelength_m).abs() < 0.1 + 1e-9,
            "{a:?}"
        );
        // Normals: the same picture.
        assert!(w.normals.axes.weak < 1e-12 * w.normals.axes.strong);
        assert!((w.normals.axes.weak_direction_deg - 90.0).abs() < 1e-6);
    }

    #[test]
    fn an_isotropic_bump_gives_isotropic_information() {
        let m = model();
        let f = |x: f64, y: f64| 20.0 - 0.3 * (-(x * x + y * y) / (2.0 * 0.6 * 0.6)).exp();
        let w = evaluate_window(sums_of(&f, 4.0, 0.1), &m).unwrap();
        let i = &w.information;
        assert_eq!(i.observed_directions, 2, "{i:?}");
        let ratio = i.weak_per_m2 / i.strong_per_m2;
        assert!(ratio > 0.98, "{i:?}");
        assert!((i.sigma_weak_m / i.sigma_strong_m - 1.0).abs() < 0.01);
        assert!(!w.ambiguity.ambiguous, "{:?}", w.ambiguity);
        assert!(w.rugosity > 1.0 && w.z_variance_m2 > 1e-4);
        let n = w.normals.axes;
        assert!(n.weak / n.strong > 0.98, "{n:?}");
    }

    #[test]
    fn the_cramer_rao_part_scales_with_the_residual_sigma() {
        let f = |x: f64, y: f64| 20.0 - 0.3 * (-(x * x + y * y) / (2.0 * 0.6 * 0.6)).exp();
        let p = MatchabilityParams::default();
        let a = evaluate_window(sums_of(&f, 4.0, 0.1), &Model::new(&p, 0.01)).unwrap();
        let b = evaluate_window(sums_of(&f, 4.0, 0.1), &Model::new(&p, 0.02)).unwrap();
        let r = (a.information.weak_per_m2 / b.information.weak_per_m2).sqrt();
        assert!((r - 2.0).abs() < 1e-9, "{r}");
        // The lattice term grows with the cell noise too.
        assert!(b.information.lattice_weak_m > 1.5 * a.information.lattice_weak_m);
    }

    #[test]
    fn sparse_windows_are_left_out() {
        let mut sums = sums_of(&|_, _| 20.0, 4.0, 0.1);
        for s in [&mut sums.all].into_iter().chain(sums.halves.iter_mut()) {
            for k in 0..s.count.len() / 2 {
                s.count[k] = 0;
                s.sum_z_m[k] = 0.0;
            }
        }
        assert!(evaluate_window(sums, &model()).is_none());
    }
}
