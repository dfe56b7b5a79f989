//! The information view of a session (dissertation §4.2, issue 13): what SLAM should achieve
//! if its links were as informative as matchability predicts, against dead reckoning, against
//! the registrations' own σ and, on simulated data, against the true errors.
//!
//! Three horizontal graphs of the session's submaps ([`crate::chain_graph`]), each the DR
//! chain (`Qₖ` = growth of the DR variance between the submaps' middle times, per axis, as
//! the merge's non-rigid solve; prior = DR variance at the first submap) plus:
//! * **dr**: nothing;
//! * **predicted**: every accepted link of slam's `links.csv` with the information predicted
//!   from the two submaps' windows (`matchability_<method>.csv`): `Λ = s·½(Λ_a + Λ_b)`, `Λ_w =
//!   u_w u_wᵀ/σ_weak² + u_s u_sᵀ/σ_strong²` (the predicted σ along the weak/strong directions,
//!   `unconstrained_sigma_m` where unobserved), scaled by `s` = the link's `overlap_cells` over
//!   the window's observed cells (information is a sum over the overlap), then put through
//!   slam's link noise model ([`link_information`]): no direction more certain than slam's
//!   link floor σ_f (`[slam] registration.min_sigma_m` or the sonar's range noise), and the
//!   submaps' internal DR growth `G = (g_a + g_b)/3` (g = growth of the DR variance from a
//!   submap's first to its last ping, per axis) added to the covariance, as slam adds it to a
//!   registered link, and slam's DVL-misalignment term `σ_m² J Jᵀ` (`J` from `links.csv`):
//!   `Σ = U diag(max(1/λᵢ, σ_f²)) Uᵀ + G + σ_m² J Jᵀ` over the observed directions;
//! * **registered**: the same links with the registration's own `sigma_x_m`/`sigma_y_m`
//!   (`inf` = no information).
//!
//! USBL/LBL are left out: the graphs hold only relative information, so their absolute σ is
//! the DR prior's, and the comparison that means something is *offset-removed*: the
//! covariance of `δₖ − mean δ`. With truth, the SLAM error at each submap's middle time
//! (navigation_slam.csv − truth, offset removed over the submaps compared) is scored against
//! the predicted offset-removed covariance (`nees`, 2 dof: 2 when calibrated); slam's own
//! graph also has the USBL/LBL, which can only make its error smaller than predicted. Every
//! graph's offset-removed covariance also carries the session-wide rotation and scale of the
//! track that no link observes ([`RigidModes`]: heading bias, DVL misalignment, DVL scale).

mod link_model;
mod rigid_modes;

pub use link_model::{LinkModel, link_information};
pub use rigid_modes::RigidModes;

use crate::MatchabilityError;
use crate::chain_graph::{ChainGraph, MIN_CHAIN_VAR_M2, Marginals, nees, rms_sigma_m};
use crate::metrics::WindowMetrics;
use crate::submaps::SubmapRow;
use link_model::internal_growth_m2;
use nalgebra::{Matrix2, Vector2};
use seachange_core::atomic::write_atomic_with;
use seachange_core::csv_columns::{number, read_csv_columns};
use seachange_core::navtable::NavTable;
use seachange_core::robust::median;
use seachange_slam::slam::internal_growth_covariance;
use serde::Serialize;
use std::io::Write;
use std::path::Path;

/// Header of `information_<method>.csv`.
pub const INFORMATION_HEADER: &str = "id,time_s,dr_sigma_m,slam_sigma_m,predicted_sigma_m,dr_relative_sigma_m,predicted_relative_sigma_m,registered_relative_sigma_m,predicted_links,slam_error_north_m,slam_error_east_m,slam_error_m,dr_error_m,nees";

/// An accepted link of slam's `links.csv`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AcceptedLink {
    /// Submap ids.
    pub a: u32,
    /// Second submap id.
    pub b: u32,
    /// Registration 1-σ (north, east), m (`inf` = unconstrained).
    pub sigma_m: [f64; 2],
    /// Overlapping cells at the finest level.
    pub overlap_cells: f64,
    /// Bias of the link offset per radian of DVL yaw misalignment (slam's
    /// `misalignment_jacobian_*_m_per_rad`, north/east), m/rad; NaN where slam has none.
    pub misalignment_jacobian_m: [f64; 2],
}

