//! session.toml: parsed with serde `deny_unknown_fields`; errors carry `file:line:column`
//! from the TOML span, and unknown keys get a "did you mean" hint.

use crate::error::SurveyError;
use crate::types::{SensorMount, SessionMeta};
use seachange_core::config::{ConfigDoc, ConfigError, improve_message};
use std::path::Path;

/// Read `dir/session.toml`.
pub fn read_session(dir: &Path) -> Result<SessionMeta, SurveyError> {
    let path = dir.join(crate::layout::SESSION);
    let bytes = match std::fs::read(&path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(SurveyError::MissingFile {
                file: path,
                hint: "it names the session and gives the sensor lever arms and mounts".into(),
            });
        }
        Err(e) => return Err(SurveyError::io(&path, "reading", e)),
    };
    let text = String::from_utf8(bytes)
        .map_err(|e| SurveyError::file(&path, format!("not valid UTF-8 text: {e}")))?;
    parse_session(&text, &path)
}

/// Parse session.toml text; `path` is used in messages.
pub fn parse_session(text: &str, path: &Path) -> Result<SessionMeta, SurveyError> {
    let doc = ConfigDoc::from_text(path, text);
    let meta: SessionMeta = toml::from_str(text).map_err(|e| {
        let message = improve_message(e.message());
        match e.span() {
            Some(s) => doc.error_at(s.start, message),
            None => ConfigError::File {
                file: path.to_path_buf(),
                message,
            },
        }
    })?;
    let bad = |m: String| SurveyError::file(path, m);
    if meta.name.trim().is_empty() {
        return Err(bad("`name` must not be empty".into()));
    }
    let s = &meta.sensors;
    let mounts: [(&str, &SensorMount); 5] = [
        ("dvl", &s.dvl),
        ("sonar", &s.sonar),
        ("depth", &s.depth),
        ("usbl", &s.usbl),
        ("lbl", &s.lbl),
    ];
    for (name, m) in mounts {
        if m.lever_arm_m
            .iter()
            .chain(&m.mount_rpy_deg)
            .any(|v| !v.is_finite())
        {
            return Err(bad(format!(
                "[sensors.{name}] lever_arm_m and mount_rpy_deg must be finite numbers"
            )));
        }
    }
    if meta.sonar.beams == 0 || !(meta.sonar.fov_deg > 0.0 && meta.sonar.fov_deg <= 360.0) {
        return Err(bad(
            "[sonar] beams must be ≥ 1 and fov_deg in (0, 360]".into()
        ));
    }
    if let Some((k, v)) = meta.noise.first_invalid() {
        return Err(bad(format!(
            "[noise] {k} = {v}: a 1-sigma noise must be a finite number ≥ 0"
        )));
    }
    let mut ids = std::collections::BTreeSet::new();
    for b in &meta.lbl.beacons {
        if b.id.is_empty() {
            return Err(bad("[[lbl.beacons]] id must not be empty".into()));
        }
        if !ids.insert(b.id.as_str()) {
            return Err(bad(format!(
                "[[lbl.beacons]] id `{}` appears twice; ids must be unique",
                b.id
            )));
        }
        let ok = (-90.0..=90.0).contains(&b.lat_deg)
            && (-180.0..=360.0).contains(&b.lon_deg)
            && b.depth_m.is_finite()
            && b.sigma_m.is_finite()
            && b.sigma_m > 0.0
            && b.depth_sigma().is_finite()
            && b.depth_sigma() > 0.0;
        if !ok {
            return Err(bad(format!(
                "[[lbl.beacons]] `{}`: lat_deg must be in [-90, 90], lon_deg in [-180, 360], depth_m finite, sigma_m > 0 and depth_sigma_m (if given) > 0",
                b.id
            )));
        }
    }
    Ok(meta)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn minimal_and_defaults() {
        let m = parse_session("name = \"s\"\n", Path::new("session.toml")).unwrap();
        assert_eq!(m.noise, crate::types::Noise::default());
        assert_eq!(m.sonar.beams, 256);
    }

    #[test]
    fn invalid_noise_is_named() {
        for (t, key) in [
            ("[noise]\ndvl_scale = -0.1\n", "[noise] dvl_scale = -0.1:"),
            (
                "[noise]\nlbl_m = nan\nusbl_m = -1.0\n",
                "[noise] usbl_m = -1:",
            ),
            ("[noise]\nrange_m = inf\n", "[noise] range_m = inf:"),
        ] {
            let e = parse_session(&format!("name = \"s\"\n{t}"), Path::new("s.toml"))
                .unwrap_err()
                .to_string();
            assert!(e.contains(key), "{e}");
        }
    }

    #[test]
    fn unknown_key_has_line_col_and_hint() {
        let t = "name = \"s\"\n[sensors.dvl]\nlever_arm = [0.0, 0.0, 0.0]\n";
        let e = parse_session(t, Path::new("/b/session.toml"))
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("/b/session.toml:3:1: unknown field `lever_arm`"),
            "{e}"
        );
        assert!(e.contains("did you mean `lever_arm_m`"), "{e}");
    }

    #[test]
    fn wrong_type_has_line() {
        let t = "name = \"s\"\n[sonar]\nbeams = \"many\"\n";
        let e = parse_session(t, Path::new("s.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("s.toml:3:"), "{e}");
    }

    #[test]
    fn duplicate_beacon() {
        let t = "name = \"s\"\n[[lbl.beacons]]\nid = \"A\"\nlat_deg = 1.0\nlon_deg = 2.0\ndepth_m = 3.0\n[[lbl.beacons]]\nid = \"A\"\nlat_deg = 1.0\nlon_deg = 2.0\ndepth_m = 3.0\n";
        let e = parse_session(t, Path::new("s.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("id `A` appears twice"), "{e}");
    }
}
