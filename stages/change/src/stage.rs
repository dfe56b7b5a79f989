//! The `change` pipeline stage: one instance per `[[changes]]` entry (scope `<from>__<to>`),
//! reading both sessions' grids of every method (and, for `merged`, the merge's links), and
//! writing `changes/<from>__<to>/`.

use crate::difference::MethodResult;
use crate::error::ChangeError;
use crate::method_run::{Destination, Done, Job, process};
use crate::occupancy::{TrackPoint, track_of};
use crate::output::write_statistics;
use crate::params::{ChangeParams, PARAM_DOCS};
use crate::zones::read_zones;
use rayon::prelude::*;
use seachange_core::change_pairs::{PairKind, SERIES_SCOPE, series_of};
use seachange_core::config::{ChangePair, ConfigDoc, ConfigError, SiteConfig};
use seachange_core::methods::{MERGED, NavMethod, SLAM, epoch_grid_scope};
use seachange_core::navtable::{NavTable, weighted_mean_offset};
use seachange_core::stage::{
    Instance, Manifest, NodeId, ParamDoc, SITE_SCOPE, Stage, StageContext, StageError, Warning,
    default_typed, resolve_checked, typed_checked,
};
use seachange_grid::ProjectedFrame;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};

/// The change stage.
#[derive(Debug, Clone, Copy, Default)]
pub struct ChangeStage;

fn zones_path(site: &SiteConfig, p: &ChangeParams) -> Option<PathBuf> {
    (!p.zones.is_empty()).then(|| site.doc.base_dir().join(&p.zones))
}

/// The grid node holding one side's surface of `method`: the session's own (or
/// `<session>@merged`) node for a session pair, the epoch node for an epoch pair.
fn grid_scope_of(pair: &ChangePair, side: &str, method: &NavMethod) -> String {
    match pair.kind {
        PairKind::Sessions => method.grid_scope(side),
        PairKind::Epochs => epoch_grid_scope(side),
    }
}

fn inputs_of(
    pair: &ChangePair,
    methods: &[NavMethod],
    site: &SiteConfig,
) -> (Vec<NodeId>, Vec<NodeId>) {
    let sessions: Vec<&str> = pair
        .sessions(&site.sessions)
        .iter()
        .map(|s| s.name())
        .collect();
    let mut inputs: Vec<NodeId> = sessions
        .iter()
        .map(|s| NodeId::new("navigation", s))
        .collect();
    let mut optional = Vec::new();
    let sides = [pair.from(), pair.to()];
    match pair.kind {
        PairKind::Sessions => {
            if methods.iter().any(|m| !m.site_wide) {
                inputs.extend(sides.map(|s| NodeId::new("grid", s)));
            }
            if methods.contains(&MERGED) {
                optional.extend(sides.map(|s| NodeId::new("grid", &MERGED.grid_scope(s))));
            }
        }
        PairKind::Epochs => inputs.extend(sides.map(|s| NodeId::new("grid", &epoch_grid_scope(s)))),
    }
    if methods.contains(&SLAM) {
        optional.extend(sessions.iter().map(|s| NodeId::new(SLAM.stage, s)));
    }
    // The merge places every session; with it the single-session methods' rigid alignment
    // starts from the merge's relative placement instead of a blind global search.
    optional.push(NodeId::new(MERGED.stage, SITE_SCOPE));
    (inputs, optional)
}

/// The `wanted` columns of every row of a merge CSV (`merge/<name>`), in that order.
fn merge_columns(
    merge_dir: &Path,
    name: &str,
    wanted: &[&str],
) -> Result<Vec<Vec<String>>, String> {
    seachange_core::csv_columns::read_csv_columns(&merge_dir.join(name), wanted)
}

fn sigmas(row: &[String]) -> [f64; 3] {
    [0, 1, 2].map(|k| row.get(k).and_then(|v| v.parse().ok()).unwrap_or(f64::NAN))
}

