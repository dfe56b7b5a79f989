//! One session's part of the page: its bathymetry maps under every navigation method on a
//! common colour scale, the self-consistency maps and histograms, then the trajectory, 1-σ,
//! corrections and slam table subsections (each in its own file).

use crate::ReportError;
use crate::charts::{Legend, Series, XyChart, histogram_outline};
use crate::colormap::Colormap;
use crate::figures::{Builder, method_colour, site_map};
use crate::gridview::{GridView, quantile};
use crate::hillshade::Sun;
use crate::html::Page;
use crate::inputs::fmt_num;
use crate::session_data::{METHODS, SessionData};
use std::collections::BTreeMap;

impl Builder<'_> {
    /// The section of session `s`.
    pub(crate) fn session(&mut self, page: &mut Page, s: &SessionData) -> Result<(), ReportError> {
        page.section(
            &format!("session-{}", s.slug),
            &format!("Session {}", s.name),
        );
        let origin = map_origin(s);
        let origin_note = origin_note(origin);

        page.subsection("Bathymetry");
        self.bathymetry_maps(page, s, origin, &origin_note)?;
        page.subsection("Self-consistency");
        self.consistency_maps(page, s, origin, &origin_note)?;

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

    /// One hillshaded bathymetry map per method, all on the 2–98 % range of their union.
    fn bathymetry_maps(
        &mut self,
        page: &mut Page,
        s: &SessionData,
        origin: (f64, f64),
        origin_note: &str,
    ) -> Result<(), ReportError> {
        if s.bathy.is_empty() {
            page.not_available(
                "Bathymetry maps",
                "no bathymetry_<method>.tif from the grid stage",
            );
            return Ok(());
        }
        let (lo, hi) = elevation_range(&s.bathy);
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
            let caption =
                bathymetry_caption(m, g, s.filled.get(m).copied(), (lo, hi), &sun, origin_note);
            (style, caption)
        });
        Ok(())
    }

    /// One consistency map per method on a shared [0, p98] scale, then the histograms.
    fn consistency_maps(
        &mut self,
        page: &mut Page,
        s: &SessionData,
        origin: (f64, f64),
        origin_note: &str,
    ) -> Result<(), ReportError> {
        if s.consistency.is_empty() {
            page.not_available(
                "Consistency maps",
                "no consistency_<method>.tif from the grid stage",
            );
            return Ok(());
        }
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
        self.consistency_histograms(page, s, &sorted, &union);
        Ok(())
    }

    /// The per-method histograms of cell consistency on [0, p99 of all cells].
    fn consistency_histograms(
        &mut self,
        page: &mut Page,
        s: &SessionData,
        sorted: &BTreeMap<&str, Vec<f64>>,
        union: &[f64],
    ) {
        let hmax = quantile(union, 0.99).max(1e-6);
        let bins = self.p.histogram_bins;
        let chart = XyChart {
            title: format!("{} — consistency histograms", s.name),
            x_label: "consistency (m)".into(),
            y_label: "fraction of cells".into(),
            log_y: false,
            equal_aspect: false,
            aspect: 0.5,
            series: histogram_series(sorted, hmax, bins),
            legend: Legend::UpperRight,
        };
        self.chart(
            page,
            &format!("{}_consistency_hist", s.slug),
            &chart,
            "Consistency histograms",
            &format!("Distribution of cell consistency per navigation method, {bins} bins on [0, {}] m (99 % of all cells).", fmt_num(hmax)),
        );
    }
}

/// The common map origin of a session: the SW corner over all its grids, rounded down to
/// whole metres (+∞ without grids).
fn map_origin(s: &SessionData) -> (f64, f64) {
    let all: Vec<&GridView> = s.bathy.values().chain(s.consistency.values()).collect();
    let e0 = all.iter().map(|g| g.west_m).fold(f64::INFINITY, f64::min);
    let n0 = all
        .iter()
        .map(|g| g.south_m())
        .fold(f64::INFINITY, f64::min);
    (e0.floor(), n0.floor())
}

/// The sentence every map caption ends with.
fn origin_note(origin: (f64, f64)) -> String {
    format!(
        "Axes: easting and northing in metres from E {:.0} m, N {:.0} m of the site CRS; north up.",
        origin.0, origin.1
    )
}

/// The common colour scale of the bathymetry maps: 2 % and 98 % quantiles of the union of
/// every method's cells.
fn elevation_range(grids: &BTreeMap<&'static str, GridView>) -> (f64, f64) {
    let mut union: Vec<f64> = grids.values().flat_map(|g| g.sorted_finite()).collect();
    union.sort_by(f64::total_cmp);
    (quantile(&union, 0.02), quantile(&union, 0.98))
}

