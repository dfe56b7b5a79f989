//! The site configuration common to all stages, and span-aware TOML section parsing.
//!
//! Every error names the config file and, where the TOML parser or a value points at a place,
//! its `line:column`. Unknown keys are errors (`deny_unknown_fields` everywhere) and the
//! message suggests the closest valid key.

use serde::de::{DeserializeOwned, IgnoredAny, MapAccess, Visitor};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::marker::PhantomData;
use std::path::{Path, PathBuf};
use toml::Spanned;

/// A configuration error with file and, when known, line and column (1-based).
#[derive(Debug, Clone, thiserror::Error)]
pub enum ConfigError {
    /// An error at a place in the file.
    #[error("{file}:{line}:{column}: {message}")]
    At {
        /// The config file.
        file: PathBuf,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// What is wrong and how to fix it.
        message: String,
    },
    /// An error about the file as a whole.
    #[error("{file}: {message}")]
    File {
        /// The config file.
        file: PathBuf,
        /// What is wrong and how to fix it.
        message: String,
    },
}

/// The raw text of a config file plus its path, for span-aware parsing.
#[derive(Debug, Clone)]
pub struct ConfigDoc {
    /// Path of the file (as given).
    pub path: PathBuf,
    /// Its text.
    pub text: String,
}

impl ConfigDoc {
    /// Read a config file.
    ///
    /// # Errors
    ///
    /// [`ConfigError::File`] when the file cannot be read (the message carries the I/O error).
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError::File {
            file: path.to_path_buf(),
            message: format!("cannot read the config file: {e}"),
        })?;
        Ok(ConfigDoc {
            path: path.to_path_buf(),
            text,
        })
    }

    /// A document from text (tests, `init`).
    pub fn from_text(path: &Path, text: &str) -> Self {
        ConfigDoc {
            path: path.to_path_buf(),
            text: text.to_string(),
        }
    }

    /// The folder relative paths resolve against.
    pub fn base_dir(&self) -> PathBuf {
        match self.path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        }
    }

    /// 1-based (line, column) of a byte offset.
    pub fn line_col(&self, offset: usize) -> (usize, usize) {
        let offset = offset.min(self.text.len());
        let before = &self.text.as_bytes()[..offset];
        let line = before.iter().filter(|&&b| b == b'\n').count() + 1;
        let line_start = before
            .iter()
            .rposition(|&b| b == b'\n')
            .map_or(0, |p| p + 1);
        let column = String::from_utf8_lossy(&before[line_start..])
            .chars()
            .count()
            + 1;
        (line, column)
    }

    /// An error at byte `offset`.
    pub fn error_at(&self, offset: usize, message: impl Into<String>) -> ConfigError {
        let (line, column) = self.line_col(offset);
        ConfigError::At {
            file: self.path.clone(),
            line,
            column,
            message: message.into(),
        }
    }

    fn toml_error(&self, e: toml::de::Error) -> ConfigError {
        let message = improve_message(e.message());
        match e.span() {
            Some(span) => self.error_at(span.start, message),
            None => ConfigError::File {
                file: self.path.clone(),
                message,
            },
        }
    }

    /// Top-level keys with the byte offset of each key.
    ///
    /// # Errors
    ///
    /// [`ConfigError::At`] (or [`ConfigError::File`] without a position) when the text is not
    /// valid TOML.
    pub fn top_level_keys(&self) -> Result<Vec<(String, usize)>, ConfigError> {
        let table = toml::de::DeTable::parse(&self.text).map_err(|e| self.toml_error(e))?;
        Ok(table
            .get_ref()
            .iter()
            .map(|(k, _)| (k.get_ref().to_string(), k.span().start))
            .collect())
    }

    /// Deserialize one top-level section (`[name]` or `[[name]]`) into `P`; `None` when absent.
    /// Errors carry the line and column of the offending value or key.
    ///
    /// # Errors
    ///
    /// [`ConfigError::At`] (or [`ConfigError::File`] without a position) when the text is not
    /// valid TOML or the section does not deserialise into `P` (unknown key, wrong type, missing
    /// required key).
    pub fn section<P: DeserializeOwned>(&self, name: &str) -> Result<Option<P>, ConfigError> {
        let de = toml::de::Deserializer::parse(&self.text).map_err(|e| self.toml_error(e))?;
        serde::Deserializer::deserialize_map(
            de,
            SectionVisitor::<P> {
                name,
                _p: PhantomData,
            },
        )
        .map_err(|e| self.toml_error(e))
    }

    /// Check that every top-level key is one of `allowed`; suggest the closest otherwise.
    ///
    /// # Errors
    ///
    /// [`ConfigError::At`] at the first top-level key not in `allowed` (with the closest valid
    /// section); the errors of [`ConfigDoc::top_level_keys`] for invalid TOML.
    pub fn check_top_level(&self, allowed: &[&str]) -> Result<(), ConfigError> {
        for (key, offset) in self.top_level_keys()? {
            if !allowed.contains(&key.as_str()) {
                let hint = closest(&key, allowed.iter().copied())
                    .map(|c| format!("; did you mean `{c}`?"))
                    .unwrap_or_default();
                return Err(self.error_at(
                    offset,
                    format!(
                        "unknown section `{key}`{hint} (valid sections: {})",
                        allowed.join(", ")
                    ),
                ));
            }
        }
        Ok(())
    }
}