/// Largest horizontal relative σ (per axis) of two sessions tied only indirectly (through
/// other sessions' links) for which the merged frame is used as it is, m: a rigid search on
/// the change grids' cells cannot do better, and on a partial overlap it may lock onto a
/// wrong minimum.
pub const MAX_TRUSTED_RELATIVE_SIGMA_M: f64 = 0.05;

/// The relative σ of two sessions: from a direct accepted merge link (`merge_link`); else
/// from the joint solve's relative covariance (`merge/relative.csv`) when it ties them to
/// within [`MAX_TRUSTED_RELATIVE_SIGMA_M`] through other sessions (`merge_relative`); else
/// from their anchors' σ combined (`merge_anchors`, conservative: it ignores their
/// correlation).
fn merged_relative(
    merge_dir: &Path,
    from: &str,
    to: &str,
) -> Result<([f64; 3], &'static str), String> {
    use seachange_core::layout::{merge_anchors as an, merge_links as li, merge_relative as re};
    let wanted = [
        li::SESSION_A,
        li::SESSION_B,
        li::STATUS,
        li::SIGMA_NORTH_M,
        li::SIGMA_EAST_M,
        li::SIGMA_DOWN_M,
    ];
    for row in merge_columns(merge_dir, li::FILE, &wanted)? {
        let pair = (row[0].as_str(), row[1].as_str());
        if (pair == (from, to) || pair == (to, from)) && row[2] == "accepted" {
            return Ok((sigmas(&row[3..]), "merge_link"));
        }
    }
    let wanted = [
        re::SESSION_A,
        re::SESSION_B,
        re::SIGMA_NORTH_M,
        re::SIGMA_EAST_M,
        re::SIGMA_DOWN_M,
    ];
    // Absent in merges before relative.csv existed: fall through to the anchors.
    for row in merge_columns(merge_dir, re::FILE, &wanted).unwrap_or_default() {
        let pair = (row[0].as_str(), row[1].as_str());
        let s = sigmas(&row[2..]);
        if (pair == (from, to) || pair == (to, from))
            && s[0].max(s[1]) <= MAX_TRUSTED_RELATIVE_SIGMA_M
        {
            return Ok((s, "merge_relative"));
        }
    }
    let wanted = [
        an::SESSION,
        an::SIGMA_NORTH_M,
        an::SIGMA_EAST_M,
        an::SIGMA_DOWN_M,
    ];
    let rows: Vec<[f64; 3]> = merge_columns(merge_dir, an::FILE, &wanted)?
        .iter()
        .filter(|r| r[0] == from || r[0] == to)
        .map(|r| sigmas(&r[1..]))
        .collect();
    if rows.len() < 2 {
        return Err(format!(
            "merge/{} has no anchor for `{from}` or `{to}`",
            an::FILE
        ));
    }
    let combined = [0, 1, 2].map(|k| rows.iter().map(|r| r[k] * r[k]).sum::<f64>().sqrt());
    Ok((combined, "merge_anchors"))
}

/// The relative σ of two sides (sets of sessions) of a pair under `merged`: the largest of
/// their session pairs' ([`merged_relative`]); `merge_link` when every session pair has a
/// direct link, `merge_relative` when every one is a link or a trusted relative covariance,
/// else `merge_anchors`.
fn merged_relative_sides(
    merge_dir: &Path,
    sides: &[Vec<String>; 2],
) -> Result<([f64; 3], &'static str), String> {
    let mut worst = [0.0f64; 3];
    let (mut all_links, mut all_tied) = (true, true);
    for a in &sides[0] {
        for b in &sides[1] {
            let (s, source) = merged_relative(merge_dir, a, b)?;
            for k in 0..3 {
                worst[k] = worst[k].max(s[k]);
            }
            all_links &= source == "merge_link";
            all_tied &= source != "merge_anchors";
        }
    }
    let source = if all_links {
        "merge_link"
    } else if all_tied {
        "merge_relative"
    } else {
        "merge_anchors"
    };
    Ok((worst, source))
}

