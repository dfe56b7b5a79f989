//! Analytic site features: hull mound with frames, objects (cannons, anchors, ballast stones)
//! made of capsules and half-ellipsoids, test pits and spoil piles.
//!
//! Local coordinates of a feature with direction ψ (degrees clockwise from north):
//! u = Δn cos ψ + Δe sin ψ (along), v = −Δn sin ψ + Δe cos ψ (to starboard).
//!
//! * Mound: h = H (1 − x⁴)(1 − y²) for |x|, |y| < 1 with x = 2u/L, y = 2v/W (flat-topped along
//!   the keel, rounded across), plus frames: ridges of height h_f · cos²(π d / w_f) where d is
//!   the along-keel distance to the nearest frame station k·spacing, over |x| < 0.85, tapered
//!   out near the sides, scaled by a per-frame exposure in [0.2, 1] (hash of k) and buried
//!   over the keel (|y| < 0.2, fading in by |y| = 0.4).
//! * Capsule (cannon barrel, anchor shank/arms/stock): distance d from the axis segment,
//!   radius r(s) linear along it; h = c + √(r² − d²) with the axis at height c above the local
//!   surface (c = r(1 − 2·burial)); clipped at 0.
//! * Half-ellipsoid (stone, fluke): h = c √(1 − (u/a)² − (v/b)²).
//! * Pit: depth D · s(u) · s(v), s = smoothstep of the distance inside the rectangle over a
//!   wall width w = min(0.12 m, half side): vertical-ish walls, flat floor.
//! * Spoil: h = H exp(−r² / 2σ²) with σ = radius / 2.
//! * Sheet (scour or deposit, the subtle change of an excavation: thruster-wash scour, plume
//!   deposit, infill): a thin layer of thickness T over an ellipse of semi-axes (a, b),
//!   h = ±T · smoothstep(a·b·(1 − ρ) / (t·√(a² + b²)/√2)) with ρ = √((u/a)² + (v/b)²) and t the
//!   rim taper width (a·b·(1 − ρ)/… is ≈ the distance inside the rim): flat over the middle,
//!   fading to 0 over ≈ t at the rim.

use crate::scenario::{
    AnchorSpec, BallastSpec, CannonSpec, PitSpec, SheetSpec, SpoilSpec, WreckSpec,
};
use crate::texture::{mix64, unit};

/// Local frame of a feature.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Local {
    n0: f64,
    e0: f64,
    cos: f64,
    sin: f64,
}

impl Local {
    pub(crate) fn new(n0: f64, e0: f64, heading_deg: f64) -> Self {
        let a = heading_deg.to_radians();
        Local {
            n0,
            e0,
            cos: a.cos(),
            sin: a.sin(),
        }
    }

    #[inline]
    pub(crate) fn uv(&self, n: f64, e: f64) -> (f64, f64) {
        let (dn, de) = (n - self.n0, e - self.e0);
        (
            dn * self.cos + de * self.sin,
            -dn * self.sin + de * self.cos,
        )
    }

    pub(crate) fn to_ne(self, u: f64, v: f64) -> (f64, f64) {
        (
            self.n0 + u * self.cos - v * self.sin,
            self.e0 + u * self.sin + v * self.cos,
        )
    }

    /// Axis-aligned NE box of the local rectangle |u| ≤ hu, |v| ≤ hv.
    pub(crate) fn bbox(&self, hu: f64, hv: f64) -> [f64; 4] {
        let du = hu * self.cos.abs() + hv * self.sin.abs();
        let dv = hu * self.sin.abs() + hv * self.cos.abs();
        [self.n0 - du, self.e0 - dv, self.n0 + du, self.e0 + dv]
    }
}

#[inline]
fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// The hull mound.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Mound {
    local: Local,
    half_len: f64,
    half_wid: f64,
    height: f64,
    frame_spacing: f64,
    frame_width: f64,
    frame_height: f64,
}

