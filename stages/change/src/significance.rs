//! Which cells changed: probabilistic thresholding, Bayesian spatial coherence and a minimum
//! patch area (after Wheaton et al. 2010, the method of GCD).
//!
//! ```text
//! z = Δ / σ_Δ
//! p(C)   = 2 Φ(|z|) − 1                      prior probability that the change is real
//! f      = same-sign neighbours / valid neighbours in a w × w window
//! p(E|C) = 0.1 + 0.8 · clamp((f − f_lo)/(f_hi − f_lo), 0, 1)   coherence likelihood
//! p(C|E) = p(C) p(E|C) / ( p(C) p(E|C) + (1 − p(C)) (1 − p(E|C)) )
//! ```
//!
//! A cell is significant when `p(C|E) ≥ confidence`; significant cells of one sign are grouped
//! into 8-connected patches and patches smaller than `min_area_m2` are cleared, unless a patch
//! holds at least [`MIN_STRONG_CELLS`] *strong* cells, `|z| ≥ z_s = Φ⁻¹(1 − α_s / (2N))` over
//! the N compared cells (α_s = `strong_cell_alpha`): by Bonferroni, on stable ground such a
//! cell turns up anywhere in the map with probability ≤ α_s, so a small object that is there
//! (a dropped stone, a recovered artefact, a sandbag) is change however small its patch. The
//! result is −1 (lowering), 0 (no detectable change), +1 (raising); NaN where either map is
//! empty.
//! The per-cell test alone (`|z| ≥ Φ⁻¹((1 + confidence)/2)`) is kept for the calibration
//! statistics, which are taken before the coherence filter.

use seachange_core::grid::GridSpec;
use seachange_core::robust::{normal_cdf, normal_quantile};
use seachange_core::summed_area::SummedArea;

/// The coherence filter's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Coherence {
    /// Window side, cells (odd).
    pub window_cells: usize,
    /// f at or below which p(E|C) = 0.1.
    pub low: f64,
    /// f at or above which p(E|C) = 0.9.
    pub high: f64,
}

/// The outcome per cell.
#[derive(Debug, Clone, PartialEq)]
pub struct Significance {
    /// Posterior probability of real change (NaN where not compared).
    pub probability: Vec<f32>,
    /// −1, 0, +1 (NaN where not compared).
    pub class: Vec<f32>,
    /// Cells beyond the per-cell threshold, before coherence and area filters.
    pub per_cell: Vec<bool>,
    /// What the strong-cell test kept below the minimum area.
    pub strong: StrongKept,
}

/// The patches below the minimum area that the strong-cell test kept.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StrongKept {
    /// The strong-cell threshold |Δ|/σ_Δ (∞ when the test is off).
    pub z_threshold: f64,
    /// Patches kept.
    pub patches: usize,
    /// Their cells.
    pub cells: usize,
}

/// The two-sided z threshold of `confidence` (also: the |z| quantile q of a unit normal).
pub fn z_threshold(confidence: f64) -> f64 {
    normal_quantile(0.5 * (1.0 + confidence))
}

/// Strong cells a patch below the minimum area needs to be kept (one cell alone may be a
/// sounding blunder; an object under a 5 cm grid covers several cells, since the beam
/// footprint does).
pub const MIN_STRONG_CELLS: usize = 2;

/// The patch filter: the minimum area, and the strong-cell test that overrides it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Patches {
    /// Smallest patch kept, m².
    pub min_area_m2: f64,
    /// Family-wise false-alarm probability of the strong-cell test (0: off).
    pub strong_alpha: f64,
}

impl Patches {
    /// The minimum area alone.
    pub fn area(min_area_m2: f64) -> Self {
        Patches {
            min_area_m2,
            strong_alpha: 0.0,
        }
    }

    /// The strong-cell threshold over `n` compared cells (∞ when off or none).
    pub fn strong_z(&self, n: usize) -> f64 {
        if self.strong_alpha > 0.0 && n > 0 {
            two_sided_z(self.strong_alpha / n as f64)
        } else {
            f64::INFINITY
        }
    }
}

/// The same threshold given the total tail probability `alpha` = 1 − confidence, from the
/// lower tail so that it stays accurate for family-wise α split over 10⁵ tests.
pub fn two_sided_z(alpha: f64) -> f64 {
    -normal_quantile(0.5 * alpha)
}

fn likelihood(f: f64, c: &Coherence) -> f64 {
    0.1 + 0.8 * ((f - c.low) / (c.high - c.low)).clamp(0.0, 1.0)
}