/// True when the merged frame places the two sides well enough to difference them as they are.
pub fn merged_frame_trusted(source: &str) -> bool {
    source == "merge_link" || source == "merge_relative"
}

/// The environmental corrections' ranges over a session's dive, from its navigation summary.
fn environment_of(nav_dir: &Path) -> Value {
    let Ok(m) = Manifest::read(nav_dir) else {
        return Value::Null;
    };
    let d = &m
        .record
        .summary
        .get("navigation")
        .cloned()
        .unwrap_or_default()["depth_corrections_m"];
    let range = |k: &str| {
        let (lo, hi) = (d[k]["min_m"].as_f64(), d[k]["max_m"].as_f64());
        match (lo, hi) {
            (Some(a), Some(b)) => json!(b - a),
            _ => Value::Null,
        }
    };
    json!({ "tide_range_m": range("tide"), "barometric_range_m": range("barometric"), "density_range_m": range("density") })
}

/// A session's navigation table under `method`.
fn nav_of(ctx: &StageContext<'_>, method: NavMethod, session: &str) -> Result<NavTable, String> {
    let dir = ctx
        .input_of(method.stage, &method.nav_scope(session))
        .map_err(|e| e.to_string())?;
    let path = dir.join(method.nav_file_in_artifact(session));
    NavTable::read_csv(&path).map_err(|e| format!("{}: {e}", path.display()))
}

/// The shift that puts `to`'s `method` map onto `from`'s, from the merge: every session's
/// `method` navigation sits `dₛ = mean(p_method − p_merged)` from its merged navigation, and
/// the merged maps coincide, so the shift is `d̄_from − d̄_to` (each side's sessions
/// averaged, weighted by pings). `None` without a direct merge link between the sides or when
/// a table is missing or its pings differ.
fn merge_guess(
    ctx: &StageContext<'_>,
    method: NavMethod,
    sides: &[Vec<String>; 2],
) -> Option<[f64; 3]> {
    let merge_dir = ctx.input_of(MERGED.stage, SITE_SCOPE).ok()?;
    let (_, source) = merged_relative_sides(merge_dir, sides).ok()?;
    if !merged_frame_trusted(source) {
        return None;
    }
    let side = |names: &[String]| -> Option<[f64; 3]> {
        let mut offsets = Vec::new();
        for s in names {
            let a = nav_of(ctx, method, s).ok()?;
            let b = nav_of(ctx, MERGED, s).ok()?;
            offsets.push(a.mean_offset_from(&b)?);
        }
        weighted_mean_offset(&offsets)
    };
    let (f, t) = (side(&sides[0])?, side(&sides[1])?);
    Some(std::array::from_fn(|i| f[i] - t[i]))
}

/// A session's navigation under `method` in grid coordinates (for the occupancy map).
fn track(
    ctx: &StageContext<'_>,
    method: NavMethod,
    session: &str,
) -> Result<Vec<TrackPoint>, String> {
    let nav = nav_of(ctx, method, session)?;
    let path = method.nav_file_in_artifact(session);
    let frame = ProjectedFrame::over_tracks(&ctx.site.site, &[&nav], 0.0)
        .map_err(|e| e.to_string())?
        .ok_or_else(|| format!("{}: no finite positions", path.display()))?;
    Ok(track_of(&nav, &frame))
}

/// Every side's session tracks under `method` (for the occupancy map).
fn tracks_of(
    ctx: &StageContext<'_>,
    method: NavMethod,
    sides: &[Vec<String>; 2],
) -> Result<[Vec<Vec<TrackPoint>>; 2], String> {
    let side = |names: &[String]| -> Result<Vec<Vec<TrackPoint>>, String> {
        names.iter().map(|s| track(ctx, method, s)).collect()
    };
    Ok([side(&sides[0])?, side(&sides[1])?])
}

