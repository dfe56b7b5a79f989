//! Charts along time of one session: the navigation 1-σ of every method and the vertical
//! corrections (tide, barometric, density, lever arm) the navigation stage applied.

use crate::charts::{Legend, Series, XyChart, palette};
use crate::figures::{Builder, method_colour};
use crate::html::Page;
use crate::inputs::Corrections;
use crate::session_data::{METHODS, SessionData};

impl Builder<'_> {
    /// Horizontal and vertical 1-σ per method on a log axis.
    pub(crate) fn sigma(&mut self, page: &mut Page, s: &SessionData) {
        if s.nav.is_empty() {
            page.not_available("Navigation 1-σ", "no navigation tables");
            return;
        }
        let chart = XyChart {
            title: format!("{} — navigation 1-σ along the track", s.name),
            x_label: "time since first ping (s)".into(),
            y_label: "1-σ (m)".into(),
            log_y: true,
            equal_aspect: false,
            aspect: 0.5,
            series: sigma_series(s, s.t0()),
            legend: Legend::UpperLeft,
        };
        self.chart(page, &format!("{}_sigma", s.slug), &chart, "Navigation 1-σ",
            "Horizontal 1-σ sqrt(σN² + σE²) (solid) and vertical σD (dashed) per method, logarithmic axis.");
    }

    /// The corrections over time (a note without a corrections table).
    pub(crate) fn corrections(&mut self, page: &mut Page, s: &SessionData) {
        let Some(c) = &s.corrections else {
            page.not_available(
                "Corrections (tide, barometric, density)",
                "no corrections.csv / depth_corrections.csv from the navigation stage",
            );
            return;
        };
        let chart = XyChart {
            title: format!("{} — vertical corrections applied", s.name),
            x_label: "time since first ping (s)".into(),
            y_label: "correction (m)".into(),
            log_y: false,
            equal_aspect: false,
            aspect: 0.45,
            series: correction_series(c, corrections_t0(s, c)),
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
}

/// Per method, in METHODS order: horizontal √(σN² + σE²) solid and vertical σD dashed, over
/// time since `t0`.
fn sigma_series(s: &SessionData, t0: f64) -> Vec<Series> {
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
    series
}

/// The time origin of the corrections chart: the session's first ping, else the first
/// correction, else 0.
fn corrections_t0(s: &SessionData, c: &Corrections) -> f64 {
    if s.t0().is_finite() {
        s.t0()
    } else {
        c.time_s.first().copied().unwrap_or(0.0)
    }
}

/// One line per correction column (up to four colours), over time since `t0`.
fn correction_series(c: &Corrections, t0: f64) -> Vec<Series> {
    let colours = [
        palette::BLUE,
        palette::ORANGE,
        palette::PURPLE,
        palette::SKY,
    ];
    c.columns
        .iter()
        .zip(colours)
        .map(|((n, v), col)| {
            Series::line(
                Some(n),
                col,
                c.time_s.iter().zip(v).map(|(&t, &y)| (t - t0, y)).collect(),
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use seachange_core::navtable::NavTable;

    #[test]
    fn sigma_is_horizontal_norm_solid_and_down_dashed() {
        let mut s = SessionData::empty("pre", String::new());
        s.nav.insert(
            "slam",
            NavTable {
                time_s: vec![100.0, 101.0],
                sigma_north_m: vec![3.0, 6.0],
                sigma_east_m: vec![4.0, 8.0],
                sigma_down_m: vec![0.1, 0.2],
                ..NavTable::default()
            },
        );
        let series = sigma_series(&s, 100.0);
        assert_eq!(series.len(), 2);
        assert_eq!(series[0].label.as_deref(), Some("slam horizontal"));
        assert_eq!(series[0].points, vec![(0.0, 5.0), (1.0, 10.0)]);
        assert!(!series[0].dashed && series[1].dashed);
        assert_eq!(series[1].points, vec![(0.0, 0.1), (1.0, 0.2)]);
    }

    #[test]
    fn corrections_start_at_the_first_ping_else_their_own_first_time() {
        let c = Corrections {
            time_s: vec![50.0, 60.0],
            columns: vec![("tide_m".into(), vec![0.1, 0.2])],
        };
        let mut s = SessionData::empty("pre", String::new());
        assert_eq!(corrections_t0(&s, &c), 50.0);
        assert_eq!(corrections_t0(&s, &Corrections::default()), 0.0);
        s.nav.insert(
            "dr",
            NavTable {
                time_s: vec![40.0],
                ..NavTable::default()
            },
        );
        assert_eq!(corrections_t0(&s, &c), 40.0);
        let series = correction_series(&c, 40.0);
        assert_eq!(series.len(), 1);
        assert_eq!(series[0].label.as_deref(), Some("tide_m"));
        assert_eq!(series[0].colour, palette::BLUE);
        assert_eq!(series[0].points, vec![(10.0, 0.1), (20.0, 0.2)]);
    }
}
