//! Exact WGS84 geodesy for the local site frame.
//!
//! The site frame is the local NED tangent plane at the config's origin (φ₀, λ₀). A point given
//! as (latitude, longitude, depth below the vertical datum) maps to
//!
//! * north, east: the tangent-plane coordinates of the point on the datum surface (height 0),
//!   computed exactly through ECEF: `[n, e, −u] = R_ned_from_ecef(φ₀, λ₀) · (X(φ, λ, 0) − X₀)`;
//! * down: the depth itself (the datum, not the tangent plane, is the vertical reference; the
//!   tangent plane drops below the datum by d²/2R ≈ 0.8 mm at 100 m, which we do not put into
//!   depths).
//!
//! The inverse ([`LocalFrame::to_geodetic`]) solves the tangent-plane → geodetic problem exactly
//! with Bowring's iteration on ECEF (converges to < 1e-12 rad in a few steps).

/// WGS84 semi-major axis, m.
pub const WGS84_A: f64 = 6_378_137.0;
/// WGS84 flattening.
pub const WGS84_F: f64 = 1.0 / 298.257_223_563;

fn e2() -> f64 {
    WGS84_F * (2.0 - WGS84_F)
}

/// Geodetic (radians, metres above the ellipsoid) → ECEF metres.
pub fn geodetic_to_ecef(lat: f64, lon: f64, h: f64) -> [f64; 3] {
    let (sl, cl) = lat.sin_cos();
    let (so, co) = lon.sin_cos();
    let n = WGS84_A / (1.0 - e2() * sl * sl).sqrt();
    [
        (n + h) * cl * co,
        (n + h) * cl * so,
        (n * (1.0 - e2()) + h) * sl,
    ]
}

/// ECEF metres → geodetic (radians, metres above the ellipsoid).
pub fn ecef_to_geodetic(x: [f64; 3]) -> [f64; 3] {
    let e2 = e2();
    let p = (x[0] * x[0] + x[1] * x[1]).sqrt();
    let lon = x[1].atan2(x[0]);
    let mut lat = x[2].atan2(p * (1.0 - e2));
    let mut h = 0.0;
    for _ in 0..8 {
        let sl = lat.sin();
        let n = WGS84_A / (1.0 - e2 * sl * sl).sqrt();
        h = if lat.cos().abs() > 1e-9 {
            p / lat.cos() - n
        } else {
            x[2].abs() / sl.abs() - n * (1.0 - e2)
        };
        let next = x[2].atan2(p * (1.0 - e2 * n / (n + h)));
        if (next - lat).abs() < 1e-14 {
            lat = next;
            break;
        }
        lat = next;
    }
    [lat, lon, h]
}

/// The local NED frame at a site origin.
#[derive(Debug, Clone, Copy)]
pub struct LocalFrame {
    lat0: f64,
    lon0: f64,
    origin_ecef: [f64; 3],
    ned_from_ecef: [[f64; 3]; 3],
}

impl LocalFrame {
    /// A frame at the origin given in degrees.
    pub fn new(origin_lat_deg: f64, origin_lon_deg: f64) -> Self {
        let lat0 = origin_lat_deg.to_radians();
        let lon0 = origin_lon_deg.to_radians();
        let (sl, cl) = lat0.sin_cos();
        let (so, co) = lon0.sin_cos();
        let ned_from_ecef = [
            [-sl * co, -sl * so, cl],
            [-so, co, 0.0],
            [-cl * co, -cl * so, -sl],
        ];
        LocalFrame {
            lat0,
            lon0,
            origin_ecef: geodetic_to_ecef(lat0, lon0, 0.0),
            ned_from_ecef,
        }
    }

    /// Origin latitude in degrees.
    pub fn origin_lat_deg(&self) -> f64 {
        self.lat0.to_degrees()
    }

    /// Origin longitude in degrees.
    pub fn origin_lon_deg(&self) -> f64 {
        self.lon0.to_degrees()
    }

