//! The merge's relative σ against truth: each merged session pair's difference of mean
//! navigation errors (`evaluate::relative_offsets`) scored against the pair's relative
//! covariance in `merge/relative.csv`:
//!
//! ```text
//! NEES_h = eᵀ Σ⁻¹ e / 2      e = (ē_b − ē_a) north/east, Σ its 2 × 2 relative covariance
//! z_v    = |b̄_b − b̄_a| / σ_down     (the depth-bias difference's error in σ)
//! ```
//!
//! NEES_h averages to 1 and |z_v| ≤ 3 in 99.7 % of pairs when the merge's relative σ is
//! calibrated.

use crate::evaluate::RelativeOffset;
use seachange_core::csv_columns::{number, read_csv_columns};
use seachange_core::methods::MERGED;
use std::path::Path;

/// Fill `horizontal_nees` and `vertical_z` of the merged rows of `rel` from
/// `<out>/merge/relative.csv`; rows without a match (or without the file) keep null.
pub fn attach_relative_sigma(rel: &mut [RelativeOffset], out_dir: &Path) {
    use seachange_core::layout::merge_relative as r;
    let Ok(rows) = read_csv_columns(
        &out_dir.join("merge").join(r::FILE),
        &[
            r::SESSION_A,
            r::SESSION_B,
            r::SIGMA_NORTH_M,
            r::SIGMA_EAST_M,
            r::COV_NORTH_EAST_M2,
            r::SIGMA_DOWN_M,
        ],
    ) else {
        return;
    };
    for r in rel.iter_mut().filter(|r| r.method == MERGED.name) {
        let Some(row) = rows
            .iter()
            .find(|row| (row[0] == r.a && row[1] == r.b) || (row[0] == r.b && row[1] == r.a))
        else {
            continue;
        };
        let (sn, se, cne, sd) = (
            number(&row[2]),
            number(&row[3]),
            number(&row[4]),
            number(&row[5]),
        );
        r.horizontal_nees = horizontal_nees(r.error_ned_m, sn, se, cne);
        r.vertical_z = (sd > 0.0).then(|| r.error_ned_m[2].abs() / sd);
    }
}

/// `eᵀ Σ⁻¹ e / 2` for Σ = [[σₙ², c], [c, σₑ²]]; `None` when Σ is not positive definite.
pub fn horizontal_nees(e: [f64; 3], sigma_n: f64, sigma_e: f64, cov_ne: f64) -> Option<f64> {
    let (a, b, d) = (sigma_n * sigma_n, cov_ne, sigma_e * sigma_e);
    let det = a * d - b * b;
    if det.is_nan() || det <= 0.0 || a.is_nan() || a <= 0.0 {
        return None;
    }
    let q = (d * e[0] * e[0] - 2.0 * b * e[0] * e[1] + a * e[1] * e[1]) / det;
    Some(q / 2.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nees_by_hand() {
        // Diagonal: (0.02/0.01)² + (0.03/0.03)² = 5, halved.
        assert!((horizontal_nees([0.02, 0.03, 0.0], 0.01, 0.03, 0.0).unwrap() - 2.5).abs() < 1e-12);
        // Correlated: Σ = [[2, 1], [1, 2]], e = (1, 1): eᵀΣ⁻¹e = 2/3.
        let s = 2f64.sqrt();
        assert!((horizontal_nees([1.0, 1.0, 0.0], s, s, 1.0).unwrap() - 1.0 / 3.0).abs() < 1e-12);
        assert!(horizontal_nees([1.0, 1.0, 0.0], 1.0, 1.0, 1.0).is_none());
    }

    #[test]
    fn merged_rows_take_their_pair_from_the_file_in_either_order() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::create_dir_all(dir.path().join("merge")).unwrap();
        std::fs::write(
            dir.path().join("merge/relative.csv"),
            "session_a,session_b,sigma_north_m,sigma_east_m,cov_north_east_m2,sigma_down_m,sigma_heading_deg\na,b,0.01,0.02,0,0.002,0.1\n",
        )
        .unwrap();
        let row = |method: &str, a: &str, b: &str| RelativeOffset {
            method: method.into(),
            a: a.into(),
            b: b.into(),
            horizontal_m: 0.0,
            vertical_m: 0.003,
            error_ned_m: [0.01, 0.02, -0.003],
            horizontal_nees: None,
            vertical_z: None,
            overlap_horizontal_m: None,
            overlap_error_ne_m: None,
            overlap_pings: None,
        };
        let mut rel = vec![row("merged", "b", "a"), row("dr", "a", "b")];
        attach_relative_sigma(&mut rel, dir.path());
        assert!((rel[0].horizontal_nees.unwrap() - 1.0).abs() < 1e-12);
        assert!((rel[0].vertical_z.unwrap() - 1.5).abs() < 1e-12);
        assert!(rel[1].horizontal_nees.is_none() && rel[1].vertical_z.is_none());
    }
}