/// One job per method whose surfaces both sides have.
fn jobs_of(
    ctx: &mut StageContext<'_>,
    pair: &ChangePair,
    sides: &[Vec<String>; 2],
    p: &ChangeParams,
) -> Result<Vec<Job>, StageError> {
    let scope = pair.scope();
    let (from, to) = (pair.from(), pair.to());
    let mut jobs = Vec::new();
    for method in p.nav_methods() {
        let m = method.name;
        let dirs = (
            ctx.input_of("grid", &grid_scope_of(pair, from, &method)),
            ctx.input_of("grid", &grid_scope_of(pair, to, &method)),
        );
        let (Ok(fd), Ok(td)) = dirs else {
            ctx.warn(Warning::new(
                "change_method_missing",
                format!("{scope}: no {m} grids (is `{m}` in [grid] methods?); skipped"),
            ));
            continue;
        };
        let grid_dirs = [fd.to_path_buf(), td.to_path_buf()];
        let merged_sigma = if method.site_wide {
            let merge_dir = ctx.input_of(method.stage, SITE_SCOPE)?;
            let (s, source) = merged_relative_sides(merge_dir, sides).map_err(StageError::msg)?;
            if !merged_frame_trusted(source) {
                ctx.warn(Warning::new("change_no_direct_link", format!("{scope}: the merge ties some session of `{from}` to some session of `{to}` neither by an accepted link nor, through other sessions, to within {MAX_TRUSTED_RELATIVE_SIGMA_M} m (merge/relative.csv); their merged maps are aligned rigidly on stable ground like dr/aided/slam")));
            }
            Some((s, source))
        } else {
            None
        };
        let tracks = match tracks_of(ctx, method, sides) {
            Ok(t) => Some(t),
            Err(e) => {
                ctx.warn(Warning::new(
                    "change_occupancy_missing",
                    format!("{scope}, {m}: no occupancy map ({e})"),
                ));
                None
            }
        };
        let guess_ned_m = if method.site_wide {
            None
        } else {
            merge_guess(ctx, method, sides)
        };
        jobs.push(Job {
            method,
            grid_dirs,
            merged_sigma,
            guess_ned_m,
            tracks,
        });
    }
    Ok(jobs)
}

/// The `[[changes]]` entry of the instance's scope.
fn change_pair(ctx: &StageContext<'_>) -> Result<ChangePair, StageError> {
    Ok(ctx
        .site
        .changes
        .iter()
        .find(|c| c.scope() == ctx.scope)
        .ok_or_else(|| StageError::Wiring(format!("no [[changes]] entry for `{}`", ctx.scope)))?
        .clone())
}

/// Each method's result (method name, result) and the headlines keyed by method.
type Collected = (Vec<(String, MethodResult)>, serde_json::Map<String, Value>);

/// The methods' results in job order with their headlines keyed by method; a missing or
/// failed method is warned about and skipped, any other error ends the stage.
fn collect_results(
    ctx: &mut StageContext<'_>,
    jobs: &[Job],
    results: Vec<Result<Done, ChangeError>>,
    scope: &str,
) -> Result<Collected, StageError> {
    let mut rows = Vec::new();
    let mut summary = serde_json::Map::new();
    for (job, r) in jobs.iter().zip(results) {
        let m = job.method.name;
        let done = match r {
            Ok(d) => d,
            Err(e @ ChangeError::Missing { .. }) => {
                ctx.warn(Warning::new("change_method_missing", e.to_string()));
                continue;
            }
            Err(e @ ChangeError::Input { .. }) => {
                ctx.warn(Warning::new("change_method_failed", e.to_string()));
                continue;
            }
            Err(e) => return Err(StageError::failed(e)),
        };
        let aligned_here = done.result.alignment.status != "merge_link";
        if done.result.alignment.status != "accepted" && aligned_here {
            ctx.warn(Warning::new("change_alignment_refused", format!("{scope}, {m}: the rigid alignment was refused ({}); the map uses the best shift found", done.result.alignment.status)));
        }
        for name in &done.files {
            ctx.publish(name, &format!("changes/{scope}/{name}"));
        }
        summary.insert(m.to_string(), done.headline);
        rows.push((m.to_string(), done.result));
    }
    Ok((rows, summary))
}

