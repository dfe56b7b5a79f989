//! Unit tests of the information view and its steps.

use super::*;
use crate::metrics::evaluate_window;
use crate::metrics::tests::{model, sums_of};
use seachange_grid::submaps::SubmapSpan;

/// A straight track over 0–30 s whose DR variance grows by 0.01 m² per second.
fn nav(offset_m: [f64; 2], wobble: f64) -> NavTable {
    let mut t = NavTable::default();
    for i in 0..=30 {
        let s = f64::from(i);
        let e = wobble * (s / 5.0).sin();
        let sd = (1.0 + 0.01 * s).sqrt();
        t.push(
            s,
            [s + offset_m[0] + e, offset_m[1] - e, 20.0],
            [0.0; 3],
            [sd, sd, 0.01],
        );
    }
    t
}

/// A submap whose pings all sit at `t0 + 5` (no internal DR growth).
fn row(id: u32, t0: f64, metrics: Option<WindowMetrics>) -> SubmapRow {
    SubmapRow {
        span: SubmapSpan {
            id,
            first_ping_time_s: t0 + 5.0,
            last_ping_time_s: t0 + 5.0,
        },
        ned_m: [t0, 0.0],
        projected_m: [t0, 0.0],
        metrics,
    }
}

/// A predicted link 0–2 over `overlap_cells` and a registered-only link 1–2 (5 cm north).
fn two_links(overlap_cells: f64) -> [AcceptedLink; 2] {
    [
        AcceptedLink {
            a: 0,
            b: 2,
            sigma_m: [f64::INFINITY; 2],
            overlap_cells,
            misalignment_jacobian_m: [f64::NAN; 2],
        },
        // Touches a submap without a scored window: registered only.
        AcceptedLink {
            a: 1,
            b: 2,
            sigma_m: [0.05, f64::INFINITY],
            overlap_cells: 100.0,
            misalignment_jacobian_m: [f64::NAN; 2],
        },
    ]
}

#[test]
fn the_view_is_the_dr_chain_plus_the_predicted_links() {
    let m = model();
    let bump = |x: f64, y: f64| 20.0 - 0.3 * (-(x * x + y * y) / (2.0 * 0.6 * 0.6)).exp();
    let w = evaluate_window(sums_of(&bump, 4.0, 0.1), &m).unwrap();
    let info = window_information(&w);
    let sw = w.information.sigma_weak_m;
    assert!((info.symmetric_eigenvalues().min() - 1.0 / (sw * sw)).abs() < 1e-6 / (sw * sw));
    let windows = [
        row(0, 0.0, Some(w)),
        row(1, 10.0, None),
        row(2, 20.0, Some(w)),
    ];
    let cells = 1600.0;
    let links = two_links(w.coverage * cells);
    let (dr, slam) = (nav([0.0; 2], 0.2), nav([0.3, -0.1], 0.0));
    let truth = nav([1.0, 2.0], 0.0);
    let lm = LinkModel {
        dr: &dr,
        sigma_floor_m: 0.0,
        window_cells: cells,
        misalignment_sigma_rad: 0.0,
        rigid_modes: RigidModes::default(),
    };
    let (rows, s) = information_view(&windows, &links, &lm, &slam, Some(&truth)).unwrap();
    assert_eq!(rows.len(), 3);
    assert_eq!((s.links, s.links_predicted, s.truth_submaps), (2, 1, 3));
    // DR σ at the middle times 5, 15, 25 s; the predicted absolute σ of the first is DR's.
    for (r, t) in rows.iter().zip([5.0f64, 15.0, 25.0]) {
        assert!(
            (r.dr_sigma_m - (1.0 + 0.01 * t).sqrt()).abs() < 1e-9,
            "{r:?}"
        );
        // (the middle one keeps 2q/9 offset removed: the link moves only the ends)
        assert!(r.predicted_relative_sigma_m <= r.dr_relative_sigma_m + 1e-9);
    }
    assert!((rows[0].predicted_sigma_m - rows[0].dr_sigma_m).abs() < 1e-3);
    // Chain steps of 0.1 m²: offset-removed DR variance (5/9, 2/9, 5/9)·0.1.
    for (r, f) in rows.iter().zip([5.0 / 9.0, 2.0 / 9.0, 5.0 / 9.0]) {
        assert!(
            (r.dr_relative_sigma_m - f64::sqrt(f * 0.1)).abs() < 1e-6,
            "{r:?}"
        );
    }
    // The link ties submaps 0 and 2 (to ~1 cm): x₁ − x₀ ~ N(0, q/2), so offset removed
    // var(x₀) = var(x₂) = q/18 and var(x₁) = 2q/9 (q = 0.1 m²).
    for (r, v) in rows.iter().zip([0.1 / 18.0, 0.2 / 9.0, 0.1 / 18.0]) {
        let d = r.predicted_relative_sigma_m - f64::sqrt(v);
        assert!(d.abs() < 0.003, "{r:?}");
    }
    assert_eq!(
        rows.iter().map(|r| r.predicted_links).collect::<Vec<_>>(),
        [1, 0, 1]
    );
    // The registered graph has only the second link (north, 5 cm).
    assert!(rows[1].registered_relative_sigma_m < rows[1].dr_relative_sigma_m);
    // SLAM is truth shifted: no error once the offset is removed; DR wobbles.
    for r in &rows {
        assert!(r.slam_error_m[0].abs() < 1e-9 && r.nees < 1e-9, "{r:?}");
    }
    assert!(s.dr_rms_error_m.unwrap() > 0.05 && s.nees_mean.unwrap() < 1e-9);
    // Without truth the errors are NaN, the σ the same.
    let (none, s2) = information_view(&windows, &links, &lm, &slam, None).unwrap();
    assert!(none[1].nees.is_nan() && s2.nees_mean.is_none() && s2.truth_submaps == 0);
    assert_eq!(
        none[2].predicted_relative_sigma_m,
        rows[2].predicted_relative_sigma_m
    );
}