struct SectionVisitor<'n, P> {
    name: &'n str,
    _p: PhantomData<P>,
}

impl<'de, P: DeserializeOwned> Visitor<'de> for SectionVisitor<'_, P> {
    type Value = Option<P>;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(f, "a TOML document")
    }

    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Self::Value, A::Error> {
        let mut out = None;
        while let Some(key) = map.next_key::<String>()? {
            if key == self.name {
                out = Some(map.next_value::<P>()?);
            } else {
                map.next_value::<IgnoredAny>()?;
            }
        }
        Ok(out)
    }
}

/// The closest candidate by normalised Levenshtein similarity (≥ 0.5), if any.
pub fn closest<'a>(key: &str, candidates: impl Iterator<Item = &'a str>) -> Option<&'a str> {
    candidates
        .map(|c| (strsim::normalized_levenshtein(key, c), c))
        .filter(|(s, _)| *s >= 0.5)
        .max_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, c)| c)
}

/// Add "did you mean" to serde's unknown-field messages.
pub fn improve_message(msg: &str) -> String {
    let msg = msg.trim_end();
    let Some(rest) = msg.strip_prefix("unknown field `") else {
        return msg.to_string();
    };
    let Some(end) = rest.find('`') else {
        return msg.to_string();
    };
    let key = &rest[..end];
    let expected: Vec<&str> = rest[end + 1..]
        .split('`')
        .enumerate()
        .filter(|(i, _)| i % 2 == 1)
        .map(|(_, s)| s)
        .collect();
    match closest(key, expected.iter().copied()) {
        Some(c) => format!("{msg}; did you mean `{c}`?"),
        None => msg.to_string(),
    }
}

/// `[site]`: where the survey is.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Site {
    /// Site name (used in report titles).
    pub name: String,
    /// Local NED frame origin latitude (WGS84), degrees.
    pub origin_lat_deg: f64,
    /// Local NED frame origin longitude (WGS84), degrees.
    pub origin_lon_deg: f64,
    /// Projected CRS for exported grids, e.g. `EPSG:32615`.
    pub crs: String,
}

/// `simulate = { scenario, session, seed }` in a session: generate the bundle.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimulateSpec {
    /// Built-in scenario name (`demo`, `monterrey`) or a path to a scenario TOML.
    pub scenario: String,
    /// Session name inside the scenario.
    pub session: String,
    /// RNG seed.
    #[serde(default = "default_seed")]
    pub seed: u64,
}

fn default_seed() -> u64 {
    1
}

/// One `[[sessions]]` entry.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Session {
    /// Session name: letters, digits, `-`, `_`, `.`; unique in the config.
    pub name: Spanned<String>,
    /// A survey bundle folder (relative to the config file).
    #[serde(default)]
    pub path: Option<Spanned<PathBuf>>,
    /// Generate the bundle with the simulator instead of reading `path`.
    #[serde(default)]
    pub simulate: Option<SimulateSpec>,
    /// Free label grouping sessions (e.g. `pre`, `post`); epochs order by first appearance.
    pub epoch: String,
}

impl Session {
    /// The session name.
    pub fn name(&self) -> &str {
        self.name.get_ref()
    }
}

pub use crate::change_pairs::{ChangePair, PAIR_SEPARATOR};

/// `[output]`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Output {
    /// Output folder (relative to the config file).
    pub dir: Spanned<PathBuf>,
}

