//! Colour maps from published anchor tables, linearly interpolated in sRGB.
//!
//! * `viridis`, `cividis` — sequential, perceptually uniform (van der Walt & Smith 2015;
//!   Nuñez et al. 2018). Anchors: the 10-colour tables of R `viridisLite` (equal steps).
//! * `rdbu` — diverging (ColorBrewer RdBu, 11 classes, reversed so that negative is blue and
//!   positive is red, white at zero) for signed quantities such as change maps.
//!
//! With 10 anchors the sRGB interpolation stays within about one 8-bit step of the
//! 256-entry published tables, and lightness stays monotone for the sequential maps.

use crate::ReportError;

/// The colour maps' names (the allowed values of the `*_colormap` keys).
pub const COLORMAP_NAMES: [&str; 3] = ["viridis", "cividis", "rdbu"];

/// An RGB colour, 8 bits per channel.
pub type Rgb = [u8; 3];

/// A named colour map.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Colormap {
    /// Sequential, perceptually uniform (default for bathymetry).
    Viridis,
    /// Sequential, perceptually uniform and colour-vision-deficiency friendly.
    Cividis,
    /// Diverging blue–white–red for signed quantities.
    RdBu,
}

const VIRIDIS: [u32; 10] = [
    0x440154, 0x482878, 0x3E4A89, 0x31688E, 0x26828E, 0x1F9E89, 0x35B779, 0x6DCD59, 0xB4DE2C,
    0xFDE725,
];
const CIVIDIS: [u32; 10] = [
    0x00204D, 0x00336F, 0x39486B, 0x575C6D, 0x707173, 0x8A8779, 0xA69D75, 0xC4B56C, 0xE4CF5B,
    0xFFEA46,
];
/// ColorBrewer RdBu (11), ordered blue (negative) → red (positive).
const RDBU: [u32; 11] = [
    0x053061, 0x2166AC, 0x4393C3, 0x92C5DE, 0xD1E5F0, 0xF7F7F7, 0xFDDBC7, 0xF4A582, 0xD6604D,
    0xB2182B, 0x67001F,
];

impl Colormap {
    /// Parse a name (`viridis`, `cividis`, `rdbu`), case-insensitive.
    pub fn from_name(name: &str) -> Result<Colormap, ReportError> {
        match name.to_ascii_lowercase().as_str() {
            "viridis" => Ok(Colormap::Viridis),
            "cividis" => Ok(Colormap::Cividis),
            "rdbu" => Ok(Colormap::RdBu),
            other => Err(ReportError::Params(format!(
                "unknown colour map `{other}`; use one of viridis, cividis, rdbu"
            ))),
        }
    }

    /// Its name.
    pub fn name(self) -> &'static str {
        match self {
            Colormap::Viridis => "viridis",
            Colormap::Cividis => "cividis",
            Colormap::RdBu => "rdbu",
        }
    }

    /// True for diverging maps (centre the range on zero).
    pub fn is_diverging(self) -> bool {
        matches!(self, Colormap::RdBu)
    }

    fn anchors(self) -> &'static [u32] {
        match self {
            Colormap::Viridis => &VIRIDIS,
            Colormap::Cividis => &CIVIDIS,
            Colormap::RdBu => &RDBU,
        }
    }

    /// The colour at `t` in [0, 1] (clamped; NaN maps to the low end).
    pub fn at(self, t: f64) -> Rgb {
        let a = self.anchors();
        let n = a.len();
        let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
        let x = t * (n - 1) as f64;
        let i = (x.floor() as usize).min(n - 2);
        let f = x - i as f64;
        let c0 = unpack(a.get(i).copied().unwrap_or(0));
        let c1 = unpack(a.get(i + 1).copied().unwrap_or(0));
        let mut out = [0u8; 3];
        for k in 0..3 {
            let v = c0[k] as f64 + f * (c1[k] as f64 - c0[k] as f64);
            out[k] = v.round().clamp(0.0, 255.0) as u8;
        }
        out
    }

    /// The colour of `value` on the range [lo, hi].
    pub fn map(self, value: f64, lo: f64, hi: f64) -> Rgb {
        let span = hi - lo;
        let t = if span.abs() > 0.0 {
            (value - lo) / span
        } else {
            0.5
        };
        self.at(t)
    }
}

