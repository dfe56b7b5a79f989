//! The matchability map: one window of a submap's footprint centred on every cell of a
//! regular lattice of `step_m` (aligned to multiples of the step), scored in parallel.
//! Every window is computed on its own from the raster alone, so the map is the same, bit
//! for bit, for any number of threads.

use crate::MatchabilityError;
use crate::metrics::{Model, WindowMetrics, evaluate_window};
use crate::window::{DepthRaster, WindowLattice, raster_span, window_from_raster};
use rayon::prelude::*;
use seachange_core::grid::GridSpec;
use seachange_core::summed_area::SummedArea;

/// The windows of a map.
#[derive(Debug, Clone, PartialEq)]
pub struct MatchabilityMap {
    /// The map lattice (cell = `step_m`), in the raster's coordinates.
    pub spec: GridSpec,
    /// Registration cell the windows were scored at, m.
    pub cell_m: f64,
    /// One entry per map cell, row-major, row 0 south; `None` below `min_coverage`.
    pub windows: Vec<Option<WindowMetrics>>,
}

/// The map lattice over a raster: cells of `step_m` aligned to multiples of it, covering the
/// raster's extent.
pub fn map_lattice(raster: &GridSpec, step_m: f64) -> GridSpec {
    let (n1, e1) = (
        raster.north0_m + raster.rows as f64 * raster.cell_m,
        raster.east0_m + raster.cols as f64 * raster.cell_m,
    );
    let inset = 0.5 * raster.cell_m.min(step_m);
    GridSpec::covering(
        raster.north0_m,
        raster.east0_m,
        n1 - inset,
        e1 - inset,
        step_m,
    )
}

/// Whether a window can reach `min_coverage`: each observed raster cell fills at most one
/// window cell, so fewer observed raster cells than `min_coverage × cells` cannot.
fn may_cover(
    valid: &SummedArea,
    raster: &GridSpec,
    lattice: &WindowLattice,
    min_coverage: f64,
) -> bool {
    let (rows, cols) = raster_span(raster, lattice);
    valid.sum(rows.start, cols.start, rows.end, cols.end) >= min_coverage * lattice.len() as f64
}

/// Score every window of the map over `raster` (depths, m) with `model`.
pub fn matchability_map(
    raster: &DepthRaster<'_>,
    model: &Model,
) -> Result<MatchabilityMap, MatchabilityError> {
    let p = &model.params;
    let rs = raster.spec;
    if raster.depth_m.len() != rs.len() || rs.is_empty() {
        return Err(MatchabilityError::Input(format!(
            "the depth raster has {} values for {} × {} cells",
            raster.depth_m.len(),
            rs.rows,
            rs.cols
        )));
    }
    let spec = map_lattice(&rs, p.step_m);
    if spec.len() > p.max_windows {
        return Err(MatchabilityError::Params(format!(
            "{} × {} = {} windows exceed max_windows = {} (use a larger step_m)",
            spec.rows,
            spec.cols,
            spec.len(),
            p.max_windows
        )));
    }
    let cell_m = p.cell_m.max(rs.cell_m);
    let valid = SummedArea::new(rs.rows, rs.cols, |i| {
        if raster.depth_m[i].is_finite() {
            1.0
        } else {
            0.0
        }
    });
    let windows = (0..spec.len())
        .into_par_iter()
        .map(|k| {
            let (n, e) = spec.center(k / spec.cols, k % spec.cols);
            let lattice = WindowLattice::new(n, e, p.window_m, cell_m);
            if !may_cover(&valid, &rs, &lattice, p.min_coverage) {
                return None;
            }
            evaluate_window(window_from_raster(raster, &lattice), model)
        })
        .collect();
    Ok(MatchabilityMap {
        spec,
        cell_m,
        windows,
    })
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::params::MatchabilityParams;
    use crate::synthetic::{Terrain, TerrainKind};

    pub(crate) fn map_with_threads(threads: usize, kind: TerrainKind) -> MatchabilityMap {
        let (spec, depth) = Terrain::new(kind, 5).raster([3_044_000.0, 452_000.0], 10.0, 10);
        let raster = DepthRaster {
            spec,
            depth_m: &depth,
        };
        let model = Model::new(&MatchabilityParams::default(), 0.006);
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| matchability_map(&raster, &model).unwrap())
    }

    #[test]
    fn the_map_is_the_same_for_any_thread_count() {
        let one = map_with_threads(1, TerrainKind::Wreck);
        let three = map_with_threads(3, TerrainKind::Wreck);
        assert_eq!(one.spec, three.spec);
        assert!(one.scored() > 20, "{}", one.scored());
        let (a, b) = (one.bands(), three.bands());
        for (x, y) in a.iter().zip(&b) {
            assert!(x.iter().zip(y).all(|(p, q)| p.to_bits() == q.to_bits()));
        }
        // Windows reaching into the empty strip or off the raster are left out.
        assert!(one.windows.iter().any(Option::is_none));
    }

    #[test]
    fn the_lattice_covers_the_raster_on_multiples_of_the_step() {
        let r = GridSpec {
            north0_m: 10.02,
            east0_m: -3.0,
            cell_m: 0.05,
            rows: 200,
            cols: 100,
        };
        let m = map_lattice(&r, 1.0);
        assert_eq!((m.north0_m, m.east0_m, m.rows, m.cols), (10.0, -3.0, 10, 5));
    }

    #[test]
    fn bad_rasters_and_too_many_windows_are_errors() {
        let model = Model::new(&MatchabilityParams::default(), 0.01);
        let spec = GridSpec::at_origin(10, 10, 0.05);
        let short = [0.0f32; 5];
        let r = DepthRaster {
            spec,
            depth_m: &short,
        };
        assert!(matches!(
            matchability_map(&r, &model),
            Err(MatchabilityError::Input(_))
        ));
        let big = GridSpec::at_origin(4000, 4000, 0.05);
        let depth = vec![f32::NAN; big.len()];
        let few = Model::new(
            &MatchabilityParams {
                max_windows: 10,
                ..MatchabilityParams::default()
            },
            0.01,
        );
        let r = DepthRaster {
            spec: big,
            depth_m: &depth,
        };
        let e = matchability_map(&r, &few).unwrap_err().to_string();
        assert!(e.contains("max_windows = 10"), "{e}");
    }
}
