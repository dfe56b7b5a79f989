//! The `report` stage: reads every session's ingest, navigation, slam and grid artifacts,
//! draws the figures and writes `report.html`.

use crate::ReportError;
use crate::charts::{Legend, Series, XyChart, histogram_outline, palette, render_chart};
use crate::colormap::{COLORMAP_NAMES, Colormap};
use crate::gridview::{GridView, quantile};
use crate::hillshade::Sun;
use crate::html::{Figure, Page, Table};
use crate::inputs::{Corrections, CsvTable, display_cell, fmt_num};
use crate::map::{MapStyle, Overlay, render_map_png_with};
use seachange_core::change_pairs::SERIES_SCOPE;
use seachange_core::config::{ConfigDoc, ConfigError, SiteConfig};
use seachange_core::methods::epoch_grid_scope;
use seachange_core::methods::{AIDED, DR, MERGED, NAV_METHODS, SITE_METHOD_SEPARATOR, SLAM};
use seachange_core::navtable::NavTable;
use seachange_core::params::{Allowed, check_typed};
use seachange_core::stage::{
    Instance, Manifest, NodeId, ParamDoc, Stage, StageContext, StageError, Warning, default_typed,
    resolve_typed,
};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Navigation methods, in display order (the one list of `seachange_core::methods`).
pub const METHODS: [&str; 4] = [DR.name, AIDED.name, SLAM.name, MERGED.name];
const UPSTREAM: [&str; 4] = ["ingest", "navigation", "slam", "grid"];
const CORRECTION_FILES: [&str; 2] = ["corrections.csv", "depth_corrections.csv"];
/// Columns of links.csv shown (when present); the rest stay in the CSV.
const LINK_COLUMNS: [&str; 16] = [
    "a",
    "b",
    "accepted",
    "reason",
    "round",
    "x_m",
    "y_m",
    "z_m",
    "yaw_deg",
    "sigma_x_m",
    "sigma_y_m",
    "sigma_z_m",
    "sigma_yaw_deg",
    "residual_rms_m",
    "overlap_fraction",
    "solver_weight",
];
/// Columns of submaps.csv shown (when present).
const SUBMAP_COLUMNS: [&str; 7] = [
    "id",
    "first_ping_time",
    "last_ping_time",
    "pings",
    "soundings",
    "end_reason",
    "registrable",
];

/// `[report]` parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReportParams {
    /// Figure width, px (figures are laid out for printing at 16 cm width).
    pub figure_width_px: u32,
    /// Colour map of the bathymetry.
    pub bathymetry_colormap: String,
    /// Colour map of the consistency maps.
    pub consistency_colormap: String,
    /// Hillshade sun azimuth, degrees clockwise from north.
    pub hillshade_azimuth_deg: f64,
    /// Hillshade sun elevation, degrees.
    pub hillshade_altitude_deg: f64,
    /// Hillshade vertical exaggeration.
    pub hillshade_z_factor: f64,
    /// Bins of the consistency histograms.
    pub histogram_bins: usize,
    /// Longest submap / link / warning table shown (the rest is counted).
    pub max_table_rows: usize,
    /// Also write SVG versions of line figures.
    pub svg: bool,
}

impl Default for ReportParams {
    fn default() -> Self {
        ReportParams {
            figure_width_px: 1600,
            bathymetry_colormap: "viridis".into(),
            consistency_colormap: "cividis".into(),
            hillshade_azimuth_deg: 315.0,
            hillshade_altitude_deg: 45.0,
            hillshade_z_factor: 3.0,
            histogram_bins: 60,
            max_table_rows: 200,
            svg: true,
        }
    }
}

impl ReportParams {
    /// Check every value against its declared range (`DOCS`).
    pub fn check(&self) -> Result<(), ReportError> {
        check_typed(DOCS, self).map_err(ReportError::Params)
    }
}

const DOCS: &[ParamDoc] = &[
    ParamDoc {
        key: "figure_width_px",
        unit: "px",
        help: "Figure width; text is sized for printing at 16 cm (≥ 10 pt).",
        allowed: Allowed::count(400, 8000),
    },
    ParamDoc {
        key: "bathymetry_colormap",
        unit: "",
        help: "Colour map of the bathymetry maps: viridis, cividis or rdbu.",
        allowed: Allowed::OneOf(&COLORMAP_NAMES),
    },
    ParamDoc {
        key: "consistency_colormap",
        unit: "",
        help: "Colour map of the consistency maps: viridis, cividis or rdbu.",
        allowed: Allowed::OneOf(&COLORMAP_NAMES),
    },
    ParamDoc {
        key: "hillshade_azimuth_deg",
        unit: "deg",
        help: "Sun azimuth of the hillshade, clockwise from north.",
        allowed: Allowed::closed(0.0, 360.0),
    },
    ParamDoc {
        key: "hillshade_altitude_deg",
        unit: "deg",
        help: "Sun elevation of the hillshade above the horizon.",
        allowed: Allowed::positive(90.0),
    },
    ParamDoc {
        key: "hillshade_z_factor",
        unit: "",
        help: "Vertical exaggeration of the hillshade.",
        allowed: Allowed::positive(1000.0),
    },
    ParamDoc {
        key: "histogram_bins",
        unit: "",
        help: "Bins of the consistency histograms.",
        allowed: Allowed::count(1, 1000),
    },
    ParamDoc {
        key: "max_table_rows",
        unit: "",
        help: "Longest submap/link/warning table shown; the rest is counted.",
        allowed: Allowed::count(1, 1_000_000),
    },
    ParamDoc {
        key: "svg",
        unit: "",
        help: "Also write SVG versions of the line figures.",
        allowed: Allowed::Bool,
    },
];

/// The report stage.
#[derive(Debug, Clone, Copy, Default)]
pub struct ReportStage;

