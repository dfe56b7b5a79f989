use super::*;
use gdal::vector::LayerAccess;

const SUBMAPS: &str = "id,first_ping_time,last_ping_time,first_ping,pings,soundings,end_reason,registrable,north_before_m,east_before_m,down_before_m,roll_before_deg,pitch_before_deg,heading_before_deg,north_after_m,east_after_m,down_after_m,roll_after_deg,pitch_after_deg,heading_after_deg\n\
0,100,110,0,10,100,length,1,0,0,30,0,0,0,0.5,0.25,30,0,0,0\n\
1,110,120,10,10,100,length,1,10,0,30,0,0,0,10.5,0.25,30,0,0,0\n\
2,120,130,20,10,100,length,1,20,0,30,0,0,0,20.5,3.25,30,0,0,0\n";

const LINKS: &str = "a,b,accepted,reason,round,x_m,y_m,z_m,yaw_deg,sigma_x_m,sigma_y_m,sigma_z_m,sigma_yaw_deg,rank,residual_rms_m,overlap_fraction,overlap_cells,candidate_overlap,distinctiveness,mahalanobis2,solver_weight\n\
0,1,1,ok,0,10,0,0,0,0.01,0.02,0.003,0,3,0.004,0.6,500,0.7,2,1,1\n\
1,2,0,low_overlap,1,10,3,0,0,inf,0.05,0.01,0,2,0.02,0.1,50,0.2,1,9,0\n\
0,7,0,no_surface,0,0,0,0,0,nan,nan,nan,nan,0,nan,0,0,0,0,nan,0\n";

fn write(dir: &Path, name: &str, text: &str) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn slam_links_join_solved_origins_and_reopen_with_status_and_null_sigma() {
    let d = tempfile::tempdir().unwrap();
    let origins = read_origins(&write(d.path(), "submaps.csv", SUBMAPS)).unwrap();
    assert_eq!(origins.len(), 3);
    assert_eq!(origins[&2].after, (20.5, 3.25));
    let (links, skipped) =
        slam_links("pre", &write(d.path(), "links.csv", LINKS), &origins).unwrap();
    assert_eq!((links.len(), skipped), (2, 1), "submap 7 does not exist");
    assert_eq!(links[0].ends, [(0.5, 0.25), (10.5, 0.25)]);
    assert_eq!(links[1].values[3], Value::Text("rejected".into()));
    let local = LocalFrame::new(27.52, -93.47);
    let path = d.path().join("links_slam.gpkg");
    write_links(&path, "links", SLAM_FIELDS, &links, &local, "EPSG:32615").unwrap();
    let ds = gdal::Dataset::open(&path).unwrap();
    let mut layer = ds.layer_by_name("links").unwrap();
    assert_eq!(layer.feature_count(), 2);
    let srs = layer.spatial_ref().unwrap().to_wkt().unwrap();
    assert!(srs.contains("UTM zone 15N"), "{srs}");
    let feats: Vec<gdal::vector::Feature> = layer.features().collect();
    let status: Vec<String> = feats
        .iter()
        .map(|f| f.field_as_string(3).unwrap().unwrap())
        .collect();
    assert_eq!(status, ["accepted", "rejected"]);
    // 10 m due north between the origins is 10 m in UTM (scale, convergence < 0.1 %).
    let g = feats[0].geometry().unwrap();
    let ((x0, y0, _), (x1, y1, _)) = (g.get_point(0), g.get_point(1));
    assert!(((x1 - x0).hypot(y1 - y0) - 10.0).abs() < 0.01);
    assert!((y1 - y0) > 9.99);
    // σ of `inf` (unconstrained) is null, a finite one is kept.
    let sn = feats[1].field_as_double(6).unwrap();
    let se = feats[1].field_as_double(7).unwrap();
    assert_eq!((sn, se), (None, Some(0.05)));
    assert_eq!(feats[0].field_as_integer64(2).unwrap(), Some(1));
}

