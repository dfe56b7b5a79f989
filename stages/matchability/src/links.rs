//! The residual σ of a session's registrations, from the slam stage's `links.csv`.

use crate::MatchabilityError;
use seachange_core::csv_columns::read_csv_columns;
use seachange_core::layout::slam_links::{ACCEPTED, RESIDUAL_RMS_M};
use seachange_core::robust::median;
use std::path::Path;

/// Median `residual_rms_m` of the accepted links in `links.csv` and how many there are
/// (`None` for the median without an accepted link with a finite residual).
pub fn accepted_residual_rms(path: &Path) -> Result<(Option<f64>, usize), MatchabilityError> {
    let rows =
        read_csv_columns(path, &[ACCEPTED, RESIDUAL_RMS_M]).map_err(MatchabilityError::Input)?;
    let mut residuals = Vec::new();
    for (i, row) in rows.iter().enumerate() {
        let (accepted, residual) = (row[0].trim(), row[1].trim());
        let r: f64 = residual.parse().map_err(|_| {
            MatchabilityError::Input(format!(
                "{}:{}: {RESIDUAL_RMS_M} = `{residual}` is not a number",
                path.display(),
                i + 2
            ))
        })?;
        if accepted == "1" && r.is_finite() {
            residuals.push(r);
        }
    }
    let n = residuals.len();
    Ok(((n > 0).then(|| median(residuals)), n))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_of_accepted_links() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("links.csv");
        std::fs::write(
            &p,
            "a,b,accepted,reason,residual_rms_m,x_m\n0,1,1,accepted,0.012,1\n0,2,0,ambiguous,0.5,inf\n1,2,1,accepted,0.016,NaN\n2,3,1,accepted,0.014,0\n",
        )
        .unwrap();
        let (m, n) = accepted_residual_rms(&p).unwrap();
        assert_eq!((m, n), (Some(0.014), 3));
        std::fs::write(&p, "a,b,accepted,residual_rms_m\n0,1,1,small\n").unwrap();
        let e = accepted_residual_rms(&p).unwrap_err().to_string();
        assert!(e.contains("links.csv:2"), "{e}");
        assert!(accepted_residual_rms(&dir.path().join("none.csv")).is_err());
    }
}
