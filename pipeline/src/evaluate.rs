//! `seachange evaluate CONFIG`: navigation and bathymetry errors against simulated truth.
//!
//! For every session whose bundle carries `truth/` (simulated sessions), this reads the
//! published navigation tables and bathymetry GeoTIFFs of the last run and computes the
//! metrics of docs/evaluation.md. Grid cells are mapped from the site CRS back to the local
//! NED frame through the same fitted projection the grid stage uses, then compared with the
//! true terrain of the session's epoch.

use crate::PipelineError;
use crate::cache::StatCache;
use crate::engine;
use crate::explain::Why;
use crate::plan::Plan;
use seachange_core::geodesy::LocalFrame;
use seachange_core::methods::{AIDED, DR, MERGED, NAV_METHODS, SLAM};
use seachange_core::stage::NodeId;
use seachange_report::{MethodAccuracy, NavigationAccuracy, SessionAccuracy};
use seachange_sim::Truth;
use seachange_sim::evaluate::{BathyMetrics, NavMetrics, bathy_metrics_points, nav_metrics_file};
use serde::Serialize;
use std::collections::BTreeMap;

/// Navigation methods evaluated, in report order (the one list of `seachange_core::methods`).
pub const METHODS: [&str; 4] = [DR.name, AIDED.name, SLAM.name, MERGED.name];

/// Metrics of one session.
#[derive(Debug, Clone, Serialize)]
pub struct SessionEvaluation {
    /// Session name.
    pub session: String,
    /// Why nothing was evaluated, if so.
    pub skipped: Option<String>,
    /// Navigation metrics per method.
    pub navigation: BTreeMap<String, NavMetrics>,
    /// Bathymetry metrics per method, after shifting the grid by the method's best constant
    /// horizontal navigation offset (the map's shape, which is what navigation smears; a
    /// single session's absolute position is only as good as its USBL).
    pub bathymetry: BTreeMap<String, BathyMetrics>,
    /// Bathymetry metrics per method with the grid where the navigation put it.
    pub bathymetry_raw: BTreeMap<String, BathyMetrics>,
    /// Methods whose files were missing or unreadable, with the reason.
    pub missing: BTreeMap<String, String>,
    /// Per method: the cache key of the current config's artifact that holds its navigation
    /// table, where that artifact exists (the published table is then its copy). Not in
    /// `evaluation.json`; `evaluation_report.json` carries it for the report.
    #[serde(skip)]
    pub navigation_keys: BTreeMap<String, String>,
}

fn bathy_for(
    plan: &Plan,
    truth: &Truth,
    session: &str,
    method: &str,
    offset_ne_m: [f64; 2],
) -> Result<BathyMetrics, String> {
    let tif = plan
        .site
        .output_dir
        .join("sessions")
        .join(session)
        .join(seachange_core::layout::products::bathymetry_tif(method));
    let view = seachange_report::GridView::read_geotiff(&tif, 1).map_err(|e| e.to_string())?;
    let terrain = truth.session_terrain().map_err(|e| e.to_string())?;
    let frame = truth_frame(plan, terrain)?;
    let mut points = Vec::with_capacity(view.values.len());
    for r in 0..view.rows {
        for c in 0..view.cols {
            let Some(elev) = view.get(r, c) else { continue };
            let easting = view.west_m + (c as f64 + 0.5) * view.cell_m;
            let northing = view.north_m - (r as f64 + 0.5) * view.cell_m;
            if let Some((n, e)) = frame.to_ned(easting, northing) {
                points.push((n - offset_ne_m[0], e - offset_ne_m[1], -(elev as f64)));
            }
        }
    }
    bathy_metrics_points(terrain, points.into_iter()).map_err(|e| e.to_string())
}

/// The truth of a simulated session from its ingested bundle, or why there is none.
pub fn session_truth(
    _plan: &Plan,
    statuses: &[engine::NodeStatus],
    name: &str,
) -> Result<Truth, String> {
    let ingest = statuses
        .iter()
        .find(|st| st.id.stage == "ingest" && st.id.scope == name);
    let bundle_dir = match ingest {
        Some(st) if st.artifact.is_dir() => {
            seachange_survey::artifact::ingested_bundle_dir(&st.artifact).ok()
        }
        _ => None,
    };
    let Some(bundle_dir) = bundle_dir else {
        return Err("not ingested with the current config: run it first".into());
    };
    let truth_dir = bundle_dir.join("truth");
    if !truth_dir.is_dir() {
        return Err("the bundle has no truth/ folder (not simulated)".into());
    }
    Truth::read(&truth_dir).map_err(|e| format!("cannot read truth: {e}"))
}

