//! The `merge` pipeline stage: one instance over all sessions of a site with two or more
//! sessions, reading each session's `ingest` (soundings) and `slam` (navigation) artifacts in
//! config order; writes `merge/anchors.csv`, `merge/links.csv` and
//! `sessions/<session>/navigation_merged.csv`.

use crate::MergeError;
use crate::apply::merged_navigation;
use crate::beacons::BeaconObs;
use crate::beacons::{read_session_beacons, shared};
use crate::mask_raster::{MaskRaster, mask_raster};
use crate::merge::{Exclusion, MergeResult, SharedBeacons, merge_sessions};
use crate::nonrigid::{Beacons, NonRigid, inter_links, solve};
use crate::nonrigid_inputs::{corrected, session_submaps};
use crate::output::write_submap_links;
use crate::output::{AnchorMode, link_status, write_anchors, write_beacons, write_links};
use crate::params::{MergeParams, PARAM_DOCS};
use crate::session_map::{
    SessionMap, check_map_memory, session_map, session_points_by_ping, site_centre,
};
use rayon::prelude::*;
use seachange_core::config::{ConfigDoc, ConfigError, SiteConfig};
use seachange_core::memory::MemoryBudget;
use seachange_core::methods::{DR, MERGED, SLAM};
use seachange_core::navtable::NavTable;
use seachange_core::stage::{
    Instance, NodeId, ParamDoc, Stage, StageContext, StageError, Warning, default_typed,
    resolve_checked, typed_checked,
};
use seachange_core::zones::in_any;
use seachange_grid::site_zones::read_site_zones;
use seachange_grid::{Band, ProjectedFrame, write_geotiff};
use serde_json::json;

/// The merge stage.
#[derive(Debug, Clone, Copy, Default)]
pub struct MergeStage;

/// Index of the reference session (`""` = the first).
pub fn reference_index(site: &SiteConfig, p: &MergeParams) -> Result<usize, String> {
    if p.reference.is_empty() {
        return Ok(0);
    }
    site.sessions
        .iter()
        .position(|s| s.name() == p.reference)
        .ok_or_else(|| {
            let names: Vec<&str> = site.sessions.iter().map(|s| s.name()).collect();
            format!(
                "reference = \"{}\": no such session (sessions: {})",
                p.reference,
                names.join(", ")
            )
        })
}

