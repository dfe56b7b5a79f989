//! sonar/pings.parquet through the `parquet` crate's low-level column API (no Arrow).
//!
//! Written as one flat schema `time: DOUBLE, beam: INT32, angle_deg: FLOAT, range_m: FLOAT`
//! (all REQUIRED), Snappy-compressed, row groups of 2^20 soundings. On read any numeric
//! physical type (INT32, INT64, FLOAT, DOUBLE) is accepted for every column, OPTIONAL columns
//! are allowed (a null is a missing value), extra columns are ignored.
//!
//! The decoder runs under `catch_unwind`: a corrupt file becomes an error, never a panic.

use crate::error::SurveyError;
use crate::layout::PINGS_COLS;
use crate::table::{Origin, RawTable};
use crate::types::Pings;
use parquet::basic::{Compression, Type as PhysicalType};
use parquet::column::reader::{ColumnReader, ColumnReaderImpl};
use parquet::data_type::{DataType, DoubleType, FloatType, Int32Type};
use parquet::file::properties::WriterProperties;
use parquet::file::reader::{FileReader, SerializedFileReader};
use parquet::file::writer::SerializedFileWriter;
use parquet::schema::parser::parse_message_type;
use rayon::prelude::*;
use std::path::Path;
use std::sync::Arc;

/// One decoded column chunk: values (NaN for nulls) and the indices of the nulls.
type Chunk = (Vec<f64>, Vec<usize>);

const ROW_GROUP: usize = 1 << 20;
const BATCH: usize = 1 << 16;

const SCHEMA: &str = "message pings {
  REQUIRED DOUBLE time;
  REQUIRED INT32 beam;
  REQUIRED FLOAT angle_deg;
  REQUIRED FLOAT range_m;
}";

/// Write pings to `path` as Parquet, atomically.
pub fn write_pings_parquet(path: &Path, pings: &Pings) -> Result<(), SurveyError> {
    crate::write::check_pings(pings, path)?;
    if let Some(b) = pings.beam.iter().find(|&&b| b > i32::MAX as u32) {
        return Err(SurveyError::Invalid(format!(
            "{}: beam {b} does not fit the INT32 beam column",
            path.display()
        )));
    }
    let schema = Arc::new(
        parse_message_type(SCHEMA).map_err(|e| SurveyError::file(path, format!("schema: {e}")))?,
    );
    let props = Arc::new(
        WriterProperties::builder()
            .set_compression(Compression::SNAPPY)
            .build(),
    );
    seachange_core::atomic::write_atomic_with(path, |w| {
        write_inner(w, schema, props, pings).map_err(std::io::Error::other)
    })?;
    Ok(())
}

fn write_inner(
    w: &mut std::io::BufWriter<std::fs::File>,
    schema: parquet::schema::types::TypePtr,
    props: parquet::file::properties::WriterPropertiesPtr,
    pings: &Pings,
) -> parquet::errors::Result<()> {
    let mut writer = SerializedFileWriter::new(w, schema, props)?;
    let n = pings.soundings();
    let mut ping = 0usize;
    let mut start = 0usize;
    let mut time: Vec<f64> = Vec::with_capacity(ROW_GROUP.min(n));
    let mut beam: Vec<i32> = Vec::with_capacity(ROW_GROUP.min(n));
    while start < n {
        let end = (start + ROW_GROUP).min(n);
        time.clear();
        for i in start..end {
            while ping + 1 < pings.ping_start.len() && pings.ping_start[ping + 1] as usize <= i {
                ping += 1;
            }
            time.push(pings.ping_time_s.get(ping).copied().unwrap_or(f64::NAN));
        }
        beam.clear();
        beam.extend(pings.beam[start..end].iter().map(|&b| b as i32));
        let mut rg = writer.next_row_group()?;
        let mut k = 0;
        while let Some(mut col) = rg.next_column()? {
            match k {
                0 => {
                    col.typed::<DoubleType>().write_batch(&time, None, None)?;
                }
                1 => {
                    col.typed::<Int32Type>().write_batch(&beam, None, None)?;
                }
                2 => {
                    col.typed::<FloatType>().write_batch(
                        &pings.angle_deg[start..end],
                        None,
                        None,
                    )?;
                }
                _ => {
                    col.typed::<FloatType>()
                        .write_batch(&pings.range_m[start..end], None, None)?;
                }
            }
            col.close()?;
            k += 1;
        }
        rg.close()?;
        start = end;
    }
    writer.close()?;
    Ok(())
}

