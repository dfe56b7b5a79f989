//! `[[changes]]`: the pairs of surfaces to difference, by session or by epoch, and the
//! monitoring series (`[change] series = true`) that adds every consecutive epoch pair and the
//! first-to-last pair.
//!
//! An entry is either `from`/`to` (session names) or `from_epoch`/`to_epoch` (epoch labels),
//! never both forms. Epochs are ordered by first appearance in `[[sessions]]`; the `change`
//! stage checks at run time that this is also the order of the epochs' first ping times (a
//! series in the wrong order fails with a message naming the epochs). The pair's scope and
//! output folder is `<from>__<to>` in both forms, so an epoch pair and a session pair with the
//! same names are refused as listed twice.

use crate::config::{ConfigDoc, ConfigError, Session, closest};
use serde::{Deserialize, Serialize};
use toml::Spanned;

/// What the two sides of a pair name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PairKind {
    /// Two sessions.
    Sessions,
    /// Two epochs (all sessions of each epoch gridded together).
    Epochs,
}

/// Where a pair comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PairOrigin {
    /// A `[[changes]]` entry.
    Listed,
    /// Added by `[change] series = true` (consecutive epochs, or first to last).
    Series,
}

/// One `[[changes]]` entry as written.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ChangeEntry {
    #[serde(default)]
    from: Option<Spanned<String>>,
    #[serde(default)]
    to: Option<Spanned<String>>,
    #[serde(default)]
    from_epoch: Option<Spanned<String>>,
    #[serde(default)]
    to_epoch: Option<Spanned<String>>,
}

/// A validated pair of surfaces to difference, `to` minus `from`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ChangePair {
    /// Sessions or epochs.
    pub kind: PairKind,
    /// The earlier session or epoch (the reference surface).
    pub from: Spanned<String>,
    /// The later session or epoch.
    pub to: Spanned<String>,
    /// Listed, or added by the series.
    pub origin: PairOrigin,
}

/// The separator between the two names of a change pair's scope (`<from>__<to>`).
pub const PAIR_SEPARATOR: &str = "__";

/// The scope of the change stage's monitoring-series node (no `__`, so never a pair).
pub const SERIES_SCOPE: &str = "series";

impl ChangePair {
    /// The earlier session's or epoch's name.
    pub fn from(&self) -> &str {
        self.from.get_ref()
    }

    /// The later session's or epoch's name.
    pub fn to(&self) -> &str {
        self.to.get_ref()
    }

    /// The pair's scope and output folder name, `<from>__<to>`.
    pub fn scope(&self) -> String {
        format!("{}{PAIR_SEPARATOR}{}", self.from(), self.to())
    }

    /// The sessions of each side, in config order: one each for a session pair, every
    /// session of the epoch for an epoch pair.
    pub fn sides<'a>(&self, sessions: &'a [Session]) -> [Vec<&'a Session>; 2] {
        let of = |name: &str| -> Vec<&'a Session> {
            match self.kind {
                PairKind::Sessions => sessions.iter().filter(|s| s.name() == name).collect(),
                PairKind::Epochs => epoch_sessions(sessions, name),
            }
        };
        [of(self.from()), of(self.to())]
    }

    /// Every session of both sides, `from`'s first.
    pub fn sessions<'a>(&self, sessions: &'a [Session]) -> Vec<&'a Session> {
        let [a, b] = self.sides(sessions);
        a.into_iter().chain(b).collect()
    }
}

/// Epoch labels in order of first appearance.
pub fn epochs_of(sessions: &[Session]) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for s in sessions {
        if !out.contains(&s.epoch) {
            out.push(s.epoch.clone());
        }
    }
    out
}

/// The sessions labelled `epoch`, in config order.
pub fn epoch_sessions<'a>(sessions: &'a [Session], epoch: &str) -> Vec<&'a Session> {
    sessions.iter().filter(|s| s.epoch == epoch).collect()
}

/// True when a label can be a folder name: letters, digits, `-`, `_`, `.`, not starting with
/// `.`, and without the pair separator.
pub fn is_path_safe(name: &str) -> bool {
    !name.is_empty()
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
        && !name.starts_with('.')
        && !name.contains(PAIR_SEPARATOR)
}

