//! Validation and repair of a [`RawTable`]: drop rows with missing values, check value rules
//! (errors naming file, line/row and column), sort, drop duplicates, list time gaps.
//! Every repair is recorded as a [`Warning`] with a count and the first few locations.

use crate::error::SurveyError;
use crate::table::RawTable;
use seachange_core::stage::Warning;
use std::cmp::Ordering;

/// How many line numbers a warning lists.
pub const FIRST_LINES: usize = 5;

fn first(lines: impl IntoIterator<Item = u32>) -> Vec<u64> {
    let mut v: Vec<u64> = lines.into_iter().map(u64::from).collect();
    v.sort_unstable();
    v.truncate(FIRST_LINES);
    v
}

/// A repair warning about table `t`: `code`, `message`, and the count and first few of the
/// `lines` concerned.
fn table_warning(t: &RawTable, code: &str, message: String, lines: &[u32]) -> Warning {
    Warning::new(code, message)
        .in_file(&t.rel)
        .with_lines(lines.len() as u64, first(lines.iter().copied()))
}

fn plural(n: usize, one: &str, many: &str) -> String {
    if n == 1 {
        format!("1 {one}")
    } else {
        format!("{n} {many}")
    }
}

/// Keep only the records where `keep[i]`.
pub(crate) fn retain(t: &mut RawTable, keep: &[bool]) {
    for c in &mut t.cols {
        let mut k = keep.iter();
        c.retain(|_| k.next().copied().unwrap_or(false));
    }
    let mut k = keep.iter();
    t.lines.retain(|_| k.next().copied().unwrap_or(false));
}

/// Warn about ragged CSV lines, then drop records with missing values unless `allowed(t, row,
/// mask)` says the missing fields are acceptable.
pub(crate) fn drop_missing(
    t: &mut RawTable,
    warnings: &mut Vec<Warning>,
    allowed: impl Fn(&RawTable, usize, u64) -> bool,
) {
    if !t.ragged.is_empty() {
        warnings.push(table_warning(
            t,
            "ragged_rows",
            format!(
                "{}: {} a different number of fields than the header and {} dropped",
                t.rel,
                plural(t.ragged.len(), "line has", "lines have"),
                if t.ragged.len() == 1 { "was" } else { "were" }
            ),
            &t.ragged,
        ));
    }
    let mut keep = vec![true; t.rows()];
    let mut dropped = Vec::new();
    let mut cols = 0u64;
    for &(row, mask) in &t.missing {
        if !allowed(t, row, mask)
            && let Some(k) = keep.get_mut(row)
        {
            *k = false;
            dropped.push(t.lines.get(row).copied().unwrap_or(0));
            cols |= mask;
        }
    }
    t.missing.clear();
    if dropped.is_empty() {
        return;
    }
    let names: Vec<&str> = t
        .names
        .iter()
        .enumerate()
        .filter(|(j, _)| cols & (1 << j) != 0)
        .map(|(_, n)| *n)
        .collect();
    warnings.push(table_warning(
        t,
        "missing_values",
        format!(
            "{}: {} with missing values (empty fields in {}) dropped",
            t.rel,
            plural(dropped.len(), "row", "rows"),
            names.join(", ")
        ),
        &dropped,
    ));
    retain(t, &keep);
}

/// A value rule for one column.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Rule {
    /// A finite time.
    Time,
    /// Any finite value.
    Finite,
    /// Finite or NaN (NaN already vetted as allowed).
    FiniteOrNan,
    /// Finite in `[lo, hi]`, with a description of the quantity and its unit.
    Within(f64, f64, &'static str, &'static str),
    /// Finite and ≥ 0 (and ≤ max), with a description and unit.
    NonNegative(f64, &'static str, &'static str),
    /// 0 or 1.
    Flag,
    /// A non-negative integer that fits u32.
    Index,
}

fn value_text(v: f64) -> String {
    format!("{v}")
}

