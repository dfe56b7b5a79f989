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

/// Pixel sizes of a map figure (font sizes in px, areas and margins in whole px).
#[derive(Debug, Clone, Copy, PartialEq)]
struct MapLayout {
    label_px: f64,
    tick_px: f64,
    cbar_w: u32,
    y_area: u32,
    x_area: u32,
    margin: u32,
    caption_h: u32,
    /// Width of the raster, px.
    plot_w: f64,
}

/// The layout of a map `w` px wide: fonts by print size, a colour bar on the right.
fn map_layout(w: u32) -> MapLayout {
    let label_px = pt(w, 11.0);
    let tick_px = pt(w, 10.0);
    let cbar_w = (label_px * 7.6) as u32;
    let y_area = (tick_px * 4.2) as u32;
    let margin = (tick_px * 0.8) as u32;
    MapLayout {
        label_px,
        tick_px,
        cbar_w,
        y_area,
        x_area: (tick_px * 2.6) as u32,
        margin,
        caption_h: (label_px * 1.8) as u32,
        plot_w: w.saturating_sub(cbar_w + y_area + 2 * margin).max(100) as f64,
    }
}

/// The axis extent of a map (coordinates relative to its axis origin) and the raster height.
#[derive(Debug, Clone, Copy, PartialEq)]
struct MapExtent {
    x0: f64,
    x1: f64,
    y0: f64,
    y1: f64,
    plot_h: f64,
}

/// The grid's extent at equal metres per pixel on a raster `plot_w` px wide; a grid taller
/// than 1.3 or flatter than 0.45 × the width gets its short axis widened about its centre.
fn map_extent(view: &GridView, (ox, oy): (f64, f64), plot_w: f64) -> MapExtent {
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
    MapExtent {
        x0,
        x1,
        y0,
        y1,
        plot_h,
    }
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
    let l = map_layout(w);
    let e = map_extent(view, style.axis_origin_m, l.plot_w);
    let h = (e.plot_h as u32) + l.x_area + l.caption_h + 2 * l.margin;

    let shade_view = overlay.shade_source.unwrap_or(view);
    let shade = style.hillshade.map(|s| (hillshade(shade_view, &s), s));
    let raster = Raster {
        view,
        style,
        shade: shade.as_ref().map(|(v, s)| (v.as_slice(), s)),
        shade_view,
        outline: overlay.outline,
    };
    let root = BitMapBackend::new(path, (w, h)).into_drawing_area();
    let de = draw_err(path);
    root.fill(&WHITE).map_err(&de)?;
    let (main, cbar) = root.split_horizontally(w - l.cbar_w);
    let mut chart = ChartBuilder::on(&main)
        .caption(&style.title, (FAMILY, l.label_px))
        .margin(l.margin)
        .x_label_area_size(l.x_area)
        .y_label_area_size(l.y_area)
        .build_cartesian_2d(e.x0..e.x1, e.y0..e.y1)
        .map_err(&de)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(&style.x_label)
        .y_desc(&style.y_label)
        .label_style((FAMILY, l.tick_px))
        .axis_desc_style((FAMILY, l.tick_px))
        .x_labels(6)
        .y_labels(6)
        .draw()
        .map_err(&de)?;
    let (xr, yr) = chart.plotting_area().get_pixel_range();
    draw_raster(&root, (xr.clone(), yr.clone()), &e, &raster, path)?;
    draw_scale_and_north(
        &root,
        (xr, yr),
        e.x1 - e.x0,
        l.tick_px,
        ScaleLayout::Boxed,
        path,
    )?;
    draw_colorbar(
        &cbar,
        style,
        l.margin,
        l.caption_h,
        l.x_area,
        l.tick_px,
        path,
    )?;
    root.present().map_err(&de)?;
    Ok(())
}

/// What a map's pixels are sampled from.
struct Raster<'a> {
    view: &'a GridView,
    style: &'a MapStyle,
    /// The hillshade of `shade_view` (row-major) and its sun.
    shade: Option<(&'a [f32], &'a Sun)>,
    shade_view: &'a GridView,
    outline: Option<&'a GridView>,
}