#[test]
fn predicted_links_follow_slams_link_noise_model() {
    let close = |a: &Matrix2<f64>, b: &Matrix2<f64>| (a - b).abs().max() <= 1e-9 * b.abs().max();
    // The growth of both submaps together, as slam adds it to a link.
    let grow = |g: [f64; 2]| internal_growth_covariance(g, [0.0; 2]);
    // Isotropic 1 cm windows: no floor, no growth → unchanged.
    let info = Matrix2::identity() * 1e4;
    assert!(close(&link_information(&info, 0.0, &grow([0.0; 2])), &info));
    // A 2 cm floor caps both directions at 1/(2 cm)².
    let capped = link_information(&info, 0.02, &grow([0.0; 2]));
    assert!(close(&capped, &(Matrix2::identity() * 2500.0)));
    // Growth of 3e-4 m² north over both submaps adds 1e-4 m² to the north variance.
    let grown = link_information(&info, 0.0, &grow([3e-4, 0.0]));
    assert!(close(&grown, &Matrix2::new(5e3, 0.0, 0.0, 1e4)));
    // Correlated information: Σ = Λ⁻¹ + G exactly (no eigenvalue at the floor).
    let corr = Matrix2::new(4e4, 1e4, 1e4, 2e4);
    let g = [2e-4, 6e-4];
    let want = (corr.try_inverse().unwrap() + Matrix2::new(g[0] / 3.0, 0.0, 0.0, g[1] / 3.0))
        .try_inverse()
        .unwrap();
    assert!(close(&link_information(&corr, 0.001, &grow(g)), &want));
    // Information along 30° only (ripples): it stays there, 1/(σ² + uᵀGu).
    let (c, s) = (30f64.to_radians().cos(), 30f64.to_radians().sin());
    let u = Vector2::new(c, s);
    let rank1 = u * u.transpose() * 1e4;
    let got = link_information(&rank1, 0.02, &grow([3e-4, 3e-4]));
    let want = u * u.transpose() / (4e-4 + 1e-4);
    assert!(close(&got, &want), "{got} vs {want}");
    // No information: none.
    assert_eq!(
        link_information(&Matrix2::zeros(), 0.02, &grow([1.0; 2])),
        Matrix2::zeros()
    );
}

