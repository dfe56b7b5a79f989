//! [`Binner`]: the cell of a NED sounding on a projected grid, and the acceptance test shared by
//! the gridding, the consistency metric and the point cloud.

use crate::projection::ProjectedFrame;
use crate::soundings::Soundings;
use seachange_core::grid::GridSpec;

/// Maps NED soundings to cells of a projected grid.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Binner {
    a: [f64; 6],
    x0: f64,
    y0: f64,
    inv: f64,
    cols: usize,
    cols_f: f64,
    rows_f: f64,
}

impl Binner {
    pub(crate) fn new(frame: &ProjectedFrame, spec: &GridSpec) -> Self {
        Binner {
            a: frame.affine,
            x0: spec.east0_m,
            y0: spec.north0_m,
            inv: 1.0 / spec.cell_m,
            cols: spec.cols,
            cols_f: spec.cols as f64,
            rows_f: spec.rows as f64,
        }
    }

    /// Fractional row of a sounding (may be out of range or NaN).
    #[inline(always)]
    pub(crate) fn frow(&self, n: f64, e: f64) -> f64 {
        (self.a[3] + self.a[4] * n + self.a[5] * e - self.y0) * self.inv
    }

    /// Fractional column of a sounding.
    #[inline(always)]
    pub(crate) fn fcol(&self, n: f64, e: f64) -> f64 {
        (self.a[0] + self.a[1] * n + self.a[2] * e - self.x0) * self.inv
    }

    /// Row of a sounding if it lies in rows `[r0, r1)`, and its column; `None` otherwise.
    #[inline(always)]
    pub(crate) fn cell_in(&self, n: f64, e: f64, r0: f64, r1: f64) -> Option<(usize, usize)> {
        let fr = self.frow(n, e);
        if !(fr >= r0 && fr < r1 && fr < self.rows_f) {
            return None;
        }
        let fc = self.fcol(n, e);
        if !(fc >= 0.0 && fc < self.cols_f) {
            return None;
        }
        // Both are ≥ 0 and finite: truncation is floor.
        Some((fr as usize, fc as usize))
    }

    /// True when [`super::grid_soundings_on`] counts the sounding: the acceptance test of `keys_of`
    /// over all rows (inside the grid, depth accepted by `depth_ok`).
    #[inline(always)]
    pub(crate) fn gridded(&self, n: f64, e: f64, d: f64) -> bool {
        let fr = self.frow(n, e);
        let fc = self.fcol(n, e);
        (fr >= 0.0) & (fr < self.rows_f) & (fc >= 0.0) & (fc < self.cols_f) & depth_ok(d)
    }

    pub(crate) fn cols(&self) -> usize {
        self.cols
    }
}

/// Cell keys (relative to row `r0`) of soundings `lo..hi`, `u32::MAX` for those outside rows
/// `[r0, r1)` or with a depth rejected by `depth_ok`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(super) fn keys_of(
    pts: &Soundings,
    b: &Binner,
    lo: usize,
    hi: usize,
    r0: usize,
    r1: usize,
    out: &mut [u32],
) {
    let (r0f, r1f) = (r0 as f64, r1 as f64);
    let cols = b.cols() as u32;
    let r0u = r0 as u32;
    let (north, east, down) = (
        &pts.north_m[lo..hi],
        &pts.east_m[lo..hi],
        &pts.down_m[lo..hi],
    );
    for (((o, &n), &e), &d) in out.iter_mut().zip(north).zip(east).zip(down) {
        let fr = b.frow(n, e);
        let fc = b.fcol(n, e);
        let ok = (fr >= r0f) & (fr < r1f) & (fc >= 0.0) & (fc < b.cols_f) & depth_ok(d);
        // Saturating casts: NaN → 0, harmless because `ok` is false then.
        let k = (fr as u32)
            .wrapping_sub(r0u)
            .wrapping_mul(cols)
            .wrapping_add(fc as u32);
        *o = if ok { k } else { u32::MAX };
    }
}

/// Depths accepted for gridding: finite and within the f32 range (outputs are f32).
#[inline(always)]
pub(crate) fn depth_ok(d: f64) -> bool {
    d.abs() <= f64::from(f32::MAX)
}
