#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
//! Solver behaviour against known optima and brute-force oracles.

use nalgebra::{DMatrix, DVector, Matrix3, SMatrix, SVector, Vector6};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use seachange_graph::{
    AbsolutePosition, BetweenPose, Graph, Kernel, LinearConditional, Method, Pose3, PriorPoint3,
    PriorPose, PriorState12, Range, RelativePose, SolverOptions, VarId, marginals, solve,
};

fn pose_ring(n: usize) -> Vec<Pose3> {
    (0..n)
        .map(|i| {
            let a = i as f64 / n as f64 * std::f64::consts::TAU;
            Pose3::exp(&Vector6::new(
                0.05 * a.sin(),
                0.02,
                a,
                10.0 * a.cos(),
                10.0 * a.sin(),
                0.5 * (2.0 * a).sin(),
            ))
        })
        .collect()
}

fn info(sr: f64, st: f64) -> SMatrix<f64, 6, 6> {
    let mut m = SMatrix::<f64, 6, 6>::zeros();
    for i in 0..3 {
        m[(i, i)] = 1.0 / (sr * sr);
        m[(i + 3, i + 3)] = 1.0 / (st * st);
    }
    m
}

fn perturb(p: &Pose3, rng: &mut ChaCha8Rng, sr: f64, st: f64) -> Pose3 {
    let nr = Normal::new(0.0, sr).unwrap();
    let nt = Normal::new(0.0, st).unwrap();
    let d = Vector6::new(
        nr.sample(rng),
        nr.sample(rng),
        nr.sample(rng),
        nt.sample(rng),
        nt.sample(rng),
        nt.sample(rng),
    );
    p.compose(&Pose3::exp(&d))
}

/// The poses of `truth` as variables, all but the first (held fixed) perturbed by `perturb`.
fn add_perturbed_poses(
    g: &mut Graph,
    truth: &[Pose3],
    rng: &mut ChaCha8Rng,
    rot: f64,
    trans: f64,
) -> Vec<VarId> {
    let ids: Vec<VarId> = truth
        .iter()
        .enumerate()
        .map(|(i, t)| {
            if i == 0 {
                g.add_pose(*t)
            } else {
                g.add_pose(perturb(t, rng, rot, trans))
            }
        })
        .collect();
    g.set_fixed(ids[0], true);
    ids
}

/// Consistent measurements: the optimum is the truth with zero cost.
#[test]
fn pose_graph_with_known_optimum() {
    let truth = pose_ring(12);
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut g = Graph::new();
    let ids = add_perturbed_poses(&mut g, &truth, &mut rng, 0.2, 1.0);
    for i in 0..truth.len() {
        let j = (i + 1) % truth.len();
        g.add_factor(BetweenPose {
            a: ids[i],
            b: ids[j],
            measured: truth[i].between(&truth[j]),
            information: info(0.01, 0.1),
        })
        .unwrap();
    }
    g.add_factor(BetweenPose {
        a: ids[2],
        b: ids[7],
        measured: truth[2].between(&truth[7]),
        information: info(0.01, 0.1),
    })
    .unwrap();
    for method in [Method::Lm, Method::Gn] {
        let mut gm = Graph::new();
        // rebuild for each method from the same perturbed start
        let vals: Vec<Pose3> = ids.iter().map(|v| g.pose(*v).unwrap()).collect();
        let idm: Vec<VarId> = vals.iter().map(|p| gm.add_pose(*p)).collect();
        gm.set_fixed(idm[0], true);
        for i in 0..truth.len() {
            let j = (i + 1) % truth.len();
            gm.add_factor(BetweenPose {
                a: idm[i],
                b: idm[j],
                measured: truth[i].between(&truth[j]),
                information: info(0.01, 0.1),
            })
            .unwrap();
        }
        let rep = solve(
            &mut gm,
            &SolverOptions {
                method,
                ..Default::default()
            },
        )
        .unwrap();
        assert!(rep.initial_cost > 100.0);
        assert!(rep.final_cost < 1e-16, "{method:?}: {rep:?}");
        assert!(rep.termination.converged(), "{rep:?}");
        for (v, t) in idm.iter().zip(&truth) {
            assert!(gm.pose(*v).unwrap().between(t).log().norm() < 1e-8);
        }
    }
}

