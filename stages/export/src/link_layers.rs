//! The export stage's link layers: finds the slam and merge stages' link CSVs among its inputs
//! and writes them as GeoPackage lines into its artifact ([`crate::links`]).

use crate::gpkg::{Kind, Value};
use crate::links::{
    LocalLink, MERGE_FIELDS, Origin, SLAM_FIELDS, SUBMAP_FIELDS, centre, merge_links,
    merged_origins, read_origins, slam_links, submap_links, write_links,
};
use seachange_core::geodesy::LocalFrame;
use seachange_core::layout::{merge_links, merge_submap_links, slam_links, slam_submaps};
use seachange_core::methods::{MERGED, SLAM};
use seachange_core::navtable::NavTable;
use seachange_core::stage::{StageContext, StageError, Warning};
use std::collections::BTreeMap;
use std::path::Path;

/// A written link layer.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkLayer {
    /// Folder of the file (`sessions/<s>` or `merge`): the project group it goes in.
    pub folder: String,
    /// Name in the layer tree.
    pub name: String,
    /// Published path (`sessions/<s>/links_slam.gpkg`, `merge/links.gpkg`, ...).
    pub published: String,
    /// Layer inside the GeoPackage.
    pub layer: &'static str,
    /// Links written.
    pub links: usize,
    /// Of which accepted.
    pub accepted: usize,
}

struct Target<'a> {
    rel: String,
    layer: &'static str,
    fields: &'a [(&'a str, Kind)],
    name: String,
}

fn write_one(
    ctx: &mut StageContext<'_>,
    t: Target<'_>,
    (links, skipped): (Vec<LocalLink>, usize),
    source: &Path,
) -> Result<LinkLayer, StageError> {
    if skipped > 0 {
        ctx.warn(
            Warning::new(
                "links_unplaced",
                format!(
                    "{}: {skipped} links name a submap or session without a position and are left out",
                    t.rel
                ),
            )
            .in_file(source.display().to_string()),
        );
    }
    let path = ctx.artifact_dir.join(&t.rel);
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent)
            .map_err(|e| StageError::msg(format!("{}: {e}", parent.display())))?;
    }
    let local = LocalFrame::new(ctx.site.site.origin_lat_deg, ctx.site.site.origin_lon_deg);
    write_links(&path, t.layer, t.fields, &links, &local, &ctx.site.site.crs)
        .map_err(StageError::failed)?;
    let status = t.fields.iter().position(|f| f.0 == "status");
    let accepted = links
        .iter()
        .filter(|l| status.and_then(|k| l.values.get(k)) == Some(&Value::Text("accepted".into())))
        .count();
    ctx.publish(&t.rel, &t.rel);
    let folder = t.rel.rsplit_once('/').map_or("", |(d, _)| d).to_string();
    Ok(LinkLayer {
        folder,
        name: t.name,
        published: t.rel,
        layer: t.layer,
        links: links.len(),
        accepted,
    })
}

/// Every session's slam links, then the merge's session-pair and submap links, as far as
/// their CSVs exist among the inputs.
pub fn write_link_layers(ctx: &mut StageContext<'_>) -> Result<Vec<LinkLayer>, StageError> {
    let mut out = Vec::new();
    let mut origins: BTreeMap<String, BTreeMap<i64, Origin>> = BTreeMap::new();
    let sessions: Vec<String> = ctx
        .site
        .sessions
        .iter()
        .map(|s| s.name().to_string())
        .collect();
    for s in &sessions {
        let Ok(dir) = ctx.input_of(SLAM.stage, &SLAM.nav_scope(s)) else {
            continue;
        };
        let (submaps, links) = (dir.join(slam_submaps::FILE), dir.join(slam_links::FILE));
        if !submaps.is_file() {
            continue;
        }
        let o = read_origins(&submaps).map_err(StageError::failed)?;
        if links.is_file() {
            let found = slam_links(s, &links, &o).map_err(StageError::failed)?;
            let t = Target {
                rel: format!("sessions/{s}/links_slam.gpkg"),
                layer: "links",
                fields: SLAM_FIELDS,
                name: "links slam (submap registrations)".into(),
            };
            out.push(write_one(ctx, t, found, &links)?);
        }
        origins.insert(s.clone(), o);
    }
    let Ok(merge) = ctx.input_of(MERGED.stage, &MERGED.nav_scope("")) else {
        return Ok(out);
    };
    let mut placed = BTreeMap::new();
    for (s, o) in &origins {
        let nav = merge.join(MERGED.nav_file_in_artifact(s));
        if nav.is_file() {
            let nav = NavTable::read_csv(&nav).map_err(StageError::failed)?;
            placed.insert(s.clone(), merged_origins(o, &nav));
        }
    }
    let pair_csv = merge.join(merge_links::FILE);
    if pair_csv.is_file() {
        let centres: BTreeMap<String, (f64, f64)> = placed
            .iter()
            .filter_map(|(s, p)| Some((s.clone(), centre(p)?)))
            .collect();
        let found = merge_links(&pair_csv, &centres).map_err(StageError::failed)?;
        let t = Target {
            rel: "merge/links.gpkg".into(),
            layer: "links",
            fields: MERGE_FIELDS,
            name: "links merge (session pairs, between map centres)".into(),
        };
        out.push(write_one(ctx, t, found, &pair_csv)?);
    }
    let submap_csv = merge.join(merge_submap_links::FILE);
    if submap_csv.is_file() {
        let found = submap_links(&submap_csv, &placed).map_err(StageError::failed)?;
        let t = Target {
            rel: "merge/submap_links.gpkg".into(),
            layer: "submap_links",
            fields: SUBMAP_FIELDS,
            name: "links merge (inter-session submaps)".into(),
        };
        out.push(write_one(ctx, t, found, &submap_csv)?);
    }
    Ok(out)
}
