//! The merge stage's warnings and its `summary.json` entry (`merge`).

use crate::merge::{MergeResult, SharedBeacons};
use crate::nonrigid::NonRigid;
use crate::output::{AnchorMode, link_status};
use crate::params::MergeParams;
use seachange_core::stage::{StageContext, Warning};
use serde_json::json;

/// Areas of the mask raster, m²: changed ground and user zones, over covered ground.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct MaskAreas {
    /// Changed ground, m².
    pub changed_m2: f64,
    /// Inside the user's exclusion zones, m².
    pub excluded_m2: f64,
}

/// What the summary reads of a run.
pub(crate) struct RunView<'a> {
    /// Session names, config order.
    pub names: &'a [String],
    /// The reference session.
    pub reference: usize,
    /// Site centre (NED), m.
    pub centre: [f64; 3],
    /// The merge.
    pub r: &'a MergeResult,
    /// Its parameters.
    pub p: &'a MergeParams,
}

/// Warnings (unaligned sessions, unstable change masks) and `summary.json` → `merge`.
pub(crate) fn record(
    ctx: &mut StageContext<'_>,
    view: &RunView<'_>,
    areas: MaskAreas,
    nonrigid: Option<&(NonRigid, Vec<(usize, usize)>)>,
    shared: &SharedBeacons,
) {
    let (names, reference, r, p) = (view.names, view.reference, view.r, view.p);
    let nonrigid = nonrigid.map(|(nr, owner)| nonrigid_summary(names, nr, owner));
    let beacons = beacons_summary(names, shared, r);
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
            "centre_ned_m": view.centre,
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