/// Read sonar/pings.parquet into a raw table (rows numbered from 1).
pub(crate) fn read_pings_parquet_raw(path: &Path, rel: &str) -> Result<RawTable, SurveyError> {
    let file = std::fs::File::open(path).map_err(|e| SurveyError::io(path, "opening", e))?;
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| read_inner(file, path, rel))) {
        Ok(r) => r,
        Err(_) => Err(SurveyError::file(
            path,
            "the Parquet decoder failed on this file; it is corrupt or uses an unsupported feature",
        )),
    }
}

fn pq(path: &Path) -> impl Fn(parquet::errors::ParquetError) -> SurveyError + '_ {
    move |e| SurveyError::file(path, format!("not a readable Parquet file: {e}"))
}

fn read_inner(file: std::fs::File, path: &Path, rel: &str) -> Result<RawTable, SurveyError> {
    let reader = SerializedFileReader::new(file).map_err(pq(path))?;
    let meta = reader.metadata();
    let schema = meta.file_metadata().schema_descr();
    let cols_idx = locate_columns(schema, path)?;
    let mut t = RawTable::new(path.to_path_buf(), rel, Origin::Parquet, &PINGS_COLS);
    t.has_header = true;
    let hint = usize::try_from(meta.file_metadata().num_rows())
        .unwrap_or(0)
        .min(1 << 22);
    for c in &mut t.cols {
        c.reserve(hint);
    }
    // Decode every (row group, column) chunk in parallel, then concatenate in order.
    let tasks: Vec<(usize, usize)> = (0..reader.num_row_groups())
        .flat_map(|rg| (0..PINGS_COLS.len()).map(move |j| (rg, j)))
        .collect();
    let chunks: Vec<Result<Chunk, SurveyError>> = tasks
        .par_iter()
        .map(|&(rg, j)| {
            let i = cols_idx[j];
            decode_chunk(path, rg, i, schema.column(i).max_def_level(), PINGS_COLS[j])
        })
        .collect();
    let nulls = concatenate(&mut t, &tasks, chunks, path)?;
    let n = t.cols[0].len();
    if u32::try_from(n).is_err() {
        return Err(SurveyError::file(
            path,
            format!("{n} soundings is more than one file may hold (2^32 - 1); split the session"),
        ));
    }
    t.lines = (1..=n as u32).collect();
    t.missing = missing_masks(nulls);
    Ok(t)
}

/// The schema index of each of [`PINGS_COLS`] (top-level columns only, extra columns
/// ignored); each must be a plain (not repeated) INT32, INT64, FLOAT or DOUBLE column.
fn locate_columns(
    schema: &parquet::schema::types::SchemaDescriptor,
    path: &Path,
) -> Result<[usize; 4], SurveyError> {
    let mut idx = [None; 4];
    let mut found = Vec::new();
    for i in 0..schema.num_columns() {
        let c = schema.column(i);
        found.push(c.path().string());
        if c.path().parts().len() != 1 {
            continue;
        }
        if let Some(j) = PINGS_COLS.iter().position(|n| *n == c.name()) {
            idx[j] = Some(i);
        }
    }
    let mut cols_idx = [0usize; 4];
    for (j, name) in PINGS_COLS.iter().enumerate() {
        let Some(i) = idx[j] else {
            return Err(SurveyError::MissingColumn {
                file: path.to_path_buf(),
                line: None,
                column: (*name).to_string(),
                found: found.join(", "),
            });
        };
        let c = schema.column(i);
        if c.max_rep_level() > 0 {
            return Err(SurveyError::file(
                path,
                format!("column `{name}` is repeated (a list); it must be a plain numeric column"),
            ));
        }
        match c.physical_type() {
            PhysicalType::INT32
            | PhysicalType::INT64
            | PhysicalType::FLOAT
            | PhysicalType::DOUBLE => {}
            other => {
                return Err(SurveyError::file(
                    path,
                    format!(
                        "column `{name}` has physical type {other}; use DOUBLE, FLOAT, INT32 or INT64"
                    ),
                ));
            }
        }
        cols_idx[j] = i;
    }
    Ok(cols_idx)
}

