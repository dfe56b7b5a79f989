//! A tight CSV reader over bytes into a [`RawTable`].
//!
//! Rules (docs/bundle-format.md): the first line that is neither blank nor a comment is the
//! header; columns may come in any order and unknown columns are ignored; lines whose first
//! byte is `#` are comments and blank lines are skipped; `\n` or `\r\n` line ends; fields are
//! separated by `,`, surrounding spaces/tabs are trimmed and one pair of surrounding double
//! quotes is removed (quoted fields may not contain commas or line breaks); an empty field is a
//! missing value. Numbers are parsed with `fast-float2` (decimal or exponent notation, `nan`,
//! `inf`). A data line whose field count differs from the header's is dropped and reported.

use crate::error::SurveyError;
use crate::table::{Origin, RawTable};
use std::collections::BTreeMap;
use std::path::Path;

/// Most required columns any bundle file has.
const MAX_COLS: usize = 8;

fn trim(mut f: &[u8]) -> &[u8] {
    while let [b' ' | b'\t', rest @ ..] = f {
        f = rest;
    }
    while let [rest @ .., b' ' | b'\t'] = f {
        f = rest;
    }
    if f.len() >= 2 && f.first() == Some(&b'"') && f.last() == Some(&b'"') {
        f = &f[1..f.len() - 1];
    }
    f
}

fn is_blank(line: &[u8]) -> bool {
    line.iter().all(|b| matches!(b, b' ' | b'\t'))
}

fn shown(f: &[u8]) -> String {
    let s = String::from_utf8_lossy(f);
    if s.chars().count() > 40 {
        format!("{}…", s.chars().take(40).collect::<String>())
    } else {
        s.into_owned()
    }
}

/// Parse CSV `bytes` holding the required columns `names`; `text_col` (an index into `names`)
/// is a text column whose values are interned into `RawTable::texts`.
pub(crate) fn parse_csv(
    bytes: &[u8],
    path: &Path,
    rel: &str,
    names: &'static [&'static str],
    text_col: Option<usize>,
) -> Result<RawTable, SurveyError> {
    let mut t = RawTable::new(path.to_path_buf(), rel, Origin::Csv, names);
    if names.len() > MAX_COLS {
        return Err(SurveyError::Invalid(format!(
            "internal: {rel} has more than {MAX_COLS} columns"
        )));
    }
    let bytes = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
    let mut lines = Lines {
        bytes,
        pos: 0,
        no: 0,
    };
    let Some((header_no, header)) = lines.by_ref().find(|(_, l)| !is_skipped(l)) else {
        return Ok(t);
    };
    t.has_header = true;
    let mut rows = RowParser {
        slot: header_slots(header, header_no, names, path)?,
        names,
        text_col,
        interned: BTreeMap::new(),
        vals: [0.0f64; MAX_COLS],
    };
    let ncols = names.len();
    for (no, line) in lines {
        if is_skipped(line) {
            continue;
        }
        let (fields, mask) = rows.parse(line, no, path)?;
        let no32 = u32::try_from(no).unwrap_or(u32::MAX);
        if fields != rows.slot.len() {
            t.ragged.push(no32);
            continue;
        }
        if mask != 0 {
            t.missing.push((t.lines.len(), mask));
        }
        for (c, v) in t.cols.iter_mut().zip(&rows.vals[..ncols]) {
            c.push(*v);
        }
        t.lines.push(no32);
    }
    t.texts = rows.texts(path)?;
    Ok(t)
}

/// A comment (first byte `#`) or blank line.
fn is_skipped(line: &[u8]) -> bool {
    line.first() == Some(&b'#') || is_blank(line)
}

/// For each header field, the index into `names` of the column it holds (`None` for an
/// unknown column). Every name must appear exactly once.
fn header_slots(
    header: &[u8],
    header_no: u64,
    names: &[&str],
    path: &Path,
) -> Result<Vec<Option<usize>>, SurveyError> {
    let mut slot: Vec<Option<usize>> = Vec::new();
    let mut seen = [false; MAX_COLS];
    let mut found: Vec<String> = Vec::new();
    for field in header.split(|&b| b == b',') {
        let name = String::from_utf8_lossy(trim(field)).into_owned();
        let j = names.iter().position(|n| *n == name);
        if let Some(j) = j {
            if seen[j] {
                return Err(SurveyError::Value {
                    file: path.to_path_buf(),
                    line: header_no,
                    column: name,
                    message: "the column appears twice in the header; keep one".into(),
                });
            }
            seen[j] = true;
        }
        slot.push(j);
        found.push(name);
    }
    for (j, n) in names.iter().enumerate() {
        if !seen[j] {
            return Err(SurveyError::MissingColumn {
                file: path.to_path_buf(),
                line: Some(header_no),
                column: (*n).to_string(),
                found: found.join(", "),
            });
        }
    }
    Ok(slot)
}