/// Same-sign neighbour fraction of every cell (NaN where `change` is NaN or has no valid
/// neighbour), by summed-area tables of the positive and valid indicators. It depends on Δ
/// alone, so tests of one Δ with several σ share it ([`significance_with_fraction`]).
pub fn same_sign_fraction(change: &[f32], spec: &GridSpec, window: usize) -> Vec<f64> {
    let (rows, cols) = (spec.rows, spec.cols);
    let indicator = |b: bool| f64::from(u8::from(b));
    let pos = SummedArea::new(rows, cols, |i| {
        indicator(change[i].is_finite() && change[i] > 0.0)
    });
    let valid = SummedArea::new(rows, cols, |i| indicator(change[i].is_finite()));
    let half = window / 2;
    let mut out = vec![f64::NAN; rows * cols];
    for r in 0..rows {
        let (r0, r1) = (r.saturating_sub(half), (r + half + 1).min(rows));
        for c in 0..cols {
            let d = change[r * cols + c];
            if !d.is_finite() {
                continue;
            }
            let (c0, c1) = (c.saturating_sub(half), (c + half + 1).min(cols));
            let n_valid = valid.sum(r0, c0, r1, c1) - 1.0;
            let n_pos = pos.sum(r0, c0, r1, c1) - indicator(d > 0.0);
            if n_valid < 0.5 {
                continue;
            }
            let same = if d > 0.0 { n_pos } else { n_valid - n_pos };
            out[r * cols + c] = same / n_valid;
        }
    }
    out
}

/// Clear 8-connected same-sign patches of `class` smaller than `min_cells` that hold fewer
/// than [`MIN_STRONG_CELLS`] cells marked in `strong`. Returns the patches (and their cells)
/// kept below `min_cells` because of their strong cells.
fn drop_small_patches(
    class: &mut [f32],
    strong: &[bool],
    spec: &GridSpec,
    min_cells: usize,
) -> (usize, usize) {
    let mut kept = (0, 0);
    let (rows, cols) = (spec.rows, spec.cols);
    let mut seen = vec![false; class.len()];
    let mut stack = Vec::new();
    let mut patch = Vec::new();
    for start in 0..class.len() {
        let s = class[start];
        if seen[start] || !(s == 1.0 || s == -1.0) {
            continue;
        }
        seen[start] = true;
        stack.push(start);
        patch.clear();
        while let Some(k) = stack.pop() {
            patch.push(k);
            let (r, c) = ((k / cols) as isize, (k % cols) as isize);
            for dr in -1..=1isize {
                for dc in -1..=1isize {
                    let (rr, cc) = (r + dr, c + dc);
                    if rr < 0 || cc < 0 || rr >= rows as isize || cc >= cols as isize {
                        continue;
                    }
                    let j = rr as usize * cols + cc as usize;
                    if !seen[j] && class[j] == s {
                        seen[j] = true;
                        stack.push(j);
                    }
                }
            }
        }
        if patch.len() >= min_cells {
            continue;
        }
        if patch.iter().filter(|&&k| strong[k]).count() >= MIN_STRONG_CELLS {
            kept = (kept.0 + 1, kept.1 + patch.len());
        } else {
            for &k in &patch {
                class[k] = 0.0;
            }
        }
    }
    kept
}

/// A cell the test can judge: finite Δ and a finite, positive σ_Δ.
fn comparable(change: f32, sigma: f32) -> bool {
    change.is_finite() && sigma.is_finite() && sigma > 0.0
}

/// Classify every cell of `change` with σ `sigma`.
pub fn significance(
    change: &[f32],
    sigma: &[f32],
    spec: &GridSpec,
    confidence: f64,
    coherence: &Coherence,
    patches: Patches,
) -> Significance {
    let frac = same_sign_fraction(change, spec, coherence.window_cells);
    significance_with_fraction(change, sigma, &frac, spec, confidence, coherence, patches)
}

