//! Figure helpers shared by every section: the [`Builder`] that renders a chart or map into
//! `figures/`, places it in the page and records the file (or, when drawing fails, a
//! "not available" note and a `report_figure_failed` warning); the site map style and the
//! colour of each navigation method.

use crate::ReportError;
use crate::charts::{XyChart, palette, render_chart};
use crate::colormap::Colormap;
use crate::gridview::GridView;
use crate::hillshade::Sun;
use crate::html::{Figure, Page};
use crate::map::{MapStyle, Overlay, render_map_png_with};
use crate::notes::Notes;
use crate::params::ReportParams;
use crate::session_data::{METHODS, SessionData};
use seachange_core::stage::Warning;
use std::collections::BTreeMap;
use std::path::PathBuf;

/// A map of one session's grid, `width_px` wide, axes in metres from the session's common
/// `origin` (easting, northing).
pub(crate) fn site_map(
    width_px: u32,
    origin: (f64, f64),
    title: String,
    colormap: Colormap,
    range: (f64, f64),
    colorbar_label: &str,
    hillshade: Option<Sun>,
) -> MapStyle {
    MapStyle {
        title,
        colormap,
        range,
        colorbar_label: colorbar_label.into(),
        hillshade,
        width_px,
        axis_origin_m: origin,
        x_label: "easting (m)".into(),
        y_label: "northing (m)".into(),
    }
}

/// The colour of a navigation method's lines in every chart.
pub(crate) fn method_colour(m: &str) -> [u8; 3] {
    match m {
        "dr" => palette::ORANGE,
        "aided" => palette::BLUE,
        "merged" => palette::PURPLE,
        _ => palette::GREEN,
    }
}

/// Builds the figures and the page.
pub(crate) struct Builder<'p> {
    pub(crate) dir: PathBuf,
    pub(crate) p: &'p ReportParams,
    pub(crate) files: Vec<String>,
    pub(crate) notes: Notes,
}

impl Builder<'_> {
    fn fig_path(&self, rel: &str) -> PathBuf {
        self.dir.join(rel)
    }

    pub(crate) fn chart(
        &mut self,
        page: &mut Page,
        stem: &str,
        chart: &XyChart,
        alt: &str,
        caption: &str,
    ) {
        let png = format!("figures/{stem}.png");
        let svg = self.p.svg.then(|| format!("figures/{stem}.svg"));
        let svg_path = svg.as_deref().map(|f| self.fig_path(f));
        let rendered = render_chart(
            &self.fig_path(&png),
            svg_path.as_deref(),
            chart,
            self.p.figure_width_px,
        );
        self.place(
            page,
            rendered,
            Figure {
                src: png,
                svg,
                alt: alt.into(),
                caption: caption.into(),
            },
        );
    }

    pub(crate) fn map(
        &mut self,
        page: &mut Page,
        stem: &str,
        g: &GridView,
        style: &MapStyle,
        caption: &str,
    ) {
        self.map_with(page, stem, g, style, &Overlay::default(), caption);
    }

    /// A map with an overlay (hillshade of another surface, outlines).
    pub(crate) fn map_with(
        &mut self,
        page: &mut Page,
        stem: &str,
        g: &GridView,
        style: &MapStyle,
        overlay: &Overlay<'_>,
        caption: &str,
    ) {
        let png = format!("figures/{stem}.png");
        let rendered = render_map_png_with(&self.fig_path(&png), g, style, overlay);
        self.place(
            page,
            rendered,
            Figure {
                src: png,
                svg: None,
                alt: style.title.clone(),
                caption: caption.into(),
            },
        );
    }

    /// A rendered figure goes into the page and the file list; a failed one becomes a
    /// `report_figure_failed` warning and a "not available" note.
    fn place(&mut self, page: &mut Page, rendered: Result<(), ReportError>, fig: Figure) {
        match rendered {
            Ok(()) => {
                self.files.push(fig.src.clone());
                self.files.extend(fig.svg.clone());
                page.figure(&fig);
            }
            Err(e) => {
                page.not_available(&fig.alt, &e.to_string());
                self.notes
                    .warnings
                    .push(Warning::new("report_figure_failed", e.to_string()).in_file(fig.src));
            }
        }
    }

    /// One map per navigation method, `figures/<slug>_<kind>_<method>.png`, in METHODS order;
    /// a method without a grid gets a "`label` (method): not available" note. `draw` gives the
    /// style and caption.
    pub(crate) fn method_maps(
        &mut self,
        page: &mut Page,
        s: &SessionData,
        kind: &str,
        label: &str,
        grids: &BTreeMap<&'static str, GridView>,
        draw: impl Fn(&str, &GridView) -> (MapStyle, String),
    ) {
        for m in METHODS {
            let Some(g) = grids.get(m) else {
                page.not_available(
                    &format!("{label} ({m})"),
                    &format!("{kind}_{m}.tif missing"),
                );
                continue;
            };
            let (style, caption) = draw(m, g);
            self.map(page, &format!("{}_{kind}_{m}", s.slug), g, &style, &caption);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn builder(p: &ReportParams) -> Builder<'_> {
        Builder {
            dir: PathBuf::from("/nowhere"),
            p,
            files: Vec::new(),
            notes: Notes::new(),
        }
    }

    fn figure(svg: bool) -> Figure {
        Figure {
            src: "figures/a.png".into(),
            svg: svg.then(|| "figures/a.svg".into()),
            alt: "A map".into(),
            caption: "c".into(),
        }
    }

    #[test]
    fn a_drawn_figure_is_placed_and_its_files_recorded() {
        let p = ReportParams::default();
        let mut b = builder(&p);
        let mut page = Page::new("t");
        b.place(&mut page, Ok(()), figure(true));
        assert_eq!(b.files, ["figures/a.png", "figures/a.svg"]);
        assert!(b.notes.warnings.is_empty());
        assert!(page.finish().contains("figures/a.png"));
    }

    #[test]
    fn a_failed_figure_becomes_a_note_and_a_warning() {
        let p = ReportParams::default();
        let mut b = builder(&p);
        let mut page = Page::new("t");
        let err = ReportError::Draw {
            figure: "figures/a.png".into(),
            message: "no font".into(),
        };
        b.place(&mut page, Err(err), figure(false));
        assert!(b.files.is_empty());
        let w = &b.notes.warnings;
        assert_eq!(w.len(), 1);
        assert_eq!(w[0].code, "report_figure_failed");
        assert_eq!(w[0].file.as_deref(), Some("figures/a.png"));
        let html = page.finish();
        assert!(
            html.contains("not available") && html.contains("no font"),
            "{html}"
        );
    }

    #[test]
    fn method_colours_differ() {
        let c: Vec<_> = METHODS.iter().map(|m| method_colour(m)).collect();
        for (i, a) in c.iter().enumerate() {
            assert!(c[i + 1..].iter().all(|b| b != a), "{c:?}");
        }
    }

    #[test]
    fn site_maps_read_in_metres_from_the_origin() {
        let s = site_map(
            800,
            (10.0, 20.0),
            "t".into(),
            Colormap::Cividis,
            (0.0, 1.0),
            "m",
            None,
        );
        assert_eq!(s.axis_origin_m, (10.0, 20.0));
        assert_eq!(
            (s.x_label.as_str(), s.y_label.as_str()),
            ("easting (m)", "northing (m)")
        );
        assert_eq!(s.width_px, 800);
    }
}
