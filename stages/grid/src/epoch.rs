//! Epoch surfaces: the soundings of every session with one epoch label, gridded together per
//! navigation method (node `<epoch>@epoch`, outputs `epochs/<epoch>/`).
//!
//! Each session's soundings are georeferenced with its own navigation of the method and its own
//! noise model (as for its session grid), then the epoch's soundings are gridded as one set on
//! a frame fitted over all its tracks. The consistency band is the same metric as a session's
//! (after Roman & Singh) with the *session* as the unit instead of the submap: the worst-case
//! disagreement between two sessions of the epoch covering a cell. Within an epoch the seabed is
//! assumed unchanged, so this is a direct check of how well the sessions were brought into one
//! frame: centimetres under `merged`; under `dr` after the rigid placement, DR's internal drift. A cell covered by one
//! session only has no value (NaN), so a one-session epoch has an empty consistency map.
//!
//! Under the single-session methods (dr, aided, slam) each session's map is first placed
//! rigidly by the merge (see [`placed`]): two sessions of one epoch sit metres apart under
//! their own georeferencing, and a surface of both would smear; placed, the epoch surface and
//! its between-session consistency show the method's *internal* artifacts, as a session pair's
//! rigid alignment does. `merged` is used as merged.
//!
//! A method is gridded only when every session of the epoch has its navigation (otherwise the
//! surface would silently cover part of the epoch); a missing one is a recorded warning.
//!
//! Beside each surface the node writes `soundings_<method>.laz` (`[grid] soundings`): every
//! sounding the epoch grid counted, each tagged with its session (LAS point source id), by the
//! same writer as a session's cloud and with the same check (points = the grid's count).

use crate::grid_method::{CloudJob, MethodSummaries, grid_and_write};
use crate::point_cloud::{CloudSource, SoundingsFormat};
use crate::projection::ProjectedFrame;
use crate::sounding_sigma::soundings_for;
use crate::soundings::Soundings;
use crate::stage::{
    GridStageParams, frame_for, max_range_m, outside_navigation_warning, projection_summary,
    session_id, sigma_model,
};
use seachange_core::config::SiteConfig;
use seachange_core::methods::{MERGED, NAV_METHODS, NavMethod};
use seachange_core::navtable::{NavTable, weighted_mean_offset};
use seachange_core::stage::{NodeId, StageContext, StageError, Warning};
use seachange_survey::types::Bundle as IngestedBundle;
use serde_json::json;

