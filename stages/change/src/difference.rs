//! One method's difference of a pair: Δ, σ_Δ (with its calibration loop), significance,
//! statistics, budgets, zones and histogram.
//!
//! The calibration and the significance test depend on each other (stable ground is where no
//! change is detected): starting from the error model, the test is run, the stable cells (not
//! flagged, and not within half a coherence window of a flagged cell) give the per-slope-class
//! factors, and the test is run again; three rounds. Then the block tests (crate::multiscale)
//! run twice around the stable-ground variogram: once with the variogram of the cells the
//! per-cell test calls stable, once with that of the cells no test flagged. The significance
//! band, the statistics, the histogram and the regions budget use the union of all tests; the
//! thresholded budget the per-cell test alone.

use crate::align::Alignment;
use crate::budget::{Budget, Member, budget, by_sign};
use crate::interpolated::{InterpolatedUse, interpolated_use};
use crate::local_shift::{FitInputs, fit_local_shift};
use crate::multiscale::{Inputs, Multiscale, Settings, multiscale};
use crate::params::ChangeParams;
use crate::sigma::{ErrorModel, RelativeTerms, SLOPE_CLASSES, error_model};
use crate::significance::{Coherence, Significance, significance};
use crate::stats::{Bin, Statistics, histogram, statistics};
use crate::surfaces::PairGrid;
use crate::variogram::{Variogram, empirical, fit};
use crate::zones::Zone;
use seachange_core::grid::GridSpec;
use seachange_core::robust::median;
use seachange_merge::pair::dilate;

/// Stable cells a slope class needs for its own calibration factor.
pub const MIN_CLASS_CELLS: usize = 500;
/// Only patches this many times the minimum area count as change while calibrating: smaller
/// flagged patches are as likely the tails of an underestimated σ, and leaving them out of the
/// calibration would confirm the underestimate.
pub const CALIBRATION_AREA_FACTOR: f64 = 20.0;
/// Rounds of the calibration / significance loop.
pub const CALIBRATION_ROUNDS: usize = 3;

/// Everything computed for one method.
#[derive(Debug, Clone)]
pub struct MethodResult {
    /// The common lattice (projected CRS).
    pub spec: GridSpec,
    /// The rigid alignment applied to `to` (identity for merged).
    pub alignment: Alignment,
    /// The relative terms of the error model.
    pub relative: RelativeTerms,
    /// Δ = elevation(to) − elevation(from) after the local co-registration, m.
    pub change_m: Vec<f32>,
    /// Median |shift| of the local co-registration's blocks, m (0: off or none).
    pub local_shift_median_m: f64,
    /// σ_Δ (calibrated when asked), m.
    pub sigma_m: Vec<f32>,
    /// σ_Δ of the error model alone, m.
    pub sigma_model_m: Vec<f32>,
    /// Calibration factor per slope class (1 without calibration).
    pub calibration: [f64; SLOPE_CLASSES],
    /// Upper |∇z| of each slope class.
    pub slope_class_upper: [f32; SLOPE_CLASSES],
    /// The per-cell test: significance, probability.
    pub significance: Significance,
    /// The per-cell and block tests together, and the MDC.
    pub multiscale: Multiscale,
    /// Stable-ground statistics.
    pub statistics: Statistics,
    /// Budget over every compared cell.
    pub budget_raw: Budget,
    /// Budget over the cells significant in the per-cell test.
    pub budget_thresholded: Budget,
    /// Budget over the cells significant at any scale.
    pub budget_regions: Budget,
    /// Thresholded budget per zone.
    pub zones: Vec<(String, Budget)>,
    /// The stable-ground variogram.
    pub variogram: Variogram,
    /// Elevation-change distribution.
    pub histogram: Vec<Bin>,
    /// Compared cells resting on gap-filled elevations (`use_interpolated`; `None` when off).
    pub interpolated: Option<InterpolatedUse>,
}

impl MethodResult {
    /// Compared cells with an interpolated elevation on either side (0 when not allowed).
    pub fn interpolated_cells(&self) -> u64 {
        self.interpolated.map_or(0, |u| u.cells)
    }
}

fn stable_mask(sig: &Significance, spec: &GridSpec, window: usize) -> Vec<bool> {
    let flagged: Vec<bool> = sig.class.iter().map(|c| *c == 1.0 || *c == -1.0).collect();
    let near = dilate(&flagged, spec.rows, spec.cols, window / 2);
    sig.class
        .iter()
        .zip(&near)
        .map(|(c, n)| *c == 0.0 && !n)
        .collect()
}