/// Decode column `i` (named `name`, max definition level `max_def`) of row group `rg` as
/// f64. Opens its own handle: cloned `File`s share one cursor.
fn decode_chunk(
    path: &Path,
    rg: usize,
    i: usize,
    max_def: i16,
    name: &str,
) -> Result<Chunk, SurveyError> {
    let own = std::fs::File::open(path).map_err(|e| SurveyError::io(path, "opening", e))?;
    let reader = SerializedFileReader::new(own).map_err(pq(path))?;
    let rgr = reader.get_row_group(rg).map_err(pq(path))?;
    let cr = rgr.get_column_reader(i).map_err(pq(path))?;
    let hint = usize::try_from(rgr.metadata().num_rows())
        .unwrap_or(0)
        .min(1 << 22);
    let mut out = Vec::with_capacity(hint);
    let mut nulls = Vec::new();
    let r = match cr {
        ColumnReader::Int32ColumnReader(mut r) => {
            drain(&mut r, max_def, &mut out, &mut nulls, |v| f64::from(*v))
        }
        ColumnReader::Int64ColumnReader(mut r) => {
            drain(&mut r, max_def, &mut out, &mut nulls, |v| *v as f64)
        }
        ColumnReader::FloatColumnReader(mut r) => {
            drain(&mut r, max_def, &mut out, &mut nulls, |v| f64::from(*v))
        }
        ColumnReader::DoubleColumnReader(mut r) => {
            drain(&mut r, max_def, &mut out, &mut nulls, |v| *v)
        }
        _ => {
            return Err(SurveyError::file(
                path,
                format!("column `{name}` is not numeric"),
            ));
        }
    };
    r.map_err(pq(path))?;
    Ok((out, nulls))
}

/// Append the decoded chunks (of `tasks`, in order) to `t`'s columns, checking that every
/// row group's columns have one length; returns the nulls as (row, column bit).
fn concatenate(
    t: &mut RawTable,
    tasks: &[(usize, usize)],
    chunks: Vec<Result<Chunk, SurveyError>>,
    path: &Path,
) -> Result<Vec<(usize, u64)>, SurveyError> {
    let mut nulls: Vec<(usize, u64)> = Vec::new();
    for (k, chunk) in chunks.into_iter().enumerate() {
        let (values, col_nulls) = chunk?;
        let (rg, j) = tasks[k];
        if j == 0 && t.cols.iter().any(|c| c.len() != t.cols[0].len()) {
            return Err(SurveyError::file(
                path,
                format!(
                    "row group {} has columns of different lengths",
                    rg.saturating_sub(1)
                ),
            ));
        }
        let base = t.cols[j].len();
        nulls.extend(col_nulls.into_iter().map(|row| (base + row, 1u64 << j)));
        t.cols[j].extend_from_slice(&values);
    }
    if t.cols.iter().any(|c| c.len() != t.cols[0].len()) {
        return Err(SurveyError::file(
            path,
            "the columns have different lengths",
        ));
    }
    Ok(nulls)
}

/// The nulls as the table's missing-value list: sorted by row, one bit mask per row.
fn missing_masks(mut nulls: Vec<(usize, u64)>) -> Vec<(usize, u64)> {
    nulls.sort_unstable();
    let mut missing: Vec<(usize, u64)> = Vec::new();
    for (row, m) in nulls {
        match missing.last_mut() {
            Some((r, mask)) if *r == row => *mask |= m,
            _ => missing.push((row, m)),
        }
    }
    missing
}

