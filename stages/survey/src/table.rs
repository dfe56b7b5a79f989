//! A raw numeric table as read from one file, before validation: one `f64` column per
//! required column, the source line (CSV) or row (Parquet) of each record, and which fields
//! were empty. Shared by the CSV and Parquet readers so both get identical validation.

use crate::error::SurveyError;
use std::path::PathBuf;

/// Where the records came from (decides whether locations are lines or rows).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Origin {
    /// CSV: locations are 1-based physical lines.
    Csv,
    /// Parquet: locations are 1-based rows.
    Parquet,
}

/// The raw records of one file.
#[derive(Debug, Clone)]
pub(crate) struct RawTable {
    /// Full path, for error messages.
    pub path: PathBuf,
    /// Path relative to the bundle folder, for warnings.
    pub rel: String,
    /// Where the records came from.
    pub origin: Origin,
    /// Required column names, in the order of `cols`.
    pub names: &'static [&'static str],
    /// Values per required column (NaN where the field was empty).
    pub cols: Vec<Vec<f64>>,
    /// Source line (CSV) or row (Parquet) of each record, 1-based.
    pub lines: Vec<u32>,
    /// Records with empty fields: (record index, bit mask over `names`), ascending.
    pub missing: Vec<(usize, u64)>,
    /// Interned values of the text column (its `f64` values index this).
    pub texts: Vec<String>,
    /// CSV lines dropped because their field count differs from the header's.
    pub ragged: Vec<u32>,
    /// False when the file holds no header (empty or only comments).
    pub has_header: bool,
}

impl RawTable {
    /// An empty table for `names`.
    pub fn new(
        path: PathBuf,
        rel: &str,
        origin: Origin,
        names: &'static [&'static str],
    ) -> RawTable {
        RawTable {
            path,
            rel: rel.to_string(),
            origin,
            names,
            cols: vec![Vec::new(); names.len()],
            lines: Vec::new(),
            missing: Vec::new(),
            texts: Vec::new(),
            ragged: Vec::new(),
            has_header: false,
        }
    }

    /// Number of records.
    pub fn rows(&self) -> usize {
        self.lines.len()
    }

    /// "line" or "row".
    pub fn unit(&self) -> &'static str {
        match self.origin {
            Origin::Csv => "line",
            Origin::Parquet => "row",
        }
    }

    /// A value error at record `row`, column index `col`.
    pub fn err(&self, row: usize, col: usize, message: String) -> SurveyError {
        let line = u64::from(self.lines.get(row).copied().unwrap_or(0));
        let column = self.names.get(col).copied().unwrap_or("?").to_string();
        match self.origin {
            Origin::Csv => SurveyError::Value {
                file: self.path.clone(),
                line,
                column,
                message,
            },
            Origin::Parquet => SurveyError::RowValue {
                file: self.path.clone(),
                row: line,
                column,
                message,
            },
        }
    }
}