#[test]
fn accepted_links_are_read_and_bad_ids_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("links.csv");
    std::fs::write(
        &p,
        "a,b,accepted,sigma_x_m,sigma_y_m,overlap_cells,misalignment_jacobian_x_m_per_rad,\
         misalignment_jacobian_y_m_per_rad\n0,1,1,0.02,inf,500,2.5,-0.5\n1,2,0,inf,inf,0,NaN,NaN\n",
    )
    .unwrap();
    let l = read_accepted_links(&p).unwrap();
    assert_eq!(l.len(), 1);
    assert_eq!((l[0].a, l[0].b, l[0].overlap_cells), (0, 1, 500.0));
    assert!(l[0].sigma_m[1].is_infinite());
    assert_eq!(l[0].misalignment_jacobian_m, [2.5, -0.5]);
    std::fs::write(
        &p,
        "a,b,accepted,sigma_x_m,sigma_y_m,overlap_cells,misalignment_jacobian_x_m_per_rad,\
         misalignment_jacobian_y_m_per_rad\nx,1,1,0,0,0,0,0\n",
    )
    .unwrap();
    assert!(
        read_accepted_links(&p)
            .unwrap_err()
            .to_string()
            .contains("links.csv:2")
    );
}

#[test]
fn inverse_variance_is_zero_without_a_finite_positive_sigma() {
    assert_eq!(inverse_variance(0.5), 4.0);
    for s in [0.0, -1.0, f64::INFINITY, f64::NAN] {
        assert_eq!(inverse_variance(s), 0.0, "{s}");
    }
}

#[test]
fn nodes_are_the_submaps_with_a_dr_variance_in_time_order() {
    let dr = nav([0.0; 2], 0.0);
    // Middle times 25, 5 and 45 s (outside the 0–30 s DR): the last is dropped.
    let windows = [row(7, 20.0, None), row(8, 0.0, None), row(9, 40.0, None)];
    let nodes = graph_nodes(&windows, &dr);
    assert_eq!(nodes.len(), 2);
    assert_eq!((nodes[0].0, nodes[0].1), (1, 5.0));
    assert_eq!((nodes[1].0, nodes[1].1), (0, 25.0));
    assert!((nodes[0].2[0] - 1.05).abs() < 1e-12);
    let g = dr_chain(&nodes);
    assert_eq!(g.first_var_m2, nodes[0].2);
    assert_eq!(g.chain_var_m2.len(), 1);
    assert!((g.chain_var_m2[0][1] - 0.2).abs() < 1e-12);
    // A shrinking variance is floored.
    let flat = dr_chain(&[(0, 0.0, [2.0; 2]), (1, 1.0, [1.0; 2])]);
    assert_eq!(flat.chain_var_m2, vec![[MIN_CHAIN_VAR_M2; 2]]);
}

