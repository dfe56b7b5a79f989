//! Multi-scale significance: the mean change over blocks, tested with the block's σ from the
//! error model including its spatial correlation, so broad subtle change (a 2–3 cm scour over
//! metres, each cell's σ ≈ 1–2 cm) is found; and the minimum detectable change (MDC) per cell
//! and scale.
//!
//! For each block side s (`block_scales_m`, w = round(s / cell) cells) the blocks are a
//! half-overlapping lattice (stride ⌊w/2⌋; a block is tested when at least half its cells are
//! compared). Over a block B of n compared cells of area a:
//!
//! ```text
//! w_i   = 1 / (k_i² (σ_f,i² + σ_t,i²))                     inverse per-cell variance
//! Δ̄_B   = Σ w_i Δ_i / W,   W = Σ w_i
//! σ_B²  = (1 − φ)/W + φ · ρ̄(n·a, L) · (Σ √w_i / W)²  +  k̄² · (σ_h² · |∇̄z|² + σ_v² + 2σ_env²)
//! k̄²    = Σ w_i k_i² / W,    ∇̄z = Σ w_i ∇z_i / W
//! ```
//!
//! (With equal σ: σ²((1 − φ)/n + φρ̄), the textbook variance of the mean of n equally
//! correlated values.) Weighting keeps one noisy cell (a steep edge, one sounding) from
//! dominating a block's mean and σ.
//!
//! The per-cell part (soundings, self-consistency) averages down except for its spatially
//! correlated share φ with range L (the stable-ground variogram, mean correlation ρ̄ over the
//! block as in the volume budget); the relative horizontal error acts as one shift over the
//! block, so it enters through the block's *mean* gradient (it cancels on flat or rippled
//! ground; ∇z is `to`'s, as in crate::sigma); the vertical and environmental terms do not
//! average at all. `k_i` is the cell's
//! slope-class calibration factor (crate::sigma).
//!
//! **Calibration per scale.** On blocks that hold no flagged cell, `k_s = Q_q(|Δ̄_B| / σ_B) /
//! Φ⁻¹((1 + q)/2)` with q = `calibration_quantile` (as per cell); with fewer than
//! [`MIN_CALIBRATION_BLOCKS`] such blocks, k_s = 1 (reported). With `sharp_mdc` the quantile
//! is taken at its one-sided upper confidence bound at the MDC's power P, level
//! `q + Φ⁻¹(P)·√(q(1 − q)/(M/4))` over the M half-overlapping blocks ([`upper_quantile_level`]):
//! an underestimated k_s would make both MDC statements below wrong at once, an overestimated
//! one only makes the test conservative.
//!
//! **Test and false-alarm control.** A block is significant when |Δ̄_B| ≥ z_s · k_s · σ_B with
//! `z_s = Φ⁻¹(1 − α / (2 · S · M_s))`: S active scales, M_s blocks tested at scale s, α =
//! `multiscale_alpha`. By Bonferroni the probability that *any* block test of the pair and
//! method fires on stable ground is ≤ α (the blocks overlap, so this is conservative).
//!
//! **Which cells.** In a significant block of sign g, a cell is flagged g when the mean change
//! over the ⌈w/2⌉-cell window centred on it is at least half the block's mean in that
//! direction: the block says *that* something changed, the half-scale window says *where*, so
//! stable cells at the edge of a block that straddles a change are not flagged. A cell is
//! flagged when the per-cell test (crate::significance) or any scale flags it; the per-cell
//! sign wins where they disagree. The calibration and test are run twice, the second time
//! calibrating on blocks free of the first round's flags too.
//!
//! **MDC.** The change over a block of side s centred on a cell that is detected with
//! probability `mdc_power` = P: `MDC_s = (z_s + Φ⁻¹(P)) · k_s · σ_B`; at the cell scale
//! `(Φ⁻¹((1 + confidence)/2) + Φ⁻¹(P)) · σ_Δ` (the threshold test alone; coherence and the
//! minimum area change it). Each run checks its own MDC by injection on its stable blocks:
//! adding ±MDC_B to a block's mean, the fraction detected (expected P), and ±MDC_B/2
//! (expected Φ(MDC/2σ − z) + Φ(−MDC/2σ − z), in σ_B units). Both expectations follow from the
//! Gaussian test: with MDC = z + z_P (σ units) the rate at MDC/2 is ≤ 1 − P only when
//! z − MDC/2 ≥ z_P, i.e. z ≥ 3 z_P (4.93 for P = 0.95); the expected value is reported beside
//! the measured one. With `sharp_mdc` ([`Settings::sharp`]) every z_s is at least 3 z_P
//! ([`sharp_mdc_z`]). At z_s = 3 z_P the two injections are mirrored events (block noise
//! beyond −z_P, beyond +z_P), so only a k_s that does not underestimate the noise keeps both
//! on the right side of P and 1 − P — hence the upper-bound calibration.

