//! `<output.dir>/evaluation_report.json`: the navigation accuracy against simulated truth
//! that `seachange evaluate` writes and the report shows (section "Accuracy against simulated
//! truth"). One typed layout for the writer (pipeline `evaluate`) and the reader (the report
//! stage, which takes the file as a keyed input file when it exists, so evaluating and then
//! running again rebuilds only the report).
//!
//! Each compared method carries the cache key of the artifact whose navigation table was
//! compared; the report shows a row only when its own input has that key, so an evaluation of
//! an earlier run is never shown as the current one.

use crate::ReportError;
use serde::{Deserialize, Deserializer, Serialize};
use std::path::Path;

/// File name, in the output folder.
pub const NAVIGATION_ACCURACY_FILE: &str = "evaluation_report.json";

/// The whole file.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NavigationAccuracy {
    /// Every session of the config, in config order.
    pub sessions: Vec<SessionAccuracy>,
}

/// One session.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SessionAccuracy {
    /// Session name.
    pub session: String,
    /// Why the session was not compared (no `truth/` in its bundle, not ingested, …);
    /// `None` when it was.
    pub skipped: Option<String>,
    /// The compared methods (navigation tables that could be read and whose artifact is the
    /// current config's), in method order.
    pub methods: Vec<MethodAccuracy>,
}

/// One method of one session (fields as `NavMetrics` of docs/evaluation.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MethodAccuracy {
    /// Navigation method.
    pub method: String,
    /// Cache key of the artifact whose navigation table was compared.
    pub navigation_key: String,
    /// Horizontal RMS error, m.
    #[serde(deserialize_with = "nan_if_null")]
    pub horizontal_rms_m: f64,
    /// Horizontal RMS after removing the best constant horizontal offset, m.
    #[serde(deserialize_with = "nan_if_null")]
    pub horizontal_rms_offset_removed_m: f64,
    /// Depth RMS around the constant depth bias, m.
    #[serde(deserialize_with = "nan_if_null")]
    pub depth_rms_bias_removed_m: f64,
    /// Heading RMS error, degrees.
    #[serde(deserialize_with = "nan_if_null")]
    pub heading_rms_deg: f64,
    /// Mean horizontal NEES (2 when calibrated; NaN without σ).
    #[serde(deserialize_with = "nan_if_null")]
    pub horizontal_nees_mean: f64,
}

/// JSON has no NaN: serde_json writes a non-finite number as `null`, read back as NaN.
fn nan_if_null<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

impl NavigationAccuracy {
    /// Read the file.
    ///
    /// # Errors
    /// [`ReportError::Io`] when it cannot be read, [`ReportError::Data`] when it is not this
    /// layout.
    pub fn read(path: &Path) -> Result<Self, ReportError> {
        let bytes = std::fs::read(path).map_err(|source| ReportError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        serde_json::from_slice(&bytes).map_err(|e| ReportError::Data {
            path: path.to_path_buf(),
            message: format!("not an {NAVIGATION_ACCURACY_FILE}: {e}"),
        })
    }

    /// The entry of `session`, if any.
    pub fn session(&self, session: &str) -> Option<&SessionAccuracy> {
        self.sessions.iter().find(|s| s.session == session)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn method(nees: f64) -> MethodAccuracy {
        MethodAccuracy {
            method: "slam".into(),
            navigation_key: "k1".into(),
            horizontal_rms_m: 1.25,
            horizontal_rms_offset_removed_m: 0.0625,
            depth_rms_bias_removed_m: 0.004,
            heading_rms_deg: 0.17,
            horizontal_nees_mean: nees,
        }
    }

    #[test]
    fn round_trips_with_nan_as_null() {
        let acc = NavigationAccuracy {
            sessions: vec![
                SessionAccuracy {
                    session: "pre".into(),
                    skipped: None,
                    methods: vec![method(f64::NAN)],
                },
                SessionAccuracy {
                    session: "real".into(),
                    skipped: Some("the bundle has no truth/ folder (not simulated)".into()),
                    methods: Vec::new(),
                },
            ],
        };
        let text = serde_json::to_string(&acc).unwrap();
        assert!(text.contains("\"horizontal_nees_mean\":null"), "{text}");
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join(NAVIGATION_ACCURACY_FILE);
        std::fs::write(&p, &text).unwrap();
        let back = NavigationAccuracy::read(&p).unwrap();
        let m = &back.session("pre").unwrap().methods[0];
        assert!(m.horizontal_nees_mean.is_nan());
        assert_eq!(m.horizontal_rms_offset_removed_m, 0.0625);
        assert_eq!(back.sessions[1], acc.sessions[1]);
        assert!(back.session("other").is_none());
    }

    #[test]
    fn another_layout_is_a_data_error_naming_the_file() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join(NAVIGATION_ACCURACY_FILE);
        std::fs::write(&p, r#"{"sessions": [{"session": "pre"}]}"#).unwrap();
        let e = NavigationAccuracy::read(&p).unwrap_err();
        assert!(matches!(e, ReportError::Data { .. }), "{e}");
        assert!(e.to_string().contains("evaluation_report.json"), "{e}");
        let e = NavigationAccuracy::read(&d.path().join("missing.json")).unwrap_err();
        assert!(matches!(e, ReportError::Io { .. }), "{e}");
    }
}