/// A submap's (SLAM, DR) horizontal errors against truth (north, east), m.
type ErrorPair = (Option<[f64; 2]>, Option<[f64; 2]>);

/// The accepted links of `links.csv`.
pub fn read_accepted_links(path: &Path) -> Result<Vec<AcceptedLink>, MatchabilityError> {
    use seachange_core::layout::slam_links as l;
    let rows = read_csv_columns(
        path,
        &[
            l::A,
            l::B,
            l::ACCEPTED,
            l::SIGMA_X_M,
            l::SIGMA_Y_M,
            l::OVERLAP_CELLS,
            l::MISALIGNMENT_JACOBIAN_X,
            l::MISALIGNMENT_JACOBIAN_Y,
        ],
    )
    .map_err(MatchabilityError::Input)?;
    let mut out = Vec::new();
    for (i, r) in rows.iter().enumerate() {
        if r[2].trim() != "1" {
            continue;
        }
        let id = |s: &str| s.trim().parse::<u32>().ok();
        let (Some(a), Some(b)) = (id(&r[0]), id(&r[1])) else {
            return Err(MatchabilityError::Input(format!(
                "{}:{}: submap ids `{}`, `{}` are not integers",
                path.display(),
                i + 2,
                r[0],
                r[1]
            )));
        };
        out.push(AcceptedLink {
            a,
            b,
            sigma_m: [number(&r[3]), number(&r[4])],
            overlap_cells: number(&r[5]),
            misalignment_jacobian_m: [number(&r[6]), number(&r[7])],
        });
    }
    Ok(out)
}

/// One submap's row of `information_<method>.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct InformationRow {
    /// Submap id.
    pub id: u32,
    /// Middle time of the submap, s.
    pub time_s: f64,
    /// DR 1-σ (RMS per horizontal axis) at that time (navigation_dr.csv), m.
    pub dr_sigma_m: f64,
    /// SLAM's achieved marginal 1-σ there (navigation_slam.csv; with USBL/LBL), m.
    pub slam_sigma_m: f64,
    /// Predicted graph, absolute (DR prior, no USBL), m.
    pub predicted_sigma_m: f64,
    /// DR chain, offset removed, m.
    pub dr_relative_sigma_m: f64,
    /// Predicted graph, offset removed, m.
    pub predicted_relative_sigma_m: f64,
    /// Graph with the registrations' own link σ, offset removed, m.
    pub registered_relative_sigma_m: f64,
    /// Accepted links of this submap with a predicted information.
    pub predicted_links: usize,
    /// SLAM error against truth, offset removed (north, east), m (NaN without truth).
    pub slam_error_m: [f64; 2],
    /// DR error against truth, offset removed, norm, m.
    pub dr_error_m: f64,
    /// `eᵀC⁻¹e` of the SLAM error against the predicted offset-removed covariance.
    pub nees: f64,
}

/// The session's numbers (summary.json `sessions.<s>.matchability.information`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct InformationSummary {
    /// Submaps in the graphs.
    pub submaps: usize,
    /// Accepted links of links.csv.
    pub links: usize,
    /// Of which with a predicted information (both windows scored).
    pub links_predicted: usize,
    /// Medians over the submaps of the offset-removed 1-σ, m.
    pub median_dr_relative_sigma_m: Option<f64>,
    /// Predicted.
    pub median_predicted_relative_sigma_m: Option<f64>,
    /// Registered.
    pub median_registered_relative_sigma_m: Option<f64>,
    /// Submaps compared with truth (0 without truth).
    pub truth_submaps: usize,
    /// RMS of the SLAM error per axis, offset removed, m.
    pub slam_rms_error_m: Option<f64>,
    /// RMS of the DR error per axis, offset removed, m.
    pub dr_rms_error_m: Option<f64>,
    /// Mean NEES (2 dof) of the SLAM error against the predicted covariance.
    pub nees_mean: Option<f64>,
    /// Mean NEES of the SLAM error against the registered graph's covariance.
    pub registered_nees_mean: Option<f64>,
    /// Mean NEES of the DR error against the DR chain's covariance.
    pub dr_nees_mean: Option<f64>,
}