/// A linear-Gaussian chain on 12-D states: the optimum equals the dense least-squares solution.
#[test]
fn linear_chain_matches_dense_least_squares() {
    let dt = 0.5;
    let mut phi = SMatrix::<f64, 12, 12>::identity();
    for i in 0..6 {
        phi[(i, i + 6)] = dt;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let nrm = Normal::new(0.0, 0.1).unwrap();
    let mut g = Graph::new();
    let n = 6;
    let ids: Vec<VarId> = (0..n).map(|_| g.add_state12([0.0; 12])).collect();
    let mut prior_mean = [0.0; 12];
    for v in prior_mean.iter_mut() {
        *v = nrm.sample(&mut rng);
    }
    let pcov = SMatrix::<f64, 12, 12>::identity() * 0.04;
    g.add_factor(PriorState12 {
        var: ids[0],
        mean: prior_mean,
        covariance: pcov,
    })
    .unwrap();
    let mut qcov = SMatrix::<f64, 12, 12>::identity() * 0.01;
    qcov[(0, 1)] = 0.002;
    qcov[(1, 0)] = 0.002;
    let mut us = Vec::new();
    for k in 1..n {
        let u = SVector::<f64, 12>::from_fn(|_, _| nrm.sample(&mut rng));
        us.push(u);
        g.add_factor(LinearConditional::about_zero(
            ids[k - 1],
            ids[k],
            phi,
            u,
            qcov,
        ))
        .unwrap();
    }
    // a USBL-like fix on the last state (zero lever arm, level attitude: linear in position)
    let fix = AbsolutePosition {
        var: ids[n - 1],
        lever_arm_body: [0.0; 3],
        position_ned: [0.3, -0.2, 0.1],
        covariance: Matrix3::identity() * 0.01,
        kernel: Kernel::None,
        bias: None,
    };
    g.add_factor(fix).unwrap();
    let rep = solve(&mut g, &SolverOptions::default()).unwrap();
    assert!(rep.termination.converged(), "{rep:?}");
    // dense oracle: stack whitened rows A x = b
    let dim = 12 * n;
    let mut rows: Vec<(DVector<f64>, f64)> = Vec::new();
    let wp = pcov.cholesky().unwrap().l().try_inverse().unwrap();
    let wq = qcov.cholesky().unwrap().l().try_inverse().unwrap();
    for r in 0..12 {
        let mut a = DVector::zeros(dim);
        let mut b = 0.0;
        for c in 0..12 {
            a[c] += wp[(r, c)];
            b += wp[(r, c)] * prior_mean[c];
        }
        rows.push((a, b));
    }
    for k in 1..n {
        let m = wq * (-phi);
        for r in 0..12 {
            let mut a = DVector::zeros(dim);
            let mut b = 0.0;
            for c in 0..12 {
                a[12 * (k - 1) + c] += m[(r, c)];
                a[12 * k + c] += wq[(r, c)];
                b += wq[(r, c)] * us[k - 1][c];
            }
            rows.push((a, b));
        }
    }
    let fixv = [0.3, -0.2, 0.1];
    for r in 0..3 {
        let mut a = DVector::zeros(dim);
        a[12 * (n - 1) + r] = 10.0;
        rows.push((a, 10.0 * fixv[r]));
    }
    let a = DMatrix::from_fn(rows.len(), dim, |r, c| rows[r].0[c]);
    let b = DVector::from_fn(rows.len(), |r, _| rows[r].1);
    let x = (a.transpose() * &a)
        .cholesky()
        .unwrap()
        .solve(&(a.transpose() * &b));
    let cost_dense = 0.5 * (&a * &x - &b).norm_squared();
    assert!(
        (rep.final_cost - cost_dense).abs() < 1e-9 * (1.0 + cost_dense),
        "{} vs {cost_dense}",
        rep.final_cost
    );
    for k in 0..n {
        let s = g.values().state12(ids[k], "t").unwrap();
        for c in 0..12 {
            assert!(
                (s[c] - x[12 * k + c]).abs() < 1e-8,
                "state {k} comp {c}: {} vs {}",
                s[c],
                x[12 * k + c]
            );
        }
    }
}

/// LBL: beacons recovered from ranges taken along a known (fixed) trajectory.
#[test]
fn beacons_recovered_from_ranges() {
    let beacons = [[20.0, -15.0, 50.0], [-25.0, 10.0, 48.0], [5.0, 30.0, 52.0]];
    let lever = [0.3, 0.0, -0.5];
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let noise = Normal::new(0.0, 0.02).unwrap();
    let mut g = Graph::new();
    let bids: Vec<VarId> = beacons
        .iter()
        .map(|b| g.add_point3([b[0] + 4.0, b[1] - 3.0, b[2] + 2.0]))
        .collect();
    for k in 0..80 {
        let a = k as f64 * 0.08;
        let mut x = [0.0; 12];
        x[0] = 30.0 * a.cos();
        x[1] = 20.0 * a.sin();
        x[2] = 10.0 + 5.0 * (0.5 * a).sin();
        x[3] = 0.05 * a.sin();
        x[4] = 0.03;
        x[5] = a + 1.0;
        let s = g.add_state12(x);
        g.set_fixed(s, true);
        let r = nalgebra::Rotation3::from_euler_angles(x[3], x[4], x[5]);
        let q = nalgebra::Vector3::new(x[0], x[1], x[2]) + r * nalgebra::Vector3::from(lever);
        for (b, id) in beacons.iter().zip(&bids) {
            let d = (q - nalgebra::Vector3::from(*b)).norm() + noise.sample(&mut rng);
            g.add_factor(Range {
                state: s,
                point: *id,
                lever_arm_body: lever,
                range_m: d,
                sigma_m: 0.02,
                kernel: Kernel::None,
            })
            .unwrap();
        }
    }
    let rep = solve(&mut g, &SolverOptions::default()).unwrap();
    assert!(rep.termination.converged(), "{rep:?}");
    // chi-square sanity: 2·cost ≈ #ranges − #unknowns
    let dof = 80.0 * 3.0 - 9.0;
    assert!(
        (2.0 * rep.final_cost - dof).abs() < 4.0 * (2.0 * dof).sqrt(),
        "cost {}",
        rep.final_cost
    );
    let cov = marginals(&g, &bids).unwrap();
    for ((b, id), c) in beacons.iter().zip(&bids).zip(&cov) {
        let p = g.point3(*id).unwrap();
        let err = ((p[0] - b[0]).powi(2) + (p[1] - b[1]).powi(2) + (p[2] - b[2]).powi(2)).sqrt();
        let sigma = c.trace().sqrt();
        assert!(
            err < 5.0 * sigma && err < 0.1,
            "beacon error {err} m, sigma {sigma}"
        );
    }
}

fn loop_graph(
    outlier: bool,
    kernel: Kernel,
) -> (Graph, Vec<VarId>, Option<seachange_graph::FactorId>) {
    let truth = pose_ring(20);
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut g = Graph::new();
    let ids: Vec<VarId> = truth
        .iter()
        .map(|_| g.add_pose(Pose3::identity()))
        .collect();
    g.add_factor(PriorPose {
        var: ids[0],
        mean: truth[0],
        information: info(1e-3, 1e-3),
    })
    .unwrap();
    // odometry with noise, dead-reckoned initial values
    let mut est = truth[0];
    g.set_value(ids[0], seachange_graph::Value::Pose(est));
    for i in 0..truth.len() - 1 {
        let m = perturb(&truth[i].between(&truth[i + 1]), &mut rng, 0.01, 0.1);
        est = est.compose(&m);
        g.set_value(ids[i + 1], seachange_graph::Value::Pose(est));
        g.add_factor(BetweenPose {
            a: ids[i],
            b: ids[i + 1],
            measured: m,
            information: info(0.01, 0.1),
        })
        .unwrap();
    }
    for (i, j) in [(0, 19), (5, 15), (3, 12)] {
        let m = perturb(&truth[i].between(&truth[j]), &mut rng, 0.01, 0.1);
        g.add_factor(RelativePose {
            a: ids[i],
            b: ids[j],
            measured_a_from_b: m,
            information: info(0.01, 0.1),
            kernel,
        })
        .unwrap();
    }
    let mut bad = None;
    if outlier {
        // a false loop closure: claims poses 2 and 10 are 1 m apart
        let m = Pose3::exp(&Vector6::new(0.0, 0.0, 0.3, 1.0, 0.0, 0.0));
        bad = Some(
            g.add_factor(RelativePose {
                a: ids[2],
                b: ids[10],
                measured_a_from_b: m,
                information: info(0.01, 0.1),
                kernel,
            })
            .unwrap(),
        );
    }
    (g, ids, bad)
}

#[test]
fn false_loop_closure_rejected_by_gnc() {
    let (mut clean, ids, _) = loop_graph(false, Kernel::None);
    solve(&mut clean, &SolverOptions::default()).unwrap();
    // chi-square 0.99 for 6 dof ≈ 16.8 → c̄ = 4.1 on the whitened norm
    let (mut g, ids2, bad) = loop_graph(true, Kernel::Gnc(4.1));
    let plain = {
        let (mut p, ids3, _) = loop_graph(true, Kernel::None);
        solve(&mut p, &SolverOptions::default()).unwrap();
        ids3.iter()
            .zip(&ids)
            .map(|(a, b)| {
                p.pose(*a)
                    .unwrap()
                    .between(&clean.pose(*b).unwrap())
                    .log()
                    .norm()
            })
            .fold(0.0, f64::max)
    };
    let rep = solve(&mut g, &SolverOptions::default()).unwrap();
    assert!(rep.gnc_steps > 0);
    assert_eq!(rep.downweighted.len(), 1, "{rep:?}");
    assert_eq!(Some(rep.downweighted[0].0), bad);
    assert!(rep.downweighted[0].1 < 1e-6);
    let worst = ids2
        .iter()
        .zip(&ids)
        .map(|(a, b)| {
            g.pose(*a)
                .unwrap()
                .between(&clean.pose(*b).unwrap())
                .log()
                .norm()
        })
        .fold(0.0, f64::max);
    assert!(
        worst < 1e-6,
        "GNC solution differs from the outlier-free one by {worst}"
    );
    assert!(
        plain > 0.1,
        "the outlier should have corrupted plain least squares ({plain})"
    );
}

/// Huber and Cauchy: the false closure ends with a small weight, and the solution is close to
/// the outlier-free graph's solution under the same kernel.
#[test]
fn false_loop_closure_downweighted_by_huber_and_cauchy() {
    let dist = |g: &Graph, a: &[VarId], h: &Graph, b: &[VarId]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| {
                g.pose(*x)
                    .unwrap()
                    .between(&h.pose(*y).unwrap())
                    .log()
                    .norm()
            })
            .fold(0.0, f64::max)
    };
    let (mut plain, idp, _) = loop_graph(true, Kernel::None);
    solve(&mut plain, &SolverOptions::default()).unwrap();
    for (kernel, max_w, tol) in [
        (Kernel::Huber(1.0), 0.05, 0.3),
        (Kernel::Cauchy(1.0), 0.01, 0.02),
    ] {
        let (mut clean, idc, _) = loop_graph(false, kernel);
        solve(&mut clean, &SolverOptions::default()).unwrap();
        let (mut g, ids, bad) = loop_graph(true, kernel);
        let rep = solve(&mut g, &SolverOptions::default()).unwrap();
        assert!(
            rep.downweighted
                .iter()
                .any(|(f, w)| Some(*f) == bad && *w < max_w),
            "{kernel:?}: {rep:?}"
        );
        let err = dist(&g, &ids, &clean, &idc);
        let plain_err = dist(&plain, &idp, &clean, &idc);
        assert!(
            err < tol && err < 0.2 * plain_err,
            "{kernel:?}: {err} (plain least squares {plain_err})"
        );
    }
}