impl Mound {
    pub(crate) fn new(w: &WreckSpec) -> Self {
        Mound {
            local: Local::new(w.north_m, w.east_m, w.heading_deg),
            half_len: 0.5 * w.length_m,
            half_wid: 0.5 * w.width_m,
            height: w.height_m,
            frame_spacing: w.frame_spacing_m.max(1e-3),
            frame_width: w.frame_width_m.max(1e-3),
            frame_height: w.frame_height_m,
        }
    }

    pub(crate) fn bbox(&self) -> [f64; 4] {
        self.local.bbox(self.half_len, self.half_wid)
    }

    /// Height above the sediment, m (0 outside).
    #[inline]
    pub(crate) fn height(&self, n: f64, e: f64) -> f64 {
        let (u, v) = self.local.uv(n, e);
        let (x, y) = (u / self.half_len, v / self.half_wid);
        if x.abs() >= 1.0 || y.abs() >= 1.0 {
            return 0.0;
        }
        let x2 = x * x;
        let mut h = self.height * (1.0 - x2 * x2) * (1.0 - y * y);
        if x.abs() < 0.85 && y.abs() < 0.92 {
            let k = (u / self.frame_spacing).round();
            let d = (u - k * self.frame_spacing).abs();
            if d < 0.5 * self.frame_width {
                let c = (std::f64::consts::PI * d / self.frame_width).cos();
                let taper =
                    smoothstep((0.92 - y.abs()) / 0.12) * smoothstep((0.85 - x.abs()) / 0.05);
                // Frames are unevenly exposed: a per-frame factor in [0.2, 1], and the part
                // over the keel (|y| < 0.2) lies under ballast and sediment.
                let exposure = 0.2 + 0.8 * unit(mix64((k as i64 as u64) ^ 0x00F8_A3E5));
                let keel = smoothstep((y.abs() - 0.2) / 0.2);
                h += self.frame_height * c * c * taper * exposure * keel;
            }
        }
        h
    }
}

/// An object primitive lying on the (mound-draped) seafloor.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Shape {
    Capsule {
        a: [f64; 2],
        b: [f64; 2],
        r_a: f64,
        r_b: f64,
        center: f64,
    },
    Ellipsoid {
        local: Local,
        a: f64,
        b: f64,
        height: f64,
    },
}

impl Shape {
    pub(crate) fn bbox(&self) -> [f64; 4] {
        match *self {
            Shape::Capsule { a, b, r_a, r_b, .. } => {
                let r = r_a.max(r_b);
                [
                    a[0].min(b[0]) - r,
                    a[1].min(b[1]) - r,
                    a[0].max(b[0]) + r,
                    a[1].max(b[1]) + r,
                ]
            }
            Shape::Ellipsoid { local, a, b, .. } => local.bbox(a, b),
        }
    }

