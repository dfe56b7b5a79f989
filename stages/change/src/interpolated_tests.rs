//! Through `method_run::process` on GeoTIFFs written to disk: two sides of a gently sloping,
//! unchanged seabed, each with stripes of empty cells that its `surface_<m>.tif` fills.
use super::*;
use crate::method_run::{Destination, Job, process};
use crate::output::method_json;
use crate::params::ChangeParams;
use seachange_core::grid::GridSpec;
use seachange_core::methods::MERGED;
use seachange_grid::{Band, ProjectedFrame, write_geotiff};

const WKT: &str = "PROJCS[\"WGS 84 / UTM zone 15N\",GEOGCS[\"WGS 84\",DATUM[\"WGS_1984\",SPHEROID[\"WGS 84\",6378137,298.257223563]],PRIMEM[\"Greenwich\",0],UNIT[\"degree\",0.0174532925199433]],PROJECTION[\"Transverse_Mercator\"],PARAMETER[\"latitude_of_origin\",0],PARAMETER[\"central_meridian\",-93],PARAMETER[\"scale_factor\",0.9996],PARAMETER[\"false_easting\",500000],PARAMETER[\"false_northing\",0],UNIT[\"metre\",1],AUTHORITY[\"EPSG\",\"32615\"]]";

const N: usize = 90;
/// σ of every filled cell: large, so the test sees it in σ_Δ.
const FILL_SIGMA: f32 = 0.4;

fn spec() -> GridSpec {
    GridSpec {
        north0_m: 3_044_000.0,
        east0_m: 452_000.0,
        cell_m: 0.1,
        rows: N,
        cols: N,
    }
}

/// A small deterministic wobble (±2 mm) so that stable ground is not exactly flat.
fn wobble(i: usize, seed: usize) -> f32 {
    let h = (i * 2_654_435_761 + seed * 40_503) % 1000;
    (h as f32 / 1000.0 - 0.5) * 0.004
}

/// One side: observed cells except where `gap(r, c)`; the surface fills the gaps except the
/// corner block, which stays empty on both.
fn write_side(dir: &Path, gap: impl Fn(usize, usize) -> bool, seed: usize) -> Vec<bool> {
    std::fs::create_dir_all(dir).unwrap();
    let n = N * N;
    let (mut z, mut std, mut count, mut unc) = (
        vec![f32::NAN; n],
        vec![f32::NAN; n],
        vec![f32::NAN; n],
        vec![f32::NAN; n],
    );
    let (mut sz, mut su, mut flag) = (vec![f32::NAN; n], vec![f32::NAN; n], vec![f32::NAN; n]);
    let mut filled = vec![false; n];
    for i in 0..n {
        let (r, c) = (i / N, i % N);
        let plane = -30.0 + 0.002 * r as f32 + 0.001 * c as f32 + wobble(i, seed);
        let hole = r < 6 && c < 6;
        if hole {
            continue;
        }
        if gap(r, c) {
            (sz[i], su[i], flag[i]) = (plane, FILL_SIGMA, 1.0);
            filled[i] = true;
        } else {
            (z[i], std[i], count[i], unc[i]) = (plane, 0.01, 6.0, 0.02);
            (sz[i], su[i], flag[i]) = (plane, 0.02, 0.0);
        }
    }
    let frame = ProjectedFrame::from_affine("EPSG:32615", WKT, [0.0, 0.0, 1.0, 0.0, 1.0, 0.0]);
    let band = |description, data| Band {
        description,
        unit: "m",
        data,
    };
    write_geotiff(
        &dir.join("bathymetry_merged.tif"),
        &spec(),
        &frame,
        &[
            band("elevation_m", &z),
            band("std_m", &std),
            band("count", &count),
            band("uncertainty_m", &unc),
        ],
    )
    .unwrap();
    let cons = vec![0.005f32; n];
    write_geotiff(
        &dir.join("consistency_merged.tif"),
        &spec(),
        &frame,
        &[band("consistency_m", &cons)],
    )
    .unwrap();
    write_geotiff(
        &dir.join("surface_merged.tif"),
        &spec(),
        &frame,
        &[
            band("elevation_m", &sz),
            band("uncertainty_m", &su),
            band("interpolated", &flag),
        ],
    )
    .unwrap();
    filled
}