fn drain<T: DataType>(
    r: &mut ColumnReaderImpl<T>,
    max_def: i16,
    out: &mut Vec<f64>,
    nulls: &mut Vec<usize>,
    conv: impl Fn(&T::T) -> f64,
) -> parquet::errors::Result<()> {
    let mut vals: Vec<T::T> = Vec::with_capacity(BATCH);
    let mut defs: Vec<i16> = Vec::with_capacity(if max_def > 0 { BATCH } else { 0 });
    loop {
        vals.clear();
        defs.clear();
        let (records, _, _) = r.read_records(
            BATCH,
            if max_def > 0 { Some(&mut defs) } else { None },
            None,
            &mut vals,
        )?;
        if records == 0 {
            break;
        }
        if max_def > 0 {
            let mut it = vals.iter();
            for &d in &defs {
                match (d == max_def).then(|| it.next()).flatten() {
                    Some(v) => out.push(conv(v)),
                    None => {
                        nulls.push(out.len());
                        out.push(f64::NAN);
                    }
                }
            }
        } else {
            out.extend(vals.iter().map(&conv));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn schema(text: &str) -> parquet::schema::types::SchemaDescriptor {
        parquet::schema::types::SchemaDescriptor::new(Arc::new(parse_message_type(text).unwrap()))
    }

    #[test]
    fn missing_masks_merge_the_nulls_of_one_row() {
        let m = missing_masks(vec![(5, 1 << 2), (1, 1), (5, 1), (3, 1 << 3)]);
        assert_eq!(m, vec![(1, 1), (3, 8), (5, 5)]);
        assert!(missing_masks(Vec::new()).is_empty());
    }

    #[test]
    fn locate_columns_maps_names_in_any_order_and_ignores_extras() {
        let s = schema(
            "message m { REQUIRED FLOAT range_m; REQUIRED INT64 extra; OPTIONAL INT64 beam;
             REQUIRED FLOAT angle_deg; REQUIRED DOUBLE time; }",
        );
        assert_eq!(locate_columns(&s, Path::new("p")).unwrap(), [4, 2, 3, 0]);
        let s = schema(
            "message m { REQUIRED DOUBLE time; REQUIRED INT32 beam; REQUIRED FLOAT angle_deg; }",
        );
        let e = locate_columns(&s, Path::new("p")).unwrap_err().to_string();
        assert!(
            e.contains("range_m") && e.contains("time, beam, angle_deg"),
            "{e}"
        );
        let s = schema(
            "message m { REQUIRED DOUBLE time; REQUIRED BYTE_ARRAY beam; REQUIRED FLOAT angle_deg; REQUIRED FLOAT range_m; }",
        );
        let e = locate_columns(&s, Path::new("p")).unwrap_err().to_string();
        assert!(e.contains("`beam` has physical type BYTE_ARRAY"), "{e}");
    }
    use parquet::data_type::Int64Type;

    /// A third-party file: other physical types, OPTIONAL columns with a null, an extra column,
    /// columns in another order.
    #[test]
    fn accepts_any_numeric_type_nulls_and_extra_columns() {
        let d = tempfile::tempdir().unwrap();
        let path = d.path().join("sonar/pings.parquet");
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        let schema = Arc::new(
            parse_message_type(
                "message m { REQUIRED INT32 quality; OPTIONAL INT64 beam; REQUIRED DOUBLE angle_deg;
                 REQUIRED DOUBLE range_m; OPTIONAL DOUBLE time; }",
            )
            .unwrap(),
        );
        let file = std::fs::File::create(&path).unwrap();
        let mut w =
            SerializedFileWriter::new(file, schema, Arc::new(WriterProperties::builder().build()))
                .unwrap();
        let mut rg = w.next_row_group().unwrap();
        let mut k = 0;
        while let Some(mut col) = rg.next_column().unwrap() {
            match k {
                0 => {
                    col.typed::<Int32Type>()
                        .write_batch(&[7, 7, 7, 7], None, None)
                        .unwrap();
                }
                1 => {
                    // Row 3 has a null beam.
                    col.typed::<Int64Type>()
                        .write_batch(&[1, 0, 5], Some(&[1, 1, 0, 1]), None)
                        .unwrap();
                }
                2 => {
                    col.typed::<DoubleType>()
                        .write_batch(&[10.0, -10.0, 0.0, 20.0], None, None)
                        .unwrap();
                }
                3 => {
                    col.typed::<DoubleType>()
                        .write_batch(&[4.0, 4.5, 5.0, 5.5], None, None)
                        .unwrap();
                }
                _ => {
                    col.typed::<DoubleType>()
                        .write_batch(&[100.0, 100.0, 100.0, 100.5], Some(&[1, 1, 1, 1]), None)
                        .unwrap();
                }
            }
            col.close().unwrap();
            k += 1;
        }
        rg.close().unwrap();
        w.close().unwrap();

        let (p, warnings) =
            crate::read::read_pings(d.path(), &crate::IngestOptions::default()).unwrap();
        assert_eq!(p.ping_time_s, vec![100.0, 100.5]);
        assert_eq!(p.ping_start, vec![0, 2, 3]);
        assert_eq!(p.beam, vec![0, 1, 5]);
        assert_eq!(p.angle_deg, vec![-10.0, 10.0, 20.0]);
        assert_eq!(p.range_m, vec![4.5, 4.0, 5.5]);
        assert_eq!(warnings.len(), 1);
        assert_eq!(warnings[0].code, "missing_values");
        assert_eq!(warnings[0].first_lines, vec![3]);
        assert!(warnings[0].message.contains("(empty fields in beam)"));
    }

    #[test]
    fn missing_column_and_wrong_type() {
        let d = tempfile::tempdir().unwrap();
        let path = d.path().join("p.parquet");
        let schema = Arc::new(parse_message_type("message m { REQUIRED DOUBLE time; }").unwrap());
        let file = std::fs::File::create(&path).unwrap();
        let w =
            SerializedFileWriter::new(file, schema, Arc::new(WriterProperties::builder().build()))
                .unwrap();
        w.close().unwrap();
        let e = read_pings_parquet_raw(&path, "p.parquet")
            .unwrap_err()
            .to_string();
        assert!(
            e.ends_with("p.parquet: missing required column `beam` (the header has: time); column names are case-sensitive, order does not matter"),
            "{e}"
        );
        std::fs::write(&path, b"PAR1 not really").unwrap();
        let e = read_pings_parquet_raw(&path, "p.parquet")
            .unwrap_err()
            .to_string();
        assert!(e.contains("not a readable Parquet file"), "{e}");
    }
}