fn unpack(c: u32) -> Rgb {
    [(c >> 16) as u8, (c >> 8) as u8, c as u8]
}

/// CIE L* (D65) of an sRGB colour, 0–100.
pub fn lightness(c: Rgb) -> f64 {
    let lin = |u: u8| {
        let v = u as f64 / 255.0;
        if v <= 0.04045 {
            v / 12.92
        } else {
            ((v + 0.055) / 1.055).powf(2.4)
        }
    };
    let y = 0.2126 * lin(c[0]) + 0.7152 * lin(c[1]) + 0.0722 * lin(c[2]);
    if y > 216.0 / 24389.0 {
        116.0 * y.cbrt() - 16.0
    } else {
        y * 24389.0 / 27.0
    }
}

/// `#rrggbb`.
pub fn hex(c: Rgb) -> String {
    format!("#{:02x}{:02x}{:02x}", c[0], c[1], c[2])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sequential_maps_have_monotone_lightness() {
        for cm in [Colormap::Viridis, Colormap::Cividis] {
            let mut prev = -1.0;
            for i in 0..=200 {
                let l = lightness(cm.at(i as f64 / 200.0));
                assert!(
                    l >= prev - 0.3,
                    "{} not monotone at {i}: {l} < {prev}",
                    cm.name()
                );
                prev = prev.max(l);
            }
            let l0 = lightness(cm.at(0.0));
            let l1 = lightness(cm.at(1.0));
            assert!(l1 - l0 > 60.0, "{}: lightness span {l0}..{l1}", cm.name());
        }
    }

    #[test]
    fn endpoints_match_published_tables() {
        // matplotlib _viridis_data[0] = (0.267004, 0.004874, 0.329415), [255] = (0.993248, 0.906157, 0.143936)
        assert_eq!(Colormap::Viridis.at(0.0), [68, 1, 84]);
        assert_eq!(Colormap::Viridis.at(1.0), [253, 231, 37]);
        // matplotlib viridis at 0.5 (index 128) = (0.127568, 0.566949, 0.550556) = (33, 145, 140)
        let mid = Colormap::Viridis.at(0.5);
        for (a, b) in mid.iter().zip([33u8, 145, 140]) {
            assert!((*a as i32 - b as i32).abs() <= 3, "{mid:?}");
        }
        assert_eq!(Colormap::Cividis.at(0.0), [0, 32, 77]);
    }

    #[test]
    fn diverging_is_white_at_zero_and_symmetric_in_lightness() {
        let c = Colormap::RdBu.map(0.0, -1.0, 1.0);
        assert_eq!(c, [0xF7, 0xF7, 0xF7]);
        for t in [0.1, 0.25, 0.4] {
            let l = lightness(Colormap::RdBu.at(0.5 - t));
            let r = lightness(Colormap::RdBu.at(0.5 + t));
            assert!((l - r).abs() < 12.0, "t {t}: {l} vs {r}");
            assert!(l < lightness(c) && r < lightness(c));
        }
        assert!(Colormap::RdBu.is_diverging() && !Colormap::Viridis.is_diverging());
    }

    #[test]
    fn names_round_trip_and_unknown_is_an_error() {
        for cm in [Colormap::Viridis, Colormap::Cividis, Colormap::RdBu] {
            assert_eq!(Colormap::from_name(cm.name()).unwrap(), cm);
        }
        let e = Colormap::from_name("jet").unwrap_err().to_string();
        assert!(e.contains("viridis"), "{e}");
        assert_eq!(hex([255, 0, 16]), "#ff0010");
        // NaN and out-of-range clamp.
        assert_eq!(Colormap::Viridis.at(f64::NAN), Colormap::Viridis.at(0.0));
        assert_eq!(Colormap::Viridis.at(7.0), Colormap::Viridis.at(1.0));
    }
}
