//! Validation of a parsed [`Scenario`]: the checks serde's types cannot express (ranges,
//! references between tables, file-safe names), run in a fixed order so the first problem is
//! the one reported.

use super::{EpochSpec, Scenario, SessionSpec, SiteSpec};
use crate::error::SimError;

impl Scenario {
    /// Check the scenario; `origin` names it in the error. Site, then epochs, then sessions,
    /// then sensors and environment: the first failing check is reported.
    pub(super) fn check(&self, origin: &str) -> Result<(), SimError> {
        self.first_problem().map_err(|message| SimError::Scenario {
            file: origin.to_string(),
            message,
        })
    }

    /// Every check in order; the first failure as its message.
    fn first_problem(&self) -> Result<(), String> {
        check_site(&self.site)?;
        if self.epochs.is_empty() {
            return Err("needs at least one [[epochs]] entry".into());
        }
        let ids = self.removable_ids();
        for (i, e) in self.epochs.iter().enumerate() {
            check_epoch(e, &self.epochs[..i], &ids, self.ballast_count())?;
        }
        if self.sessions.is_empty() {
            return Err("needs at least one [[sessions]] entry".into());
        }
        for (i, s) in self.sessions.iter().enumerate() {
            self.check_session(s, &self.sessions[..i])?;
        }
        self.check_sensors_and_environment()
    }

    /// Ids an epoch may remove by name: the cannons', then the anchors'.
    fn removable_ids(&self) -> Vec<&str> {
        let mut ids: Vec<&str> = self.cannons.iter().map(|c| c.id.as_str()).collect();
        ids.extend(self.anchors.iter().map(|a| a.id.as_str()));
        ids
    }

    /// Number of ballast stones (`ballast-<k>` ids), `None` without `[ballast]`.
    fn ballast_count(&self) -> Option<usize> {
        self.ballast.map(|b| b.count)
    }

    /// A session: its name, its epoch, its pattern, rates and aiding.
    fn check_session(&self, s: &SessionSpec, earlier: &[SessionSpec]) -> Result<(), String> {
        if !is_safe_name(&s.name) {
            return Err(format!(
                "session name `{}` must use only letters, digits, '-', '_' and '.'",
                s.name
            ));
        }
        if earlier.iter().any(|p| p.name == s.name) {
            return Err(format!("session `{}` is defined twice", s.name));
        }
        if self.epoch_index(&s.epoch).is_none() {
            return Err(format!(
                "session `{}` surveys epoch `{}`, which is not in [[epochs]]",
                s.name, s.epoch
            ));
        }
        check_session_pattern(s)?;
        if s.lbl && self.beacons.is_empty() {
            return Err(format!(
                "session `{}` has lbl = true but the scenario has no [[beacons]]",
                s.name
            ));
        }
        Ok(())
    }

    /// `[sensors.rates]`, `[sensors.sonar]`, `[sensors.noise]` and `[[environment.tide]]`.
    fn check_sensors_and_environment(&self) -> Result<(), String> {
        let r = &self.sensors.rates;
        for (name, v) in [
            ("attitude_hz", r.attitude_hz),
            ("dvl_hz", r.dvl_hz),
            ("depth_hz", r.depth_hz),
            ("usbl_hz", r.usbl_hz),
            ("lbl_hz", r.lbl_hz),
            ("env_hz", r.env_hz),
        ] {
            if !(v > 0.0 && v <= 100.0) {
                return Err(format!("[sensors.rates] {name} = {v} must be in (0, 100]"));
            }
        }
        let so = &self.sensors.sonar;
        if so.beams == 0
            || so.beams > 4096
            || !(so.fov_deg > 0.0 && so.fov_deg < 170.0)
            || !(so.max_range_m > 0.0)
        {
            return Err(
                "[sensors.sonar] needs 1..=4096 beams, 0 < fov_deg < 170 and max_range_m > 0"
                    .into(),
            );
        }
        if let Some((name, v)) = self.sensors.noise.first_invalid() {
            return Err(format!(
                "[sensors.noise] {name} = {v} must be finite and >= 0"
            ));
        }
        if self.environment.tide.iter().any(|c| !(c.period_h > 0.0)) {
            return Err("[[environment.tide]] period_h must be > 0".into());
        }
        Ok(())
    }
}

/// A name usable as a file or directory name: non-empty, not starting with '.', only ASCII
/// letters, digits, '-', '_' and '.'.
fn is_safe_name(n: &str) -> bool {
    !n.is_empty()
        && !n.starts_with('.')
        && n.chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
}