impl Stage for MergeStage {
    fn package(&self) -> &'static str {
        env!("CARGO_PKG_NAME")
    }
    fn name(&self) -> &'static str {
        "merge"
    }
    fn version(&self) -> u32 {
        8
    }
    fn about(&self) -> &'static str {
        "All sessions in one frame: session maps registered with a change mask, one anchor per session, merged navigation."
    }
    fn section(&self) -> Option<&'static str> {
        Some("merge")
    }
    fn default_params(&self) -> serde_json::Value {
        default_typed::<MergeParams>()
    }
    fn param_docs(&self) -> &'static [ParamDoc] {
        PARAM_DOCS
    }
    fn resolve_params(&self, doc: &ConfigDoc) -> Result<serde_json::Value, ConfigError> {
        resolve_checked::<MergeParams, _>(doc, "merge", PARAM_DOCS, |p| p.check())
    }
    fn instances(&self, site: &SiteConfig) -> Result<Vec<Instance>, ConfigError> {
        if site.sessions.len() < 2 {
            return Ok(Vec::new());
        }
        let p: MergeParams =
            typed_checked(&site.doc, "merge", PARAM_DOCS, |p: &MergeParams| p.check())?;
        reference_index(site, &p).map_err(|message| ConfigError::File {
            file: site.doc.path.clone(),
            message: format!("[merge] {message}"),
        })?;
        let mut inputs = Vec::new();
        for s in &site.sessions {
            inputs.push(NodeId::new("ingest", s.name()));
            inputs.push(NodeId::new(SLAM.stage, s.name()));
            if p.nonrigid {
                inputs.push(NodeId::new(DR.stage, &DR.nav_scope(s.name())));
            }
        }
        let mut instance = Instance::site(inputs);
        if !p.exclude.is_empty() {
            instance.input_files = vec![site.doc.base_dir().join(&p.exclude)];
        }
        Ok(vec![instance])
    }
    fn run(&self, ctx: &mut StageContext<'_>) -> Result<(), StageError> {
        let p: MergeParams = ctx.params()?;
        p.check().map_err(StageError::Params)?;
        let reference = reference_index(ctx.site, &p).map_err(StageError::Params)?;
        let names: Vec<String> = ctx
            .site
            .sessions
            .iter()
            .map(|s| s.name().to_string())
            .collect();
        let mut navs = Vec::with_capacity(names.len());
        for n in &names {
            let path = ctx
                .input_of(SLAM.stage, n)?
                .join(SLAM.nav_file_in_artifact(n));
            navs.push(NavTable::read_csv(&path).map_err(StageError::failed)?);
        }
        let centre = site_centre(&navs[reference]).ok_or_else(|| {
            StageError::failed(MergeError::Input(format!(
                "reference session `{}` has no finite navigation row",
                names[reference]
            )))
        })?;
        let ingest: Vec<&std::path::Path> = names
            .iter()
            .map(|n| ctx.input_of("ingest", n))
            .collect::<Result<_, _>>()?;
        let (maps, pings) = build_maps(&names, &ingest, &navs, centre, &p)?;
        let frame = site_frame(ctx.site, &navs, p.search_radius_m).map_err(StageError::failed)?;
        let zones = match p.exclude.as_str() {
            "" => Vec::new(),
            f => read_site_zones(&ctx.site.doc.base_dir().join(f), &ctx.site.site.crs)
                .map_err(StageError::failed)?,
        };
        let in_zone = |n: f64, e: f64| {
            let (x, y) = frame.to_projected(n, e);
            in_any(&zones, x, y)
        };
        let exclude: Option<Exclusion<'_>> = (!zones.is_empty()).then_some(&in_zone);
        let beacons = if p.shared_beacons {
            read_beacons(ctx, &names, centre)?
        } else {
            SharedBeacons::default()
        };
        let mut r = merge_sessions(&maps, &beacons, &navs, reference, centre, &p, exclude);
        let mask = mask_raster(&maps, &r, centre, &frame, &zones, p.cell_m);
        let nonrigid = if p.nonrigid {
            let input = NonRigidInput {
                names: &names,
                maps: &maps,
                pings: &pings,
                navs: &navs,
                centre,
                frame: &frame,
                mask: mask.as_ref(),
                beacons: &beacons,
            };
            nonrigid_step(ctx, &input, &mut r)?
        } else {
            None
        };
        drop(maps);
        write_outputs(ctx, &names, &r, &p)?;
        if !beacons.ids.is_empty() {
            write_beacons(
                &ctx.artifact_dir.join("beacons.csv"),
                &names,
                &beacons,
                &r.solution,
                centre,
            )?;
            ctx.publish("beacons.csv", "merge/beacons.csv");
        }
        if let Some((nr, owner)) = &nonrigid {
            write_submap_links(
                &ctx.artifact_dir.join("submap_links.csv"),
                &names,
                owner,
                &nr.links,
            )?;
            ctx.publish("submap_links.csv", "merge/submap_links.csv");
        }
        let areas = write_mask(ctx, mask.as_ref(), &frame)?;
        let nr_summary = nonrigid
            .as_ref()
            .map(|(nr, owner)| nonrigid_summary(&names, nr, owner));
        let beacon_summary = beacons_summary(&names, &beacons, &r);
        record(
            ctx,
            &names,
            reference,
            centre,
            &r,
            &p,
            (areas, nr_summary, beacon_summary),
        );
        Ok(())
    }
}

fn write_outputs(
    ctx: &mut StageContext<'_>,
    names: &[String],
    r: &MergeResult,
    p: &MergeParams,
) -> Result<(), StageError> {
    let dir = ctx.artifact_dir.to_path_buf();
    write_anchors(&dir.join("anchors.csv"), names, &r.modes, &r.solution)?;
    write_links(
        &dir.join("links.csv"),
        names,
        &r.links,
        &r.solution,
        &r.link_index,
        p.cell_m,
    )?;
    crate::relative::write_relative(&dir.join("relative.csv"), names, &r.solution.relative)?;
    ctx.publish("anchors.csv", "merge/anchors.csv");
    ctx.publish("relative.csv", "merge/relative.csv");
    ctx.publish("links.csv", "merge/links.csv");
    for (name, nav) in names.iter().zip(&r.navigation) {
        let rel = MERGED.nav_file_in_artifact(name);
        let path = dir.join(&rel);
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent).map_err(|e| {
                StageError::Core(seachange_core::CoreError::io(
                    parent,
                    "creating a folder",
                    e,
                ))
            })?;
        }
        nav.write_csv(&path)?;
        let rel = rel.to_string_lossy().into_owned();
        ctx.publish(&rel, &rel);
    }
    Ok(())
}

