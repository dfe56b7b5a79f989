//! The `<maplayer>` XML of the project's point-cloud and categorized line layers (QGIS 3).
//!
//! * Point cloud: `type="point-cloud"`, provider `pdal` (LAS/LAZ; QGIS ≥ 3.18 indexes the file
//!   on first load, writing a `.copc.laz` beside it), a `ramp` renderer on the `Z` attribute —
//!   `min`/`max` and a `colorrampshader` with the same stops as the bathymetry ramp — points
//!   1 mm squares.
//! * Categorized lines: `renderer-v2 type="categorizedSymbol"` on a text attribute, one
//!   `<category>` per class pointing at the `<symbol>` of the same index (a `SimpleLine`:
//!   colour, width, solid or dashed), plus a grey thin symbol for any other value.

use crate::qgis::{Layer, LineClass, esc, ramp_items};
use std::fmt::Write as _;

fn line_symbol(name: &str, colour: &str, width_mm: f64, dashed: bool) -> String {
    let style = if dashed { "dash" } else { "solid" };
    format!(
        "<symbol type=\"line\" name=\"{}\" alpha=\"1\" clip_to_extent=\"1\" force_rhr=\"0\"><layer class=\"SimpleLine\" enabled=\"1\" locked=\"0\" pass=\"0\"><Option type=\"Map\"><Option name=\"line_color\" value=\"{}\" type=\"QString\"/><Option name=\"line_width\" value=\"{width_mm}\" type=\"QString\"/><Option name=\"line_width_unit\" value=\"MM\" type=\"QString\"/><Option name=\"line_style\" value=\"{style}\" type=\"QString\"/><Option name=\"capstyle\" value=\"round\" type=\"QString\"/></Option></layer></symbol>",
        esc(name),
        esc(colour)
    )
}

/// A GeoPackage line layer drawn by category of `attribute`.
pub fn categorized_lines(
    id: &str,
    l: &Layer,
    srs: &str,
    layer: &str,
    attribute: &str,
    classes: &[LineClass],
) -> String {
    let (mut cats, mut symbols) = (String::new(), String::new());
    for (k, c) in classes.iter().enumerate() {
        let _ = write!(
            cats,
            "<category type=\"string\" render=\"true\" value=\"{}\" symbol=\"{k}\" label=\"{}\"/>",
            esc(&c.value),
            esc(&c.label)
        );
        symbols.push_str(&line_symbol(
            &k.to_string(),
            &c.colour,
            c.width_mm,
            c.dashed,
        ));
    }
    let other = classes.len();
    let _ = write!(
        cats,
        "<category type=\"string\" render=\"true\" value=\"\" symbol=\"{other}\" label=\"other\"/>"
    );
    symbols.push_str(&line_symbol(
        &other.to_string(),
        "150,150,150,255",
        0.2,
        false,
    ));
    format!(
        "<maplayer type=\"vector\" geometry=\"Line\" wkbType=\"LineString\"><id>{id}</id><datasource>./{}|layername={}</datasource><layername>{}</layername>{srs}<provider encoding=\"UTF-8\">ogr</provider><renderer-v2 type=\"categorizedSymbol\" attr=\"{}\" symbollevels=\"0\" enableorderby=\"0\" forceraster=\"0\"><categories>{cats}</categories><symbols>{symbols}</symbols></renderer-v2></maplayer>",
        esc(&l.path),
        esc(layer),
        esc(&l.name),
        esc(attribute)
    )
}

/// A LAS/LAZ point cloud coloured by a ramp on Z between the first and last stop.
pub fn point_cloud(id: &str, l: &Layer, srs: &str, stops: &[(f64, String)]) -> String {
    let (lo, hi) = (
        stops.first().map_or(0.0, |s| s.0),
        stops.last().map_or(1.0, |s| s.0),
    );
    format!(
        "<maplayer type=\"point-cloud\" sync3DRendererTo2DRenderer=\"1\" hasScaleBasedVisibilityFlag=\"0\" maxScale=\"0\" minScale=\"100000000\"><id>{id}</id><datasource>./{}</datasource><layername>{}</layername>{srs}<provider encoding=\"\">pdal</provider><renderer type=\"ramp\" attribute=\"Z\" min=\"{lo}\" max=\"{hi}\" pointSize=\"1\" pointSizeUnit=\"MM\" pointSymbol=\"0\" drawOrder2d=\"0\" maximumScreenError=\"0.3\" maximumScreenErrorUnit=\"MM\" renderAsTriangles=\"0\"><colorrampshader colorRampType=\"INTERPOLATED\" classificationMode=\"1\" clip=\"0\" minimumValue=\"{lo}\" maximumValue=\"{hi}\">{}</colorrampshader></renderer><blendMode>0</blendMode><layerOpacity>1</layerOpacity></maplayer>",
        esc(&l.path),
        esc(&l.name),
        ramp_items(stops)
    )
}

