//! What the report reads for one session: the manifests of its upstream artifacts, the
//! navigation table of every method, the vertical corrections, slam's submaps and links, and
//! per method the bathymetry (gap-filled surface where there is one), sounding counts and
//! consistency grids. Anything missing becomes a [`Notes`] warning, never an error.

use crate::gridview::GridView;
use crate::inputs::{Corrections, CsvTable};
use crate::notes::Notes;
use seachange_core::methods::{AIDED, DR, MERGED, NAV_METHODS, SITE_METHOD_SEPARATOR, SLAM};
use seachange_core::navtable::NavTable;
use seachange_core::stage::{Manifest, StageContext};
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// Navigation methods, in display order (the one list of `seachange_core::methods`).
pub const METHODS: [&str; 4] = [DR.name, AIDED.name, SLAM.name, MERGED.name];
/// The per-session stages every session's artifacts come from.
pub(crate) const UPSTREAM: [&str; 4] = ["ingest", "navigation", "slam", "grid"];
const CORRECTION_FILES: [&str; 2] = ["corrections.csv", "depth_corrections.csv"];

/// Everything read for one session.
pub(crate) struct SessionData {
    pub(crate) name: String,
    pub(crate) slug: String,
    pub(crate) epoch: String,
    pub(crate) nav: BTreeMap<&'static str, NavTable>,
    pub(crate) corrections: Option<Corrections>,
    pub(crate) submaps: Option<CsvTable>,
    pub(crate) links: Option<CsvTable>,
    pub(crate) bathy: BTreeMap<&'static str, GridView>,
    /// Methods whose map is the gap-filled surface (surface_<m>.tif) rather than the
    /// observed cells alone.
    pub(crate) filled: BTreeMap<&'static str, usize>,
    pub(crate) soundings: BTreeMap<&'static str, f64>,
    pub(crate) consistency: BTreeMap<&'static str, GridView>,
    pub(crate) manifests: Vec<(String, Manifest)>,
}

impl SessionData {
    /// Nothing read yet.
    pub(crate) fn empty(name: &str, epoch: String) -> Self {
        SessionData {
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
        }
    }

    /// The most refined navigation available: slam, else aided, else dr.
    pub(crate) fn best_nav(&self) -> Option<&NavTable> {
        METHODS.iter().rev().find_map(|m| self.nav.get(m))
    }

    /// The earliest first time of any navigation table (∞ without any): the origin of the
    /// time axes.
    pub(crate) fn t0(&self) -> f64 {
        self.nav
            .values()
            .filter_map(|t| t.time_s.first().copied())
            .fold(f64::INFINITY, f64::min)
    }
}

/// A file-name-safe form of a session name: ASCII letters, digits and `-` kept, anything
/// else `_`.
pub(crate) fn slug(name: &str) -> String {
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

/// Every session the inputs carry, read, each with a slug unique in the page.
pub(crate) fn load_sessions(ctx: &StageContext<'_>, notes: &mut Notes) -> Vec<SessionData> {
    let mut found: BTreeSet<&str> = BTreeSet::new();
    for st in UPSTREAM {
        for (sc, _) in ctx.inputs_of(st) {
            found.insert(sc);
        }
    }
    let config_order: Vec<&str> = ctx.site.sessions.iter().map(|s| s.name()).collect();
    let mut used = BTreeSet::new();
    let mut sessions = Vec::new();
    for sc in session_scopes(&config_order, &found) {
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
        let mut sd = load_session(sc, epoch, &dirs, ctx, notes);
        sd.slug = unique_slug(&mut used, &sd.slug);
        sessions.push(sd);
    }
    sessions
}

/// The sessions of the page: those of the config (in its order) that some upstream stage
/// provides, then any other scope the inputs carry (sorted) except site-wide method scopes.
fn session_scopes<'a>(config_order: &[&'a str], found: &BTreeSet<&'a str>) -> Vec<&'a str> {
    let mut scopes: Vec<&str> = config_order
        .iter()
        .copied()
        .filter(|n| found.contains(n))
        .collect();
    for sc in found {
        if !scopes.contains(sc) && !sc.contains(SITE_METHOD_SEPARATOR) {
            scopes.push(sc);
        }
    }
    scopes
}