fn run(root: &Path, use_interpolated: bool) -> crate::method_run::Done {
    let p = ChangeParams {
        use_interpolated,
        ..ChangeParams::default()
    };
    let job = Job {
        method: MERGED,
        grid_dirs: [root.join("from"), root.join("to")],
        merged_sigma: Some(([0.002, 0.002, 0.002], "merge_link")),
        guess_ned_m: None,
        tracks: None,
    };
    let out = root.join(format!("out-{use_interpolated}"));
    std::fs::create_dir_all(&out).unwrap();
    let dest = Destination {
        dir: &out,
        crs: "EPSG:32615",
        pair: "from__to",
    };
    process(&job, &p, &[], dest).unwrap()
}

#[test]
fn allowing_interpolated_cells_compares_more_and_counts_exactly_those() {
    let d = tempfile::tempdir().unwrap();
    let from = write_side(&d.path().join("from"), |_, c| c % 5 == 2, 1);
    let to = write_side(&d.path().join("to"), |r, _| r % 7 == 3, 2);
    let off = run(d.path(), false);
    let on = run(d.path(), true);
    let (a, b) = (&off.result, &on.result);
    // Off: observed cells only, nothing counted, nothing new published.
    assert_eq!(a.interpolated, None);
    assert_eq!(a.interpolated_cells(), 0);
    assert!(method_json(a).get("interpolated").is_none());
    assert!(off.headline.get("interpolated_cells").is_none());
    // On: the filled stripes are compared too.
    assert!(
        b.statistics.compared_cells > a.statistics.compared_cells + 1000,
        "{} vs {}",
        b.statistics.compared_cells,
        a.statistics.compared_cells
    );
    // The count is exactly the compared cells interpolated on either side (no shift: `to`'s
    // sample at a cell is that cell).
    let compared = |i: usize| b.change_m[i].is_finite() && b.multiscale.class[i].is_finite();
    let want = (0..N * N)
        .filter(|&i| compared(i) && (from[i] || to[i]))
        .count() as u64;
    let u = b.interpolated.unwrap();
    assert_eq!(u.cells, want);
    assert_eq!(
        u.from_cells,
        (0..N * N).filter(|&i| compared(i) && from[i]).count() as u64
    );
    assert_eq!(
        u.to_cells,
        (0..N * N).filter(|&i| compared(i) && to[i]).count() as u64
    );
    assert!(want > 2000, "{want}");
    // Published: budget JSON, headline.
    assert_eq!(method_json(b)["interpolated"]["cells"], want);
    assert_eq!(on.headline["interpolated_cells"], want);
    // A filled cell's σ_Δ (error model) is at least its fill σ.
    for i in (0..N * N).filter(|&i| compared(i) && from[i]) {
        assert!(
            b.sigma_model_m[i] >= FILL_SIGMA,
            "{i}: {}",
            b.sigma_model_m[i]
        );
    }
    // The empty corner stays empty: never compared, with or without the option.
    assert!(b.change_m[0].is_nan() && a.change_m[0].is_nan());
}

#[test]
fn a_missing_surface_is_a_missing_input() {
    let d = tempfile::tempdir().unwrap();
    write_side(&d.path().join("from"), |_, c| c % 5 == 2, 1);
    write_side(&d.path().join("to"), |r, _| r % 7 == 3, 2);
    std::fs::remove_file(d.path().join("to/surface_merged.tif")).unwrap();
    let p = ChangeParams {
        use_interpolated: true,
        ..ChangeParams::default()
    };
    let job = Job {
        method: MERGED,
        grid_dirs: [d.path().join("from"), d.path().join("to")],
        merged_sigma: Some(([0.002; 3], "merge_link")),
        guess_ned_m: None,
        tracks: None,
    };
    let dest = Destination {
        dir: d.path(),
        crs: "EPSG:32615",
        pair: "from__to",
    };
    let e = process(&job, &p, &[], dest).unwrap_err().to_string();
    assert!(e.contains("surface_merged.tif"), "{e}");
}