#[cfg(test)]
mod tests {
    use crate::qgis::{Group, Layer, LayerKind, LineClass, bathymetry, project_xml};

    fn parse(xml: &str) -> roxmltree::Document<'_> {
        let opts = roxmltree::ParsingOptions {
            allow_dtd: true,
            ..Default::default()
        };
        roxmltree::Document::parse_with_options(xml, opts).unwrap()
    }

    #[test]
    fn point_cloud_and_categorized_layers_have_the_qgis_layout() {
        let groups = vec![Group {
            name: "sessions/pre".into(),
            layers: vec![
                Layer {
                    name: "soundings slam".into(),
                    path: "sessions/pre/soundings_slam.laz".into(),
                    kind: LayerKind::PointCloud {
                        stops: bathymetry(-1302.0, -1298.0),
                    },
                    visible: false,
                },
                Layer {
                    name: "links slam".into(),
                    path: "sessions/pre/links_slam.gpkg".into(),
                    kind: LayerKind::CategorizedLines {
                        layer: "links".into(),
                        attribute: "status".into(),
                        classes: vec![
                            LineClass {
                                value: "accepted".into(),
                                label: "accepted".into(),
                                colour: "26,152,80,255".into(),
                                width_mm: 0.4,
                                dashed: false,
                            },
                            LineClass {
                                value: "rejected".into(),
                                label: "rejected".into(),
                                colour: "215,48,39,255".into(),
                                width_mm: 0.3,
                                dashed: true,
                            },
                        ],
                    },
                    visible: true,
                },
            ],
        }];
        let xml = project_xml("t", "PROJCS[\"a\"]", "EPSG:32615", &groups);
        let doc = parse(&xml);
        // The layer tree names the provider and the relative source of each layer.
        let tree: Vec<(&str, &str)> = doc
            .descendants()
            .filter(|n| n.has_tag_name("layer-tree-layer"))
            .map(|n| {
                (
                    n.attribute("providerKey").unwrap(),
                    n.attribute("source").unwrap(),
                )
            })
            .collect();
        assert_eq!(
            tree,
            vec![
                ("pdal", "./sessions/pre/soundings_slam.laz"),
                ("ogr", "./sessions/pre/links_slam.gpkg|layername=links")
            ]
        );
        let layers: Vec<roxmltree::Node<'_, '_>> = doc
            .descendants()
            .filter(|n| n.has_tag_name("maplayer"))
            .collect();
        let pc = layers[0];
        assert_eq!(pc.attribute("type"), Some("point-cloud"));
        fn child<'a, 'i>(n: roxmltree::Node<'a, 'i>, tag: &str) -> roxmltree::Node<'a, 'i> {
            n.children().find(|c| c.has_tag_name(tag)).unwrap()
        }
        assert_eq!(child(pc, "provider").text(), Some("pdal"));
        assert_eq!(
            child(pc, "datasource").text(),
            Some("./sessions/pre/soundings_slam.laz")
        );
        let r = child(pc, "renderer");
        assert_eq!(r.attribute("type"), Some("ramp"));
        assert_eq!(r.attribute("attribute"), Some("Z"));
        assert_eq!(r.attribute("min"), Some("-1302"));
        assert_eq!(r.attribute("max"), Some("-1298"));
        let items: Vec<f64> = child(r, "colorrampshader")
            .children()
            .filter(|c| c.has_tag_name("item"))
            .map(|c| c.attribute("value").unwrap().parse().unwrap())
            .collect();
        assert_eq!(items.len(), 6);
        assert!(items.windows(2).all(|w| w[0] < w[1]));
        // Categorized: one category per class + "other", each pointing at its own symbol.
        let rv = child(layers[1], "renderer-v2");
        assert_eq!(rv.attribute("type"), Some("categorizedSymbol"));
        assert_eq!(rv.attribute("attr"), Some("status"));
        let cats: Vec<(&str, &str)> = child(rv, "categories")
            .children()
            .filter(|c| c.has_tag_name("category"))
            .map(|c| {
                (
                    c.attribute("value").unwrap(),
                    c.attribute("symbol").unwrap(),
                )
            })
            .collect();
        assert_eq!(cats, vec![("accepted", "0"), ("rejected", "1"), ("", "2")]);
        let symbols: Vec<&str> = child(rv, "symbols")
            .children()
            .filter(|c| c.has_tag_name("symbol"))
            .map(|c| c.attribute("name").unwrap())
            .collect();
        assert_eq!(symbols, vec!["0", "1", "2"]);
        let styles: Vec<&str> = rv
            .descendants()
            .filter(|n| n.attribute("name") == Some("line_style"))
            .map(|n| n.attribute("value").unwrap())
            .collect();
        assert_eq!(styles, vec!["solid", "dash", "solid"]);
    }
}
