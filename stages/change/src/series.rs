//! The monitoring series (`[change] series = true`): one node (scope `series`) over the change
//! nodes of every consecutive epoch pair and of the first-to-last pair, writing
//! `changes/series.csv` with the cumulative volumes.
//!
//! Epochs are ordered by first appearance in `[[sessions]]` (the pairs, and so the DAG, are known
//! before anything runs); this node checks that the order is also that of the epochs' first
//! ping times (the earliest navigation sample of any of its sessions) and fails, naming the
//! epochs, when it is not.
//!
//! Volumes are the region budgets of each pair (cells significant at any scale, after the
//! multi-scale test; see `budget.rs`). With V_k the lowering (or raising, or net) volume of the
//! consecutive pair k−1 → k and σ_k its 1-σ, the cumulative volume up to epoch n is
//! C_n = Σ_{k≤n} V_k with σ(C_n) = √(Σ σ_k²): the pairs are treated as independent. (Two
//! consecutive pairs share the middle epoch's surface, whose error enters them with opposite
//! signs; for the *net* volume this correlation is negative and the quadrature sum is
//! conservative.) The direct first-to-last comparison is written beside the cumulative rows
//! (`kind = direct`): its net volume and the last cumulative net volume measure the same thing
//! by two routes, which is a check a user can read off the table.

use crate::params::ChangeParams;
use seachange_core::atomic::write_atomic_with;
use seachange_core::change_pairs::series_of;
use seachange_core::navtable::NavTable;
use seachange_core::stage::{StageContext, StageError, Warning};
use serde_json::{Value, json};
use std::io::Write;

/// The header of `changes/series.csv`.
pub const SERIES_HEADER: &str = "method,kind,pair,from_epoch,to_epoch,to_time_s,lowering_m3,lowering_sigma_m3,raising_m3,raising_sigma_m3,net_m3,net_sigma_m3,cumulative_lowering_m3,cumulative_lowering_sigma_m3,cumulative_raising_m3,cumulative_raising_sigma_m3,cumulative_net_m3,cumulative_net_sigma_m3";

/// A volume and its 1-σ, m³.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Volume {
    /// Value, m³.
    pub m3: f64,
    /// 1-σ, m³.
    pub sigma_m3: f64,
}

impl Volume {
    fn add(self, o: Volume) -> Volume {
        Volume {
            m3: self.m3 + o.m3,
            sigma_m3: self.sigma_m3.hypot(o.sigma_m3),
        }
    }
}

/// The region budget of one pair and method: lowering, raising, net.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PairVolumes {
    /// Material removed (positive), m³.
    pub lowering: Volume,
    /// Material added (positive), m³.
    pub raising: Volume,
    /// Raising − lowering, m³.
    pub net: Volume,
}

impl PairVolumes {
    /// From a `budget_<method>.json` value (`regions`); `None` when a field is missing.
    pub fn from_budget(b: &Value) -> Option<PairVolumes> {
        let r = &b["regions"];
        let vol = |part: &Value, v: &str, s: &str| -> Option<Volume> {
            Some(Volume {
                m3: part[v].as_f64()?,
                sigma_m3: part[s].as_f64()?,
            })
        };
        Some(PairVolumes {
            lowering: vol(&r["lowering"], "volume_m3", "volume_sigma_m3")?,
            raising: vol(&r["raising"], "volume_m3", "volume_sigma_m3")?,
            net: vol(r, "net_m3", "net_sigma_m3")?,
        })
    }

    fn add(self, o: PairVolumes) -> PairVolumes {
        PairVolumes {
            lowering: self.lowering.add(o.lowering),
            raising: self.raising.add(o.raising),
            net: self.net.add(o.net),
        }
    }
}

/// One row of the series table.
#[derive(Debug, Clone, PartialEq)]
pub struct SeriesRow {
    /// `start` (the first epoch, zero change), `consecutive` or `direct` (first to last).
    pub kind: &'static str,
    /// The epochs compared (`from` = `to` for `start`).
    pub from: String,
    /// The later epoch.
    pub to: String,
    /// First ping time of `to`, s (UNIX).
    pub to_time_s: f64,
    /// This pair's volumes.
    pub pair: PairVolumes,
    /// Cumulative volumes from the first epoch (the direct pair's own for `direct`).
    pub cumulative: PairVolumes,
}