impl Stage for ReportStage {
    fn package(&self) -> &'static str {
        env!("CARGO_PKG_NAME")
    }
    fn name(&self) -> &'static str {
        "report"
    }
    fn version(&self) -> u32 {
        11
    }
    fn about(&self) -> &'static str {
        "HTML report with maps, consistency, trajectory, factor graph and tables"
    }
    fn section(&self) -> Option<&'static str> {
        Some("report")
    }
    fn default_params(&self) -> serde_json::Value {
        default_typed::<ReportParams>()
    }
    fn param_docs(&self) -> &'static [ParamDoc] {
        DOCS
    }
    fn resolve_params(&self, doc: &ConfigDoc) -> Result<serde_json::Value, ConfigError> {
        resolve_typed::<ReportParams>(doc, "report", DOCS)
    }
    fn instances(&self, site: &SiteConfig) -> Result<Vec<Instance>, ConfigError> {
        let mut inputs = Vec::new();
        let mut optional = Vec::new();
        for s in &site.sessions {
            for st in UPSTREAM {
                inputs.push(NodeId::new(st, s.name()));
            }
            for m in NAV_METHODS.iter().filter(|m| m.site_wide) {
                optional.push(NodeId::new("grid", &m.grid_scope(s.name())));
                let node = NodeId::new(m.stage, &m.nav_scope(s.name()));
                if !optional.contains(&node) {
                    optional.push(node);
                }
            }
        }
        for s in &site.sessions {
            optional.push(NodeId::new("matchability", s.name()));
        }
        for c in &site.changes {
            optional.push(NodeId::new("change", &c.scope()));
        }
        for e in site.epochs() {
            optional.push(NodeId::new("grid", &epoch_grid_scope(&e)));
        }
        optional.push(NodeId::new("change", SERIES_SCOPE));
        Ok(vec![Instance::site(inputs).with_optional(optional)])
    }
    fn run(&self, ctx: &mut StageContext<'_>) -> Result<(), StageError> {
        let p: ReportParams = ctx.params()?;
        p.check().map_err(|e| StageError::Params(e.to_string()))?;
        let out = build_report(ctx, &p)?;
        for w in out.warnings {
            ctx.warn(w);
        }
        ctx.publish("report.html", "report.html");
        for f in &out.files {
            ctx.publish(f, f);
        }
        ctx.summary("report_figures", serde_json::json!(out.files.len()));
        Ok(())
    }
}

/// Everything read for one session.
struct SessionData {
    name: String,
    slug: String,
    epoch: String,
    nav: BTreeMap<&'static str, NavTable>,
    corrections: Option<Corrections>,
    submaps: Option<CsvTable>,
    links: Option<CsvTable>,
    bathy: BTreeMap<&'static str, GridView>,
    /// Methods whose map is the gap-filled surface (surface_<m>.tif) rather than the
    /// observed cells alone.
    filled: BTreeMap<&'static str, usize>,
    soundings: BTreeMap<&'static str, f64>,
    consistency: BTreeMap<&'static str, GridView>,
    manifests: Vec<(String, Manifest)>,
}

impl SessionData {
    /// The most refined navigation available: slam, else aided, else dr.
    fn best_nav(&self) -> Option<&NavTable> {
        METHODS.iter().rev().find_map(|m| self.nav.get(m))
    }
}

struct Output {
    warnings: Vec<Warning>,
    files: Vec<String>,
}

/// Collects the report's own warnings (also shown in the page).
struct Notes {
    warnings: Vec<Warning>,
}

impl Notes {
    fn missing(&mut self, session: &str, what: &str, why: String) {
        self.warnings.push(
            Warning::new(
                "report_input_missing",
                format!("session `{session}`: {what} not available: {why}"),
            )
            .in_file(what.to_string()),
        );
    }
}

