//! Defensive readers for upstream artifacts: CSVs read by header name (extra columns
//! tolerated), navigation tables, corrections.

use crate::ReportError;
use std::path::{Path, PathBuf};

/// A CSV file read as text cells, addressed by header name.
#[derive(Debug, Clone, PartialEq)]
pub struct CsvTable {
    /// File it came from.
    pub path: PathBuf,
    /// Header names (trimmed).
    pub headers: Vec<String>,
    /// Rows of cells.
    pub rows: Vec<Vec<String>>,
}

impl CsvTable {
    /// Read a CSV with a header line. Ragged rows are kept (missing cells read as absent).
    pub fn read(path: &Path) -> Result<CsvTable, ReportError> {
        let mut r = csv::ReaderBuilder::new()
            .flexible(true)
            .trim(csv::Trim::All)
            .comment(Some(b'#'))
            .from_path(path)
            .map_err(|e| ReportError::Data {
                path: path.to_path_buf(),
                message: format!("cannot read: {e}"),
            })?;
        let headers: Vec<String> = r
            .headers()
            .map_err(|e| ReportError::Data {
                path: path.to_path_buf(),
                message: format!("header line: {e}"),
            })?
            .iter()
            .map(|h| h.trim().to_string())
            .collect();
        let mut rows = Vec::new();
        for (i, rec) in r.records().enumerate() {
            let rec = rec.map_err(|e| ReportError::Data {
                path: path.to_path_buf(),
                message: format!("line {}: {e}", i + 2),
            })?;
            rows.push(rec.iter().map(str::to_string).collect());
        }
        Ok(CsvTable {
            path: path.to_path_buf(),
            headers,
            rows,
        })
    }

    /// Index of the column named exactly `name` (case-insensitive).
    pub fn col(&self, name: &str) -> Option<usize> {
        self.headers
            .iter()
            .position(|h| h.eq_ignore_ascii_case(name))
    }

    /// Index of the first column whose name is one of `names`, else the first whose name
    /// contains every token of `tokens` (case-insensitive).
    pub fn col_like(&self, names: &[&str], tokens: &[&str]) -> Option<usize> {
        names.iter().find_map(|n| self.col(n)).or_else(|| {
            if tokens.is_empty() {
                return None;
            }
            self.headers.iter().position(|h| {
                let h = h.to_ascii_lowercase();
                tokens.iter().all(|t| h.contains(t))
            })
        })
    }

    /// The cell as a number.
    pub fn f64(&self, row: usize, col: usize) -> Option<f64> {
        self.rows
            .get(row)?
            .get(col)?
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
    }

    /// The cell as text.
    pub fn text(&self, row: usize, col: usize) -> Option<&str> {
        self.rows.get(row)?.get(col).map(String::as_str)
    }

    /// The cell as a boolean (`true/false`, `1/0`, `yes/no`, `accepted/rejected`).
    pub fn bool(&self, row: usize, col: usize) -> Option<bool> {
        match self.text(row, col)?.to_ascii_lowercase().as_str() {
            "true" | "1" | "yes" | "y" | "accepted" | "t" => Some(true),
            "false" | "0" | "no" | "n" | "rejected" | "f" => Some(false),
            _ => None,
        }
    }
}

/// Format a number to 4 significant digits for tables (integers as integers).
pub fn fmt_num(v: f64) -> String {
    if !v.is_finite() {
        return "–".into();
    }
    if v == v.trunc() && v.abs() < 1e12 {
        return format!("{}", v as i64);
    }
    let a = v.abs();
    if (1e-3..1e6).contains(&a) {
        let digits = (3 - a.log10().floor() as i32).max(0) as usize;
        let t = format!("{v:.digits$}");
        if t.contains('.') {
            t.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            t
        }
    } else if (1e6..1e15).contains(&a) {
        // Large values are usually times or projected coordinates: keep them exact to 0.01.
        let t = format!("{v:.2}");
        t.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        format!("{v:.3e}")
    }
}

