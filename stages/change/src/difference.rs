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
use crate::multiscale::{Inputs, Multiscale, Settings, Sums, multiscale_with};
use crate::params::ChangeParams;
use crate::sigma::{ErrorModel, RelativeTerms, SLOPE_CLASSES, error_model};
use crate::significance::{
    Coherence, Patches, Significance, same_sign_fraction, significance, significance_with_fraction,
};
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

/// The calibration loop ([`CALIBRATION_ROUNDS`] rounds) on `change`, whose same-sign
/// fractions are `frac` (crate::significance::same_sign_fraction): the factors and σ_Δ.
fn calibrate(
    model: &ErrorModel,
    (change, frac): (&[f32], &[f64]),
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
        let sig = significance_with_fraction(
            change,
            &sigma,
            frac,
            spec,
            p.confidence,
            coherence,
            Patches::area(big),
        );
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
    let sig = significance(
        &raw,
        &sigma,
        spec,
        p.confidence,
        coherence,
        Patches::area(p.min_area_m2),
    );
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
    let model = error_model(pair, &relative, p.independent_looks);
    let coherence = coherence_of(p);
    let (change_m, local_shift_median_m) =
        coregistered(raw_change(pair), &model, &spec, p, &coherence);
    let tests = run_tests(&change_m, &model, &spec, p, &coherence);
    let summary = summarise(
        pair,
        &change_m,
        &tests,
        &model,
        relative.vertical_m,
        p,
        zones,
    );
    MethodResult {
        interpolated: summary.interpolated,
        spec,
        alignment,
        relative,
        change_m,
        local_shift_median_m,
        sigma_m: tests.sigma_m,
        sigma_model_m: model.sigma_model_m,
        calibration: tests.calibration,
        slope_class_upper: model.class_upper,
        significance: tests.significance,
        multiscale: tests.multiscale,
        statistics: summary.statistics,
        budget_raw: summary.budgets.raw,
        budget_thresholded: summary.budgets.thresholded,
        budget_regions: summary.budgets.regions,
        zones: summary.budgets.zones,
        variogram: tests.variogram,
        histogram: summary.histogram,
    }
}

/// Δ = elevation(to) − elevation(from) per cell, before the local co-registration.
fn raw_change(pair: &PairGrid) -> Vec<f32> {
    pair.from
        .elevation_m
        .iter()
        .zip(&pair.to.elevation_m)
        .map(|(f, t)| t - f)
        .collect()
}

/// The coherence filter's settings of `[change]`.
fn coherence_of(p: &ChangeParams) -> Coherence {
    Coherence {
        window_cells: p.coherence_window_cells,
        low: p.coherence_low,
        high: p.coherence_high,
    }
}

/// The final per-cell test's patch filter of `[change]`: the minimum area, overridden by the
/// strong-cell test.
fn patches_of(p: &ChangeParams) -> Patches {
    Patches {
        min_area_m2: p.min_area_m2,
        strong_alpha: p.strong_cell_alpha,
    }
}

/// The tests of one Δ map: σ_Δ calibrated, the per-cell test, the block tests and the
/// stable-ground variogram they end with.
struct Tests {
    calibration: [f64; SLOPE_CLASSES],
    sigma_m: Vec<f32>,
    significance: Significance,
    multiscale: Multiscale,
    variogram: Variogram,
}

/// The calibration loop, the per-cell test and the block tests of `change` (the coherence
/// filter's same-sign fractions of `change` computed once for all the per-cell tests).
fn run_tests(
    change: &[f32],
    model: &ErrorModel,
    spec: &GridSpec,
    p: &ChangeParams,
    coherence: &Coherence,
) -> Tests {
    let frac = same_sign_fraction(change, spec, coherence.window_cells);
    let (calibration, sigma_m) = calibrate(model, (change, &frac), spec, p, coherence);
    let sig = significance_with_fraction(
        change,
        &sigma_m,
        &frac,
        spec,
        p.confidence,
        coherence,
        patches_of(p),
    );
    let cell = CellTest {
        change,
        sigma: &sigma_m,
        class: &sig.class,
        k: &calibration,
    };
    let (multiscale, variogram) = block_tests(&cell, model, spec, p);
    Tests {
        calibration,
        sigma_m,
        significance: sig,
        multiscale,
        variogram,
    }
}

