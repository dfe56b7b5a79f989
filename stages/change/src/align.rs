//! Rigid alignment of `to` onto `from` on stable ground, for the single-session methods
//! (dr, aided, slam): each method's change map then shows its navigation's *internal*
//! artifacts, not the bulk offset its absolute georeferencing leaves (the dissertation's rigid
//! alignment). The merge crate's pair registration does the work — global offset search,
//! robust coarse-to-fine registration, the iterative change mask — on the two grids' cell
//! centres with the yaw fixed, so a 3-D translation is estimated and changed ground does
//! not pull it.

use crate::surfaces::SessionGrid;
use seachange_merge::MergeParams;
use seachange_merge::pair::register_pair;
use seachange_merge::session_map::session_map;

/// Pyramid level of the global offset search (0.4 m cells): the grids' bulk offsets are metres,
/// and Gauss–Newton refines from there on the finer levels.
pub const SEARCH_LEVEL: usize = 2;

/// Most (offset × cell) evaluations of the global search at [`SEARCH_LEVEL`]; larger sites
/// search one level coarser (0.8 m, 16× fewer), where their extent still holds enough shape.
/// (Small sites need the 0.4 m level: at 0.8 m the tiny test site's aided map aligned on a
/// wrong minimum.)
pub const SEARCH_BUDGET: f64 = 3.0e7;

/// The search level for a map of `cells` cells of `cell_m` within `radius_m`.
pub fn search_level(cells: usize, cell_m: f64, radius_m: f64, base_cell_m: f64) -> usize {
    let c = base_cell_m * f64::from(1u32 << SEARCH_LEVEL);
    let at_level = cells as f64 * (cell_m / c).powi(2);
    let offsets = (2.0 * (radius_m / c).round() + 1.0).powi(2);
    if at_level * offsets > SEARCH_BUDGET {
        SEARCH_LEVEL + 1
    } else {
        SEARCH_LEVEL
    }
}

/// Change-mask rounds of the alignment (merge uses 4): the second round already keeps the
/// excavation out; later rounds moved the shift by well under its σ.
pub const MASK_ROUNDS: usize = 2;

/// The estimated shift of `to` onto `from`.
#[derive(Debug, Clone, PartialEq)]
pub struct Alignment {
    /// Shift (north, east, down) to add to `to`, m.
    pub shift_ned_m: [f64; 3],
    /// Its 1-σ (north, east, down), m.
    pub sigma_ned_m: [f64; 3],
    /// `accepted`, or why the registration was refused (the shift is then the best found).
    pub status: String,
    /// Robust σ of the height residual over unmasked overlap, m.
    pub residual_sigma_m: f64,
    /// Area kept out of the alignment as changed ground, m².
    pub masked_area_m2: f64,
}

impl Alignment {
    /// No shift, with a relative σ known from elsewhere (the merge).
    pub fn identity(sigma_ned_m: [f64; 3], status: &str) -> Self {
        Alignment {
            shift_ned_m: [0.0; 3],
            sigma_ned_m,
            status: status.to_string(),
            residual_sigma_m: f64::NAN,
            masked_area_m2: 0.0,
        }
    }
}

/// Cell centres as points `[north, east, depth]` relative to `centre` (f32 for the maps).
fn points(g: &SessionGrid, centre: [f64; 3]) -> Vec<[f32; 3]> {
    let s = g.spec;
    let mut out = Vec::new();
    for r in 0..s.rows {
        for c in 0..s.cols {
            let z = g.cells.elevation_m[r * s.cols + c];
            if z.is_finite() {
                let (n, e) = s.center(r, c);
                out.push([
                    (n - centre[0]) as f32,
                    (e - centre[1]) as f32,
                    (-f64::from(z) - centre[2]) as f32,
                ]);
            }
        }
    }
    out
}

fn centroid(g: &SessionGrid) -> Option<[f64; 3]> {
    let s = g.spec;
    let (mut acc, mut n) = ([0.0; 3], 0usize);
    for r in 0..s.rows {
        for c in 0..s.cols {
            let z = g.cells.elevation_m[r * s.cols + c];
            if z.is_finite() {
                let (no, e) = s.center(r, c);
                acc[0] += no;
                acc[1] += e;
                acc[2] -= f64::from(z);
                n += 1;
            }
        }
    }
    (n > 0).then(|| acc.map(|v| v / n as f64))
}

/// Search radius around the merge's guess, m: the guess holds the sessions' absolute offsets
/// (metres); what remains is each method's mean disagreement with the merged navigation
/// over the overlap instead of over the whole dive (centimetres to decimetres).
pub const GUESS_SEARCH_RADIUS_M: f64 = 1.0;

/// Align `to` onto `from` (translation only): within `search_radius_m` of zero, or, with
/// the merge's `guess_ned_m`, within [`GUESS_SEARCH_RADIUS_M`] of it on the merge's finer
/// search level.
pub fn align(
    from: &SessionGrid,
    to: &SessionGrid,
    search_radius_m: f64,
    guess_ned_m: Option<[f64; 3]>,
) -> Alignment {
    let failed = |why: &str| Alignment {
        shift_ned_m: [0.0; 3],
        sigma_ned_m: [f64::INFINITY; 3],
        status: why.to_string(),
        residual_sigma_m: f64::NAN,
        masked_area_m2: 0.0,
    };
    let Some(centre) = centroid(from) else {
        return failed("empty_from_grid");
    };
    let cells = from
        .cells
        .elevation_m
        .iter()
        .filter(|z| z.is_finite())
        .count();
    let base = MergeParams::default();
    let guess = guess_ned_m.unwrap_or([0.0; 3]);
    let (radius, level) = match guess_ned_m {
        Some(_) => (GUESS_SEARCH_RADIUS_M, SEARCH_LEVEL),
        None => (
            search_radius_m,
            search_level(cells, from.spec.cell_m, search_radius_m, base.cell_m),
        ),
    };
    let p = MergeParams {
        estimate_yaw: false,
        // Around the merge's guess the coarse search's second-minimum test has nothing to
        // decide (the merge link behind the guess passed it over the whole search radius);
        // in a 1 m window neighbouring bumps would trip it. The registration's own
        // finest-level ambiguity test still runs.
        min_distinctiveness: if guess_ned_m.is_some() {
            0.0
        } else {
            base.min_distinctiveness
        },
        search_radius_m: radius,
        search_level: level.min(base.levels - 1),
        max_rounds: MASK_ROUNDS,
        ..base
    };
    // `to`'s points moved by the guess: the registration finds what remains.
    let to_centre: [f64; 3] = std::array::from_fn(|k| centre[k] - guess[k]);
    let a = session_map("from", points(from, centre), p.cell_m, p.levels);
    let b = session_map("to", points(to, to_centre), p.cell_m, p.levels);
    let (Some(a), Some(b)) = (a, b) else {
        return failed("empty_to_grid");
    };
    let link = register_pair(&[a, b], 0, 1, &p);
    let reg = &link.registration;
    let cell_area = p.cell_m * p.cell_m;
    Alignment {
        shift_ned_m: [
            guess[0] + reg.a_from_b.x_m,
            guess[1] + reg.a_from_b.y_m,
            guess[2] + reg.a_from_b.z_m,
        ],
        sigma_ned_m: [reg.sigma[0], reg.sigma[1], reg.sigma[2]],
        status: reg.reason.as_str().to_string(),
        residual_sigma_m: link.residual_sigma_m,
        masked_area_m2: link.masked_cells() as f64 * cell_area,
    }
}