/// A cell for display: numbers reformatted to 4 significant digits, text unchanged.
pub fn display_cell(s: &str) -> String {
    match s.parse::<f64>() {
        Ok(v) if s.contains('.') || s.contains('e') || s.contains('E') => fmt_num(v),
        _ => s.to_string(),
    }
}

/// Time series of the vertical corrections applied (`corrections.csv`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Corrections {
    /// Time, s.
    pub time_s: Vec<f64>,
    /// (name, values) per correction column present, in the file's order.
    pub columns: Vec<(String, Vec<f64>)>,
}

impl Corrections {
    /// From a CSV with a `time` column and any of `tide_m`, `barometric_m`, `density_m`,
    /// `lever_arm_m` (other columns, e.g. `depth_m`, are ignored).
    pub fn from_csv(t: &CsvTable) -> Result<Corrections, ReportError> {
        let tc = t
            .col_like(&["time", "time_s"], &[])
            .ok_or_else(|| ReportError::Data {
                path: t.path.clone(),
                message: "no `time` column".into(),
            })?;
        let names = ["tide_m", "barometric_m", "density_m", "lever_arm_m"];
        let cols: Vec<(String, usize)> = names
            .iter()
            .filter_map(|n| t.col(n).map(|c| (n.to_string(), c)))
            .collect();
        if cols.is_empty() {
            return Err(ReportError::Data {
                path: t.path.clone(),
                message: "none of the columns tide_m, barometric_m, density_m".into(),
            });
        }
        let mut out = Corrections {
            time_s: Vec::new(),
            columns: cols.iter().map(|(n, _)| (n.clone(), Vec::new())).collect(),
        };
        for r in 0..t.rows.len() {
            let Some(time) = t.f64(r, tc) else { continue };
            out.time_s.push(time);
            for ((_, c), (_, v)) in cols.iter().zip(out.columns.iter_mut()) {
                v.push(t.f64(r, *c).unwrap_or(f64::NAN));
            }
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_by_header_with_extra_columns() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("links.csv");
        std::fs::write(
            &p,
            "a, b ,extra,accepted,residual_rms_m\n0,1,x,true,0.01\n1,2,y,0,nan\n",
        )
        .unwrap();
        let t = CsvTable::read(&p).unwrap();
        assert_eq!(t.col("B"), Some(1));
        assert_eq!(t.col_like(&["rms"], &["residual"]), Some(4));
        assert_eq!(t.bool(0, 3), Some(true));
        assert_eq!(t.bool(1, 3), Some(false));
        assert_eq!(t.f64(0, 4), Some(0.01));
        assert_eq!(t.f64(1, 4), None);
        assert_eq!(t.f64(5, 0), None);
    }

    #[test]
    fn corrections_and_number_format() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("c.csv");
        std::fs::write(&p, "time,tide_m,density_m\n10,0.5,0.01\n11,0.6,\n").unwrap();
        let c = Corrections::from_csv(&CsvTable::read(&p).unwrap()).unwrap();
        assert_eq!(c.time_s, vec![10.0, 11.0]);
        assert_eq!(c.columns.len(), 2);
        assert!(c.columns[1].1[1].is_nan());
        std::fs::write(&p, "time,other\n1,2\n").unwrap();
        assert!(Corrections::from_csv(&CsvTable::read(&p).unwrap()).is_err());
        assert_eq!(fmt_num(3.0), "3");
        assert_eq!(fmt_num(0.012345), "0.01235");
        assert_eq!(fmt_num(0.25), "0.25");
        assert_eq!(fmt_num(1700000024.5), "1700000024.5");
        assert_eq!(display_cell("1.7000000245e9"), "1700000024.5");
        assert_eq!(fmt_num(123.456), "123.5");
        assert_eq!(display_cell("0.123456789"), "0.1235");
        assert_eq!(display_cell("17"), "17");
        assert_eq!(display_cell("low_overlap"), "low_overlap");
    }
}
