//! The export stage on a real run: every product reopens in its reference reader with the right
//! content, and `site.qgs` references only files that exist, by relative path, so the output
//! folder can be moved.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;
use common::{one_session_config, run_cli};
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

    // The project: only existing files, relative paths; still true after moving the folder.
    let srcs = sources(&out.join("site.qgs"));
    assert!(srcs.len() >= 15, "{srcs:?}");
    for src in &srcs {
        assert!(src.starts_with("./"), "absolute path in the project: {src}");
        assert!(out.join(src).is_file(), "{src} does not exist");
    }
    let moved = d.path().join("moved-elsewhere");
    std::fs::rename(&out, &moved).unwrap();
    for src in sources(&moved.join("site.qgs")) {
        assert!(
            moved.join(&src).is_file(),
            "{src} lost after moving the folder"
        );
    }
}