use crate::sigma::ErrorModel;
use crate::significance::{two_sided_z, z_threshold};
use crate::variogram::Variogram;
use rayon::prelude::*;
use seachange_core::grid::GridSpec;
use seachange_core::robust::{normal_cdf, normal_quantile, quantile};
use seachange_core::summed_area::SummedArea;
use serde::Serialize;
use tables::{Block, Tables};

mod tables;
pub use tables::Sums;

/// Blocks free of flagged cells a scale needs for its own calibration factor.
pub const MIN_CALIBRATION_BLOCKS: usize = 30;
/// Smallest compared fraction of a block's cells for it to be tested.
pub const MIN_FILL: f64 = 0.5;
/// Calibration and test rounds.
pub const ROUNDS: usize = 2;
/// A cell joins a significant block's change when the median change of the local window
/// around it reaches this fraction of the block's mean ...
pub const MEMBER_FRACTION: f64 = 0.5;
/// ... and this many σ of that median on its own (one-sided 2.3 %).
pub const LOCAL_Z: f64 = 2.0;
/// σ of a median of n normal samples over σ of their mean, √(π/2).
pub const MEDIAN_EFFICIENCY: f64 = 1.253_314_137_315_500_3;

/// What the test needs besides the maps.
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// Block sides, m.
    pub scales_m: Vec<f64>,
    /// Family-wise false-alarm probability.
    pub alpha: f64,
    /// Detection probability of the MDC.
    pub power: f64,
    /// Calibration quantile q.
    pub calibration_quantile: f64,
    /// Two-sided z of the per-cell test.
    pub z_cell: f64,
    /// Side of the local window that decides which cells of a significant block changed.
    pub local_cells: usize,
    /// Compute the MDC maps and the injection check (false: detection only, MDC maps empty
    /// and the check NaN — for a pass whose flags alone are needed).
    pub mdc: bool,
    /// Floor every block test's z at 3·Φ⁻¹(`power`) and calibrate each scale at the upper
    /// `power` confidence bound of its quantile (`[change] sharp_mdc`).
    pub sharp: bool,
}

impl Settings {
    /// The settings of `[change]`.
    pub fn of(p: &crate::params::ChangeParams) -> Self {
        Settings {
            scales_m: p.block_scales_m.clone(),
            alpha: p.multiscale_alpha,
            power: p.mdc_power,
            calibration_quantile: p.calibration_quantile,
            z_cell: z_threshold(p.confidence),
            local_cells: p.coherence_window_cells,
            mdc: true,
            sharp: p.sharp_mdc,
        }
    }
}

/// The outcome at one scale.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScaleTest {
    /// Block side actually used (w · cell), m.
    pub scale_m: f64,
    /// Block side, cells.
    pub block_cells: usize,
    /// Blocks tested (M_s).
    pub blocks: usize,
    /// z_s.
    pub z_threshold: f64,
    /// k_s.
    pub calibration: f64,
    /// Blocks the calibration used.
    pub calibration_blocks: usize,
    /// Significant blocks.
    pub significant_blocks: usize,
    /// Cells flagged at this scale.
    pub flagged_cells: u64,
    /// Median MDC over compared cells, m.
    pub mdc_median_m: f64,
    /// Fraction of stable blocks detected after adding ±MDC (expected: `mdc_power`).
    pub detected_at_mdc: f64,
    /// Fraction of stable blocks detected after adding ±MDC/2.
    pub detected_at_half_mdc: f64,
    /// What a Gaussian test predicts at MDC/2.
    pub expected_at_half_mdc: f64,
}

/// The multi-scale result.
#[derive(Debug, Clone, PartialEq)]
pub struct Multiscale {
    /// −1, 0, +1 after the per-cell and all block tests (NaN where not compared).
    pub class: Vec<f32>,
    /// Finest scale that flagged the cell, m (the cell size for the per-cell test; 0 none).
    pub scale_m: Vec<f32>,
    /// MDC per cell: the cell scale first, then one map per block scale, m.
    pub mdc_m: Vec<Vec<f32>>,
    /// Per block scale.
    pub tests: Vec<ScaleTest>,
}

/// P(|N(μ, 1)| ≥ z).
fn detection_probability(mu: f64, z: f64) -> f64 {
    normal_cdf(mu - z) + normal_cdf(-mu - z)
}

/// One scale's tested blocks.
struct Tested {
    w: usize,
    blocks: Vec<([usize; 2], [usize; 2], Block)>,
    rho: f64,
}

fn tested(t: &Tables<'_>, w: usize) -> Tested {
    let rho = t.rho(w);
    let min_n = MIN_FILL * (w * w) as f64;
    let blocks = t
        .lattice(w)
        .into_iter()
        .filter_map(|(r, c)| t.block(r, c, rho).map(|b| (r, c, b)))
        .filter(|(_, _, b)| b.n >= min_n && b.sigma > 0.0)
        .collect();
    Tested { w, blocks, rho }
}

