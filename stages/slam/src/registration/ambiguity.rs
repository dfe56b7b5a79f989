//! Ambiguity (step 4 of [`register`](super::register)): is the best offset clearly better
//! than any other local minimum separated from it along a direction the terrain observes?
//! Tested on the coarse search map and again at the finest level around the refined offset,
//! where short-wavelength texture (ripples) that aliases at the coarse level is resolved.

use super::RegistrationParams;
use super::information::horizontal_information;
use super::search::{SearchMap, search};
use crate::heightfield::HeightField;
use crate::pose4::Pose4;
use nalgebra::{Matrix4, SymmetricEigen, Vector2};

/// The lowest local minimum of `map` (lower than its 8 neighbours) separated from `best` by
/// more than 1.5 cells along an observable direction (`informative`, unit vectors).
pub fn second_minimum(map: &SearchMap, best: (i64, i64), informative: &[Vector2<f64>]) -> f64 {
    second_minimum_at(map, best, informative).0
}

/// [`second_minimum`] and its offset `(i, j)` in cells (`None` when there is none).
pub fn second_minimum_at(
    map: &SearchMap,
    best: (i64, i64),
    informative: &[Vector2<f64>],
) -> (f64, Option<(i64, i64)>) {
    let rad = map.radius_cells;
    let mut second = (f64::INFINITY, None);
    for i in -rad..=rad {
        for j in -rad..=rad {
            let s = map.at(i, j);
            if !s.is_finite() || (i, j) == best {
                continue;
            }
            let is_min = (-1..=1).all(|di| {
                (-1..=1).all(|dj| {
                    let t = map.at(i + di, j + dj);
                    (di == 0 && dj == 0) || !(t.is_finite() && t < s)
                })
            });
            if !is_min {
                continue;
            }
            let dv = Vector2::new((i - best.0) as f64, (j - best.1) as f64) * map.cell_m;
            let along: f64 = informative
                .iter()
                .map(|u| u.dot(&dv).powi(2))
                .sum::<f64>()
                .sqrt();
            if along > 1.5 * map.cell_m && s < second.0 {
                second = (s, Some((i, j)));
            }
        }
    }
    second
}

/// `(s₂ − s₁)/s₂`, 1 when there is no second minimum.
pub fn distinctiveness_of(best: f64, second: f64) -> f64 {
    if second.is_finite() && second > 0.0 {
        ((second - best) / second).max(0.0)
    } else {
        1.0
    }
}

/// Unit horizontal directions the link observes: eigenvectors of the horizontal information
/// (z and yaw marginalised) whose 1-σ is below `max_sigma_m`.
pub(super) fn informative_directions(
    information: &Matrix4<f64>,
    max_sigma_m: f64,
) -> Vec<Vector2<f64>> {
    let hxy = horizontal_information(information);
    let exy = SymmetricEigen::new(hxy);
    let floor = 1.0 / (max_sigma_m * max_sigma_m);
    (0..2)
        .filter(|&k| exy.eigenvalues[k] > floor)
        .map(|k| exy.eigenvectors.column(k).into_owned())
        .collect()
}

/// The scores that decided the ambiguity test.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Ambiguity {
    /// Best score, m².
    pub best_score_m2: f64,
    /// Second-best qualifying minimum, m² (infinite when none).
    pub second_score_m2: f64,
    /// `(s₂ − s₁)/s₂`.
    pub distinctiveness: f64,
    /// The deciding second minimum: the search's centre pose, its offset `(i, j)` in cells
    /// and the cell size (`None` without one).
    pub rival_cells: Option<(Pose4, i64, i64, f64)>,
}

impl Ambiguity {
    /// The deciding second minimum as an `a_from_b` to register from.
    pub fn rival(&self) -> Option<Pose4> {
        self.rival_cells.map(|(centre, i, j, cell)| Pose4 {
            x_m: centre.x_m + i as f64 * cell,
            y_m: centre.y_m + j as f64 * cell,
            ..centre
        })
    }
}