/// The parsed, validated site configuration with paths resolved against the config folder.
#[derive(Debug, Clone)]
pub struct SiteConfig {
    /// `[site]`.
    pub site: Site,
    /// `[[sessions]]`, with `path` resolved.
    pub sessions: Vec<Session>,
    /// `[[changes]]`: the session pairs to difference (empty when absent).
    pub changes: Vec<ChangePair>,
    /// `[change] series = true`: the monitoring series over epochs is requested.
    pub series: bool,
    /// Resolved output folder.
    pub output_dir: PathBuf,
    /// The document it came from.
    pub doc: ConfigDoc,
}

impl SiteConfig {
    /// Parse and validate the common sections of `doc`.
    ///
    /// # Errors
    /// [`ConfigError::File`] when `[site]`, `[[sessions]]` or `[output]` is missing or the
    /// site origin is out of range; [`ConfigError::At`] (at the session's name) when a session
    /// name or epoch label is invalid or repeated, or a session gives both or neither of
    /// `path` and `simulate`; any error of [`ConfigDoc::section`] for a malformed section, and
    /// of the `[[changes]]` / `[change]` checks.
    pub fn from_doc(doc: &ConfigDoc) -> Result<Self, ConfigError> {
        let site: Site = doc
            .section("site")?
            .ok_or_else(|| missing_section(doc, "[site]"))?;
        check_origin(doc, &site)?;
        let sessions = read_sessions(doc)?;
        let output: Output = doc
            .section("output")?
            .ok_or_else(|| missing_section(doc, "[output]"))?;
        let output_dir = doc.base_dir().join(output.dir.get_ref());
        let changes = crate::change_pairs::change_pairs(doc, &sessions)?;
        Ok(SiteConfig {
            site,
            sessions,
            changes,
            series: crate::change_pairs::series_requested(doc)?,
            output_dir,
            doc: doc.clone(),
        })
    }

    /// Look a session up by name.
    pub fn session(&self, name: &str) -> Option<&Session> {
        self.sessions.iter().find(|s| s.name() == name)
    }

    /// Epoch labels in order of first appearance.
    pub fn epochs(&self) -> Vec<String> {
        crate::change_pairs::epochs_of(&self.sessions)
    }

    /// The sessions of epoch `epoch`, in config order.
    pub fn epoch_sessions(&self, epoch: &str) -> Vec<&Session> {
        crate::change_pairs::epoch_sessions(&self.sessions, epoch)
    }
}

/// The names of the common sections (stages add theirs).
pub const COMMON_SECTIONS: [&str; 4] = ["site", "sessions", "changes", "output"];

/// The error of a required section `what` (e.g. `[site]`) that `doc` lacks.
fn missing_section(doc: &ConfigDoc, what: &str) -> ConfigError {
    ConfigError::File {
        file: doc.path.clone(),
        message: format!("missing required section `{what}`; see docs/config.md"),
    }
}

/// `[site]`'s origin must be a latitude in [-90, 90]° and a longitude in [-180, 360]°.
fn check_origin(doc: &ConfigDoc, site: &Site) -> Result<(), ConfigError> {
    if !(-90.0..=90.0).contains(&site.origin_lat_deg)
        || !(-180.0..=360.0).contains(&site.origin_lon_deg)
    {
        return Err(ConfigError::File {
            file: doc.path.clone(),
            message: "[site] origin_lat_deg must be in [-90, 90] and origin_lon_deg in [-180, 360]"
                .into(),
        });
    }
    Ok(())
}

/// `[[sessions]]`, each checked by [`check_session`], with `path` resolved against the config
/// folder; at least one session.
fn read_sessions(doc: &ConfigDoc) -> Result<Vec<Session>, ConfigError> {
    let mut sessions: Vec<Session> = doc
        .section("sessions")?
        .ok_or_else(|| missing_section(doc, "[[sessions]]"))?;
    if sessions.is_empty() {
        return Err(missing_section(doc, "[[sessions]]"));
    }
    let base = doc.base_dir();
    let mut seen = std::collections::BTreeSet::new();
    for s in &mut sessions {
        check_session(doc, s, &mut seen)?;
        if let Some(p) = &mut s.path {
            let span = p.span();
            let resolved = base.join(p.get_ref());
            *p = Spanned::new(span, resolved);
        }
    }
    Ok(sessions)
}

