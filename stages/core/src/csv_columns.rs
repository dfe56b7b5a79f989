//! The named columns of a small comma-separated table (a stage's CSV output read by a later
//! stage: `submaps.csv`, `links.csv`, `anchors.csv`), as text.

use std::path::Path;

/// A numeric cell of such a table; NaN when empty or not a number (e.g. `inf` parses).
pub fn number(cell: &str) -> f64 {
    cell.trim().parse().unwrap_or(f64::NAN)
}

/// The `wanted` columns of every data row of the CSV at `path`, in that order; an error names
/// the file and the missing column.
///
/// # Errors
///
/// A message naming the file when it cannot be read, or when its header lacks one of the
/// `wanted` columns.
pub fn read_csv_columns(path: &Path, wanted: &[&str]) -> Result<Vec<Vec<String>>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let cols: Vec<usize> = wanted
        .iter()
        .map(|w| header.iter().position(|h| h == w))
        .collect::<Option<_>>()
        .ok_or_else(|| {
            format!(
                "{} lacks one of the columns {}",
                path.display(),
                wanted.join(", ")
            )
        })?;
    Ok(lines
        .filter(|l| !l.is_empty())
        .map(|line| {
            let f: Vec<&str> = line.split(',').collect();
            cols.iter()
                .map(|&k| f.get(k).copied().unwrap_or_default().to_string())
                .collect()
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn columns_by_name() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("t.csv");
        std::fs::write(&p, "a,b,c\n1,2,3\n4,5,6\n").unwrap();
        assert_eq!(
            read_csv_columns(&p, &["c", "a"]).unwrap(),
            vec![vec!["3", "1"], vec!["6", "4"]]
        );
        let e = read_csv_columns(&p, &["d"]).unwrap_err();
        assert!(e.contains("t.csv") && e.contains('d'), "{e}");
    }
}