#[test]
fn merge_links_sit_at_merged_origins_and_centres() {
    let d = tempfile::tempdir().unwrap();
    let origins = read_origins(&write(d.path(), "submaps.csv", SUBMAPS)).unwrap();
    // The merged navigation of session b is 2 m east of where its submaps' first pings are.
    let mut nav = NavTable::default();
    for k in 0..=40 {
        let t = 100.0 + k as f64;
        nav.push(t, [(t - 100.0), 2.0, 30.0], [0.0; 3], [0.1; 3]);
    }
    let placed_b = merged_origins(&origins, &nav);
    assert_eq!(placed_b[&1], (10.0, 2.0));
    let placed: BTreeMap<String, BTreeMap<i64, (f64, f64)>> = [
        (
            "a".to_string(),
            origins.iter().map(|(k, o)| (*k, o.after)).collect(),
        ),
        ("b".to_string(), placed_b),
    ]
    .into_iter()
    .collect();
    let csv = write(
        d.path(),
        "submap_links.csv",
        "session_a,submap_a,session_b,submap_b,status,north_m,east_m,info_nn,info_ne,info_ee,residual_north_m,residual_east_m,chi2\n\
         a,0,b,1,accepted,0,0,10000,0,2500,0.001,0.002,0.5\n\
         a,2,b,9,rejected_gate,0,0,1,0,1,0,0,30\n",
    );
    let (links, skipped) = submap_links(&csv, &placed).unwrap();
    assert_eq!((links.len(), skipped), (1, 1));
    assert_eq!(links[0].ends, [(0.5, 0.25), (10.0, 2.0)]);
    assert_eq!(links[0].values[5], Value::Real(0.01));
    assert_eq!(links[0].values[6], Value::Real(0.02));
    let (sn, se) = sigma_of_information(4.0, 1.0, 1.0);
    // inverse of [4 1; 1 1] = [1 -1; -1 4] / 3.
    assert!(
        (sn - (1.0f64 / 3.0).sqrt()).abs() < 1e-12 && (se - (4.0f64 / 3.0).sqrt()).abs() < 1e-12
    );
    assert!(sigma_of_information(1.0, 1.0, 1.0).0.is_nan());
    let centres: BTreeMap<String, (f64, f64)> = placed
        .iter()
        .filter_map(|(s, p)| Some((s.clone(), centre(p)?)))
        .collect();
    assert_eq!(centres["a"], (10.5, 1.25));
    let csv = write(
        d.path(),
        "links.csv",
        "session_a,session_b,status,reason,rounds,mask_stable,north_m,east_m,down_m,yaw_deg,sigma_north_m,sigma_east_m,sigma_down_m,sigma_yaw_deg,overlap_cells,compared_cells,masked_cells,masked_area_m2,residual_rms_m,residual_sigma_m,distinctiveness,chi2,user_masked_cells\n\
         a,b,accepted,ok,2,true,0.1,0.2,0.01,0,0.003,0.004,0.001,0,900,800,10,0.1,0.01,0.01,3,1.5,0\n",
    );
    let (links, _) = merge_links(&csv, &centres).unwrap();
    assert_eq!(links.len(), 1);
    assert_eq!(links[0].ends, [centres["a"], centres["b"]]);
    assert_eq!(links[0].values[2], Value::Text("accepted".into()));
    assert_eq!(links[0].values[8], Value::Real(1.5));
    let local = LocalFrame::new(27.52, -93.47);
    let path = d.path().join("links.gpkg");
    write_links(&path, "links", MERGE_FIELDS, &links, &local, "EPSG:32615").unwrap();
    let ds = gdal::Dataset::open(&path).unwrap();
    assert_eq!(ds.layer_by_name("links").unwrap().feature_count(), 1);
}

#[test]
fn a_malformed_id_is_a_typed_error_naming_the_file() {
    let d = tempfile::tempdir().unwrap();
    let p = write(
        d.path(),
        "submaps.csv",
        "id,first_ping_time,north_after_m,east_after_m\nx,1,2,3\n",
    );
    let e = read_origins(&p).unwrap_err().to_string();
    assert!(e.contains("submaps.csv") && e.contains("`x`"), "{e}");
}