/// The environment of every session of both sides (`null` without navigation artifact).
fn environments(
    ctx: &StageContext<'_>,
    sides: &[Vec<String>; 2],
) -> serde_json::Map<String, Value> {
    sides
        .iter()
        .flatten()
        .map(|s| {
            let e = ctx
                .input_of("navigation", s)
                .map(environment_of)
                .unwrap_or(Value::Null);
            (s.clone(), e)
        })
        .collect()
}

impl Stage for ChangeStage {
    fn package(&self) -> &'static str {
        env!("CARGO_PKG_NAME")
    }
    fn name(&self) -> &'static str {
        "change"
    }
    fn version(&self) -> u32 {
        20
    }
    fn about(&self) -> &'static str {
        "Change between two sessions or two epochs per navigation method: difference GeoTIFFs with σ, significance and probability, budgets, statistics, histograms; and the monitoring series over epochs."
    }
    fn section(&self) -> Option<&'static str> {
        Some("change")
    }
    fn default_params(&self) -> Value {
        default_typed::<ChangeParams>()
    }
    fn param_docs(&self) -> &'static [ParamDoc] {
        PARAM_DOCS
    }
    fn resolve_params(&self, doc: &ConfigDoc) -> Result<Value, ConfigError> {
        resolve_checked::<ChangeParams, _>(doc, "change", PARAM_DOCS, |p| p.check())
    }
    fn instances(&self, site: &SiteConfig) -> Result<Vec<Instance>, ConfigError> {
        let p: ChangeParams =
            typed_checked(&site.doc, "change", PARAM_DOCS, |p: &ChangeParams| {
                p.check()
            })?;
        let files: Vec<PathBuf> = zones_path(site, &p).into_iter().collect();
        let mut out: Vec<Instance> = site
            .changes
            .iter()
            .map(|c| {
                let (inputs, optional) = inputs_of(c, &p.nav_methods(), site);
                Instance {
                    scope: c.scope(),
                    session: None,
                    inputs,
                    optional_inputs: optional,
                    input_files: files.clone(),
                }
            })
            .collect();
        let series = series_of(&site.changes, &site.epochs());
        if p.series && !series.is_empty() {
            let mut inputs: Vec<NodeId> = series
                .iter()
                .map(|c| NodeId::new("change", &c.scope()))
                .collect();
            inputs.extend(
                site.sessions
                    .iter()
                    .map(|s| NodeId::new("navigation", s.name())),
            );
            out.push(Instance {
                scope: SERIES_SCOPE.to_string(),
                session: None,
                inputs,
                optional_inputs: Vec::new(),
                input_files: Vec::new(),
            });
        }
        Ok(out)
    }
    fn run(&self, ctx: &mut StageContext<'_>) -> Result<(), StageError> {
        let p: ChangeParams = ctx.params()?;
        p.check().map_err(StageError::Params)?;
        if ctx.scope == SERIES_SCOPE {
            return crate::series::run_series(ctx, &p);
        }
        let pair = change_pair(ctx)?;
        let (from, to) = (pair.from().to_string(), pair.to().to_string());
        let scope = ctx.scope.to_string();
        let zones = match zones_path(ctx.site, &p) {
            Some(path) => read_zones(&path, &ctx.site.site.crs).map_err(StageError::failed)?,
            None => Vec::new(),
        };
        let sides: [Vec<String>; 2] = pair
            .sides(&ctx.site.sessions)
            .map(|v| v.iter().map(|s| s.name().to_string()).collect());
        let jobs = jobs_of(ctx, &pair, &sides, &p)?;
        ctx.progress(0, jobs.len() as u64);
        let dest = Destination {
            dir: ctx.artifact_dir,
            crs: &ctx.site.site.crs,
            pair: &scope,
        };
        let results: Vec<Result<Done, ChangeError>> = jobs
            .par_iter()
            .map(|job| process(job, &p, &zones, dest))
            .collect();
        let (rows, mut summary) = collect_results(ctx, &jobs, results, &scope)?;
        let refs: Vec<(String, &MethodResult)> = rows.iter().map(|(m, r)| (m.clone(), r)).collect();
        write_statistics(
            &ctx.artifact_dir
                .join(seachange_core::layout::products::STATISTICS_CSV),
            &refs,
        )?;
        ctx.publish(
            seachange_core::layout::products::STATISTICS_CSV,
            &format!(
                "changes/{scope}/{}",
                seachange_core::layout::products::STATISTICS_CSV
            ),
        );
        summary.insert("from".into(), json!(from));
        summary.insert("to".into(), json!(to));
        summary.insert("kind".into(), json!(pair.kind));
        summary.insert("sessions".into(), json!(sides));
        let env = environments(ctx, &sides);
        summary.insert(
            "environment".into(),
            json!({
                "sessions": env,
                "tide_residual_m": p.tide_residual_m,
                "barometer_residual_hpa": p.barometer_residual_hpa,
            }),
        );
        ctx.progress(jobs.len() as u64, jobs.len() as u64);
        ctx.summary("changes", json!({ scope: Value::Object(summary) }));
        Ok(())
    }
}

