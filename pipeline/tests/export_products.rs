//! The export stage on a real run: every product reopens in its reference reader with the right
//! content, and `site.qgs` references only files that exist, by relative path, so the output
//! folder can be moved.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;
use common::{one_epoch_config, one_session_config, run_cli};
use gdal::vector::LayerAccess;
use std::path::Path;

fn band(path: &Path, i: usize) -> (Vec<f32>, Option<f64>) {
    let ds = gdal::Dataset::open(path).unwrap();
    let (c, r) = ds.raster_size();
    let b = ds.rasterband(i).unwrap();
    let v = b.read_as::<f32>((0, 0), (c, r), (c, r), None).unwrap();
    (v.data().to_vec(), b.no_data_value())
}

/// Every `<datasource>` of a project, without `|layername=…`.
fn sources(qgs: &Path) -> Vec<String> {
    let xml = std::fs::read_to_string(qgs).unwrap();
    let opts = roxmltree::ParsingOptions {
        allow_dtd: true,
        ..Default::default()
    };
    let doc = roxmltree::Document::parse_with_options(&xml, opts).unwrap();
    doc.descendants()
        .filter(|n| n.has_tag_name("datasource"))
        .filter_map(|n| n.text())
        .map(|s| s.split('|').next().unwrap_or(s).to_string())
        .collect()
}

/// `(type, provider, datasource)` of every `<maplayer>` of a project.
fn map_layers(qgs: &Path) -> Vec<(String, String, String)> {
    let xml = std::fs::read_to_string(qgs).unwrap();
    let opts = roxmltree::ParsingOptions {
        allow_dtd: true,
        ..Default::default()
    };
    let doc = roxmltree::Document::parse_with_options(&xml, opts).unwrap();
    let text = |n: roxmltree::Node<'_, '_>, tag: &str| {
        n.children()
            .find(|c| c.has_tag_name(tag))
            .and_then(|c| c.text())
            .unwrap_or("")
            .to_string()
    };
    doc.descendants()
        .filter(|n| n.has_tag_name("maplayer"))
        .map(|n| {
            (
                n.attribute("type").unwrap_or("").to_string(),
                text(n, "provider"),
                text(n, "datasource"),
            )
        })
        .collect()
}

/// Data rows of a CSV.
fn csv_rows(path: &Path) -> usize {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .filter(|l| !l.is_empty())
        .count()
}

/// Features of a GeoPackage layer and how many have `status` = accepted.
fn link_features(gpkg: &Path, layer: &str) -> (usize, usize) {
    let ds = gdal::Dataset::open(gpkg).unwrap();
    let mut l = ds.layer_by_name(layer).unwrap();
    let k = l.defn().field_index("status").unwrap();
    let status: Vec<String> = l
        .features()
        .map(|f| f.field_as_string(k).unwrap().unwrap_or_default())
        .collect();
    let accepted = status.iter().filter(|s| *s == "accepted").count();
    (status.len(), accepted)
}

/// Σ band 3 (`count`) of a bathymetry GeoTIFF.
fn counted(tif: &Path) -> f64 {
    let (count, _) = band(tif, 3);
    count
        .iter()
        .filter(|c| c.is_finite())
        .map(|&c| f64::from(c))
        .sum()
}

/// Every datasource of the project exists, by a relative path, also after moving the folder.
fn project_moves_with_the_folder(root: &Path, out: &Path, min_sources: usize) {
    qgis_load(&out.join("site.qgs"));
    let srcs = sources(&out.join("site.qgs"));
    assert!(srcs.len() >= min_sources, "{srcs:?}");
    for src in &srcs {
        assert!(src.starts_with("./"), "absolute path in the project: {src}");
        assert!(out.join(src).is_file(), "{src} does not exist");
    }
    let moved = root.join("moved-elsewhere");
    std::fs::rename(out, &moved).unwrap();
    for src in sources(&moved.join("site.qgs")) {
        assert!(
            moved.join(&src).is_file(),
            "{src} lost after moving the folder"
        );
    }
    qgis_load(&moved.join("site.qgs"));
}