/// Quantile level whose sample quantile over `n` half-overlapping blocks is the one-sided
/// upper confidence bound (`bound_z` standard errors, binomial order statistic) of their
/// q-quantile: `q + bound_z·√(q(1 − q)/(n/4))`, each cell lying in four blocks; at most 0.99.
pub fn upper_quantile_level(q: f64, n: usize, bound_z: f64) -> f64 {
    let independent = (n as f64 / 4.0).max(1.0);
    (q + bound_z.max(0.0) * (q * (1.0 - q) / independent).sqrt()).min(0.99)
}

/// Calibration factor and the number of blocks it used: blocks with no flagged cell; with
/// `bound_z` > 0 the quantile's upper confidence bound ([`upper_quantile_level`]).
fn calibrate(blocks: &Tested, flagged: &SummedArea, q: f64, bound_z: f64) -> (f64, usize) {
    let z: Vec<f64> = blocks
        .blocks
        .iter()
        .filter(|(r, c, _)| flagged.sum(r[0], c[0], r[1], c[1]) < 0.5)
        .map(|(_, _, b)| (b.mean / b.sigma).abs())
        .collect();
    if z.len() < MIN_CALIBRATION_BLOCKS {
        return (1.0, z.len());
    }
    let n = z.len();
    let k = quantile(z, upper_quantile_level(q, n, bound_z)) / z_threshold(q);
    (if k.is_finite() && k > 0.0 { k } else { 1.0 }, n)
}

/// How cells join a significant block's change.
#[derive(Debug, Clone, Copy)]
struct Membership {
    /// Side of the local window, cells.
    cells: usize,
    /// ρ̄ of the local window.
    rho: f64,
    /// Calibration factor applied to the local window's σ.
    k: f64,
}

/// Median of the finite Δ of rows r, columns c.
fn local_median(change: &[f32], cols: usize, r: [usize; 2], c: [usize; 2]) -> f64 {
    let mut v = Vec::with_capacity((r[1] - r[0]) * (c[1] - c[0]));
    for row in r[0]..r[1] {
        v.extend(
            change[row * cols + c[0]..row * cols + c[1]]
                .iter()
                .map(|&d| f64::from(d)),
        );
    }
    quantile(v, 0.5)
}

/// Flag the cells of the significant blocks of one scale into `flags` (sign; 0 = none).
/// Returns the number of significant blocks.
fn flag_cells(
    t: &Tables<'_>,
    change: &[f32],
    blocks: &Tested,
    threshold: f64,
    local: Membership,
    flags: &mut [i8],
) -> usize {
    let m = local.cells;
    let mut significant = 0;
    for (r, c, b) in &blocks.blocks {
        if b.mean.abs() < threshold * b.sigma {
            continue;
        }
        significant += 1;
        let g = b.mean.signum();
        for row in r[0]..r[1] {
            let rr = Tables::centred(row, m, t.rows);
            for col in c[0]..c[1] {
                let i = row * t.cols + col;
                if flags[i] != 0 || !change[i].is_finite() {
                    continue;
                }
                let cc = Tables::centred(col, m, t.cols);
                let Some(w) = t.block(rr, cc, local.rho) else {
                    continue;
                };
                let need = (MEMBER_FRACTION * b.mean.abs())
                    .max(LOCAL_Z * MEDIAN_EFFICIENCY * local.k * w.sigma);
                if g * local_median(change, t.cols, rr, cc) >= need {
                    flags[i] = g as i8;
                }
            }
        }
    }
    significant
}

fn union(cell_class: &[f32], flags: &[Vec<i8>]) -> Vec<f32> {
    (0..cell_class.len())
        .map(|i| {
            let c = cell_class[i];
            if !c.is_finite() || c != 0.0 {
                return c;
            }
            flags
                .iter()
                .map(|f| f[i])
                .find(|&g| g != 0)
                .map_or(0.0, f32::from)
        })
        .collect()
}

/// The injection check on the stable blocks: fractions detected at ±MDC and ±MDC/2.
fn injection(blocks: &Tested, flagged: &SummedArea, z: f64, k: f64, power_z: f64) -> (f64, f64) {
    let (mut n, mut full, mut half) = (0usize, 0usize, 0usize);
    for (r, c, b) in &blocks.blocks {
        if flagged.sum(r[0], c[0], r[1], c[1]) >= 0.5 {
            continue;
        }
        let (s, mdc) = (k * b.sigma, (z + power_z) * k * b.sigma);
        for sign in [1.0, -1.0] {
            n += 1;
            full += usize::from((b.mean + sign * mdc).abs() >= z * s);
            half += usize::from((b.mean + sign * 0.5 * mdc).abs() >= z * s);
        }
    }
    let frac = |k: usize| if n > 0 { k as f64 / n as f64 } else { f64::NAN };
    (frac(full), frac(half))
}