/// Parses data lines into `vals`, interning the text column.
struct RowParser {
    /// Header field → required column (see [`header_slots`]).
    slot: Vec<Option<usize>>,
    names: &'static [&'static str],
    text_col: Option<usize>,
    /// Text value → id, in order of first appearance.
    interned: BTreeMap<Vec<u8>, u32>,
    /// The last parsed line's values by required column (NaN = empty).
    vals: [f64; MAX_COLS],
}

impl RowParser {
    /// Parse line `no` into `vals`: the number of fields and the bit mask of empty required
    /// fields. An unparsable number is an error naming the line and column.
    #[inline]
    fn parse(&mut self, line: &[u8], no: u64, path: &Path) -> Result<(usize, u64), SurveyError> {
        let mut mask = 0u64;
        let mut k = 0usize;
        for field in line.split(|&b| b == b',') {
            if let Some(Some(j)) = self.slot.get(k) {
                let j = *j;
                let f = trim(field);
                if f.is_empty() {
                    mask |= 1 << j;
                    self.vals[j] = f64::NAN;
                } else if Some(j) == self.text_col {
                    let next = self.interned.len() as u32;
                    let id = *self.interned.entry(f.to_vec()).or_insert(next);
                    self.vals[j] = f64::from(id);
                } else {
                    self.vals[j] = match fast_float2::parse::<f64, _>(f) {
                        Ok(v) => v,
                        Err(_) => {
                            return Err(SurveyError::Value {
                                file: path.to_path_buf(),
                                line: no,
                                column: self.names[j].to_string(),
                                message: format!(
                                    "cannot parse `{}` as a number (expected e.g. `12.5` or `1.25e3`)",
                                    shown(f)
                                ),
                            });
                        }
                    };
                }
            }
            k += 1;
        }
        Ok((k, mask))
    }

    /// The interned texts by id (each must be UTF-8).
    fn texts(self, path: &Path) -> Result<Vec<String>, SurveyError> {
        let mut texts = vec![String::new(); self.interned.len()];
        for (k, id) in self.interned {
            let s = String::from_utf8(k).map_err(|e| SurveyError::Value {
                file: path.to_path_buf(),
                line: 0,
                column: self
                    .text_col
                    .and_then(|j| self.names.get(j))
                    .copied()
                    .unwrap_or("?")
                    .to_string(),
                message: format!("a value is not valid UTF-8: {e}"),
            })?;
            if let Some(slot) = texts.get_mut(id as usize) {
                *slot = s;
            }
        }
        Ok(texts)
    }
}

/// Physical lines (1-based numbers), `\r` stripped.
struct Lines<'a> {
    bytes: &'a [u8],
    pos: usize,
    no: u64,
}

impl<'a> Iterator for Lines<'a> {
    type Item = (u64, &'a [u8]);

    fn next(&mut self) -> Option<Self::Item> {
        let rest = self.bytes.get(self.pos..)?;
        if rest.is_empty() {
            return None;
        }
        let (line, adv) = match rest.iter().position(|&b| b == b'\n') {
            Some(i) => (&rest[..i], i + 1),
            None => (rest, rest.len()),
        };
        self.pos += adv;
        self.no += 1;
        let line = line.strip_suffix(b"\r").unwrap_or(line);
        Some((self.no, line))
    }
}

/// Read and parse a CSV file; `Ok(None)` when it does not exist.
pub(crate) fn read_csv_file(
    dir: &Path,
    rel: &str,
    names: &'static [&'static str],
    text_col: Option<usize>,
) -> Result<Option<RawTable>, SurveyError> {
    let path = dir.join(rel);
    let bytes = match std::fs::read(&path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(SurveyError::io(&path, "reading", e)),
    };
    parse_csv(&bytes, &path, rel, names, text_col).map(Some)
}

#[cfg(test)]
mod tests {
    use super::*;

    const LBL_NAMES: &[&str] = &["time", "beacon", "range_m"];

