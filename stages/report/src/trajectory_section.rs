//! The trajectory figure (every method's track with the track extent of each submap) and the
//! SLAM factor graph (submap origins, odometry chain, accepted and rejected registration
//! links) of one session.

use crate::charts::{Series, XyChart, palette};
use crate::figures::{Builder, method_colour};
use crate::html::Page;
use crate::inputs::CsvTable;
use crate::session_data::{METHODS, SessionData};
use seachange_core::layout::{slam_links as sl, slam_submaps as ss};
use seachange_core::navtable::NavTable;
use std::collections::BTreeMap;

/// A submap's id and its origin (east, north) in the plan view.
type Node = (String, (f64, f64));

impl Builder<'_> {
    /// The trajectory figure, then the factor graph over the submaps it placed.
    pub(crate) fn trajectory(&mut self, page: &mut Page, s: &SessionData) {
        if s.nav.is_empty() {
            page.not_available("Trajectory", "no navigation tables");
            return;
        }
        let mut series = method_tracks(s);
        let track = s.best_nav();
        let mut nodes: Vec<Node> = Vec::new();
        if let (Some(sm), Some(track)) = (&s.submaps, track) {
            let (boxes, n) = submap_boxes_and_nodes(sm, track);
            series.extend(boxes);
            nodes = n;
        }
        let chart = XyChart::plan_view(format!("{} — trajectory (site frame)", s.name), series);
        self.chart(
            page,
            &format!("{}_trajectory", s.slug),
            &chart,
            "Trajectory",
            "Vehicle track in the site NED frame (east right, north up) under each navigation method; dashed grey boxes: extent of the track during each submap.",
        );
        self.factor_graph(page, s, track, &nodes);
    }

    /// The factor graph over the submap origins `nodes` (a note when there are none).
    fn factor_graph(
        &mut self,
        page: &mut Page,
        s: &SessionData,
        track: Option<&NavTable>,
        nodes: &[Node],
    ) {
        if nodes.is_empty() {
            page.not_available(
                "Factor graph",
                "no submaps.csv with ping times from the slam stage",
            );
            return;
        }
        let g = factor_graph_series(track, nodes, s.links.as_ref());
        let chart = XyChart::plan_view(format!("{} — SLAM factor graph", s.name), g.series);
        self.chart(
            page,
            &format!("{}_factor_graph", s.slug),
            &chart,
            "Factor graph",
            &format!("Submap origins (dots) after the SLAM solve, odometry links between consecutive submaps (black), {} accepted (blue) and {} rejected (dashed vermillion) registration links.", g.accepted, g.rejected),
        );
    }
}

/// The (east, north) points of a track.
fn plan_points(t: &NavTable) -> Vec<(f64, f64)> {
    t.east_m
        .iter()
        .zip(&t.north_m)
        .map(|(&e, &n)| (e, n))
        .collect()
}

/// One line per method with a navigation table, in METHODS order.
fn method_tracks(s: &SessionData) -> Vec<Series> {
    METHODS
        .iter()
        .filter_map(|m| {
            let t = s.nav.get(m)?;
            Some(Series::line(Some(m), method_colour(m), plan_points(t)))
        })
        .collect()
}

/// The columns of `submaps.csv` the plan views use (by name, or by tokens in the name).
struct SubmapColumns {
    id: Option<usize>,
    first: Option<usize>,
    last: Option<usize>,
    north: Option<usize>,
    east: Option<usize>,
}

impl SubmapColumns {
    fn find(sm: &CsvTable) -> Self {
        SubmapColumns {
            id: sm.col_like(&[ss::ID, "submap"], &[]),
            first: sm.col_like(&[ss::FIRST_PING_TIME, "first_time"], &["first"]),
            last: sm.col_like(&[ss::LAST_PING_TIME, "last_time"], &["last"]),
            north: sm.col_like(
                &["origin_north_after_m", ss::NORTH_AFTER_M],
                &["north", "after"],
            ),
            east: sm.col_like(
                &["origin_east_after_m", ss::EAST_AFTER_M],
                &["east", "after"],
            ),
        }
    }
}

/// Per submap with a ping span: a dashed box around the track's extent during the span
/// (labelled once) and the submap's node — its origin after the solve when `submaps.csv`
/// has it, else the track position at its first ping.
fn submap_boxes_and_nodes(sm: &CsvTable, track: &NavTable) -> (Vec<Series>, Vec<Node>) {
    let c = SubmapColumns::find(sm);
    let (mut boxes, mut nodes) = (Vec::new(), Vec::new());
    for r in 0..sm.rows.len() {
        let (Some(a), Some(b)) = (
            c.first.and_then(|k| sm.f64(r, k)),
            c.last.and_then(|k| sm.f64(r, k)),
        ) else {
            continue;
        };
        if let Some(extent) = track_extent(track, a, b) {
            boxes.push(submap_box(extent, boxes.is_empty()));
        }
        let id = c.id.and_then(|k| sm.text(r, k)).unwrap_or("").to_string();
        let solved = match (
            c.north.and_then(|k| sm.f64(r, k)),
            c.east.and_then(|k| sm.f64(r, k)),
        ) {
            (Some(n), Some(e)) => Some((e, n)),
            _ => None,
        };
        if let Some(p) = solved.or_else(|| track_position_at(track, a)) {
            nodes.push((id, p));
        }
    }
    (boxes, nodes)
}

