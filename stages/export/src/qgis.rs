//! A QGIS project (`.qgs`, QGIS 3 XML) that opens every product of a run with a style: each
//! group (a session, a session's merged surface, an epoch, a change pair) holds its layers in
//! drawing order. Paths are relative to the project file (`Absolute=false`), so the output folder
//! can be moved or zipped as a whole.
//!
//! Styles: bathymetry as an interpolated colour ramp between its 2nd and 98th percentiles, drawn
//! semi-transparent over its hillshade (grey stretch 0–255); uncertainty and consistency as
//! sequential ramps from 0; change as a diverging blue–white–red ramp centred on 0 and symmetric
//! (±range); significance as a palette (−1 lowering blue, +1 raising red, 0 transparent) drawn
//! over the change; contours as thin dark lines.

use std::fmt::Write as _;

/// How a raster layer is drawn.
#[derive(Debug, Clone, PartialEq)]
pub enum RasterStyle {
    /// Interpolated colour ramp (`stops`: value, `#rrggbb`) on `band`, with opacity.
    Ramp {
        /// Band (1-based).
        band: usize,
        /// Value → colour stops, ascending.
        stops: Vec<(f64, String)>,
        /// 0–1.
        opacity: f64,
    },
    /// Grey stretch of band 1 between two values.
    Gray {
        /// Black at.
        min: f64,
        /// White at.
        max: f64,
    },
    /// Paletted classes of `band` (value, colour, label); other values transparent.
    Palette {
        /// Band (1-based).
        band: usize,
        /// Classes.
        classes: Vec<(i32, String, String)>,
    },
}

/// What a layer shows.
#[derive(Debug, Clone, PartialEq)]
pub enum LayerKind {
    /// A raster read by GDAL.
    Raster(RasterStyle),
    /// The `layer` of a GeoPackage, drawn as lines.
    Lines {
        /// Layer name inside the file.
        layer: String,
    },
    /// The `layer` of a GeoPackage, drawn as lines by the category of a text attribute.
    CategorizedLines {
        /// Layer name inside the file.
        layer: String,
        /// The attribute whose value picks the class.
        attribute: String,
        /// The classes.
        classes: Vec<LineClass>,
    },
    /// A LAS/LAZ point cloud (QGIS ≥ 3.18, PDAL provider) coloured by a ramp on Z.
    PointCloud {
        /// Value → colour stops, ascending.
        stops: Vec<(f64, String)>,
    },
}

/// One class of a categorized line layer.
#[derive(Debug, Clone, PartialEq)]
pub struct LineClass {
    /// Attribute value.
    pub value: String,
    /// Legend label.
    pub label: String,
    /// `r,g,b,a`.
    pub colour: String,
    /// Width, mm.
    pub width_mm: f64,
    /// Dashed (else solid).
    pub dashed: bool,
}

/// One layer of the project.
#[derive(Debug, Clone, PartialEq)]
pub struct Layer {
    /// Name in the layer tree.
    pub name: String,
    /// File path relative to the project, with `/`.
    pub path: String,
    /// How it is drawn.
    pub kind: LayerKind,
    /// Shown when the project opens.
    pub visible: bool,
}

/// A named group of layers, top layer first.
#[derive(Debug, Clone, PartialEq)]
pub struct Group {
    /// Group name.
    pub name: String,
    /// Layers, drawn bottom (last) to top (first).
    pub layers: Vec<Layer>,
}

/// A sequential ramp (0 → `max`) for σ-like quantities, light yellow to dark purple.
pub fn sequential(max: f64) -> Vec<(f64, String)> {
    let colours = ["#fcfdbf", "#fc8961", "#b73779", "#51127c", "#000004"];
    ramp_between(0.0, max.max(1e-6), &colours)
}

/// The bathymetry ramp between `lo` and `hi` (deep to shallow).
pub fn bathymetry(lo: f64, hi: f64) -> Vec<(f64, String)> {
    let colours = [
        "#0d0887", "#6a00a8", "#b12a90", "#e16462", "#fca636", "#f0f921",
    ];
    ramp_between(lo, if hi > lo { hi } else { lo + 1.0 }, &colours)
}

/// The diverging change ramp, symmetric around 0 (lowering blue, raising red).
pub fn diverging(range: f64) -> Vec<(f64, String)> {
    let r = range.max(1e-6);
    let colours = ["#2166ac", "#92c5de", "#f7f7f7", "#f4a582", "#b2182b"];
    ramp_between(-r, r, &colours)
}

fn ramp_between(lo: f64, hi: f64, colours: &[&str]) -> Vec<(f64, String)> {
    let n = colours.len().max(2) - 1;
    colours
        .iter()
        .enumerate()
        .map(|(i, c)| (lo + (hi - lo) * i as f64 / n as f64, (*c).to_string()))
        .collect()
}

