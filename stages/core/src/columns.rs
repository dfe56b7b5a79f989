//! A small, deterministic, columnar binary file for artifacts passed between stages.
//!
//! Layout (all little-endian):
//!
//! ```text
//! b"SCCOL1\n"                 7-byte magic
//! u64 header_len              length of the JSON header in bytes
//! header                      JSON: {"columns":[{"name":..,"dtype":"f64"|"f32"|"u32"|"i64"|"u8","len":N}],
//!                                    "meta":{...}}
//! column data                 each column's values back to back, in header order
//! ```
//!
//! The same table always serialises to the same bytes (the header's key order is fixed and
//! `meta` is a sorted JSON object).

use crate::CoreError;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

const MAGIC: &[u8; 7] = b"SCCOL1\n";

/// One column's values.
#[derive(Debug, Clone, PartialEq)]
pub enum Column {
    /// 64-bit floats.
    F64(Vec<f64>),
    /// 32-bit floats.
    F32(Vec<f32>),
    /// Unsigned 32-bit integers.
    U32(Vec<u32>),
    /// Signed 64-bit integers.
    I64(Vec<i64>),
    /// Bytes (flags).
    U8(Vec<u8>),
}

impl Column {
    fn dtype(&self) -> &'static str {
        match self {
            Column::F64(_) => "f64",
            Column::F32(_) => "f32",
            Column::U32(_) => "u32",
            Column::I64(_) => "i64",
            Column::U8(_) => "u8",
        }
    }

    /// Number of values.
    pub fn len(&self) -> usize {
        match self {
            Column::F64(v) => v.len(),
            Column::F32(v) => v.len(),
            Column::U32(v) => v.len(),
            Column::I64(v) => v.len(),
            Column::U8(v) => v.len(),
        }
    }

    /// True when the column holds no values.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

#[derive(Serialize, Deserialize)]
struct ColumnHeader {
    name: String,
    dtype: String,
    len: u64,
}

#[derive(Serialize, Deserialize)]
struct Header {
    columns: Vec<ColumnHeader>,
    meta: BTreeMap<String, serde_json::Value>,
}

/// A named set of columns plus free-form sorted metadata.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Table {
    /// Columns in file order.
    pub columns: Vec<(String, Column)>,
    /// Metadata (sorted by key).
    pub meta: BTreeMap<String, serde_json::Value>,
}

impl Table {
    /// An empty table.
    pub fn new() -> Self {
        Self::default()
    }

    /// Append a column (builder style).
    pub fn with(mut self, name: &str, col: Column) -> Self {
        self.columns.push((name.to_string(), col));
        self
    }

    /// Append a column.
    pub fn push(&mut self, name: &str, col: Column) {
        self.columns.push((name.to_string(), col));
    }

    /// Look a column up by name.
    pub fn get(&self, name: &str) -> Option<&Column> {
        self.columns.iter().find(|(n, _)| n == name).map(|(_, c)| c)
    }

    /// Remove and return a column by name.
    pub fn take(&mut self, name: &str) -> Option<Column> {
        let i = self.columns.iter().position(|(n, _)| n == name)?;
        Some(self.columns.remove(i).1)
    }

    /// Take an f64 column or fail naming the file and column.
    ///
    /// # Errors
    ///
    /// [`CoreError::Columns`] naming `path` when the column is missing or not of type f64.
    pub fn take_f64(&mut self, name: &str, path: &Path) -> Result<Vec<f64>, CoreError> {
        match self.take(name) {
            Some(Column::F64(v)) => Ok(v),
            Some(other) => Err(bad(
                path,
                format!("column `{name}` is {} not f64", other.dtype()),
            )),
            None => Err(bad(path, format!("missing column `{name}`"))),
        }
    }

    /// Take a u32 column or fail naming the file and column.
    ///
    /// # Errors
    ///
    /// [`CoreError::Columns`] naming `path` when the column is missing or not of type u32.
    pub fn take_u32(&mut self, name: &str, path: &Path) -> Result<Vec<u32>, CoreError> {
        match self.take(name) {
            Some(Column::U32(v)) => Ok(v),
            Some(other) => Err(bad(
                path,
                format!("column `{name}` is {} not u32", other.dtype()),
            )),
            None => Err(bad(path, format!("missing column `{name}`"))),
        }
    }

