//! Map figures: a raster (optionally hillshaded) in metres with axes, colour bar with units,
//! scale bar and north arrow. PNG through plotters' bitmap backend.

use crate::ReportError;
use crate::colormap::{Colormap, Rgb};
use crate::font::{FAMILY, ensure_font, pt};
use crate::gridview::GridView;
use crate::hillshade::{Sun, hillshade, shade_colour};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// How to draw a map.
#[derive(Debug, Clone, PartialEq)]
pub struct MapStyle {
    /// Title above the map.
    pub title: String,
    /// Colour map.
    pub colormap: Colormap,
    /// Value range mapped to the colour map ends.
    pub range: (f64, f64),
    /// Colour bar label with units, e.g. "elevation (m)".
    pub colorbar_label: String,
    /// Hillshade (None = flat colours).
    pub hillshade: Option<Sun>,
    /// Figure width, px (height follows the map's aspect).
    pub width_px: u32,
    /// Easting/northing subtracted for axis labels (so axes read in metres from a corner).
    pub axis_origin_m: (f64, f64),
    /// Axis labels.
    pub x_label: String,
    /// Axis labels.
    pub y_label: String,
}

/// No-data colour.
pub const NODATA: Rgb = [232, 232, 232];

pub(crate) fn draw_err<E: std::fmt::Display>(figure: &Path) -> impl Fn(E) -> ReportError + '_ {
    move |e| ReportError::Draw {
        figure: figure.to_path_buf(),
        message: e.to_string(),
    }
}

/// A "nice" number (1, 2 or 5 × 10^k) not above `x`.
pub fn nice_floor(x: f64) -> f64 {
    if x <= 0.0 || !x.is_finite() {
        return 1.0;
    }
    let p = 10f64.powf(x.log10().floor());
    let m = x / p;
    let n = if m >= 5.0 {
        5.0
    } else if m >= 2.0 {
        2.0
    } else {
        1.0
    };
    n * p
}

/// What a map may draw over its raster: a hillshade of another surface (e.g. the `from`
/// bathymetry under a change map) and the outline of non-zero cells of a class raster (e.g.
/// significant change), each looked up by map coordinates so any lattice works.
#[derive(Debug, Clone, Copy, Default)]
pub struct Overlay<'a> {
    /// Surface to hillshade instead of the raster itself.
    pub shade_source: Option<&'a GridView>,
    /// Class raster whose non-zero regions are outlined in black.
    pub outline: Option<&'a GridView>,
}

/// Render a map PNG.
pub fn render_map_png(path: &Path, view: &GridView, style: &MapStyle) -> Result<(), ReportError> {
    render_map_png_with(path, view, style, &Overlay::default())
}

fn class_at(g: &GridView, xw: f64, yw: f64) -> i32 {
    g.at(xw, yw).map_or(0, |v| v.round() as i32)
}