#[cfg(test)]
mod merged_relative_tests {
    use super::*;

    fn merge_dir(relative_sigma_m: f64) -> tempfile::TempDir {
        let d = tempfile::tempdir().unwrap();
        let w = |name: &str, text: &str| std::fs::write(d.path().join(name), text).unwrap();
        w(
            "links.csv",
            "session_a,session_b,status,sigma_north_m,sigma_east_m,sigma_down_m\na,b,accepted,0.005,0.005,0.005\nb,c,rejected_registration,inf,inf,inf\n",
        );
        w(
            "anchors.csv",
            "session,sigma_north_m,sigma_east_m,sigma_down_m\na,1.2,1.2,0.03\nb,1.2,1.2,0.03\nc,1.2,1.2,0.03\n",
        );
        w(
            "relative.csv",
            &format!(
                "session_a,session_b,sigma_north_m,sigma_east_m,cov_north_east_m2,sigma_down_m,sigma_heading_deg\na,b,0.01,0.01,0,0.004,0.1\na,c,0.009,0.01,0,0.004,0.1\nb,c,{relative_sigma_m},0.012,0,0.004,0.1\n"
            ),
        );
        d
    }

    /// Regression (monitoring site, merge v6): b and c had no direct link but were tied to
    /// 1 cm through a; the rigid search on their epoch surfaces then locked 1.2 m off.
    #[test]
    fn sessions_tied_through_others_keep_the_merged_frame() {
        let d = merge_dir(0.011);
        let (s, source) = merged_relative(d.path(), "c", "b").unwrap();
        assert_eq!(source, "merge_relative");
        assert_eq!(s, [0.011, 0.012, 0.004]);
        let sides = [
            vec!["a".to_string(), "b".to_string()],
            vec!["c".to_string()],
        ];
        assert_eq!(
            merged_relative_sides(d.path(), &sides).unwrap().1,
            "merge_relative"
        );
        assert!(merged_frame_trusted("merge_relative"));
        // A direct link still wins.
        assert_eq!(merged_relative(d.path(), "a", "b").unwrap().1, "merge_link");
    }

    #[test]
    fn loosely_tied_sessions_fall_back_to_the_anchors() {
        let d = merge_dir(0.4);
        let (s, source) = merged_relative(d.path(), "b", "c").unwrap();
        assert_eq!(source, "merge_anchors");
        assert!((s[0] - 1.2 * 2f64.sqrt()).abs() < 1e-12);
        assert!(!merged_frame_trusted(source));
    }
}