/// Dense oracle: stack every factor's whitened Jacobian at the solution, invert JᵀJ.
fn dense_covariance(g: &Graph, free: &[VarId]) -> DMatrix<f64> {
    let dims: Vec<usize> = free
        .iter()
        .map(|v| g.values().kind(*v).unwrap().dim())
        .collect();
    let offs: Vec<usize> = dims
        .iter()
        .scan(0, |s, d| {
            let o = *s;
            *s += d;
            Some(o)
        })
        .collect();
    let n: usize = dims.iter().sum();
    let mut h = DMatrix::zeros(n, n);
    for fi in 0..g.num_factors() {
        let f = g.factor(seachange_graph::FactorId(fi)).unwrap();
        let keys = f.keys();
        let kd: Vec<usize> = keys
            .iter()
            .map(|k| g.values().kind(*k).unwrap().dim())
            .collect();
        let cols: usize = kd.iter().sum();
        let mut j = DMatrix::zeros(f.error_dim(), cols);
        let mut e = vec![0.0; f.error_dim()];
        f.evaluate(g.values(), &mut e, Some(&mut j)).unwrap();
        let jw = f.sqrt_information() * j;
        let mut full = DMatrix::zeros(jw.nrows(), n);
        let mut c = 0;
        for (k, d) in keys.iter().zip(&kd) {
            if let Some(p) = free.iter().position(|v| v == k) {
                let mut dst = full.columns_mut(offs[p], *d);
                dst += jw.columns(c, *d);
            }
            c += d;
        }
        h += full.transpose() * &full;
    }
    h.try_inverse().unwrap()
}