/// Check `rule` on column `col` of every record; the first violation is an error.
pub(crate) fn check(t: &RawTable, col: usize, rule: Rule) -> Result<(), SurveyError> {
    let Some(values) = t.cols.get(col) else {
        return Ok(());
    };
    let bad = |v: f64| -> Option<String> {
        match rule {
            Rule::Time => (!v.is_finite()).then(|| {
                format!(
                    "non-finite time `{}`; times must be finite UTC seconds since the UNIX epoch",
                    value_text(v)
                )
            }),
            Rule::Finite => {
                (!v.is_finite()).then(|| format!("non-finite value `{}`", value_text(v)))
            }
            Rule::FiniteOrNan => v
                .is_infinite()
                .then(|| format!("non-finite value `{}`", value_text(v))),
            Rule::Within(lo, hi, what, unit) => {
                if !v.is_finite() {
                    Some(format!("non-finite {what} `{}`", value_text(v)))
                } else if v < lo || v > hi {
                    Some(format!(
                        "{what} {} is outside [{lo}, {hi}] {unit}",
                        value_text(v)
                    ))
                } else {
                    None
                }
            }
            Rule::NonNegative(max, what, unit) => {
                if !v.is_finite() {
                    Some(format!("non-finite {what} `{}`", value_text(v)))
                } else if v < 0.0 {
                    Some(format!(
                        "negative {what} {} {unit}; it must be ≥ 0",
                        value_text(v)
                    ))
                } else if v > max {
                    Some(format!(
                        "{what} {} {unit} is larger than the maximum {max} {unit}",
                        value_text(v)
                    ))
                } else {
                    None
                }
            }
            Rule::Flag => (v != 0.0 && v != 1.0)
                .then(|| format!("`{}` is not a flag; use 1 or 0", value_text(v))),
            Rule::Index => (!(v >= 0.0 && v <= f64::from(u32::MAX) && v.fract() == 0.0))
                .then(|| format!("`{}` is not a non-negative integer", value_text(v))),
        }
    };
    for (row, &v) in values.iter().enumerate() {
        if let Some(msg) = bad(v) {
            return Err(t.err(row, col, msg));
        }
    }
    Ok(())
}

/// Sort by the first `key_cols` columns (stable, so equal keys keep file order) and drop
/// records whose key repeats an earlier one: exact duplicates and conflicting rows are
/// reported separately. Rows out of order in column 0 are reported when `warn_order`.
pub(crate) fn sort_dedupe(
    t: &mut RawTable,
    key_cols: usize,
    key_desc: &str,
    warn_order: bool,
    warnings: &mut Vec<Warning>,
) {
    let n = t.rows();
    if n == 0 || key_cols == 0 || key_cols > t.cols.len() {
        return;
    }
    let late = rows_out_of_time_order(t);
    let needs_sort = (1..n).any(|i| key_order(&t.cols, key_cols, i - 1, i) != Ordering::Less);
    if !needs_sort {
        return;
    }
    if warn_order && !late.is_empty() {
        warnings.push(table_warning(
            t,
            "rows_out_of_order",
            format!(
                "{}: {} out of time order; all rows were sorted by time",
                t.rel,
                plural(late.len(), "row was", "rows were")
            ),
            &late,
        ));
    }
    sort_by_key(t, key_cols);
    let repeats = repeated_keys(t, key_cols);
    warn_repeats(t, key_desc, &repeats, warnings);
    if !repeats.duplicates.is_empty() || !repeats.conflicts.is_empty() {
        retain(t, &repeats.keep);
    }
}

/// Order of rows `a` and `b` by their first `key_cols` columns (`total_cmp`, column by column).
fn key_order(cols: &[Vec<f64>], key_cols: usize, a: usize, b: usize) -> Ordering {
    for c in &cols[..key_cols] {
        match c[a].total_cmp(&c[b]) {
            Ordering::Equal => continue,
            o => return o,
        }
    }
    Ordering::Equal
}