fn calibrate(
    model: &ErrorModel,
    change: &[f32],
    spec: &GridSpec,
    p: &ChangeParams,
    coherence: &Coherence,
) -> ([f64; SLOPE_CLASSES], Vec<f32>) {
    let mut k = [1.0; SLOPE_CLASSES];
    let mut sigma = model.sigma_model_m.clone();
    if !p.calibrate_sigma {
        return (k, sigma);
    }
    for _ in 0..CALIBRATION_ROUNDS {
        let big = CALIBRATION_AREA_FACTOR * p.min_area_m2.max(spec.cell_m * spec.cell_m);
        let sig = significance(change, &sigma, spec, p.confidence, coherence, big);
        let stable = stable_mask(&sig, spec, p.coherence_window_cells);
        k = model.calibration(change, &stable, MIN_CLASS_CELLS, p.calibration_quantile);
        sigma = model.calibrated(&k);
    }
    (k, sigma)
}

/// Δ after the local horizontal co-registration (crate::local_shift), fitted on the cells the
/// per-cell test (σ calibrated once over all cells) leaves stable; and the median block shift
/// (0 when off).
fn coregistered(
    raw: Vec<f32>,
    model: &ErrorModel,
    spec: &GridSpec,
    p: &ChangeParams,
    coherence: &Coherence,
) -> (Vec<f32>, f64) {
    if p.local_shift_block_m <= 0.0 {
        return (raw, 0.0);
    }
    // One calibration over all cells and one test are enough to keep change out of the fit.
    let all = vec![true; raw.len()];
    let sigma =
        model.calibrated(&model.calibration(&raw, &all, MIN_CLASS_CELLS, p.calibration_quantile));
    let sig = significance(&raw, &sigma, spec, p.confidence, coherence, p.min_area_m2);
    let usable = stable_mask(&sig, spec, p.coherence_window_cells);
    let gradient = (&model.gradient.0[..], &model.gradient.1[..]);
    let block = ((p.local_shift_block_m / spec.cell_m).round() as usize).max(2);
    let fit = fit_local_shift(
        &FitInputs {
            change: &raw,
            sigma: &sigma,
            gradient,
            usable: &usable,
            spec,
        },
        block,
        p.local_shift_sigma_m,
    );
    (
        fit.corrected(&raw, gradient, spec.cols),
        fit.median_shift_m(),
    )
}

/// The variogram of Δ (less its median) on the cells `class` calls stable.
fn stable_variogram(change: &[f32], class: &[f32], spec: &GridSpec) -> Variogram {
    let stable: Vec<bool> = class.iter().map(|c| *c == 0.0).collect();
    let centre = median(
        change
            .iter()
            .zip(&stable)
            .filter(|(_, s)| **s)
            .map(|(d, _)| f64::from(*d)),
    ) as f32;
    let centred: Vec<f32> = change.iter().map(|d| d - centre).collect();
    fit(&empirical(&centred, &stable, spec))
}

/// Thresholded budget membership: significant patches of each sign grown by `grow` cells;
/// cells in both grown sets go by the sign of Δ.
fn patch_members(class: &[f32], change: &[f32], spec: &GridSpec, grow: usize) -> Vec<Member> {
    let lo: Vec<bool> = class.iter().map(|c| *c == -1.0).collect();
    let hi: Vec<bool> = class.iter().map(|c| *c == 1.0).collect();
    let lo = dilate(&lo, spec.rows, spec.cols, grow);
    let hi = dilate(&hi, spec.rows, spec.cols, grow);
    (0..class.len())
        .map(|i| match (lo[i], hi[i]) {
            (true, false) => Member::Lowering,
            (false, true) => Member::Raising,
            (true, true) => by_sign(change[i]),
            _ => Member::None,
        })
        .collect()
}

/// The maps a budget reads.
struct Maps<'a> {
    change: &'a [f32],
    sigma: &'a [f32],
    /// The per-cell test's classes.
    cell_class: &'a [f32],
    /// All tests' classes.
    class: &'a [f32],
    spec: &'a GridSpec,
}

/// The budgets of one method.
struct Budgets {
    raw: Budget,
    thresholded: Budget,
    regions: Budget,
    zones: Vec<(String, Budget)>,
}

