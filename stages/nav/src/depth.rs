//! Depth below the vertical datum at the body origin, from the depth sensor's absolute pressure.
//!
//! For each pressure sample at time t:
//!
//! 1. sea pressure `p = P_abs − P_atm(t)`, `P_atm` from env/barometer.csv (interpolated,
//!    clamped at the ends; hPa → dbar is ×0.01) or the standard 1013.25 hPa with a warning;
//! 2. depth below the sea surface, TEOS-10: `s = −z_from_p(p, φ_site, Ψ(p), 0)` where the
//!    dynamic-height anomaly `Ψ(p) = −∫₀ᵖ δ(p′) dP′` is 0 for the standard ocean
//!    (SA = 35.16504 g/kg, CT = 0 °C) and, when env/ctd.csv exists, is integrated from the
//!    measured profile: `δ = specvol(SA, CT, p) − specvol_sso_0(p)`, trapezoidal on a 1-dbar
//!    grid. This is exactly the hydrostatic integral of the measured density
//!    `g(z) dz = −v(SA, CT, p) dP`. gsw 0.2 has no `SA_from_SP` atlas and no `CT_from_t`, so
//!    SA is the Reference Salinity `SR = sr_from_sp(SP)` (|δSA| < 0.02 g/kg in the open
//!    ocean, < 1.5·10⁻⁵ relative density) and CT = `ct_from_pt(SA, θ)` with the potential
//!    temperature θ from the in-situ temperature by the Fofonoff–Millard (UNESCO 1983)
//!    Runge–Kutta integration of Bryden's adiabatic lapse rate (|error| < 10⁻³ °C);
//! 3. below the datum: `d_sensor = s − η_tide(t)` (env/tide.csv, interpolated; 0 with a
//!    warning when absent);
//! 4. lever arm: the depth sensor sits at `r` in the body frame, so
//!    `d_body = d_sensor − (R(roll, pitch, heading) · r)_z` with the attitude interpolated
//!    (slerp) at the pressure time, clamped to the attitude span.
//!
//! Each correction is reported as the range over the dive of (depth with it) − (depth without).

use crate::NavError;
use seachange_core::frames::{rotation_from_rpy, slerp_rpy};
use seachange_core::series::{bracket, interp_clamped};
use seachange_core::stage::Warning;
use seachange_survey::{Attitude, Barometer, Bundle, Ctd, Tide};

/// Largest absolute pressure accepted (TEOS-10 is valid to 12 000 dbar), dbar.
pub const MAX_PRESSURE_DBAR: f64 = 12_500.0;

/// Standard atmosphere, hPa.
pub const STANDARD_ATMOSPHERE_HPA: f64 = 1013.25;

/// Minimum and maximum of a correction over the dive, m.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct CorrectionRange {
    /// Smallest value, m.
    pub min_m: f64,
    /// Largest value, m.
    pub max_m: f64,
}

impl CorrectionRange {
    fn of(v: &[f64]) -> Self {
        if v.is_empty() {
            return CorrectionRange::default();
        }
        let mut r = CorrectionRange {
            min_m: f64::INFINITY,
            max_m: f64::NEG_INFINITY,
        };
        for &x in v {
            r.min_m = r.min_m.min(x);
            r.max_m = r.max_m.max(x);
        }
        r
    }
}

/// The depth series of the body origin and the corrections applied.
#[derive(Debug, Clone, Default)]
pub struct DepthSolution {
    /// Times, s (the pressure sample times).
    pub time_s: Vec<f64>,
    /// Depth of the body origin below the vertical datum, m.
    pub depth_m: Vec<f64>,
    /// Depth of the sensor below the datum, m.
    pub sensor_depth_m: Vec<f64>,
    /// Barometric correction (actual vs standard atmosphere), m, per sample.
    pub barometric_m: Vec<f64>,
    /// Tide correction (−tide height), m, per sample.
    pub tide_m: Vec<f64>,
    /// Density correction (measured profile vs standard ocean), m, per sample.
    pub density_m: Vec<f64>,
    /// Lever-arm correction (body origin vs sensor), m, per sample.
    pub lever_arm_m: Vec<f64>,
    /// Range of the barometric correction.
    pub barometric_range: CorrectionRange,
    /// Range of the tide correction.
    pub tide_range: CorrectionRange,
    /// Range of the density correction.
    pub density_range: CorrectionRange,
    /// Range of the lever-arm correction.
    pub lever_arm_range: CorrectionRange,
    /// Problems (fallbacks used).
    pub warnings: Vec<Warning>,
}