fn side(
    doc: &ConfigDoc,
    value: &Spanned<String>,
    what: &str,
    known: &[&str],
) -> Result<(), ConfigError> {
    let n = value.get_ref().as_str();
    if known.contains(&n) {
        return Ok(());
    }
    let hint = closest(n, known.iter().copied())
        .map(|c| format!("; did you mean `{c}`?"))
        .unwrap_or_default();
    let (list, msg) = if what == "session" {
        ("sessions", "is not in [[sessions]]")
    } else {
        ("epochs", "is the epoch of no session in [[sessions]]")
    };
    Err(doc.error_at(
        value.span().start,
        format!(
            "[[changes]] names {what} `{n}`, which {msg}{hint} ({list}: {})",
            known.join(", ")
        ),
    ))
}

/// One entry: exactly one form, both sides known, two different sides.
fn validate(
    doc: &ConfigDoc,
    entry: ChangeEntry,
    at: usize,
    sessions: &[Session],
) -> Result<ChangePair, ConfigError> {
    let names: Vec<&str> = sessions.iter().map(|s| s.name()).collect();
    let epochs = epochs_of(sessions);
    let epochs: Vec<&str> = epochs.iter().map(String::as_str).collect();
    let sessions_form = entry.from.is_some() || entry.to.is_some();
    let epochs_form = entry.from_epoch.is_some() || entry.to_epoch.is_some();
    let (kind, from, to) = match (
        sessions_form,
        epochs_form,
        entry.from,
        entry.to,
        entry.from_epoch,
        entry.to_epoch,
    ) {
        (true, true, ..) => {
            return Err(doc.error_at(
                at,
                "[[changes]] entry mixes `from`/`to` (sessions) with `from_epoch`/`to_epoch` (epochs); give exactly one form",
            ));
        }
        (_, _, Some(f), Some(t), None, None) => (PairKind::Sessions, f, t),
        (_, _, None, None, Some(f), Some(t)) => (PairKind::Epochs, f, t),
        (false, false, ..) => {
            return Err(doc.error_at(
                at,
                "[[changes]] entry needs `from` and `to` (session names) or `from_epoch` and `to_epoch` (epoch labels)",
            ));
        }
        (true, ..) => {
            return Err(doc.error_at(at, "[[changes]] entry needs both `from` and `to`"));
        }
        _ => {
            return Err(doc.error_at(
                at,
                "[[changes]] entry needs both `from_epoch` and `to_epoch`",
            ));
        }
    };
    let (what, known) = match kind {
        PairKind::Sessions => ("session", &names),
        PairKind::Epochs => ("epoch", &epochs),
    };
    side(doc, &from, what, known)?;
    side(doc, &to, what, known)?;
    if from.get_ref() == to.get_ref() {
        return Err(doc.error_at(
            to.span().start,
            format!(
                "[[changes]] compares {what} `{}` with itself",
                from.get_ref()
            ),
        ));
    }
    Ok(ChangePair {
        kind,
        from,
        to,
        origin: PairOrigin::Listed,
    })
}

/// The start offsets of the `[[changes]]` headers, in order (where an entry-level error points).
fn entry_offsets(doc: &ConfigDoc) -> Vec<usize> {
    let mut out = Vec::new();
    let mut offset = 0;
    for line in doc.text.split_inclusive('\n') {
        if line.trim_start().starts_with("[[changes]]") {
            out.push(offset + (line.len() - line.trim_start().len()));
        }
        offset += line.len();
    }
    out
}

/// `[change] series` as written (false when absent; a wrong type is the change stage's error).
///
/// # Errors
///
/// The errors of [`ConfigDoc::section`] when the document is not valid TOML.
pub fn series_requested(doc: &ConfigDoc) -> Result<bool, ConfigError> {
    let change: Option<toml::Value> = doc.section("change")?;
    Ok(change
        .and_then(|c| c.get("series").and_then(toml::Value::as_bool))
        .unwrap_or(false))
}

/// The series pairs: every consecutive epoch pair, then first to last (when there are ≥ 3).
fn series_pairs(epochs: &[String]) -> Vec<(String, String)> {
    let mut out: Vec<(String, String)> = epochs
        .windows(2)
        .map(|w| (w[0].clone(), w[1].clone()))
        .collect();
    if epochs.len() >= 3 {
        out.push((epochs[0].clone(), epochs[epochs.len() - 1].clone()));
    }
    out
}