/// The LBL beacons ranged by two or more sessions (slam's `beacons.csv`, about `centre`).
fn read_beacons(
    ctx: &StageContext<'_>,
    names: &[String],
    centre: [f64; 3],
) -> Result<SharedBeacons, StageError> {
    let mut all = Vec::new();
    for (s, n) in names.iter().enumerate() {
        let path = ctx.input_of(SLAM.stage, n)?.join("beacons.csv");
        let own = read_session_beacons(&path, s, centre)
            .map_err(|m| StageError::failed(MergeError::Input(format!("session {n}: {m}"))))?;
        all.extend(own);
    }
    let (obs, ids) = shared(&all);
    Ok(SharedBeacons { obs, ids })
}

/// Every session's map and the ping index of each of its points.
fn build_maps(
    names: &[String],
    ingest: &[&std::path::Path],
    navs: &[NavTable],
    centre: [f64; 3],
    p: &MergeParams,
) -> Result<(Vec<SessionMap>, Vec<Vec<u32>>), StageError> {
    let budget = MemoryBudget::from_env().map_err(StageError::failed)?;
    let built: Vec<(SessionMap, Vec<u32>)> = names
        .par_iter()
        .zip(ingest)
        .zip(navs)
        .map(|((name, dir), nav)| {
            let bundle = seachange_survey::artifact::read_ingested(dir)
                .map_err(|e| MergeError::Input(format!("session {name}: {e}")))?;
            let (pts, pings) = session_points_by_ping(&bundle, nav, centre)?;
            check_map_memory(name, &pts, p.cell_m, &budget)?;
            let map = session_map(name, pts, p.cell_m, p.levels).ok_or_else(|| {
                MergeError::Input(format!(
                    "session {name}: no sounding falls inside its slam navigation"
                ))
            })?;
            Ok((map, pings))
        })
        .collect::<Result<_, MergeError>>()
        .map_err(StageError::failed)?;
    Ok(built.into_iter().unzip())
}

/// What the non-rigid step reads.
struct NonRigidInput<'a> {
    names: &'a [String],
    maps: &'a [SessionMap],
    pings: &'a [Vec<u32>],
    navs: &'a [NavTable],
    centre: [f64; 3],
    frame: &'a ProjectedFrame,
    mask: Option<&'a MaskRaster>,
    beacons: &'a SharedBeacons,
}

/// The non-rigid joint solve after the rigid merge: submap links between sessions, one graph
/// of every session's submaps and anchors; on success `r`'s anchors and navigation are
/// replaced. Returns the solution and each global submap's `(session, submap)`.
#[allow(clippy::type_complexity)]
fn nonrigid_step(
    ctx: &mut StageContext<'_>,
    input: &NonRigidInput<'_>,
    r: &mut MergeResult,
) -> Result<Option<(NonRigid, Vec<(usize, usize)>)>, StageError> {
    let mut sessions = Vec::with_capacity(input.names.len());
    for (s, name) in input.names.iter().enumerate() {
        let slam_dir = ctx.input_of(SLAM.stage, name)?;
        let dr_path = ctx
            .input_of(DR.stage, &DR.nav_scope(name))?
            .join(DR.nav_file_in_artifact(name));
        let dr = NavTable::read_csv(&dr_path).map_err(StageError::failed)?;
        let sub = session_submaps(slam_dir, &dr, &input.maps[s], &input.pings[s], s)
            .map_err(|m| StageError::failed(MergeError::Input(format!("session {name}: {m}"))))?;
        sessions.push(sub);
    }
    let anchors = r.solution.anchors.clone();
    let masked = |x: f64, y: f64| {
        input.mask.is_some_and(|m| {
            let (e, n) = input
                .frame
                .to_projected(input.centre[0] + x, input.centre[1] + y);
            m.flagged(e, n)
        })
    };
    let (links, centroids) = inter_links(&sessions, &anchors, &masked);
    let active: Vec<BeaconObs> = input
        .beacons
        .obs
        .iter()
        .zip(&r.solution.beacon_active)
        .filter(|(_, a)| **a)
        .map(|(o, _)| o.clone())
        .collect();
    let beacons = Beacons {
        obs: &active,
        positions_m: &r.solution.beacons_m,
    };
    let Some(nr) = solve(
        &sessions,
        &anchors,
        &r.prior_sigma,
        links,
        &centroids,
        &beacons,
    ) else {
        ctx.warn(Warning::new(
            "nonrigid_failed",
            "the non-rigid joint problem is singular; the rigid merge is published".to_string(),
        ));
        return Ok(None);
    };
    let mut owner = Vec::new();
    let mut first = 0;
    for (s, sub) in sessions.iter().enumerate() {
        let nav = &input.navs[s];
        let (shifted, anchor, cov) = corrected(
            nav,
            s,
            sub,
            first,
            &nr,
            &r.solution.anchors[s],
            &r.solution.covariance[s],
        );
        r.navigation[s] = merged_navigation(&shifted, &anchor, &cov, input.centre);
        r.solution.anchors[s] = anchor;
        r.solution.covariance[s] = cov;
        if r.modes[s] == AnchorMode::Rigid {
            r.modes[s] = AnchorMode::Anchored;
        }
        owner.extend((0..sub.submaps.len()).map(|k| (s, k)));
        first += sub.submaps.len();
    }
    crate::relative::with_nonrigid(&mut r.solution.relative, &nr.relative);
    Ok(Some((nr, owner)))
}