/// Bryden (1973) adiabatic lapse rate, °C/dbar (S in PSU, T in °C IPTS-68, P in dbar).
fn adiabatic_lapse_rate(s: f64, t: f64, p: f64) -> f64 {
    let ds = s - 35.0;
    (((-2.1687e-16 * t + 1.8676e-14) * t - 4.6206e-13) * p
        + ((2.7759e-12 * t - 1.1351e-10) * ds
            + ((-5.4481e-14 * t + 8.733e-12) * t - 6.7795e-10) * t
            + 1.8741e-8))
        * p
        + (-4.2393e-8 * t + 1.8932e-6) * ds
        + ((6.6228e-10 * t - 6.836e-8) * t + 8.5258e-6) * t
        + 3.5803e-5
}

/// Potential temperature (UNESCO 1983, Fofonoff & Millard), IPTS-68 in and out.
pub fn potential_temperature_68(s: f64, t: f64, p: f64, p_ref: f64) -> f64 {
    let h = p_ref - p;
    let mut t = t;
    let mut p = p;
    let mut xk = h * adiabatic_lapse_rate(s, t, p);
    t += 0.5 * xk;
    let mut q = xk;
    p += 0.5 * h;
    xk = h * adiabatic_lapse_rate(s, t, p);
    t += 0.292_893_218_813_452_5 * (xk - q);
    q = 0.585_786_437_626_905 * xk + 0.121_320_343_559_642_6 * q;
    xk = h * adiabatic_lapse_rate(s, t, p);
    t += 1.707_106_781_186_547_5 * (xk - q);
    q = 3.414_213_562_373_095 * xk - 4.121_320_343_559_643 * q;
    p += 0.5 * h;
    xk = h * adiabatic_lapse_rate(s, t, p);
    t + (xk - 2.0 * q) / 6.0
}

/// The dynamic-height anomaly Ψ(p) of a measured profile on a 1-dbar grid.
#[derive(Debug, Clone)]
pub struct DensityProfile {
    step_dbar: f64,
    /// Ψ at `k · step_dbar`, m²/s².
    psi: Vec<f64>,
    /// Deepest measured pressure, dbar.
    pub max_measured_dbar: f64,
}

impl DensityProfile {
    /// Build from a CTD profile up to `max_pressure_dbar` (held constant beyond the profile).
    pub fn from_ctd(ctd: &Ctd, max_pressure_dbar: f64, session: &str) -> Result<Self, NavError> {
        let n = ctd
            .pressure_dbar
            .len()
            .min(ctd.temperature_c.len())
            .min(ctd.salinity_psu.len());
        if n == 0 {
            return Err(NavError::MissingSeries {
                session: session.into(),
                series: "env/ctd.csv",
                hint: "remove the empty file or give at least one row",
            });
        }
        // Conservative temperature and SA at the profile points.
        let mut sa = Vec::with_capacity(n);
        let mut ct = Vec::with_capacity(n);
        for i in 0..n {
            let p = ctd.pressure_dbar[i];
            let s = ctd.salinity_psu[i];
            let t90 = ctd.temperature_c[i];
            let a = gsw::conversions::sr_from_sp(s);
            let pt68 = potential_temperature_68(s, t90 * 1.00024, p.max(0.0), 0.0);
            let c =
                gsw::conversions::ct_from_pt(a, pt68 / 1.00024).map_err(|e| NavError::Teos10 {
                    session: session.into(),
                    what: "ct_from_pt",
                    pressure_dbar: p,
                    message: format!("{e:?} (env/ctd.csv row {})", i + 1),
                })?;
            sa.push(a);
            ct.push(c);
        }
        let pr = &ctd.pressure_dbar[..n];
        let step = 1.0;
        let top = max_pressure_dbar
            .max(pr[n - 1])
            .clamp(0.0, MAX_PRESSURE_DBAR);
        let steps = (top / step).ceil() as usize + 1;
        let mut psi = Vec::with_capacity(steps + 1);
        let anomaly = |p: f64| -> Result<f64, NavError> {
            let a = interp_clamped(pr, &sa, p).unwrap_or(sa[0]);
            let c = interp_clamped(pr, &ct, p).unwrap_or(ct[0]);
            let v = gsw::volume::specvol(a, c, p).map_err(|e| NavError::Teos10 {
                session: session.into(),
                what: "specvol",
                pressure_dbar: p,
                message: format!("{e:?}"),
            })?;
            Ok(v - gsw::volume::specvol_sso_0(p))
        };
        psi.push(0.0);
        let mut prev = anomaly(0.0)?;
        let mut acc = 0.0;
        for k in 1..=steps {
            let p = k as f64 * step;
            let cur = anomaly(p)?;
            // dbar → Pa is ×1e4.
            acc -= 0.5 * (prev + cur) * step * 1e4;
            psi.push(acc);
            prev = cur;
        }
        Ok(DensityProfile {
            step_dbar: step,
            psi,
            max_measured_dbar: pr[n - 1],
        })
    }