/// `[site]`: origin, depth, cell size and texture.
fn check_site(site: &SiteSpec) -> Result<(), String> {
    if !(-89.0..=89.0).contains(&site.origin_lat_deg)
        || !(-180.0..=360.0).contains(&site.origin_lon_deg)
    {
        return Err(
            "[site] origin_lat_deg must be in [-89, 89] and origin_lon_deg in [-180, 360]".into(),
        );
    }
    if !(site.depth_m > 10.0 && site.depth_m < 11000.0) {
        return Err(format!(
            "[site] depth_m = {} must be between 10 and 11000 m",
            site.depth_m
        ));
    }
    if !(site.cell_m >= 0.005 && site.cell_m <= 1.0) {
        return Err(format!(
            "[site] cell_m = {} must be between 0.005 and 1 m",
            site.cell_m
        ));
    }
    let t = &site.texture;
    if !(t.rms_m >= 0.0
        && t.smallest_m > 0.0
        && t.largest_m >= t.smallest_m
        && t.largest_m <= 1000.0)
    {
        return Err(
            "[site.texture] needs rms_m >= 0 and 0 < smallest_m <= largest_m <= 1000".into(),
        );
    }
    Ok(())
}

/// One epoch: its name (file-safe, unique among `earlier`), what it removes (a cannon or
/// anchor id in `ids`, or `ballast-<k>` with `k < ballast`), its pits and its sheets.
fn check_epoch(
    e: &EpochSpec,
    earlier: &[EpochSpec],
    ids: &[&str],
    ballast: Option<usize>,
) -> Result<(), String> {
    if !is_safe_name(&e.name) {
        return Err(format!(
            "epoch name `{}` must use only letters, digits, '-', '_' and '.'",
            e.name
        ));
    }
    if earlier.iter().any(|p| p.name == e.name) {
        return Err(format!("epoch `{}` is defined twice", e.name));
    }
    for r in &e.removed {
        let is_ballast = r
            .strip_prefix("ballast-")
            .and_then(|k| k.parse::<usize>().ok())
            .is_some_and(|k| ballast.is_some_and(|count| k < count));
        if !is_ballast && !ids.contains(&r.as_str()) {
            return Err(format!(
                "epoch `{}` removes `{r}`, which is not a cannon, anchor or ballast stone id (ids: {})",
                e.name,
                ids.join(", ")
            ));
        }
    }
    for p in &e.pits {
        if !(p.depth_m > 0.0 && p.length_m > 0.0 && p.width_m > 0.0) {
            return Err(format!(
                "epoch `{}`: pits need positive length_m, width_m and depth_m",
                e.name
            ));
        }
    }
    for (kind, sheets) in [("scour", &e.scour), ("deposit", &e.deposit)] {
        for t in sheets {
            let ok = [t.length_m, t.width_m, t.thickness_m, t.taper_m]
                .iter()
                .all(|v| v.is_finite() && *v > 0.0);
            if !ok {
                return Err(format!(
                    "epoch `{}`: {kind} needs positive length_m, width_m, thickness_m and taper_m",
                    e.name
                ));
            }
        }
    }
    Ok(())
}

