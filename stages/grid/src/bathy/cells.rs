//! [`Cells`]: the per-cell accumulators of a tile (count, shifted sums, σ², min, max) and their
//! finishing into the statistics.

/// The six output arrays of a tile, used as its accumulators:
///
/// | array | during the scan | after [`Cells::finish`] |
/// |---|---|---|
/// | `count` | n | n |
/// | `min_depth_m` | K = min z (the shift) | min z |
/// | `max_depth_m` | max z | max z |
/// | `mean_depth_m` | S = Σ(zᵢ − K) | K + S/n |
/// | `std_m` | Q = Σ(zᵢ − K)² | √((Q − S²/n)/(n − 1)) |
/// | `uncertainty_m` | Σσᵢ² | max(√(Σσᵢ²/n), s) |
///
/// Shifting by the cell's own running minimum K keeps |zᵢ − K| at the size of the spread within
/// the cell, so single-precision sums lose nothing that matters (and Q − S²/n does not cancel),
/// whatever the absolute depth. When a new sounding lowers K by δ = K_old − K_new the sums are
/// re-shifted exactly: S += n·δ, Q += 2δ·S + n·δ² (branch-free; δ = 0 otherwise).
pub(super) struct Cells<'a> {
    pub(super) count: &'a mut [u32],
    pub(super) sum: &'a mut [f32],
    pub(super) sumsq: &'a mut [f32],
    pub(super) sig2: &'a mut [f32],
    pub(super) min: &'a mut [f32],
    pub(super) max: &'a mut [f32],
}

impl Cells<'_> {
    /// Add one sounding (depth `d`, 1-σ `s`) to cell `k`; false (ignored) if `k` is out of the
    /// tile.
    #[inline(always)]
    pub(super) fn add(&mut self, k: usize, d: f64, s: f32) -> bool {
        let (Some(c), Some(sum), Some(sq), Some(sig2), Some(mn), Some(mx)) = (
            self.count.get_mut(k),
            self.sum.get_mut(k),
            self.sumsq.get_mut(k),
            self.sig2.get_mut(k),
            self.min.get_mut(k),
            self.max.get_mut(k),
        ) else {
            return false;
        };
        let zf = d as f32;
        let first = *c == 0;
        let n = *c as f32;
        let k_old = *mn;
        let k_new = if first { zf } else { k_old.min(zf) };
        // First sounding: S = Q = n = 0, so the re-shift terms vanish whatever δ is.
        let delta = k_old - k_new;
        let w = (d - f64::from(k_new)) as f32;
        let s_old = *sum;
        *sum = s_old + n * delta + w;
        *sq += delta * (2.0 * s_old + n * delta) + w * w;
        *sig2 += s * s;
        *mn = k_new;
        *mx = if first { zf } else { mx.max(zf) };
        *c += 1;
        true
    }

    /// Turn the sums into the statistics in place (NaN for empty cells), in f64 from the f32
    /// sums. Branch-free: half the cells may be empty, unpredictably.
    pub(super) fn finish(&mut self) {
        let it = self
            .count
            .iter()
            .zip(self.sum.iter_mut())
            .zip(self.sumsq.iter_mut())
            .zip(self.sig2.iter_mut())
            .zip(self.min.iter_mut())
            .zip(self.max.iter_mut());
        for (((((&c, mean), sd), unc), mn), mx) in it {
            let n = f64::from(c.max(1));
            let (s, q) = (f64::from(*mean), f64::from(*sd));
            let var = ((q - s * s / n) / (n - 1.0).max(1.0)).max(0.0);
            let std = if c >= 2 { var.sqrt() } else { 0.0 };
            let m = (f64::from(*mn) + s / n) as f32;
            let u = (f64::from(*unc) / n).sqrt().max(std) as f32;
            let empty = c == 0;
            *mean = if empty { f32::NAN } else { m };
            *sd = if c >= 2 { std as f32 } else { f32::NAN };
            *unc = if empty { f32::NAN } else { u };
            *mn = if empty { f32::NAN } else { *mn };
            *mx = if empty { f32::NAN } else { *mx };
        }
    }
}