    /// Ψ(p), m²/s² (linear between grid points; extrapolated with the last slope).
    pub fn psi(&self, p_dbar: f64) -> f64 {
        let n = self.psi.len();
        if n < 2 || p_dbar <= 0.0 {
            return 0.0;
        }
        let x = p_dbar / self.step_dbar;
        let i = (x.floor() as usize).min(n - 2);
        let s = x - i as f64;
        self.psi[i] + s * (self.psi[i + 1] - self.psi[i])
    }
}

/// Depth below the sea surface of the standard ocean at sea pressure `p` (dbar), m.
pub fn depth_standard_ocean(p_dbar: f64, lat_deg: f64) -> f64 {
    -gsw::conversions::z_from_p(p_dbar, lat_deg, 0.0, 0.0)
}

/// Attitude (radians) at `t`, slerp between samples, clamped to the span.
pub(crate) fn attitude_at(att: &Attitude, t: f64) -> Option<[f64; 3]> {
    let n = att
        .time_s
        .len()
        .min(att.roll_deg.len())
        .min(att.pitch_deg.len())
        .min(att.heading_deg.len());
    let times = &att.time_s[..n];
    if n == 0 {
        return None;
    }
    let get = |i: usize| {
        [
            att.roll_deg[i].to_radians(),
            att.pitch_deg[i].to_radians(),
            att.heading_deg[i].to_radians(),
        ]
    };
    if t <= times[0] {
        return Some(get(0));
    }
    if t >= times[n - 1] {
        return Some(get(n - 1));
    }
    let i = bracket(times, t)?;
    let (t0, t1) = (times[i], times[i + 1]);
    let s = if t1 > t0 { (t - t0) / (t1 - t0) } else { 0.0 };
    Some(slerp_rpy(get(i), get(i + 1), s))
}

/// Depth of the body origin below the vertical datum at every pressure sample.
///
/// The depth sensor's lever arm is removed with the attitude interpolated (slerp) at each
/// pressure time: `d_body = d_sensor − (R · r_depth)_z`.
pub fn depth_series(bundle: &Bundle, origin_lat_deg: f64) -> Result<DepthSolution, NavError> {
    let session = bundle.meta.name.as_str();
    let dep = &bundle.depth;
    let n = dep.time_s.len().min(dep.pressure_dbar.len());
    check_inputs(session, n, origin_lat_deg)?;
    let mut out = DepthSolution::default();
    let std_atm_dbar = STANDARD_ATMOSPHERE_HPA * 0.01;
    let baro = bundle
        .barometer
        .as_ref()
        .filter(|b| !b.time_s.is_empty() && !b.pressure_hpa.is_empty());
    let tide = bundle
        .tide
        .as_ref()
        .filter(|t| !t.time_s.is_empty() && !t.height_m.is_empty());
    out.warnings
        .extend(fallback_warnings(baro.is_some(), tide.is_some()));
    let max_p = dep.pressure_dbar[..n]
        .iter()
        .fold(0.0_f64, |a, &b| if b.is_finite() { a.max(b) } else { a })
        .min(MAX_PRESSURE_DBAR);
    let profile = ctd_profile(
        bundle.ctd.as_ref(),
        max_p,
        std_atm_dbar,
        session,
        &mut out.warnings,
    )?;
    let env = Environment {
        baro,
        tide,
        profile: profile.as_ref(),
        std_atm_dbar,
        lat_deg: origin_lat_deg,
        r_depth: nalgebra::Vector3::from(bundle.meta.sensors.depth.lever_arm_m),
    };
    for i in 0..n {
        let t = dep.time_s[i];
        let p_abs = dep.pressure_dbar[i];
        check_sample(session, i, t, p_abs)?;
        out.push(t, env.sample(t, p_abs, &bundle.attitude));
    }
    out.barometric_range = CorrectionRange::of(&out.barometric_m);
    out.tide_range = CorrectionRange::of(&out.tide_m);
    out.density_range = CorrectionRange::of(&out.density_m);
    out.lever_arm_range = CorrectionRange::of(&out.lever_arm_m);
    Ok(out)
}