/// Horizontal variance (north, east) of `nav` at `t`, linear between samples; `None` outside.
fn var_at(nav: &NavTable, t: f64) -> Option<[f64; 2]> {
    let n = nav.len();
    if n == 0 || !t.is_finite() {
        return None;
    }
    let v = |i: usize| [nav.sigma_north_m[i].powi(2), nav.sigma_east_m[i].powi(2)];
    let k = nav.time_s.partition_point(|&x| x <= t);
    let out = match k {
        0 => (nav.time_s[0] == t).then(|| v(0))?,
        k if k >= n => (nav.time_s[n - 1] == t).then(|| v(n - 1))?,
        k => {
            let (t0, t1) = (nav.time_s[k - 1], nav.time_s[k]);
            let w = if t1 > t0 { (t - t0) / (t1 - t0) } else { 0.0 };
            let (a, b) = (v(k - 1), v(k));
            [a[0] + w * (b[0] - a[0]), a[1] + w * (b[1] - a[1])]
        }
    };
    out.iter().all(|x| x.is_finite()).then_some(out)
}

/// The predicted 2 × 2 horizontal information of a window (north, east), m⁻².
pub fn window_information(m: &WindowMetrics) -> Matrix2<f64> {
    let i = &m.information;
    let t = if i.weak_direction_deg.is_finite() {
        i.weak_direction_deg.to_radians()
    } else {
        0.0
    };
    let (u, v) = (
        Vector2::new(t.cos(), t.sin()),
        Vector2::new(-t.sin(), t.cos()),
    );
    let inv = |s: f64| {
        if s.is_finite() && s > 0.0 {
            1.0 / (s * s)
        } else {
            0.0
        }
    };
    u * u.transpose() * inv(i.sigma_weak_m) + v * v.transpose() * inv(i.sigma_strong_m)
}

/// A submap of the graphs: its index in `windows`, middle time (s) and DR variance there
/// (north, east), m².
type Node = (usize, f64, [f64; 2]);

/// Inverse variance of a 1-σ `s`, m⁻²; 0 (no information) unless `s` is finite and positive.
fn inverse_variance(s: f64) -> f64 {
    if s.is_finite() && s > 0.0 {
        1.0 / (s * s)
    } else {
        0.0
    }
}

/// The summary before anything is solved: only the count of accepted links is known.
fn empty_summary(links: usize) -> InformationSummary {
    InformationSummary {
        submaps: 0,
        links,
        links_predicted: 0,
        median_dr_relative_sigma_m: None,
        median_predicted_relative_sigma_m: None,
        median_registered_relative_sigma_m: None,
        truth_submaps: 0,
        slam_rms_error_m: None,
        dr_rms_error_m: None,
        nees_mean: None,
        registered_nees_mean: None,
        dr_nees_mean: None,
    }
}

/// Submaps with a DR variance at their middle time, in time order (ties by window index).
fn graph_nodes(windows: &[SubmapRow], dr: &NavTable) -> Vec<Node> {
    let mut nodes: Vec<Node> = windows
        .iter()
        .enumerate()
        .filter_map(|(k, w)| {
            let t = 0.5 * (w.span.first_ping_time_s + w.span.last_ping_time_s);
            var_at(dr, t).map(|v| (k, t, v))
        })
        .collect();
    nodes.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
    nodes
}

/// The DR chain over non-empty `nodes`: prior = the first node's variance, `Qₖ` = growth of
/// the variance between consecutive nodes (at least [`MIN_CHAIN_VAR_M2`]), no links.
fn dr_chain(nodes: &[Node]) -> ChainGraph {
    let chain: Vec<[f64; 2]> = nodes
        .windows(2)
        .map(|w| std::array::from_fn(|a| (w[1].2[a] - w[0].2[a]).max(MIN_CHAIN_VAR_M2)))
        .collect();
    ChainGraph {
        first_var_m2: nodes[0].2,
        chain_var_m2: chain,
        links: Vec::new(),
    }
}