/// The projected frame the grid stage would fit over a truth terrain's extent.
pub fn truth_frame(
    plan: &Plan,
    terrain: &seachange_core::grid::Grid<f64>,
) -> Result<seachange_grid::ProjectedFrame, String> {
    let s = terrain.spec;
    let local = LocalFrame::new(plan.site.site.origin_lat_deg, plan.site.site.origin_lon_deg);
    let extent = [
        s.north0_m,
        s.east0_m,
        s.north0_m + s.rows as f64 * s.cell_m,
        s.east0_m + s.cols as f64 * s.cell_m,
    ];
    seachange_grid::ProjectedFrame::fit(&local, &plan.site.site.crs, extent)
        .map_err(|e| e.to_string())
}

/// Per method, the key of the node holding session `name`'s navigation table, for the nodes
/// whose artifact is in the cache.
fn navigation_keys(statuses: &[engine::NodeStatus], name: &str) -> BTreeMap<String, String> {
    NAV_METHODS
        .iter()
        .filter_map(|m| {
            let id = NodeId::new(m.stage, &m.nav_scope(name));
            let st = statuses.iter().find(|st| st.id == id)?;
            (st.why == Why::Cached).then(|| (m.name.to_string(), st.key.clone()))
        })
        .collect()
}

/// Evaluate every session of a planned config against its truth.
pub fn evaluate(plan: &Plan) -> Result<Vec<SessionEvaluation>, PipelineError> {
    let stat = StatCache::load(&plan.site.output_dir);
    let statuses = engine::decide(plan, &stat, &[])?;
    let mut out = Vec::new();
    for s in &plan.site.sessions {
        let name = s.name().to_string();
        let mut ev = SessionEvaluation {
            session: name.clone(),
            skipped: None,
            navigation: BTreeMap::new(),
            bathymetry: BTreeMap::new(),
            bathymetry_raw: BTreeMap::new(),
            missing: BTreeMap::new(),
            navigation_keys: navigation_keys(&statuses, &name),
        };
        let truth = match session_truth(plan, &statuses, &name) {
            Ok(t) => t,
            Err(why) => {
                ev.skipped = Some(why);
                out.push(ev);
                continue;
            }
        };
        for nav_method in [DR, AIDED, SLAM, MERGED] {
            let m = nav_method.name;
            let csv = plan
                .site
                .output_dir
                .join("sessions")
                .join(&name)
                .join(nav_method.nav_file);
            let offset = match nav_metrics_file(&truth, &csv) {
                Ok(nm) => {
                    let off = [nm.offset_north_m, nm.offset_east_m];
                    ev.navigation.insert(m.to_string(), nm);
                    Some(off)
                }
                Err(e) => {
                    ev.missing.insert(format!("navigation_{m}"), e.to_string());
                    None
                }
            };
            match bathy_for(plan, &truth, &name, m, [0.0, 0.0]) {
                Ok(b) => {
                    ev.bathymetry_raw.insert(m.to_string(), b);
                }
                Err(e) => {
                    ev.missing.insert(format!("bathymetry_{m}"), e);
                }
            }
            if let Some(off) = offset
                && let Ok(b) = bathy_for(plan, &truth, &name, m, off)
            {
                ev.bathymetry.insert(m.to_string(), b);
            }
        }
        out.push(ev);
    }
    Ok(out)
}

/// What the report shows (`evaluation_report.json`): per session its navigation metrics
/// for the methods whose table is the current config's artifact, with that artifact's key.
pub fn navigation_accuracy(evals: &[SessionEvaluation]) -> NavigationAccuracy {
    let sessions = evals
        .iter()
        .map(|ev| SessionAccuracy {
            session: ev.session.clone(),
            skipped: ev.skipped.clone(),
            methods: METHODS
                .iter()
                .filter_map(|m| {
                    let (n, key) = (ev.navigation.get(*m)?, ev.navigation_keys.get(*m)?);
                    Some(MethodAccuracy {
                        method: m.to_string(),
                        navigation_key: key.clone(),
                        horizontal_rms_m: n.horizontal_rms_m,
                        horizontal_rms_offset_removed_m: n.horizontal_rms_offset_removed_m,
                        depth_rms_bias_removed_m: n.depth_rms_bias_removed_m,
                        heading_rms_deg: n.heading_rms_deg,
                        horizontal_nees_mean: n.horizontal_nees_mean,
                    })
                })
                .collect(),
        })
        .collect();
    NavigationAccuracy { sessions }
}