/// XML-escape text and attribute values.
pub(crate) fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
        .replace('\'', "&apos;")
}

/// The `<item>`s of a `colorrampshader` (rasters and point clouds alike).
pub(crate) fn ramp_items(stops: &[(f64, String)]) -> String {
    let mut items = String::new();
    for (v, c) in stops {
        let _ = write!(
            items,
            "<item alpha=\"255\" value=\"{v}\" label=\"{v:.3}\" color=\"{c}\"/>"
        );
    }
    items
}

fn renderer(style: &RasterStyle) -> String {
    match style {
        RasterStyle::Ramp {
            band,
            stops,
            opacity,
        } => {
            let (lo, hi) = (
                stops.first().map_or(0.0, |s| s.0),
                stops.last().map_or(1.0, |s| s.0),
            );
            let items = ramp_items(stops);
            format!(
                "<rasterrenderer type=\"singlebandpseudocolor\" band=\"{band}\" opacity=\"{opacity}\" alphaBand=\"-1\" classificationMin=\"{lo}\" classificationMax=\"{hi}\"><rastershader><colorrampshader colorRampType=\"INTERPOLATED\" classificationMode=\"1\" clip=\"0\" minimumValue=\"{lo}\" maximumValue=\"{hi}\">{items}</colorrampshader></rastershader></rasterrenderer>"
            )
        }
        RasterStyle::Gray { min, max } => format!(
            "<rasterrenderer type=\"singlebandgray\" grayBand=\"1\" gradient=\"BlackToWhite\" opacity=\"1\" alphaBand=\"-1\"><contrastEnhancement><minValue>{min}</minValue><maxValue>{max}</maxValue><algorithm>StretchToMinimumMaximum</algorithm></contrastEnhancement></rasterrenderer>"
        ),
        RasterStyle::Palette { band, classes } => {
            let mut entries = String::new();
            for (v, c, label) in classes {
                let _ = write!(
                    entries,
                    "<paletteEntry value=\"{v}\" color=\"{c}\" alpha=\"255\" label=\"{}\"/>",
                    esc(label)
                );
            }
            format!(
                "<rasterrenderer type=\"paletted\" band=\"{band}\" opacity=\"1\" alphaBand=\"-1\"><colorPalette>{entries}</colorPalette></rasterrenderer>"
            )
        }
    }
}

fn layer_id(group: usize, layer: usize) -> String {
    format!("seachange_{group:03}_{layer:02}")
}

fn map_layer(id: &str, l: &Layer, srs: &str) -> String {
    match &l.kind {
        LayerKind::Raster(style) => format!(
            "<maplayer type=\"raster\"><id>{id}</id><datasource>./{}</datasource><layername>{}</layername>{srs}<provider>gdal</provider><pipe>{}</pipe></maplayer>",
            esc(&l.path),
            esc(&l.name),
            renderer(style)
        ),
        LayerKind::Lines { layer } => format!(
            "<maplayer type=\"vector\" geometry=\"Line\" wkbType=\"LineString\"><id>{id}</id><datasource>./{}|layername={}</datasource><layername>{}</layername>{srs}<provider encoding=\"UTF-8\">ogr</provider><renderer-v2 type=\"singleSymbol\" symbollevels=\"0\" enableorderby=\"0\"><symbols><symbol type=\"line\" name=\"0\" alpha=\"1\" clip_to_extent=\"1\" force_rhr=\"0\"><layer class=\"SimpleLine\" enabled=\"1\" locked=\"0\" pass=\"0\"><Option type=\"Map\"><Option name=\"line_color\" value=\"40,40,40,255\" type=\"QString\"/><Option name=\"line_width\" value=\"0.15\" type=\"QString\"/><Option name=\"line_width_unit\" value=\"MM\" type=\"QString\"/></Option></layer></symbol></symbols></renderer-v2></maplayer>",
            esc(&l.path),
            esc(layer),
            esc(&l.name)
        ),
        LayerKind::CategorizedLines {
            layer,
            attribute,
            classes,
        } => crate::qgis_layers::categorized_lines(id, l, srs, layer, attribute, classes),
        LayerKind::PointCloud { stops } => crate::qgis_layers::point_cloud(id, l, srs, stops),
    }
}

/// `(source, provider)` of a layer as the layer tree names it.
fn tree_source(l: &Layer) -> (String, &'static str) {
    match &l.kind {
        LayerKind::Raster(_) => (format!("./{}", l.path), "gdal"),
        LayerKind::Lines { layer } | LayerKind::CategorizedLines { layer, .. } => {
            (format!("./{}|layername={layer}", l.path), "ogr")
        }
        LayerKind::PointCloud { .. } => (format!("./{}", l.path), "pdal"),
    }
}