/// A depth series needs at least one pressure sample and a site latitude in [-90, 90].
fn check_inputs(session: &str, n: usize, origin_lat_deg: f64) -> Result<(), NavError> {
    if n == 0 {
        return Err(NavError::MissingSeries {
            session: session.into(),
            series: "nav/depth.csv",
            hint: "the depth sensor's absolute pressure is required",
        });
    }
    if !(-90.0..=90.0).contains(&origin_lat_deg) {
        return Err(NavError::Param {
            key: "site.origin_lat_deg",
            value: origin_lat_deg.to_string(),
            message: "latitude must be within [-90, 90]".into(),
        });
    }
    Ok(())
}

/// The warnings for a missing barometer (standard atmosphere used) and a missing tide (depths
/// below the instantaneous sea surface).
fn fallback_warnings(have_barometer: bool, have_tide: bool) -> Vec<Warning> {
    let mut w = Vec::new();
    if !have_barometer {
        w.push(
            Warning::new(
                "no_barometer",
                "no barometric pressure (env/barometer.csv): the standard atmosphere 1013.25 hPa \
                 was subtracted from the depth sensor's absolute pressure",
            )
            .in_file("env/barometer.csv"),
        );
    }
    if !have_tide {
        w.push(
            Warning::new(
                "no_tide",
                "no tide (env/tide.csv): depths are below the instantaneous sea surface, not the \
                 vertical datum",
            )
            .in_file("env/tide.csv"),
        );
    }
    w
}

/// The measured density profile when a CTD cast is given, to `max_p` (dbar, absolute); warns
/// when the vehicle went deeper than the cast.
fn ctd_profile(
    ctd: Option<&Ctd>,
    max_p: f64,
    std_atm_dbar: f64,
    session: &str,
    warnings: &mut Vec<Warning>,
) -> Result<Option<DensityProfile>, NavError> {
    let Some(ctd) = ctd.filter(|c| !c.pressure_dbar.is_empty()) else {
        return Ok(None);
    };
    let prof = DensityProfile::from_ctd(ctd, max_p, session)?;
    if max_p - std_atm_dbar > prof.max_measured_dbar + 10.0 {
        warnings.push(
            Warning::new(
                "ctd_too_shallow",
                format!(
                    "the CTD profile ends at {:.1} dbar but the vehicle reached {:.1} dbar; \
                     the deepest measured water mass was used below the profile",
                    prof.max_measured_dbar,
                    max_p - std_atm_dbar
                ),
            )
            .in_file("env/ctd.csv"),
        );
    }
    Ok(Some(prof))
}

/// A pressure sample must have a finite time and an absolute pressure within the TEOS-10 range.
fn check_sample(session: &str, index: usize, t: f64, p_abs: f64) -> Result<(), NavError> {
    if !(p_abs.is_finite() && t.is_finite()) {
        return Err(NavError::BadSample {
            session: session.into(),
            series: "nav/depth.csv",
            index,
            time_s: t,
            message: "pressure or time is not a finite number".into(),
        });
    }
    if !(-20.0..=MAX_PRESSURE_DBAR).contains(&p_abs) {
        return Err(NavError::BadSample {
            session: session.into(),
            series: "nav/depth.csv",
            index,
            time_s: t,
            message: format!(
                "absolute pressure {p_abs} dbar is outside [-20, {MAX_PRESSURE_DBAR}] \
                 (TEOS-10 range); check the unit (dbar) of pressure_dbar"
            ),
        });
    }
    Ok(())
}

/// Everything a pressure sample is corrected with: atmosphere, tide, water density, the
/// sensor's lever arm.
struct Environment<'a> {
    baro: Option<&'a Barometer>,
    tide: Option<&'a Tide>,
    profile: Option<&'a DensityProfile>,
    std_atm_dbar: f64,
    lat_deg: f64,
    r_depth: nalgebra::Vector3<f64>,
}

