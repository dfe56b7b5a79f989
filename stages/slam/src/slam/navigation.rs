//! The corrected navigation of a SLAM pass: every ping moved with its submap's solved
//! origin, dropout submaps bridged between their origin and the next one.

use super::problem::Solved;
use crate::submaps::Submap;
use nalgebra::{SMatrix, Vector3};
use seachange_core::frames::{rpy_from_rotation, wrap_pi};
use seachange_core::navtable::NavTable;
use seachange_core::state;
use seachange_nav::NavSolution;
use seachange_survey::georef::BodyPose;

/// The navigation of a dropout submap's pings, bridged between the corrected origins of the
/// dropout submap and of the next one: from the first corrected origin along a track with the
/// body-frame velocity interpolated between the dropout's two ends (`bridged_track`), plus
/// the track's miss of the next corrected origin
/// spread linearly in time (the graph placed the next origin with the links after the
/// dropout, so what the bridged track gets wrong is distributed over the dropout instead of
/// appearing as a jump at lock regain). Attitude stays the DR attitude (absolute
/// measurements). σ² per axis: the two origins' marginal variances interpolated,
/// plus the Brownian-bridge variance `a·b/(a + b)` of the DR growth `a` since the first origin
/// and `b` until the dropout's last ping.
pub(super) struct Bridge<'a> {
    dr: &'a NavSolution,
    /// The dropout submap, its corrected origin state and marginal covariance.
    from: (&'a Submap, &'a [f64; 12], &'a SMatrix<f64, 12, 12>),
    /// The next submap, its corrected origin state and marginal covariance.
    to: (&'a Submap, &'a [f64; 12], &'a SMatrix<f64, 12, 12>),
}

impl Bridge<'_> {
    /// The dropout track relative to the first origin at each ping and at the next origin's
    /// time: the horizontal body-frame velocity, linear in time from the dropout's start (the
    /// last locked DVL) to the next origin (the first locked one, so a slow-down for a turn
    /// or a change of sway is followed), turned with the measured heading (an ROV keeps its
    /// surge and sway through a bottom-lock loss far better than its north and east velocity
    /// when it turns), depth from the DR (pressure).
    fn bridged_track(
        &self,
        pings: std::ops::Range<usize>,
        tb: f64,
    ) -> (Vec<Vector3<f64>>, Vector3<f64>) {
        let (ma, ..) = self.from;
        let (mb, ..) = self.to;
        let x0 = &ma.origin;
        let body_of = |x: &[f64; 12]| {
            let (s, c) = x[state::HEADING].sin_cos();
            let (vn, ve) = (x[state::VN], x[state::VE]);
            [c * vn + s * ve, -s * vn + c * ve]
        };
        let (b0, b1) = (body_of(x0), body_of(&mb.origin));
        let (ta, span) = (ma.first_time_s, (tb - ma.first_time_s).max(0.0));
        let ned = |psi: f64, t: f64| {
            let w = if span > 0.0 {
                ((t - ta) / span).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let body = [b0[0] + w * (b1[0] - b0[0]), b0[1] + w * (b1[1] - b0[1])];
            let (s, c) = psi.sin_cos();
            [c * body[0] - s * body[1], s * body[0] + c * body[1]]
        };
        let mut q = Vector3::zeros();
        let mut prev: Option<(f64, f64)> = None;
        let mut out = Vec::new();
        for i in pings {
            let (t, psi) = (self.dr.time_s[i], self.dr.state[i][state::HEADING]);
            if let Some((tp, pp)) = prev {
                let mid = pp + 0.5 * wrap_pi(psi - pp);
                let v = ned(mid, 0.5 * (t + tp));
                q.x += v[0] * (t - tp);
                q.y += v[1] * (t - tp);
            }
            q.z = self.dr.state[i][state::D] - x0[state::D];
            out.push(q);
            prev = Some((t, psi));
        }
        let mut end = q;
        if let Some((tp, pp)) = prev {
            let v = ned(pp, 0.5 * (tb + tp));
            end.x += v[0] * (tb - tp);
            end.y += v[1] * (tb - tp);
        }
        (out, end)
    }

    fn push(&self, nav: &mut NavTable, pings: std::ops::Range<usize>, from_new: Vector3<f64>) {
        let (ma, _, pa) = self.from;
        let (mb, xb, pb) = self.to;
        let pos = |x: &[f64; 12]| Vector3::new(x[state::N], x[state::E], x[state::D]);
        let (ta, tb) = (ma.first_time_s, mb.first_time_s);
        let last = ma.end_ping.saturating_sub(1).max(ma.first_ping);
        let (track, end) = self.bridged_track(pings.clone(), tb);
        // The bridged track misses the next (corrected) origin by `miss`; spread it over the
        // dropout linearly in time.
        let mut miss = pos(xb) - (from_new + end);
        // Depth is absolute (pressure): only the origins' depth corrections are interpolated.
        miss.z = (xb[state::D] - mb.origin[state::D]) - (from_new.z - ma.origin[state::D]);
        let (ca, cb) = (
            &self.dr.covariance[ma.first_ping],
            &self.dr.covariance[last],
        );
        for (i, q) in pings.zip(track) {
            let xi = &self.dr.state[i];
            let t = self.dr.time_s[i];
            let w = if tb > ta {
                ((t - ta) / (tb - ta)).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let p = from_new + q + miss * w;
            let pi = &self.dr.covariance[i];
            let sigma = [0, 1, 2].map(|j| {
                let a = (pi[(j, j)] - ca[(j, j)]).max(0.0);
                let b = (cb[(j, j)] - pi[(j, j)]).max(0.0);
                let bridge = if a + b > 0.0 { a * b / (a + b) } else { 0.0 };
                ((1.0 - w) * pa[(j, j)] + w * pb[(j, j)] + bridge)
                    .max(0.0)
                    .sqrt()
            });
            let rpy = [xi[state::ROLL], xi[state::PITCH], xi[state::HEADING]];
            nav.push(t, [p.x, p.y, p.z], rpy, sigma);
        }
    }
}

/// The corrected navigation at every ping: each submap's pings moved with its solved origin
/// (rigidly with 4-DoF links, translated with 3-DoF ones), dropout submaps bridged to the
/// next origin ([`Bridge`]); σ from the origin's marginal plus the DR growth since it.
pub(super) fn corrected_navigation(
    maps: &[Submap],
    dr: &NavSolution,
    s: &Solved,
    with_yaw: bool,
) -> NavTable {
    let mut nav = NavTable::default();
    for (k, m) in maps.iter().enumerate() {
        let o_new = BodyPose::from_state(s.states.get(k).unwrap_or(&m.origin));
        let nan = SMatrix::<f64, 12, 12>::from_element(f64::NAN);
        let pk = s.marg.get(k).unwrap_or(&nan);
        if let Some(next) = maps.get(k + 1).filter(|_| m.dropout) {
            let next_new = s.states.get(k + 1).unwrap_or(&next.origin);
            let bridge = Bridge {
                dr,
                from: (m, &m.origin, s.marg.get(k).unwrap_or(&nan)),
                to: (next, next_new, s.marg.get(k + 1).unwrap_or(&nan)),
            };
            bridge.push(&mut nav, m.first_ping..m.end_ping, o_new.position);
            continue;
        }
        push_submap_pings(&mut nav, dr, m, &o_new, pk, with_yaw);
    }
    nav
}

/// Submap `m`'s pings moved with its solved origin `o_new` (marginal covariance `pk`).
fn push_submap_pings(
    nav: &mut NavTable,
    dr: &NavSolution,
    m: &Submap,
    o_new: &BodyPose,
    pk: &SMatrix<f64, 12, 12>,
    with_yaw: bool,
) {
    let o_dr = BodyPose::from_state(&m.origin);
    let p_o = &dr.covariance[m.first_ping];
    for i in m.first_ping..m.end_ping {
        let xi = &dr.state[i];
        let pi = BodyPose::from_state(xi);
        let rel_r = o_dr.rotation.transpose() * pi.rotation;
        let rel_t = o_dr.rotation.transpose() * (pi.position - o_dr.position);
        // 4-DoF: the rigid submap moves with its origin; 3-DoF: it is translated.
        let (pos, d) = if with_yaw {
            let p = o_new.position + o_new.rotation * rel_t;
            (p, p - o_new.position)
        } else {
            (
                o_new.position + (pi.position - o_dr.position),
                Vector3::zeros(),
            )
        };
        // 3-DoF links do not inform attitude: keep the DR attitude at the ping (absolute
        // measurements), instead of adding the origin's smoothed-minus-filtered noise.
        let rpy = if with_yaw {
            rpy_from_rotation(&(o_new.rotation * rel_r))
        } else {
            [xi[state::ROLL], xi[state::PITCH], xi[state::HEADING]]
        };
        let pdr = &dr.covariance[i];
        let g = |j: usize| (pdr[(j, j)] - p_o[(j, j)]).max(0.0);
        let h = state::HEADING;
        let vn = pk[(0, 0)] - 2.0 * pk[(0, h)] * d.y + pk[(h, h)] * d.y * d.y + g(0);
        let ve = pk[(1, 1)] + 2.0 * pk[(1, h)] * d.x + pk[(h, h)] * d.x * d.x + g(1);
        let vd = pk[(2, 2)] + g(2);
        nav.push(
            dr.time_s[i],
            [pos.x, pos.y, pos.z],
            rpy,
            [vn.max(0.0).sqrt(), ve.max(0.0).sqrt(), vd.max(0.0).sqrt()],
        );
    }
}
