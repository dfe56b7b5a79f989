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

use crate::point_cloud::CloudSource;
use crate::sounding_sigma::{SigmaModel, soundings_for};
use crate::soundings::Soundings;
use crate::stage::{
    CloudJob, GridStageParams, frame_for, grid_and_write, max_range_m, projection_summary,
    session_id,
};
use seachange_core::methods::{MERGED, NAV_METHODS, NavMethod};
use seachange_core::navtable::{NavTable, weighted_mean_offset};
use seachange_core::stage::{NodeId, StageContext, StageError, Warning};
use seachange_survey::types::Bundle as IngestedBundle;
use serde_json::json;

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
        let noise = SigmaModel {
            range_m: b.meta.noise.range_m,
            roll_pitch_deg: b.meta.noise.roll_pitch_deg,
            heading_deg: b.meta.noise.heading_deg,
        };
        let ids = vec![k as u32; b.pings.len()];
        let (s, mut h, outside) = soundings_for(&b.pings, &b.meta.sensors.sonar, nav, &noise, &ids)
            .map_err(StageError::failed)?;
        if outside > 0 {
            ctx.warn(
                Warning::new(
                    "pings_outside_navigation",
                    format!("epoch surface, session {name}, {m}: {outside} pings fall outside the navigation time span and are not gridded"),
                )
                .with_lines(outside as u64, Vec::new()),
            );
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
    let sessions: Vec<String> = ctx
        .site
        .epoch_sessions(epoch)
        .iter()
        .map(|s| s.name().to_string())
        .collect();
    if sessions.is_empty() {
        return Err(StageError::Wiring(format!(
            "epoch `{epoch}` has no sessions"
        )));
    }
    let mut bundles = Vec::new();
    for s in &sessions {
        let b = seachange_survey::artifact::read_ingested(ctx.input_of("ingest", s)?)
            .map_err(StageError::failed)?;
        bundles.push((s.clone(), b));
    }
    let mut methods = Vec::new();
    let mut placements = serde_json::Map::new();
    for method in NAV_METHODS
        .iter()
        .filter(|m| p.methods.iter().any(|n| n == m.name))
    {
        match navs_of(ctx, method, &sessions)? {
            Ok(navs) => {
                let (navs, placement) = placed(ctx, method, &sessions, navs)?;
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
    let reach = bundles
        .iter()
        .map(|(_, b)| max_range_m(&b.pings))
        .fold(0.0, f64::max);
    let tracks: Vec<&NavTable> = methods.iter().flat_map(|(_, n)| n.iter()).collect();
    let mut cons = serde_json::Map::new();
    let mut cells = serde_json::Map::new();
    let mut surface = serde_json::Map::new();
    let Some(frame) = frame_for(ctx, &tracks, reach)? else {
        ctx.warn(Warning::new(
            "grid_nothing",
            format!("epoch {epoch}: no navigation to grid with"),
        ));
        return Ok(());
    };
    let total = methods.len() as u64;
    for (done, (m, navs)) in methods.iter().enumerate() {
        ctx.progress(done as u64, total);
        let (pts, sigma_h) = epoch_soundings(ctx, &bundles, navs, m)?;
        let cloud = CloudJob {
            sources: bundles
                .iter()
                .map(|(name, b)| CloudSource {
                    pings: &b.pings,
                    session_id: session_id(ctx.site, name),
                    session: name,
                })
                .collect(),
            label: format!("epoch {epoch}"),
            format: p.soundings,
        };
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
        cons.insert(m.to_string(), out.consistency);
        cells.insert(m.to_string(), out.cells);
        surface.insert(m.to_string(), out.surface);
    }
    ctx.progress(total, total);
    ctx.summary(
        "epochs",
        json!({ epoch: {
            "sessions": sessions,
            "between_session_consistency_m": cons,
            "grid_cells": cells,
            "surface": surface,
            "grid_projection": projection_summary(&frame),
            "placement_ned_m": placements,
        }}),
    );
    Ok(())
}