/// `slug`, or `slug_2`, `slug_3` … — the first not yet in `used` (which then holds it).
fn unique_slug(used: &mut BTreeSet<String>, slug: &str) -> String {
    let mut sl = slug.to_string();
    let mut k = 2;
    while !used.insert(sl.clone()) {
        sl = format!("{slug}_{k}");
        k += 1;
    }
    sl
}

/// Read everything of session `name` from its upstream folders `dirs` (by stage) and the
/// method artifacts `ctx` provides.
pub(crate) fn load_session(
    name: &str,
    epoch: String,
    dirs: &BTreeMap<&str, &Path>,
    ctx: &StageContext<'_>,
    notes: &mut Notes,
) -> SessionData {
    let mut s = SessionData::empty(name, epoch);
    s.manifests = read_manifests(name, dirs, notes);
    s.nav = read_nav_tables(name, ctx, notes);
    if let Some(d) = dirs.get("navigation") {
        s.corrections = read_corrections(name, d, notes);
    }
    if let Some(d) = dirs.get("slam") {
        (s.submaps, s.links) = read_slam_tables(name, d, notes);
    }
    for method in NAV_METHODS {
        let Ok(d) = ctx.input_of("grid", &method.grid_scope(name)) else {
            continue;
        };
        read_method_grids(&mut s, method.name, d, notes);
    }
    s
}

/// The manifest of every upstream stage, in [`UPSTREAM`] order.
fn read_manifests(
    name: &str,
    dirs: &BTreeMap<&str, &Path>,
    notes: &mut Notes,
) -> Vec<(String, Manifest)> {
    let mut out = Vec::new();
    for st in UPSTREAM {
        match dirs.get(st) {
            Some(d) => match Manifest::read(d) {
                Ok(m) => out.push((st.to_string(), m)),
                Err(e) => notes.missing(name, &format!("{st}/manifest.json"), e.to_string()),
            },
            None => notes.missing(name, &format!("{st} artifact"), "not an input".into()),
        }
    }
    out
}

/// The navigation table of every method whose artifact is an input (empty tables noted).
fn read_nav_tables(
    name: &str,
    ctx: &StageContext<'_>,
    notes: &mut Notes,
) -> BTreeMap<&'static str, NavTable> {
    let mut nav = BTreeMap::new();
    for method in NAV_METHODS {
        let (m, file) = (method.name, method.nav_file);
        let Ok(d) = ctx.input_of(method.stage, &method.nav_scope(name)) else {
            continue;
        };
        match NavTable::read_csv(&d.join(method.nav_file_in_artifact(name))) {
            Ok(t) if !t.is_empty() => {
                nav.insert(m, t);
            }
            Ok(_) => notes.missing(name, file, "no rows".into()),
            Err(e) => notes.missing(name, file, e.to_string()),
        }
    }
    nav
}

/// `corrections.csv` (report contract) or the navigation stage's `depth_corrections.csv`
/// from the navigation folder `d`.
fn read_corrections(name: &str, d: &Path, notes: &mut Notes) -> Option<Corrections> {
    match CORRECTION_FILES
        .iter()
        .map(|f| d.join(f))
        .find(|p| p.is_file())
    {
        Some(p) => match CsvTable::read(&p).and_then(|t| Corrections::from_csv(&t)) {
            Ok(c) => Some(c),
            Err(e) => {
                notes.missing(name, "corrections", e.to_string());
                None
            }
        },
        None => {
            notes.missing(
                name,
                "corrections",
                format!(
                    "neither {} was written by the navigation stage",
                    CORRECTION_FILES.join(" nor ")
                ),
            );
            None
        }
    }
}