/// A headless PyQGIS load of the project: every raster and vector layer valid, and the point
/// clouds too where this QGIS has the PDAL provider (skipped with a message without PyQGIS).
fn qgis_load(qgs: &Path) {
    const SCRIPT: &str = r#"
import json, os, sys
os.environ["QT_QPA_PLATFORM"] = "offscreen"
from qgis.core import QgsApplication, QgsProject, QgsProviderRegistry
app = QgsApplication([], False)
app.initQgis()
p = QgsProject.instance()
ok = p.read(sys.argv[1])
layers = [(l.providerType(), l.isValid(), l.source()) for l in p.mapLayers().values()]
print(json.dumps({"read": ok, "pdal": "pdal" in QgsProviderRegistry.instance().providerList(), "layers": layers}))
app.exitQgis()
"#;
    let Ok(out) = std::process::Command::new("/usr/bin/python3")
        .args(["-c", SCRIPT])
        .arg(qgs)
        .output()
    else {
        eprintln!(
            "no /usr/bin/python3: skipping the QGIS load of {}",
            qgs.display()
        );
        return;
    };
    let stdout = String::from_utf8_lossy(&out.stdout);
    let Some(line) = stdout.lines().rev().find(|l| l.starts_with('{')) else {
        eprintln!(
            "PyQGIS not installed: skipping the QGIS load of {} ({})",
            qgs.display(),
            String::from_utf8_lossy(&out.stderr)
                .lines()
                .last()
                .unwrap_or("")
        );
        return;
    };
    let v: serde_json::Value = serde_json::from_str(line).unwrap();
    assert_eq!(v["read"], true, "{v}");
    let has_pdal = v["pdal"] == true;
    let layers = v["layers"].as_array().unwrap();
    assert!(!layers.is_empty());
    for l in layers {
        let (provider, valid) = (l[0].as_str().unwrap(), l[1] == true);
        if provider != "pdal" || has_pdal {
            assert!(valid, "QGIS finds this layer invalid: {l}");
        }
    }
    eprintln!(
        "QGIS loaded {} layers of {}{}",
        layers.len(),
        qgs.display(),
        if has_pdal {
            ""
        } else {
            " (no PDAL provider: point clouds not checked)"
        }
    );
}

/// `pdal info --summary` agrees on the point count, when PDAL is installed (skipped with a
/// message otherwise).
fn pdal_count(laz: &Path, want: u64) {
    let Ok(out) = std::process::Command::new("pdal")
        .args(["info", "--summary"])
        .arg(laz)
        .output()
    else {
        eprintln!(
            "pdal not installed: skipping the `pdal info` check of {}",
            laz.display()
        );
        return;
    };
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["summary"]["num_points"].as_u64(), Some(want), "{v}");
}