#[test]
fn links_are_registered_always_and_predicted_with_both_windows() {
    let m = model();
    let bump = |x: f64, y: f64| 20.0 - 0.3 * (-(x * x + y * y) / (2.0 * 0.6 * 0.6)).exp();
    let w = evaluate_window(sums_of(&bump, 4.0, 0.1), &m).unwrap();
    let windows = [
        row(0, 0.0, Some(w)),
        row(1, 10.0, None),
        row(2, 20.0, Some(w)),
    ];
    let nodes: Vec<Node> = (0..3).map(|k| (k, k as f64, [1.0; 2])).collect();
    let links = [
        AcceptedLink {
            a: 0,
            b: 2,
            sigma_m: [0.5, f64::INFINITY],
            overlap_cells: f64::NAN,
            misalignment_jacobian_m: [f64::NAN; 2],
        },
        AcceptedLink {
            a: 1,
            b: 2,
            sigma_m: [0.1; 2],
            overlap_cells: 10.0,
            misalignment_jacobian_m: [f64::NAN; 2],
        },
        // Unknown submap: skipped.
        AcceptedLink {
            a: 5,
            b: 2,
            sigma_m: [0.1; 2],
            overlap_cells: 10.0,
            misalignment_jacobian_m: [f64::NAN; 2],
        },
    ];
    let dr = nav([0.0; 2], 0.0);
    let lm = LinkModel {
        dr: &dr,
        sigma_floor_m: 0.0,
        window_cells: 100.0,
        misalignment_sigma_rad: 0.0,
        rigid_modes: RigidModes::default(),
    };
    let g = link_graphs(&windows, &links, &nodes, &dr_chain(&nodes), &lm);
    assert_eq!(g.links_predicted, 1);
    assert_eq!(g.per_submap, vec![1, 0, 1]);
    assert_eq!(g.registered.links.len(), 2);
    assert_eq!(g.registered.links[0].2, Matrix2::new(4.0, 0.0, 0.0, 0.0));
    assert_eq!(g.predicted.links.len(), 1);
    // No overlap count: the scale is 1, so the information is the windows' mean (no floor,
    // and the submaps have no internal growth).
    let want = window_information(&w);
    assert!((g.predicted.links[0].2 - want).abs().max() <= 1e-9 * want.abs().max());
    // With slam's misalignment J on the link, σ² J Jᵀ joins the covariance; without J or with
    // σ = 0 nothing changes.
    let mut with_j = links;
    with_j[0].misalignment_jacobian_m = [2.0, -1.0];
    let sigma_rad = 0.01;
    let lm_j = LinkModel {
        misalignment_sigma_rad: sigma_rad,
        ..lm
    };
    let gj = link_graphs(&windows, &with_j, &nodes, &dr_chain(&nodes), &lm_j);
    let j = nalgebra::Vector2::new(2.0, -1.0);
    let cov = want.try_inverse().unwrap() + j * j.transpose() * (sigma_rad * sigma_rad);
    let want_j = cov.try_inverse().unwrap();
    assert!((gj.predicted.links[0].2 - want_j).abs().max() <= 1e-9 * want_j.abs().max());
    assert!(want_j.determinant() < 0.99 * want.determinant());
    let g0 = link_graphs(&windows, &with_j, &nodes, &dr_chain(&nodes), &lm);
    assert!((g0.predicted.links[0].2 - want).abs().max() <= 1e-9 * want.abs().max());
}

#[test]
fn truth_errors_remove_the_mean_over_the_compared_nodes() {
    let (dr, slam) = (nav([0.0; 2], 0.0), nav([0.3, -0.1], 0.0));
    let truth = nav([1.0, 2.0], 0.0);
    let nodes: Vec<Node> = vec![(0, 5.0, [1.0; 2]), (1, 50.0, [1.0; 2]), (2, 10.0, [1.0; 2])];
    let e = truth_errors(&nodes, &dr, &slam, Some(&truth));
    assert_eq!(e.compared, 2);
    assert_eq!(e.over, vec![true, false, true]);
    assert!(e.slam[1].is_none() && e.dr[1].is_none());
    for x in [e.slam[0], e.slam[2], e.dr[0], e.dr[2]] {
        let x = x.unwrap();
        assert!(x[0].abs() < 1e-12 && x[1].abs() < 1e-12, "{x:?}");
    }
    let none = truth_errors(&nodes, &dr, &slam, None);
    assert_eq!((none.compared, none.over.len()), (0, 0));
    assert_eq!(none.slam, vec![None; 3]);
}

#[test]
fn means_and_rms_skip_missing_values() {
    assert_eq!(finite_mean(&[1.0, f64::NAN, 3.0]), Some(2.0));
    assert_eq!(finite_mean(&[f64::NAN]), None);
    assert_eq!(
        rms_error_m(&[Some([3.0, 4.0]), None, Some([0.0, 0.0])]),
        Some(2.5)
    );
    assert_eq!(rms_error_m(&[None]), None);
    let mut s = empty_summary(4);
    assert_eq!((s.links, s.submaps, s.nees_mean), (4, 0, None));
    let errors = TruthErrors {
        slam: vec![Some([1.0, 1.0])],
        dr: vec![None],
        over: vec![true],
        compared: 1,
    };
    let samples = NeesSamples {
        predicted: vec![2.0],
        registered: vec![f64::NAN],
        dr: vec![],
    };
    summarise_rows(&mut s, &[], &errors, &samples);
    assert_eq!(s.truth_submaps, 1);
    assert_eq!(s.slam_rms_error_m, Some(1.0));
    assert_eq!(
        (s.dr_rms_error_m, s.nees_mean, s.registered_nees_mean),
        (None, Some(2.0), None)
    );
}