/// Parse, validate and expand `[[changes]]` (and the series) against the sessions.
///
/// # Errors
///
/// [`ConfigError::At`] when a `[[changes]]` entry is malformed (unknown key, missing `from`
/// or `to`, unknown session or epoch, a pair with itself), when a pair is listed twice, or when a
/// listed session pair shares its folder with a series epoch pair; [`ConfigError::File`] when
/// `[change] series = true` but the sessions span fewer than two epochs; the errors of
/// [`ConfigDoc::section`] for invalid TOML.
pub fn change_pairs(doc: &ConfigDoc, sessions: &[Session]) -> Result<Vec<ChangePair>, ConfigError> {
    let entries: Vec<ChangeEntry> = doc.section("changes")?.unwrap_or_default();
    let offsets = entry_offsets(doc);
    let mut pairs = Vec::new();
    let mut seen = std::collections::BTreeSet::new();
    for (k, entry) in entries.into_iter().enumerate() {
        let at = offsets.get(k).copied().unwrap_or(0);
        let pair = validate(doc, entry, at, sessions)?;
        if !seen.insert(pair.scope()) {
            return Err(doc.error_at(
                pair.from.span().start,
                format!(
                    "[[changes]] lists `{}` → `{}` twice (session and epoch pairs share the folder changes/{})",
                    pair.from(),
                    pair.to(),
                    pair.scope()
                ),
            ));
        }
        pairs.push(pair);
    }
    if series_requested(doc)? {
        let epochs = epochs_of(sessions);
        if epochs.len() < 2 {
            return Err(ConfigError::File {
                file: doc.path.clone(),
                message: format!(
                    "[change] series = true needs sessions of at least two epochs (found only `{}`)",
                    epochs.join(", ")
                ),
            });
        }
        for (a, b) in series_pairs(&epochs) {
            let pair = ChangePair {
                kind: PairKind::Epochs,
                from: Spanned::new(0..0, a),
                to: Spanned::new(0..0, b),
                origin: PairOrigin::Series,
            };
            if let Some(listed) = pairs.iter().find(|p| p.scope() == pair.scope()) {
                if listed.kind != PairKind::Epochs {
                    return Err(doc.error_at(
                        listed.from.span().start,
                        format!(
                            "[[changes]] session pair `{}` → `{}` has the folder of the series' epoch pair changes/{}; rename the sessions or the epochs",
                            listed.from(),
                            listed.to(),
                            pair.scope()
                        ),
                    ));
                }
                continue;
            }
            pairs.push(pair);
        }
    }
    Ok(pairs)
}

/// True when some pair (listed or series) compares epochs.
pub fn any_epoch_pair(pairs: &[ChangePair]) -> bool {
    pairs.iter().any(|p| p.kind == PairKind::Epochs)
}