#[test]
fn marginals_equal_dense_inverse() {
    let (mut g, ids, _) = loop_graph(false, Kernel::None);
    // add a state and a point so every variable kind is exercised
    let s = g.add_state12([1.0, 2.0, 3.0, 0.1, -0.05, 0.7, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
    g.add_factor(PriorState12 {
        var: s,
        mean: [1.0, 2.0, 3.0, 0.1, -0.05, 0.7, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        covariance: SMatrix::identity() * 0.5,
    })
    .unwrap();
    g.add_factor(RelativePose {
        a: ids[4],
        b: s,
        measured_a_from_b: Pose3::identity(),
        information: info(0.1, 1.0),
        kernel: Kernel::None,
    })
    .unwrap();
    let p = g.add_point3([5.0, 5.0, 40.0]);
    g.add_factor(PriorPoint3 {
        var: p,
        mean: [5.0, 5.0, 40.0],
        covariance: Matrix3::identity() * 100.0,
    })
    .unwrap();
    g.add_factor(Range {
        state: s,
        point: p,
        lever_arm_body: [0.0; 3],
        range_m: 38.0,
        sigma_m: 0.1,
        kernel: Kernel::None,
    })
    .unwrap();
    solve(&mut g, &SolverOptions::default()).unwrap();
    let mut all = ids.clone();
    all.push(s);
    all.push(p);
    let dense = dense_covariance(&g, &all);
    let sel = vec![ids[0], ids[7], ids[19], s, p];
    let m = marginals(&g, &sel).unwrap();
    let dims: Vec<usize> = all
        .iter()
        .map(|v| g.values().kind(*v).unwrap().dim())
        .collect();
    let offs: Vec<usize> = dims
        .iter()
        .scan(0, |s, d| {
            let o = *s;
            *s += d;
            Some(o)
        })
        .collect();
    for (v, c) in sel.iter().zip(&m) {
        let k = all.iter().position(|x| x == v).unwrap();
        let block = dense.view((offs[k], offs[k]), (dims[k], dims[k]));
        let err = (c - block).abs().max();
        assert!(
            err < 1e-9 * (1.0 + block.abs().max()),
            "var {v:?}: {err}\n{c}\n{block}"
        );
    }
    // fixed variables have zero covariance
    g.set_fixed(ids[0], true);
    let z = marginals(&g, &[ids[0]]).unwrap();
    assert_eq!(z[0].abs().max(), 0.0);
}

/// Registration that observes everything but the along-track (north) translation: the
/// solution takes north from the USBL fix and the rest from the registration.
#[test]
fn rank_deficient_registration_leaves_direction_to_other_factors() {
    let mut g = Graph::new();
    let a = g.add_state12([0.0; 12]);
    g.set_fixed(a, true);
    let b = g.add_state12([9.0, 1.0, 0.5, 0.0, 0.0, 0.2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
    // rates / velocities of b need something: weak prior on all of b
    let mut pcov = SMatrix::<f64, 12, 12>::identity() * 1e6;
    for i in 6..12 {
        pcov[(i, i)] = 1.0;
    }
    g.add_factor(PriorState12 {
        var: b,
        mean: [0.0; 12],
        covariance: pcov,
    })
    .unwrap();
    let measured = Pose3::exp(&Vector6::new(0.0, 0.0, 0.0, 10.0, 2.0, 1.0));
    let mut inf = info(0.01, 0.05);
    inf[(3, 3)] = 0.0; // north (x of frame a, which is level with heading 0) unobserved
    g.add_factor(RelativePose {
        a,
        b,
        measured_a_from_b: measured,
        information: inf,
        kernel: Kernel::None,
    })
    .unwrap();
    g.add_factor(AbsolutePosition {
        var: b,
        lever_arm_body: [0.0; 3],
        position_ned: [7.0, 5.0, 5.0],
        covariance: Matrix3::identity() * 1.0,
        kernel: Kernel::None,
        bias: None,
    })
    .unwrap();
    let rep = solve(&mut g, &SolverOptions::default()).unwrap();
    assert!(rep.termination.converged(), "{rep:?}");
    let x = g.state12(b).unwrap();
    // north decided by the USBL fix (registration is silent there)
    // (the SE(3)-log error couples the null direction weakly with rotation, hence 1 cm)
    assert!((x[0] - 7.0).abs() < 0.01, "north {}", x[0]);
    // east, down, heading decided by the much tighter registration
    // weighted means: registration σ = 0.05 m vs USBL σ = 1 m
    assert!((x[1] - (2.0 + 3.0 / 401.0)).abs() < 2e-3, "east {}", x[1]);
    assert!((x[2] - (1.0 + 4.0 / 401.0)).abs() < 2e-3, "down {}", x[2]);
    assert!(x[5].abs() < 1e-3, "heading {}", x[5]);
    // contrast: with full-rank information the registration decides north too
    let mut g2 = Graph::new();
    let a2 = g2.add_state12([0.0; 12]);
    g2.set_fixed(a2, true);
    let b2 = g2.add_state12([9.0, 1.0, 0.5, 0.0, 0.0, 0.2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
    g2.add_factor(PriorState12 {
        var: b2,
        mean: [0.0; 12],
        covariance: pcov,
    })
    .unwrap();
    g2.add_factor(RelativePose {
        a: a2,
        b: b2,
        measured_a_from_b: measured,
        information: info(0.01, 0.05),
        kernel: Kernel::None,
    })
    .unwrap();
    g2.add_factor(AbsolutePosition {
        var: b2,
        lever_arm_body: [0.0; 3],
        position_ned: [7.0, 5.0, 5.0],
        covariance: Matrix3::identity(),
        kernel: Kernel::None,
        bias: None,
    })
    .unwrap();
    solve(&mut g2, &SolverOptions::default()).unwrap();
    let y = g2.state12(b2).unwrap();
    assert!(
        (y[0] - 10.0).abs() < 0.02,
        "north with full information {}",
        y[0]
    );
}

/// The symbolic analysis is reused while the structure is unchanged and redone after a change;
/// a re-solve from the optimum stays there.
#[test]
fn structure_is_reused_across_solves() {
    let (mut g, ids, _) = loop_graph(false, Kernel::None);
    let r1 = solve(&mut g, &SolverOptions::default()).unwrap();
    assert!(!r1.reused_structure);
    let r2 = solve(&mut g, &SolverOptions::default()).unwrap();
    assert!(r2.reused_structure);
    assert!((r2.final_cost - r1.final_cost).abs() < 1e-9 * r1.final_cost);
    // moving values is not a structural change
    g.set_value(ids[3], seachange_graph::Value::Pose(Pose3::identity()));
    let r3 = solve(&mut g, &SolverOptions::default()).unwrap();
    assert!(r3.reused_structure);
    assert!((r3.final_cost - r1.final_cost).abs() < 1e-6 * r1.final_cost);
    g.add_factor(BetweenPose {
        a: ids[1],
        b: ids[9],
        measured: g.pose(ids[1]).unwrap().between(&g.pose(ids[9]).unwrap()),
        information: info(0.01, 0.1),
    })
    .unwrap();
    let r4 = solve(&mut g, &SolverOptions::default()).unwrap();
    assert!(!r4.reused_structure);
}

/// Chord steps (reusing the previous factor) reach the same optimum as always refactorising,
/// with fewer numeric factorisations.
#[test]
fn chord_steps_keep_the_optimum_and_save_factorizations() {
    let truth = pose_ring(40);
    let build = || {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut g = Graph::new();
        let ids = add_perturbed_poses(&mut g, &truth, &mut rng, 0.05, 0.5);
        let n = truth.len();
        for (i, j) in (0..n)
            .map(|i| (i, (i + 1) % n))
            .chain((0..n).step_by(3).map(|i| (i, (i + 7) % n)))
        {
            // noisy measurements: the optimum has a non-zero cost
            let m = perturb(&truth[i].between(&truth[j]), &mut rng, 0.01, 0.1);
            g.add_factor(BetweenPose {
                a: ids[i],
                b: ids[j],
                measured: m,
                information: info(0.01, 0.1),
            })
            .unwrap();
        }
        (g, ids)
    };
    let (mut plain, ids) = build();
    let off = solve(
        &mut plain,
        &SolverOptions {
            chord_steps: false,
            ..SolverOptions::default()
        },
    )
    .unwrap();
    let (mut chord, _) = build();
    let on = solve(&mut chord, &SolverOptions::default()).unwrap();
    assert!(off.termination.converged() && on.termination.converged());
    assert!(
        (on.final_cost - off.final_cost).abs() <= 1e-9 * off.final_cost,
        "{} vs {}",
        on.final_cost,
        off.final_cost
    );
    assert!(
        on.final_cost > 1.0,
        "the optimum should carry residual cost"
    );
    assert!(
        on.factorizations < off.factorizations,
        "chord: {} factorisations, plain: {}",
        on.factorizations,
        off.factorizations
    );
    for v in &ids {
        let d = plain
            .pose(*v)
            .unwrap()
            .between(&chord.pose(*v).unwrap())
            .log();
        assert!(d.amax() < 1e-6, "pose {v:?} differs by {d}");
    }
}
