//! Line / scatter charts (navigation σ, corrections, histograms, trajectory and factor graph),
//! drawn once generically and emitted as PNG and, optionally, SVG.

use crate::ReportError;
use crate::colormap::Rgb;
use crate::font::{FAMILY, ensure_font, pt};
use crate::map::{ScaleLayout, draw_err, draw_scale_and_north};
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use std::path::Path;

/// One drawn series.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Legend label (None = not in the legend).
    pub label: Option<String>,
    /// Colour.
    pub colour: Rgb,
    /// Line width, px at 1600 px figure width (scaled with the figure).
    pub width: f64,
    /// Dashed line.
    pub dashed: bool,
    /// Draw points as dots instead of a line.
    pub dots: bool,
    /// (x, y) points.
    pub points: Vec<(f64, f64)>,
}

impl Series {
    /// A solid line.
    pub fn line(label: Option<&str>, colour: Rgb, points: Vec<(f64, f64)>) -> Self {
        Series {
            label: label.map(str::to_string),
            colour,
            width: 3.0,
            dashed: false,
            dots: false,
            points,
        }
    }
}

/// A chart.
#[derive(Debug, Clone, PartialEq)]
pub struct XyChart {
    /// Title.
    pub title: String,
    /// x axis label with unit.
    pub x_label: String,
    /// y axis label with unit.
    pub y_label: String,
    /// Plot log10(y) (labels show y).
    pub log_y: bool,
    /// Equal metres per pixel on both axes (maps of tracks); adds a scale bar and north arrow.
    pub equal_aspect: bool,
    /// Height / width when not equal-aspect.
    pub aspect: f64,
    /// Series, drawn in order.
    pub series: Vec<Series>,
    /// Where the legend goes.
    pub legend: Legend,
}

impl XyChart {
    /// A plan view in the site frame: east right, north up, equal metres per pixel on both
    /// axes (so with a scale bar and north arrow), legend upper right.
    pub fn plan_view(title: String, series: Vec<Series>) -> Self {
        XyChart {
            title,
            x_label: "east (m)".into(),
            y_label: "north (m)".into(),
            log_y: false,
            equal_aspect: true,
            aspect: 1.0,
            series,
            legend: Legend::UpperRight,
        }
    }
}

/// Legend corner.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Legend {
    /// Upper left.
    UpperLeft,
    /// Upper right.
    #[default]
    UpperRight,
    /// Lower right.
    LowerRight,
}

/// Okabe–Ito colours (colour-vision-deficiency safe).
pub mod palette {
    use crate::colormap::Rgb;
    /// Orange.
    pub const ORANGE: Rgb = [0xE6, 0x9F, 0x00];
    /// Sky blue.
    pub const SKY: Rgb = [0x56, 0xB4, 0xE9];
    /// Bluish green.
    pub const GREEN: Rgb = [0x00, 0x9E, 0x73];
    /// Blue.
    pub const BLUE: Rgb = [0x00, 0x72, 0xB2];
    /// Vermillion.
    pub const VERMILLION: Rgb = [0xD5, 0x5E, 0x00];
    /// Reddish purple.
    pub const PURPLE: Rgb = [0xCC, 0x79, 0xA7];
    /// Grey.
    pub const GREY: Rgb = [0x99, 0x99, 0x99];
    /// Black.
    pub const BLACK: Rgb = [0, 0, 0];
}

/// Render the chart to `png` and, when given, `svg`.
pub fn render_chart(
    png: &Path,
    svg: Option<&Path>,
    chart: &XyChart,
    width_px: u32,
) -> Result<(), ReportError> {
    ensure_font().map_err(|m| ReportError::Draw {
        figure: png.to_path_buf(),
        message: m,
    })?;
    let w = width_px.max(400);
    let h = height(chart, w);
    {
        let root = BitMapBackend::new(png, (w, h)).into_drawing_area();
        draw(&root, chart, w, png)?;
        root.present().map_err(draw_err(png))?;
    }
    if let Some(svg) = svg {
        let root = SVGBackend::new(svg, (w, h)).into_drawing_area();
        draw(&root, chart, w, svg)?;
        root.present().map_err(draw_err(svg))?;
    }
    Ok(())
}

struct Extent {
    x0: f64,
    x1: f64,
    y0: f64,
    y1: f64,
}

fn ty(chart: &XyChart, y: f64) -> Option<f64> {
    if chart.log_y {
        (y > 0.0 && y.is_finite()).then(|| y.log10())
    } else {
        y.is_finite().then_some(y)
    }
}