impl Budgets {
    /// Raw (by sign), thresholded (per-cell patches grown by `grow` cells), regions (all tests'
    /// patches grown likewise) and per zone (thresholded patches inside it).
    fn of(m: &Maps<'_>, vg: &Variogram, sigma_v_m: f64, grow: usize, zones: &[Zone]) -> Self {
        let (spec, cell) = (m.spec, m.spec.cell_m);
        let sum = |member: &dyn Fn(usize) -> Member| {
            budget(m.change, m.sigma, cell, vg, sigma_v_m, member)
        };
        let patches = patch_members(m.cell_class, m.change, spec, grow);
        let regions = patch_members(m.class, m.change, spec, grow);
        let zones = zones
            .iter()
            .map(|z| {
                let inside = |i: usize| {
                    let (n, e) = spec.center(i / spec.cols, i % spec.cols);
                    if patches[i] != Member::None && z.contains(e, n) {
                        patches[i]
                    } else {
                        Member::None
                    }
                };
                (z.name.clone(), sum(&inside))
            })
            .collect();
        Budgets {
            raw: sum(&|i| by_sign(m.change[i])),
            thresholded: sum(&|i| patches[i]),
            regions: sum(&|i| regions[i]),
            zones,
        }
    }
}

/// Difference one method of a pair.
pub fn difference(
    pair: &PairGrid,
    alignment: Alignment,
    relative: RelativeTerms,
    p: &ChangeParams,
    zones: &[Zone],
) -> MethodResult {
    let spec = pair.spec;
    let raw: Vec<f32> = pair
        .from
        .elevation_m
        .iter()
        .zip(&pair.to.elevation_m)
        .map(|(f, t)| t - f)
        .collect();
    let model = error_model(pair, &relative, p.independent_looks);
    let coherence = Coherence {
        window_cells: p.coherence_window_cells,
        low: p.coherence_low,
        high: p.coherence_high,
    };
    let (change_m, local_shift_median_m) = coregistered(raw, &model, &spec, p, &coherence);
    let (calibration, sigma_m) = calibrate(&model, &change_m, &spec, p, &coherence);
    let sig = significance(
        &change_m,
        &sigma_m,
        &spec,
        p.confidence,
        &coherence,
        p.min_area_m2,
    );
    let settings = Settings::of(p);
    let inputs = |variogram: &Variogram, settings: &Settings| {
        multiscale(
            &Inputs {
                change: &change_m,
                sigma: &sigma_m,
                cell_class: &sig.class,
                model: &model,
                k: &calibration,
                spec: &spec,
                variogram,
            },
            settings,
        )
    };
    // Broad subtle change the per-cell test misses would pass for correlated error in the
    // variogram: fit it, run the block tests, refit without what they found, run them again.
    let detect_only = Settings {
        mdc: false,
        ..settings.clone()
    };
    let first = inputs(
        &stable_variogram(&change_m, &sig.class, &spec),
        &detect_only,
    );
    let variogram = stable_variogram(&change_m, &first.class, &spec);
    let ms = inputs(&variogram, &settings);
    let statistics = statistics(
        &change_m,
        &sigma_m,
        &model.sigma_model_m,
        &ms.class,
        &pair.from.elevation_m,
        (p.tvu_a_m, p.tvu_b),
    );
    let budgets = Budgets::of(
        &Maps {
            change: &change_m,
            sigma: &sigma_m,
            cell_class: &sig.class,
            class: &ms.class,
            spec: &spec,
        },
        &variogram,
        relative.vertical_m,
        p.coherence_window_cells / 2,
        zones,
    );
    let cell = spec.cell_m;
    let histogram = histogram(
        &change_m,
        &ms.class,
        cell,
        p.histogram_bin_m,
        p.histogram_range_m,
    );
    let interpolated = p
        .use_interpolated
        .then(|| interpolated_use(pair, &change_m, &ms.class));
    MethodResult {
        interpolated,
        spec,
        alignment,
        relative,
        change_m,
        local_shift_median_m,
        sigma_m,
        sigma_model_m: model.sigma_model_m.clone(),
        calibration,
        slope_class_upper: model.class_upper,
        significance: sig,
        multiscale: ms,
        statistics,
        budget_raw: budgets.raw,
        budget_thresholded: budgets.thresholded,
        budget_regions: budgets.regions,
        zones: budgets.zones,
        variogram,
        histogram,
    }
}
