//! DVL bottom-lock dropouts: the intervals where the DVL gave no velocity (samples with
//! `bottom_lock = 0`, or a gap in its records longer than `max_dvl_gap_s`), and which pings
//! fall inside one.
//!
//! Inside a dropout the dead reckoning holds the velocity by the process model, so a submap
//! built across one would carry that drift in its "rigid" shape and registration would
//! misread it as an offset. Submaps therefore end where a dropout starts and where it ends
//! (`submaps::split`); the dropout's pings form submaps of their own that are never
//! registered, and the conditional DR factor across the dropout carries its (larger)
//! uncertainty. Their navigation is bridged between the corrected states on both sides
//! (`slam.rs`).

use seachange_core::navtable::NavTable;
use seachange_survey::types::Dvl;

/// One dropout, `[start_s, end_s)`: from the first sample without lock (or the last sample
/// before a record gap) to the first locked sample after it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dropout {
    /// Start, s.
    pub start_s: f64,
    /// End (lock regained), s.
    pub end_s: f64,
}

impl Dropout {
    /// Duration, s.
    pub fn duration_s(&self) -> f64 {
        self.end_s - self.start_s
    }
}

/// The dropouts of a DVL record, in time order.
pub fn dvl_dropouts(dvl: &Dvl, max_gap_s: f64) -> Vec<Dropout> {
    let mut out: Vec<Dropout> = Vec::new();
    let mut open: Option<f64> = None;
    let mut last_locked: Option<f64> = None;
    let locked = |i: usize| {
        dvl.bottom_lock.get(i).copied().unwrap_or(false)
            && [&dvl.vx_mps, &dvl.vy_mps, &dvl.vz_mps]
                .iter()
                .all(|v| v.get(i).is_some_and(|x| x.is_finite()))
    };
    for (i, &t) in dvl.time_s.iter().enumerate() {
        if !t.is_finite() {
            continue;
        }
        if locked(i) {
            match (open.take(), last_locked) {
                (Some(s), _) => out.push(Dropout {
                    start_s: s,
                    end_s: t,
                }),
                (None, Some(prev)) if t - prev > max_gap_s => out.push(Dropout {
                    start_s: prev,
                    end_s: t,
                }),
                _ => {}
            }
            last_locked = Some(t);
        } else if open.is_none() {
            open = Some(last_locked.map_or(t, |p| if t - p > max_gap_s { p } else { t }));
        }
    }
    if let Some(s) = open {
        let end = dvl.time_s.last().copied().unwrap_or(s);
        out.push(Dropout {
            start_s: s,
            end_s: end.max(s),
        });
    }
    out
}

/// Per ping: does it fall inside a dropout (`start_s < t < end_s`)? A ping at the lock-loss
/// instant still has the last velocity; the ping at regain has a fresh one.
pub fn pings_in_dropout(ping_time_s: &[f64], dropouts: &[Dropout]) -> Vec<bool> {
    ping_time_s
        .iter()
        .map(|&t| dropouts.iter().any(|d| t > d.start_s && t < d.end_s))
        .collect()
}

/// What a dropout did to a session's navigation (`summary.json` → `dvl_dropouts`).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct DropoutReport {
    /// Start, s after the session's first ping.
    pub start_s: f64,
    /// Duration, s.
    pub duration_s: f64,
    /// Pings inside it.
    pub pings: usize,
    /// Growth of the DR horizontal 1-σ across it, `√(σ²_h(end) − σ²_h(start))`, m.
    pub dr_sigma_growth_m: f64,
    /// Horizontal 1-σ of the corrected navigation at the first ping after it, m (NaN when the
    /// session ends inside it); includes the session's absolute georeferencing σ.
    pub sigma_after_m: f64,
    /// The same less the part common to every ping of the session (its smallest σ): the
    /// uncertainty of the place relative to the rest of the map, m.
    pub relative_sigma_after_m: f64,
}