/// The caption of method `m`'s bathymetry map `g` (`filled` cells gap-filled, if a surface).
fn bathymetry_caption(
    m: &str,
    g: &GridView,
    filled: Option<usize>,
    (lo, hi): (f64, f64),
    sun: &Sun,
    origin_note: &str,
) -> String {
    let fill_note = match filled {
        Some(n) => format!(
            " Continuous surface: {n} cells in small gaps between soundings filled by natural-neighbour interpolation (surface_{m}.tif, band 3 marks them); wider gaps, shadows and swath edges stay empty."
        ),
        None => String::new(),
    };
    format!(
        "Hillshaded bathymetry gridded with {m} navigation ({} × {} cells of {} m).{fill_note} Common colour scale for all methods: {} to {} m (2–98 % of cells); sun from {}° at {}°, vertical exaggeration {}. Grey: no data. {origin_note}",
        g.cols,
        g.rows,
        fmt_num(g.cell_m),
        fmt_num(lo),
        fmt_num(hi),
        fmt_num(sun.azimuth_deg),
        fmt_num(sun.altitude_deg),
        fmt_num(sun.z_factor)
    )
}

/// One histogram outline per method present, in METHODS order, on [0, `hmax`].
fn histogram_series(sorted: &BTreeMap<&str, Vec<f64>>, hmax: f64, bins: usize) -> Vec<Series> {
    METHODS
        .iter()
        .filter_map(|m| {
            let v = sorted.get(m)?;
            Some(Series::line(
                Some(m),
                method_colour(m),
                histogram_outline(v, 0.0, hmax, bins),
            ))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(west_m: f64, north_m: f64, values: Vec<f32>, cols: usize) -> GridView {
        GridView {
            cols,
            rows: values.len() / cols,
            west_m,
            north_m,
            cell_m: 0.5,
            values,
        }
    }

    #[test]
    fn origin_is_the_floored_south_west_corner_of_all_grids() {
        let mut s = SessionData::empty("pre", String::new());
        s.bathy.insert("dr", grid(100.7, 50.0, vec![0.0; 4], 2));
        s.consistency
            .insert("slam", grid(101.0, 49.2, vec![0.0; 6], 2));
        // south edges: 50 − 2·0.5 = 49, 49.2 − 3·0.5 = 47.7
        assert_eq!(map_origin(&s), (100.0, 47.0));
        assert_eq!(
            origin_note((100.0, 47.0)),
            "Axes: easting and northing in metres from E 100 m, N 47 m of the site CRS; north up."
        );
    }

    #[test]
    fn elevation_range_is_over_the_union_of_methods() {
        let mut grids = BTreeMap::new();
        grids.insert("dr", grid(0.0, 0.0, (0..50).map(|v| v as f32).collect(), 5));
        grids.insert(
            "slam",
            grid(
                0.0,
                0.0,
                (50..101).map(|v| v as f32).chain([f32::NAN]).collect(),
                2,
            ),
        );
        // 0 … 100 in the union: the 2 % and 98 % quantiles.
        assert_eq!(elevation_range(&grids), (2.0, 98.0));
    }

    #[test]
    fn bathymetry_caption_mentions_filled_cells_only_for_surfaces() {
        let g = grid(0.0, 0.0, vec![0.0; 6], 3);
        let sun = Sun::default();
        let plain = bathymetry_caption("dr", &g, None, (-10.0, -5.5), &sun, "END");
        assert!(plain.starts_with("Hillshaded bathymetry gridded with dr navigation (3 × 2 cells of 0.5 m). Common colour scale for all methods: -10 to -5.5 m"), "{plain}");
        assert!(plain.ends_with("Grey: no data. END"), "{plain}");
        let filled = bathymetry_caption("slam", &g, Some(17), (-10.0, -5.5), &sun, "END");
        assert!(
            filled.contains(" Continuous surface: 17 cells in small gaps"),
            "{filled}"
        );
        assert!(filled.contains("surface_slam.tif"), "{filled}");
    }

    #[test]
    fn histograms_follow_method_order_with_method_colours() {
        let mut sorted: BTreeMap<&str, Vec<f64>> = BTreeMap::new();
        sorted.insert("slam", vec![0.1, 0.2]);
        sorted.insert("dr", vec![0.3]);
        let s = histogram_series(&sorted, 0.4, 4);
        let labels: Vec<_> = s
            .iter()
            .map(|x| x.label.clone().unwrap_or_default())
            .collect();
        assert_eq!(labels, ["dr", "slam"]);
        assert_eq!(s[0].colour, method_colour("dr"));
        // 4 bins: a start and an end point plus two per bin.
        assert_eq!(s[1].points.len(), 2 + 2 * 4);
    }
}