/// The per-cell test's maps the block tests start from.
struct CellTest<'a> {
    change: &'a [f32],
    /// Calibrated σ_Δ.
    sigma: &'a [f32],
    /// The per-cell test's classes.
    class: &'a [f32],
    /// The slope-class calibration factors.
    k: &'a [f64; SLOPE_CLASSES],
}

/// The two block-test passes (sharing their sums, crate::multiscale::Sums): broad subtle
/// change the per-cell test misses would pass for correlated error in the variogram, so fit
/// it, run the block tests (flags only), refit without what they found, run them again. The
/// second pass and its variogram.
fn block_tests(
    cell: &CellTest<'_>,
    model: &ErrorModel,
    spec: &GridSpec,
    p: &ChangeParams,
) -> (Multiscale, Variogram) {
    let sums = Sums::new(cell.change, model, cell.k, spec);
    let run = |variogram: &Variogram, settings: &Settings| {
        let inputs = Inputs {
            change: cell.change,
            sigma: cell.sigma,
            cell_class: cell.class,
            model,
            k: cell.k,
            spec,
            variogram,
        };
        multiscale_with(&sums, &inputs, settings)
    };
    let settings = Settings::of(p);
    let detect_only = Settings {
        mdc: false,
        ..settings.clone()
    };
    let first = run(
        &stable_variogram(cell.change, cell.class, spec),
        &detect_only,
    );
    let variogram = stable_variogram(cell.change, &first.class, spec);
    (run(&variogram, &settings), variogram)
}

/// What is reported of one method's tests.
struct Summary {
    statistics: Statistics,
    budgets: Budgets,
    histogram: Vec<Bin>,
    interpolated: Option<InterpolatedUse>,
}