/// The ambiguity of the coarse `map`'s `best` offset (score `best_score`) along the
/// `informative` directions, then — when `fine_ambiguity_radius_m > 0` and some direction is
/// observed — of the finest level around the refined `th`; the less distinctive of the two
/// is reported, with both scores from the level that decided.
pub(super) fn assess(
    (map, centre): (&SearchMap, &Pose4),
    best: (i64, i64),
    best_score: f64,
    informative: &[Vector2<f64>],
    finest: (&HeightField, &HeightField),
    th: &Pose4,
    p: &RegistrationParams,
) -> Ambiguity {
    let (a0, b0) = finest;
    let mut best_score = best_score;
    let (mut second, at) = second_minimum_at(map, best, informative);
    let mut distinctiveness = distinctiveness_of(best_score, second);
    let mut rival_cells = at.map(|(i, j)| (*centre, i, j, map.cell_m));
    // The same test at the finest level around the refined offset (aliased short texture).
    if p.fine_ambiguity_radius_m > 0.0 && !informative.is_empty() {
        // Every other row and column: the score is a mean over the overlap, and ripples of
        // the wavelengths that alias at the coarse level are still resolved.
        let fine = search(
            a0,
            b0,
            th,
            p.fine_ambiguity_radius_m,
            p.min_overlap_cells / 8,
            2,
        );
        if let Some((fi, fj, fs)) = fine.best_near_centre() {
            let (f2, fat) = second_minimum_at(&fine, (fi, fj), informative);
            let d = distinctiveness_of(fs, f2);
            if d < distinctiveness {
                // report the pair of scores that decided, both from the finest level
                distinctiveness = d;
                best_score = fs;
                second = f2;
                rival_cells = fat.map(|(i, j)| (*th, i, j, fine.cell_m));
            }
        }
    }
    Ambiguity {
        best_score_m2: best_score,
        second_score_m2: second,
        distinctiveness,
        rival_cells,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::registration::Surface;
    use crate::registration::search::{SearchMap, best_offset, search};
    use crate::registration::tests::{patch, surface, textured};

    fn egg(x: f64, y: f64) -> f64 {
        let w = 2.0 * std::f64::consts::PI / 1.6;
        20.0 + 0.1 * (w * x).sin() * (w * y).sin()
    }

    /// `a` and `b` of terrain `f`, `b` seen from (4, 3, 0.5), and that frame.
    fn pair(f: &dyn Fn(f64, f64) -> f64) -> (Surface, Surface, Pose4) {
        let a = surface(&patch(f, [0.0, 0.0], 8.0, [0.0; 3], 0.0, 0.003, 1));
        let b = surface(&patch(f, [3.0, 2.0], 8.0, [4.0, 3.0, 0.5], 0.0, 0.003, 2));
        (a, b, Pose4::translation(4.0, 3.0, 0.5))
    }

    fn both_axes() -> Vec<Vector2<f64>> {
        vec![Vector2::new(1.0, 0.0), Vector2::new(0.0, 1.0)]
    }

    #[test]
    fn periodic_surface_is_flagged_ambiguous_and_textured_is_not() {
        let p = RegistrationParams::default();
        for (f, ambiguous) in [(&egg as &dyn Fn(f64, f64) -> f64, true), (&textured, false)] {
            let (a, b, truth) = pair(f);
            let map = search(&a.levels[1], &b.levels[1], &truth, 3.0, 100, 1);
            let best = best_offset(&map).expect("overlap");
            let amb = assess(
                (&map, &truth),
                best,
                map.at(best.0, best.1),
                &both_axes(),
                (&a.levels[0], &b.levels[0]),
                &truth,
                &p,
            );
            assert_eq!(
                amb.distinctiveness < p.min_distinctiveness,
                ambiguous,
                "{amb:?}"
            );
            assert!(amb.second_score_m2.is_finite(), "{amb:?}");
            if !ambiguous {
                assert!(amb.distinctiveness > 0.5, "{amb:?}");
            }
            // Nothing observed horizontally: no second minimum qualifies.
            let none = assess(
                (&map, &truth),
                best,
                map.at(best.0, best.1),
                &[],
                (&a.levels[0], &b.levels[0]),
                &truth,
                &p,
            );
            assert_eq!(none.distinctiveness, 1.0);
            assert!(none.second_score_m2.is_infinite());
        }
    }

    #[test]
    fn second_minimum_counts_only_minima_apart_along_an_observed_direction() {
        // A bowl at the centre and a second, shallower dip 3 cells away along j.
        let r = 3;
        let score = (-r..=r)
            .flat_map(|i| (-r..=r).map(move |j| (i, j)))
            .map(|(i, j)| {
                if (i, j) == (0, 3) {
                    0.5
                } else {
                    (i * i + j * j) as f64 * 0.1 + 0.2
                }
            })
            .collect();
        let m = SearchMap {
            radius_cells: r,
            cell_m: 0.5,
            score,
        };
        let along_i = [Vector2::new(1.0, 0.0)];
        let along_j = [Vector2::new(0.0, 1.0)];
        assert!(second_minimum(&m, (0, 0), &along_i).is_infinite());
        assert_eq!(second_minimum(&m, (0, 0), &along_j), 0.5);
        assert!((distinctiveness_of(0.2, 0.5) - 0.6).abs() < 1e-12);
        assert_eq!(distinctiveness_of(0.6, 0.5), 0.0);
        assert_eq!(distinctiveness_of(0.2, f64::INFINITY), 1.0);
    }

    #[test]
    fn informative_directions_follow_the_horizontal_information() {
        let info = Matrix4::from_diagonal(&nalgebra::Vector4::new(1e4, 1.0, 1e4, 0.0));
        let dirs = informative_directions(&info, 0.25);
        assert_eq!(dirs.len(), 1);
        assert!((dirs[0][0].abs() - 1.0).abs() < 1e-12, "{dirs:?}");
        assert!(informative_directions(&Matrix4::zeros(), 0.25).is_empty());
    }
}