#[test]
fn products_reopen_in_their_readers_and_the_project_moves_with_the_folder() {
    let d = tempfile::tempdir().unwrap();
    let cfg = one_session_config(d.path(), "out");
    let (code, err) = run_cli(&cfg, &[]);
    assert_eq!(code, Some(0), "{err}");
    let out = d.path().join("out");
    let s = out.join("sessions/pre");
    let mut lines_total = 0;
    for m in ["dr", "aided", "slam"] {
        let tif = s.join(format!("bathymetry_{m}.tif"));
        let (elev, _) = band(&tif, 1);
        let (unc, _) = band(&tif, 4);
        // BAG: GDAL's BAG driver, UTM 15N, elevation and uncertainty of the GeoTIFF, 1e6 nodata.
        let bag = s.join(format!("bathymetry_{m}.bag"));
        let ds = gdal::Dataset::open(&bag).unwrap();
        assert_eq!(ds.driver().short_name(), "BAG");
        assert!(
            ds.spatial_ref()
                .unwrap()
                .to_wkt()
                .unwrap()
                .contains("UTM zone 15N")
        );
        drop(ds);
        let (be, nd) = band(&bag, 1);
        let (bu, _) = band(&bag, 2);
        assert_eq!(nd, Some(1.0e6));
        assert_eq!(be.len(), elev.len());
        for i in 0..elev.len() {
            if elev[i].is_finite() {
                assert_eq!(be[i], elev[i], "{m}: elevation at {i}");
                assert_eq!(bu[i], unc[i], "{m}: uncertainty at {i}");
            } else {
                assert_eq!(be[i], 1.0e6, "{m}: a gap is BAG nodata");
            }
        }
        // Hillshade: same lattice, no data exactly where the grid has none.
        let (hs, hnd) = band(&s.join(format!("hillshade_{m}.tif")), 1);
        assert_eq!(hnd, Some(0.0));
        assert_eq!(hs.len(), elev.len());
        let gaps_kept = (0..elev.len())
            .filter(|&i| !elev[i].is_finite())
            .all(|i| hs[i] == 0.0);
        assert!(gaps_kept, "{m}: hillshade invents data in gaps");
        assert!(
            hs.iter().filter(|&&v| v > 0.0).count() * 10
                > elev.iter().filter(|v| v.is_finite()).count() * 9
        );
        // Contours: a GeoPackage with LineStrings inside the grid's extent.
        let ds = gdal::Dataset::open(s.join(format!("contours_{m}.gpkg"))).unwrap();
        let layer = ds.layer_by_name("contours").unwrap();
        let n = layer.feature_count() as usize;
        assert!(n > 10, "{m}: {n} contour lines");
        lines_total += n;
        // Soundings: the LAZ reopens in the `las` reader (LASzip), one point per sounding the
        // grid counted (band 3 `count` summed), in the grid's extent, with σ and beam.
        let (count, _) = band(&tif, 3);
        let gridded: f64 = count
            .iter()
            .filter(|c| c.is_finite())
            .map(|&c| f64::from(c))
            .sum();
        let laz = s.join(format!("soundings_{m}.laz"));
        let mut r = las::Reader::from_path(&laz).unwrap();
        let h = r.header().clone();
        assert_eq!(h.number_of_points() as f64, gridded, "{m}: LAS points");
        assert!(gridded > 1000.0, "{m}: {gridded} soundings");
        assert!(h.point_format().is_compressed);
        assert_eq!(h.point_format().extra_bytes, 6);
        assert!(String::from_utf8_lossy(h.get_wkt_crs_bytes().unwrap()).contains("UTM zone 15N"));
        assert_eq!(h.system_identifier(), format!("pre {m}"));
        let grid = gdal::Dataset::open(&tif).unwrap();
        let gt = grid.geo_transform().unwrap();
        let (cols, rows) = grid.raster_size();
        let b = h.bounds();
        let (x1, y0) = (gt[0] + gt[1] * cols as f64, gt[3] + gt[5] * rows as f64);
        assert!(
            b.min.x >= gt[0] - 0.001 && b.max.x <= x1 + 0.001,
            "{b:?} {gt:?}"
        );
        assert!(
            b.min.y >= y0 - 0.001 && b.max.y <= gt[3] + 0.001,
            "{b:?} {gt:?}"
        );
        let pts = r.read_points(1000).unwrap();
        let (elev_min, elev_max) = elev
            .iter()
            .filter(|v| v.is_finite())
            .fold((f32::MAX, f32::MIN), |(a, b), &v| (a.min(v), b.max(v)));
        for p in pts.points().map(|p| p.unwrap()) {
            let sigma = f32::from_le_bytes(p.extra_bytes[0..4].try_into().unwrap());
            assert!(sigma.is_finite() && sigma > 0.0, "{m}: sigma {sigma}");
            assert!(p.gps_time.unwrap() > 0.0);
            assert!(p.z > f64::from(elev_min) - 5.0 && p.z < f64::from(elev_max) + 5.0);
        }
        pdal_count(&laz, h.number_of_points());
    }
    // Trajectories: one line per method, in the site CRS near the grids.
    for m in ["dr", "aided", "slam"] {
        let ds = gdal::Dataset::open(s.join(format!("trajectory_{m}.gpkg"))).unwrap();
        let mut layer = ds.layer_by_name("trajectory").unwrap();
        assert_eq!(layer.feature_count(), 1);
        let f = layer.features().next().unwrap();
        assert_eq!(f.field_as_string(1).unwrap().as_deref(), Some(m));
        let env = f.geometry().unwrap().envelope();
        let grid = gdal::Dataset::open(s.join(format!("bathymetry_{m}.tif"))).unwrap();
        let gt = grid.geo_transform().unwrap();
        assert!(
            (env.MinX - gt[0]).abs() < 50.0 && (env.MaxY - gt[3]).abs() < 50.0,
            "{env:?} vs {gt:?}"
        );
    }
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["export"]["contour_lines"], lines_total);
    assert_eq!(summary["export"]["bag_files"], 3);
    assert_eq!(summary["export"]["trajectories"], 3);

    // Links: one feature per row of slam's links.csv, accepted ones as counted by slam.
    let (n, accepted) = link_features(&s.join("links_slam.gpkg"), "links");
    assert_eq!(n, csv_rows(&s.join("links.csv")));
    assert_eq!(
        accepted as u64,
        summary["sessions"]["pre"]["links_accepted"]
            .as_u64()
            .unwrap()
    );
    assert!(accepted > 5, "{accepted} accepted links");
    assert_eq!(summary["export"]["link_files"], 1);
    assert_eq!(summary["export"]["point_clouds"], 3);

    // The project: point clouds through PDAL, links and every other layer; only existing
    // files, relative paths; still true after moving the folder.
    let layers = map_layers(&out.join("site.qgs"));
    for m in ["dr", "aided", "slam"] {
        let laz = format!("./sessions/pre/soundings_{m}.laz");
        assert!(
            layers
                .iter()
                .any(|l| l.0 == "point-cloud" && l.1 == "pdal" && l.2 == laz),
            "{laz} not a point-cloud layer: {layers:?}"
        );
    }
    assert!(
        layers
            .iter()
            .any(|l| l.2 == "./sessions/pre/links_slam.gpkg|layername=links"),
        "{layers:?}"
    );
    project_moves_with_the_folder(d.path(), &out, 19);
}