/// The rows of one method: `start`, each consecutive pair with the running sum, then the
/// direct pair. `steps` are the consecutive pairs' volumes in order, `times` the epochs' first
/// ping times.
pub fn series_rows(
    epochs: &[String],
    times: &[f64],
    steps: &[PairVolumes],
    direct: Option<PairVolumes>,
) -> Vec<SeriesRow> {
    let mut rows = Vec::new();
    let (Some(first), Some(&t0)) = (epochs.first(), times.first()) else {
        return rows;
    };
    rows.push(SeriesRow {
        kind: "start",
        from: first.clone(),
        to: first.clone(),
        to_time_s: t0,
        pair: PairVolumes::default(),
        cumulative: PairVolumes::default(),
    });
    let mut acc = PairVolumes::default();
    for (k, v) in steps.iter().enumerate() {
        acc = acc.add(*v);
        rows.push(SeriesRow {
            kind: "consecutive",
            from: epochs[k].clone(),
            to: epochs[k + 1].clone(),
            to_time_s: times[k + 1],
            pair: *v,
            cumulative: acc,
        });
    }
    if let (Some(d), Some(last), Some(&tl)) = (direct, epochs.last(), times.last()) {
        rows.push(SeriesRow {
            kind: "direct",
            from: first.clone(),
            to: last.clone(),
            to_time_s: tl,
            pair: d,
            cumulative: d,
        });
    }
    rows
}

/// The first ping time of every epoch (earliest navigation sample of its sessions), checked to
/// increase in config order.
fn epoch_times(ctx: &StageContext<'_>, epochs: &[String]) -> Result<Vec<f64>, StageError> {
    let mut times = Vec::new();
    for e in epochs {
        let mut t = f64::INFINITY;
        for s in ctx.site.epoch_sessions(e) {
            let path = ctx
                .input_of("navigation", s.name())?
                .join(seachange_core::methods::DR.nav_file);
            let nav = NavTable::read_csv(&path).map_err(StageError::failed)?;
            t = nav.time_s.iter().copied().fold(t, f64::min);
        }
        times.push(t);
    }
    check_order(epochs, &times).map_err(StageError::msg)?;
    Ok(times)
}

/// The epochs' first ping times must increase in config order.
fn check_order(epochs: &[String], times: &[f64]) -> Result<(), String> {
    for k in 1..times.len().min(epochs.len()) {
        if times[k].partial_cmp(&times[k - 1]) != Some(std::cmp::Ordering::Greater) {
            return Err(format!(
                "[change] series: epoch `{}` comes after `{}` in [[sessions]] but its first ping ({:.0} s) is not later ({:.0} s); list the sessions in time order",
                epochs[k],
                epochs[k - 1],
                times[k],
                times[k - 1]
            ));
        }
    }
    Ok(())
}

fn write_rows(path: &std::path::Path, rows: &[(String, Vec<SeriesRow>)]) -> Result<(), StageError> {
    write_atomic_with(path, |w| {
        writeln!(w, "{SERIES_HEADER}")?;
        for (m, rs) in rows {
            for r in rs {
                let (p, c) = (&r.pair, &r.cumulative);
                writeln!(
                    w,
                    "{m},{},{}__{},{},{},{:.3},{},{},{},{},{},{},{},{},{},{},{},{}",
                    r.kind,
                    r.from,
                    r.to,
                    r.from,
                    r.to,
                    r.to_time_s,
                    p.lowering.m3,
                    p.lowering.sigma_m3,
                    p.raising.m3,
                    p.raising.sigma_m3,
                    p.net.m3,
                    p.net.sigma_m3,
                    c.lowering.m3,
                    c.lowering.sigma_m3,
                    c.raising.m3,
                    c.raising.sigma_m3,
                    c.net.m3,
                    c.net.sigma_m3
                )?;
            }
        }
        Ok(())
    })
    .map_err(StageError::failed)
}

