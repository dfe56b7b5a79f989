//! The `merge` pipeline stage: one instance over all sessions of a site with two or more
//! sessions, reading each session's `ingest` (soundings) and `slam` (navigation) artifacts in
//! config order; writes `merge/anchors.csv`, `merge/links.csv` and
//! `sessions/<session>/navigation_merged.csv`.

use crate::MergeError;
use crate::anchors::AnchorSolution;
use crate::apply::merged_navigation;
use crate::beacons::BeaconObs;
use crate::beacons::{read_session_beacons, shared};
use crate::mask_raster::{MaskRaster, mask_raster};
use crate::merge::{Exclusion, MergeResult, SharedBeacons, merge_sessions};
use crate::nonrigid::{Beacons, NonRigid, inter_links, solve};
use crate::nonrigid_inputs::{corrected, session_submaps};
use crate::output::write_submap_links;
use crate::output::{AnchorMode, write_anchors, write_beacons, write_links};
use crate::params::{MergeParams, PARAM_DOCS};
use crate::session_map::{
    SessionMap, check_map_memory, session_map, session_points_by_ping, site_centre,
};
use crate::summary::{MaskAreas, RunView, record};
use rayon::prelude::*;
use seachange_core::config::{ConfigDoc, ConfigError, SiteConfig};
use seachange_core::layout::{
    merge_anchors, merge_beacons, merge_links, merge_relative, merge_submap_links, slam_beacons,
};
use seachange_core::memory::MemoryBudget;
use seachange_core::methods::{DR, MERGED, SLAM};
use seachange_core::navtable::NavTable;
use seachange_core::stage::{
    Instance, NodeId, ParamDoc, Stage, StageContext, StageError, Warning, default_typed,
    resolve_checked, typed_checked,
};
use seachange_core::zones::{Zone, in_any};
use seachange_grid::site_zones::read_site_zones;
use seachange_grid::{Band, ProjectedFrame, write_geotiff};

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
        14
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
        let names = session_names(ctx.site);
        let navs = read_navs(ctx, &names)?;
        let centre = reference_centre(&navs, &names, reference)?;
        let ingest: Vec<&std::path::Path> = names
            .iter()
            .map(|n| ctx.input_of("ingest", n))
            .collect::<Result<_, _>>()?;
        let (maps, pings) = build_maps(&names, &ingest, &navs, centre, &p)?;
        let frame = site_frame(ctx.site, &navs, p.search_radius_m).map_err(StageError::failed)?;
        let zones = exclusion_zones(ctx.site, &p.exclude)?;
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
        let shared = SharedTables {
            beacons: &beacons,
            solution: &r.solution,
            centre,
            nonrigid: nonrigid.as_ref(),
        };
        write_shared_tables(ctx, &names, &shared)?;
        let areas = write_mask(ctx, mask.as_ref(), &frame)?;
        let view = RunView {
            names: &names,
            reference,
            centre,
            r: &r,
            p: &p,
        };
        record(ctx, &view, areas, nonrigid.as_ref(), &beacons);
        Ok(())
    }
}

/// Every session's name, in config order.
fn session_names(site: &SiteConfig) -> Vec<String> {
    site.sessions.iter().map(|s| s.name().to_string()).collect()
}

/// Every session's slam navigation (its artifact's navigation file), in `names`' order.
fn read_navs(ctx: &StageContext<'_>, names: &[String]) -> Result<Vec<NavTable>, StageError> {
    let mut navs = Vec::with_capacity(names.len());
    for n in names {
        let path = ctx
            .input_of(SLAM.stage, n)?
            .join(SLAM.nav_file_in_artifact(n));
        navs.push(NavTable::read_csv(&path).map_err(StageError::failed)?);
    }
    Ok(navs)
}

/// The site centre ([`site_centre`]) of the reference session's navigation; an error naming
/// the session when it has no finite row.
fn reference_centre(
    navs: &[NavTable],
    names: &[String],
    reference: usize,
) -> Result<[f64; 3], StageError> {
    site_centre(&navs[reference]).ok_or_else(|| {
        StageError::failed(MergeError::Input(format!(
            "reference session `{}` has no finite navigation row",
            names[reference]
        )))
    })
}

/// `[merge] exclude`'s zones in the site CRS (the file relative to the config folder); none
/// when the key is empty.
fn exclusion_zones(site: &SiteConfig, exclude: &str) -> Result<Vec<Zone>, StageError> {
    match exclude {
        "" => Ok(Vec::new()),
        f => read_site_zones(&site.doc.base_dir().join(f), &site.site.crs)
            .map_err(StageError::failed),
    }
}

/// What [`write_shared_tables`] writes from.
struct SharedTables<'a> {
    beacons: &'a SharedBeacons,
    solution: &'a AnchorSolution,
    centre: [f64; 3],
    nonrigid: Option<&'a (NonRigid, Vec<(usize, usize)>)>,
}

