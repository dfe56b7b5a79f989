//! Fake upstream artifact folders for the report stage tests.
#![allow(dead_code)]

use gdal::DriverManager;
use gdal::raster::Buffer;
use gdal::spatial_ref::SpatialRef;
use seachange_core::config::{ConfigDoc, SiteConfig};
use seachange_core::navtable::NavTable;
use seachange_core::stage::{Manifest, NodeId, StageRecord, Warning};
use std::path::{Path, PathBuf};

pub const CONFIG: &str = r#"
[site]
name = "Test <site>"
origin_lat_deg = 27.5
origin_lon_deg = -93.4
crs = "EPSG:32615"

[[sessions]]
name = "pre"
path = "b/pre"
epoch = "2024"

[[sessions]]
name = "post"
path = "b/post"
epoch = "2025"

[output]
dir = "out"
"#;

pub fn site(dir: &Path) -> SiteConfig {
    SiteConfig::from_doc(&ConfigDoc::from_text(&dir.join("site.toml"), CONFIG)).unwrap()
}

fn manifest(dir: &Path, stage: &str, scope: &str, warnings: Vec<Warning>) {
    let m = Manifest {
        stage: stage.into(),
        version: 3,
        scope: scope.into(),
        key: format!("{:0>64}", format!("{stage}{scope}abcdef").len()),
        wall_s: 1.25,
        cpu_s: Some(2.0),
        peak_rss_bytes: Some(64 << 20),
        files: Default::default(),
        record: StageRecord {
            warnings,
            ..Default::default()
        },
    };
    std::fs::write(
        dir.join("manifest.json"),
        serde_json::to_string_pretty(&m).unwrap(),
    )
    .unwrap();
}

fn nav(offset_m: f64, sigma_growth: f64) -> NavTable {
    let mut t = NavTable::default();
    for i in 0..200 {
        let time = 1.7e9 + i as f64 * 0.5;
        let a = i as f64 / 200.0 * std::f64::consts::TAU;
        t.push(
            time,
            [10.0 * a.sin() + offset_m * a, 6.0 * (2.0 * a).sin(), 20.0],
            [0.0, 0.0, a],
            [
                0.02 + sigma_growth * i as f64,
                0.02 + sigma_growth * i as f64,
                0.05,
            ],
        );
    }
    t
}

pub fn write_tif(path: &Path, bands: &[Vec<f32>], cols: usize, rows: usize) {
    let driver = DriverManager::get_driver_by_name("GTiff").unwrap();
    let mut ds = driver
        .create_with_band_type::<f32, _>(path, cols, rows, bands.len())
        .unwrap();
    ds.set_spatial_ref(&SpatialRef::from_epsg(32615).unwrap())
        .unwrap();
    ds.set_geo_transform(&[500_000.0, 0.25, 0.0, 3_040_020.0, 0.0, -0.25])
        .unwrap();
    for (i, b) in bands.iter().enumerate() {
        let mut band = ds.rasterband(i + 1).unwrap();
        band.set_no_data_value(Some(f64::NAN)).unwrap();
        let mut buf = Buffer::new((cols, rows), b.clone());
        band.write((0, 0), (cols, rows), &mut buf).unwrap();
    }
}

