//! Register two sessions of a finished run and print the global search and the pair link:
//! `merge_debug OUT_DIR SESSION_A SESSION_B [LEVELS [CELL_M [RADIUS_M]]]` (env `LVL`: level of
//! the printed global search).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::print_stdout)]
use seachange_core::navtable::NavTable;
use seachange_merge::MergeParams;
use seachange_merge::pair::register_pair;
use seachange_merge::session_map::{session_map, session_points, site_centre};
use std::path::PathBuf;

fn artifact(out: &str, stage: &str, s: &str) -> PathBuf {
    let d = PathBuf::from(out)
        .join(".cache/artifacts")
        .join(stage)
        .join(s);
    std::fs::read_dir(&d)
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path()
}

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let mut p = MergeParams::default();
    if let Some(v) = a.get(4) {
        p.levels = v.parse().unwrap();
    }
    if let Some(v) = a.get(5) {
        p.cell_m = v.parse().unwrap();
    }
    if let Some(v) = a.get(6) {
        p.search_radius_m = v.parse().unwrap();
    }
    let mut maps = Vec::new();
    let mut centre = None;
    for s in &a[2..4] {
        let nav =
            NavTable::read_csv(&artifact(&a[1], "slam", s).join("navigation_slam.csv")).unwrap();
        let c = *centre.get_or_insert_with(|| site_centre(&nav).unwrap());
        let b = seachange_survey::artifact::read_ingested(&artifact(&a[1], "ingest", s)).unwrap();
        let pts = session_points(&b, &nav, c).unwrap();
        let m = session_map(s, pts, p.cell_m, p.levels).unwrap();
        println!(
            "{s}: extent {:?} cells {}",
            m.finest().extent(),
            m.finest().valid_cells()
        );
        maps.push(m);
    }
    let top: usize = std::env::var("LVL")
        .map(|v| v.parse().unwrap())
        .unwrap_or(p.levels - 1);
    let g = seachange_merge::global_search::global_offset(
        &maps[0].surface.levels[top],
        &maps[1].surface.levels[top],
        p.search_radius_m,
        20,
    );
    println!("global {g:?}");
    let l = register_pair(&maps, 0, 1, &p);
    println!(
        "{:?} {:?} {} rounds {} masked {} sigma {}",
        l.registration.a_from_b,
        l.registration.reason,
        l.registration.overlap_cells,
        l.rounds,
        l.masked_cells(),
        l.residual_sigma_m
    );
}