/// A method's name and the navigation of each session of the epoch, in session order.
type MethodNavs = (&'static str, Vec<NavTable>);

/// A JSON object (summary entries keyed by method or session).
type JsonMap = serde_json::Map<String, serde_json::Value>;

/// The upstream nodes of an epoch's grid node: every session's ingest and the producer of
/// each gridded method's navigation (each once).
pub(crate) fn epoch_inputs(p: &GridStageParams, sessions: &[&str]) -> Vec<NodeId> {
    let mut out: Vec<NodeId> = Vec::new();
    let mut add = |n: NodeId| {
        if !out.contains(&n) {
            out.push(n);
        }
    };
    for s in sessions {
        add(NodeId::new("ingest", s));
        for m in p.methods.iter().filter_map(|m| NavMethod::by_name(m)) {
            add(NodeId::new(m.stage, &m.nav_scope(s)));
        }
    }
    out
}

/// Each session's navigation under `method`, or the first session that lacks it.
fn navs_of(
    ctx: &StageContext<'_>,
    method: &NavMethod,
    sessions: &[String],
) -> Result<Result<Vec<NavTable>, String>, StageError> {
    let mut out = Vec::new();
    for s in sessions {
        let path = ctx
            .input_of(method.stage, &method.nav_scope(s))?
            .join(method.nav_file_in_artifact(s));
        if !path.exists() {
            return Ok(Err(s.clone()));
        }
        out.push(NavTable::read_csv(&path).map_err(StageError::failed)?);
    }
    Ok(Ok(out))
}

/// A single-session method's navigations of an epoch's sessions placed rigidly by the
/// merge: session `s` sits `dₛ = mean(p_method − p_merged)` from its merged navigation;
/// each is moved by `d̄ − dₛ` (`d̄` the ping-weighted mean), so the sessions keep their own
/// internal shape but share one placement, and the epoch surface as a whole stays `d̄` from
/// the merged one (where the change stage's alignment guess puts it). Without the merge (or
/// for `merged` itself, or a one-session epoch) the navigations are returned as they are.
fn placed(
    ctx: &StageContext<'_>,
    method: &NavMethod,
    sessions: &[String],
    navs: Vec<NavTable>,
) -> Result<(Vec<NavTable>, Option<serde_json::Value>), StageError> {
    if method.site_wide || sessions.len() < 2 {
        return Ok((navs, None));
    }
    let merged = match navs_of(ctx, &MERGED, sessions) {
        Ok(Ok(m)) => m,
        _ => return Ok((navs, None)),
    };
    let offsets: Option<Vec<([f64; 3], usize)>> = navs
        .iter()
        .zip(&merged)
        .map(|(a, b)| a.mean_offset_from(b))
        .collect();
    let Some(offsets) = offsets else {
        return Ok((navs, None));
    };
    let Some(mean) = weighted_mean_offset(&offsets) else {
        return Ok((navs, None));
    };
    let mut out = Vec::with_capacity(navs.len());
    let mut shifts = serde_json::Map::new();
    for ((nav, (d, _)), name) in navs.iter().zip(&offsets).zip(sessions) {
        let shift: [f64; 3] = std::array::from_fn(|k| mean[k] - d[k]);
        shifts.insert(name.clone(), json!(shift));
        out.push(nav.shifted(shift));
    }
    Ok((out, Some(serde_json::Value::Object(shifts))))
}

/// The soundings of all sessions under one method, session `k` with submap id `k`, and their
/// horizontal σ.
fn epoch_soundings(
    ctx: &mut StageContext<'_>,
    bundles: &[(String, IngestedBundle)],
    navs: &[NavTable],
    m: &str,
) -> Result<(Soundings, Vec<[f32; 2]>), StageError> {
    let mut pts = Soundings::default();
    let mut sigma_h = Vec::new();
    for (k, ((name, b), nav)) in bundles.iter().zip(navs).enumerate() {
        let noise = sigma_model(b);
        let ids = vec![k as u32; b.pings.len()];
        let (s, mut h, outside) = soundings_for(&b.pings, &b.meta.sensors.sonar, nav, &noise, &ids)
            .map_err(StageError::failed)?;
        if outside > 0 {
            ctx.warn(outside_navigation_warning(
                &format!("epoch surface, session {name}, {m}"),
                outside,
            ));
        }
        pts.append(s);
        sigma_h.append(&mut h);
    }
    Ok((pts, sigma_h))
}

/// Run the epoch node of `epoch`.
pub(crate) fn run_epoch(
    ctx: &mut StageContext<'_>,
    p: &GridStageParams,
    epoch: &str,
) -> Result<(), StageError> {
    let sessions = epoch_session_names(ctx.site, epoch)?;
    let bundles = read_bundles(ctx, &sessions)?;
    let (methods, placements) = epoch_methods(ctx, p, epoch, &sessions)?;
    let reach = epoch_reach_m(&bundles);
    let tracks: Vec<&NavTable> = methods.iter().flat_map(|(_, n)| n.iter()).collect();
    let Some(frame) = frame_for(ctx, &tracks, reach)? else {
        ctx.warn(Warning::new(
            "grid_nothing",
            format!("epoch {epoch}: no navigation to grid with"),
        ));
        return Ok(());
    };
    let mut sums = MethodSummaries::default();
    let total = methods.len() as u64;
    for (done, (m, navs)) in methods.iter().enumerate() {
        ctx.progress(done as u64, total);
        let (pts, sigma_h) = epoch_soundings(ctx, &bundles, navs, m)?;
        let cloud = epoch_cloud_job(ctx.site, &bundles, epoch, p.soundings);
        let out = grid_and_write(
            ctx,
            pts,
            &sigma_h,
            &frame,
            p,
            m,
            &format!("epochs/{epoch}"),
            Some(cloud),
        )?;
        sums.insert(m, out);
    }
    ctx.progress(total, total);
    let summary = epoch_summary(epoch, &sessions, sums, &frame, placements);
    ctx.summary("epochs", summary);
    Ok(())
}

/// The names of the sessions labelled `epoch`, in config order; a wiring error when none is.
fn epoch_session_names(site: &SiteConfig, epoch: &str) -> Result<Vec<String>, StageError> {
    let sessions: Vec<String> = site
        .epoch_sessions(epoch)
        .iter()
        .map(|s| s.name().to_string())
        .collect();
    if sessions.is_empty() {
        return Err(StageError::Wiring(format!(
            "epoch `{epoch}` has no sessions"
        )));
    }
    Ok(sessions)
}

/// The ingested bundle of each of `sessions`, with its name, in order.
fn read_bundles(
    ctx: &StageContext<'_>,
    sessions: &[String],
) -> Result<Vec<(String, IngestedBundle)>, StageError> {
    let mut bundles = Vec::new();
    for s in sessions {
        let b = seachange_survey::artifact::read_ingested(ctx.input_of("ingest", s)?)
            .map_err(StageError::failed)?;
        bundles.push((s.clone(), b));
    }
    Ok(bundles)
}

/// The gridded methods (in [`NAV_METHODS`] order) for which every session of the epoch has
/// its navigation, each with the sessions' navigations as [`placed`], and the placement shift
/// of each placed method per session; a method a session lacks is warned about and skipped.
fn epoch_methods(
    ctx: &mut StageContext<'_>,
    p: &GridStageParams,
    epoch: &str,
    sessions: &[String],
) -> Result<(Vec<MethodNavs>, JsonMap), StageError> {
    let mut methods = Vec::new();
    let mut placements = serde_json::Map::new();
    for method in NAV_METHODS
        .iter()
        .filter(|m| p.methods.iter().any(|n| n == m.name))
    {
        match navs_of(ctx, method, sessions)? {
            Ok(navs) => {
                let (navs, placement) = placed(ctx, method, sessions, navs)?;
                if let Some(pl) = placement {
                    placements.insert(method.name.to_string(), pl);
                }
                methods.push((method.name, navs));
            }
            Err(s) => ctx.warn(Warning::new(
                "grid_method_missing",
                format!("epoch {epoch}: session {s} has no {} navigation; the epoch's {} surface is skipped", method.name, method.name),
            )),
        }
    }
    Ok((methods, placements))
}

/// The longest slant range of any session's pings, m ([`max_range_m`]; 0 without pings).
fn epoch_reach_m(bundles: &[(String, IngestedBundle)]) -> f64 {
    bundles
        .iter()
        .map(|(_, b)| max_range_m(&b.pings))
        .fold(0.0, f64::max)
}

/// The epoch's point cloud: every session's pings in order, each with its config position as
/// point source id, labelled `epoch <epoch>`.
fn epoch_cloud_job<'a>(
    site: &SiteConfig,
    bundles: &'a [(String, IngestedBundle)],
    epoch: &str,
    format: SoundingsFormat,
) -> CloudJob<'a> {
    CloudJob {
        sources: bundles
            .iter()
            .map(|(name, b)| CloudSource {
                pings: &b.pings,
                session_id: session_id(site, name),
                session: name,
            })
            .collect(),
        label: format!("epoch {epoch}"),
        format,
    }
}

