#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
mod common;

use seachange_core::stage::{Stage, StageContext};
use seachange_report::{
    MethodAccuracy, NAVIGATION_ACCURACY_FILE, NavigationAccuracy, ReportStage, SessionAccuracy,
};

fn run(root: &std::path::Path, art: &std::path::Path) -> seachange_core::stage::StageRecord {
    run_with(root, art, &[])
}

fn run_with(
    root: &std::path::Path,
    art: &std::path::Path,
    files: &[std::path::PathBuf],
) -> seachange_core::stage::StageRecord {
    let site = common::site(root);
    let inputs = common::fixture(&root.join("up"));
    let st = ReportStage;
    let params = st.default_params();
    std::fs::create_dir_all(art).unwrap();
    let progress = |_: u64, _: u64| {};
    let mut ctx = StageContext::new(&site, "site", None, &params, &inputs, files, art, &progress);
    st.run(&mut ctx).unwrap();
    ctx.into_record()
}

#[test]
fn report_from_fake_upstream_artifacts() {
    let d = tempfile::tempdir().unwrap();
    let art = d.path().join("art1");
    let rec = run(d.path(), &art);
    let html = std::fs::read_to_string(art.join("report.html")).unwrap();

    // Published files exist, report first.
    assert!(
        rec.publish
            .iter()
            .any(|p| p.from == "report.html" && p.to == "report.html")
    );
    for p in &rec.publish {
        assert!(art.join(&p.from).is_file(), "{} missing", p.from);
        assert_eq!(p.from, p.to);
    }
    // Every image exists; figures of the complete session are all there.
    let srcs = common::img_srcs(&html);
    assert!(srcs.len() >= 10, "{srcs:?}");
    for s in &srcs {
        assert!(!s.starts_with('/') && !s.contains(':'), "{s}");
        assert!(art.join(s).is_file(), "{s} missing");
    }
    for m in ["dr", "aided", "slam"] {
        assert!(
            srcs.contains(&format!("figures/pre_bathymetry_{m}.png")),
            "{m}"
        );
        assert!(
            srcs.contains(&format!("figures/pre_consistency_{m}.png")),
            "{m}"
        );
    }
    for f in [
        "trajectory",
        "factor_graph",
        "sigma",
        "corrections",
        "consistency_hist",
    ] {
        assert!(srcs.contains(&format!("figures/pre_{f}.png")), "{f}");
        assert!(
            art.join(format!("figures/pre_{f}.svg")).is_file(),
            "{f} svg"
        );
    }
    // Offline and relocatable.
    assert!(!html.contains("http://") && !html.contains("https://"));
    assert!(!html.contains(&*d.path().to_string_lossy()));
    assert!(!html.contains("<script"), "unescaped warning text");
    assert!(html.contains("&lt;script&gt;alert(1)"));
    assert!(html.contains("Test &lt;site&gt;"));
    // Tables.
    for h in [
        "Sessions",
        "Soundings and grids",
        "Consistency statistics",
        "Registration links",
        "Submaps",
        "Provenance",
        "rows_out_of_order",
    ] {
        assert!(html.contains(h), "{h}");
    }
    // Soundings: 4 per cell over 80 × 60 − 50 cells.
    assert!(
        html.contains(&format!("<td class=\"n\">{}</td>", 4 * (80 * 60 - 50))),
        "soundings"
    );
    // Session "post" lacks slam and grid: said so, and warned.
    assert!(html.contains("not available"));
    assert!(
        rec.warnings
            .iter()
            .any(|w| w.code == "report_input_missing" && w.message.contains("post"))
    );
    assert!(
        !rec.warnings
            .iter()
            .any(|w| w.code == "report_figure_failed"),
        "{:?}",
        rec.warnings
    );
    // Submap shifts after − before (north 5.878 − 5.978) and relative times.
    assert!(
        html.contains("Δnorth after − before (m)") && html.contains(">-0.1<"),
        "shift"
    );
    assert!(
        html.contains("first (s from first ping)") && html.contains(">24.5<"),
        "times"
    );
    // Corrections read from the navigation stage's depth_corrections.csv.
    assert!(srcs.contains(&"figures/pre_corrections.png".to_string()));
    assert!(
        !rec.warnings
            .iter()
            .any(|w| w.message.contains("`pre`: corrections")),
        "{:?}",
        rec.warnings
    );

    // Deterministic.
    let art2 = d.path().join("art2");
    run(d.path(), &art2);
    assert_eq!(
        html,
        std::fs::read_to_string(art2.join("report.html")).unwrap()
    );
    for f in [
        "figures/pre_bathymetry_slam.png",
        "figures/pre_sigma.png",
        "figures/pre_sigma.svg",
    ] {
        assert_eq!(
            std::fs::read(art.join(f)).unwrap(),
            std::fs::read(art2.join(f)).unwrap(),
            "{f}"
        );
    }
}