/// One corrected pressure sample (fields as in [`DepthSolution`]), m.
#[derive(Debug, Clone, Copy, PartialEq)]
struct DepthSample {
    depth_m: f64,
    sensor_depth_m: f64,
    barometric_m: f64,
    tide_m: f64,
    density_m: f64,
    lever_arm_m: f64,
}

impl Environment<'_> {
    /// Steps 1–4 of the module documentation for absolute pressure `p_abs` (dbar) at `t`.
    fn sample(&self, t: f64, p_abs: f64, attitude: &Attitude) -> DepthSample {
        let origin_lat_deg = self.lat_deg;
        let p_atm = self
            .baro
            .and_then(|b| interp_clamped(&b.time_s, &b.pressure_hpa, t))
            .map(|h| h * 0.01)
            .unwrap_or(self.std_atm_dbar);
        let p_sea = p_abs - p_atm;
        let p_sea_std = p_abs - self.std_atm_dbar;
        let s_std = depth_standard_ocean(p_sea, origin_lat_deg);
        let s = match self.profile {
            Some(pr) => -gsw::conversions::z_from_p(p_sea, origin_lat_deg, pr.psi(p_sea), 0.0),
            None => s_std,
        };
        let eta = self
            .tide
            .and_then(|td| interp_clamped(&td.time_s, &td.height_m, t))
            .unwrap_or(0.0);
        let d_sensor = s - eta;
        let lever = match attitude_at(attitude, t) {
            Some(a) => -(rotation_from_rpy(a[0], a[1], a[2]) * self.r_depth).z,
            None => -self.r_depth.z,
        };
        DepthSample {
            depth_m: d_sensor + lever,
            sensor_depth_m: d_sensor,
            barometric_m: s_std - depth_standard_ocean(p_sea_std, origin_lat_deg),
            tide_m: -eta,
            density_m: s - s_std,
            lever_arm_m: lever,
        }
    }
}