/// A plain-text table of the results. Columns: horizontal RMS raw and with the best constant
/// offset removed (`-c`), depth RMS around the constant bias, heading RMS, mean horizontal NEES,
/// bathymetry median |error| raw, and with the navigation offset and depth bias removed (`-cb`).
pub fn format_table(evals: &[SessionEvaluation]) -> String {
    let mut t = String::new();
    t.push_str(&format!(
        "{:<12} {:<6} {:>10} {:>12} {:>10} {:>10} {:>8} {:>12} {:>12}\n",
        "session",
        "method",
        "horiz_rms",
        "horiz_rms-c",
        "depth_rms",
        "head_rms",
        "nees",
        "bathy_raw",
        "bathy_med-cb"
    ));
    for ev in evals {
        if let Some(why) = &ev.skipped {
            t.push_str(&format!("{:<12} skipped: {why}\n", ev.session));
            continue;
        }
        for m in METHODS {
            let nav = ev.navigation.get(m);
            let b = ev.bathymetry.get(m);
            let braw = ev.bathymetry_raw.get(m);
            if nav.is_none() && b.is_none() {
                continue;
            }
            let f = |x: Option<f64>, unit: &str| {
                x.map(|v| format!("{v:.3}{unit}"))
                    .unwrap_or_else(|| "-".into())
            };
            t.push_str(&format!(
                "{:<12} {:<6} {:>10} {:>12} {:>10} {:>10} {:>8} {:>12} {:>12}\n",
                ev.session,
                m,
                f(nav.map(|n| n.horizontal_rms_m), "m"),
                f(nav.map(|n| n.horizontal_rms_offset_removed_m), "m"),
                f(nav.map(|n| n.depth_rms_bias_removed_m), "m"),
                f(nav.map(|n| n.heading_rms_deg), "°"),
                f(nav.map(|n| n.horizontal_nees_mean), ""),
                f(braw.map(|x| x.median_abs_error_m), "m"),
                f(b.map(|x| x.median_abs_error_bias_removed_m), "m"),
            ));
        }
    }
    t
}

/// How far apart two sessions' maps sit under one method: the difference of their mean
/// navigation errors against truth (the offsets a change map would show as artifacts).
#[derive(Debug, Clone, Serialize)]
pub struct RelativeOffset {
    /// Method.
    pub method: String,
    /// Session a.
    pub a: String,
    /// Session b.
    pub b: String,
    /// |ō_b − ō_a| horizontally, m.
    pub horizontal_m: f64,
    /// |b̄_b − b̄_a| (mean depth errors), m.
    pub vertical_m: f64,
    /// The signed differences (north, east, down), m.
    pub error_ned_m: [f64; 3],
    /// `eᵀ Σ_rel⁻¹ e / 2` of the horizontal difference against the merge's relative
    /// covariance (`merge/relative.csv`; method merged only, else null): 1 when calibrated.
    pub horizontal_nees: Option<f64>,
    /// `|Δ down| / σ_rel,down` against the same file (merged only): the depth-bias
    /// difference's error in σ.
    pub vertical_z: Option<f64>,
    /// The horizontal offset over the pings that lie over the other session's map
    /// ([`crate::evaluate_overlap`]), m; null with fewer than its minimum of pings.
    pub overlap_horizontal_m: Option<f64>,
    /// The signed overlap offset `ō_b − ō_a` (north, east), m.
    pub overlap_error_ne_m: Option<[f64; 2]>,
    /// Pings of a over b's map and of b over a's map.
    pub overlap_pings: Option<[usize; 2]>,
}