/// slam's `submaps.csv` and `links.csv` from the slam folder `d`.
fn read_slam_tables(
    name: &str,
    d: &Path,
    notes: &mut Notes,
) -> (Option<CsvTable>, Option<CsvTable>) {
    let mut read = |file: &str| match CsvTable::read(&d.join(file)) {
        Ok(t) => Some(t),
        Err(e) => {
            notes.missing(name, file, e.to_string());
            None
        }
    };
    let submaps = read(seachange_core::layout::slam_submaps::FILE);
    (submaps, read(seachange_core::layout::slam_links::FILE))
}

/// Method `m`'s grids from the grid folder `d`: the bathymetry map (the continuous surface,
/// small gaps filled and marked in its band 3, where the grid stage wrote one; the observed
/// cells otherwise), the sounding count (Σ band 3 of `bathymetry_<m>.tif`) and the
/// consistency map.
fn read_method_grids(s: &mut SessionData, m: &'static str, d: &Path, notes: &mut Notes) {
    let name = s.name.clone();
    let file = seachange_core::layout::products::bathymetry_tif(m);
    let p = d.join(&file);
    match GridView::read_geotiff(&p, 1) {
        Ok(g) => {
            match read_filled_surface(&d.join(seachange_core::layout::products::surface_tif(m))) {
                Some((n, sg)) => {
                    s.filled.insert(m, n);
                    s.bathy.insert(m, sg);
                }
                None => {
                    s.bathy.insert(m, g);
                }
            }
            match GridView::read_geotiff(&p, 3) {
                Ok(c) => {
                    s.soundings.insert(m, finite_sum(&c.values));
                }
                Err(e) => notes.missing(&name, &format!("{file} band 3 (count)"), e.to_string()),
            }
        }
        Err(e) => notes.missing(&name, &file, e.to_string()),
    }
    let file = seachange_core::layout::products::consistency_tif(m);
    match GridView::read_geotiff(&d.join(&file), 1) {
        Ok(g) => {
            s.consistency.insert(m, g);
        }
        Err(e) => notes.missing(&name, &file, e.to_string()),
    }
}

/// The gap-filled surface (band 1) and the number of cells its band 3 marks as filled, when
/// both bands can be read.
fn read_filled_surface(surface: &Path) -> Option<(usize, GridView)> {
    let filled = GridView::read_geotiff(surface, 3)
        .ok()
        .map(|f| filled_cells(&f.values));
    match (filled, GridView::read_geotiff(surface, 1)) {
        (Some(n), Ok(sg)) => Some((n, sg)),
        _ => None,
    }
}

/// Cells marked as filled (value exactly 1) in a surface's band 3.
fn filled_cells(marks: &[f32]) -> usize {
    marks.iter().filter(|&&v| v == 1.0).count()
}