/// One session's name (valid characters, not in `seen`, which it joins), epoch label and
/// source (exactly one of `path` and `simulate`); errors point at the session's name.
fn check_session(
    doc: &ConfigDoc,
    s: &Session,
    seen: &mut std::collections::BTreeSet<String>,
) -> Result<(), ConfigError> {
    let name = s.name.get_ref().clone();
    let at = s.name.span().start;
    if name.is_empty()
        || !name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
        || name.starts_with('.')
    {
        return Err(doc.error_at(
            at,
            format!(
                "session name `{name}` must be non-empty and use only letters, digits, '-', '_' and '.'"
            ),
        ));
    }
    if !seen.insert(name.clone()) {
        return Err(doc.error_at(at, format!("session name `{name}` is used twice")));
    }
    if !crate::change_pairs::is_path_safe(&s.epoch) {
        return Err(doc.error_at(
            at,
            format!(
                "session `{name}`: epoch label `{}` must be non-empty, use only letters, digits, '-', '_' and '.', and not contain `__` (it names the folder epochs/<epoch>/)",
                s.epoch
            ),
        ));
    }
    match (&s.path, &s.simulate) {
        (Some(_), Some(_)) => Err(doc.error_at(
            at,
            format!("session `{name}` gives both `path` and `simulate`; keep one"),
        )),
        (None, None) => Err(doc.error_at(
            at,
            format!(
                "session `{name}` needs `path` (a bundle folder) or `simulate = {{ scenario, session, seed }}`"
            ),
        )),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"
[site]
name = "t"
origin_lat_deg = 27.5
origin_lon_deg = -93.4
crs = "EPSG:32615"

[[sessions]]
name = "pre"
path = "b/pre"
epoch = "pre"

[output]
dir = "out"
"#;

    fn doc(t: &str) -> ConfigDoc {
        ConfigDoc::from_text(Path::new("/cfg/site.toml"), t)
    }

    #[test]
    fn parses_and_resolves() {
        let c = SiteConfig::from_doc(&doc(GOOD)).unwrap();
        assert_eq!(c.output_dir, PathBuf::from("/cfg/out"));
        assert_eq!(
            c.sessions[0].path.as_ref().unwrap().get_ref(),
            &PathBuf::from("/cfg/b/pre")
        );
    }

    #[test]
    fn unknown_key_has_line_and_suggestion() {
        let t = GOOD.replace("origin_lon_deg", "origin_lng_deg");
        let e = SiteConfig::from_doc(&doc(&t)).unwrap_err().to_string();
        assert!(e.starts_with("/cfg/site.toml:5:1:"), "{e}");
        assert!(e.contains("did you mean `origin_lon_deg`"), "{e}");
    }

    #[test]
    fn wrong_type_has_line() {
        let t = GOOD.replace("27.5", "\"north\"");
        let e = SiteConfig::from_doc(&doc(&t)).unwrap_err().to_string();
        assert!(e.contains(":4:"), "{e}");
    }

    #[test]
    fn missing_required() {
        let t = GOOD.replace("epoch = \"pre\"", "");
        let e = SiteConfig::from_doc(&doc(&t)).unwrap_err().to_string();
        assert!(e.contains("epoch"), "{e}");
        let e = SiteConfig::from_doc(&doc("[site]\nname='x'\n"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("origin_lat_deg"), "{e}");
    }

    #[test]
    fn top_level_unknown_section() {
        let t = format!("{GOOD}\n[outptu]\nx=1\n");
        let e = doc(&t)
            .check_top_level(&COMMON_SECTIONS)
            .unwrap_err()
            .to_string();
        assert!(e.contains("did you mean `output`"), "{e}");
        assert!(e.contains(":16:2:"), "{e}");
    }

    #[test]
    fn change_pairs_are_validated() {
        let two =
            format!("{GOOD}\n[[sessions]]\nname = \"post\"\npath = \"x\"\nepoch = \"post\"\n");
        let ok = format!("{two}\n[[changes]]\nfrom = \"pre\"\nto = \"post\"\n");
        let c = SiteConfig::from_doc(&doc(&ok)).unwrap();
        assert_eq!(c.changes.len(), 1);
        assert_eq!(c.changes[0].scope(), "pre__post");
        let bad = ok.replace("to = \"post\"", "to = \"psot\"");
        let e = SiteConfig::from_doc(&doc(&bad)).unwrap_err().to_string();
        assert!(e.contains("did you mean `post`"), "{e}");
        let same = ok.replace("to = \"post\"", "to = \"pre\"");
        let e = SiteConfig::from_doc(&doc(&same)).unwrap_err().to_string();
        assert!(e.contains("with itself"), "{e}");
        let twice = format!("{ok}\n[[changes]]\nfrom = \"pre\"\nto = \"post\"\n");
        let e = SiteConfig::from_doc(&doc(&twice)).unwrap_err().to_string();
        assert!(e.contains("twice"), "{e}");
        let extra = ok.replace("to = \"post\"", "to = \"post\"\nfrom_epch = \"pre\"");
        assert!(SiteConfig::from_doc(&doc(&extra)).is_err());
    }

    #[test]
    fn duplicate_session() {
        let t = format!("{GOOD}\n[[sessions]]\nname = \"pre\"\npath = \"x\"\nepoch = \"p\"\n");
        let e = SiteConfig::from_doc(&doc(&t)).unwrap_err().to_string();
        assert!(e.contains("used twice"), "{e}");
    }

    #[test]
    fn missing_section_names_the_file_and_the_section() {
        let e = missing_section(&doc(GOOD), "[output]").to_string();
        assert_eq!(
            e,
            "/cfg/site.toml: missing required section `[output]`; see docs/config.md"
        );
    }

    #[test]
    fn check_origin_bounds_latitude_and_longitude() {
        let d = doc(GOOD);
        let site: Site = d.section("site").unwrap().unwrap();
        assert!(check_origin(&d, &site).is_ok());
        for (lat, lon) in [
            (90.5, 0.0),
            (-90.5, 0.0),
            (0.0, -180.5),
            (0.0, 360.5),
            (f64::NAN, 0.0),
        ] {
            let bad = Site {
                origin_lat_deg: lat,
                origin_lon_deg: lon,
                ..site.clone()
            };
            let e = check_origin(&d, &bad).unwrap_err().to_string();
            assert!(
                e.contains("origin_lat_deg must be in [-90, 90]"),
                "{lat} {lon}: {e}"
            );
        }
        let edge = Site {
            origin_lat_deg: -90.0,
            origin_lon_deg: 360.0,
            ..site
        };
        assert!(check_origin(&d, &edge).is_ok());
    }

    #[test]
    fn check_session_rejects_bad_names_repeats_epochs_and_sources() {
        let sessions = |t: &str| -> (ConfigDoc, Vec<Session>) {
            let d = doc(t);
            let s = d.section("sessions").unwrap().unwrap();
            (d, s)
        };
        let (d, s) = sessions(GOOD);
        let mut seen = std::collections::BTreeSet::new();
        assert!(check_session(&d, &s[0], &mut seen).is_ok());
        assert!(seen.contains("pre"));
        let e = check_session(&d, &s[0], &mut seen).unwrap_err().to_string();
        assert!(
            e.contains("used twice") && e.starts_with("/cfg/site.toml:9:"),
            "{e}"
        );
        let cases = [
            (
                GOOD.replace("name = \"pre\"", "name = \".pre\""),
                "must be non-empty",
            ),
            (
                GOOD.replace("name = \"pre\"", "name = \"a b\""),
                "must be non-empty",
            ),
            (
                GOOD.replace("epoch = \"pre\"", "epoch = \"a__b\""),
                "epoch label",
            ),
            (
                GOOD.replace(
                    "path = \"b/pre\"",
                    "path = \"p\"\nsimulate = { scenario = \"s\", session = \"x\" }",
                ),
                "both `path` and `simulate`",
            ),
            (GOOD.replace("path = \"b/pre\"", ""), "needs `path`"),
        ];
        for (t, want) in cases {
            let (d, s) = sessions(&t);
            let e = check_session(&d, &s[0], &mut Default::default())
                .unwrap_err()
                .to_string();
            assert!(e.contains(want), "{want}: {e}");
        }
    }

    #[test]
    fn read_sessions_resolves_paths_and_needs_one_session() {
        let s = read_sessions(&doc(GOOD)).unwrap();
        assert_eq!(s.len(), 1);
        assert_eq!(
            s[0].path.as_ref().unwrap().get_ref(),
            &PathBuf::from("/cfg/b/pre")
        );
        let none = GOOD.replace(
            "[[sessions]]\nname = \"pre\"\npath = \"b/pre\"\nepoch = \"pre\"\n",
            "",
        );
        let e = read_sessions(&doc(&none)).unwrap_err().to_string();
        assert!(e.contains("missing required section `[[sessions]]`"), "{e}");
        let empty = format!("sessions = []\n{none}");
        let e = read_sessions(&doc(&empty)).unwrap_err().to_string();
        assert!(e.contains("missing required section `[[sessions]]`"), "{e}");
    }
}