    /// Take an f32 column or fail naming the file and column.
    ///
    /// # Errors
    ///
    /// [`CoreError::Columns`] naming `path` when the column is missing or not of type f32.
    pub fn take_f32(&mut self, name: &str, path: &Path) -> Result<Vec<f32>, CoreError> {
        match self.take(name) {
            Some(Column::F32(v)) => Ok(v),
            Some(other) => Err(bad(
                path,
                format!("column `{name}` is {} not f32", other.dtype()),
            )),
            None => Err(bad(path, format!("missing column `{name}`"))),
        }
    }

    /// Take a u8 column or fail naming the file and column.
    ///
    /// # Errors
    ///
    /// [`CoreError::Columns`] naming `path` when the column is missing or not of type u8.
    pub fn take_u8(&mut self, name: &str, path: &Path) -> Result<Vec<u8>, CoreError> {
        match self.take(name) {
            Some(Column::U8(v)) => Ok(v),
            Some(other) => Err(bad(
                path,
                format!("column `{name}` is {} not u8", other.dtype()),
            )),
            None => Err(bad(path, format!("missing column `{name}`"))),
        }
    }

    /// Serialise to bytes.
    pub fn to_bytes(&self) -> Vec<u8> {
        let header = Header {
            columns: self
                .columns
                .iter()
                .map(|(n, c)| ColumnHeader {
                    name: n.clone(),
                    dtype: c.dtype().to_string(),
                    len: c.len() as u64,
                })
                .collect(),
            meta: self.meta.clone(),
        };
        let hjson = serde_json::to_vec(&header).unwrap_or_default();
        let payload: usize = self
            .columns
            .iter()
            .map(|(_, c)| match c {
                Column::F64(v) => v.len() * 8,
                Column::I64(v) => v.len() * 8,
                Column::F32(v) => v.len() * 4,
                Column::U32(v) => v.len() * 4,
                Column::U8(v) => v.len(),
            })
            .sum();
        let mut out = Vec::with_capacity(15 + hjson.len() + payload);
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&(hjson.len() as u64).to_le_bytes());
        out.extend_from_slice(&hjson);
        for (_, c) in &self.columns {
            match c {
                Column::F64(v) => v
                    .iter()
                    .for_each(|x| out.extend_from_slice(&x.to_le_bytes())),
                Column::F32(v) => v
                    .iter()
                    .for_each(|x| out.extend_from_slice(&x.to_le_bytes())),
                Column::U32(v) => v
                    .iter()
                    .for_each(|x| out.extend_from_slice(&x.to_le_bytes())),
                Column::I64(v) => v
                    .iter()
                    .for_each(|x| out.extend_from_slice(&x.to_le_bytes())),
                Column::U8(v) => out.extend_from_slice(v),
            }
        }
        out
    }

    /// Parse from bytes; `path` is only used in error messages.
    ///
    /// # Errors
    ///
    /// [`CoreError::Columns`] naming `path` when the magic is wrong, the header is truncated or
    /// not valid JSON, a column has an unknown dtype, is too long or truncated, or bytes follow the
    /// last column.
    pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<Table, CoreError> {
        if bytes.len() < 15 || &bytes[..7] != MAGIC {
            return Err(bad(path, "bad magic".into()));
        }
        let mut len8 = [0u8; 8];
        len8.copy_from_slice(&bytes[7..15]);
        let hlen = u64::from_le_bytes(len8) as usize;
        let hend = 15usize
            .checked_add(hlen)
            .filter(|&e| e <= bytes.len())
            .ok_or_else(|| bad(path, "truncated header".into()))?;
        let header: Header = serde_json::from_slice(&bytes[15..hend])
            .map_err(|e| bad(path, format!("header: {e}")))?;
        let mut pos = hend;
        let mut columns = Vec::with_capacity(header.columns.len());
        for ch in header.columns {
            let n = usize::try_from(ch.len).map_err(|_| bad(path, "column too long".into()))?;
            let width = match ch.dtype.as_str() {
                "f64" | "i64" => 8,
                "f32" | "u32" => 4,
                "u8" => 1,
                other => return Err(bad(path, format!("unknown dtype `{other}`"))),
            };
            let end = n
                .checked_mul(width)
                .and_then(|b| pos.checked_add(b))
                .filter(|&e| e <= bytes.len())
                .ok_or_else(|| bad(path, format!("column `{}` truncated", ch.name)))?;
            let raw = &bytes[pos..end];
            let col = match ch.dtype.as_str() {
                "f64" => Column::F64(
                    raw.chunks_exact(8)
                        .map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8])))
                        .collect(),
                ),
                "i64" => Column::I64(
                    raw.chunks_exact(8)
                        .map(|c| i64::from_le_bytes(c.try_into().unwrap_or([0; 8])))
                        .collect(),
                ),
                "f32" => Column::F32(
                    raw.chunks_exact(4)
                        .map(|c| f32::from_le_bytes(c.try_into().unwrap_or([0; 4])))
                        .collect(),
                ),
                "u32" => Column::U32(
                    raw.chunks_exact(4)
                        .map(|c| u32::from_le_bytes(c.try_into().unwrap_or([0; 4])))
                        .collect(),
                ),
                _ => Column::U8(raw.to_vec()),
            };
            columns.push((ch.name, col));
            pos = end;
        }
        if pos != bytes.len() {
            return Err(bad(path, "trailing bytes after the last column".into()));
        }
        Ok(Table {
            columns,
            meta: header.meta,
        })
    }

    /// Write atomically to `path`.
    ///
    /// # Errors
    ///
    /// [`CoreError::Io`] as [`crate::atomic::write_atomic`].
    pub fn write(&self, path: &Path) -> Result<(), CoreError> {
        crate::atomic::write_atomic(path, &self.to_bytes())
    }

    /// Read from `path`.
    ///
    /// # Errors
    ///
    /// [`CoreError::Io`] when `path` cannot be read; [`CoreError::Columns`] as
    /// [`Table::from_bytes`].
    pub fn read(path: &Path) -> Result<Table, CoreError> {
        let bytes = std::fs::read(path).map_err(|e| CoreError::io(path, "reading", e))?;
        Table::from_bytes(&bytes, path)
    }
}