/// A session's pattern, speed, altitude, ping rate and start time.
fn check_session_pattern(s: &SessionSpec) -> Result<(), String> {
    let p = &s.pattern;
    if p.lines == 0 || !(p.line_length_m > 0.0) || !(p.line_spacing_m > 0.0) {
        return Err(format!(
            "session `{}`: pattern needs lines >= 1, line_length_m > 0, line_spacing_m > 0",
            s.name
        ));
    }
    let speed_ok = p.speed_mps > 0.01 && p.speed_mps < 3.0;
    let altitude_ok = p.altitude_m > 0.5 && p.altitude_m < 50.0;
    if !(speed_ok && altitude_ok) {
        return Err(format!(
            "session `{}`: speed_mps must be in (0.01, 3) and altitude_m in (0.5, 50)",
            s.name
        ));
    }
    if !(s.ping_rate_hz > 0.0 && s.ping_rate_hz <= 50.0) {
        return Err(format!(
            "session `{}`: ping_rate_hz must be in (0, 50]",
            s.name
        ));
    }
    if !s.start_time_s.is_finite() {
        return Err(format!("session `{}`: start_time_s must be finite", s.name));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn demo() -> Scenario {
        Scenario::builtin("demo").unwrap()
    }

    #[test]
    fn safe_names_are_file_names() {
        for ok in ["pre-large", "post_2", "a.b", "X9"] {
            assert!(is_safe_name(ok), "{ok}");
        }
        for bad in ["", ".hidden", "a/b", "a b", "é", "..", "a\\b"] {
            assert!(!is_safe_name(bad), "{bad}");
        }
    }

    #[test]
    fn site_ranges() {
        let mut site = demo().site;
        assert_eq!(check_site(&site), Ok(()));
        site.depth_m = 5.0;
        assert_eq!(
            check_site(&site).unwrap_err(),
            "[site] depth_m = 5 must be between 10 and 11000 m"
        );
        let mut site = demo().site;
        site.cell_m = 2.0;
        assert!(
            check_site(&site)
                .unwrap_err()
                .starts_with("[site] cell_m = 2 ")
        );
        let mut site = demo().site;
        site.origin_lat_deg = 90.0;
        assert!(check_site(&site).unwrap_err().contains("origin_lat_deg"));
        let mut site = demo().site;
        site.texture.largest_m = site.texture.smallest_m / 2.0;
        assert!(check_site(&site).unwrap_err().starts_with("[site.texture]"));
    }

    #[test]
    fn epoch_names_removals_pits_and_sheets() {
        let d = demo();
        let e = d.epochs[0].clone();
        assert_eq!(check_epoch(&e, &[], &["c1"], None), Ok(()));
        // Duplicate name.
        let dup = check_epoch(&e, std::slice::from_ref(&e), &[], None).unwrap_err();
        assert_eq!(dup, format!("epoch `{}` is defined twice", e.name));
        // Unsafe name comes before the duplicate check.
        let mut bad = e.clone();
        bad.name = "a/b".into();
        assert!(
            check_epoch(&bad, std::slice::from_ref(&bad), &[], None)
                .unwrap_err()
                .starts_with("epoch name `a/b` must use only")
        );
        // Removals: an id, or a ballast stone index below the count.
        let mut r = e.clone();
        r.removed = vec!["c1".into(), "ballast-2".into()];
        assert_eq!(check_epoch(&r, &[], &["c1"], Some(3)), Ok(()));
        let m = check_epoch(&r, &[], &["c1"], Some(2)).unwrap_err();
        assert!(
            m.contains("removes `ballast-2`") && m.ends_with("(ids: c1)"),
            "{m}"
        );
        assert!(check_epoch(&r, &[], &["c1"], None).is_err());
        r.removed = vec!["c9".into()];
        assert!(
            check_epoch(&r, &[], &["c1", "a1"], None)
                .unwrap_err()
                .ends_with("(ids: c1, a1)")
        );
    }

    #[test]
    fn session_pattern_ranges() {
        let d = demo();
        let s = d.sessions[0].clone();
        assert_eq!(check_session_pattern(&s), Ok(()));
        let mut t = s.clone();
        t.pattern.lines = 0;
        assert!(
            check_session_pattern(&t)
                .unwrap_err()
                .contains("pattern needs lines >= 1")
        );
        let mut t = s.clone();
        t.pattern.speed_mps = 3.0;
        assert!(check_session_pattern(&t).unwrap_err().contains("speed_mps"));
        let mut t = s.clone();
        t.ping_rate_hz = 51.0;
        assert!(
            check_session_pattern(&t)
                .unwrap_err()
                .contains("ping_rate_hz")
        );
        let mut t = s;
        t.start_time_s = f64::NAN;
        assert!(
            check_session_pattern(&t)
                .unwrap_err()
                .contains("start_time_s")
        );
    }

    #[test]
    fn sessions_reference_epochs_and_beacons() {
        let mut d = demo();
        let mut s = d.sessions[0].clone();
        assert_eq!(d.check_session(&s, &[]), Ok(()));
        assert!(
            d.check_session(&s, std::slice::from_ref(&s))
                .unwrap_err()
                .ends_with("is defined twice")
        );
        s.epoch = "later".into();
        assert!(
            d.check_session(&s, &[])
                .unwrap_err()
                .contains("epoch `later`")
        );
        let mut s = d.sessions[0].clone();
        s.lbl = true;
        d.beacons.clear();
        assert!(
            d.check_session(&s, &[])
                .unwrap_err()
                .contains("no [[beacons]]")
        );
    }

    #[test]
    fn sensors_and_environment_and_the_error_names_the_file() {
        let mut d = demo();
        assert_eq!(d.check_sensors_and_environment(), Ok(()));
        d.sensors.rates.dvl_hz = 0.0;
        assert_eq!(
            d.check_sensors_and_environment().unwrap_err(),
            "[sensors.rates] dvl_hz = 0 must be in (0, 100]"
        );
        let mut d = demo();
        d.sensors.sonar.beams = 0;
        assert!(
            d.check_sensors_and_environment()
                .unwrap_err()
                .starts_with("[sensors.sonar]")
        );
        let e = d.check("x.toml").unwrap_err().to_string();
        assert!(e.contains("x.toml") && e.contains("[sensors.sonar]"), "{e}");
        let mut d = demo();
        d.epochs.clear();
        assert_eq!(
            d.first_problem().unwrap_err(),
            "needs at least one [[epochs]] entry"
        );
    }
}