impl DepthSolution {
    fn push(&mut self, t: f64, s: DepthSample) {
        self.time_s.push(t);
        self.sensor_depth_m.push(s.sensor_depth_m);
        self.depth_m.push(s.depth_m);
        self.barometric_m.push(s.barometric_m);
        self.tide_m.push(s.tide_m);
        self.density_m.push(s.density_m);
        self.lever_arm_m.push(s.lever_arm_m);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fallbacks_warn_and_lever_arm_uses_attitude() {
        let (mut b, _) =
            seachange_nav_testkit::synth::generate(&seachange_nav_testkit::synth::SynthConfig {
                duration_s: 60.0,
                ..Default::default()
            });
        let with = depth_series(&b, 27.52).unwrap();
        assert!(with.warnings.is_empty());
        assert!(with.tide_range.min_m < 0.0 && with.barometric_range.max_m > 0.0);
        b.barometer = None;
        b.tide = None;
        let without = depth_series(&b, 27.52).unwrap();
        let codes: Vec<&str> = without.warnings.iter().map(|w| w.code.as_str()).collect();
        assert_eq!(codes, ["no_barometer", "no_tide"]);
        assert_eq!(without.tide_range, CorrectionRange::default());
        // 1011.5 hPa instead of 1013.25: 0.0175 dbar more sea pressure, ≈ 1.73 cm deeper
        let d = with.sensor_depth_m[0] - without.sensor_depth_m[0] - with.tide_m[0];
        assert!((d - 0.0173).abs() < 0.0005, "{d}");
        // lever arm: depth sensor 0.25 m above the body origin (z = −0.25), small attitude
        assert!((with.lever_arm_m[0] - 0.25).abs() < 0.01);
        // absurd pressure is an error naming the file, not a huge allocation
        b.depth.pressure_dbar[3] = 1e12;
        let e = depth_series(&b, 27.52).unwrap_err().to_string();
        assert!(e.contains("nav/depth.csv") && e.contains("sample 3"), "{e}");
    }

    #[test]
    fn unesco_theta_check_value() {
        // UNESCO tech. paper 44 check value: θ(40, 40 °C, 10000 dbar, 0) = 36.89073 °C.
        let th = potential_temperature_68(40.0, 40.0, 10000.0, 0.0);
        assert!((th - 36.89073).abs() < 2e-5, "{th}");
    }

    #[test]
    fn standard_ocean_profile_gives_zero_density_correction() {
        // A CTD profile of standard seawater: SP such that SR = 35.16504, CT = 0.
        // CT=0 ⇔ θ such that ct_from_pt(SR, θ) = 0: find θ by bisection, then in-situ t.
        let sp = 35.16504 / (35.16504 / 35.0);
        let sr = gsw::conversions::sr_from_sp(sp);
        let (mut lo, mut hi) = (-2.0, 2.0);
        for _ in 0..80 {
            let m = 0.5 * (lo + hi);
            if gsw::conversions::ct_from_pt(sr, m).unwrap() > 0.0 {
                hi = m;
            } else {
                lo = m;
            }
        }
        let theta90 = 0.5 * (lo + hi);
        let mut ctd = Ctd::default();
        for k in 0..=15 {
            let p = k as f64 * 100.0;
            // in-situ temperature whose potential temperature is theta: invert by bisection
            let (mut a, mut b) = (-3.0, 3.0);
            for _ in 0..80 {
                let m = 0.5 * (a + b);
                let th = potential_temperature_68(sp, m * 1.00024, p, 0.0) / 1.00024;
                if th > theta90 {
                    b = m;
                } else {
                    a = m;
                }
            }
            ctd.pressure_dbar.push(p);
            ctd.temperature_c.push(0.5 * (a + b));
            ctd.salinity_psu.push(sp);
        }
        let prof = DensityProfile::from_ctd(&ctd, 1500.0, "s").unwrap();
        let p = 1300.0;
        let d_ctd = -gsw::conversions::z_from_p(p, 27.5, prof.psi(p), 0.0);
        let d_std = depth_standard_ocean(p, 27.5);
        assert!((d_ctd - d_std).abs() < 2e-3, "{d_ctd} vs {d_std}");
    }

    #[test]
    fn density_integration_matches_hydrostatic_brute_force() {
        // Warm, fresh water column: integrate g dz = v dP directly with fine steps
        // (gravity from gsw at each pressure) and compare with z_from_p + Ψ.
        let mut ctd = Ctd::default();
        for k in 0..=14 {
            let p = k as f64 * 100.0;
            ctd.pressure_dbar.push(p);
            ctd.temperature_c.push(20.0 - 14.0 * (p / 1400.0).sqrt());
            ctd.salinity_psu.push(34.5 + 0.3 * p / 1400.0);
        }
        let prof = DensityProfile::from_ctd(&ctd, 1400.0, "s").unwrap();
        let lat = 27.5;
        let p_end = 1300.0;
        let mut z = 0.0; // m, positive down
        let steps = 130_000;
        let dp = p_end / steps as f64;
        for k in 0..steps {
            let p = (k as f64 + 0.5) * dp;
            let sa = gsw::conversions::sr_from_sp(
                interp_clamped(&ctd.pressure_dbar, &ctd.salinity_psu, p).unwrap(),
            );
            let t = interp_clamped(&ctd.pressure_dbar, &ctd.temperature_c, p).unwrap();
            // CT at the profile points is interpolated in the profile; reproduce that here.
            let ct_at = |i: usize| {
                let s = ctd.salinity_psu[i];
                let th = potential_temperature_68(
                    s,
                    ctd.temperature_c[i] * 1.00024,
                    ctd.pressure_dbar[i],
                    0.0,
                );
                gsw::conversions::ct_from_pt(gsw::conversions::sr_from_sp(s), th / 1.00024).unwrap()
            };
            let cts: Vec<f64> = (0..ctd.pressure_dbar.len()).map(ct_at).collect();
            let _ = t;
            let ct = interp_clamped(&ctd.pressure_dbar, &cts, p).unwrap();
            let v = gsw::volume::specvol(sa, ct, p).unwrap();
            let g = gsw::earth::gravity(lat, p).unwrap();
            z += v * dp * 1e4 / g;
        }
        let d = -gsw::conversions::z_from_p(p_end, lat, prof.psi(p_end), 0.0);
        assert!((d - z).abs() < 0.01, "{d} vs brute force {z}");
        // and it differs from the standard ocean by a measurable amount
        assert!((d - depth_standard_ocean(p_end, lat)).abs() > 0.5);
    }

    #[test]
    fn inputs_need_a_sample_and_a_valid_latitude() {
        let e = check_inputs("s", 0, 10.0).unwrap_err().to_string();
        assert!(e.contains("nav/depth.csv"), "{e}");
        let e = check_inputs("s", 3, 90.5).unwrap_err().to_string();
        assert!(e.contains("site.origin_lat_deg"), "{e}");
        assert!(check_inputs("s", 1, -90.0).is_ok());
    }

    #[test]
    fn samples_need_finite_values_in_the_teos10_range() {
        assert!(check_sample("s", 0, 1.0, 100.0).is_ok());
        assert!(check_sample("s", 0, 1.0, -20.0).is_ok());
        let e = check_sample("s", 4, f64::NAN, 100.0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("sample 4") && e.contains("not a finite"), "{e}");
        let e = check_sample("s", 2, 1.0, -21.0).unwrap_err().to_string();
        assert!(e.contains("outside [-20"), "{e}");
    }

    #[test]
    fn fallback_warnings_name_the_missing_files() {
        assert!(fallback_warnings(true, true).is_empty());
        let w = fallback_warnings(false, false);
        let files: Vec<Option<&str>> = w.iter().map(|w| w.file.as_deref()).collect();
        assert_eq!(files, [Some("env/barometer.csv"), Some("env/tide.csv")]);
        assert_eq!(fallback_warnings(true, false)[0].code, "no_tide");
    }

    #[test]
    fn a_shallow_cast_warns_and_no_cast_is_no_profile() {
        let mut w = Vec::new();
        assert!(
            ctd_profile(None, 500.0, 10.0, "s", &mut w)
                .unwrap()
                .is_none()
        );
        assert!(
            ctd_profile(Some(&Ctd::default()), 500.0, 10.0, "s", &mut w)
                .unwrap()
                .is_none()
        );
        let ctd = Ctd {
            pressure_dbar: vec![0.0, 100.0],
            temperature_c: vec![10.0, 8.0],
            salinity_psu: vec![35.0, 35.0],
        };
        let p = ctd_profile(Some(&ctd), 105.0, 10.0, "s", &mut w).unwrap();
        assert_eq!(p.map(|p| p.max_measured_dbar), Some(100.0));
        assert!(w.is_empty(), "95 dbar of sea pressure is within the cast");
        assert!(
            ctd_profile(Some(&ctd), 500.0, 10.0, "s", &mut w)
                .unwrap()
                .is_some()
        );
        assert_eq!(w.len(), 1);
        assert_eq!(w[0].code, "ctd_too_shallow");
        assert!(w[0].message.contains("490.0 dbar"), "{}", w[0].message);
    }

    #[test]
    fn a_sample_without_environment_has_only_the_lever_arm() {
        let std_atm_dbar = STANDARD_ATMOSPHERE_HPA * 0.01;
        let env = Environment {
            baro: None,
            tide: None,
            profile: None,
            std_atm_dbar,
            lat_deg: 45.0,
            r_depth: nalgebra::Vector3::new(0.0, 0.0, -0.5),
        };
        let p_abs = 1000.0 + std_atm_dbar;
        let s = env.sample(0.0, p_abs, &Attitude::default());
        let s_std = depth_standard_ocean(1000.0, 45.0);
        assert_eq!(s.sensor_depth_m, s_std);
        assert_eq!((s.barometric_m, s.tide_m, s.density_m), (0.0, 0.0, 0.0));
        // no attitude: the lever arm is taken level
        assert_eq!(s.lever_arm_m, 0.5);
        assert_eq!(s.depth_m, s_std + 0.5);
        // a tide of 1.2 m and a low of 1003.25 hPa (0.1 dbar more sea pressure)
        let tide = Tide {
            time_s: vec![0.0],
            height_m: vec![1.2],
        };
        let baro = Barometer {
            time_s: vec![0.0],
            pressure_hpa: vec![1003.25],
        };
        let env = Environment {
            baro: Some(&baro),
            tide: Some(&tide),
            ..env
        };
        let s = env.sample(0.0, p_abs, &Attitude::default());
        assert_eq!(s.tide_m, -1.2);
        let deeper = depth_standard_ocean(1000.1, 45.0) - s_std;
        assert!(
            (s.barometric_m - deeper).abs() < 1e-9 && deeper > 0.09,
            "{}",
            s.barometric_m
        );
        assert!((s.sensor_depth_m - (s_std + deeper - 1.2)).abs() < 1e-9);
    }
}