impl Raster<'_> {
    /// The colour at map coordinates (east, north): the nearest cell's colour, shaded when
    /// a hillshade is given, [`NODATA`] outside the grid or without data.
    fn colour_at(&self, xw: f64, yw: f64) -> Rgb {
        let view = self.view;
        let c = (xw - view.west_m) / view.cell_m;
        let r = (view.north_m - yw) / view.cell_m;
        if !(c >= 0.0 && r >= 0.0) {
            return NODATA;
        }
        let (ri, ci) = (r as usize, c as usize);
        let Some(v) = view.get(ri, ci) else {
            return NODATA;
        };
        let base = self
            .style
            .colormap
            .map(v as f64, self.style.range.0, self.style.range.1);
        match self.shade {
            Some((s, sun)) => {
                let sh = self.shade_view;
                let sc = (xw - sh.west_m) / sh.cell_m;
                let sr = (sh.north_m - yw) / sh.cell_m;
                let sv = if sc >= 0.0 && sr >= 0.0 && (sc as usize) < sh.cols {
                    s.get(sr as usize * sh.cols + sc as usize)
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

    /// Whether (east, north) is on the outline of a non-zero class: its class differs from
    /// a neighbour one pixel (`dx`, `dy` m) away.
    fn on_outline(&self, xw: f64, yw: f64, dx: f64, dy: f64) -> bool {
        let Some(o) = self.outline else {
            return false;
        };
        let here = class_at(o, xw, yw);
        let edge = [(dx, 0.0), (-dx, 0.0), (0.0, dy), (0.0, -dy)]
            .iter()
            .any(|(a, b)| class_at(o, xw + a, yw + b) != here);
        here != 0 && edge
    }
}

/// The raster, one sample per output pixel of the plot area `xr` × `yr`.
fn draw_raster<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    (xr, yr): (std::ops::Range<i32>, std::ops::Range<i32>),
    e: &MapExtent,
    raster: &Raster<'_>,
    path: &Path,
) -> Result<(), ReportError> {
    let de = draw_err(path);
    let (ox, oy) = raster.style.axis_origin_m;
    let pw = (xr.end - xr.start).max(1) as f64;
    let ph = (yr.end - yr.start).max(1) as f64;
    for py in yr.clone() {
        let yw = e.y1 - ((py - yr.start) as f64 + 0.5) / ph * (e.y1 - e.y0) + oy;
        for px in xr.clone() {
            let xw = e.x0 + ((px - xr.start) as f64 + 0.5) / pw * (e.x1 - e.x0) + ox;
            let mut colour = raster.colour_at(xw, yw);
            let dx = (e.x1 - e.x0) / pw;
            let dy = (e.y1 - e.y0) / ph;
            if raster.on_outline(xw, yw, dx, dy) {
                colour = [0, 0, 0];
            }
            root.draw_pixel((px, py), &RGBColor(colour[0], colour[1], colour[2]))
                .map_err(&de)?;
        }
    }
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

/// Where the scale bar goes, px: the bar of `len_m` metres is `len_px` long and `bar_h`
/// high with its top-left corner at (`bx`, `by`); `pad` is the padding and `text_h` the
/// text height.
#[derive(Debug, Clone, Copy, PartialEq)]
struct ScaleBar {
    len_m: f64,
    len_px: i32,
    pad: i32,
    bar_h: i32,
    bx: i32,
    by: i32,
    text_h: i32,
}

/// The scale bar of a plot spanning `xr` × `yr` px and `width_m` metres: the largest 1-2-5
/// length not above a quarter of the width, at the bottom left.
fn scale_bar(
    xr: &std::ops::Range<i32>,
    yr: &std::ops::Range<i32>,
    width_m: f64,
    font_px: f64,
) -> ScaleBar {
    let pw = (xr.end - xr.start).max(1) as f64;
    let len_m = nice_floor(width_m / 4.0);
    let pad = (font_px * 0.6) as i32;
    let bar_h = (font_px * 0.35).max(4.0) as i32;
    ScaleBar {
        len_m,
        len_px: (len_m / width_m * pw).round() as i32,
        pad,
        bar_h,
        bx: xr.start + pad,
        by: yr.end - pad - bar_h,
        text_h: font_px as i32,
    }
}

/// The scale bar's label: metres, or centimetres below 1 m.
fn scale_label(len_m: f64) -> String {
    if len_m >= 1.0 {
        format!("{len_m} m")
    } else {
        format!("{} cm", (len_m * 100.0).round())
    }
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
    let bar = scale_bar(&xr, &yr, width_m, font_px);
    draw_scale_bar(root, &bar, font_px, layout, path)?;
    draw_north_arrow(root, &bar, (&xr, &yr), font_px, layout, path)
}

/// A translucent white box behind a map's scale bar or arrow.
fn backing() -> ShapeStyle {
    RGBColor(255, 255, 255).mix(0.8).filled()
}

/// The scale bar: half black, half white (boxed) or clear, outlined, label above.
fn draw_scale_bar<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    b: &ScaleBar,
    font_px: f64,
    layout: ScaleLayout,
    path: &Path,
) -> Result<(), ReportError> {
    let de = draw_err(path);
    let boxed = layout == ScaleLayout::Boxed;
    let (bx, by, pad, len_px, bar_h) = (b.bx, b.by, b.pad, b.len_px, b.bar_h);
    if boxed {
        root.draw(&Rectangle::new(
            [
                (bx - pad / 2, by - b.text_h - pad / 2),
                (bx + len_px + pad / 2, by + bar_h + pad / 2),
            ],
            backing(),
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
    root.draw(&Text::new(
        scale_label(b.len_m),
        (bx, by - b.text_h),
        (FAMILY, font_px),
    ))
    .map_err(&de)?;
    Ok(())
}

/// The north arrow with its "N": right of the bar (inline) or top right on a box (boxed).
fn draw_north_arrow<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    b: &ScaleBar,
    (xr, yr): (&std::ops::Range<i32>, &std::ops::Range<i32>),
    font_px: f64,
    layout: ScaleLayout,
    path: &Path,
) -> Result<(), ReportError> {
    let de = draw_err(path);
    let pad = b.pad;
    let ah = (font_px * 1.6) as i32;
    let aw = (font_px * 0.5) as i32;
    let (ax, ay) = match layout {
        ScaleLayout::Inline => (b.bx + b.len_px.max(4 * aw) + 3 * pad, b.by - ah + b.bar_h),
        ScaleLayout::Boxed => (xr.end - pad - aw, yr.start + pad + b.text_h),
    };
    if layout == ScaleLayout::Boxed {
        root.draw(&Rectangle::new(
            [
                (ax - aw - pad / 2, yr.start + pad / 2),
                (ax + aw + pad / 2, ay + ah + pad / 2),
            ],
            backing(),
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

    fn view(cols: usize, rows: usize, values: Vec<f32>) -> GridView {
        GridView {
            cols,
            rows,
            west_m: 100.0,
            north_m: 50.0,
            cell_m: 1.0,
            values,
        }
    }

    fn style() -> MapStyle {
        MapStyle {
            title: "t".into(),
            colormap: Colormap::Viridis,
            range: (0.0, 1.0),
            colorbar_label: "m".into(),
            hillshade: None,
            width_px: 1600,
            axis_origin_m: (100.0, 40.0),
            x_label: "x".into(),
            y_label: "y".into(),
        }
    }

    #[test]
    fn layout_leaves_the_raster_what_axes_and_colour_bar_do_not_take() {
        let l = map_layout(1600);
        assert_eq!(l.plot_w, (1600 - l.cbar_w - l.y_area - 2 * l.margin) as f64);
        assert!(l.label_px > l.tick_px);
        // Narrow figures keep at least 100 px of raster.
        assert!(map_layout(400).plot_w >= 100.0);
    }

    #[test]
    fn extent_keeps_equal_metres_per_pixel_within_the_aspect_limits() {
        // 20 m × 10 m: height 0.5 × width, inside [0.45, 1.3].
        let e = map_extent(&view(20, 10, vec![0.0; 200]), (100.0, 40.0), 1000.0);
        assert_eq!(
            (e.x0, e.x1, e.y0, e.y1, e.plot_h),
            (0.0, 20.0, 0.0, 10.0, 500.0)
        );
        // 40 m × 4 m: too flat, north–south widened about the centre to 0.45 × 40 m.
        let e = map_extent(&view(40, 4, vec![0.0; 160]), (100.0, 40.0), 1000.0);
        assert_eq!(e.plot_h, 450.0);
        assert!(((e.y1 - e.y0) - 18.0).abs() < 1e-9 && ((e.y0 + e.y1) / 2.0 - 8.0).abs() < 1e-9);
        // 2 m × 10 m: too tall, east–west widened to 10 / 1.3 m.
        let e = map_extent(&view(2, 10, vec![0.0; 20]), (100.0, 40.0), 1000.0);
        assert_eq!(e.plot_h, 1300.0);
        assert!(
            ((e.x1 - e.x0) - 10.0 / 1.3).abs() < 1e-9 && ((e.x0 + e.x1) / 2.0 - 1.0).abs() < 1e-9
        );
    }

    #[test]
    fn raster_colours_cells_and_marks_no_data_and_outlines() {
        let v = view(2, 1, vec![0.0, f32::NAN]);
        let classes = view(2, 1, vec![1.0, 0.0]);
        let st = style();
        let r = Raster {
            view: &v,
            style: &st,
            shade: None,
            shade_view: &v,
            outline: None,
        };
        assert_eq!(
            r.colour_at(100.5, 49.5),
            Colormap::Viridis.map(0.0, 0.0, 1.0)
        );
        assert_eq!(r.colour_at(101.5, 49.5), NODATA);
        assert_eq!(r.colour_at(99.5, 49.5), NODATA);
        assert_eq!(r.colour_at(100.5, 50.5), NODATA);
        assert!(!r.on_outline(100.9, 49.5, 0.2, 0.2));
        let r = Raster {
            outline: Some(&classes),
            ..r
        };
        // Class 1 next to class 0 (and to the outside north and south): outlined.
        assert!(r.on_outline(100.9, 49.5, 0.2, 0.2));
        assert!(
            !r.on_outline(101.5, 49.5, 0.2, 0.2),
            "class 0 is never outlined"
        );
    }

    #[test]
    fn scale_bar_is_a_nice_quarter_of_the_width() {
        let b = scale_bar(&(100..900), &(0..600), 37.0, 20.0);
        assert_eq!(b.len_m, 5.0);
        assert_eq!(b.len_px, (5.0f64 / 37.0 * 800.0).round() as i32);
        assert_eq!((b.pad, b.bar_h, b.text_h), (12, 7, 20));
        assert_eq!((b.bx, b.by), (112, 600 - 12 - 7));
        assert_eq!(scale_label(5.0), "5 m");
        assert_eq!(scale_label(0.2), "20 cm");
    }
}