/// The predicted and registered graphs: `dr_graph` plus the accepted `links` between submaps
/// in `nodes`, and the number of predicted links per node.
struct LinkedGraphs {
    /// Links with the information predicted from the two windows.
    predicted: ChainGraph,
    /// Links with the registrations' own σ.
    registered: ChainGraph,
    /// Predicted links per node (`nodes` order).
    per_submap: Vec<usize>,
    /// Links with a predicted information.
    links_predicted: usize,
}

/// Add every accepted link whose submaps are both in `nodes` to copies of `dr_graph`.
fn link_graphs(
    windows: &[SubmapRow],
    links: &[AcceptedLink],
    nodes: &[Node],
    dr_graph: &ChainGraph,
    model: &LinkModel<'_>,
) -> LinkedGraphs {
    let growth = |k: usize| internal_growth_m2(&windows[k], model.dr);
    let index_of = |id: u32| nodes.iter().position(|&(k, _, _)| windows[k].span.id == id);
    let mut g = LinkedGraphs {
        predicted: dr_graph.clone(),
        registered: dr_graph.clone(),
        per_submap: vec![0usize; nodes.len()],
        links_predicted: 0,
    };
    for l in links {
        let (Some(a), Some(b)) = (index_of(l.a), index_of(l.b)) else {
            continue;
        };
        g.registered.links.push((
            a,
            b,
            Matrix2::new(
                inverse_variance(l.sigma_m[0]),
                0.0,
                0.0,
                inverse_variance(l.sigma_m[1]),
            ),
        ));
        let (wa, wb) = (&windows[nodes[a].0].metrics, &windows[nodes[b].0].metrics);
        let (Some(wa), Some(wb)) = (wa, wb) else {
            continue;
        };
        let cells = 0.5 * (wa.coverage + wb.coverage) * model.window_cells;
        let s = if l.overlap_cells.is_finite() && l.overlap_cells > 0.0 && cells > 0.0 {
            l.overlap_cells / cells
        } else {
            1.0
        };
        let windows_info = (window_information(wa) + window_information(wb)) * (0.5 * s);
        let (ga, gb) = (growth(nodes[a].0), growth(nodes[b].0));
        let info = link_information(
            &windows_info,
            model.sigma_floor_m,
            &(internal_growth_covariance(ga, gb) + model.misalignment_covariance(l)),
        );
        g.predicted.links.push((a, b, info));
        g.per_submap[a] += 1;
        g.per_submap[b] += 1;
        g.links_predicted += 1;
    }
    g
}

/// Errors against truth at the nodes' middle times, offset removed over the nodes with both.
struct TruthErrors {
    /// SLAM error per node (north, east), m; `None` where not compared.
    slam: Vec<Option<[f64; 2]>>,
    /// DR error per node, m.
    dr: Vec<Option<[f64; 2]>>,
    /// Which nodes are compared (empty when none is).
    over: Vec<bool>,
    /// Nodes compared.
    compared: usize,
}

