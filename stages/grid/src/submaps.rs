//! Submap membership of pings: from the SLAM stage's `submaps.csv`, or fixed time chunks.

use crate::GridError;
use seachange_core::layout::slam_submaps::{FIRST_PING_TIME, ID, LAST_PING_TIME};
use std::path::Path;

/// One submap's time span.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SubmapSpan {
    /// Submap id.
    pub id: u32,
    /// Time of its first ping, s.
    pub first_ping_time_s: f64,
    /// Time of its last ping, s.
    pub last_ping_time_s: f64,
}

/// Read `submaps.csv` (columns `id`, `first_ping_time`, `last_ping_time`, any others ignored).
pub fn read_submaps_csv(path: &Path) -> Result<Vec<SubmapSpan>, GridError> {
    let text = std::fs::read_to_string(path).map_err(|source| GridError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let shown = path.display();
    let mut lines = text.lines().enumerate();
    let Some((_, header)) = lines.next() else {
        return Err(GridError::Input(format!(
            "{shown}: empty file, expected a header"
        )));
    };
    let cols: Vec<&str> = header.split(',').map(str::trim).collect();
    let find = |name: &str| {
        cols.iter().position(|c| *c == name).ok_or_else(|| {
            GridError::Input(format!(
                "{shown}:1: missing column `{name}` (header: {header})"
            ))
        })
    };
    let (ci, cf, cl) = (find(ID)?, find(FIRST_PING_TIME)?, find(LAST_PING_TIME)?);
    let mut out = Vec::new();
    for (i, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        let get = |c: usize, name: &str| {
            f.get(c).copied().ok_or_else(|| {
                GridError::Input(format!("{shown}:{}: missing field `{name}`", i + 1))
            })
        };
        let bad = |name: &str, v: &str| {
            GridError::Input(format!(
                "{shown}:{}: `{name}` = `{v}` is not a number",
                i + 1
            ))
        };
        let id_s = get(ci, ID)?;
        let id: u32 = id_s.parse().map_err(|_| bad(ID, id_s))?;
        let a_s = get(cf, FIRST_PING_TIME)?;
        let a: f64 = a_s.parse().map_err(|_| bad(FIRST_PING_TIME, a_s))?;
        let b_s = get(cl, LAST_PING_TIME)?;
        let b: f64 = b_s.parse().map_err(|_| bad(LAST_PING_TIME, b_s))?;
        if !(a.is_finite() && b.is_finite() && b >= a) {
            return Err(GridError::Input(format!(
                "{shown}:{}: {FIRST_PING_TIME} {a} .. {LAST_PING_TIME} {b} is not a valid span",
                i + 1
            )));
        }
        out.push(SubmapSpan {
            id,
            first_ping_time_s: a,
            last_ping_time_s: b,
        });
    }
    out.sort_by(|x, y| x.first_ping_time_s.total_cmp(&y.first_ping_time_s));
    Ok(out)
}

/// Submap id of each ping: the span containing its time; pings outside every span get ids of
/// fixed `chunk_s` chunks numbered after the largest span id (so they never merge with a span).
pub fn submap_of_pings(ping_time_s: &[f64], spans: &[SubmapSpan], chunk_s: f64) -> Vec<u32> {
    let t0 = ping_time_s
        .iter()
        .copied()
        .find(|t| t.is_finite())
        .unwrap_or(0.0);
    let base = spans
        .iter()
        .map(|s| s.id)
        .max()
        .map_or(0, |m| m.saturating_add(1));
    let chunk = |t: f64| -> u32 {
        let k = if chunk_s > 0.0 && t.is_finite() {
            ((t - t0) / chunk_s).floor().max(0.0)
        } else {
            0.0
        };
        base.saturating_add(k.min(f64::from(u32::MAX / 2)) as u32)
    };
    ping_time_s
        .iter()
        .map(|&t| {
            // Last span starting at or before t.
            let i = spans.partition_point(|s| s.first_ping_time_s <= t);
            match i.checked_sub(1).and_then(|j| spans.get(j)) {
                Some(s) if t <= s.last_ping_time_s => s.id,
                _ => chunk(t),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_and_assigns() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("submaps.csv");
        std::fs::write(
            &p,
            "id,first_ping_time,last_ping_time,soundings\n1,10.0,19.5,100\n0,0.0,9.5,100\n",
        )
        .unwrap();
        let s = read_submaps_csv(&p).unwrap();
        assert_eq!(s.len(), 2);
        assert_eq!(s[0].id, 0);
        let ids = submap_of_pings(&[0.0, 9.5, 9.7, 10.0, 19.5, 30.0, 95.0], &s, 60.0);
        // 9.7 is in no span: chunk 0 after id 1 → 2; 95 s → chunk 1 → 3.
        assert_eq!(ids, vec![0, 0, 2, 1, 1, 2, 3]);
        // Fallback only.
        assert_eq!(
            submap_of_pings(&[5.0, 64.0, 130.0], &[], 60.0),
            vec![0, 0, 2]
        );
    }

    #[test]
    fn errors_name_the_line() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("submaps.csv");
        std::fs::write(&p, "id,first_ping_time,last_ping_time\n0,0,1\n1,x,2\n").unwrap();
        let e = read_submaps_csv(&p).unwrap_err().to_string();
        assert!(e.contains(":3:") && e.contains("first_ping_time"), "{e}");
        std::fs::write(&p, "id,first\n").unwrap();
        let e = read_submaps_csv(&p).unwrap_err().to_string();
        assert!(
            e.contains("last_ping_time") || e.contains("first_ping_time"),
            "{e}"
        );
    }
}
