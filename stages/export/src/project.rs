//! The layer groups of `site.qgs` from what the run produced: one group per bathymetry
//! surface's folder (a session, a merged session, an epoch) with its point clouds and links,
//! one for the merge's links and one per change pair.

use crate::link_layers::LinkLayer;
use crate::products::GridProducts;
use crate::qgis::{
    Group, Layer, LayerKind, LineClass, RasterStyle, bathymetry, diverging, sequential,
};
use seachange_core::methods::NAV_METHODS;

/// A change map to show: its pair folder, method, published path and colour range.
#[derive(Debug, Clone)]
pub struct ChangeLayer {
    /// `<from>__<to>`.
    pub pair: String,
    /// Navigation method.
    pub method: String,
    /// `changes/<pair>/difference_<m>.tif`.
    pub published: String,
    /// Symmetric colour range, m (99th percentile of |Δ|).
    pub range_m: f64,
}

/// A trajectory to show.
#[derive(Debug, Clone)]
pub struct TrackLayer {
    /// Session.
    pub session: String,
    /// Navigation method.
    pub method: String,
    /// `sessions/<s>/trajectory_<m>.gpkg`.
    pub published: String,
}

/// Rank of a method for "shown when the project opens": the last of NAV_METHODS present wins.
fn rank(method: &str) -> usize {
    NAV_METHODS
        .iter()
        .position(|m| m.name == method)
        .unwrap_or(0)
}

fn folder(published: &str) -> String {
    published
        .rsplit_once('/')
        .map_or(String::new(), |(d, _)| d.to_string())
}

fn raster(name: String, path: &str, style: RasterStyle, visible: bool) -> Layer {
    Layer {
        name,
        path: path.to_string(),
        kind: LayerKind::Raster(style),
        visible,
    }
}

/// Layers of one surface, top first.
fn surface_layers(g: &GridProducts, visible: bool) -> Vec<Layer> {
    let m = &g.job.method;
    let mut out = Vec::new();
    if let Some((path, _)) = &g.contours {
        out.push(Layer {
            name: format!("contours {m}"),
            path: path.clone(),
            kind: LayerKind::Lines {
                layer: "contours".into(),
            },
            visible,
        });
    }
    let (lo, hi) = g.elevation_range_m;
    if let Some(cloud) = &g.job.cloud {
        // Hidden: QGIS indexes a LAS/LAZ file on first load, which takes a while.
        out.push(Layer {
            name: format!("soundings {m} (point cloud, Z ramp)"),
            path: cloud.clone(),
            kind: LayerKind::PointCloud {
                stops: bathymetry(lo, hi),
            },
            visible: false,
        });
    }
    let opacity = if g.hillshade.is_some() { 0.6 } else { 1.0 };
    let ramp = || RasterStyle::Ramp {
        band: 1,
        stops: bathymetry(lo, hi),
        opacity,
    };
    if let Some(surface) = &g.job.surface {
        out.push(raster(
            format!("surface {m} (small gaps filled)"),
            surface,
            ramp(),
            visible,
        ));
    }
    out.push(raster(
        format!("bathymetry {m} (observed cells)"),
        &g.job.published,
        ramp(),
        visible && g.job.surface.is_none(),
    ));
    if let Some(h) = &g.hillshade {
        out.push(raster(
            format!("hillshade {m}"),
            h,
            RasterStyle::Gray {
                min: 0.0,
                max: 255.0,
            },
            visible,
        ));
    }
    out.push(raster(
        format!("uncertainty {m} (1σ, m)"),
        &g.job.published,
        RasterStyle::Ramp {
            band: 4,
            stops: sequential(g.uncertainty_p98_m),
            opacity: 1.0,
        },
        false,
    ));
    if let Some(c) = &g.job.consistency {
        out.push(raster(
            format!("consistency {m} (m)"),
            c,
            RasterStyle::Ramp {
                band: 1,
                stops: sequential(0.1),
                opacity: 1.0,
            },
            false,
        ));
    }
    out
}

