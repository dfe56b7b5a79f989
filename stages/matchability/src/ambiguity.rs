//! Ambiguity: does the window's registration cost against itself have a second minimum?
//!
//! The registration scores an offset `o` by `s(o) = Var(z_a − z_b(· − o))` over the overlap,
//! first at the coarsest level over `±search_radius_m`, then at the finest level over
//! `±fine_ambiguity_radius_m`, and rejects a link as ambiguous when the distinctiveness
//! `(s₂ − s₁)/s₂` of the best score `s₁` and the lowest other local minimum `s₂` (separated
//! by more than 1.5 cells along an observed direction) is below `min_distinctiveness`. For two
//! independent surveys of the window the expected score is `D(o) + σ²_L`: the terrain's own
//! structure function `D(o) = Var(h − h(· − o))` (`D(0) = 0`) plus the residual variance of
//! level `L`, `σ²_L = σ_r²/4^L` ([`NoiseModel::residual_variance_m2`]). `D` is measured with the
//! registration's own search between the window's two independent halves, `S(o) = D(o) + ν`
//! with `ν` their noise, so `D(o₂) = S(o₂) − S(0)`; the test is then the registration's on
//! `s₁ = σ²_L`, `s₂ = D(o₂) + σ²_L`, with the registration's own minimum finder.

use crate::noise::NoiseModel;
use nalgebra::Vector2;
use seachange_slam::pose4::Pose4;
use seachange_slam::registration::{
    RegistrationParams, SearchMap, Surface, distinctiveness_of, search, second_minimum,
};

/// The ambiguity test of a window.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ambiguity {
    /// The lower distinctiveness of the two searches (1 when no second minimum or no
    /// observed direction).
    pub distinctiveness: f64,
    /// `distinctiveness < min_distinctiveness`.
    pub ambiguous: bool,
    /// Offset `[north, east]` of the second minimum that decided, m (NaN when none).
    pub second_offset_m: [f64; 2],
}

/// One level's verdict: distinctiveness and the second minimum's offset.
#[derive(Debug, Clone, Copy)]
struct Level {
    distinctiveness: f64,
    offset_m: [f64; 2],
}

/// Offset of the first cell of `map` whose score is `s` (the minimum found), m.
fn offset_of(map: &SearchMap, s: f64) -> [f64; 2] {
    let r = map.radius_cells;
    (-r..=r)
        .flat_map(|i| (-r..=r).map(move |j| (i, j)))
        .find(|&(i, j)| map.at(i, j) == s)
        .map_or([f64::NAN; 2], |(i, j)| {
            [i as f64 * map.cell_m, j as f64 * map.cell_m]
        })
}

/// Distinctiveness of one level's cross-search of the halves: the best at zero offset.
fn level(map: &SearchMap, noise_m2: f64, informative: &[Vector2<f64>]) -> Level {
    let s1 = map.at(0, 0);
    let s2 = second_minimum(map, (0, 0), informative);
    if !s1.is_finite() || !s2.is_finite() {
        return Level {
            distinctiveness: 1.0,
            offset_m: [f64::NAN; 2],
        };
    }
    let structure = (s2 - s1).max(0.0);
    Level {
        distinctiveness: distinctiveness_of(noise_m2, structure + noise_m2),
        offset_m: offset_of(map, s2),
    }
}

/// The registration's ambiguity test on the expected self-registration cost of a window whose
/// halves are `halves`. `informative` are the observed horizontal directions (unit vectors);
/// with none the window is featureless, which the registration reports before ambiguity, so
/// it is not ambiguous.
pub fn ambiguity(
    halves: [&Surface; 2],
    informative: &[Vector2<f64>],
    noise: &NoiseModel,
    p: &RegistrationParams,
) -> Ambiguity {
    let not = Ambiguity {
        distinctiveness: 1.0,
        ambiguous: false,
        second_offset_m: [f64::NAN; 2],
    };
    let levels = halves[0].levels.len().min(halves[1].levels.len());
    if informative.is_empty() || levels == 0 {
        return not;
    }
    let top = levels - 1;
    let id = Pose4::translation(0.0, 0.0, 0.0);
    let min_coarse = (p.min_overlap_cells / (1usize << top).pow(2)).max(10);
    let (a, b) = (&halves[0].levels[top], &halves[1].levels[top]);
    let map = search(a, b, &id, p.search_radius_m, min_coarse, 1);
    let mut worst = level(&map, noise.residual_variance_m2(top), informative);
    if p.fine_ambiguity_radius_m > 0.0 {
        let (a, b) = (&halves[0].levels[0], &halves[1].levels[0]);
        let radius = p.fine_ambiguity_radius_m;
        let map = search(a, b, &id, radius, p.min_overlap_cells / 8, 2);
        let f = level(&map, noise.residual_variance_m2(0), informative);
        if f.distinctiveness < worst.distinctiveness {
            worst = f;
        }
    }
    Ambiguity {
        distinctiveness: worst.distinctiveness,
        ambiguous: worst.distinctiveness < p.min_distinctiveness,
        second_offset_m: worst.offset_m,
    }
}