/// The MDC map of one scale: the block of side w centred on each cell.
fn mdc_map(t: &Tables<'_>, w: usize, rho: f64, factor: f64, cell_ok: &[bool]) -> Vec<f32> {
    (0..t.rows * t.cols)
        .map(|i| {
            if !cell_ok[i] {
                return f32::NAN;
            }
            let (r, c) = (i / t.cols, i % t.cols);
            t.block(
                Tables::centred(r, w, t.rows),
                Tables::centred(c, w, t.cols),
                rho,
            )
            .map_or(f32::NAN, |b| (factor * b.sigma) as f32)
        })
        .collect()
}

/// The maps the multi-scale test starts from.
#[derive(Debug, Clone, Copy)]
pub struct Inputs<'a> {
    /// Δ per cell, m.
    pub change: &'a [f32],
    /// Calibrated σ_Δ per cell, m.
    pub sigma: &'a [f32],
    /// The per-cell test's result (−1/0/+1/NaN).
    pub cell_class: &'a [f32],
    /// The error model.
    pub model: &'a ErrorModel,
    /// Its slope-class calibration factors.
    pub k: &'a [f64],
    /// The lattice.
    pub spec: &'a GridSpec,
    /// The stable-ground variogram.
    pub variogram: &'a Variogram,
}

/// Block widths in cells of the scales `scales_m` on a lattice of `cell_m` cells, keeping
/// those of at least 2 cells and at most `max_cells` (the lattice's longer side).
fn block_widths(scales_m: &[f64], cell_m: f64, max_cells: usize) -> Vec<usize> {
    scales_m
        .iter()
        .map(|s| (s / cell_m).round() as usize)
        .filter(|&w| w >= 2 && w <= max_cells)
        .collect()
}

/// Two-sided z threshold per scale: `alpha` Bonferroni-split over the scales and over each
/// scale's `blocks` (at least one of each), raised to `floor` where lower.
fn thresholds(alpha: f64, blocks: &[usize], floor: f64) -> Vec<f64> {
    let active = blocks.len().max(1) as f64;
    blocks
        .iter()
        .map(|&b| two_sided_z(alpha / (active * b.max(1) as f64)).max(floor))
        .collect()
}

/// The smallest z for which a Gaussian test's MDC at power P (z + z_P, in σ) is flagged at
/// most 1 − P of the time at half of it: (z + z_P)/2 ≤ z − z_P, i.e. z ≥ 3 z_P.
pub fn sharp_mdc_z(power: f64) -> f64 {
    3.0 * normal_quantile(power)
}

/// Run the multi-scale test.
pub fn multiscale(inputs: &Inputs<'_>, settings: &Settings) -> Multiscale {
    let sums = Sums::new(inputs.change, inputs.model, inputs.k, inputs.spec);
    multiscale_with(&sums, inputs, settings)
}

/// Run the multi-scale test with the sums of `inputs`' change, model and factors already
/// built ([`Sums::new`]): the blocks of every scale and their thresholds, the calibration
/// and test rounds, then per scale the MDC map and the injection check.
pub fn multiscale_with(sums: &Sums, inputs: &Inputs<'_>, settings: &Settings) -> Multiscale {
    let pass = Pass::new(sums, inputs.variogram, inputs.spec, settings);
    let found = detect(&pass, inputs.change, inputs.cell_class, settings);
    let cell_ok: Vec<bool> = (0..inputs.change.len())
        .map(|i| inputs.change[i].is_finite() && inputs.sigma[i].is_finite())
        .collect();
    let factor = settings.z_cell + pass.power_z;
    let mut mdc_m = vec![cell_mdc(inputs.sigma, &cell_ok, factor)];
    let (maps, tests) = scale_tests(&pass, &found, &cell_ok, settings);
    mdc_m.extend(maps);
    let scale_m = detection_scale(inputs.cell_class, &found.flags, &tests, inputs.spec.cell_m);
    Multiscale {
        class: found.class,
        scale_m,
        mdc_m,
        tests,
    }
}

/// One pass's fixed parts: the tables under its variogram, the tested blocks of every scale
/// and their thresholds z_s.
struct Pass<'a> {
    t: Tables<'a>,
    scales: Vec<Tested>,
    z: Vec<f64>,
    /// Φ⁻¹(power).
    power_z: f64,
    /// Standard errors of the calibration quantile's upper bound (Φ⁻¹(power) with
    /// `sharp_mdc`, else 0: the point estimate).
    bound_z: f64,
}