/// Render a map PNG with an [`Overlay`].
pub fn render_map_png_with(
    path: &Path,
    view: &GridView,
    style: &MapStyle,
    overlay: &Overlay<'_>,
) -> Result<(), ReportError> {
    ensure_font().map_err(|m| ReportError::Draw {
        figure: path.to_path_buf(),
        message: m,
    })?;
    if view.rows == 0 || view.cols == 0 || view.cell_m <= 0.0 || !view.cell_m.is_finite() {
        return Err(ReportError::Data {
            path: path.to_path_buf(),
            message: "empty grid".into(),
        });
    }
    let w = style.width_px.max(400);
    let label_px = pt(w, 11.0);
    let tick_px = pt(w, 10.0);
    let cbar_w = (label_px * 7.6) as u32;
    let y_area = (tick_px * 4.2) as u32;
    let x_area = (tick_px * 2.6) as u32;
    let margin = (tick_px * 0.8) as u32;
    let caption_h = (label_px * 1.8) as u32;
    let plot_w = w.saturating_sub(cbar_w + y_area + 2 * margin).max(100) as f64;

    // World extent (axis coordinates relative to axis_origin_m), equal metres per pixel.
    let (ox, oy) = style.axis_origin_m;
    let mut x0 = view.west_m - ox;
    let mut x1 = view.east_m() - ox;
    let mut y0 = view.south_m() - oy;
    let mut y1 = view.north_m - oy;
    let mut plot_h = plot_w * (y1 - y0) / (x1 - x0);
    let (min_h, max_h) = (plot_w * 0.45, plot_w * 1.3);
    if plot_h > max_h {
        let extra = (y1 - y0) * plot_w / max_h - (x1 - x0);
        x0 -= extra / 2.0;
        x1 += extra / 2.0;
        plot_h = max_h;
    } else if plot_h < min_h {
        let extra = (x1 - x0) * min_h / plot_w - (y1 - y0);
        y0 -= extra / 2.0;
        y1 += extra / 2.0;
        plot_h = min_h;
    }
    let h = (plot_h as u32) + x_area + caption_h + 2 * margin;

    let shade_view = overlay.shade_source.unwrap_or(view);
    let shade = style.hillshade.map(|s| (hillshade(shade_view, &s), s));
    let root = BitMapBackend::new(path, (w, h)).into_drawing_area();
    let de = draw_err(path);
    root.fill(&WHITE).map_err(&de)?;
    let (main, cbar) = root.split_horizontally(w - cbar_w);
    let mut chart = ChartBuilder::on(&main)
        .caption(&style.title, (FAMILY, label_px))
        .margin(margin)
        .x_label_area_size(x_area)
        .y_label_area_size(y_area)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(&de)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(&style.x_label)
        .y_desc(&style.y_label)
        .label_style((FAMILY, tick_px))
        .axis_desc_style((FAMILY, tick_px))
        .x_labels(6)
        .y_labels(6)
        .draw()
        .map_err(&de)?;

    // Raster, one sample per output pixel (nearest cell).
    let plot = chart.plotting_area();
    let (xr, yr) = plot.get_pixel_range();
    let pw = (xr.end - xr.start).max(1) as f64;
    let ph = (yr.end - yr.start).max(1) as f64;
    for py in yr.clone() {
        let yw = y1 - ((py - yr.start) as f64 + 0.5) / ph * (y1 - y0) + oy;
        for px in xr.clone() {
            let xw = x0 + ((px - xr.start) as f64 + 0.5) / pw * (x1 - x0) + ox;
            let c = (xw - view.west_m) / view.cell_m;
            let r = (view.north_m - yw) / view.cell_m;
            let mut colour = if c >= 0.0 && r >= 0.0 {
                let (ri, ci) = (r as usize, c as usize);
                match view.get(ri, ci) {
                    Some(v) => {
                        let base = style.colormap.map(v as f64, style.range.0, style.range.1);
                        match &shade {
                            Some((s, sun)) => {
                                let sc = (xw - shade_view.west_m) / shade_view.cell_m;
                                let sr = (shade_view.north_m - yw) / shade_view.cell_m;
                                let sv =
                                    if sc >= 0.0 && sr >= 0.0 && (sc as usize) < shade_view.cols {
                                        s.get(sr as usize * shade_view.cols + sc as usize)
                                            .copied()
                                            .unwrap_or(f32::NAN)
                                    } else {
                                        f32::NAN
                                    };
                                shade_colour(base, sv, sun)
                            }
                            None => base,
                        }
                    }
                    None => NODATA,
                }
            } else {
                NODATA
            };
            if let Some(o) = overlay.outline {
                let here = class_at(o, xw, yw);
                let dx = (x1 - x0) / pw;
                let dy = (y1 - y0) / ph;
                let edge = [(dx, 0.0), (-dx, 0.0), (0.0, dy), (0.0, -dy)]
                    .iter()
                    .any(|(a, b)| class_at(o, xw + a, yw + b) != here);
                if here != 0 && edge {
                    colour = [0, 0, 0];
                }
            }
            root.draw_pixel((px, py), &RGBColor(colour[0], colour[1], colour[2]))
                .map_err(&de)?;
        }
    }
    draw_scale_and_north(
        &root,
        (xr.clone(), yr.clone()),
        x1 - x0,
        tick_px,
        ScaleLayout::Boxed,
        path,
    )?;
    draw_colorbar(&cbar, style, margin, caption_h, x_area, tick_px, path)?;
    root.present().map_err(&de)?;
    Ok(())
}