fn slug(name: &str) -> String {
    name.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

fn load_session(
    name: &str,
    epoch: String,
    dirs: &BTreeMap<&str, &Path>,
    ctx: &StageContext<'_>,
    notes: &mut Notes,
) -> SessionData {
    let mut s = SessionData {
        name: name.to_string(),
        slug: slug(name),
        epoch,
        nav: BTreeMap::new(),
        corrections: None,
        submaps: None,
        links: None,
        bathy: BTreeMap::new(),
        filled: BTreeMap::new(),
        soundings: BTreeMap::new(),
        consistency: BTreeMap::new(),
        manifests: Vec::new(),
    };
    for st in UPSTREAM {
        match dirs.get(st) {
            Some(d) => match Manifest::read(d) {
                Ok(m) => s.manifests.push((st.to_string(), m)),
                Err(e) => notes.missing(name, &format!("{st}/manifest.json"), e.to_string()),
            },
            None => notes.missing(name, &format!("{st} artifact"), "not an input".into()),
        }
    }
    for method in NAV_METHODS {
        let (m, file) = (method.name, method.nav_file_name());
        let Ok(d) = ctx.input_of(method.stage, &method.nav_scope(name)) else {
            continue;
        };
        let file = file.as_str();
        match NavTable::read_csv(&d.join(method.nav_file_in_artifact(name))) {
            Ok(t) if !t.is_empty() => {
                s.nav.insert(m, t);
            }
            Ok(_) => notes.missing(name, file, "no rows".into()),
            Err(e) => notes.missing(name, file, e.to_string()),
        }
    }
    if let Some(d) = dirs.get("navigation") {
        // `corrections.csv` (report contract) or the navigation stage's `depth_corrections.csv`.
        match CORRECTION_FILES
            .iter()
            .map(|f| d.join(f))
            .find(|p| p.is_file())
        {
            Some(p) => match CsvTable::read(&p).and_then(|t| Corrections::from_csv(&t)) {
                Ok(c) => s.corrections = Some(c),
                Err(e) => notes.missing(name, "corrections", e.to_string()),
            },
            None => notes.missing(
                name,
                "corrections",
                format!(
                    "neither {} was written by the navigation stage",
                    CORRECTION_FILES.join(" nor ")
                ),
            ),
        }
    }
    if let Some(d) = dirs.get("slam") {
        for file in ["submaps.csv", "links.csv"] {
            match CsvTable::read(&d.join(file)) {
                Ok(t) => {
                    if file == "submaps.csv" {
                        s.submaps = Some(t);
                    } else {
                        s.links = Some(t);
                    }
                }
                Err(e) => notes.missing(name, file, e.to_string()),
            }
        }
    }
    for method in NAV_METHODS {
        let m = method.name;
        let Ok(d) = ctx.input_of("grid", &method.grid_scope(name)) else {
            continue;
        };
        {
            let file = format!("bathymetry_{m}.tif");
            let p = d.join(&file);
            match GridView::read_geotiff(&p, 1) {
                Ok(g) => {
                    // The continuous surface (small gaps filled, marked in its band 3) where
                    // the grid stage wrote one; the observed cells otherwise.
                    let surface = d.join(format!("surface_{m}.tif"));
                    let filled = GridView::read_geotiff(&surface, 3)
                        .ok()
                        .map(|f| f.values.iter().filter(|&&v| v == 1.0).count());
                    match (filled, GridView::read_geotiff(&surface, 1)) {
                        (Some(n), Ok(sg)) => {
                            s.filled.insert(m, n);
                            s.bathy.insert(m, sg);
                        }
                        _ => {
                            s.bathy.insert(m, g);
                        }
                    }
                    match GridView::read_geotiff(&p, 3) {
                        Ok(c) => {
                            let n: f64 = c
                                .values
                                .iter()
                                .filter(|v| v.is_finite())
                                .map(|&v| v as f64)
                                .sum();
                            s.soundings.insert(m, n);
                        }
                        Err(e) => {
                            notes.missing(name, &format!("{file} band 3 (count)"), e.to_string())
                        }
                    }
                }
                Err(e) => notes.missing(name, &file, e.to_string()),
            }
            let file = format!("consistency_{m}.tif");
            match GridView::read_geotiff(&d.join(&file), 1) {
                Ok(g) => {
                    s.consistency.insert(m, g);
                }
                Err(e) => notes.missing(name, &file, e.to_string()),
            }
        }
    }
    s
}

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

fn method_colour(m: &str) -> [u8; 3] {
    match m {
        "dr" => palette::ORANGE,
        "aided" => palette::BLUE,
        "merged" => palette::PURPLE,
        _ => palette::GREEN,
    }
}

fn track_length_m(t: &NavTable) -> f64 {
    t.north_m
        .windows(2)
        .zip(t.east_m.windows(2))
        .map(|(n, e)| match (n, e) {
            ([n0, n1], [e0, e1]) => ((n1 - n0).powi(2) + (e1 - e0).powi(2)).sqrt(),
            _ => 0.0,
        })
        .filter(|d| d.is_finite())
        .sum()
}

fn interp(t: &[f64], v: &[f64], x: f64) -> Option<f64> {
    seachange_core::series::interp_clamped(t, v, x)
}

/// Builds the figures and the page.
pub(crate) struct Builder<'p> {
    pub(crate) dir: PathBuf,
    pub(crate) p: &'p ReportParams,
    files: Vec<String>,
    notes: Notes,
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

    fn map(&mut self, page: &mut Page, stem: &str, g: &GridView, style: &MapStyle, caption: &str) {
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
    fn method_maps(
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

    fn session(&mut self, page: &mut Page, s: &SessionData) -> Result<(), ReportError> {
        page.section(
            &format!("session-{}", s.slug),
            &format!("Session {}", s.name),
        );
        // Common map origin: SW corner over all grids.
        let all: Vec<&GridView> = s.bathy.values().chain(s.consistency.values()).collect();
        let e0 = all.iter().map(|g| g.west_m).fold(f64::INFINITY, f64::min);
        let n0 = all
            .iter()
            .map(|g| g.south_m())
            .fold(f64::INFINITY, f64::min);
        let origin = (e0.floor(), n0.floor());
        let origin_note = format!(
            "Axes: easting and northing in metres from E {:.0} m, N {:.0} m of the site CRS; north up.",
            origin.0, origin.1
        );

        page.subsection("Bathymetry");
        if s.bathy.is_empty() {
            page.not_available(
                "Bathymetry maps",
                "no bathymetry_<method>.tif from the grid stage",
            );
        } else {
            let mut union: Vec<f64> = s.bathy.values().flat_map(|g| g.sorted_finite()).collect();
            union.sort_by(f64::total_cmp);
            let (lo, hi) = (quantile(&union, 0.02), quantile(&union, 0.98));
            let cm = Colormap::from_name(&self.p.bathymetry_colormap)?;
            let sun = Sun {
                azimuth_deg: self.p.hillshade_azimuth_deg,
                altitude_deg: self.p.hillshade_altitude_deg,
                z_factor: self.p.hillshade_z_factor,
            };
            let w = self.p.figure_width_px;
            self.method_maps(page, s, "bathymetry", "Bathymetry", &s.bathy, |m, g| {
                let style = site_map(
                    w,
                    origin,
                    format!("{} — bathymetry, {m} navigation", s.name),
                    cm,
                    (lo, hi),
                    "elevation (m, positive up)",
                    Some(sun),
                );
                let fill_note = match s.filled.get(m) {
                    Some(n) => format!(" Continuous surface: {n} cells in small gaps between soundings filled by natural-neighbour interpolation (surface_{m}.tif, band 3 marks them); wider gaps, shadows and swath edges stay empty."),
                    None => String::new(),
                };
                let caption = format!(
                    "Hillshaded bathymetry gridded with {m} navigation ({} × {} cells of {} m).{fill_note} Common colour scale for all methods: {} to {} m (2–98 % of cells); sun from {}° at {}°, vertical exaggeration {}. Grey: no data. {origin_note}",
                    g.cols,
                    g.rows,
                    fmt_num(g.cell_m),
                    fmt_num(lo),
                    fmt_num(hi),
                    fmt_num(sun.azimuth_deg),
                    fmt_num(sun.altitude_deg),
                    fmt_num(sun.z_factor)
                );
                (style, caption)
            });
        }

        page.subsection("Self-consistency");
        if s.consistency.is_empty() {
            page.not_available(
                "Consistency maps",
                "no consistency_<method>.tif from the grid stage",
            );
        } else {
            let sorted: BTreeMap<&str, Vec<f64>> = s
                .consistency
                .iter()
                .map(|(m, g)| (*m, g.sorted_finite()))
                .collect();
            let mut union: Vec<f64> = sorted.values().flatten().copied().collect();
            union.sort_by(f64::total_cmp);
            let hi = quantile(&union, 0.98).max(1e-6);
            let cm = Colormap::from_name(&self.p.consistency_colormap)?;
            let w = self.p.figure_width_px;
            self.method_maps(page, s, "consistency", "Consistency", &s.consistency, |m, _| {
                let style = site_map(
                    w,
                    origin,
                    format!("{} — consistency, {m} navigation", s.name),
                    cm,
                    (0.0, hi),
                    "consistency (m)",
                    None,
                );
                let caption = format!(
                    "Self-consistency (worst-case disagreement between overlapping submaps) with {m} navigation. Shared scale 0 to {} m (98 % of cells of all methods). Grey: no overlap / no data. {origin_note}",
                    fmt_num(hi)
                );
                (style, caption)
            });
            let hmax = quantile(&union, 0.99).max(1e-6);
            let series = METHODS
                .iter()
                .filter_map(|m| {
                    let v = sorted.get(m)?;
                    Some(Series::line(
                        Some(m),
                        method_colour(m),
                        histogram_outline(v, 0.0, hmax, self.p.histogram_bins),
                    ))
                })
                .collect();
            let chart = XyChart {
                title: format!("{} — consistency histograms", s.name),
                x_label: "consistency (m)".into(),
                y_label: "fraction of cells".into(),
                log_y: false,
                equal_aspect: false,
                aspect: 0.5,
                series,
                legend: Legend::UpperRight,
            };
            self.chart(
                page,
                &format!("{}_consistency_hist", s.slug),
                &chart,
                "Consistency histograms",
                &format!("Distribution of cell consistency per navigation method, {} bins on [0, {}] m (99 % of all cells).", self.p.histogram_bins, fmt_num(hmax)),
            );
        }

        page.subsection("Trajectory, submaps and factor graph");
        self.trajectory(page, s);
        page.subsection("Navigation uncertainty");
        self.sigma(page, s);
        page.subsection("Corrections applied");
        self.corrections(page, s);
        page.subsection("Submaps and links");
        crate::dropouts::dropout_table(page, &s.manifests);
        self.csv_tables(page, s);
        Ok(())
    }

    fn t0(s: &SessionData) -> f64 {
        s.nav
            .values()
            .filter_map(|t| t.time_s.first().copied())
            .fold(f64::INFINITY, f64::min)
    }

    fn trajectory(&mut self, page: &mut Page, s: &SessionData) {
        if s.nav.is_empty() {
            page.not_available("Trajectory", "no navigation tables");
            return;
        }
        let mut series = Vec::new();
        for m in METHODS {
            if let Some(t) = s.nav.get(m) {
                let pts = t
                    .east_m
                    .iter()
                    .zip(&t.north_m)
                    .map(|(&e, &n)| (e, n))
                    .collect();
                series.push(Series::line(Some(m), method_colour(m), pts));
            }
        }
        let track = s.best_nav();
        // Submap boxes: the extent of the track within each submap's ping span.
        let mut nodes: Vec<(String, (f64, f64))> = Vec::new();
        if let (Some(sm), Some(track)) = (&s.submaps, track) {
            let (ci, cf, cl) = (
                sm.col_like(&["id", "submap"], &[]),
                sm.col_like(&["first_ping_time", "first_time"], &["first"]),
                sm.col_like(&["last_ping_time", "last_time"], &["last"]),
            );
            let cn = sm.col_like(
                &["origin_north_after_m", "north_after_m"],
                &["north", "after"],
            );
            let ce = sm.col_like(&["origin_east_after_m", "east_after_m"], &["east", "after"]);
            let mut first_box = true;
            for r in 0..sm.rows.len() {
                let (Some(a), Some(b)) =
                    (cf.and_then(|c| sm.f64(r, c)), cl.and_then(|c| sm.f64(r, c)))
                else {
                    continue;
                };
                let (mut n0, mut n1, mut e0, mut e1) = (
                    f64::INFINITY,
                    f64::NEG_INFINITY,
                    f64::INFINITY,
                    f64::NEG_INFINITY,
                );
                for i in 0..track.len() {
                    let t = track.time_s.get(i).copied().unwrap_or(f64::NAN);
                    if t >= a && t <= b {
                        let (n, e) = (
                            track.north_m.get(i).copied().unwrap_or(f64::NAN),
                            track.east_m.get(i).copied().unwrap_or(f64::NAN),
                        );
                        n0 = n0.min(n);
                        n1 = n1.max(n);
                        e0 = e0.min(e);
                        e1 = e1.max(e);
                    }
                }
                if n1 >= n0 && e1 >= e0 {
                    series.push(Series {
                        label: first_box.then(|| "submap track extent".to_string()),
                        width: 1.5,
                        dashed: true,
                        ..Series::line(
                            None,
                            palette::GREY,
                            vec![(e0, n0), (e1, n0), (e1, n1), (e0, n1), (e0, n0)],
                        )
                    });
                    first_box = false;
                }
                let id = ci.and_then(|c| sm.text(r, c)).unwrap_or("").to_string();
                let pos = match (cn.and_then(|c| sm.f64(r, c)), ce.and_then(|c| sm.f64(r, c))) {
                    (Some(n), Some(e)) => Some((e, n)),
                    _ => match (
                        interp(&track.time_s, &track.east_m, a),
                        interp(&track.time_s, &track.north_m, a),
                    ) {
                        (Some(e), Some(n)) => Some((e, n)),
                        _ => None,
                    },
                };
                if let Some(p) = pos {
                    nodes.push((id, p));
                }
            }
        }
        let chart = XyChart::plan_view(format!("{} — trajectory (site frame)", s.name), series);
        self.chart(
            page,
            &format!("{}_trajectory", s.slug),
            &chart,
            "Trajectory",
            "Vehicle track in the site NED frame (east right, north up) under each navigation method; dashed grey boxes: extent of the track during each submap.",
        );
        // Factor graph
        if nodes.is_empty() {
            page.not_available(
                "Factor graph",
                "no submaps.csv with ping times from the slam stage",
            );
            return;
        }
        let pos: BTreeMap<&str, (f64, f64)> =
            nodes.iter().map(|(id, p)| (id.as_str(), *p)).collect();
        let mut series = Vec::new();
        if let Some(t) = track {
            series.push(Series {
                width: 1.5,
                ..Series::line(
                    Some("track"),
                    [200, 200, 200],
                    t.east_m
                        .iter()
                        .zip(&t.north_m)
                        .map(|(&e, &n)| (e, n))
                        .collect(),
                )
            });
        }
        let mut first = true;
        for w in nodes.windows(2) {
            if let [(_, a), (_, b)] = w {
                series.push(Series::line(
                    first.then_some("odometry (DR) link"),
                    palette::BLACK,
                    vec![*a, *b],
                ));
                first = false;
            }
        }
        let (mut n_acc, mut n_rej) = (0usize, 0usize);
        if let Some(l) = &s.links {
            let (ca, cb, cacc) = (l.col("a"), l.col("b"), l.col("accepted"));
            for r in 0..l.rows.len() {
                let (Some(a), Some(b)) =
                    (ca.and_then(|c| l.text(r, c)), cb.and_then(|c| l.text(r, c)))
                else {
                    continue;
                };
                let (Some(&pa), Some(&pb)) = (pos.get(a), pos.get(b)) else {
                    continue;
                };
                let acc = cacc.and_then(|c| l.bool(r, c)).unwrap_or(false);
                let (label, colour, dashed) = if acc {
                    n_acc += 1;
                    (
                        (n_acc == 1).then_some("accepted registration"),
                        palette::BLUE,
                        false,
                    )
                } else {
                    n_rej += 1;
                    (
                        (n_rej == 1).then_some("rejected registration"),
                        palette::VERMILLION,
                        true,
                    )
                };
                series.push(Series {
                    dashed,
                    width: 2.5,
                    ..Series::line(label, colour, vec![pa, pb])
                });
            }
        }
        series.push(Series {
            dots: true,
            width: 4.0,
            ..Series::line(
                Some("submap origin"),
                palette::BLACK,
                nodes.iter().map(|(_, p)| *p).collect(),
            )
        });
        let chart = XyChart::plan_view(format!("{} — SLAM factor graph", s.name), series);
        self.chart(
            page,
            &format!("{}_factor_graph", s.slug),
            &chart,
            "Factor graph",
            &format!("Submap origins (dots) after the SLAM solve, odometry links between consecutive submaps (black), {n_acc} accepted (blue) and {n_rej} rejected (dashed vermillion) registration links."),
        );
    }

    fn sigma(&mut self, page: &mut Page, s: &SessionData) {
        if s.nav.is_empty() {
            page.not_available("Navigation 1-σ", "no navigation tables");
            return;
        }
        let t0 = Self::t0(s);
        let mut series = Vec::new();
        for m in METHODS {
            let Some(t) = s.nav.get(m) else { continue };
            let h = t
                .time_s
                .iter()
                .zip(t.sigma_north_m.iter().zip(&t.sigma_east_m))
                .map(|(&ti, (&n, &e))| (ti - t0, (n * n + e * e).sqrt()))
                .collect();
            let v = t
                .time_s
                .iter()
                .zip(&t.sigma_down_m)
                .map(|(&ti, &d)| (ti - t0, d))
                .collect();
            series.push(Series::line(
                Some(&format!("{m} horizontal")),
                method_colour(m),
                h,
            ));
            series.push(Series {
                dashed: true,
                ..Series::line(Some(&format!("{m} vertical")), method_colour(m), v)
            });
        }
        let chart = XyChart {
            title: format!("{} — navigation 1-σ along the track", s.name),
            x_label: "time since first ping (s)".into(),
            y_label: "1-σ (m)".into(),
            log_y: true,
            equal_aspect: false,
            aspect: 0.5,
            series,
            legend: Legend::UpperLeft,
        };
        self.chart(page, &format!("{}_sigma", s.slug), &chart, "Navigation 1-σ",
            "Horizontal 1-σ sqrt(σN² + σE²) (solid) and vertical σD (dashed) per method, logarithmic axis.");
    }

    fn corrections(&mut self, page: &mut Page, s: &SessionData) {
        let Some(c) = &s.corrections else {
            page.not_available(
                "Corrections (tide, barometric, density)",
                "no corrections.csv / depth_corrections.csv from the navigation stage",
            );
            return;
        };
        let t0 = if Self::t0(s).is_finite() {
            Self::t0(s)
        } else {
            c.time_s.first().copied().unwrap_or(0.0)
        };
        let colours = [
            palette::BLUE,
            palette::ORANGE,
            palette::PURPLE,
            palette::SKY,
        ];
        let series = c
            .columns
            .iter()
            .zip(colours)
            .map(|((n, v), col)| {
                Series::line(
                    Some(n),
                    col,
                    c.time_s.iter().zip(v).map(|(&t, &y)| (t - t0, y)).collect(),
                )
            })
            .collect();
        let chart = XyChart {
            title: format!("{} — vertical corrections applied", s.name),
            x_label: "time since first ping (s)".into(),
            y_label: "correction (m)".into(),
            log_y: false,
            equal_aspect: false,
            aspect: 0.45,
            series,
            legend: Legend::UpperRight,
        };
        self.chart(
            page,
            &format!("{}_corrections", s.slug),
            &chart,
            "Corrections",
            "Tide, barometric and water-density corrections to depth over time (m).",
        );
    }

    fn csv_tables(&mut self, page: &mut Page, s: &SessionData) {
        for (what, t) in [("Submaps", &s.submaps), ("Registration links", &s.links)] {
            let Some(t) = t else {
                page.not_available(what, "missing from the slam stage");
                continue;
            };
            let t0 = Self::t0(s);
            let tab_rows = self.p.max_table_rows;
            let mut tab = if what == "Submaps" {
                submap_table(t, t0, tab_rows)
            } else {
                column_table(t, &LINK_COLUMNS, tab_rows)
            };
            tab.caption = format!("{what} of {} ({})", s.name, t.rows.len());
            if t.rows.len() > self.p.max_table_rows {
                tab.note = Some(format!(
                    "First {} of {} rows; the full table is the slam artifact's CSV.",
                    self.p.max_table_rows,
                    t.rows.len()
                ));
            }
            if what == "Registration links" {
                // Summary by outcome and reason.
                let (cacc, creason) = (t.col("accepted"), t.col("reason"));
                let mut by: BTreeMap<(String, String), usize> = BTreeMap::new();
                for r in 0..t.rows.len() {
                    let acc = match cacc.and_then(|c| t.bool(r, c)) {
                        Some(true) => "accepted",
                        Some(false) => "rejected",
                        None => "?",
                    };
                    let reason = creason.and_then(|c| t.text(r, c)).unwrap_or("").to_string();
                    *by.entry((acc.to_string(), reason)).or_default() += 1;
                }
                let mut sum = Table::new(
                    &format!("Links of {} by outcome", s.name),
                    &["outcome", "reason", "links"],
                );
                for ((a, r), n) in by {
                    sum.row(vec![a, r, n.to_string()]);
                }
                page.table(&sum);
            }
            page.table(&tab);
        }
    }
}

/// The `wanted` columns present in `t` (all columns when none is), first `max_rows` rows.
fn column_table(t: &CsvTable, wanted: &[&str], max_rows: usize) -> Table {
    let mut cols: Vec<usize> = wanted.iter().filter_map(|w| t.col(w)).collect();
    if cols.is_empty() {
        cols = (0..t.headers.len()).collect();
    }
    let headers: Vec<&str> = cols
        .iter()
        .filter_map(|&c| t.headers.get(c).map(String::as_str))
        .collect();
    let mut tab = Table::new("", &headers);
    for r in 0..t.rows.len().min(max_rows) {
        tab.row(
            cols.iter()
                .map(|&c| t.text(r, c).map(display_cell).unwrap_or_default())
                .collect(),
        );
    }
    let hidden = t.headers.len().saturating_sub(cols.len());
    if hidden > 0 {
        tab.note = Some(format!(
            "{hidden} further column(s) are in {}.",
            t.path
                .file_name()
                .map(|f| f.to_string_lossy().to_string())
                .unwrap_or_default()
        ));
    }
    tab
}

/// Submaps: times relative to the first ping, and the origin shift of the SLAM solve.
fn submap_table(t: &CsvTable, t0: f64, max_rows: usize) -> Table {
    let mut cols: Vec<usize> = SUBMAP_COLUMNS.iter().filter_map(|w| t.col(w)).collect();
    if cols.is_empty() {
        return column_table(t, &[], max_rows);
    }
    cols.sort_unstable();
    let shift: Vec<(&str, Option<usize>, Option<usize>)> = ["north", "east", "down"]
        .iter()
        .map(|a| {
            (
                *a,
                t.col_like(&[], &[a, "before"]),
                t.col_like(&[], &[a, "after"]),
            )
        })
        .filter(|(_, b, a)| b.is_some() && a.is_some())
        .collect();
    let relative = t0.is_finite();
    let mut headers: Vec<String> = cols
        .iter()
        .filter_map(|&c| t.headers.get(c))
        .map(|h| {
            if relative && h.ends_with("_ping_time") {
                format!("{} (s from first ping)", h.trim_end_matches("_ping_time"))
            } else {
                h.clone()
            }
        })
        .collect();
    for (a, _, _) in &shift {
        headers.push(format!("Δ{a} after − before (m)"));
    }
    let hrefs: Vec<&str> = headers.iter().map(String::as_str).collect();
    let mut tab = Table::new("", &hrefs);
    for r in 0..t.rows.len().min(max_rows) {
        let mut row: Vec<String> = cols
            .iter()
            .map(|&c| {
                let is_time = t.headers.get(c).is_some_and(|h| h.ends_with("_ping_time"));
                match (is_time && relative, t.f64(r, c)) {
                    (true, Some(v)) => fmt_num(v - t0),
                    _ => t.text(r, c).map(display_cell).unwrap_or_default(),
                }
            })
            .collect();
        for (_, b, a) in &shift {
            let d = match (b.and_then(|c| t.f64(r, c)), a.and_then(|c| t.f64(r, c))) {
                (Some(b), Some(a)) => fmt_num(a - b),
                _ => String::new(),
            };
            row.push(d);
        }
        tab.row(row);
    }
    tab
}

fn consistency_stats(v: &[f64]) -> [f64; 4] {
    let rms = if v.is_empty() {
        f64::NAN
    } else {
        (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
    };
    [
        quantile(v, 0.5),
        rms,
        quantile(v, 0.95),
        v.last().copied().unwrap_or(f64::NAN),
    ]
}

fn build_report(ctx: &StageContext<'_>, p: &ReportParams) -> Result<Output, StageError> {
    let dir = ctx.artifact_dir.to_path_buf();
    let figs = dir.join("figures");
    std::fs::create_dir_all(&figs).map_err(|source| {
        StageError::failed(ReportError::Io {
            path: figs.clone(),
            source,
        })
    })?;
    let mut notes = Notes {
        warnings: Vec::new(),
    };
    // Sessions: every scope any upstream provides, config order for epochs.
    // Sessions in config order, then any other scopes the inputs carry (sorted).
    let mut found: BTreeSet<&str> = BTreeSet::new();
    for st in UPSTREAM {
        for (sc, _) in ctx.inputs_of(st) {
            found.insert(sc);
        }
    }
    let mut scopes: Vec<&str> = ctx
        .site
        .sessions
        .iter()
        .map(|s| s.name())
        .filter(|n| found.contains(n))
        .collect();
    for sc in &found {
        if !scopes.contains(sc) && !sc.contains(SITE_METHOD_SEPARATOR) {
            scopes.push(sc);
        }
    }
    let mut used = BTreeSet::new();
    let mut sessions = Vec::new();
    for sc in scopes {
        let dirs: BTreeMap<&str, &Path> = UPSTREAM
            .iter()
            .filter_map(|st| {
                ctx.inputs_of(st)
                    .into_iter()
                    .find(|(s, _)| *s == sc)
                    .map(|(_, d)| (*st, d))
            })
            .collect();
        let epoch = ctx
            .site
            .session(sc)
            .map(|s| s.epoch.clone())
            .unwrap_or_default();
        let mut sd = load_session(sc, epoch, &dirs, ctx, &mut notes);
        let mut sl = sd.slug.clone();
        let mut k = 2;
        while !used.insert(sl.clone()) {
            sl = format!("{}_{k}", sd.slug);
            k += 1;
        }
        sd.slug = sl;
        sessions.push(sd);
    }
    let mut page = Page::new(&format!("seachange report — {}", ctx.site.site.name));
    let mut b = Builder {
        dir: dir.clone(),
        p,
        files: Vec::new(),
        notes,
    };

    // Overview tables.
    page.section("overview", "Overview");
    page.paragraph(&format!(
        "Site {} (origin {:.6}°, {:.6}°; CRS {}), {} session(s). Methods: dr = dead reckoning, aided = navigation filter with absolute aiding, slam = bathymetric SLAM, merged = all sessions in one frame (merge anchors).",
        ctx.site.site.name, ctx.site.site.origin_lat_deg, ctx.site.site.origin_lon_deg, ctx.site.site.crs, sessions.len()
    ));
    let mut t = Table::new(
        "Sessions",
        &[
            "session",
            "epoch",
            "pings",
            "duration (s)",
            "track length (m)",
            "submaps",
            "links accepted",
            "links rejected",
            "ingest warnings",
        ],
    );
    for s in &sessions {
        let (pings, dur, len) = match s.best_nav() {
            Some(n) => (
                n.len().to_string(),
                fmt_num(
                    n.time_s.last().copied().unwrap_or(f64::NAN)
                        - n.time_s.first().copied().unwrap_or(f64::NAN),
                ),
                fmt_num(track_length_m(n)),
            ),
            None => ("–".into(), "–".into(), "–".into()),
        };
        let (acc, rej) = match &s.links {
            Some(l) => {
                let c = l.col("accepted");
                let acc = (0..l.rows.len())
                    .filter(|&r| c.and_then(|c| l.bool(r, c)) == Some(true))
                    .count();
                (acc.to_string(), (l.rows.len() - acc).to_string())
            }
            None => ("–".into(), "–".into()),
        };
        let iw = s
            .manifests
            .iter()
            .find(|(st, _)| st == "ingest")
            .map(|(_, m)| m.record.warnings.len().to_string())
            .unwrap_or_else(|| "–".into());
        t.row(vec![
            s.name.clone(),
            s.epoch.clone(),
            pings,
            dur,
            len,
            s.submaps
                .as_ref()
                .map(|x| x.rows.len().to_string())
                .unwrap_or_else(|| "–".into()),
            acc,
            rej,
            iw,
        ]);
    }
    page.table(&t);
    let mut t = Table::new(
        "Soundings and grids",
        &[
            "session",
            "method",
            "soundings",
            "cells with data",
            "cell (m)",
            "grid (cols × rows)",
            "covered area (m²)",
            "elevation p2 (m)",
            "median (m)",
            "p98 (m)",
        ],
    );
    for s in &sessions {
        for (m, g) in &s.bathy {
            let v = g.sorted_finite();
            t.row(vec![
                s.name.clone(),
                m.to_string(),
                s.soundings
                    .get(m)
                    .map(|&n| fmt_num(n))
                    .unwrap_or_else(|| "–".into()),
                v.len().to_string(),
                fmt_num(g.cell_m),
                format!("{} × {}", g.cols, g.rows),
                fmt_num(v.len() as f64 * g.cell_m * g.cell_m),
                format!("{:.3}", quantile(&v, 0.02)),
                format!("{:.3}", quantile(&v, 0.5)),
                format!("{:.3}", quantile(&v, 0.98)),
            ]);
        }
    }
    page.table_or_not_available(&t, "Soundings and grids", "no bathymetry grids");
    let mut t = Table::new(
        "Consistency statistics (m)",
        &["session", "method", "cells", "median", "rms", "p95", "max"],
    );
    for s in &sessions {
        for (m, g) in &s.consistency {
            let v = g.sorted_finite();
            let [med, rms, p95, max] = consistency_stats(&v);
            t.row(vec![
                s.name.clone(),
                m.to_string(),
                v.len().to_string(),
                fmt_num(med),
                fmt_num(rms),
                fmt_num(p95),
                fmt_num(max),
            ]);
        }
    }
    page.table_or_not_available(&t, "Consistency statistics", "no consistency grids");

    crate::merge_section::merge_section(ctx, &mut page, &mut b);
    crate::changes::changes_section(ctx, &mut page, &mut b);
    crate::epochs::epochs_section(ctx, &mut page, &mut b);
    truth_section(ctx, &mut page, &sessions);
    crate::matchability::matchability_section(ctx, &mut page, &mut b);

    let n_sessions = sessions.len() as u64;
    for (i, s) in sessions.iter().enumerate() {
        ctx.progress(i as u64, n_sessions);
        b.session(&mut page, s).map_err(StageError::failed)?;
    }
    ctx.progress(n_sessions, n_sessions);

    // Data quality.
    page.section("warnings", "Data-quality warnings");
    let mut t = Table::new(
        "Warnings recorded by upstream stages (ingest first)",
        &[
            "session",
            "stage",
            "code",
            "message",
            "file",
            "count",
            "first lines",
        ],
    );
    let mut total = 0usize;
    for s in &sessions {
        for (st, m) in &s.manifests {
            for w in &m.record.warnings {
                total += 1;
                if t.rows.len() < p.max_table_rows {
                    let lines: Vec<String> = w.first_lines.iter().map(u64::to_string).collect();
                    t.row(vec![
                        s.name.clone(),
                        st.clone(),
                        w.code.clone(),
                        w.message.clone(),
                        w.file.clone().unwrap_or_default(),
                        w.count.to_string(),
                        lines.join(", "),
                    ]);
                }
            }
        }
    }
    if total > t.rows.len() {
        t.note = Some(format!(
            "First {} of {total} warnings; all are in the artifacts' manifest.json.",
            t.rows.len()
        ));
    }
    if total == 0 {
        page.paragraph("No warnings were recorded by the upstream stages.");
    } else {
        page.table(&t);
    }
    if !b.notes.warnings.is_empty() {
        let mut t = Table::new(
            "Report warnings (missing or unreadable inputs)",
            &["code", "message"],
        );
        // Show upstream folders by node name, not by absolute path (the page is relocatable).
        let mut subs: Vec<(String, String)> = ctx
            .inputs
            .iter()
            .map(|(n, d)| (d.display().to_string(), n.to_string()))
            .collect();
        subs.push((format!("{}/", dir.display()), String::new()));
        subs.push((dir.display().to_string(), "report".into()));
        for w in &b.notes.warnings {
            let mut m = w.message.clone();
            for (from, to) in &subs {
                m = m.replace(from.as_str(), to.as_str());
            }
            t.row(vec![w.code.clone(), m]);
        }
        page.warning(&format!("{} report input(s) were missing or unreadable; the affected figures say \"not available\".", b.notes.warnings.len()));
        page.table(&t);
    }

    // Provenance.
    page.section("provenance", "Provenance");
    let mut t = Table::new(
        "Upstream artifacts",
        &["session", "stage", "version", "cache key"],
    );
    for s in &sessions {
        for (st, m) in &s.manifests {
            let key: String = m.key.chars().take(12).collect();
            t.row(vec![s.name.clone(), st.clone(), m.version.to_string(), key]);
        }
    }
    page.table(&t);
    page.paragraph("Per-stage wall time, CPU time and peak memory of the run are in provenance.json (`stages[].wall_s`, `cpu_s`, `peak_rss_bytes`; the latter two only for stages that ran alone). They are left out of this page so that the same config and inputs give the same bytes.");
    page.paragraph(&format!("Report stage version {}; parameters: figure width {} px, bathymetry colour map {}, consistency colour map {}.", ReportStage.version(), p.figure_width_px, p.bathymetry_colormap, p.consistency_colormap));

    let html = page.finish();
    let path = dir.join("report.html");
    std::fs::write(&path, html)
        .map_err(|source| StageError::failed(ReportError::Io { path, source }))?;
    let mut files = b.files;
    files.sort();
    files.dedup();
    Ok(Output {
        warnings: b.notes.warnings,
        files,
    })
}

/// "Accuracy against simulated truth": navigation metrics of every method for the sessions
/// whose bundle carries `truth/` (docs/evaluation.md). Sessions without truth are listed as such.
fn truth_section(ctx: &StageContext<'_>, page: &mut Page, sessions: &[SessionData]) {
    let ingest = ctx.inputs_of("ingest");
    let mut t = Table::new(
        "Navigation error against simulated truth (offset = best constant horizontal offset removed; depth around its constant bias)",
        &[
            "session",
            "method",
            "horizontal RMS (m)",
            "horizontal RMS, offset removed (m)",
            "depth RMS (m)",
            "heading RMS (°)",
            "mean horizontal NEES",
        ],
    );
    let mut without = Vec::new();
    for s in sessions {
        let truth = ingest
            .iter()
            .find(|(scope, _)| *scope == s.name)
            .and_then(|(_, dir)| seachange_survey::artifact::ingested_bundle_dir(dir).ok())
            .map(|b| b.join("truth"))
            .filter(|d| d.is_dir())
            .and_then(|d| seachange_sim::Truth::read(&d).ok());
        let Some(truth) = truth else {
            without.push(s.name.clone());
            continue;
        };
        for (method, table) in &s.nav {
            if let Ok(m) = seachange_sim::evaluate::nav_metrics(&truth, table) {
                t.row(vec![
                    s.name.clone(),
                    method.to_string(),
                    format!("{:.3}", m.horizontal_rms_m),
                    format!("{:.3}", m.horizontal_rms_offset_removed_m),
                    format!("{:.4}", m.depth_rms_bias_removed_m),
                    format!("{:.3}", m.heading_rms_deg),
                    format!("{:.2}", m.horizontal_nees_mean),
                ]);
            }
        }
    }
    if t.rows.is_empty() {
        return;
    }
    page.section("truth", "Accuracy against simulated truth");
    page.table(&t);
    if !without.is_empty() {
        page.paragraph(&format!("No truth for: {}.", without.join(", ")));
    }
}