/// The series pairs of `pairs`, in order: consecutive pairs first, then first to last.
pub fn series_of(pairs: &[ChangePair], epochs: &[String]) -> Vec<ChangePair> {
    series_pairs(epochs)
        .into_iter()
        .filter_map(|(a, b)| {
            pairs
                .iter()
                .find(|p| p.kind == PairKind::Epochs && p.from() == a && p.to() == b)
                .cloned()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::SiteConfig;
    use std::path::Path;

    const SITE: &str = r#"[site]
name = "t"
origin_lat_deg = 27.5
origin_lon_deg = -93.4
crs = "EPSG:32615"

[[sessions]]
name = "a1"
path = "x"
epoch = "y2020"

[[sessions]]
name = "a2"
path = "x"
epoch = "y2020"

[[sessions]]
name = "b"
path = "x"
epoch = "y2021"

[[sessions]]
name = "c"
path = "x"
epoch = "y2022"

[output]
dir = "out"
"#;

    fn load(extra: &str) -> Result<SiteConfig, String> {
        let doc = ConfigDoc::from_text(Path::new("/cfg/site.toml"), &format!("{SITE}{extra}"));
        SiteConfig::from_doc(&doc).map_err(|e| e.to_string())
    }

    #[test]
    fn epoch_pairs_resolve_to_all_sessions_of_each_epoch() {
        let c = load("\n[[changes]]\nfrom_epoch = \"y2020\"\nto_epoch = \"y2022\"\n").unwrap();
        assert_eq!(c.changes.len(), 1);
        let p = &c.changes[0];
        assert_eq!(
            (p.kind, p.scope().as_str()),
            (PairKind::Epochs, "y2020__y2022")
        );
        let [f, t] = p.sides(&c.sessions);
        let names = |v: &[&Session]| v.iter().map(|s| s.name().to_string()).collect::<Vec<_>>();
        assert_eq!(names(&f), ["a1", "a2"]);
        assert_eq!(names(&t), ["c"]);
    }

    #[test]
    fn bad_epoch_entries_fail_with_line_and_column() {
        // Unknown epoch (with a suggestion), pointing at the value.
        let e = load("\n[[changes]]\nfrom_epoch = \"y2020\"\nto_epoch = \"y2032\"\n").unwrap_err();
        assert!(e.starts_with("/cfg/site.toml:32:12:"), "{e}");
        assert!(
            e.contains("epoch of no session") && e.contains("`y2022`"),
            "{e}"
        );
        // Both forms in one entry, pointing at the entry.
        let e =
            load("\n[[changes]]\nfrom = \"a1\"\nto = \"b\"\nfrom_epoch = \"y2020\"\n").unwrap_err();
        assert!(
            e.starts_with("/cfg/site.toml:30:1:") && e.contains("exactly one form"),
            "{e}"
        );
        // Half a form.
        let e = load("\n[[changes]]\nfrom_epoch = \"y2020\"\n").unwrap_err();
        assert!(e.contains("both `from_epoch` and `to_epoch`"), "{e}");
        let e = load("\n[[changes]]\n").unwrap_err();
        assert!(e.contains("needs `from` and `to`"), "{e}");
        // An epoch with itself.
        let e = load("\n[[changes]]\nfrom_epoch = \"y2021\"\nto_epoch = \"y2021\"\n").unwrap_err();
        assert!(e.contains("epoch `y2021` with itself"), "{e}");
        // Series with one epoch.
        let one = SITE.replace("y2021", "y2020").replace("y2022", "y2020");
        let doc = ConfigDoc::from_text(
            Path::new("/cfg/site.toml"),
            &format!("{one}\n[change]\nseries = true\n"),
        );
        let e = SiteConfig::from_doc(&doc).unwrap_err().to_string();
        assert!(e.contains("at least two epochs"), "{e}");
    }

    #[test]
    fn series_adds_consecutive_and_first_to_last_once() {
        let c = load(
            "\n[[changes]]\nfrom_epoch = \"y2020\"\nto_epoch = \"y2021\"\n\n[change]\nseries = true\n",
        )
        .unwrap();
        let scopes: Vec<(String, PairOrigin)> =
            c.changes.iter().map(|p| (p.scope(), p.origin)).collect();
        assert_eq!(
            scopes,
            [
                ("y2020__y2021".to_string(), PairOrigin::Listed),
                ("y2021__y2022".to_string(), PairOrigin::Series),
                ("y2020__y2022".to_string(), PairOrigin::Series),
            ]
        );
        let epochs = epochs_of(&c.sessions);
        let s: Vec<String> = series_of(&c.changes, &epochs)
            .iter()
            .map(|p| p.scope())
            .collect();
        assert_eq!(s, ["y2020__y2021", "y2021__y2022", "y2020__y2022"]);
        // A session pair in a series pair's folder is refused.
        let clash = SITE
            .replace("name = \"a1\"", "name = \"y2021\"")
            .replace("name = \"c\"", "name = \"y2022\"");
        let doc = ConfigDoc::from_text(
            Path::new("/cfg/site.toml"),
            &format!(
                "{clash}\n[[changes]]\nfrom = \"y2021\"\nto = \"y2022\"\n\n[change]\nseries = true\n"
            ),
        );
        let e = SiteConfig::from_doc(&doc).unwrap_err().to_string();
        assert!(e.contains("folder of the series"), "{e}");
    }

    #[test]
    fn path_safety() {
        for ok in ["pre", "y2020", "pre-2013.a"] {
            assert!(is_path_safe(ok), "{ok}");
        }
        for bad in ["", ".x", "a/b", "a b", "a__b", "é"] {
            assert!(!is_path_safe(bad), "{bad}");
        }
    }
}