/// Builds upstream folders; returns the (node, folder) inputs.
pub fn fixture(root: &Path) -> Vec<(NodeId, PathBuf)> {
    let mut inputs = Vec::new();
    let mk = |stage: &str, scope: &str| {
        let d = root.join(format!("{stage}-{scope}"));
        std::fs::create_dir_all(&d).unwrap();
        d
    };
    // Session "pre": everything.
    let d = mk("ingest", "pre");
    manifest(
        &d,
        "ingest",
        "pre",
        vec![
            Warning::new(
                "rows_out_of_order",
                "3 rows <script>alert(1)</script> re-sorted",
            )
            .in_file("dvl.csv")
            .with_lines(3, vec![10, 11, 12]),
        ],
    );
    inputs.push((NodeId::new("ingest", "pre"), d));
    let d = mk("navigation", "pre");
    nav(0.5, 0.01)
        .write_csv(&d.join("navigation_dr.csv"))
        .unwrap();
    nav(0.05, 0.0)
        .write_csv(&d.join("navigation_aided.csv"))
        .unwrap();
    // The navigation stage's depth_corrections.csv format.
    let mut c =
        String::from("time,depth_m,sensor_depth_m,barometric_m,tide_m,density_m,lever_arm_m\n");
    for i in 0..50 {
        let t = 1.7e9 + i as f64 * 2.0;
        c.push_str(&format!(
            "{t},20,19.5,{},{},{},0.05\n",
            -0.01,
            0.3 * (i as f64 / 10.0).sin(),
            0.002 * i as f64
        ));
    }
    std::fs::write(d.join("depth_corrections.csv"), c).unwrap();
    manifest(&d, "navigation", "pre", vec![]);
    inputs.push((NodeId::new("navigation", "pre"), d));
    let d = mk("slam", "pre");
    nav(0.0, 0.0)
        .write_csv(&d.join("navigation_slam.csv"))
        .unwrap();
    let mut s = String::from(
        "id,first_ping_time,last_ping_time,north_before_m,east_before_m,north_after_m,east_after_m,soundings\n",
    );
    for k in 0..4 {
        let a = 1.7e9 + k as f64 * 25.0;
        let ang = (k as f64 * 50.0 + 20.0) / 200.0 * std::f64::consts::TAU;
        s.push_str(&format!(
            "{k},{a},{},{},{},{},{},{}\n",
            a + 24.5,
            10.0 * ang.sin() + 0.1,
            6.0 * (2.0 * ang).sin(),
            10.0 * ang.sin(),
            6.0 * (2.0 * ang).sin(),
            1000 + k
        ));
    }
    std::fs::write(d.join("submaps.csv"), s).unwrap();
    std::fs::write(
        d.join("links.csv"),
        "a,b,accepted,reason,dn_m,de_m,residual_rms_m,overlap_fraction,extra\n0,2,true,ok,0.01,0.02,0.012,0.6,x\n1,3,false,low_overlap,0.5,0.1,0.3,0.1,y\n",
    )
    .unwrap();
    manifest(&d, "slam", "pre", vec![]);
    inputs.push((NodeId::new("slam", "pre"), d));
    let d = mk("grid", "pre");
    let (cols, rows) = (80, 60);
    for (m, noise) in [("dr", 0.3f32), ("aided", 0.08), ("slam", 0.02)] {
        let mut elev = Vec::new();
        let mut std = Vec::new();
        let mut count = Vec::new();
        let mut cons = Vec::new();
        for r in 0..rows {
            for c in 0..cols {
                let (x, y) = (c as f32 * 0.25 - 10.0, r as f32 * 0.25 - 7.5);
                let z = -20.0 + 1.5 * (-(x * x + y * y) / 8.0).exp() + 0.05 * x;
                let hole = r < 5 && c < 10;
                elev.push(if hole {
                    f32::NAN
                } else {
                    z + noise * ((r * 7 + c * 3) % 5) as f32 / 5.0
                });
                std.push(if hole { f32::NAN } else { 0.01 });
                count.push(if hole { f32::NAN } else { 4.0 });
                cons.push(if hole {
                    f32::NAN
                } else {
                    noise * (1.0 + ((r + c) % 7) as f32 / 7.0)
                });
            }
        }
        write_tif(
            &d.join(format!("bathymetry_{m}.tif")),
            &[elev, std, count.clone(), count],
            cols,
            rows,
        );
        write_tif(&d.join(format!("consistency_{m}.tif")), &[cons], cols, rows);
    }
    manifest(&d, "grid", "pre", vec![]);
    inputs.push((NodeId::new("grid", "pre"), d));
    // Session "post": ingest and navigation only; slam/grid folders exist but are empty.
    let d = mk("ingest", "post");
    manifest(&d, "ingest", "post", vec![]);
    inputs.push((NodeId::new("ingest", "post"), d));
    let d = mk("navigation", "post");
    nav(0.2, 0.005)
        .write_csv(&d.join("navigation_dr.csv"))
        .unwrap();
    manifest(&d, "navigation", "post", vec![]);
    inputs.push((NodeId::new("navigation", "post"), d));
    for st in ["slam", "grid"] {
        let d = mk(st, "post");
        inputs.push((NodeId::new(st, "post"), d));
    }
    inputs
}

/// All `src="..."` values of `<img>` tags.
pub fn img_srcs(html: &str) -> Vec<String> {
    html.split("<img ")
        .skip(1)
        .filter_map(|s| {
            let s = s.split("src=\"").nth(1)?;
            Some(s.split('"').next()?.to_string())
        })
        .collect()
}