/// How [`draw_scale_and_north`] lays out its scale bar and north arrow.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum ScaleLayout {
    /// Charts: a black-and-clear bar bottom-left, the arrow just right of it, "N" beside the
    /// arrow; drawn straight onto the plot.
    Inline,
    /// Maps: an alternating black/white bar bottom-left and the arrow top-right with "N" above
    /// it, each on a translucent white box so they read over any colour.
    Boxed,
}

/// Scale bar and north arrow (the plot's y axis is north) for a plot spanning the pixel
/// ranges `xr` × `yr` and `width_m` metres across. The bar is the largest 1-2-5 length not
/// above a quarter of the width, labelled in m (cm below 1 m).
pub(crate) fn draw_scale_and_north<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    (xr, yr): (std::ops::Range<i32>, std::ops::Range<i32>),
    width_m: f64,
    font_px: f64,
    layout: ScaleLayout,
    path: &Path,
) -> Result<(), ReportError> {
    let de = draw_err(path);
    let boxed = layout == ScaleLayout::Boxed;
    let backing = RGBColor(255, 255, 255).mix(0.8).filled();
    let pw = (xr.end - xr.start).max(1) as f64;
    let len_m = nice_floor(width_m / 4.0);
    let len_px = (len_m / width_m * pw).round() as i32;
    let pad = (font_px * 0.6) as i32;
    let bar_h = (font_px * 0.35).max(4.0) as i32;
    let bx = xr.start + pad;
    let by = yr.end - pad - bar_h;
    let text_h = font_px as i32;
    if boxed {
        root.draw(&Rectangle::new(
            [
                (bx - pad / 2, by - text_h - pad / 2),
                (bx + len_px + pad / 2, by + bar_h + pad / 2),
            ],
            backing,
        ))
        .map_err(&de)?;
    }
    let half = len_px / 2;
    root.draw(&Rectangle::new(
        [(bx, by), (bx + half, by + bar_h)],
        BLACK.filled(),
    ))
    .map_err(&de)?;
    if boxed {
        root.draw(&Rectangle::new(
            [(bx + half, by), (bx + len_px, by + bar_h)],
            WHITE.filled(),
        ))
        .map_err(&de)?;
    }
    root.draw(&Rectangle::new(
        [(bx, by), (bx + len_px, by + bar_h)],
        BLACK.stroke_width(1),
    ))
    .map_err(&de)?;
    let label = if len_m >= 1.0 {
        format!("{len_m} m")
    } else {
        format!("{} cm", (len_m * 100.0).round())
    };
    root.draw(&Text::new(label, (bx, by - text_h), (FAMILY, font_px)))
        .map_err(&de)?;

    // North arrow
    let ah = (font_px * 1.6) as i32;
    let aw = (font_px * 0.5) as i32;
    let (ax, ay) = match layout {
        ScaleLayout::Inline => (bx + len_px.max(4 * aw) + 3 * pad, by - ah + bar_h),
        ScaleLayout::Boxed => (xr.end - pad - aw, yr.start + pad + text_h),
    };
    if boxed {
        root.draw(&Rectangle::new(
            [
                (ax - aw - pad / 2, yr.start + pad / 2),
                (ax + aw + pad / 2, ay + ah + pad / 2),
            ],
            backing,
        ))
        .map_err(&de)?;
    }
    root.draw(&Polygon::new(
        vec![
            (ax, ay),
            (ax + aw, ay + ah),
            (ax, ay + ah * 3 / 4),
            (ax - aw, ay + ah),
        ],
        BLACK.filled(),
    ))
    .map_err(&de)?;
    match layout {
        ScaleLayout::Inline => {
            root.draw(&Text::new("N", (ax + aw + pad / 2, ay), (FAMILY, font_px)))
        }
        ScaleLayout::Boxed => {
            let style = TextStyle::from((FAMILY, font_px).into_font()).pos(
                plotters::style::text_anchor::Pos::new(
                    plotters::style::text_anchor::HPos::Center,
                    plotters::style::text_anchor::VPos::Top,
                ),
            );
            root.draw(&Text::new("N", (ax, yr.start + pad / 2), style))
        }
    }
    .map_err(&de)?;
    Ok(())
}