/// Statistics, budgets, histogram and gap-filled cells of the tested Δ map.
fn summarise(
    pair: &PairGrid,
    change: &[f32],
    tests: &Tests,
    model: &ErrorModel,
    sigma_v_m: f64,
    p: &ChangeParams,
    zones: &[Zone],
) -> Summary {
    let (sigma, class) = (&tests.sigma_m[..], &tests.multiscale.class[..]);
    let statistics = statistics(
        change,
        sigma,
        &model.sigma_model_m,
        class,
        &pair.from.elevation_m,
        (p.tvu_a_m, p.tvu_b),
    );
    let maps = Maps {
        change,
        sigma,
        cell_class: &tests.significance.class,
        class,
        spec: &pair.spec,
    };
    let grow = p.coherence_window_cells / 2;
    let budgets = Budgets::of(&maps, &tests.variogram, sigma_v_m, grow, zones);
    let (cell, bin, range) = (pair.spec.cell_m, p.histogram_bin_m, p.histogram_range_m);
    Summary {
        statistics,
        budgets,
        histogram: histogram(change, class, cell, bin, range),
        interpolated: p
            .use_interpolated
            .then(|| interpolated_use(pair, change, class)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::multiscale::multiscale;
    use crate::surfaces::Cells;

    const N: usize = 64;

    /// Every value as printed (NaN equals NaN, unlike `==`; the shortest round-trip digits
    /// tell every other pair of values apart).
    fn bits(v: &impl std::fmt::Debug) -> String {
        format!("{v:?}")
    }

    /// A deterministic wobble of ±`amp_m` per cell.
    fn wobble(i: usize, seed: usize, amp_m: f32) -> f32 {
        let h = (i * 2_654_435_761 + seed * 40_503) % 1000;
        (h as f32 / 1000.0 - 0.5) * 2.0 * amp_m
    }

    /// A sloping seabed surveyed twice, with a 5 cm mound on `to` and a hole in both.
    fn pair() -> PairGrid {
        let spec = GridSpec::at_origin(N, N, 0.05);
        let side = |seed: usize, mound: bool| {
            let elevation_m = (0..N * N)
                .map(|i| {
                    let (r, c) = (i / N, i % N);
                    if r < 4 && c < 4 {
                        return f32::NAN;
                    }
                    let bump = mound && (20..36).contains(&r) && (20..36).contains(&c);
                    -30.0 + 0.01 * r as f32 + wobble(i, seed, 0.01) + if bump { 0.05 } else { 0.0 }
                })
                .collect();
            Cells {
                elevation_m,
                std_m: vec![0.01; N * N],
                count: vec![6.0; N * N],
                consistency_m: vec![f32::NAN; N * N],
                ..Cells::default()
            }
        };
        PairGrid {
            spec,
            from: side(1, false),
            to: side(2, true),
        }
    }

    fn relative() -> RelativeTerms {
        RelativeTerms {
            horizontal_m: 0.005,
            vertical_m: 0.003,
            environment_m: 0.0,
        }
    }

    fn params() -> ChangeParams {
        ChangeParams {
            block_scales_m: vec![0.25, 0.5],
            ..ChangeParams::default()
        }
    }

    #[test]
    fn raw_change_is_to_minus_from() {
        let p = pair();
        let d = raw_change(&p);
        assert_eq!(d.len(), N * N);
        assert!(d[0].is_nan());
        let i = 30 * N + 30;
        assert_eq!(d[i], p.to.elevation_m[i] - p.from.elevation_m[i]);
    }

    #[test]
    fn coherence_copies_the_params() {
        let p = params();
        let c = coherence_of(&p);
        assert_eq!(
            (c.window_cells, c.low, c.high),
            (p.coherence_window_cells, p.coherence_low, p.coherence_high)
        );
    }

    #[test]
    fn tests_sharing_the_fraction_equal_a_fresh_test_and_find_the_mound() {
        let (g, p) = (pair(), params());
        let model = error_model(&g, &relative(), p.independent_looks);
        let change = raw_change(&g);
        let t = run_tests(&change, &model, &g.spec, &p, &coherence_of(&p));
        let fresh = significance(
            &change,
            &t.sigma_m,
            &g.spec,
            p.confidence,
            &coherence_of(&p),
            patches_of(&p),
        );
        assert_eq!(bits(&t.significance), bits(&fresh));
        let mound = 28 * N + 28;
        assert_eq!(t.multiscale.class[mound], 1.0);
        assert_eq!(t.multiscale.class[60 * N + 60], 0.0);
        assert!(t.multiscale.class[0].is_nan());
    }

    #[test]
    fn block_tests_with_shared_sums_equal_two_fresh_runs() {
        let (g, p) = (pair(), params());
        let model = error_model(&g, &relative(), p.independent_looks);
        let change = raw_change(&g);
        let sigma = model.sigma_model_m.clone();
        let k = [1.0; SLOPE_CLASSES];
        let sig = significance(
            &change,
            &sigma,
            &g.spec,
            p.confidence,
            &coherence_of(&p),
            Patches::area(0.0),
        );
        let cell = CellTest {
            change: &change,
            sigma: &sigma,
            class: &sig.class,
            k: &k,
        };
        let (ms, vg) = block_tests(&cell, &model, &g.spec, &p);
        let fresh = |variogram: &Variogram, settings: &Settings| {
            let inputs = Inputs {
                change: &change,
                sigma: &sigma,
                cell_class: &sig.class,
                model: &model,
                k: &k,
                spec: &g.spec,
                variogram,
            };
            multiscale(&inputs, settings)
        };
        let settings = Settings::of(&p);
        let detect_only = Settings {
            mdc: false,
            ..settings.clone()
        };
        let first = fresh(
            &stable_variogram(&change, &sig.class, &g.spec),
            &detect_only,
        );
        assert_eq!(vg, stable_variogram(&change, &first.class, &g.spec));
        assert_eq!(bits(&ms), bits(&fresh(&vg, &settings)));
    }

    #[test]
    fn summary_counts_every_compared_cell() {
        let (g, p) = (pair(), params());
        let model = error_model(&g, &relative(), p.independent_looks);
        let change = raw_change(&g);
        let t = run_tests(&change, &model, &g.spec, &p, &coherence_of(&p));
        let s = summarise(&g, &change, &t, &model, 0.003, &p, &[]);
        let compared = change.iter().filter(|d| d.is_finite()).count() as u64;
        assert_eq!(s.statistics.compared_cells, compared);
        let area: f64 = s.histogram.iter().map(|b| b.area_raw_m2).sum();
        assert!((area - compared as f64 * 0.0025).abs() < 1e-6, "{area}");
        assert!(s.budgets.regions.raising.volume_m3 > 0.0);
        assert!(s.interpolated.is_none());
    }
}