/// The project XML: `title`, the CRS (`crs_wkt`, `authid` such as `EPSG:32615`) and `groups`
/// in layer-tree order (first on top).
pub fn project_xml(title: &str, crs_wkt: &str, authid: &str, groups: &[Group]) -> String {
    let srs = format!(
        "<srs><spatialrefsys><wkt>{}</wkt><authid>{}</authid></spatialrefsys></srs>",
        esc(crs_wkt),
        esc(authid)
    );
    let mut tree = String::new();
    let mut layers = String::new();
    for (gi, g) in groups.iter().enumerate() {
        let _ = write!(
            tree,
            "<layer-tree-group name=\"{}\" checked=\"Qt::Checked\" expanded=\"1\">",
            esc(&g.name)
        );
        for (li, l) in g.layers.iter().enumerate() {
            let id = layer_id(gi, li);
            let (source, provider) = tree_source(l);
            let checked = if l.visible {
                "Qt::Checked"
            } else {
                "Qt::Unchecked"
            };
            let _ = write!(
                tree,
                "<layer-tree-layer id=\"{id}\" name=\"{}\" source=\"{}\" providerKey=\"{provider}\" checked=\"{checked}\" expanded=\"0\"/>",
                esc(&l.name),
                esc(&source)
            );
            layers.push_str(&map_layer(&id, l, &srs));
            layers.push('\n');
        }
        tree.push_str("</layer-tree-group>\n");
    }
    format!(
        "<!DOCTYPE qgis PUBLIC 'http://mrcc.com/qgis.dtd' 'SYSTEM'>\n<qgis projectname=\"{t}\" version=\"3.28.0-Firenze\">\n<homePath path=\"\"/>\n<title>{t}</title>\n<projectCrs>{inner}</projectCrs>\n<layer-tree-group>\n{tree}</layer-tree-group>\n<projectlayers>\n{layers}</projectlayers>\n<properties><Paths><Absolute type=\"bool\">false</Absolute></Paths></properties>\n</qgis>\n",
        t = esc(title),
        inner = srs.trim_start_matches("<srs>").trim_end_matches("</srs>"),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_with_relative_sources_matching_tree_and_layers() {
        let groups = vec![Group {
            name: "sessions/pre & co".into(),
            layers: vec![
                Layer {
                    name: "contours slam".into(),
                    path: "sessions/pre/contours_slam.gpkg".into(),
                    kind: LayerKind::Lines {
                        layer: "contours".into(),
                    },
                    visible: true,
                },
                Layer {
                    name: "change".into(),
                    path: "changes/a__b/difference_slam.tif".into(),
                    kind: LayerKind::Raster(RasterStyle::Ramp {
                        band: 1,
                        stops: diverging(0.2),
                        opacity: 1.0,
                    }),
                    visible: false,
                },
            ],
        }];
        let xml = project_xml("site <x>", "PROJCS[\"a\"]", "EPSG:32615", &groups);
        let opts = roxmltree::ParsingOptions {
            allow_dtd: true,
            ..Default::default()
        };
        let doc = roxmltree::Document::parse_with_options(&xml, opts).unwrap();
        let sources: Vec<&str> = doc
            .descendants()
            .filter(|n| n.has_tag_name("datasource"))
            .filter_map(|n| n.text())
            .collect();
        assert_eq!(
            sources,
            vec![
                "./sessions/pre/contours_slam.gpkg|layername=contours",
                "./changes/a__b/difference_slam.tif"
            ]
        );
        let tree_ids: Vec<&str> = doc
            .descendants()
            .filter(|n| n.has_tag_name("layer-tree-layer"))
            .filter_map(|n| n.attribute("id"))
            .collect();
        let layer_ids: Vec<&str> = doc
            .descendants()
            .filter(|n| n.has_tag_name("maplayer"))
            .filter_map(|n| n.children().find(|c| c.has_tag_name("id")))
            .filter_map(|n| n.text())
            .collect();
        assert_eq!(tree_ids, layer_ids);
        // The diverging ramp is centred on zero.
        let values: Vec<f64> = doc
            .descendants()
            .filter(|n| n.has_tag_name("item"))
            .filter_map(|n| n.attribute("value")?.parse().ok())
            .collect();
        assert_eq!(values.len(), 5);
        assert!((values[0] + values[4]).abs() < 1e-12 && values[2].abs() < 1e-12);
        assert!(xml.contains("<Absolute type=\"bool\">false</Absolute>"));
    }
}
