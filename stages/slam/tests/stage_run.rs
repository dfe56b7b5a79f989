#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
//! The slam stage end to end on a simulated session (heavy: `--ignored`).

use seachange_core::config::{ConfigDoc, SiteConfig};
use seachange_core::navtable::NavTable;
use seachange_core::stage::{NodeId, Stage, StageContext};
use seachange_sim::{Scenario, simulate_session};
use seachange_slam::SlamStage;
use std::path::{Path, PathBuf};

#[test]
#[ignore = "heavy: simulates the demo pre-large session"]
fn stage_writes_outputs_and_summary() {
    let tmp = tempfile::tempdir().unwrap();
    let scenario = Scenario::builtin("demo").unwrap();
    let (bundle, _truth) = simulate_session(&scenario, "pre-large", 1).unwrap();
    let ingest = tmp.path().join("ingest");
    std::fs::create_dir_all(&ingest).unwrap();
    seachange_survey::artifact::write_ingested(&bundle, &ingest, Path::new("bundle")).unwrap();
    let nav = tmp.path().join("navigation");
    std::fs::create_dir_all(&nav).unwrap();
    let text = r#"
[site]
name = "demo"
origin_lat_deg = 27.52
origin_lon_deg = -93.47
crs = "EPSG:32615"

[[sessions]]
name = "pre-large"
epoch = "pre"
simulate = { scenario = "demo", session = "pre-large", seed = 1 }

[output]
dir = "out"
"#;
    let doc = ConfigDoc::from_text(&tmp.path().join("c.toml"), text);
    let site = SiteConfig::from_doc(&doc).unwrap();
    let st = SlamStage;
    let inst = st.instances(&site).unwrap();
    assert_eq!(inst.len(), 1);
    assert_eq!(
        inst[0].inputs,
        vec![
            NodeId::new("ingest", "pre-large"),
            NodeId::new("navigation", "pre-large")
        ]
    );
    let params = st.resolve_params(&doc).unwrap();
    let inputs: Vec<(NodeId, PathBuf)> = vec![
        (NodeId::new("ingest", "pre-large"), ingest),
        (NodeId::new("navigation", "pre-large"), nav),
    ];
    let out = tmp.path().join("artifact");
    std::fs::create_dir_all(&out).unwrap();
    let progress = |_: u64, _: u64| {};
    let mut ctx = StageContext::new(
        &site,
        "pre-large",
        Some(&site.sessions[0]),
        &params,
        &inputs,
        &[],
        &out,
        &progress,
    );
    st.run(&mut ctx).unwrap();
    let rec = ctx.into_record();
    for f in [
        "navigation_slam.csv",
        "submaps.csv",
        "links.csv",
        "beacons.csv",
    ] {
        assert!(out.join(f).is_file(), "{f}");
        assert!(
            rec.publish
                .iter()
                .any(|p| p.from == f && p.to == format!("sessions/pre-large/{f}"))
        );
    }
    let nav = NavTable::read_csv(&out.join("navigation_slam.csv")).unwrap();
    assert_eq!(nav.len(), bundle.pings.len());
    for k in [
        "pings",
        "soundings",
        "submaps",
        "links_accepted",
        "links_rejected",
    ] {
        assert!(rec.summary.contains_key(k), "{k}");
    }
    let links = std::fs::read_to_string(out.join("links.csv")).unwrap();
    assert!(links.starts_with(seachange_core::layout::slam_links::HEADER));
    println!("summary {:?}", rec.summary);
}