    /// Height above the local surface, m (≤ 0 where absent).
    #[inline]
    pub(crate) fn height(&self, n: f64, e: f64) -> f64 {
        match *self {
            Shape::Capsule {
                a,
                b,
                r_a,
                r_b,
                center,
            } => {
                let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
                let len2 = dx * dx + dy * dy;
                let s = if len2 > 0.0 {
                    (((n - a[0]) * dx + (e - a[1]) * dy) / len2).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                let (px, py) = (a[0] + s * dx - n, a[1] + s * dy - e);
                let d2 = px * px + py * py;
                let r = r_a + s * (r_b - r_a);
                if d2 >= r * r {
                    return 0.0;
                }
                center + (r * r - d2).sqrt()
            }
            Shape::Ellipsoid {
                local,
                a,
                b,
                height,
            } => {
                let (u, v) = local.uv(n, e);
                let q = 1.0 - (u / a).powi(2) - (v / b).powi(2);
                if q <= 0.0 { 0.0 } else { height * q.sqrt() }
            }
        }
    }
}

/// An identified object made of primitives.
#[derive(Debug, Clone)]
pub(crate) struct Object {
    pub id: String,
    pub shapes: Vec<Shape>,
}

pub(crate) fn cannon(c: &CannonSpec) -> Object {
    let l = Local::new(c.north_m, c.east_m, c.heading_deg);
    let r = 0.5 * c.diameter_m;
    let half = 0.5 * c.length_m - r;
    let a = l.to_ne(-half.max(0.0), 0.0);
    let b = l.to_ne(half.max(0.0), 0.0);
    let center = r * (1.0 - 2.0 * c.burial.clamp(0.0, 1.0));
    let mut shapes = vec![Shape::Capsule {
        a: [a.0, a.1],
        b: [b.0, b.1],
        r_a: r,
        r_b: 0.75 * r,
        center,
    }];
    // Cascabel knob behind the breech.
    let k0 = l.to_ne(-half - 0.9 * r, 0.0);
    let k1 = l.to_ne(-half - 1.3 * r, 0.0);
    shapes.push(Shape::Capsule {
        a: [k0.0, k0.1],
        b: [k1.0, k1.1],
        r_a: 0.35 * r,
        r_b: 0.35 * r,
        center: center - 0.3 * r,
    });
    Object {
        id: c.id.clone(),
        shapes,
    }
}

pub(crate) fn anchor(a: &AnchorSpec) -> Object {
    let l = Local::new(a.north_m, a.east_m, a.heading_deg);
    let r = 0.5 * a.diameter_m;
    let ls = a.shank_length_m;
    let center = 0.2 * r;
    let cap = |p: (f64, f64), q: (f64, f64), ra: f64, rb: f64, c: f64| Shape::Capsule {
        a: [p.0, p.1],
        b: [q.0, q.1],
        r_a: ra,
        r_b: rb,
        center: c,
    };
    let crown = l.to_ne(0.0, 0.0);
    let ring = l.to_ne(ls, 0.0);
    let arm = 0.4 * ls;
    let ang = 50f64.to_radians();
    let arm_p = l.to_ne(arm * ang.cos(), arm * ang.sin());
    let arm_s = l.to_ne(arm * ang.cos(), -arm * ang.sin());
    let mut shapes = vec![
        cap(crown, ring, r, 0.8 * r, center),
        cap(crown, arm_p, 0.9 * r, 0.7 * r, center),
        cap(crown, arm_s, 0.9 * r, 0.7 * r, center),
    ];
    for (u, v) in [
        (arm * ang.cos(), arm * ang.sin()),
        (arm * ang.cos(), -arm * ang.sin()),
    ] {
        let (n, e) = l.to_ne(u, v);
        shapes.push(Shape::Ellipsoid {
            local: Local::new(n, e, a.heading_deg + if v > 0.0 { 50.0 } else { -50.0 }),
            a: 0.22 * ls * 0.5,
            b: 0.12 * ls * 0.5,
            height: 1.6 * r,
        });
    }
    let s0 = l.to_ne(0.92 * ls, 0.4 * ls);
    let s1 = l.to_ne(0.92 * ls, -0.4 * ls);
    shapes.push(cap(s0, s1, 0.6 * r, 0.6 * r, 0.0));
    Object {
        id: a.id.clone(),
        shapes,
    }
}

/// Ballast stones at seeded positions inside the ellipse over the hull.
pub(crate) fn ballast(b: &BallastSpec, w: Option<&WreckSpec>, seed: u64) -> Vec<Object> {
    let (n0, e0, hd) = w.map_or((0.0, 0.0, 0.0), |w| (w.north_m, w.east_m, w.heading_deg));
    let l = Local::new(n0, e0, hd);
    let mut out = Vec::with_capacity(b.count);
    let mut h = mix64(seed ^ 0x0BA1_1A57);
    for k in 0..b.count {
        let mut next = || {
            h = mix64(h);
            unit(h)
        };
        // Uniform in the ellipse (sqrt radius).
        let rad = next().sqrt();
        let th = next() * std::f64::consts::TAU;
        let (u, v) = (rad * th.cos() * b.along_m, rad * th.sin() * b.across_m);
        let (n, e) = l.to_ne(u, v);
        let size = b.size_m[0] + next() * (b.size_m[1] - b.size_m[0]).max(0.0);
        let elong = 0.6 + 0.4 * next();
        let orient = next() * 180.0;
        let height = size * (0.25 + 0.15 * next());
        out.push(Object {
            id: format!("ballast-{k}"),
            shapes: vec![Shape::Ellipsoid {
                local: Local::new(n, e, orient),
                a: 0.5 * size,
                b: 0.5 * size * elong,
                height,
            }],
        });
    }
    out
}

/// A test pit.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Pit {
    local: Local,
    hu: f64,
    hv: f64,
    wall: f64,
    depth: f64,
}

