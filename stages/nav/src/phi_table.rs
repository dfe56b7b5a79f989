//! The diagonal of Φ against the SLAM-interval length: how far each state's information is
//! relative (Φᵢᵢ ≈ 1: the factor only links consecutive states) or absolute (Φᵢᵢ → 0: the
//! interval's measurements determine the state on their own).

use crate::factors::conditional_chain;
use crate::filter::prepare;
use crate::{NavError, NavParams};
use seachange_core::geodesy::LocalFrame;
use seachange_core::state::{DIM, NAMES};
use seachange_survey::Bundle;
use std::fmt::Write as _;

/// One row: the median diagonal of Φ over all factors of one interval length.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PhiRow {
    /// Interval length, s.
    pub interval_s: f64,
    /// Number of factors it is the median of.
    pub factors: usize,
    /// Median Φᵢᵢ per state.
    pub phi_diagonal: [f64; DIM],
}

/// The table.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct PhiTable {
    /// Rows by increasing interval.
    pub rows: Vec<PhiRow>,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    match n {
        0 => f64::NAN,
        _ if n % 2 == 1 => v[n / 2],
        _ => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

/// Build the table over the whole dive for each interval length (intervals longer than the
/// dive are skipped).
pub fn phi_table(
    bundle: &Bundle,
    frame: &LocalFrame,
    params: &NavParams,
    intervals_s: &[f64],
) -> Result<PhiTable, NavError> {
    let prep = prepare(bundle, frame, params, false, [0.0; 2])?;
    let mut t_end = prep.t0;
    for s in [
        bundle.attitude.time_s.last(),
        bundle.dvl.time_s.last(),
        prep.depth.time_s.last(),
    ]
    .into_iter()
    .flatten()
    {
        t_end = t_end.max(*s);
    }
    let mut sorted: Vec<f64> = intervals_s.to_vec();
    sorted.sort_by(|a, b| a.total_cmp(b));
    let mut table = PhiTable::default();
    for &len in &sorted {
        if len.is_nan() || len <= 0.0 || prep.t0 + len > t_end {
            continue;
        }
        let k = ((t_end - prep.t0) / len).floor() as usize;
        let times: Vec<f64> = (0..=k).map(|i| prep.t0 + i as f64 * len).collect();
        let chain = conditional_chain(bundle, frame, params, &times)?;
        let mut diag = [0.0; DIM];
        for (i, d) in diag.iter_mut().enumerate() {
            *d = median(chain.factors.iter().map(|f| f.phi[(i, i)]).collect());
        }
        table.rows.push(PhiRow {
            interval_s: len,
            factors: chain.factors.len(),
            phi_diagonal: diag,
        });
    }
    Ok(table)
}

impl PhiTable {
    /// Figure-ready CSV: `interval_s,factors,phi_north_m,…` (one column per state).
    pub fn to_csv(&self) -> String {
        let mut s = String::from("interval_s,factors");
        for n in NAMES {
            let _ = write!(s, ",phi_{n}");
        }
        s.push('\n');
        for r in &self.rows {
            let _ = write!(s, "{},{}", r.interval_s, r.factors);
            for v in r.phi_diagonal {
                let _ = write!(s, ",{v:.6}");
            }
            s.push('\n');
        }
        s
    }

    /// Markdown table (for docs and the report).
    pub fn to_markdown(&self) -> String {
        let mut s = String::from("| interval (s) |");
        for n in NAMES {
            let _ = write!(s, " {n} |");
        }
        s.push_str("\n|---|");
        for _ in NAMES {
            s.push_str("---|");
        }
        s.push('\n');
        for r in &self.rows {
            let _ = write!(s, "| {} |", r.interval_s);
            for v in r.phi_diagonal {
                let _ = write!(s, " {v:.3} |");
            }
            s.push('\n');
        }
        s
    }
}