/// Run the series node.
pub fn run_series(ctx: &mut StageContext<'_>, p: &ChangeParams) -> Result<(), StageError> {
    let epochs = ctx.site.epochs();
    let times = epoch_times(ctx, &epochs)?;
    let pairs = series_of(&ctx.site.changes, &epochs);
    let consecutive = epochs.len() - 1;
    let mut rows = Vec::new();
    let mut summary = serde_json::Map::new();
    for method in p.nav_methods() {
        let m = method.name;
        let mut vols = Vec::new();
        for pair in &pairs {
            let path = ctx
                .input_of("change", &pair.scope())?
                .join(seachange_core::layout::products::budget_json(m));
            let v = std::fs::read_to_string(&path)
                .ok()
                .and_then(|t| serde_json::from_str::<Value>(&t).ok())
                .and_then(|b| PairVolumes::from_budget(&b));
            vols.push(v);
        }
        let steps: Option<Vec<PairVolumes>> = vols.iter().take(consecutive).copied().collect();
        let Some(steps) = steps else {
            ctx.warn(Warning::new(
                "series_method_missing",
                format!("series: some consecutive epoch pair has no {m} change; {m} is left out of the series"),
            ));
            continue;
        };
        let direct = vols.get(consecutive).copied().flatten();
        let r = series_rows(&epochs, &times, &steps, direct);
        let col = |f: &dyn Fn(&SeriesRow) -> f64| -> Vec<Value> {
            r.iter()
                .filter(|x| x.kind != "direct")
                .map(|x| json!(f(x)))
                .collect()
        };
        summary.insert(
            m.to_string(),
            json!({
                "cumulative_lowering_m3": col(&|x| x.cumulative.lowering.m3),
                "cumulative_lowering_sigma_m3": col(&|x| x.cumulative.lowering.sigma_m3),
                "cumulative_raising_m3": col(&|x| x.cumulative.raising.m3),
                "cumulative_raising_sigma_m3": col(&|x| x.cumulative.raising.sigma_m3),
                "cumulative_net_m3": col(&|x| x.cumulative.net.m3),
                "cumulative_net_sigma_m3": col(&|x| x.cumulative.net.sigma_m3),
                "direct_net_m3": direct.map(|d| d.net.m3),
                "direct_net_sigma_m3": direct.map(|d| d.net.sigma_m3),
            }),
        );
        rows.push((m.to_string(), r));
    }
    write_rows(
        &ctx.artifact_dir
            .join(seachange_core::layout::products::SERIES_CSV),
        &rows,
    )?;
    ctx.publish(
        seachange_core::layout::products::SERIES_CSV,
        &format!("changes/{}", seachange_core::layout::products::SERIES_CSV),
    );
    summary.insert("epochs".into(), json!(epochs));
    summary.insert("first_ping_time_s".into(), json!(times));
    ctx.summary("series", Value::Object(summary));
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(m3: f64, s: f64) -> Volume {
        Volume { m3, sigma_m3: s }
    }

    #[test]
    fn cumulative_sums_values_and_adds_sigmas_in_quadrature() {
        let step = |l: f64, r: f64| PairVolumes {
            lowering: v(l, 0.3),
            raising: v(r, 0.4),
            net: v(r - l, 0.5),
        };
        let epochs: Vec<String> = ["a", "b", "c"].map(String::from).to_vec();
        let rows = series_rows(
            &epochs,
            &[0.0, 10.0, 20.0],
            &[step(1.0, 0.5), step(0.25, 2.0)],
            Some(step(1.1, 2.4)),
        );
        let kinds: Vec<&str> = rows.iter().map(|r| r.kind).collect();
        assert_eq!(kinds, ["start", "consecutive", "consecutive", "direct"]);
        assert_eq!(rows[0].cumulative, PairVolumes::default());
        let last = &rows[2].cumulative;
        assert!((last.lowering.m3 - 1.25).abs() < 1e-12);
        assert!((last.raising.m3 - 2.5).abs() < 1e-12);
        assert!((last.net.m3 - 1.25).abs() < 1e-12);
        assert!((last.lowering.sigma_m3 - 0.3 * 2f64.sqrt()).abs() < 1e-12);
        assert!((last.net.sigma_m3 - 0.5 * 2f64.sqrt()).abs() < 1e-12);
        assert_eq!((rows[2].from.as_str(), rows[2].to.as_str()), ("b", "c"));
        assert!(
            (rows[3].cumulative.net.m3 - 1.3).abs() < 1e-12
                && rows[3].cumulative.net.sigma_m3 == 0.5
        );
        assert_eq!(rows[2].to_time_s, 20.0);
    }

    #[test]
    fn epochs_out_of_time_order_are_refused_by_name() {
        let e: Vec<String> = ["a", "b", "c"].map(String::from).to_vec();
        assert!(check_order(&e, &[1.0, 2.0, 3.0]).is_ok());
        let m = check_order(&e, &[1.0, 3.0, 2.0]).unwrap_err();
        assert!(m.contains("`c` comes after `b`"), "{m}");
        assert!(check_order(&e, &[1.0, f64::NAN, 3.0]).is_err());
    }

    #[test]
    fn budget_volumes_are_read_and_missing_fields_refused() {
        let b = json!({"regions": {
            "lowering": {"volume_m3": 1.0, "volume_sigma_m3": 0.1},
            "raising": {"volume_m3": 2.0, "volume_sigma_m3": 0.2},
            "net_m3": 1.0, "net_sigma_m3": 0.25}});
        let p = PairVolumes::from_budget(&b).unwrap();
        assert_eq!(p.raising, v(2.0, 0.2));
        assert_eq!(p.net, v(1.0, 0.25));
        assert!(PairVolumes::from_budget(&json!({"regions": {}})).is_none());
    }
}