/// `beacons.csv` when LBL beacons are shared (published as `merge/beacons.csv`) and
/// `submap_links.csv` after a non-rigid solve (`merge/submap_links.csv`).
fn write_shared_tables(
    ctx: &mut StageContext<'_>,
    names: &[String],
    t: &SharedTables<'_>,
) -> Result<(), StageError> {
    if !t.beacons.ids.is_empty() {
        write_beacons(
            &ctx.artifact_dir.join(merge_beacons::FILE),
            names,
            t.beacons,
            t.solution,
            t.centre,
        )?;
        publish_merge(ctx, merge_beacons::FILE);
    }
    if let Some((nr, owner)) = t.nonrigid {
        write_submap_links(
            &ctx.artifact_dir.join(merge_submap_links::FILE),
            names,
            owner,
            &nr.links,
            t.centre,
        )?;
        publish_merge(ctx, merge_submap_links::FILE);
    }
    Ok(())
}

/// Publish the merge artifact `file` as `merge/<file>`.
fn publish_merge(ctx: &mut StageContext<'_>, file: &str) {
    ctx.publish(file, &format!("merge/{file}"));
}

fn write_outputs(
    ctx: &mut StageContext<'_>,
    names: &[String],
    r: &MergeResult,
    p: &MergeParams,
) -> Result<(), StageError> {
    let dir = ctx.artifact_dir.to_path_buf();
    write_anchors(&dir.join(merge_anchors::FILE), names, &r.modes, &r.solution)?;
    write_links(
        &dir.join(merge_links::FILE),
        names,
        &r.links,
        &r.solution,
        &r.link_index,
        p.cell_m,
    )?;
    let relative = dir.join(merge_relative::FILE);
    crate::relative::write_relative(&relative, names, &r.solution.relative)?;
    for f in [merge_anchors::FILE, merge_relative::FILE, merge_links::FILE] {
        publish_merge(ctx, f);
    }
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
        let path = ctx.input_of(SLAM.stage, n)?.join(slam_beacons::FILE);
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

/// Write `mask.tif` (published as `merge/mask.tif`).
fn write_mask(
    ctx: &mut StageContext<'_>,
    mask: Option<&MaskRaster>,
    frame: &ProjectedFrame,
) -> Result<MaskAreas, StageError> {
    let Some(m) = mask else {
        return Ok(MaskAreas::default());
    };
    let path = ctx
        .artifact_dir
        .join(seachange_core::layout::products::MERGE_MASK_TIF);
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
    ctx.publish(
        seachange_core::layout::products::MERGE_MASK_TIF,
        &format!("merge/{}", seachange_core::layout::products::MERGE_MASK_TIF),
    );
    let area =
        |v: &[f32]| v.iter().filter(|&&x| x == 1.0).count() as f64 * m.spec.cell_m * m.spec.cell_m;
    Ok(MaskAreas {
        changed_m2: area(&m.changed),
        excluded_m2: area(&m.excluded),
    })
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

    const CFG: &str = r#"
[site]
name = "t"
origin_lat_deg = 27.5
origin_lon_deg = -93.4
crs = "EPSG:32615"

[[sessions]]
name = "pre"
path = "b/pre"
epoch = "pre"

[[sessions]]
name = "post"
path = "b/post"
epoch = "post"

[output]
dir = "out"
"#;

    fn site(dir: &std::path::Path) -> SiteConfig {
        let doc = ConfigDoc::from_text(&dir.join("site.toml"), CFG);
        SiteConfig::from_doc(&doc).unwrap()
    }

    /// A navigation table of `n` rows at (north, east, down) + row index.
    fn nav(n: usize, at: [f64; 3]) -> NavTable {
        let col = |k: usize| (0..n).map(|i| at[k] + i as f64).collect::<Vec<_>>();
        let zero = vec![0.0; n];
        NavTable {
            time_s: col(0),
            north_m: col(0),
            east_m: col(1),
            down_m: col(2),
            roll_deg: zero.clone(),
            pitch_deg: zero.clone(),
            heading_deg: zero,
            sigma_north_m: vec![0.1; n],
            sigma_east_m: vec![0.1; n],
            sigma_down_m: vec![0.1; n],
        }
    }

    #[test]
    fn session_names_keep_config_order() {
        let dir = tempfile::tempdir().unwrap();
        assert_eq!(session_names(&site(dir.path())), ["pre", "post"]);
    }

    #[test]
    fn read_navs_reads_each_sessions_slam_navigation() {
        let dir = tempfile::tempdir().unwrap();
        let site = site(dir.path());
        let names = session_names(&site);
        let mut inputs = Vec::new();
        let mut want = Vec::new();
        for (k, n) in names.iter().enumerate() {
            let art = dir.path().join(format!("slam-{n}"));
            let path = art.join(SLAM.nav_file_in_artifact(n));
            std::fs::create_dir_all(path.parent().unwrap()).unwrap();
            let t = nav(3, [k as f64, 10.0, 20.0]);
            t.write_csv(&path).unwrap();
            want.push(NavTable::read_csv(&path).unwrap());
            inputs.push((NodeId::new(SLAM.stage, n), art));
        }
        let params = serde_json::Value::Null;
        let progress = |_: u64, _: u64| {};
        let ctx = StageContext::new(
            &site,
            "site",
            None,
            &params,
            &inputs,
            &[],
            dir.path(),
            &progress,
        );
        let navs = read_navs(&ctx, &names).unwrap();
        assert_eq!(navs, want);
        assert_eq!(navs[1].north_m[0], 1.0);
        let missing = StageContext::new(
            &site,
            "site",
            None,
            &params,
            &inputs[..1],
            &[],
            dir.path(),
            &progress,
        );
        let e = read_navs(&missing, &names).unwrap_err().to_string();
        assert!(e.contains("post"), "{e}");
    }

    #[test]
    fn reference_centre_is_the_reference_mean_or_an_error() {
        let names = ["pre".to_string(), "post".to_string()];
        let navs = [nav(3, [0.0, 10.0, 20.0]), nav(0, [0.0; 3])];
        assert_eq!(
            reference_centre(&navs, &names, 0).unwrap(),
            [1.0, 11.0, 21.0]
        );
        let e = reference_centre(&navs, &names, 1).unwrap_err().to_string();
        assert!(
            e.contains("reference session `post` has no finite navigation row"),
            "{e}"
        );
    }

    #[test]
    fn exclusion_zones_are_read_only_when_configured() {
        let dir = tempfile::tempdir().unwrap();
        let site = site(dir.path());
        assert!(exclusion_zones(&site, "").unwrap().is_empty());
        let e = exclusion_zones(&site, "no-such-zones.geojson")
            .unwrap_err()
            .to_string();
        assert!(e.contains("no-such-zones.geojson"), "{e}");
    }

    #[test]
    fn write_shared_tables_writes_and_publishes_what_exists() {
        let dir = tempfile::tempdir().unwrap();
        let site = site(dir.path());
        let names = session_names(&site);
        let params = serde_json::Value::Null;
        let progress = |_: u64, _: u64| {};
        let solution = AnchorSolution {
            anchors: Vec::new(),
            covariance: Vec::new(),
            relative: Vec::new(),
            link_chi2: Vec::new(),
            link_active: Vec::new(),
            beacons_m: vec![[1.0, 2.0, 3.0]],
            beacon_chi2: Vec::new(),
            beacon_residual_m: Vec::new(),
            beacon_active: Vec::new(),
            iterations: 0,
        };
        let none = SharedBeacons::default();
        let mut ctx = StageContext::new(
            &site,
            "site",
            None,
            &params,
            &[],
            &[],
            dir.path(),
            &progress,
        );
        let empty = SharedTables {
            beacons: &none,
            solution: &solution,
            centre: [0.0; 3],
            nonrigid: None,
        };
        write_shared_tables(&mut ctx, &names, &empty).unwrap();
        assert!(ctx.record().publish.is_empty());
        assert!(!dir.path().join("beacons.csv").exists());
        let beacons = SharedBeacons {
            obs: vec![BeaconObs {
                session: 1,
                beacon: 0,
                position_m: [1.0, 2.0, 3.0],
                information: nalgebra::Matrix3::identity(),
            }],
            ids: vec!["B1".into()],
        };
        let nr = NonRigid {
            delta_m: Vec::new(),
            anchor_delta: Vec::new(),
            anchor_cov: Vec::new(),
            relative: Vec::new(),
            links: Vec::new(),
            rounds: 1,
        };
        let both = (nr, Vec::new());
        let tables = SharedTables {
            beacons: &beacons,
            solution: &solution,
            centre: [5.0, 6.0, 7.0],
            nonrigid: Some(&both),
        };
        write_shared_tables(&mut ctx, &names, &tables).unwrap();
        let published: Vec<&str> = ctx.record().publish.iter().map(|p| p.to.as_str()).collect();
        assert_eq!(published, ["merge/beacons.csv", "merge/submap_links.csv"]);
        let want = dir.path().join("want.csv");
        write_beacons(&want, &names, &beacons, &solution, [5.0, 6.0, 7.0]).unwrap();
        let read = |p: std::path::PathBuf| std::fs::read_to_string(p).unwrap();
        assert_eq!(read(dir.path().join("beacons.csv")), read(want));
        let links = read(dir.path().join("submap_links.csv"));
        assert_eq!(links.lines().count(), 1, "header only: {links}");
    }
}