impl Pit {
    pub(crate) fn new(p: &PitSpec) -> Self {
        let (hu, hv) = (0.5 * p.length_m, 0.5 * p.width_m);
        Pit {
            local: Local::new(p.north_m, p.east_m, p.heading_deg),
            hu,
            hv,
            wall: 0.12f64.min(hu).min(hv),
            depth: p.depth_m,
        }
    }

    pub(crate) fn bbox(&self) -> [f64; 4] {
        self.local.bbox(self.hu, self.hv)
    }

    /// Depth added, m.
    #[inline]
    pub(crate) fn deepening(&self, n: f64, e: f64) -> f64 {
        let (u, v) = self.local.uv(n, e);
        let su = smoothstep((self.hu - u.abs()) / self.wall);
        let sv = smoothstep((self.hv - v.abs()) / self.wall);
        self.depth * su * sv
    }
}

/// A spoil pile.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Spoil {
    n0: f64,
    e0: f64,
    inv_2s2: f64,
    reach: f64,
    height: f64,
}

impl Spoil {
    pub(crate) fn new(s: &SpoilSpec) -> Self {
        let sigma = (0.5 * s.radius_m).max(1e-3);
        Spoil {
            n0: s.north_m,
            e0: s.east_m,
            inv_2s2: 1.0 / (2.0 * sigma * sigma),
            reach: 4.0 * sigma,
            height: s.height_m,
        }
    }

    pub(crate) fn bbox(&self) -> [f64; 4] {
        [
            self.n0 - self.reach,
            self.e0 - self.reach,
            self.n0 + self.reach,
            self.e0 + self.reach,
        ]
    }

    /// Height added, m.
    #[inline]
    pub(crate) fn height(&self, n: f64, e: f64) -> f64 {
        let d2 = (n - self.n0).powi(2) + (e - self.e0).powi(2);
        if d2 > self.reach * self.reach {
            0.0
        } else {
            self.height * (-d2 * self.inv_2s2).exp()
        }
    }

    /// [`Spoil::height`] as a closure.
    pub(crate) fn height_fn(&self) -> Box<dyn Fn(f64, f64) -> f64 + '_> {
        Box::new(|n, e| self.height(n, e))
    }
}

/// A scour (sign −1) or deposit (sign +1) sheet.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Sheet {
    local: Local,
    a: f64,
    b: f64,
    inside_scale: f64,
    thickness: f64,
}

impl Sheet {
    /// `raise`: true for a deposit, false for a scour.
    pub(crate) fn new(s: &SheetSpec, raise: bool) -> Self {
        let (a, b) = ((0.5 * s.length_m).max(1e-3), (0.5 * s.width_m).max(1e-3));
        let taper = s.taper_m.max(1e-3);
        Sheet {
            local: Local::new(s.north_m, s.east_m, s.heading_deg),
            a,
            b,
            inside_scale: a * b / (taper * ((a * a + b * b) / 2.0).sqrt()),
            thickness: if raise { s.thickness_m } else { -s.thickness_m },
        }
    }