fn extent(chart: &XyChart) -> Extent {
    let mut e = Extent {
        x0: f64::INFINITY,
        x1: f64::NEG_INFINITY,
        y0: f64::INFINITY,
        y1: f64::NEG_INFINITY,
    };
    for s in &chart.series {
        for &(x, y) in &s.points {
            if let (true, Some(y)) = (x.is_finite(), ty(chart, y)) {
                e.x0 = e.x0.min(x);
                e.x1 = e.x1.max(x);
                e.y0 = e.y0.min(y);
                e.y1 = e.y1.max(y);
            }
        }
    }
    if e.x1 < e.x0 || !e.x1.is_finite() {
        (e.x0, e.x1) = (0.0, 1.0);
    }
    if e.y1 < e.y0 || !e.y1.is_finite() {
        (e.y0, e.y1) = (0.0, 1.0);
    }
    let px = ((e.x1 - e.x0) * 0.04).max(1e-9);
    let py = ((e.y1 - e.y0) * 0.06).max(1e-9);
    e.x0 -= px;
    e.x1 += px;
    e.y0 -= py;
    e.y1 += py;
    if chart.equal_aspect {
        // Square-ish: widen the narrower axis so the plot is at most 1.2 tall per wide.
        let (dx, dy) = (e.x1 - e.x0, e.y1 - e.y0);
        if dy > 1.2 * dx {
            let extra = dy / 1.2 - dx;
            e.x0 -= extra / 2.0;
            e.x1 += extra / 2.0;
        } else if dy < 0.5 * dx {
            let extra = 0.5 * dx - dy;
            e.y0 -= extra / 2.0;
            e.y1 += extra / 2.0;
        }
    }
    e
}

struct Layout {
    label_px: f64,
    tick_px: f64,
    x_area: u32,
    y_area: u32,
    margin: u32,
    caption_h: u32,
}

fn layout(w: u32) -> Layout {
    let label_px = pt(w, 11.0);
    let tick_px = pt(w, 10.0);
    Layout {
        label_px,
        tick_px,
        x_area: (tick_px * 2.6) as u32,
        y_area: (tick_px * 4.6) as u32,
        margin: (tick_px * 0.8) as u32,
        caption_h: (label_px * 1.8) as u32,
    }
}

fn height(chart: &XyChart, w: u32) -> u32 {
    let l = layout(w);
    let plot_w = w.saturating_sub(l.y_area + 2 * l.margin).max(100) as f64;
    let plot_h = if chart.equal_aspect {
        let e = extent(chart);
        plot_w * (e.y1 - e.y0) / (e.x1 - e.x0)
    } else {
        plot_w * chart.aspect.clamp(0.2, 2.0)
    };
    plot_h as u32 + l.x_area + l.caption_h + 2 * l.margin
}

fn fmt_tick(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 {
        "0".into()
    } else if !(1e-3..1e5).contains(&a) {
        format!("{v:.1e}")
    } else if a >= 100.0 {
        format!("{v:.0}")
    } else {
        let s = format!("{v:.3}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        s.to_string()
    }
}

/// The chart's axes in its coordinates.
type Axes<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    chart: &XyChart,
    w: u32,
    path: &Path,
) -> Result<(), ReportError> {
    let de = draw_err(path);
    let l = layout(w);
    let e = extent(chart);
    let scale = w as f64 / 1600.0;
    root.fill(&WHITE).map_err(&de)?;
    let mut c = ChartBuilder::on(root)
        .caption(&chart.title, (FAMILY, l.label_px))
        .margin(l.margin)
        .x_label_area_size(l.x_area)
        .y_label_area_size(l.y_area)
        .build_cartesian_2d(e.x0..e.x1, e.y0..e.y1)
        .map_err(&de)?;
    draw_mesh(&mut c, chart, &e, &l, path)?;
    let mut any_label = false;
    for s in &chart.series {
        any_label |= draw_one_series(&mut c, chart, s, scale, &l, path)?;
    }
    if any_label {
        draw_legend(&mut c, chart.legend, &l, path)?;
    }
    if chart.equal_aspect {
        let plot = c.plotting_area();
        let (xr, yr) = plot.get_pixel_range();
        draw_scale_and_north(
            root,
            (xr, yr),
            e.x1 - e.x0,
            l.tick_px,
            ScaleLayout::Inline,
            path,
        )?;
    }
    Ok(())
}