/// Trajectory layers on top of their session's group (the best method shown where the group is).
fn add_tracks(out: &mut Vec<Group>, tracks: &[TrackLayer]) {
    for t in tracks {
        let name = folder(&t.published);
        let best = tracks
            .iter()
            .filter(|o| o.session == t.session)
            .map(|o| rank(&o.method))
            .max()
            .unwrap_or(0);
        let first = out.first().is_some_and(|g| g.name == name);
        let layer = Layer {
            name: format!("trajectory {}", t.method),
            path: t.published.clone(),
            kind: LayerKind::Lines {
                layer: "trajectory".into(),
            },
            visible: first && rank(&t.method) == best,
        };
        match out.iter_mut().find(|g| g.name == name) {
            Some(g) => g.layers.insert(0, layer),
            None => out.push(Group {
                name,
                layers: vec![layer],
            }),
        }
    }
}

/// The link styles: accepted green and solid, every kind of rejection red/orange and dashed.
pub fn link_classes() -> Vec<LineClass> {
    let class = |value: &str, label: &str, colour: &str, width_mm: f64, dashed: bool| LineClass {
        value: value.into(),
        label: label.into(),
        colour: colour.into(),
        width_mm,
        dashed,
    };
    vec![
        class("accepted", "accepted", "26,152,80,255", 0.4, false),
        class("rejected", "rejected", "215,48,39,255", 0.3, true),
        class(
            "rejected_gate",
            "rejected by the solve's χ² gate",
            "253,174,97,255",
            0.3,
            true,
        ),
        class(
            "rejected_registration",
            "registration rejected",
            "215,48,39,255",
            0.3,
            true,
        ),
    ]
}

/// Link layers on top of their folder's group (a new group where there is none, e.g. `merge`).
fn add_links(out: &mut Vec<Group>, links: &[LinkLayer]) {
    for l in links {
        let layer = Layer {
            name: format!("{} ({} of {} accepted)", l.name, l.accepted, l.links),
            path: l.published.clone(),
            kind: LayerKind::CategorizedLines {
                layer: l.layer.to_string(),
                attribute: "status".into(),
                classes: link_classes(),
            },
            visible: false,
        };
        match out.iter_mut().find(|g| g.name == l.folder) {
            Some(g) => g.layers.insert(0, layer),
            None => out.push(Group {
                name: l.folder.clone(),
                layers: vec![layer],
            }),
        }
    }
}

/// Groups for the surfaces (in the order given), the trajectories, the links and the change
/// maps.
pub fn groups(
    grids: &[GridProducts],
    tracks: &[TrackLayer],
    links: &[LinkLayer],
    changes: &[ChangeLayer],
) -> Vec<Group> {
    let mut out: Vec<Group> = Vec::new();
    let mut first_folder: Option<String> = None;
    // Folders in order of appearance; inside each, the best method on top.
    let mut folders: Vec<String> = Vec::new();
    for g in grids {
        let f = folder(&g.job.published);
        if !folders.contains(&f) {
            folders.push(f);
        }
    }
    let mut ordered: Vec<&GridProducts> = grids.iter().collect();
    ordered.sort_by_key(|g| {
        let f = folder(&g.job.published);
        (
            folders.iter().position(|x| *x == f),
            std::cmp::Reverse(rank(&g.job.method)),
        )
    });
    for g in ordered {
        let name = folder(&g.job.published);
        let best = grids
            .iter()
            .filter(|o| folder(&o.job.published) == name)
            .map(|o| rank(&o.job.method))
            .max()
            .unwrap_or(0);
        let shown_folder = first_folder.get_or_insert_with(|| name.clone()) == &name;
        let visible = shown_folder && rank(&g.job.method) == best;
        let layers = surface_layers(g, visible);
        match out.iter_mut().find(|grp| grp.name == name) {
            Some(grp) => grp.layers.extend(layers),
            None => out.push(Group { name, layers }),
        }
    }
    add_tracks(&mut out, tracks);
    add_links(&mut out, links);
    for c in changes {
        let name = format!("changes/{}", c.pair);
        let layers = vec![
            raster(
                format!("significance {} (−1 lowering, +1 raising)", c.method),
                &c.published,
                RasterStyle::Palette {
                    band: 3,
                    classes: vec![
                        (-1, "#2166ac".into(), "lowering".into()),
                        (1, "#b2182b".into(), "raising".into()),
                    ],
                },
                false,
            ),
            raster(
                format!("change {} (m, + = raising)", c.method),
                &c.published,
                RasterStyle::Ramp {
                    band: 1,
                    stops: diverging(c.range_m),
                    opacity: 1.0,
                },
                false,
            ),
        ];
        match out.iter_mut().find(|grp| grp.name == name) {
            Some(grp) => grp.layers.extend(layers),
            None => out.push(Group { name, layers }),
        }
    }
    out
}