/// Line numbers of the rows whose column-0 time is before the previous row's.
fn rows_out_of_time_order(t: &RawTable) -> Vec<u32> {
    let t0 = &t.cols[0];
    (1..t.rows())
        .filter(|&i| t0[i] < t0[i - 1])
        .map(|i| t.lines[i])
        .collect()
}

/// Stable sort of the rows (and their line numbers) by the key, when not already sorted.
fn sort_by_key(t: &mut RawTable, key_cols: usize) {
    let n = t.rows();
    let sorted = (1..n).all(|i| key_order(&t.cols, key_cols, i - 1, i) != Ordering::Greater);
    if sorted {
        return;
    }
    let mut perm: Vec<u32> = (0..n as u32).collect();
    perm.sort_by(|&a, &b| key_order(&t.cols, key_cols, a as usize, b as usize));
    for c in &mut t.cols {
        let old = std::mem::take(c);
        *c = perm.iter().map(|&i| old[i as usize]).collect();
    }
    let old = std::mem::take(&mut t.lines);
    t.lines = perm.iter().map(|&i| old[i as usize]).collect();
}

/// Rows of a key-sorted table whose key repeats the first row of its run.
#[derive(Debug, Default, PartialEq)]
struct Repeats {
    /// Per row: false for a repeat.
    keep: Vec<bool>,
    /// Line numbers of repeats identical to the first row (NaN equals NaN).
    duplicates: Vec<u32>,
    /// Line numbers of repeats with different values.
    conflicts: Vec<u32>,
}

/// The repeats of a key-sorted table.
fn repeated_keys(t: &RawTable, key_cols: usize) -> Repeats {
    let n = t.rows();
    let mut r = Repeats {
        keep: vec![true; n],
        ..Repeats::default()
    };
    let mut head = 0usize;
    for i in 1..n {
        if key_order(&t.cols, key_cols, head, i) != Ordering::Equal {
            head = i;
            continue;
        }
        r.keep[i] = false;
        let same = t
            .cols
            .iter()
            .all(|c| c[head].to_bits() == c[i].to_bits() || (c[head].is_nan() && c[i].is_nan()));
        if same {
            r.duplicates.push(t.lines[i]);
        } else {
            r.conflicts.push(t.lines[i]);
        }
    }
    r
}

/// The `duplicate_rows` and `conflicting_rows` warnings of `repeats`.
fn warn_repeats(t: &RawTable, key_desc: &str, repeats: &Repeats, warnings: &mut Vec<Warning>) {
    let (dups, conflicts) = (&repeats.duplicates, &repeats.conflicts);
    if !dups.is_empty() {
        warnings.push(table_warning(
            t,
            "duplicate_rows",
            format!(
                "{}: {} dropped",
                t.rel,
                plural(dups.len(), "exact duplicate row", "exact duplicate rows")
            ),
            dups,
        ));
    }
    if !conflicts.is_empty() {
        warnings.push(
            table_warning(
                t,
                "conflicting_rows",
                format!(
                    "{}: {} the {key_desc} of an earlier row with different values and {} dropped (the earlier row was kept)",
                    t.rel,
                    plural(conflicts.len(), "row repeats", "rows repeat"),
                    if conflicts.len() == 1 { "was" } else { "were" }
                ),
                conflicts,
            )
        );
    }
}