/// `summary.json` → `merge.nonrigid`.
fn nonrigid_summary(
    names: &[String],
    nr: &NonRigid,
    owner: &[(usize, usize)],
) -> serde_json::Value {
    let mut pairs = serde_json::Map::new();
    for l in &nr.links {
        let key = format!("{}__{}", names[owner[l.a].0], names[owner[l.b].0]);
        let e = pairs
            .entry(key)
            .or_insert_with(|| json!({"accepted": 0, "rejected_gate": 0}));
        let k = if l.active {
            "accepted"
        } else {
            "rejected_gate"
        };
        e[k] = json!(e[k].as_u64().unwrap_or(0) + 1);
    }
    json!({
        "submap_links": nr.links.len(),
        "accepted": nr.links.iter().filter(|l| l.active).count(),
        "gate_rounds": nr.rounds,
        "per_pair": pairs,
    })
}

/// The projected frame over every session's navigation, padded by the search radius (maps
/// move by up to that much).
fn site_frame(
    site: &SiteConfig,
    navs: &[NavTable],
    pad_m: f64,
) -> Result<ProjectedFrame, MergeError> {
    let tracks: Vec<&NavTable> = navs.iter().collect();
    ProjectedFrame::over_tracks(&site.site, &tracks, pad_m)
        .map_err(|e| MergeError::Input(e.to_string()))?
        .ok_or_else(|| MergeError::Input("no session has a finite navigation row".into()))
}

/// Areas of the mask raster, m²: changed ground and user zones, over covered ground.
#[derive(Debug, Clone, Copy, Default)]
struct MaskAreas {
    changed_m2: f64,
    excluded_m2: f64,
}

/// Write `mask.tif` (published as `merge/mask.tif`).
fn write_mask(
    ctx: &mut StageContext<'_>,
    mask: Option<&MaskRaster>,
    frame: &ProjectedFrame,
) -> Result<MaskAreas, StageError> {
    let Some(m) = mask else {
        return Ok(MaskAreas::default());
    };
    let path = ctx.artifact_dir.join("mask.tif");
    write_geotiff(
        &path,
        &m.spec,
        frame,
        &[
            Band {
                description: "changed (1: kept out of the alignment as changed ground by the iterative change mask)",
                unit: "flag",
                data: &m.changed,
            },
            Band {
                description: "excluded (1: inside a [merge] exclude zone)",
                unit: "flag",
                data: &m.excluded,
            },
        ],
    )
    .map_err(StageError::failed)?;
    ctx.publish("mask.tif", "merge/mask.tif");
    let area =
        |v: &[f32]| v.iter().filter(|&&x| x == 1.0).count() as f64 * m.spec.cell_m * m.spec.cell_m;
    Ok(MaskAreas {
        changed_m2: area(&m.changed),
        excluded_m2: area(&m.excluded),
    })
}