/// The SLAM and DR errors of every node against `truth`, each with its mean over the nodes
/// compared (those with both errors finite) removed.
fn truth_errors(
    nodes: &[Node],
    dr: &NavTable,
    slam: &NavTable,
    truth: Option<&NavTable>,
) -> TruthErrors {
    let err = |nav: &NavTable, t: f64| -> Option<[f64; 2]> {
        let (e, p) = (nav.pose_at(t)?, truth?.pose_at(t)?);
        let v = [e.north_m - p.north_m, e.east_m - p.east_m];
        v.iter().all(|x| x.is_finite()).then_some(v)
    };
    let raw: Vec<ErrorPair> = nodes
        .iter()
        .map(|&(_, t, _)| match (err(slam, t), err(dr, t)) {
            (Some(s), Some(d)) => (Some(s), Some(d)),
            _ => (None, None),
        })
        .collect();
    let compared: Vec<bool> = raw.iter().map(|r| r.0.is_some()).collect();
    let m = compared.iter().filter(|c| **c).count();
    let centred = |pick: fn(&ErrorPair) -> Option<[f64; 2]>| {
        let mean = raw.iter().filter_map(pick).fold([0.0; 2], |s, e| {
            [s[0] + e[0] / m as f64, s[1] + e[1] / m as f64]
        });
        raw.iter()
            .map(|r| pick(r).map(|e| [e[0] - mean[0], e[1] - mean[1]]))
            .collect::<Vec<_>>()
    };
    let (slam_err, dr_err) = if m > 0 {
        (centred(|r| r.0), centred(|r| r.1))
    } else {
        (vec![None; nodes.len()], vec![None; nodes.len()])
    };
    TruthErrors {
        slam: slam_err,
        dr: dr_err,
        over: if m > 0 { compared } else { Vec::new() },
        compared: m,
    }
}

/// The NEES of the compared nodes against the predicted, registered and DR graphs.
#[derive(Debug, Default)]
struct NeesSamples {
    /// SLAM error against the predicted covariance.
    predicted: Vec<f64>,
    /// SLAM error against the registered covariance.
    registered: Vec<f64>,
    /// DR error against the DR chain's covariance.
    dr: Vec<f64>,
}

/// The marginals of the three graphs.
struct Solved {
    /// DR chain.
    dr: Marginals,
    /// Predicted graph.
    predicted: Marginals,
    /// Registered graph.
    registered: Marginals,
}

/// One row per node, and the NEES samples of the compared nodes.
fn information_rows(
    windows: &[SubmapRow],
    nodes: &[Node],
    navs: [&NavTable; 2],
    errors: &TruthErrors,
    solved: &Solved,
    per_submap: &[usize],
) -> (Vec<InformationRow>, NeesSamples) {
    let [dr, slam] = navs;
    let (d, p, r) = (&solved.dr, &solved.predicted, &solved.registered);
    let sigma =
        |nav: &NavTable, t: f64| var_at(nav, t).map_or(f64::NAN, |v| (0.5 * (v[0] + v[1])).sqrt());
    let mut rows = Vec::with_capacity(nodes.len());
    let mut samples = NeesSamples::default();
    for (i, &(k, t, _)) in nodes.iter().enumerate() {
        let (se, de) = (errors.slam[i], errors.dr[i]);
        let n = se.map_or(f64::NAN, |e| nees(e, &p.relative[i]));
        if let (Some(se), Some(de)) = (se, de) {
            samples.predicted.push(n);
            samples.registered.push(nees(se, &r.relative[i]));
            samples.dr.push(nees(de, &d.relative[i]));
        }
        rows.push(InformationRow {
            id: windows[k].span.id,
            time_s: t,
            dr_sigma_m: sigma(dr, t),
            slam_sigma_m: sigma(slam, t),
            predicted_sigma_m: rms_sigma_m(&p.absolute[i]),
            dr_relative_sigma_m: rms_sigma_m(&d.relative[i]),
            predicted_relative_sigma_m: rms_sigma_m(&p.relative[i]),
            registered_relative_sigma_m: rms_sigma_m(&r.relative[i]),
            predicted_links: per_submap[i],
            slam_error_m: se.unwrap_or([f64::NAN; 2]),
            dr_error_m: de.map_or(f64::NAN, |e| e[0].hypot(e[1])),
            nees: n,
        });
    }
    (rows, samples)
}

/// Mean of the finite values of `v`; `None` when there are none.
fn finite_mean(v: &[f64]) -> Option<f64> {
    let ok: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    (!ok.is_empty()).then(|| ok.iter().sum::<f64>() / ok.len() as f64)
}

/// RMS per axis of the errors present in `e`; `None` when there are none.
fn rms_error_m(e: &[Option<[f64; 2]>]) -> Option<f64> {
    let v: Vec<f64> = e
        .iter()
        .flatten()
        .map(|e| 0.5 * (e[0] * e[0] + e[1] * e[1]))
        .collect();
    finite_mean(&v).map(f64::sqrt)
}