    #[test]
    fn header_slots_map_fields_to_columns_and_reject_duplicates_and_gaps() {
        let p = Path::new("nav/lbl.csv");
        let s = header_slots(b"range_m, extra ,\"time\",beacon", 1, LBL_NAMES, p).unwrap();
        assert_eq!(s, vec![Some(2), None, Some(0), Some(1)]);
        let e = header_slots(b"time,beacon,time,range_m", 3, LBL_NAMES, p)
            .unwrap_err()
            .to_string();
        assert!(e.contains("appears twice") && e.contains("time"), "{e}");
        let e = header_slots(b"time,range_m", 1, LBL_NAMES, p)
            .unwrap_err()
            .to_string();
        assert!(e.contains("beacon") && e.contains("time, range_m"), "{e}");
    }

    #[test]
    fn row_parser_fills_values_masks_empties_and_interns_text() {
        let p = Path::new("nav/lbl.csv");
        let mut r = RowParser {
            slot: vec![Some(2), None, Some(0), Some(1)],
            names: LBL_NAMES,
            text_col: Some(1),
            interned: BTreeMap::new(),
            vals: [0.0; MAX_COLS],
        };
        assert_eq!(r.parse(b"12.5,zzz,3,B2", 2, p).unwrap(), (4, 0));
        assert_eq!(&r.vals[..3], &[3.0, 0.0, 12.5]);
        assert_eq!(r.parse(b" ,x,4,B1", 3, p).unwrap(), (4, 1 << 2));
        assert!(r.vals[2].is_nan());
        assert_eq!(r.vals[1], 1.0, "second distinct beacon id");
        assert_eq!(
            r.parse(b"1,2", 4, p).unwrap().0,
            2,
            "ragged lines report their count"
        );
        let e = r.parse(b"1,x,abc,B1", 5, p).unwrap_err().to_string();
        assert!(e.contains("`abc`") && e.contains("time"), "{e}");
        assert_eq!(
            r.texts(p).unwrap(),
            vec!["B2".to_string(), "B1".to_string()]
        );
    }

    #[test]
    fn comments_and_blank_lines_are_skipped() {
        assert!(is_skipped(b"# note") && is_skipped(b" \t") && is_skipped(b""));
        assert!(!is_skipped(b" # not a comment") && !is_skipped(b"1,2"));
    }

    const NAMES: &[&str] = &["time", "x"];

    fn parse(s: &str) -> Result<RawTable, SurveyError> {
        parse_csv(s.as_bytes(), Path::new("/b/f.csv"), "f.csv", NAMES, None)
    }

    #[test]
    fn any_order_extra_columns_comments_crlf() {
        let t = parse("# comment\r\nx, extra ,time\r\n2.5,foo,10\r\n\r\n#c\n\"3\",bar,11.25\n")
            .unwrap();
        assert_eq!(t.cols[0], vec![10.0, 11.25]);
        assert_eq!(t.cols[1], vec![2.5, 3.0]);
        assert_eq!(t.lines, vec![3, 6]);
        assert!(t.missing.is_empty());
    }

    #[test]
    fn empty_fields_are_missing_and_ragged_rows_dropped() {
        let t = parse("time,x\n1,\n2,3,4\n3\n4,5").unwrap();
        assert_eq!(t.lines, vec![2, 5]);
        assert_eq!(t.missing, vec![(0, 0b10)]);
        assert_eq!(t.ragged, vec![3, 4]);
    }

    #[test]
    fn bad_number_names_line_and_column() {
        let e = parse("time,x\n1,2\n2,abc\n").unwrap_err().to_string();
        assert_eq!(
            e,
            "/b/f.csv:3: column `x`: cannot parse `abc` as a number (expected e.g. `12.5` or `1.25e3`)"
        );
    }

    #[test]
    fn missing_column_lists_header() {
        let e = parse("#c\ntime,y\n1,2\n").unwrap_err().to_string();
        assert!(
            e.starts_with("/b/f.csv:2: missing required column `x` (the header has: time, y)"),
            "{e}"
        );
    }

    #[test]
    fn text_column_interned() {
        let t = parse_csv(
            b"time,x\n1,B\n2,A\n3,B\n",
            Path::new("l.csv"),
            "l.csv",
            NAMES,
            Some(1),
        )
        .unwrap();
        assert_eq!(t.texts, vec!["B".to_string(), "A".to_string()]);
        assert_eq!(t.cols[1], vec![0.0, 1.0, 0.0]);
    }

    #[test]
    fn empty_file_has_no_header() {
        assert!(!parse("").unwrap().has_header);
        assert!(!parse("# only\n\n").unwrap().has_header);
    }
}