/// Grid lines, axis labels and tick labels (y in decades on a log axis).
fn draw_mesh<DB: DrawingBackend>(
    c: &mut Axes<'_, DB>,
    chart: &XyChart,
    e: &Extent,
    l: &Layout,
    path: &Path,
) -> Result<(), ReportError> {
    let log = chart.log_y;
    // Values within 1e-9 of the span from zero are zero (tick rounding noise).
    let (xs, ys) = ((e.x1 - e.x0).abs() * 1e-9, (e.y1 - e.y0).abs() * 1e-9);
    let snap = |v: f64, eps: f64| if v.abs() < eps { 0.0 } else { v };
    let yfmt = move |v: &f64| {
        if log {
            fmt_tick(10f64.powf(*v))
        } else {
            fmt_tick(snap(*v, ys))
        }
    };
    let xfmt = move |v: &f64| fmt_tick(snap(*v, xs));
    c.configure_mesh()
        .light_line_style(RGBColor(235, 235, 235))
        .bold_line_style(RGBColor(210, 210, 210))
        .x_desc(&chart.x_label)
        .y_desc(&chart.y_label)
        .label_style((FAMILY, l.tick_px))
        .axis_desc_style((FAMILY, l.tick_px))
        .x_labels(7)
        .y_labels(y_label_count(log, e))
        .x_label_formatter(&xfmt)
        .y_label_formatter(&yfmt)
        .draw()
        .map_err(draw_err(path))
}

/// How many y labels to ask plotters for: 7, or on a log axis one per decade (within 3–10,
/// so that plotters picks integer exponents: 1, 10, 100 …).
fn y_label_count(log: bool, e: &Extent) -> usize {
    if log {
        ((e.y1 - e.y0).ceil() as usize + 1).clamp(3, 10)
    } else {
        7
    }
}

/// The points of `s` as plotted: y transformed for the axis, non-finite points left out.
fn plotted_points(chart: &XyChart, s: &Series) -> Vec<(f64, f64)> {
    s.points
        .iter()
        .filter_map(|&(x, y)| Some((x, ty(chart, y)?)).filter(|p| p.0.is_finite()))
        .collect()
}

/// A line width given at 1600 px, at the figure's `scale`, whole px, at least 1.
fn stroke_px(width: f64, scale: f64) -> u32 {
    ((width * scale).round() as u32).max(1)
}

/// Draw one series as dots, a dashed or a solid line; registers its legend entry and says
/// whether it has one.
fn draw_one_series<'a, DB: DrawingBackend + 'a>(
    c: &mut Axes<'a, DB>,
    chart: &XyChart,
    s: &Series,
    scale: f64,
    l: &Layout,
    path: &Path,
) -> Result<bool, ReportError> {
    let de = draw_err(path);
    let pts = plotted_points(chart, s);
    if pts.is_empty() {
        return Ok(false);
    }
    let colour = RGBColor(s.colour[0], s.colour[1], s.colour[2]);
    let sw = stroke_px(s.width, scale);
    let style = colour.stroke_width(sw);
    let anno = if s.dots {
        let r = ((s.width * 1.5 * scale).round() as i32).max(2);
        c.draw_series(pts.iter().map(|&p| Circle::new(p, r, colour.filled())))
            .map_err(&de)?
    } else if s.dashed {
        let d = (12.0 * scale).max(3.0) as i32;
        c.draw_series(DashedLineSeries::new(pts, d, d * 2 / 3, style))
            .map_err(&de)?
    } else {
        c.draw_series(LineSeries::new(pts, style)).map_err(&de)?
    };
    let Some(label) = &s.label else {
        return Ok(false);
    };
    let (dots, dashed) = (s.dots, s.dashed);
    let lw = (l.tick_px * 1.2) as i32;
    anno.label(label.as_str()).legend(move |(x, y)| {
        if dots {
            Circle::new((x + lw / 2, y), 5, colour.filled()).into_dyn()
        } else if dashed {
            plotters::element::DashedPathElement::new(
                vec![(x, y), (x + lw, y)],
                lw / 3,
                lw / 3,
                colour.stroke_width(sw),
            )
            .into_dyn()
        } else {
            PathElement::new(vec![(x, y), (x + lw, y)], colour.stroke_width(sw)).into_dyn()
        }
    });
    Ok(true)
}

/// The legend box in its corner.
fn draw_legend<'a, DB: DrawingBackend + 'a>(
    c: &mut Axes<'a, DB>,
    legend: Legend,
    l: &Layout,
    path: &Path,
) -> Result<(), ReportError> {
    c.configure_series_labels()
        .position(match legend {
            Legend::UpperLeft => SeriesLabelPosition::UpperLeft,
            Legend::UpperRight => SeriesLabelPosition::UpperRight,
            Legend::LowerRight => SeriesLabelPosition::LowerRight,
        })
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FAMILY, l.tick_px))
        .legend_area_size((l.tick_px * 1.6) as i32)
        .draw()
        .map_err(draw_err(path))
}

