#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
//! End to end through the stage interface: an ingest artifact, a DR navigation table whose
//! return leg is 5 cm deeper, submaps.csv splitting the two legs; no aided or SLAM navigation.

use gdal::Dataset;
use gdal::Metadata;
use seachange_core::config::{ConfigDoc, SiteConfig};
use seachange_core::navtable::NavTable;
use seachange_core::stage::{NodeId, Stage, StageContext};
use seachange_grid::stage::{GridStage, GridStageParams};
use seachange_survey::types::{Pings, SensorMount};

#[test]
fn grid_stage_end_to_end() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    let (ingest, navd, slam, art, bundle_dir) = (
        root.join("ingest"),
        root.join("nav"),
        root.join("slam"),
        root.join("art"),
        root.join("bundle"),
    );
    for d in [&ingest, &navd, &slam, &art, &bundle_dir] {
        std::fs::create_dir_all(d).unwrap();
    }
    // 200 pings at 10 Hz, 41 beams over ±50°, flat seabed 10 m below the vehicle.
    let mut bundle = seachange_survey::sample::small_bundle();
    bundle.meta.sensors.sonar = SensorMount::default();
    let t0 = 1_700_000_000.0;
    let mut pings = Pings::default();
    pings.ping_start.push(0);
    for k in 0..200 {
        pings.ping_time_s.push(t0 + k as f64 * 0.1);
        for b in 0..41 {
            let a = -50.0 + 2.5 * b as f64;
            pings.beam.push(b);
            pings.angle_deg.push(a as f32);
            pings.range_m.push((10.0 / a.to_radians().cos()) as f32);
        }
        pings.ping_start.push(pings.beam.len() as u32);
    }
    bundle.pings = pings;
    seachange_survey::artifact::write_ingested(&bundle, &ingest, &bundle_dir).unwrap();
    // North for 10 s at 0.2 m/s, then back south 5 cm deeper.
    let mut nav = NavTable::default();
    for k in 0..=210 {
        let t = t0 - 0.5 + k as f64 * 0.1;
        let s = (t - t0).clamp(0.0, 19.9);
        let (n, d, h) = if s < 10.0 {
            (0.2 * s, 90.0, 0.0)
        } else {
            (0.2 * (19.95 - s), 90.05, std::f64::consts::PI)
        };
        nav.push(t, [n, 1.0, d], [0.0, 0.0, h], [0.1, 0.1, 0.02]);
    }
    nav.write_csv(&navd.join("navigation_dr.csv")).unwrap();
    std::fs::write(
        slam.join("submaps.csv"),
        format!(
            "id,first_ping_time,last_ping_time,soundings\n0,{},{},4100\n1,{},{},4100\n",
            t0,
            t0 + 9.95,
            t0 + 10.0,
            t0 + 19.95
        ),
    )
    .unwrap();
    let cfg = root.join("site.toml");
    let text = format!(
        "[site]\nname = \"t\"\norigin_lat_deg = 27.52\norigin_lon_deg = -93.47\ncrs = \"EPSG:32615\"\n\n[[sessions]]\nname = \"s1\"\npath = \"{}\"\nepoch = \"pre\"\n\n[output]\ndir = \"out\"\n\n[grid]\ncell_m = 0.1\n",
        bundle_dir.display()
    );
    std::fs::write(&cfg, &text).unwrap();
    let doc = ConfigDoc::from_text(&cfg, &text);
    let site = SiteConfig::from_doc(&doc).unwrap();
    let stage = GridStage;
    let inst = stage.instances(&site).unwrap();
    assert_eq!(inst.len(), 1);
    assert_eq!(
        inst[0].inputs,
        vec![
            NodeId::new("ingest", "s1"),
            NodeId::new("navigation", "s1"),
            NodeId::new("slam", "s1")
        ]
    );
    let params = stage.resolve_params(&doc).unwrap();
    let p: GridStageParams = serde_json::from_value(params.clone()).unwrap();
    assert_eq!(p.cell_m, 0.1);
    assert_eq!(p.methods, vec!["dr", "aided", "slam", "merged"]);
    let inputs = vec![
        (NodeId::new("ingest", "s1"), ingest.clone()),
        (NodeId::new("navigation", "s1"), navd.clone()),
        (NodeId::new("slam", "s1"), slam.clone()),
    ];
    let progress = |_: u64, _: u64| {};
    let mut ctx = StageContext::new(
        &site,
        "s1",
        Some(&site.sessions[0]),
        &params,
        &inputs,
        &[],
        &art,
        &progress,
    );
    stage.run(&mut ctx).unwrap();
    let rec = ctx.into_record();
    // aided and slam navigation are missing: two warnings, two methods skipped.
    let missing = rec
        .warnings
        .iter()
        .filter(|w| w.code == "grid_method_missing")
        .count();
    assert_eq!(missing, 2, "{:?}", rec.warnings);
    assert!(art.join("bathymetry_dr.tif").exists());
    assert!(art.join("consistency_dr.tif").exists());
    assert!(!art.join("bathymetry_slam.tif").exists());
    assert_eq!(rec.publish.len(), 4);
    assert_eq!(rec.publish[0].to, "sessions/s1/bathymetry_dr.tif");
    assert_eq!(rec.publish[2].to, "sessions/s1/surface_dr.tif");
    assert_eq!(rec.publish[3].to, "sessions/s1/soundings_dr.laz");
    // The surface: observed cells as in the bathymetry, filled cells flagged, on the lattice.
    let bathy = seachange_grid::read_geotiff(&art.join("bathymetry_dr.tif")).unwrap();
    let surf = seachange_grid::read_geotiff(&art.join("surface_dr.tif")).unwrap();
    // The point cloud holds exactly the soundings the grid counted (band 3).
    let counted: f64 = bathy.bands[2]
        .iter()
        .filter(|c| c.is_finite())
        .map(|&c| f64::from(c))
        .sum();
    let laz = las::Reader::from_path(art.join("soundings_dr.laz")).unwrap();
    assert_eq!(laz.header().number_of_points() as f64, counted);
    assert!(counted > 0.0);
    assert_eq!(surf.spec, bathy.spec);
    assert_eq!(surf.bands.len(), 3);
    assert!(surf.descriptions[2].starts_with("interpolated"));
    let mut filled = 0;
    for i in 0..surf.spec.len() {
        let (z, u, flag) = (surf.bands[0][i], surf.bands[1][i], surf.bands[2][i]);
        if bathy.bands[0][i].is_finite() {
            assert_eq!((z, u, flag), (bathy.bands[0][i], bathy.bands[3][i], 0.0));
        } else if flag == 1.0 {
            assert!(z > -100.06 && z < -99.99 && u >= 0.02 - 1e-6, "{z} {u}");
            filled += 1;
        } else {
            assert!(z.is_nan() && u.is_nan() && flag.is_nan());
        }
    }
    let sf = &rec.summary["surface"]["dr"];
    assert_eq!(sf["filled_cells"].as_u64().unwrap(), filled);
    assert!(
        sf["roughness_rate_m_per_m"].as_f64().unwrap() >= 0.0,
        "{sf}"
    );
    let cons = &rec.summary["consistency_m"]["dr"];
    let median = cons["median"].as_f64().unwrap();
    // Two legs 5 cm apart vertically over a flat seabed: consistency = 5 cm.
    assert!((median - 0.05).abs() < 2e-3, "{cons}");
    assert!(
        rec.summary["grid_projection"]["affine_residual_m"]
            .as_f64()
            .unwrap()
            < 1e-3
    );
    // Elevation ≈ −100.025 (median of the two legs), uncertainty ≥ σ_down.
    let ds = Dataset::open(art.join("bathymetry_dr.tif")).unwrap();
    assert_eq!(ds.spatial_ref().unwrap().auth_code().unwrap(), 32615);
    let size = ds.raster_size();
    let elev = ds
        .rasterband(1)
        .unwrap()
        .read_as::<f32>((0, 0), size, size, None)
        .unwrap();
    let unc = ds
        .rasterband(4)
        .unwrap()
        .read_as::<f32>((0, 0), size, size, None)
        .unwrap();
    let fin: Vec<f32> = elev
        .data()
        .iter()
        .copied()
        .filter(|v| v.is_finite())
        .collect();
    assert!(fin.len() > 100);
    for v in &fin {
        assert!(*v > -100.06 && *v < -99.99, "{v}");
    }
    let uf: Vec<f32> = unc
        .data()
        .iter()
        .copied()
        .filter(|v| v.is_finite())
        .collect();
    assert!(uf.iter().all(|&u| u >= 0.02 - 1e-6), "{:?}", &uf[..5]);
    assert!(
        ds.rasterband(1)
            .unwrap()
            .description()
            .unwrap()
            .starts_with("elevation_m")
    );
}