fn bad(path: &Path, reason: String) -> CoreError {
    CoreError::Columns {
        path: path.to_path_buf(),
        reason,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_is_exact_and_deterministic() {
        let mut t = Table::new()
            .with("time_s", Column::F64(vec![1.5, f64::NAN, -0.0]))
            .with("beam", Column::U32(vec![1, 2, 3]))
            .with("flag", Column::U8(vec![0, 1]));
        t.meta.insert("b".into(), serde_json::json!(2));
        t.meta.insert("a".into(), serde_json::json!("x"));
        let bytes = t.to_bytes();
        assert_eq!(bytes, t.clone().to_bytes());
        let mut back = Table::from_bytes(&bytes, Path::new("x")).unwrap();
        let time = back.take_f64("time_s", Path::new("x")).unwrap();
        assert_eq!(time[0], 1.5);
        assert!(time[1].is_nan());
        assert_eq!(
            back.take_u32("beam", Path::new("x")).unwrap(),
            vec![1, 2, 3]
        );
        assert!(back.take_f64("flag", Path::new("x")).is_err());
    }

    #[test]
    fn garbage_never_panics() {
        let t = Table::new().with("a", Column::F64(vec![1.0, 2.0]));
        let good = t.to_bytes();
        let mut seed = 12345u64;
        for _ in 0..2000 {
            let mut b = good.clone();
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let i = (seed >> 33) as usize % b.len();
            b[i] = (seed >> 17) as u8;
            let cut = (seed >> 40) as usize % (b.len() + 1);
            b.truncate(cut.max(i));
            let _ = Table::from_bytes(&b, Path::new("fuzz"));
        }
    }
}