    pub(crate) fn bbox(&self) -> [f64; 4] {
        self.local.bbox(self.a, self.b)
    }

    /// Height added (negative for scour), m.
    #[inline]
    pub(crate) fn height(&self, n: f64, e: f64) -> f64 {
        let (u, v) = self.local.uv(n, e);
        let rho = ((u / self.a).powi(2) + (v / self.b).powi(2)).sqrt();
        if rho >= 1.0 {
            return 0.0;
        }
        self.thickness * smoothstep((1.0 - rho) * self.inside_scale)
    }

    /// [`Sheet::height`] as a closure.
    pub(crate) fn height_fn(&self) -> Box<dyn Fn(f64, f64) -> f64 + '_> {
        Box::new(|n, e| self.height(n, e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sheet_is_flat_inside_and_fades_at_the_rim() {
        let spec = SheetSpec {
            north_m: 1.0,
            east_m: -2.0,
            heading_deg: 0.0,
            length_m: 4.0,
            width_m: 4.0,
            thickness_m: 0.03,
            taper_m: 0.5,
        };
        let scour = Sheet::new(&spec, false);
        assert!((scour.height(1.0, -2.0) + 0.03).abs() < 1e-12);
        assert!((scour.height(1.0 + 1.4, -2.0) + 0.03).abs() < 1e-12);
        // Half way through the 0.5 m taper (0.25 m inside the rim): half the thickness.
        assert!((scour.height(1.0 + 1.75, -2.0) + 0.015).abs() < 1e-9);
        assert_eq!(scour.height(1.0 + 2.01, -2.0), 0.0);
        let deposit = Sheet::new(&spec, true);
        assert!((deposit.height(1.0, -2.0) - 0.03).abs() < 1e-12);
        let b = deposit.bbox();
        assert!(b[0] <= -1.0 && b[2] >= 3.0 && b[1] <= -4.0 && b[3] >= 0.0);
    }

    #[test]
    fn capsule_is_a_lying_cylinder() {
        let s = Shape::Capsule {
            a: [0.0, 0.0],
            b: [2.0, 0.0],
            r_a: 0.2,
            r_b: 0.2,
            center: 0.0,
        };
        assert!((s.height(1.0, 0.0) - 0.2).abs() < 1e-12);
        assert!((s.height(1.0, 0.1) - (0.04f64 - 0.01).sqrt()).abs() < 1e-12);
        assert_eq!(s.height(1.0, 0.3), 0.0);
        let b = s.bbox();
        assert!(b[0] <= -0.2 && b[2] >= 2.2 && b[1] <= -0.2 && b[3] >= 0.2);
    }

    #[test]
    fn local_frame_round_trip_and_bbox_contains_rotated_rectangle() {
        let l = Local::new(3.0, -2.0, 35.0);
        let (n, e) = l.to_ne(1.5, -0.7);
        let (u, v) = l.uv(n, e);
        assert!((u - 1.5).abs() < 1e-12 && (v + 0.7).abs() < 1e-12);
        let b = l.bbox(2.0, 1.0);
        for (u, v) in [(2.0, 1.0), (-2.0, 1.0), (2.0, -1.0), (-2.0, -1.0)] {
            let (n, e) = l.to_ne(u, v);
            assert!(
                n >= b[0] - 1e-12 && n <= b[2] + 1e-12 && e >= b[1] - 1e-12 && e <= b[3] + 1e-12
            );
        }
    }

    #[test]
    fn pit_floor_and_outside() {
        let p = Pit::new(&PitSpec {
            north_m: 0.0,
            east_m: 0.0,
            heading_deg: 0.0,
            length_m: 2.0,
            width_m: 1.0,
            depth_m: 0.2,
        });
        assert!((p.deepening(0.0, 0.0) - 0.2).abs() < 1e-12);
        assert!((p.deepening(0.8, 0.3) - 0.2).abs() < 1e-12);
        assert_eq!(p.deepening(1.01, 0.0), 0.0);
    }
}