/// Relative offsets of every pair of evaluated sessions, per method, sorted by method order.
pub fn relative_offsets(evals: &[SessionEvaluation]) -> Vec<RelativeOffset> {
    let mut out = Vec::new();
    for m in METHODS {
        for (i, a) in evals.iter().enumerate() {
            for b in &evals[i + 1..] {
                let (Some(na), Some(nb)) = (a.navigation.get(m), b.navigation.get(m)) else {
                    continue;
                };
                out.push(RelativeOffset {
                    method: m.to_string(),
                    a: a.session.clone(),
                    b: b.session.clone(),
                    horizontal_m: (nb.offset_north_m - na.offset_north_m)
                        .hypot(nb.offset_east_m - na.offset_east_m),
                    vertical_m: (nb.depth_bias_m - na.depth_bias_m).abs(),
                    error_ned_m: [
                        nb.offset_north_m - na.offset_north_m,
                        nb.offset_east_m - na.offset_east_m,
                        nb.depth_bias_m - na.depth_bias_m,
                    ],
                    horizontal_nees: None,
                    vertical_z: None,
                    overlap_horizontal_m: None,
                    overlap_error_ne_m: None,
                    overlap_pings: None,
                });
            }
        }
    }
    out
}

/// A plain-text table of the relative offsets with each method's worst pair.
pub fn format_relative(rel: &[RelativeOffset]) -> String {
    let mut t = format!(
        "{:<8} {:<12} {:<12} {:>14} {:>12} {:>8} {:>8} {:>10}\n",
        "method",
        "session_a",
        "session_b",
        "horizontal_m",
        "vertical_m",
        "nees_h",
        "z_v",
        "overlap_m"
    );
    let opt = |v: Option<f64>| v.map_or_else(|| "-".to_string(), |x| format!("{x:.2}"));
    for r in rel {
        t.push_str(&format!(
            "{:<8} {:<12} {:<12} {:>14.4} {:>12.4} {:>8} {:>8} {:>10}\n",
            r.method,
            r.a,
            r.b,
            r.horizontal_m,
            r.vertical_m,
            opt(r.horizontal_nees),
            opt(r.vertical_z),
            r.overlap_horizontal_m
                .map_or_else(|| "-".to_string(), |x| format!("{x:.4}"))
        ));
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    fn nav(rms: f64) -> NavMetrics {
        NavMetrics {
            samples: 10,
            skipped: 0,
            horizontal_rms_m: rms,
            horizontal_max_m: 2.0 * rms,
            offset_north_m: 0.5,
            offset_east_m: -0.5,
            horizontal_rms_offset_removed_m: 0.07,
            horizontal_max_offset_removed_m: 0.2,
            depth_rms_m: 0.02,
            depth_bias_m: 0.01,
            depth_rms_bias_removed_m: 0.005,
            heading_rms_deg: 0.16,
            horizontal_nees_mean: f64::NAN,
            nees_samples: 0,
        }
    }

    fn session(name: &str) -> SessionEvaluation {
        SessionEvaluation {
            session: name.into(),
            skipped: None,
            navigation: BTreeMap::new(),
            bathymetry: BTreeMap::new(),
            bathymetry_raw: BTreeMap::new(),
            missing: BTreeMap::new(),
            navigation_keys: BTreeMap::new(),
        }
    }

    #[test]
    fn report_file_holds_methods_with_metrics_and_a_current_artifact_in_method_order() {
        let mut pre = session("pre");
        for (m, rms) in [("slam", 0.4), ("dr", 0.8), ("aided", 0.3)] {
            pre.navigation.insert(m.into(), nav(rms));
        }
        // aided's artifact is not in the cache; merged has a key but no metrics.
        pre.navigation_keys.insert("dr".into(), "kdr".into());
        pre.navigation_keys.insert("slam".into(), "kslam".into());
        pre.navigation_keys
            .insert("merged".into(), "kmerged".into());
        let mut real = session("real");
        real.skipped = Some("not simulated".into());
        let acc = navigation_accuracy(&[pre, real]);
        let s = &acc.sessions[0];
        let methods: Vec<(&str, &str, f64)> = s
            .methods
            .iter()
            .map(|m| {
                (
                    m.method.as_str(),
                    m.navigation_key.as_str(),
                    m.horizontal_rms_m,
                )
            })
            .collect();
        assert_eq!(methods, [("dr", "kdr", 0.8), ("slam", "kslam", 0.4)]);
        assert_eq!(s.methods[0].depth_rms_bias_removed_m, 0.005);
        assert!(s.methods[0].horizontal_nees_mean.is_nan());
        assert_eq!(acc.sessions[1].skipped.as_deref(), Some("not simulated"));
        assert!(acc.sessions[1].methods.is_empty());
        // The keys stay out of evaluation.json.
        let json = serde_json::to_string(&session("x")).unwrap();
        assert!(!json.contains("navigation_keys"), "{json}");
    }
}