/// Vertical colour bar with ticks and label.
pub(crate) fn draw_colorbar<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    style: &MapStyle,
    margin: u32,
    top: u32,
    bottom: u32,
    font_px: f64,
    path: &Path,
) -> Result<(), ReportError> {
    let de = draw_err(path);
    let (lo, hi) = style.range;
    let (lo, hi) = if hi > lo {
        (lo, hi)
    } else {
        (lo - 0.5, lo + 0.5)
    };
    let (aw, _) = area.dim_in_pixel();
    let bar_w = (font_px * 0.9) as u32;
    let desc_w = (font_px * 1.5) as u32;
    let inner = area.margin(top + margin, bottom + margin, margin / 2, 0);
    let (_, ah) = inner.dim_in_pixel();
    // The unit label, rotated, along the right edge (drawn by hand: plotters' right-hand
    // axis description is placed partly outside the figure with rotated ab_glyph text).
    let label_style = TextStyle::from((FAMILY, font_px).into_font())
        .transform(FontTransform::Rotate90)
        .pos(plotters::style::text_anchor::Pos::new(
            plotters::style::text_anchor::HPos::Center,
            plotters::style::text_anchor::VPos::Center,
        ));
    inner
        .draw(&Text::new(
            style.colorbar_label.clone(),
            (
                (aw - desc_w / 2) as i32 - margin as i32 / 2,
                (ah / 2) as i32,
            ),
            label_style,
        ))
        .map_err(&de)?;
    let mut chart = ChartBuilder::on(&inner)
        .y_label_area_size(0)
        .right_y_label_area_size(aw.saturating_sub(bar_w + margin + desc_w))
        .build_cartesian_2d(0.0..1.0, lo..hi)
        .map_err(&de)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .label_style((FAMILY, font_px))
        .axis_desc_style((FAMILY, font_px))
        .y_labels(6)
        .draw()
        .map_err(&de)?;
    let n = 128;
    chart
        .draw_series((0..n).map(|i| {
            let a = lo + (hi - lo) * i as f64 / n as f64;
            let b = lo + (hi - lo) * (i + 1) as f64 / n as f64;
            let c = style.colormap.at((i as f64 + 0.5) / n as f64);
            Rectangle::new([(0.0, a), (1.0, b)], RGBColor(c[0], c[1], c[2]).filled())
        }))
        .map_err(&de)?;
    chart
        .draw_series(std::iter::once(Rectangle::new(
            [(0.0, lo), (1.0, hi)],
            BLACK.stroke_width(1),
        )))
        .map_err(&de)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nice_numbers() {
        assert_eq!(nice_floor(7.3), 5.0);
        assert_eq!(nice_floor(3.0), 2.0);
        assert_eq!(nice_floor(0.17), 0.1);
        assert_eq!(nice_floor(25.0), 20.0);
        assert_eq!(nice_floor(-1.0), 1.0);
    }
}