/// The north and east extent `[n0, n1, e0, e1]` of the track rows with time in [a, b];
/// `None` when no row is (or a position is NaN throughout).
fn track_extent(track: &NavTable, a: f64, b: f64) -> Option<[f64; 4]> {
    let (mut n0, mut n1, mut e0, mut e1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for i in 0..track.len() {
        let t = track.time_s.get(i).copied().unwrap_or(f64::NAN);
        if t >= a && t <= b {
            let (n, e) = (
                track.north_m.get(i).copied().unwrap_or(f64::NAN),
                track.east_m.get(i).copied().unwrap_or(f64::NAN),
            );
            n0 = n0.min(n);
            n1 = n1.max(n);
            e0 = e0.min(e);
            e1 = e1.max(e);
        }
    }
    (n1 >= n0 && e1 >= e0).then_some([n0, n1, e0, e1])
}

/// The dashed grey outline of a track extent; the first one carries the legend label.
fn submap_box([n0, n1, e0, e1]: [f64; 4], first: bool) -> Series {
    Series {
        label: first.then(|| "submap track extent".to_string()),
        width: 1.5,
        dashed: true,
        ..Series::line(
            None,
            palette::GREY,
            vec![(e0, n0), (e1, n0), (e1, n1), (e0, n1), (e0, n0)],
        )
    }
}

/// The track's (east, north) interpolated at time `t` (clamped to its ends).
fn track_position_at(track: &NavTable, t: f64) -> Option<(f64, f64)> {
    let interp = seachange_core::series::interp_clamped;
    match (
        interp(&track.time_s, &track.east_m, t),
        interp(&track.time_s, &track.north_m, t),
    ) {
        (Some(e), Some(n)) => Some((e, n)),
        _ => None,
    }
}

/// The factor graph's series and link counts.
struct FactorGraph {
    series: Vec<Series>,
    accepted: usize,
    rejected: usize,
}

/// The factor graph: the track in light grey, the odometry chain between consecutive nodes,
/// the registration links of `links.csv` between known nodes, and the nodes as dots.
fn factor_graph_series(
    track: Option<&NavTable>,
    nodes: &[Node],
    links: Option<&CsvTable>,
) -> FactorGraph {
    let mut series = Vec::new();
    if let Some(t) = track {
        series.push(Series {
            width: 1.5,
            ..Series::line(Some("track"), [200, 200, 200], plan_points(t))
        });
    }
    series.extend(odometry_series(nodes));
    let (registrations, accepted, rejected) = match links {
        Some(l) => registration_series(l, nodes),
        None => (Vec::new(), 0, 0),
    };
    series.extend(registrations);
    series.push(Series {
        dots: true,
        width: 4.0,
        ..Series::line(
            Some("submap origin"),
            palette::BLACK,
            nodes.iter().map(|(_, p)| *p).collect(),
        )
    });
    FactorGraph {
        series,
        accepted,
        rejected,
    }
}

/// Black segments between consecutive nodes; the first carries the legend label.
fn odometry_series(nodes: &[Node]) -> Vec<Series> {
    nodes
        .windows(2)
        .enumerate()
        .filter_map(|(i, w)| match w {
            [(_, a), (_, b)] => Some(Series::line(
                (i == 0).then_some("odometry (DR) link"),
                palette::BLACK,
                vec![*a, *b],
            )),
            _ => None,
        })
        .collect()
}

/// One segment per link of `links.csv` whose two submaps are nodes: accepted solid blue,
/// rejected dashed vermillion, each kind labelled once; with the two counts.
fn registration_series(l: &CsvTable, nodes: &[Node]) -> (Vec<Series>, usize, usize) {
    let pos: BTreeMap<&str, (f64, f64)> = nodes.iter().map(|(id, p)| (id.as_str(), *p)).collect();
    let (ca, cb, cacc) = (l.col(sl::A), l.col(sl::B), l.col(sl::ACCEPTED));
    let (mut series, mut n_acc, mut n_rej) = (Vec::new(), 0usize, 0usize);
    for r in 0..l.rows.len() {
        let (Some(a), Some(b)) = (ca.and_then(|c| l.text(r, c)), cb.and_then(|c| l.text(r, c)))
        else {
            continue;
        };
        let (Some(&pa), Some(&pb)) = (pos.get(a), pos.get(b)) else {
            continue;
        };
        let acc = cacc.and_then(|c| l.bool(r, c)).unwrap_or(false);
        let (label, colour, dashed) = if acc {
            n_acc += 1;
            (
                (n_acc == 1).then_some("accepted registration"),
                palette::BLUE,
                false,
            )
        } else {
            n_rej += 1;
            (
                (n_rej == 1).then_some("rejected registration"),
                palette::VERMILLION,
                true,
            )
        };
        series.push(Series {
            dashed,
            width: 2.5,
            ..Series::line(label, colour, vec![pa, pb])
        });
    }
    (series, n_acc, n_rej)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    fn table(headers: &[&str], rows: &[&[&str]]) -> CsvTable {
        CsvTable {
            path: PathBuf::from("t.csv"),
            headers: headers.iter().map(|h| h.to_string()).collect(),
            rows: rows
                .iter()
                .map(|r| r.iter().map(|c| c.to_string()).collect())
                .collect(),
        }
    }

    /// A straight track: at time 10 + i, north i and east 2 i.
    fn track(n: usize) -> NavTable {
        NavTable {
            time_s: (0..n).map(|i| 10.0 + i as f64).collect(),
            north_m: (0..n).map(|i| i as f64).collect(),
            east_m: (0..n).map(|i| 2.0 * i as f64).collect(),
            ..NavTable::default()
        }
    }

    #[test]
    fn extent_covers_the_rows_inside_the_span_only() {
        let t = track(10);
        assert_eq!(track_extent(&t, 12.0, 14.5), Some([2.0, 4.0, 4.0, 8.0]));
        assert_eq!(track_extent(&t, 13.0, 13.0), Some([3.0, 3.0, 6.0, 6.0]));
        assert_eq!(track_extent(&t, 30.0, 40.0), None);
    }

    #[test]
    fn nodes_use_the_solved_origin_else_the_track_at_the_first_ping() {
        let t = track(10);
        let sm = table(
            &[
                "id",
                "first_ping_time",
                "last_ping_time",
                "origin_north_after_m",
                "origin_east_after_m",
            ],
            &[
                &["0", "10", "13", "0.5", "1.5"],
                &["1", "13.5", "16", "", ""],
                &["2", "", "19", "1", "1"],
            ],
        );
        let (boxes, nodes) = submap_boxes_and_nodes(&sm, &t);
        assert_eq!(boxes.len(), 2);
        assert_eq!(boxes[0].label.as_deref(), Some("submap track extent"));
        assert_eq!(boxes[1].label, None);
        assert!(boxes.iter().all(|b| b.dashed && b.points.len() == 5));
        // Row 2 has no first ping time: neither box nor node.
        assert_eq!(
            nodes,
            vec![("0".to_string(), (1.5, 0.5)), ("1".to_string(), (7.0, 3.5))]
        );
    }

    #[test]
    fn registration_links_between_known_nodes_are_counted_and_labelled_once() {
        let nodes: Vec<Node> = vec![
            ("0".into(), (0.0, 0.0)),
            ("1".into(), (1.0, 0.0)),
            ("2".into(), (2.0, 0.0)),
        ];
        let links = table(
            &["a", "b", "accepted"],
            &[
                &["0", "2", "true"],
                &["1", "2", "false"],
                &["0", "1", "1"],
                &["0", "9", "true"],
                &["1", "0", "maybe"],
            ],
        );
        let (s, acc, rej) = registration_series(&links, &nodes);
        // 0–9 has no node; "maybe" counts as rejected.
        assert_eq!((acc, rej), (2, 2));
        let labels: Vec<_> = s.iter().map(|x| x.label.clone()).collect();
        assert_eq!(
            labels,
            [
                Some("accepted registration".to_string()),
                Some("rejected registration".to_string()),
                None,
                None
            ]
        );
        assert_eq!(s[0].points, vec![(0.0, 0.0), (2.0, 0.0)]);
        assert!(s[1].dashed && !s[0].dashed);
    }

    #[test]
    fn factor_graph_layers_track_odometry_links_and_origins() {
        let nodes: Vec<Node> = vec![("0".into(), (0.0, 0.0)), ("1".into(), (1.0, 1.0))];
        let t = track(3);
        let g = factor_graph_series(Some(&t), &nodes, None);
        assert_eq!((g.accepted, g.rejected), (0, 0));
        let labels: Vec<_> = g.series.iter().map(|x| x.label.clone()).collect();
        assert_eq!(
            labels,
            [
                Some("track".to_string()),
                Some("odometry (DR) link".to_string()),
                Some("submap origin".to_string())
            ]
        );
        assert!(g.series[2].dots);
        assert_eq!(odometry_series(&nodes[..1]).len(), 0);
    }
}