impl<'a> Pass<'a> {
    fn new(sums: &'a Sums, vg: &Variogram, spec: &GridSpec, settings: &Settings) -> Self {
        let t = Tables::of(sums, vg);
        let widths = block_widths(&settings.scales_m, spec.cell_m, spec.rows.max(spec.cols));
        let scales: Vec<Tested> = widths.par_iter().map(|&w| tested(&t, w)).collect();
        let blocks: Vec<usize> = scales.iter().map(|s| s.blocks.len()).collect();
        let power_z = normal_quantile(settings.power);
        // Sharp MDC: z floored at 3·Φ⁻¹(P), and k_s at its upper confidence bound so that its
        // estimation error does not eat the MDC's margins.
        let (floor, bound_z) = if settings.sharp {
            (sharp_mdc_z(settings.power), power_z)
        } else {
            (0.0, 0.0)
        };
        Pass {
            t,
            z: thresholds(settings.alpha, &blocks, floor),
            scales,
            power_z,
            bound_z,
        }
    }
}

/// What the calibration and test rounds found.
struct Detection {
    /// The union of the per-cell and the block tests (as [`Multiscale::class`]).
    class: Vec<f32>,
    /// Per scale: the sign each cell was flagged with (0: not).
    flags: Vec<Vec<i8>>,
    /// Per scale: k_s and the blocks it used.
    factors: Vec<(f64, usize)>,
    /// Per scale: significant blocks.
    significant: Vec<usize>,
}

/// Flagged (±1) cells of `class` as a summed-area table.
fn flagged_of(class: &[f32], t: &Tables<'_>) -> SummedArea {
    SummedArea::new(t.rows, t.cols, |i| {
        f64::from(u8::from(class[i].is_finite() && class[i] != 0.0))
    })
}

/// The [`ROUNDS`] calibration and test rounds (scales in parallel): each calibrates on the
/// blocks free of the previous round's flags and flags the cells of the significant blocks.
fn detect(pass: &Pass<'_>, change: &[f32], cell_class: &[f32], settings: &Settings) -> Detection {
    let t = &pass.t;
    let n = pass.scales.len();
    let mut class = cell_class.to_vec();
    let mut flags = vec![vec![0i8; change.len()]; n];
    let mut factors = vec![(1.0, 0usize); n];
    let mut significant = vec![0usize; n];
    for _ in 0..ROUNDS {
        let q = settings.calibration_quantile;
        factors = calibrate_scales(&pass.scales, &flagged_of(&class, t), q, pass.bound_z);
        let local = Membership {
            cells: settings.local_cells.max(1),
            rho: t.rho(settings.local_cells.max(1)),
            k: factors.first().map_or(1.0, |f| f.0),
        };
        significant = flags
            .par_iter_mut()
            .zip(&pass.scales)
            .zip(&pass.z)
            .zip(&factors)
            .map(|(((f, s), z), k)| {
                f.fill(0);
                flag_cells(t, change, s, z * k.0, local, f)
            })
            .collect();
        class = union(cell_class, &flags);
    }
    Detection {
        class,
        flags,
        factors,
        significant,
    }
}

/// Per scale (in parallel): the MDC map and the injection check (when `settings.mdc`) and the
/// scale's [`ScaleTest`].
fn scale_tests(
    pass: &Pass<'_>,
    found: &Detection,
    cell_ok: &[bool],
    settings: &Settings,
) -> (Vec<Vec<f32>>, Vec<ScaleTest>) {
    let flagged = settings.mdc.then(|| flagged_of(&found.class, &pass.t));
    let power_z = pass.power_z;
    pass.scales
        .par_iter()
        .enumerate()
        .map(|(j, s)| {
            let (z, (kf, used)) = (pass.z[j], found.factors[j]);
            let (map, (at_mdc, at_half)) = match &flagged {
                Some(flagged) => (
                    mdc_map(&pass.t, s.w, s.rho, (z + power_z) * kf, cell_ok),
                    injection(s, flagged, z, kf, power_z),
                ),
                None => (Vec::new(), (f64::NAN, f64::NAN)),
            };
            let test = ScaleTest {
                scale_m: s.w as f64 * pass.t.sums.cell_m,
                block_cells: s.w,
                blocks: s.blocks.len(),
                z_threshold: z,
                calibration: kf,
                calibration_blocks: used,
                significant_blocks: found.significant[j],
                flagged_cells: found.flags[j].iter().filter(|&&g| g != 0).count() as u64,
                mdc_median_m: quantile(map.iter().map(|&v| f64::from(v)), 0.5),
                detected_at_mdc: at_mdc,
                detected_at_half_mdc: at_half,
                expected_at_half_mdc: detection_probability(0.5 * (z + power_z), z),
            };
            (map, test)
        })
        .unzip()
}

