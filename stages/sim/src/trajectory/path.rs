//! The survey pattern as a path: lawnmower lines (alternating direction, `line_spacing_m`
//! apart) followed by cross lines, with every corner replaced by a tangent circular arc so the
//! track direction is continuous. Parameterised by arc length.

use crate::features::Local;
use crate::scenario::PatternSpec;
use seachange_core::frames::wrap_pi;

#[derive(Debug, Clone, Copy)]
enum Seg {
    Line {
        a: [f64; 2],
        dir: [f64; 2],
    },
    Arc {
        center: [f64; 2],
        radius: f64,
        alpha0: f64,
        sgn: f64,
    },
}

/// A continuous 2-D path parameterised by arc length.
#[derive(Debug, Clone)]
pub struct Path2 {
    segs: Vec<(f64, f64, Seg)>,
    total: f64,
}

/// A point of the path.
#[derive(Debug, Clone, Copy)]
pub struct PathPoint {
    /// North, m.
    pub north_m: f64,
    /// East, m.
    pub east_m: f64,
    /// Track direction, rad clockwise from north.
    pub track_rad: f64,
    /// True inside a turn.
    pub turning: bool,
}

impl Path2 {
    /// Fillet the polyline `wp` with arcs of radius up to `radius`.
    pub fn filleted(wp: &[[f64; 2]], radius: f64) -> Path2 {
        let mut segs = Vec::new();
        let mut s = 0.0;
        let mut cur = match wp.first() {
            Some(&p) => p,
            None => return Path2 { segs, total: 0.0 },
        };
        let norm = |v: [f64; 2]| {
            let l = (v[0] * v[0] + v[1] * v[1]).sqrt();
            if l > 0.0 {
                [v[0] / l, v[1] / l]
            } else {
                [1.0, 0.0]
            }
        };
        let dist =
            |a: [f64; 2], b: [f64; 2]| ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
        let push_line = |segs: &mut Vec<(f64, f64, Seg)>, s: &mut f64, a: [f64; 2], b: [f64; 2]| {
            let len = dist(a, b);
            if len > 1e-9 {
                segs.push((
                    *s,
                    len,
                    Seg::Line {
                        a,
                        dir: norm([b[0] - a[0], b[1] - a[1]]),
                    },
                ));
                *s += len;
            }
        };
        for i in 1..wp.len() {
            let w = wp[i];
            if i + 1 == wp.len() {
                push_line(&mut segs, &mut s, cur, w);
                break;
            }
            let (prev, next) = (wp[i - 1], wp[i + 1]);
            let din = norm([w[0] - prev[0], w[1] - prev[1]]);
            let dout = norm([next[0] - w[0], next[1] - w[1]]);
            let cos = (din[0] * dout[0] + din[1] * dout[1]).clamp(-1.0, 1.0);
            let theta = cos.acos();
            let cross = din[0] * dout[1] - din[1] * dout[0];
            if !(1e-6..=std::f64::consts::PI - 1e-6).contains(&theta) {
                push_line(&mut segs, &mut s, cur, w);
                cur = w;
                continue;
            }
            let tan = (0.5 * theta).tan();
            let r = radius
                .min(0.5 * dist(prev, w) / tan)
                .min(0.5 * dist(w, next) / tan)
                .min(dist(cur, w) / tan);
            let t = r * tan;
            let p1 = [w[0] - din[0] * t, w[1] - din[1] * t];
            let p2 = [w[0] + dout[0] * t, w[1] + dout[1] * t];
            push_line(&mut segs, &mut s, cur, p1);
            let sgn = if cross > 0.0 { 1.0 } else { -1.0 };
            let center = [p1[0] - sgn * r * din[1], p1[1] + sgn * r * din[0]];
            let alpha0 = (p1[1] - center[1]).atan2(p1[0] - center[0]);
            let len = r * theta;
            if len > 1e-9 {
                segs.push((
                    s,
                    len,
                    Seg::Arc {
                        center,
                        radius: r,
                        alpha0,
                        sgn,
                    },
                ));
                s += len;
            }
            cur = p2;
        }
        Path2 { segs, total: s }
    }

    /// Total length, m.
    pub fn length(&self) -> f64 {
        self.total
    }