/// The summary entry `epochs` of the node: `{ epoch: { sessions, per-method summaries,
/// grid_projection, placement_ned_m } }`.
fn epoch_summary(
    epoch: &str,
    sessions: &[String],
    sums: MethodSummaries,
    frame: &ProjectedFrame,
    placements: JsonMap,
) -> serde_json::Value {
    json!({ epoch: {
        "sessions": sessions,
        "between_session_consistency_m": sums.consistency,
        "grid_cells": sums.cells,
        "surface": sums.surface,
        "grid_projection": projection_summary(frame),
        "placement_ned_m": placements,
    }})
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stage::tests::three_session_site;

    #[test]
    fn epoch_session_names_are_in_config_order_and_none_is_an_error() {
        let site = three_session_site();
        assert_eq!(epoch_session_names(&site, "pre").unwrap(), ["a", "b"]);
        assert_eq!(epoch_session_names(&site, "post").unwrap(), ["c"]);
        let e = epoch_session_names(&site, "later").unwrap_err().to_string();
        assert!(e.contains("epoch `later` has no sessions"), "{e}");
    }

    #[test]
    fn read_bundles_reads_each_session_in_order() {
        let root = tempfile::tempdir().unwrap();
        let mut inputs = Vec::new();
        for (s, n) in [("b", 3usize), ("a", 5)] {
            let (ingest, bundle_dir) =
                (root.path().join(s), root.path().join(format!("{s}-bundle")));
            std::fs::create_dir_all(&ingest).unwrap();
            std::fs::create_dir_all(&bundle_dir).unwrap();
            let mut b = seachange_survey::sample::small_bundle();
            b.pings.range_m = vec![n as f32; b.pings.range_m.len()];
            seachange_survey::artifact::write_ingested(&b, &ingest, &bundle_dir).unwrap();
            inputs.push((NodeId::new("ingest", s), ingest));
        }
        let site = three_session_site();
        let params = json!({});
        let progress = |_: u64, _: u64| {};
        let ctx = StageContext::new(
            &site,
            "pre@epoch",
            None,
            &params,
            &inputs,
            &[],
            root.path(),
            &progress,
        );
        let got = read_bundles(&ctx, &["a".to_string(), "b".to_string()]).unwrap();
        let names: Vec<&str> = got.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(names, ["a", "b"]);
        assert_eq!(epoch_reach_m(&got), 5.0);
        let e = read_bundles(&ctx, &["c".to_string()])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("no input from stage `ingest` for scope `c`"),
            "{e}"
        );
    }

    #[test]
    fn epoch_methods_keep_the_methods_every_session_has() {
        let root = tempfile::tempdir().unwrap();
        let mut inputs = Vec::new();
        for s in ["a", "b"] {
            let (navd, slamd) = (
                root.path().join(format!("nav-{s}")),
                root.path().join(format!("slam-{s}")),
            );
            std::fs::create_dir_all(&navd).unwrap();
            std::fs::create_dir_all(&slamd).unwrap();
            let mut nav = NavTable::default();
            nav.push(0.0, [1.0, 2.0, 30.0], [0.0; 3], [0.1; 3]);
            nav.push(1.0, [1.5, 2.0, 30.0], [0.0; 3], [0.1; 3]);
            nav.write_csv(&navd.join("navigation_dr.csv")).unwrap();
            // Only `b` has SLAM navigation.
            if s == "b" {
                nav.write_csv(&slamd.join("navigation_slam.csv")).unwrap();
            }
            inputs.push((NodeId::new("navigation", s), navd));
            inputs.push((NodeId::new("slam", s), slamd));
        }
        let site = three_session_site();
        let params = json!({});
        let progress = |_: u64, _: u64| {};
        let mut ctx = StageContext::new(
            &site,
            "pre@epoch",
            None,
            &params,
            &inputs,
            &[],
            root.path(),
            &progress,
        );
        let p = GridStageParams {
            methods: vec!["slam".into(), "dr".into()],
            ..GridStageParams::default()
        };
        let sessions = ["a".to_string(), "b".to_string()];
        let (methods, placements) = epoch_methods(&mut ctx, &p, "pre", &sessions).unwrap();
        // dr only (no merge to place it by: unplaced, no placement entry).
        assert_eq!(methods.len(), 1);
        assert_eq!(methods[0].0, "dr");
        assert_eq!(methods[0].1.len(), 2);
        assert!(placements.is_empty());
        let rec = ctx.into_record();
        assert_eq!(rec.warnings.len(), 1);
        assert_eq!(rec.warnings[0].code, "grid_method_missing");
        assert!(
            rec.warnings[0]
                .message
                .contains("session a has no slam navigation"),
            "{}",
            rec.warnings[0].message
        );
    }

    #[test]
    fn epoch_reach_is_the_longest_finite_range_of_any_session() {
        let mut a = seachange_survey::sample::small_bundle();
        let mut b = a.clone();
        a.pings.range_m = vec![3.0, f32::NAN, 7.0];
        b.pings.range_m = vec![5.0];
        assert_eq!(epoch_reach_m(&[("a".into(), a), ("b".into(), b)]), 7.0);
        assert_eq!(epoch_reach_m(&[]), 0.0);
    }

    #[test]
    fn epoch_cloud_job_tags_each_session_with_its_config_position() {
        let site = three_session_site();
        let b = seachange_survey::sample::small_bundle();
        let bundles = vec![("a".to_string(), b.clone()), ("c".to_string(), b)];
        let job = epoch_cloud_job(&site, &bundles, "pre", SoundingsFormat::Las);
        assert_eq!(job.label, "epoch pre");
        assert_eq!(job.format, SoundingsFormat::Las);
        let ids: Vec<(&str, u16)> = job
            .sources
            .iter()
            .map(|s| (s.session, s.session_id))
            .collect();
        assert_eq!(ids, [("a", 1), ("c", 3)]);
        assert!(std::ptr::eq(job.sources[1].pings, &bundles[1].1.pings));
    }

    #[test]
    fn epoch_summary_nests_everything_under_the_epoch() {
        let frame = ProjectedFrame::from_affine("EPSG:32615", "", [0.0, 0.0, 1.0, 0.0, 1.0, 0.0]);
        let mut sums = MethodSummaries::default();
        sums.insert(
            "dr",
            crate::grid_method::GridSummary {
                consistency: json!(1),
                cells: json!(2),
                surface: json!(3),
            },
        );
        let mut placements = JsonMap::new();
        placements.insert("dr".into(), json!({"a": [0.5, 0.0, 0.0]}));
        let v = epoch_summary("pre", &["a".into(), "b".into()], sums, &frame, placements);
        let e = &v["pre"];
        assert_eq!(e["sessions"], json!(["a", "b"]));
        assert_eq!(e["between_session_consistency_m"], json!({"dr": 1}));
        assert_eq!(e["grid_cells"], json!({"dr": 2}));
        assert_eq!(e["surface"], json!({"dr": 3}));
        assert_eq!(e["grid_projection"], projection_summary(&frame));
        assert_eq!(e["placement_ned_m"], json!({"dr": {"a": [0.5, 0.0, 0.0]}}));
        assert_eq!(v.as_object().unwrap().len(), 1);
    }
}