fn record(
    ctx: &mut StageContext<'_>,
    names: &[String],
    reference: usize,
    centre: [f64; 3],
    r: &MergeResult,
    p: &MergeParams,
    (areas, nonrigid, beacons): (MaskAreas, Option<serde_json::Value>, serde_json::Value),
) {
    for (i, m) in r.modes.iter().enumerate() {
        if *m == AnchorMode::Unaligned {
            ctx.warn(Warning::new(
                "session_unaligned",
                format!(
                    "session {}: no accepted link to the reference session {}; its merged navigation is its own absolute estimate",
                    names[i], names[reference]
                ),
            ));
        }
    }
    let mut links = Vec::new();
    let mut excluded = 0.0;
    for (k, l) in r.links.iter().enumerate() {
        let active = r.link_index[k].is_some_and(|j| r.solution.link_active[j]);
        let area = l.masked_cells() as f64 * p.cell_m * p.cell_m;
        excluded += area;
        if l.registration.accepted() && !l.mask_stable {
            ctx.warn(Warning::new(
                "change_mask_not_stable",
                format!(
                    "sessions {} and {}: the change mask still grew after {} rounds (raise [merge] max_rounds)",
                    names[l.a], names[l.b], l.rounds
                ),
            ));
        }
        links.push(json!({
            "a": names[l.a],
            "b": names[l.b],
            "status": link_status(l, active),
            "reason": l.registration.reason.as_str(),
            "rounds": l.rounds,
            "masked_area_m2": area,
            "user_masked_area_m2": l.user_masked_cells() as f64 * p.cell_m * p.cell_m,
            "residual_sigma_m": finite(l.residual_sigma_m),
        }));
    }
    let mut anchors = serde_json::Map::new();
    for (i, n) in names.iter().enumerate() {
        let a = &r.solution.anchors[i];
        let c = &r.solution.covariance[i];
        anchors.insert(
            n.clone(),
            json!({
                "mode": r.modes[i].as_str(),
                "north_m": a.x_m, "east_m": a.y_m, "down_m": a.z_m,
                "heading_deg": a.yaw_rad.to_degrees(),
                "sigma_north_m": c[(0, 0)].sqrt(), "sigma_east_m": c[(1, 1)].sqrt(),
                "sigma_down_m": c[(2, 2)].sqrt(), "sigma_heading_deg": c[(3, 3)].sqrt().to_degrees(),
            }),
        );
    }
    ctx.summary(
        "merge",
        json!({
            "reference": names[reference],
            "centre_ned_m": centre,
            "links": links,
            "anchors": anchors,
            "excluded_area_m2": excluded,
            "mask": {
                "changed_area_m2": areas.changed_m2,
                "user_excluded_area_m2": areas.excluded_m2,
                "user_zones": p.exclude,
            },
            "nonrigid": nonrigid.unwrap_or(serde_json::Value::Null),
            "beacons": beacons,
        }),
    );
}

/// `summary.json` → `merge.beacons`: per shared beacon, the sessions whose factor was kept
/// and rejected and the largest kept χ².
fn beacons_summary(names: &[String], b: &SharedBeacons, r: &MergeResult) -> serde_json::Value {
    let mut out = serde_json::Map::new();
    for (k, id) in b.ids.iter().enumerate() {
        let mut kept = Vec::new();
        let mut rejected = Vec::new();
        let mut max_chi2: f64 = 0.0;
        for (i, o) in b.obs.iter().enumerate().filter(|(_, o)| o.beacon == k) {
            if r.solution.beacon_active.get(i).copied().unwrap_or(false) {
                kept.push(names[o.session].clone());
                max_chi2 = max_chi2.max(r.solution.beacon_chi2[i]);
            } else {
                rejected.push(names[o.session].clone());
            }
        }
        out.insert(
            id.clone(),
            json!({"sessions": kept, "rejected_sessions": rejected, "max_chi2": finite(max_chi2)}),
        );
    }
    serde_json::Value::Object(out)
}

fn finite(v: f64) -> serde_json::Value {
    if v.is_finite() {
        json!(v)
    } else {
        serde_json::Value::Null
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_default_key_is_documented() {
        let v = MergeStage.default_params();
        let keys: Vec<&String> = v
            .as_object()
            .map(|m| m.keys().collect())
            .unwrap_or_default();
        for k in &keys {
            assert!(
                PARAM_DOCS.iter().any(|d| d.key == k.as_str()),
                "undocumented key {k}"
            );
        }
        assert_eq!(keys.len(), PARAM_DOCS.len());
    }
}