/// Calibration factor and blocks used per scale; a scale with too few flag-free blocks takes
/// the next finer scale's factor (1 for the finest).
fn calibrate_scales(
    scales: &[Tested],
    flagged: &SummedArea,
    q: f64,
    bound_z: f64,
) -> Vec<(f64, usize)> {
    let mut inherited = 1.0;
    scales
        .iter()
        .map(|s| {
            let (mut k, used) = calibrate(s, flagged, q, bound_z);
            if used < MIN_CALIBRATION_BLOCKS {
                k = inherited;
            }
            inherited = k;
            (k, used)
        })
        .collect()
}

/// The per-cell MDC, `factor · σ_Δ` (NaN where not compared).
fn cell_mdc(sigma: &[f32], cell_ok: &[bool], factor: f64) -> Vec<f32> {
    sigma
        .iter()
        .zip(cell_ok)
        .map(|(s, ok)| if *ok { factor as f32 * s } else { f32::NAN })
        .collect()
}

fn detection_scale(
    cell_class: &[f32],
    flags: &[Vec<i8>],
    tests: &[ScaleTest],
    cell_m: f64,
) -> Vec<f32> {
    (0..cell_class.len())
        .map(|i| {
            let c = cell_class[i];
            if !c.is_finite() {
                f32::NAN
            } else if c != 0.0 {
                cell_m as f32
            } else {
                flags
                    .iter()
                    .zip(tests)
                    .find(|(f, _)| f[i] != 0)
                    .map_or(0.0, |(_, t)| t.scale_m as f32)
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sigma::SLOPE_CLASSES;

    /// Deterministic standard normals (Box–Muller on a 64-bit LCG).
    fn normals(n: usize, seed: u64) -> Vec<f64> {
        let mut s = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let mut next = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        (0..n)
            .map(|_| {
                let (u, v) = (next(), next());
                (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
            })
            .collect()
    }

    fn model(n: usize, sigma_m: f32) -> ErrorModel {
        ErrorModel {
            sigma_model_m: vec![sigma_m; n * n],
            slope: vec![0.0; n * n],
            class_upper: [f32::INFINITY; SLOPE_CLASSES],
            local_m2: vec![sigma_m * sigma_m; n * n],
            gradient: (vec![0.0; n * n], vec![0.0; n * n]),
            gradient_to: (vec![0.0; n * n], vec![0.0; n * n]),
            horizontal_m2: 0.0,
            common_m2: 0.0,
        }
    }

    fn spec(n: usize) -> GridSpec {
        GridSpec::at_origin(n, n, 0.05)
    }

    fn settings() -> Settings {
        Settings {
            scales_m: vec![0.25, 0.5, 1.0],
            alpha: 0.05,
            power: 0.95,
            calibration_quantile: 0.8,
            z_cell: 1.96,
            local_cells: 5,
            mdc: true,
            sharp: false,
        }
    }

    fn run(change: &[f32], n: usize, sigma_m: f32) -> Multiscale {
        run_with(change, n, sigma_m, &settings())
    }

    fn run_with(change: &[f32], n: usize, sigma_m: f32, settings: &Settings) -> Multiscale {
        let m = model(n, sigma_m);
        let vg = Variogram {
            nugget_m2: f64::from(sigma_m * sigma_m),
            correlated_m2: 0.0,
            range_m: 0.0,
            pairs: 1,
        };
        let cell_class = vec![0.0f32; n * n];
        let sigma = vec![sigma_m; n * n];
        multiscale(
            &Inputs {
                change,
                sigma: &sigma,
                cell_class: &cell_class,
                model: &m,
                k: &[1.0; SLOPE_CLASSES],
                spec: &spec(n),
                variogram: &vg,
            },
            settings,
        )
    }

    /// Pure noise, a 3 cm square scour and the fixtures of [`run`].
    fn scour(n: usize, sigma_m: f32) -> Vec<f32> {
        let e = normals(n * n, 7);
        (0..n * n)
            .map(|i| {
                let (r, c) = (i / n, i % n);
                let dip = if (30..70).contains(&r) && (30..70).contains(&c) {
                    -0.03
                } else {
                    0.0
                };
                e[i] as f32 * sigma_m + dip
            })
            .collect()
    }

    fn vg(sigma_m: f32) -> Variogram {
        Variogram {
            nugget_m2: f64::from(sigma_m * sigma_m),
            correlated_m2: 0.0,
            range_m: 0.0,
            pairs: 1,
        }
    }

    #[test]
    fn shared_sums_give_the_same_result_as_fresh_ones() {
        let (n, sigma_m) = (100, 0.015);
        let change = scour(n, sigma_m);
        let m = model(n, sigma_m);
        let sums = Sums::new(&change, &m, &[1.0; SLOPE_CLASSES], &spec(n));
        let (cell_class, sigma) = (vec![0.0f32; n * n], vec![sigma_m; n * n]);
        for v in [vg(sigma_m), vg(2.0 * sigma_m)] {
            let inputs = Inputs {
                change: &change,
                sigma: &sigma,
                cell_class: &cell_class,
                model: &m,
                k: &[1.0; SLOPE_CLASSES],
                spec: &spec(n),
                variogram: &v,
            };
            assert_eq!(
                multiscale_with(&sums, &inputs, &settings()),
                multiscale(&inputs, &settings())
            );
        }
    }

    #[test]
    fn a_pass_has_one_threshold_per_kept_scale() {
        let n = 100;
        let change = scour(n, 0.015);
        let m = model(n, 0.015);
        let sums = Sums::new(&change, &m, &[1.0; SLOPE_CLASSES], &spec(n));
        let mut s = settings();
        s.scales_m.push(50.0); // beyond the lattice: dropped
        let pass = Pass::new(&sums, &vg(0.015), &spec(n), &s);
        assert_eq!(pass.scales.len(), 3);
        assert_eq!(pass.z.len(), 3);
        assert!(pass.scales.iter().all(|t| !t.blocks.is_empty()));
        assert!(pass.z.windows(2).all(|z| z[0] > z[1]), "{:?}", pass.z);
    }

    #[test]
    fn detection_flags_the_scour_and_keeps_the_cell_classes() {
        let n = 100;
        let change = scour(n, 0.015);
        let m = model(n, 0.015);
        let sums = Sums::new(&change, &m, &[1.0; SLOPE_CLASSES], &spec(n));
        let pass = Pass::new(&sums, &vg(0.015), &spec(n), &settings());
        let mut cell_class = vec![0.0f32; n * n];
        cell_class[0] = 1.0;
        let found = detect(&pass, &change, &cell_class, &settings());
        assert_eq!(found.class[0], 1.0);
        assert_eq!(found.class[50 * n + 50], -1.0);
        assert_eq!(found.flags.len(), 3);
        assert!(found.significant.iter().any(|&k| k > 0));
        assert_eq!(found.factors.len(), 3);
    }

    #[test]
    fn scale_tests_without_mdc_leave_the_maps_empty() {
        let n = 100;
        let change = scour(n, 0.015);
        let m = model(n, 0.015);
        let sums = Sums::new(&change, &m, &[1.0; SLOPE_CLASSES], &spec(n));
        let pass = Pass::new(&sums, &vg(0.015), &spec(n), &settings());
        let found = detect(&pass, &change, &vec![0.0; n * n], &settings());
        let ok = vec![true; n * n];
        let (maps, tests) = scale_tests(&pass, &found, &ok, &settings());
        assert!(maps.iter().all(|m| m.len() == n * n));
        assert!(tests[0].detected_at_mdc.is_finite());
        let quick = Settings {
            mdc: false,
            ..settings()
        };
        let (maps, quick_tests) = scale_tests(&pass, &found, &ok, &quick);
        assert!(maps.iter().all(|m| m.is_empty()));
        assert!(quick_tests[0].detected_at_mdc.is_nan());
        assert_eq!(quick_tests[0].flagged_cells, tests[0].flagged_cells);
    }

    #[test]
    fn bonferroni_threshold_matches_the_normal_table() {
        assert!((two_sided_z(0.05) - 1.959_964).abs() < 1e-5);
        // α = 1e-6 two-sided: z = 4.8916.
        assert!((two_sided_z(1e-6) - 4.891_638).abs() < 1e-4);
        // At μ = z: one half, plus the far tail Φ(−2z) = 4.4e-5.
        assert!((detection_probability(1.959_964, 1.959_964) - 0.500_044).abs() < 1e-5);
    }

    #[test]
    fn broad_subtle_change_is_found_that_no_cell_shows_and_noise_is_not_flagged() {
        // White noise of σ = 1.5 cm per cell and a 1.5 cm-deep, 2 × 2 m scour: 1σ per cell.
        let n = 160;
        let noise = normals(n * n, 3);
        let inside = |i: usize| (40..80).contains(&(i / n)) && (60..100).contains(&(i % n));
        let change: Vec<f32> = (0..n * n)
            .map(|i| (0.015 * noise[i]) as f32 - if inside(i) { 0.015 } else { 0.0 })
            .collect();
        let r = run(&change, n, 0.015);
        let (mut hit, mut inner, mut false_flags, mut outer) = (0, 0, 0, 0);
        for i in 0..n * n {
            let (row, col) = (i / n, i % n);
            // Cells more than 10 cells outside the scour count as stable.
            let far = !(30..90).contains(&row) || !(50..110).contains(&col);
            if inside(i) {
                inner += 1;
                hit += usize::from(r.class[i] == -1.0);
            } else if far {
                outer += 1;
                false_flags += usize::from(r.class[i] != 0.0);
            }
        }
        let hit = hit as f64 / inner as f64;
        let false_rate = false_flags as f64 / outer as f64;
        assert!(hit > 0.8, "scour found in {hit}");
        assert!(false_rate < 0.002, "false {false_rate}");
        // Calibrated on white noise with the right σ: factors near 1; the MDC at 1 m is
        // (z + 1.645) σ / 20.
        let t = &r.tests[2];
        assert!((t.calibration - 1.0).abs() < 0.15, "{t:?}");
        let want = (t.z_threshold + 1.645) * t.calibration * 0.015 / 20.0;
        assert!((t.mdc_median_m - want).abs() < 0.1 * want, "{t:?}");
    }

    /// 200 × 200 cells of white noise, σ 1 cm.
    fn white_noise() -> (usize, Vec<f32>) {
        let n = 200;
        let change = normals(n * n, 11)
            .iter()
            .map(|v| (0.01 * v) as f32)
            .collect();
        (n, change)
    }

    #[test]
    fn injection_at_the_mdc_is_detected_at_the_power() {
        let (n, change) = white_noise();
        let r = run(&change, n, 0.01);
        for t in &r.tests {
            assert!(
                (t.detected_at_mdc - 0.95).abs() < 0.04,
                "scale {}: {}",
                t.scale_m,
                t.detected_at_mdc
            );
            assert!(
                (t.detected_at_half_mdc - t.expected_at_half_mdc).abs() < 0.05,
                "scale {}: {} vs {}",
                t.scale_m,
                t.detected_at_half_mdc,
                t.expected_at_half_mdc
            );
        }
        // Pure noise: nothing flagged at any scale (family-wise α = 5 %).
        assert!(r.class.iter().all(|c| *c == 0.0));
    }

    #[test]
    fn the_upper_bound_level_shrinks_with_more_blocks() {
        assert_eq!(upper_quantile_level(0.8, 100, 0.0), 0.8);
        // 400 half-overlapping blocks count as 100: 0.8 + 1.645 · √(0.16 / 100).
        let l = upper_quantile_level(0.8, 400, 1.644_853_6);
        assert!((l - (0.8 + 1.644_853_6 * 0.04)).abs() < 1e-12);
        assert!(upper_quantile_level(0.8, 40_000, 1.645) < l);
        assert_eq!(upper_quantile_level(0.8, 1, 10.0), 0.99);
    }

    #[test]
    fn sharp_mdc_flags_half_the_mdc_at_most_one_minus_the_power() {
        let (n, change) = white_noise();
        // Without the floor the coarse scales' Bonferroni z is below 4.93, and half their MDC
        // is flagged more than 5 % of the time.
        let loose = run(&change, n, 0.01);
        assert!(loose.tests.iter().any(|t| t.z_threshold < 4.9));
        assert!(loose.tests.iter().any(|t| t.expected_at_half_mdc > 0.06));
        let sharp = Settings {
            sharp: true,
            ..settings()
        };
        let r = run_with(&change, n, 0.01, &sharp);
        assert!((sharp_mdc_z(0.95) - 4.934_561).abs() < 1e-5);
        for (t, l) in r.tests.iter().zip(&loose.tests) {
            assert!(t.z_threshold >= sharp_mdc_z(0.95) - 1e-12, "{t:?}");
            assert!(t.expected_at_half_mdc <= 0.05 + 1e-9, "{t:?}");
            // The factor at its upper bound: never below the point estimate, so both rates
            // keep a margin.
            assert!(t.calibration >= l.calibration, "{t:?} {l:?}");
            assert!(t.detected_at_half_mdc <= 0.05, "{t:?}");
            assert!(t.detected_at_mdc >= 0.95, "{t:?}");
        }
    }

    #[test]
    fn block_widths_round_and_drop_scales_off_the_lattice() {
        // 0.5 m cells: 0.4 m → 1 cell (too small), 1.2 m → 2, 5.1 m → 10, 60 m → 120 (> 100).
        assert_eq!(block_widths(&[0.4, 1.2, 5.1, 60.0], 0.5, 100), vec![2, 10]);
        assert!(block_widths(&[], 0.5, 100).is_empty());
    }

    #[test]
    fn thresholds_split_alpha_over_scales_and_blocks() {
        let z = thresholds(0.05, &[1, 4, 0], 0.0);
        assert_eq!(z.len(), 3);
        assert_eq!(z[0], two_sided_z(0.05 / 3.0));
        assert_eq!(z[1], two_sided_z(0.05 / 12.0));
        // No blocks counts as one.
        assert_eq!(z[2], z[0]);
        assert!(z[1] > z[0]);
        assert!((thresholds(0.05, &[1], 0.0)[0] - 1.959_964).abs() < 1e-5);
        // The floor lifts the low thresholds only.
        let floored = thresholds(0.05, &[1, 1_000_000], 4.0);
        assert_eq!(floored[0], 4.0);
        assert_eq!(floored[1], two_sided_z(0.05 / 2e6));
    }
}