/// List the gaps longer than `threshold_s` between consecutive (sorted) times in column 0.
pub(crate) fn gaps(t: &RawTable, threshold_s: f64, warnings: &mut Vec<Warning>) {
    if !(threshold_s > 0.0 && threshold_s.is_finite()) {
        return;
    }
    let Some(time) = t.cols.first() else {
        return;
    };
    let mut at = Vec::new();
    let mut largest = (0.0f64, 0.0f64);
    for i in 1..time.len() {
        let dt = time[i] - time[i - 1];
        if dt > threshold_s {
            at.push(t.lines[i]);
            if dt > largest.0 {
                largest = (dt, time[i - 1]);
            }
        }
    }
    if at.is_empty() {
        return;
    }
    warnings.push(
        table_warning(
            t,
            "time_gaps",
            format!(
                "{}: {} longer than {threshold_s} s (largest {:.3} s, after time {}); the {} listed {} the first after each gap",
                t.rel,
                plural(at.len(), "gap", "gaps"),
                largest.0,
                largest.1,
                t.unit(),
                if at.len() == 1 { "is" } else { "are" }
            ),
            &at,
        )
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::table::Origin;

    /// A two-column table (`time`, `v`) with lines 1..=n.
    fn table(time: &[f64], v: &[f64]) -> RawTable {
        let mut t = RawTable::new("x.csv".into(), "nav/x.csv", Origin::Csv, &["time", "v"]);
        t.cols = vec![time.to_vec(), v.to_vec()];
        t.lines = (1..=time.len() as u32).collect();
        t
    }

    #[test]
    fn key_order_compares_column_by_column_with_total_order() {
        let cols = vec![vec![1.0, 1.0, f64::NAN], vec![2.0, 3.0, 0.0]];
        assert_eq!(key_order(&cols, 1, 0, 1), Ordering::Equal);
        assert_eq!(key_order(&cols, 2, 0, 1), Ordering::Less);
        assert_eq!(
            key_order(&cols, 1, 2, 0),
            Ordering::Greater,
            "NaN sorts last"
        );
    }

    #[test]
    fn sort_by_key_is_stable_and_moves_the_line_numbers() {
        let mut t = table(&[3.0, 1.0, 3.0, 2.0], &[10.0, 11.0, 12.0, 13.0]);
        assert_eq!(rows_out_of_time_order(&t), vec![2, 4]);
        sort_by_key(&mut t, 1);
        assert_eq!(t.cols[0], vec![1.0, 2.0, 3.0, 3.0]);
        assert_eq!(t.cols[1], vec![11.0, 13.0, 10.0, 12.0]);
        assert_eq!(t.lines, vec![2, 4, 1, 3]);
    }

    #[test]
    fn repeats_split_into_duplicates_and_conflicts() {
        let t = table(
            &[1.0, 1.0, 1.0, 2.0, 2.0],
            &[5.0, 5.0, 6.0, f64::NAN, f64::NAN],
        );
        let r = repeated_keys(&t, 1);
        assert_eq!(r.keep, vec![true, false, false, true, false]);
        assert_eq!(r.duplicates, vec![2, 5]);
        assert_eq!(r.conflicts, vec![3]);
        let mut w = Vec::new();
        warn_repeats(&t, "time", &r, &mut w);
        assert_eq!(w.len(), 2);
        assert_eq!(w[0].code, "duplicate_rows");
        assert_eq!(w[0].message, "nav/x.csv: 2 exact duplicate rows dropped");
        assert_eq!(w[1].code, "conflicting_rows");
        assert!(
            w[1].message
                .contains("1 row repeats the time of an earlier row"),
            "{}",
            w[1].message
        );
    }

    #[test]
    fn sort_dedupe_sorts_warns_and_drops() {
        let mut t = table(&[2.0, 1.0, 2.0], &[7.0, 8.0, 7.0]);
        let mut w = Vec::new();
        sort_dedupe(&mut t, 1, "time", true, &mut w);
        assert_eq!(t.cols[0], vec![1.0, 2.0]);
        assert_eq!(t.lines, vec![2, 1]);
        let codes: Vec<&str> = w.iter().map(|w| w.code.as_str()).collect();
        assert_eq!(codes, ["rows_out_of_order", "duplicate_rows"]);
        // Already strictly increasing: untouched, no warnings.
        let mut t = table(&[1.0, 2.0], &[0.0, 0.0]);
        let mut w = Vec::new();
        sort_dedupe(&mut t, 1, "time", true, &mut w);
        assert!(w.is_empty() && t.lines == vec![1, 2]);
    }
}