/// [`significance`] given the same-sign fractions `frac` of `change` (from
/// [`same_sign_fraction`] with `coherence.window_cells`).
pub fn significance_with_fraction(
    change: &[f32],
    sigma: &[f32],
    frac: &[f64],
    spec: &GridSpec,
    confidence: f64,
    coherence: &Coherence,
    patches: Patches,
) -> Significance {
    let z_thr = z_threshold(confidence);
    let n = change.len();
    let compared = change
        .iter()
        .zip(sigma)
        .filter(|&(&d, &s)| comparable(d, s))
        .count();
    let z_strong = patches.strong_z(compared);
    let mut probability = vec![f32::NAN; n];
    let mut class = vec![f32::NAN; n];
    let mut per_cell = vec![false; n];
    let mut strong = vec![false; n];
    for i in 0..n {
        if !comparable(change[i], sigma[i]) {
            continue;
        }
        let (d, s) = (f64::from(change[i]), f64::from(sigma[i]));
        let z = d.abs() / s;
        per_cell[i] = z >= z_thr;
        strong[i] = z >= z_strong;
        let prior = (2.0 * normal_cdf(z) - 1.0).clamp(0.0, 1.0);
        let e = if frac[i].is_finite() {
            likelihood(frac[i], coherence)
        } else {
            0.1
        };
        let num = prior * e;
        let den = num + (1.0 - prior) * (1.0 - e);
        let post = if den > 0.0 { num / den } else { 0.0 };
        probability[i] = post as f32;
        class[i] = if post >= confidence {
            d.signum() as f32
        } else {
            0.0
        };
    }
    let min_cells = (patches.min_area_m2 / (spec.cell_m * spec.cell_m)).ceil() as usize;
    let (patches, cells) = drop_small_patches(&mut class, &strong, spec, min_cells);
    Significance {
        probability,
        class,
        per_cell,
        strong: StrongKept {
            z_threshold: z_strong,
            patches,
            cells,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(n: usize) -> GridSpec {
        GridSpec::at_origin(n, n, 0.05)
    }

    /// The default 5 × 5 coherence filter.
    fn gcd_coherence() -> Coherence {
        Coherence {
            window_cells: 5,
            low: 0.5,
            high: 0.85,
        }
    }

    #[test]
    fn threshold_matches_the_normal_table() {
        assert!((z_threshold(0.95) - 1.959_964).abs() < 1e-5);
    }

    #[test]
    fn same_sign_fraction_against_brute_force() {
        let s = spec(9);
        let change: Vec<f32> = (0..81)
            .map(|i| {
                if i % 7 == 3 {
                    f32::NAN
                } else {
                    ((i * 37 % 11) as f32) - 5.0
                }
            })
            .collect();
        let fast = same_sign_fraction(&change, &s, 5);
        for r in 0..9usize {
            for c in 0..9usize {
                let d = change[r * 9 + c];
                if !d.is_finite() {
                    assert!(fast[r * 9 + c].is_nan());
                    continue;
                }
                let (mut same, mut valid) = (0, 0);
                for rr in r.saturating_sub(2)..(r + 3).min(9) {
                    for cc in c.saturating_sub(2)..(c + 3).min(9) {
                        let v = change[rr * 9 + cc];
                        if (rr, cc) == (r, c) || !v.is_finite() {
                            continue;
                        }
                        valid += 1;
                        if (v > 0.0) == (d > 0.0) {
                            same += 1;
                        }
                    }
                }
                let want = f64::from(same) / f64::from(valid);
                assert!((fast[r * 9 + c] - want).abs() < 1e-12, "{r} {c}");
            }
        }
    }

    #[test]
    fn a_small_strong_object_survives_the_minimum_area_and_a_lone_spike_does_not() {
        let n = 80;
        let s = spec(n);
        // Mild ±0.5σ checkerboard noise, a 3 × 3-cell stone 10σ high (9 cells, below the
        // 20-cell minimum area) and a one-cell 10σ spike.
        let mut change: Vec<f32> = (0..n * n)
            .map(|i| {
                if (i / n + i % n) % 2 == 0 {
                    0.005
                } else {
                    -0.005
                }
            })
            .collect();
        for r in 40..43 {
            for c in 40..43 {
                change[r * n + c] = 0.1;
            }
        }
        change[10 * n + 10] = 0.1;
        let sigma = vec![0.01f32; n * n];
        let coh = gcd_coherence();
        let area = significance(&change, &sigma, &s, 0.95, &coh, Patches::area(0.05));
        assert_eq!(area.class[41 * n + 41], 0.0, "area filter alone clears it");
        let strong = Patches {
            min_area_m2: 0.05,
            strong_alpha: 0.05,
        };
        // z_s over 6 400 cells ≈ 4.6 < 10.
        assert!(strong.strong_z(n * n) < 5.0 && strong.strong_z(n * n) > 4.0);
        let sig = significance(&change, &sigma, &s, 0.95, &coh, strong);
        assert_eq!(sig.class[41 * n + 41], 1.0, "the stone is kept");
        assert_eq!((sig.strong.patches, sig.strong.cells), (1, 9));
        assert_eq!((area.strong.patches, area.strong.cells), (0, 0));
        assert_eq!(sig.class[10 * n + 10], 0.0, "a lone spike is not");
        let flagged = sig.class.iter().filter(|c| **c != 0.0).count();
        assert_eq!(flagged, 9, "only the stone");
        assert!(Patches::area(0.05).strong_z(100).is_infinite());
    }

    #[test]
    fn a_coherent_pit_is_found_and_isolated_spikes_are_not() {
        let n = 60;
        let s = spec(n);
        let mut change = vec![0.0f32; n * n];
        // Alternating ±0.5σ noise (no coherence) plus two isolated 3σ spikes.
        for (i, v) in change.iter_mut().enumerate() {
            *v = if (i / n + i % n) % 2 == 0 {
                0.005
            } else {
                -0.005
            };
        }
        change[5 * n + 5] = 0.03;
        change[50 * n + 9] = -0.03;
        // A 10 × 10-cell pit, 2 cm deep (2σ each: below a per-cell 95 % test alone at 1.96σ
        // only just; coherence carries it).
        for r in 20..30 {
            for c in 30..40 {
                change[r * n + c] = -0.02;
            }
        }
        let sigma = vec![0.01f32; n * n];
        let coh = gcd_coherence();
        let sig = significance(&change, &sigma, &s, 0.95, &coh, Patches::area(0.05));
        assert_eq!(sig.class[25 * n + 35], -1.0);
        assert_eq!(sig.class[5 * n + 5], 0.0);
        assert_eq!(sig.class[50 * n + 9], 0.0);
        let flagged_outside = (0..n * n)
            .filter(|&i| {
                let (r, c) = (i / n, i % n);
                !(20..30).contains(&r) || !(30..40).contains(&c)
            })
            .filter(|&i| sig.class[i] != 0.0)
            .count();
        assert_eq!(flagged_outside, 0);
    }
}