fn sigma_h2(nav: &NavTable, i: usize) -> f64 {
    nav.sigma_north_m[i].powi(2) + nav.sigma_east_m[i].powi(2)
}

/// One report per dropout that overlaps the pings; `corrected` and `dr` are per ping.
pub fn reports(dropouts: &[Dropout], corrected: &NavTable, dr: &NavTable) -> Vec<DropoutReport> {
    let t = &dr.time_s;
    let Some(&t0) = t.first() else {
        return Vec::new();
    };
    let common = (0..corrected.len())
        .map(|i| sigma_h2(corrected, i))
        .filter(|v| v.is_finite())
        .fold(f64::INFINITY, f64::min);
    dropouts
        .iter()
        .filter(|d| d.end_s >= t0 && d.start_s <= t[t.len() - 1])
        .map(|d| {
            let before = t.iter().rposition(|&x| x <= d.start_s).unwrap_or(0);
            let after = t.iter().position(|&x| x >= d.end_s);
            let last_in = after.map_or(t.len() - 1, |a| a.saturating_sub(1));
            let pings = t.iter().filter(|&&x| x > d.start_s && x < d.end_s).count();
            let growth = (sigma_h2(dr, last_in.max(before)) - sigma_h2(dr, before)).max(0.0);
            let after_h2 = after
                .filter(|&a| a < corrected.len())
                .map_or(f64::NAN, |a| sigma_h2(corrected, a));
            DropoutReport {
                start_s: d.start_s - t0,
                duration_s: d.duration_s(),
                pings,
                dr_sigma_growth_m: growth.sqrt(),
                sigma_after_m: after_h2.sqrt(),
                relative_sigma_after_m: (after_h2 - common).max(0.0).sqrt(),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dvl(times: &[f64], lock: &[bool]) -> Dvl {
        let v: Vec<f64> = lock
            .iter()
            .map(|&l| if l { 0.1 } else { f64::NAN })
            .collect();
        Dvl {
            time_s: times.to_vec(),
            vx_mps: v.clone(),
            vy_mps: v.clone(),
            vz_mps: v,
            bottom_lock: lock.to_vec(),
        }
    }

    #[test]
    fn unlocked_runs_and_record_gaps_are_dropouts() {
        let t: Vec<f64> = (0..20).map(|k| k as f64 * 0.2).collect();
        let mut lock = vec![true; 20];
        for l in lock.iter_mut().take(9).skip(5) {
            *l = false;
        }
        let d = dvl_dropouts(&dvl(&t, &lock), 1.0);
        assert_eq!(d.len(), 1);
        assert!((d[0].start_s - 1.0).abs() < 1e-12 && (d[0].end_s - 1.8).abs() < 1e-12);
        // A 2 s gap in the records (no samples) is a dropout from the last sample before it.
        let mut t2 = t.clone();
        for x in t2.iter_mut().skip(10) {
            *x += 2.0;
        }
        let d = dvl_dropouts(&dvl(&t2, &[true; 20]), 1.0);
        assert_eq!(d.len(), 1);
        assert!((d[0].start_s - 1.8).abs() < 1e-12 && (d[0].end_s - 4.0).abs() < 1e-12);
        // Unlocked to the end of the record.
        let mut lock = vec![true; 20];
        lock[15..].iter_mut().for_each(|l| *l = false);
        let d = dvl_dropouts(&dvl(&t, &lock), 1.0);
        assert_eq!(d.len(), 1);
        assert!((d[0].end_s - 3.8).abs() < 1e-12);
        // No dropout at all.
        assert!(dvl_dropouts(&dvl(&t, &[true; 20]), 1.0).is_empty());
        let inside = pings_in_dropout(
            &[0.9, 1.0, 1.4, 1.8, 2.0],
            &[Dropout {
                start_s: 1.0,
                end_s: 1.8,
            }],
        );
        assert_eq!(inside, [false, false, true, false, false]);
    }
}