    /// The point at arc length `s` (clamped to the path).
    pub fn at(&self, s: f64) -> PathPoint {
        let i = self
            .segs
            .partition_point(|(s0, _, _)| *s0 <= s)
            .saturating_sub(1);
        let Some(&(s0, len, seg)) = self.segs.get(i) else {
            return PathPoint {
                north_m: 0.0,
                east_m: 0.0,
                track_rad: 0.0,
                turning: false,
            };
        };
        let u = (s - s0).clamp(0.0, len);
        match seg {
            Seg::Line { a, dir } => PathPoint {
                north_m: a[0] + u * dir[0],
                east_m: a[1] + u * dir[1],
                track_rad: dir[1].atan2(dir[0]),
                turning: false,
            },
            Seg::Arc {
                center,
                radius,
                alpha0,
                sgn,
            } => {
                let al = alpha0 + sgn * u / radius;
                PathPoint {
                    north_m: center[0] + radius * al.cos(),
                    east_m: center[1] + radius * al.sin(),
                    track_rad: wrap_pi(al + sgn * std::f64::consts::FRAC_PI_2),
                    turning: true,
                }
            }
        }
    }

    /// NE bounding box [n0, e0, n1, e1] of the path.
    pub fn bbox(&self) -> [f64; 4] {
        let mut b = [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ];
        let n = (self.total / 0.25).ceil() as usize + 1;
        for k in 0..=n {
            let p = self.at(self.total * k as f64 / n as f64);
            b[0] = b[0].min(p.north_m);
            b[1] = b[1].min(p.east_m);
            b[2] = b[2].max(p.north_m);
            b[3] = b[3].max(p.east_m);
        }
        b
    }
}

/// Waypoints of the lawnmower + cross-line pattern in the site frame.
pub fn pattern_waypoints(p: &PatternSpec) -> Vec<[f64; 2]> {
    let l = Local::new(p.center_north_m, p.center_east_m, p.line_heading_deg);
    let half = 0.5 * p.line_length_m;
    let ys: Vec<f64> = (0..p.lines)
        .map(|i| (i as f64 - 0.5 * (p.lines as f64 - 1.0)) * p.line_spacing_m)
        .collect();
    let mut local: Vec<[f64; 2]> = Vec::new();
    let mut x_end = half;
    for (i, &y) in ys.iter().enumerate() {
        let (x0, x1) = if i % 2 == 0 {
            (-half, half)
        } else {
            (half, -half)
        };
        local.push([x0, y]);
        local.push([x1, y]);
        x_end = x1;
    }
    if p.cross_lines > 0 {
        let y_last = ys.last().copied().unwrap_or(0.0);
        let y_first = ys.first().copied().unwrap_or(0.0);
        let out = if y_last >= y_first { 1.0 } else { -1.0 };
        let s = p.line_spacing_m;
        let y_near = y_last + out * s;
        let y_far = y_first - out * s;
        // Step outward, come back along x to the first cross line, then run the cross lines.
        local.push([x_end, y_near]);
        let m = p.cross_lines;
        let mut xs: Vec<f64> = (0..m)
            .map(|j| -half + (j as f64 + 1.0) * p.line_length_m / (m as f64 + 1.0))
            .collect();
        if x_end < 0.0 {
            xs.reverse();
        } else {
            xs.sort_by(|a, b| b.total_cmp(a));
        }
        for (j, &x) in xs.iter().enumerate() {
            let (ya, yb) = if j % 2 == 0 {
                (y_near, y_far)
            } else {
                (y_far, y_near)
            };
            local.push([x, ya]);
            local.push([x, yb]);
        }
    }
    local
        .iter()
        .map(|&[u, v]| {
            let (n, e) = l.to_ne(u, v);
            [n, e]
        })
        .collect()
}

/// The path of a pattern.
pub fn pattern_path(p: &PatternSpec) -> Path2 {
    Path2::filleted(&pattern_waypoints(p), 0.5 * p.line_spacing_m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fillet_makes_semicircles_and_continuous_track() {
        let p = PatternSpec {
            center_north_m: 0.0,
            center_east_m: 0.0,
            line_heading_deg: 0.0,
            line_length_m: 10.0,
            line_spacing_m: 2.0,
            lines: 3,
            cross_lines: 1,
            altitude_m: 4.0,
            speed_mps: 0.15,
        };
        let path = pattern_path(&p);
        // 3 lines of 10 m, 2 semicircles of r = 1 (the 2 m legs vanish), then the run-out.
        assert!(path.length() > 30.0 + 2.0 * std::f64::consts::PI - 4.0);
        let mut prev = path.at(0.0);
        let ds = 0.01;
        let mut s = ds;
        while s < path.length() {
            let q = path.at(s);
            let step =
                ((q.north_m - prev.north_m).powi(2) + (q.east_m - prev.east_m).powi(2)).sqrt();
            assert!((step - ds).abs() < 1e-6, "position jump {step} at s={s}");
            assert!(
                wrap_pi(q.track_rad - prev.track_rad).abs() < 0.02,
                "track jump at {s}"
            );
            prev = q;
            s += ds;
        }
        let b = path.bbox();
        assert!(b[0] < -4.9 && b[2] > 4.9 && b[1] < -1.9 && b[3] > 1.9);
    }
}