#[test]
fn instances_and_params() {
    let d = tempfile::tempdir().unwrap();
    let site = common::site(d.path());
    let st = ReportStage;
    let inst = st.instances(&site).unwrap();
    assert_eq!(inst.len(), 1);
    assert_eq!(inst[0].scope, "site");
    assert_eq!(inst[0].inputs.len(), 8);
    let params = st.default_params();
    let mut keys: Vec<&str> = params
        .as_object()
        .unwrap()
        .keys()
        .map(String::as_str)
        .collect();
    let mut docs: Vec<&str> = st.param_docs().iter().map(|p| p.key).collect();
    keys.sort();
    docs.sort();
    assert_eq!(keys, docs);
    let doc = seachange_core::config::ConfigDoc::from_text(
        &d.path().join("c.toml"),
        "[report]\nbathymetry_colormap = \"jet\"\n",
    );
    let e = st.resolve_params(&doc).unwrap_err().to_string();
    assert!(e.contains("viridis"), "{e}");
}

fn accuracy(method: &str, navigation_key: String, rms: f64) -> MethodAccuracy {
    MethodAccuracy {
        method: method.into(),
        navigation_key,
        horizontal_rms_m: rms,
        horizontal_rms_offset_removed_m: 0.0771,
        depth_rms_bias_removed_m: 0.00612,
        heading_rms_deg: 0.168,
        horizontal_nees_mean: 1.02,
    }
}

/// The truth comparison comes from `seachange evaluate`'s file, as a keyed input file when
/// present; rows evaluated on another artifact than the report's input are not shown.
#[test]
fn truth_section_from_the_evaluation_file() {
    let d = tempfile::tempdir().unwrap();
    let site = common::site(d.path());
    let file = site.output_dir.join(NAVIGATION_ACCURACY_FILE);
    assert!(
        ReportStage.instances(&site).unwrap()[0]
            .input_files
            .is_empty()
    );

    // The fixture's navigation[pre] manifest key.
    let nav_key = format!("{:0>64}", "navigationpreabcdef".len());
    let acc = NavigationAccuracy {
        sessions: vec![
            SessionAccuracy {
                session: "pre".into(),
                skipped: None,
                methods: vec![
                    accuracy("dr", nav_key.clone(), 0.8264),
                    accuracy("aided", "an earlier artifact".into(), 0.348),
                ],
            },
            SessionAccuracy {
                session: "post".into(),
                skipped: Some("the bundle has no truth/ folder (not simulated)".into()),
                methods: Vec::new(),
            },
        ],
    };
    std::fs::create_dir_all(&site.output_dir).unwrap();
    std::fs::write(&file, serde_json::to_vec(&acc).unwrap()).unwrap();
    assert_eq!(
        ReportStage.instances(&site).unwrap()[0].input_files,
        vec![file.clone()]
    );

    let art = d.path().join("art");
    run_with(d.path(), &art, std::slice::from_ref(&file));
    let html = std::fs::read_to_string(art.join("report.html")).unwrap();
    assert!(html.contains("Accuracy against simulated truth"), "section");
    assert!(
        html.contains("<td>pre</td><td>dr</td><td class=\"n\">0.826</td><td class=\"n\">0.077</td><td class=\"n\">0.0061</td><td class=\"n\">0.168</td><td class=\"n\">1.02</td>"),
        "dr row"
    );
    assert!(
        !html.contains("0.348"),
        "aided was evaluated on another artifact"
    );
    assert!(html.contains("No truth for: post."));
    assert!(html.contains("earlier run") && html.contains("pre (aided)"));

    // Without the file (and no simulated session) there is no section.
    let art = d.path().join("art-none");
    run(d.path(), &art);
    let html = std::fs::read_to_string(art.join("report.html")).unwrap();
    assert!(!html.contains("Accuracy against simulated truth"));
}