/// The sum of the finite values (a count band's total; NaN cells are no data).
fn finite_sum(values: &[f32]) -> f64 {
    values
        .iter()
        .filter(|v| v.is_finite())
        .map(|&v| v as f64)
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn nav(t: &[f64]) -> NavTable {
        NavTable {
            time_s: t.to_vec(),
            ..NavTable::default()
        }
    }

    #[test]
    fn scopes_in_config_order_then_the_others_sorted() {
        let merged = format!("pre{SITE_METHOD_SEPARATOR}merged");
        let found: BTreeSet<&str> = ["b", "a", "zz", "extra", merged.as_str()].into();
        assert_eq!(
            session_scopes(&["zz", "missing", "b"], &found),
            ["zz", "b", "a", "extra"]
        );
    }

    #[test]
    fn slugs_are_made_unique_with_a_counter() {
        let mut used = BTreeSet::new();
        assert_eq!(unique_slug(&mut used, "a_b"), "a_b");
        assert_eq!(unique_slug(&mut used, "a_b"), "a_b_2");
        assert_eq!(unique_slug(&mut used, "a_b"), "a_b_3");
        assert_eq!(unique_slug(&mut used, "c"), "c");
    }

    #[test]
    fn slug_keeps_letters_digits_and_dashes() {
        assert_eq!(slug("pre-large"), "pre-large");
        assert_eq!(slug("dive 3/b"), "dive_3_b");
        assert_eq!(slug("é1"), "_1");
    }

    #[test]
    fn best_nav_prefers_merged_then_slam_then_aided_then_dr() {
        let mut s = SessionData::empty("pre", "e".into());
        assert!(s.best_nav().is_none());
        s.nav.insert("dr", nav(&[1.0]));
        s.nav.insert("aided", nav(&[2.0]));
        assert_eq!(s.best_nav().map(|t| t.time_s[0]), Some(2.0));
        s.nav.insert("slam", nav(&[3.0]));
        assert_eq!(s.best_nav().map(|t| t.time_s[0]), Some(3.0));
        s.nav.insert("merged", nav(&[4.0]));
        assert_eq!(s.best_nav().map(|t| t.time_s[0]), Some(4.0));
    }

    #[test]
    fn t0_is_the_earliest_first_time_of_any_method() {
        let mut s = SessionData::empty("pre", String::new());
        assert_eq!(s.t0(), f64::INFINITY);
        s.nav.insert("dr", nav(&[105.0, 106.0]));
        s.nav.insert("slam", nav(&[100.5, 200.0]));
        s.nav.insert("aided", nav(&[]));
        assert_eq!(s.t0(), 100.5);
    }

    #[test]
    fn counts_and_sums_skip_no_data() {
        assert_eq!(filled_cells(&[1.0, 0.0, f32::NAN, 1.0, 2.0]), 2);
        assert_eq!(finite_sum(&[4.0, f32::NAN, 2.5, f32::INFINITY]), 6.5);
        assert_eq!(finite_sum(&[]), 0.0);
    }

    #[test]
    fn corrections_from_either_file_or_a_note() {
        let d = tempfile::tempdir().unwrap();
        let mut notes = Notes::new();
        assert!(read_corrections("pre", d.path(), &mut notes).is_none());
        assert_eq!(notes.warnings.len(), 1);
        assert!(
            notes.warnings[0]
                .message
                .contains("neither corrections.csv nor depth_corrections.csv"),
            "{}",
            notes.warnings[0].message
        );
        std::fs::write(
            d.path().join("depth_corrections.csv"),
            "time,tide_m,barometric_m\n10,0.1,0.01\n11,0.2,0.02\n",
        )
        .unwrap();
        let c = read_corrections("pre", d.path(), &mut notes).unwrap();
        assert_eq!(c.time_s, vec![10.0, 11.0]);
        assert_eq!(notes.warnings.len(), 1);
    }

    #[test]
    fn slam_tables_each_read_or_noted() {
        let d = tempfile::tempdir().unwrap();
        std::fs::write(d.path().join("submaps.csv"), "id,pings\n0,12\n1,14\n").unwrap();
        let mut notes = Notes::new();
        let (submaps, links) = read_slam_tables("post", d.path(), &mut notes);
        assert_eq!(submaps.map(|t| t.rows.len()), Some(2));
        assert!(links.is_none());
        assert_eq!(notes.warnings.len(), 1);
        assert_eq!(notes.warnings[0].file.as_deref(), Some("links.csv"));
        assert!(
            notes.warnings[0]
                .message
                .starts_with("session `post`: links.csv")
        );
    }

    #[test]
    fn missing_upstream_folders_are_noted_in_stage_order() {
        let mut notes = Notes::new();
        let m = read_manifests("pre", &BTreeMap::new(), &mut notes);
        assert!(m.is_empty());
        let files: Vec<_> = notes
            .warnings
            .iter()
            .filter_map(|w| w.file.clone())
            .collect();
        assert_eq!(
            files,
            [
                "ingest artifact",
                "navigation artifact",
                "slam artifact",
                "grid artifact"
            ]
        );
    }
}
