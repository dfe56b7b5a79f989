//! The embedded font (DejaVu Sans, Bitstream Vera licence: `assets/DejaVuSans-LICENSE.txt`)
//! registered once with plotters' pure-Rust `ab_glyph` text renderer, and print-size rules.
//!
//! Print size: a figure `width_px` wide printed at 16 cm has `width_px / 160` px per mm, and
//! 1 pt = 0.3528 mm, so `pt(width_px, p) = p · 0.3528 · width_px / 160` px.

use std::sync::OnceLock;

static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");
static REGISTERED: OnceLock<Result<(), String>> = OnceLock::new();

/// The family name figures use.
pub const FAMILY: &str = "sans-serif";

/// Register the embedded font (idempotent). An error means text cannot be drawn.
pub fn ensure_font() -> Result<(), String> {
    REGISTERED
        .get_or_init(|| {
            plotters::style::register_font(FAMILY, plotters::style::FontStyle::Normal, FONT)
                .map_err(|_| "the embedded DejaVu Sans font did not parse".to_string())
        })
        .clone()
}

/// Pixels of a `points`-pt font on a figure `width_px` wide printed at 16 cm.
pub fn pt(width_px: u32, points: f64) -> f64 {
    (points * 0.3528 * width_px as f64 / 160.0).max(8.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn font_registers_and_print_size_is_ten_point_at_16cm() {
        ensure_font().unwrap();
        ensure_font().unwrap();
        // 1600 px over 16 cm = 10 px/mm; 10 pt = 3.528 mm = 35.28 px.
        assert!((pt(1600, 10.0) - 35.28).abs() < 1e-9);
    }
}