/// Step-shaped (x, y) outline of a histogram normalised to fractions: `bins` equal bins on
/// [lo, hi]; values outside are ignored.
pub fn histogram_outline(values: &[f64], lo: f64, hi: f64, bins: usize) -> Vec<(f64, f64)> {
    let bins = bins.max(1);
    let mut counts = vec![0u64; bins];
    let width = (hi - lo) / bins as f64;
    let mut total = 0u64;
    if width > 0.0 {
        for &v in values {
            if v.is_finite() && v >= lo && v <= hi {
                let i = (((v - lo) / width) as usize).min(bins - 1);
                if let Some(c) = counts.get_mut(i) {
                    *c += 1;
                    total += 1;
                }
            }
        }
    }
    let mut pts = vec![(lo, 0.0)];
    for (i, &c) in counts.iter().enumerate() {
        let f = if total > 0 {
            c as f64 / total as f64
        } else {
            0.0
        };
        let a = lo + i as f64 * width;
        pts.push((a, f));
        pts.push((a + width, f));
    }
    pts.push((hi, 0.0));
    pts
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn histogram_outline_sums_to_one() {
        let v = [0.05, 0.15, 0.15, 0.95, 2.0, f64::NAN];
        let p = histogram_outline(&v, 0.0, 1.0, 10);
        assert_eq!(p.len(), 22);
        // bin heights at odd indices
        let sum: f64 = p.iter().skip(1).step_by(2).take(10).map(|q| q.1).sum();
        assert!((sum - 1.0).abs() < 1e-12, "{sum}");
        assert_eq!(p[3].1, 0.5); // bin 1 holds 2 of 4
        assert_eq!(p[1].1, 0.25);
    }

    #[test]
    fn plotted_points_drop_what_the_axis_cannot_show() {
        let mut chart = XyChart::plan_view("t".into(), Vec::new());
        let s = Series::line(
            None,
            palette::BLACK,
            vec![
                (0.0, 1.0),
                (f64::NAN, 1.0),
                (1.0, f64::INFINITY),
                (2.0, -1.0),
                (3.0, 100.0),
            ],
        );
        assert_eq!(
            plotted_points(&chart, &s),
            vec![(0.0, 1.0), (2.0, -1.0), (3.0, 100.0)]
        );
        chart.log_y = true;
        assert_eq!(plotted_points(&chart, &s), vec![(0.0, 0.0), (3.0, 2.0)]);
    }

    #[test]
    fn widths_and_log_labels() {
        assert_eq!(stroke_px(3.0, 1.0), 3);
        assert_eq!(stroke_px(3.0, 0.5), 2);
        assert_eq!(stroke_px(1.5, 0.25), 1);
        let e = |y0: f64, y1: f64| Extent {
            x0: 0.0,
            x1: 1.0,
            y0,
            y1,
        };
        assert_eq!(y_label_count(false, &e(-3.0, 2.0)), 7);
        // Decades −2.1 … 1.2: 4 → 5 labels; a narrow span still gets 3, a wide one 10.
        assert_eq!(y_label_count(true, &e(-2.1, 1.2)), 5);
        assert_eq!(y_label_count(true, &e(0.0, 0.3)), 3);
        assert_eq!(y_label_count(true, &e(-20.0, 20.0)), 10);
    }

    #[test]
    fn tick_format() {
        assert_eq!(fmt_tick(0.05), "0.05");
        assert_eq!(fmt_tick(2.0), "2");
        assert_eq!(fmt_tick(250.0), "250");
        assert_eq!(fmt_tick(0.0), "0");
        assert_eq!(fmt_tick(1e-5), "1.0e-5");
    }

    #[test]
    fn png_and_svg_are_written_and_deterministic() {
        let d = tempfile::tempdir().unwrap();
        let chart = XyChart {
            title: "t <&>".into(),
            x_label: "time (s)".into(),
            y_label: "σ (m)".into(),
            log_y: true,
            equal_aspect: false,
            aspect: 0.5,
            legend: Legend::UpperLeft,
            series: vec![
                Series::line(Some("dr"), palette::ORANGE, vec![(0.0, 0.01), (10.0, 1.0)]),
                Series {
                    dashed: true,
                    ..Series::line(None, palette::BLUE, vec![(0.0, 0.02), (10.0, 0.03)])
                },
            ],
        };
        let a = d.path().join("a.png");
        let s = d.path().join("a.svg");
        render_chart(&a, Some(&s), &chart, 800).unwrap();
        let b = d.path().join("b.png");
        render_chart(&b, None, &chart, 800).unwrap();
        assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
        let svg = std::fs::read_to_string(&s).unwrap();
        assert!(
            svg.contains("<svg") && svg.contains("&lt;&amp;&gt;"),
            "{}",
            &svg[..200]
        );
    }
}