/// Two sessions in one epoch: the epoch's point cloud holds both sessions' soundings (as many
/// as the epoch grid counted, each tagged with its session), the merge's links are exported,
/// and the project references them.
#[test]
fn epoch_point_clouds_and_merge_links_reach_the_project() {
    let d = tempfile::tempdir().unwrap();
    let (code, err) = run_cli(&one_epoch_config(d.path()), &[]);
    assert_eq!(code, Some(0), "{err}");
    let out = d.path().join("out");
    let e = out.join("epochs/both");
    let mut methods = 0;
    for m in ["dr", "aided", "slam", "merged"] {
        let tif = e.join(format!("bathymetry_{m}.tif"));
        if !tif.is_file() {
            continue;
        }
        methods += 1;
        let laz = e.join(format!("soundings_{m}.laz"));
        let mut r = las::Reader::from_path(&laz).unwrap();
        let h = r.header().clone();
        let n = h.number_of_points();
        assert_eq!(n as f64, counted(&tif), "{m}: epoch LAS points");
        let pre = counted(&out.join(format!("sessions/pre/bathymetry_{m}.tif")));
        assert!(n as f64 > pre, "{m}: {n} points, pre alone has {pre}");
        assert_eq!(h.system_identifier(), format!("epoch both {m}"));
        assert_eq!(h.file_source_id(), 0);
        let mut ids = std::collections::BTreeSet::new();
        for p in r.read_all().unwrap().points() {
            ids.insert(p.unwrap().point_source_id);
        }
        assert_eq!(ids.into_iter().collect::<Vec<_>>(), vec![1, 2], "{m}");
        pdal_count(&laz, n);
    }
    assert_eq!(methods, 4, "every method has an epoch surface");
    // The merge's links: one feature per row of its CSVs.
    let (n, _) = link_features(&out.join("merge/links.gpkg"), "links");
    assert_eq!(n, csv_rows(&out.join("merge/links.csv")));
    assert!(n >= 1);
    let sub = out.join("merge/submap_links.csv");
    if sub.is_file() {
        let (n, accepted) = link_features(&out.join("merge/submap_links.gpkg"), "submap_links");
        assert_eq!(n, csv_rows(&sub));
        println!("merge submap links: {accepted} of {n} accepted");
    }
    let layers = map_layers(&out.join("site.qgs"));
    for want in [
        "./epochs/both/soundings_merged.laz",
        "./merge/links.gpkg|layername=links",
        "./sessions/post/links_slam.gpkg|layername=links",
    ] {
        assert!(layers.iter().any(|l| l.2 == want), "{want}: {layers:?}");
    }
    project_moves_with_the_folder(d.path(), &out, 40);
}