/// Fill `summary`'s medians, error RMS and NEES means from the rows and samples.
fn summarise_rows(
    summary: &mut InformationSummary,
    rows: &[InformationRow],
    errors: &TruthErrors,
    samples: &NeesSamples,
) {
    let finite = |v: f64| v.is_finite().then_some(v);
    let med = |f: fn(&InformationRow) -> f64| finite(median(rows.iter().map(f)));
    summary.submaps = rows.len();
    summary.median_dr_relative_sigma_m = med(|r| r.dr_relative_sigma_m);
    summary.median_predicted_relative_sigma_m = med(|r| r.predicted_relative_sigma_m);
    summary.median_registered_relative_sigma_m = med(|r| r.registered_relative_sigma_m);
    summary.truth_submaps = errors.compared;
    summary.slam_rms_error_m = rms_error_m(&errors.slam);
    summary.dr_rms_error_m = rms_error_m(&errors.dr);
    summary.nees_mean = finite_mean(&samples.predicted);
    summary.registered_nees_mean = finite_mean(&samples.registered);
    summary.dr_nees_mean = finite_mean(&samples.dr);
}

/// The information view's rows and summary. `windows` are the per-submap rows of
/// [`crate::submaps::score_submaps`] (submaps.csv order), `model` the DR navigation, slam's
/// link floor and the cells of a full window, `truth` the true trajectory when the bundle has
/// one.
pub fn information_view(
    windows: &[SubmapRow],
    links: &[AcceptedLink],
    model: &LinkModel<'_>,
    slam: &NavTable,
    truth: Option<&NavTable>,
) -> Result<(Vec<InformationRow>, InformationSummary), MatchabilityError> {
    let dr = model.dr;
    let mut summary = empty_summary(links.len());
    let nodes = graph_nodes(windows, dr);
    if nodes.is_empty() {
        return Ok((Vec::new(), summary));
    }
    let dr_graph = dr_chain(&nodes);
    let linked = link_graphs(windows, links, &nodes, &dr_graph, model);
    summary.links_predicted = linked.links_predicted;
    let errors = truth_errors(&nodes, dr, slam, truth);
    let positions: Vec<[f64; 2]> = nodes.iter().map(|n| windows[n.0].ned_m).collect();
    let member: Vec<bool> = (0..nodes.len())
        .map(|k| errors.over.is_empty() || errors.over[k])
        .collect();
    let modes = model.rigid_modes.covariances(&positions, &member);
    let solve = |g: &ChainGraph| -> Result<Marginals, MatchabilityError> {
        let mut m = g.marginals(&errors.over)?;
        for (r, c) in m.relative.iter_mut().zip(&modes) {
            *r += c;
        }
        Ok(m)
    };
    let solved = Solved {
        dr: solve(&dr_graph)?,
        predicted: solve(&linked.predicted)?,
        registered: solve(&linked.registered)?,
    };
    let (rows, samples) = information_rows(
        windows,
        &nodes,
        [dr, slam],
        &errors,
        &solved,
        &linked.per_submap,
    );
    summarise_rows(&mut summary, &rows, &errors, &samples);
    Ok((rows, summary))
}

/// Write the rows to `path`.
pub fn write_information_csv(
    path: &Path,
    rows: &[InformationRow],
) -> Result<(), MatchabilityError> {
    write_atomic_with(path, |w| {
        writeln!(w, "{INFORMATION_HEADER}")?;
        for r in rows {
            writeln!(
                w,
                "{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                r.id,
                r.time_s,
                r.dr_sigma_m,
                r.slam_sigma_m,
                r.predicted_sigma_m,
                r.dr_relative_sigma_m,
                r.predicted_relative_sigma_m,
                r.registered_relative_sigma_m,
                r.predicted_links,
                r.slam_error_m[0],
                r.slam_error_m[1],
                r.slam_error_m[0].hypot(r.slam_error_m[1]),
                r.dr_error_m,
                r.nees
            )?;
        }
        Ok(())
    })?;
    Ok(())
}

#[cfg(test)]
mod tests;