    /// (lat°, lon°, depth m) → [north_m, east_m, down_m] (down = depth).
    ///
    /// # Examples
    ///
    /// ```
    /// use seachange_core::geodesy::LocalFrame;
    /// let site = LocalFrame::new(27.52, -93.47);
    /// let ned = site.to_ned(27.5201, -93.47, 1300.0); // 0.0001° north of the origin
    /// assert!((ned[0] - 11.08).abs() < 0.01 && ned[1].abs() < 1e-6 && ned[2] == 1300.0);
    /// let back = site.to_geodetic(ned);
    /// assert!((back[0] - 27.5201).abs() < 1e-12 && (back[1] + 93.47).abs() < 1e-12);
    /// ```
    pub fn to_ned(&self, lat_deg: f64, lon_deg: f64, depth_m: f64) -> [f64; 3] {
        let x = geodetic_to_ecef(lat_deg.to_radians(), lon_deg.to_radians(), 0.0);
        let d = [
            x[0] - self.origin_ecef[0],
            x[1] - self.origin_ecef[1],
            x[2] - self.origin_ecef[2],
        ];
        let r = &self.ned_from_ecef;
        let n = r[0][0] * d[0] + r[0][1] * d[1] + r[0][2] * d[2];
        let e = r[1][0] * d[0] + r[1][1] * d[1] + r[1][2] * d[2];
        [n, e, depth_m]
    }

    /// [north_m, east_m, down_m] → (lat°, lon°, depth m): the exact inverse of [`Self::to_ned`].
    ///
    /// The tangent-plane point (n, e) is the projection of a datum-surface point; we find the
    /// datum point whose projection is (n, e) by Newton iteration on the ellipsoid.
    pub fn to_geodetic(&self, ned: [f64; 3]) -> [f64; 3] {
        let r = &self.ned_from_ecef;
        // Start from the tangent-plane point itself with u = 0.
        let mut u = 0.0;
        let mut lat_lon = [self.lat0, self.lon0];
        for _ in 0..10 {
            // ECEF of tangent point (n, e, up=u): x = x0 + Rᵀ [n, e, -u]
            let v = [ned[0], ned[1], -u];
            let x = [
                self.origin_ecef[0] + r[0][0] * v[0] + r[1][0] * v[1] + r[2][0] * v[2],
                self.origin_ecef[1] + r[0][1] * v[0] + r[1][1] * v[1] + r[2][1] * v[2],
                self.origin_ecef[2] + r[0][2] * v[0] + r[1][2] * v[1] + r[2][2] * v[2],
            ];
            let g = ecef_to_geodetic(x);
            lat_lon = [g[0], g[1]];
            // Height above ellipsoid along the local normal; move along local up by −h.
            // The local up at the point differs from the origin's by the small angle d/R,
            // so this converges geometrically.
            if g[2].abs() < 1e-9 {
                break;
            }
            u -= g[2];
        }
        [lat_lon[0].to_degrees(), lat_lon[1].to_degrees(), ned[2]]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ecef_round_trip() {
        let g = [0.48_f64, -1.63, -1300.0];
        let x = geodetic_to_ecef(g[0], g[1], g[2]);
        let back = ecef_to_geodetic(x);
        assert!((back[0] - g[0]).abs() < 1e-12);
        assert!((back[1] - g[1]).abs() < 1e-12);
        assert!((back[2] - g[2]).abs() < 1e-6);
    }

    #[test]
    fn ned_round_trip_and_scale() {
        let f = LocalFrame::new(27.52, -93.47);
        let ned = f.to_ned(27.521, -93.469, 1300.0);
        // one milli-degree of latitude is ~110.8 m at this latitude, of longitude ~98.7 m
        assert!((ned[0] - 110.8).abs() < 0.5, "{ned:?}");
        assert!((ned[1] - 98.75).abs() < 0.5, "{ned:?}");
        let back = f.to_geodetic(ned);
        assert!((back[0] - 27.521).abs() < 1e-10);
        assert!((back[1] + 93.469).abs() < 1e-10);
        assert_eq!(back[2], 1300.0);
        let again = f.to_ned(back[0], back[1], back[2]);
        assert!((again[0] - ned[0]).abs() < 1e-6 && (again[1] - ned[1]).abs() < 1e-6);
    }

    #[test]
    fn origin_maps_to_zero() {
        let f = LocalFrame::new(-33.0, 151.0);
        let ned = f.to_ned(-33.0, 151.0, 12.0);
        assert!(ned[0].abs() < 1e-9 && ned[1].abs() < 1e-9 && ned[2] == 12.0);
    }
}
