//! Declared allowed values of parameters, and the one checker that applies them.
//!
//! Every [`ParamDoc`] carries an [`Allowed`]. After a stage's section is resolved (defaults
//! filled), [`check_section`] looks each documented key up in the resolved JSON (dotted keys
//! for nested tables, arrays element by element) and reports the first value outside its range
//! at the key's `file:line:column` in the user's config, naming the key, the value and the
//! range. Cross-field rules (`min < max`, odd window sizes, ...) stay in the stages.

use crate::config::{ConfigDoc, ConfigError};
use crate::stage::ParamDoc;
use serde_json::Value;
use std::fmt;
use toml::de::{DeTable, DeValue};

/// One end of a numeric range.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Bound {
    /// The end value is allowed.
    Closed(f64),
    /// The end value is excluded.
    Open(f64),
}

impl Bound {
    fn value(self) -> f64 {
        match self {
            Bound::Closed(v) | Bound::Open(v) => v,
        }
    }
    fn allows_above(self, x: f64) -> bool {
        match self {
            Bound::Closed(v) => x >= v,
            Bound::Open(v) => x > v,
        }
    }
    fn allows_below(self, x: f64) -> bool {
        match self {
            Bound::Closed(v) => x <= v,
            Bound::Open(v) => x < v,
        }
    }
}

/// The values a parameter may take.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Allowed {
    /// A finite number between two bounds.
    Number {
        /// Lower end.
        min: Bound,
        /// Upper end.
        max: Bound,
    },
    /// A whole number in `[min, max]`.
    Integer {
        /// Smallest allowed.
        min: u64,
        /// Largest allowed.
        max: u64,
    },
    /// `true` or `false`.
    Bool,
    /// One of a fixed set of strings.
    OneOf(&'static [&'static str]),
    /// Any string (a name or a path checked where it is used).
    Text,
}

impl Allowed {
    /// `[min, max]`.
    pub const fn closed(min: f64, max: f64) -> Allowed {
        Allowed::Number {
            min: Bound::Closed(min),
            max: Bound::Closed(max),
        }
    }
    /// `(0, max]`: a positive number up to `max`.
    pub const fn positive(max: f64) -> Allowed {
        Allowed::Number {
            min: Bound::Open(0.0),
            max: Bound::Closed(max),
        }
    }
    /// `(min, max)`.
    pub const fn open(min: f64, max: f64) -> Allowed {
        Allowed::Number {
            min: Bound::Open(min),
            max: Bound::Open(max),
        }
    }
    /// A probability in the open interval `(0, 1)`.
    pub const PROBABILITY: Allowed = Allowed::open(0.0, 1.0);
    /// A whole number in `[min, max]`.
    pub const fn count(min: u64, max: u64) -> Allowed {
        Allowed::Integer { min, max }
    }

    /// Whether a (non-array) JSON value is allowed.
    pub fn admits(&self, v: &Value) -> bool {
        match (self, v) {
            (Allowed::Number { min, max }, Value::Number(n)) => n
                .as_f64()
                .is_some_and(|x| x.is_finite() && min.allows_above(x) && max.allows_below(x)),
            (Allowed::Integer { min, max }, Value::Number(n)) => {
                n.as_u64().is_some_and(|x| (*min..=*max).contains(&x))
            }
            (Allowed::Bool, Value::Bool(_)) | (Allowed::Text, Value::String(_)) => true,
            (Allowed::OneOf(set), Value::String(s)) => set.contains(&s.as_str()),
            _ => false,
        }
    }

    /// Short form for the docs' "allowed" column, e.g. `(0, 50]`, `integer 1–100`.
    pub fn short(&self) -> String {
        match self {
            Allowed::Number { min, max } => interval(*min, *max),
            Allowed::Integer { min, max } => format!("integer {min}–{max}"),
            Allowed::Bool => "true, false".into(),
            Allowed::OneOf(set) => set.join(", "),
            Allowed::Text => "any text".into(),
        }
    }
}

fn interval(min: Bound, max: Bound) -> String {
    let l = if matches!(min, Bound::Open(_)) {
        '('
    } else {
        '['
    };
    let r = if matches!(max, Bound::Open(_)) {
        ')'
    } else {
        ']'
    };
    format!("{l}{}, {}{r}", min.value(), max.value())
}

impl fmt::Display for Allowed {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Allowed::Number { min, max } => {
                write!(f, "must be a number in {}", interval(*min, *max))
            }
            Allowed::Integer { min, max } => write!(f, "must be a whole number in [{min}, {max}]"),
            Allowed::Bool => write!(f, "must be true or false"),
            Allowed::OneOf(set) => {
                let q: Vec<String> = set.iter().map(|s| format!("\"{s}\"")).collect();
                write!(f, "must be one of {}", q.join(", "))
            }
            Allowed::Text => write!(f, "must be a string"),
        }
    }
}

/// A value outside its allowed range: the dotted key, the array index (if an element), the
/// value as written and the rule.
#[derive(Debug, Clone, PartialEq)]
pub struct RangeViolation {
    /// Dotted key.
    pub key: &'static str,
    /// Index of the offending array element.
    pub index: Option<usize>,
    /// The value (JSON text; `null` for NaN and infinities, which JSON cannot hold).
    pub value: String,
    /// The rule it breaks.
    pub allowed: Allowed,
    /// The key's unit ("" for none).
    pub unit: &'static str,
}

impl RangeViolation {
    /// `key = value: must be ... unit` (the key relative to its table).
    fn describe(&self, leaf: &str) -> String {
        let index = self.index.map(|i| format!("[{i}]")).unwrap_or_default();
        let unit = match (&self.allowed, self.unit) {
            (Allowed::Number { .. }, u) if !u.is_empty() => format!(" {u}"),
            _ => String::new(),
        };
        let value = if self.value == "null" {
            "a non-finite number".to_string()
        } else {
            self.value.clone()
        };
        format!("{leaf}{index} = {value}: {}{unit}", self.allowed)
    }
}

impl fmt::Display for RangeViolation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.describe(self.key))
    }
}

/// The resolved value of a dotted key; `None` when the path does not exist.
fn lookup<'v>(resolved: &'v Value, dotted: &str) -> Option<&'v Value> {
    dotted.split('.').try_fold(resolved, |v, k| v.get(k))
}

/// The first documented value of `resolved` outside its allowed range. A `null` value (what
/// NaN or an infinity becomes in JSON) violates numeric ranges when `present(key)` says the
/// user wrote the key; otherwise it is an unset optional and passes.
fn first_violation(
    docs: &[ParamDoc],
    resolved: &Value,
    present: &dyn Fn(&str) -> bool,
) -> Option<RangeViolation> {
    for d in docs {
        let Some(v) = lookup(resolved, d.key) else {
            continue;
        };
        let numeric = matches!(d.allowed, Allowed::Number { .. } | Allowed::Integer { .. });
        let bad = |index: Option<usize>, x: &Value| RangeViolation {
            key: d.key,
            index,
            value: x.to_string(),
            allowed: d.allowed,
            unit: d.unit,
        };
        match v {
            Value::Null if numeric && present(d.key) => return Some(bad(None, v)),
            Value::Null => {}
            Value::Array(items) => {
                if let Some((i, x)) = items.iter().enumerate().find(|(_, x)| !d.allowed.admits(x)) {
                    return Some(bad(Some(i), x));
                }
            }
            other if !d.allowed.admits(other) => return Some(bad(None, other)),
            _ => {}
        }
    }
    None
}

/// Check resolved values against their docs without a config file (library entry points that
/// take parameters from code); the message names the key, the value and the range.
///
/// # Errors
///
/// The first [`RangeViolation`]: a value of `resolved` outside the range its [`ParamDoc`]
/// allows.
pub fn check_values(docs: &[ParamDoc], resolved: &Value) -> Result<(), RangeViolation> {
    match first_violation(docs, resolved, &|_| true) {
        Some(v) => Err(v),
        None => Ok(()),
    }
}

/// [`check_values`] on typed parameters, for a stage's own `check()` (the message names the
/// key, the value and the range).
///
/// # Errors
///
/// A message when `p` cannot be serialised to JSON, or naming the first value outside its
/// range ([`check_values`]).
pub fn check_typed<P: serde::Serialize>(docs: &[ParamDoc], p: &P) -> Result<(), String> {
    let v = serde_json::to_value(p).map_err(|e| e.to_string())?;
    check_values(docs, &v).map_err(|e| e.to_string())
}

/// Byte offsets in the config text of a key of `section` (dotted), its value and its array
/// elements.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct KeyLocation {
    /// Where the key itself starts.
    pub key: usize,
    /// The value's byte range.
    pub value: std::ops::Range<usize>,
    /// Each element's byte range, when the value is an array.
    pub elements: Vec<std::ops::Range<usize>>,
}

/// Locate `section.dotted` in the document (header tables, dotted keys and inline tables
/// alike); `None` when the user did not write it.
pub fn locate(doc: &ConfigDoc, section: &str, dotted: &str) -> Option<KeyLocation> {
    let table = DeTable::parse(&doc.text).ok()?;
    let mut current: &DeTable<'_> = table.get_ref();
    let path: Vec<&str> = std::iter::once(section).chain(dotted.split('.')).collect();
    let (last, parents) = path.split_last()?;
    for name in parents {
        let (_, v) = current.iter().find(|(k, _)| k.get_ref() == name)?;
        match v.get_ref() {
            DeValue::Table(t) => current = t,
            _ => return None,
        }
    }
    let (k, v) = current.iter().find(|(k, _)| k.get_ref() == last)?;
    let elements = match v.get_ref() {
        DeValue::Array(a) => a.iter().map(|e| e.span()).collect(),
        _ => Vec::new(),
    };
    Some(KeyLocation {
        key: k.span().start,
        value: v.span(),
        elements,
    })
}

/// Check the resolved parameters of `section` against `docs`; the first value outside its
/// range is an error at the key's (or array element's) `file:line:column`, e.g.
/// `seachange.toml:14:1: [slam.registration] search_radius_m = 5000: must be a number in
/// (0, 50] m`.
///
/// # Errors
///
/// [`ConfigError::At`] at the key (or array element) of the first value outside its
/// documented range; [`ConfigError::File`] when that value is a default the user did not write
/// (a bug to report).
pub fn check_section(
    doc: &ConfigDoc,
    section: &str,
    docs: &[ParamDoc],
    resolved: &Value,
) -> Result<(), ConfigError> {
    let present = |key: &str| locate(doc, section, key).is_some();
    let Some(mut v) = first_violation(docs, resolved, &present) else {
        return Ok(());
    };
    let at = locate(doc, section, v.key);
    // Quote the value as the user wrote it (`5000`, not the resolved `5000.0`).
    let written = at.as_ref().and_then(|at| match v.index {
        Some(i) => at.elements.get(i).cloned(),
        None => Some(at.value.clone()),
    });
    if let Some(text) = written.as_ref().and_then(|r| doc.text.get(r.clone())) {
        v.value = text.trim().to_string();
    }
    let (table, leaf) = match v.key.rsplit_once('.') {
        Some((parent, leaf)) => (format!("{section}.{parent}"), leaf),
        None => (section.to_string(), v.key),
    };
    let message = format!("[{table}] {}", v.describe(leaf));
    Err(match at {
        Some(at) => {
            let offset = match (v.index, written) {
                (Some(_), Some(r)) => r.start,
                _ => at.key,
            };
            doc.error_at(offset, message)
        }
        None => ConfigError::File {
            file: doc.path.clone(),
            message: format!("{message} (a default; report this)"),
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;
    use std::path::Path;

    const DOCS: &[ParamDoc] = &[
        ParamDoc {
            key: "registration.search_radius_m",
            unit: "m",
            help: "",
            allowed: Allowed::positive(50.0),
        },
        ParamDoc {
            key: "levels",
            unit: "",
            help: "",
            allowed: Allowed::count(1, 6),
        },
        ParamDoc {
            key: "scales_m",
            unit: "m",
            help: "",
            allowed: Allowed::closed(0.05, 20.0),
        },
        ParamDoc {
            key: "kernel",
            unit: "",
            help: "",
            allowed: Allowed::OneOf(&["cauchy", "huber"]),
        },
        ParamDoc {
            key: "p",
            unit: "",
            help: "",
            allowed: Allowed::PROBABILITY,
        },
    ];

    fn resolved(radius: f64) -> Value {
        json!({"registration": {"search_radius_m": radius}, "levels": 3,
               "scales_m": [0.25, 0.5], "kernel": "cauchy", "p": 0.5})
    }

    fn doc(text: &str) -> ConfigDoc {
        ConfigDoc::from_text(Path::new("seachange.toml"), text)
    }

    #[test]
    fn admits_bounds() {
        assert!(Allowed::positive(50.0).admits(&json!(50.0)));
        assert!(!Allowed::positive(50.0).admits(&json!(0.0)));
        assert!(!Allowed::positive(50.0).admits(&json!(50.000001)));
        assert!(Allowed::closed(0.0, 1.0).admits(&json!(0)));
        assert!(!Allowed::PROBABILITY.admits(&json!(1.0)));
        assert!(Allowed::count(1, 6).admits(&json!(6)));
        assert!(!Allowed::count(1, 6).admits(&json!(7)));
        assert!(!Allowed::count(1, 6).admits(&json!(2.5)));
        assert!(!Allowed::Bool.admits(&json!(1)));
        assert!(!Allowed::OneOf(&["a"]).admits(&json!("b")));
        assert!(!Allowed::positive(1.0).admits(&Value::Null));
    }

    #[test]
    fn nested_key_is_located() {
        let text = "[slam]\nlevels = 3\n\n[slam.registration]\nsearch_radius_m = 5000\n";
        let e = check_section(&doc(text), "slam", DOCS, &resolved(5000.0))
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "seachange.toml:5:1: [slam.registration] search_radius_m = 5000: must be a number in (0, 50] m"
        );
        let inline = "[slam]\nregistration = { search_radius_m = -1.0 }\n";
        let e = check_section(&doc(inline), "slam", DOCS, &resolved(-1.0))
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("seachange.toml:2:18:"), "{e}");
        let dotted = "[slam]\n\n  registration.search_radius_m = 0.0\n";
        let e = check_section(&doc(dotted), "slam", DOCS, &resolved(0.0))
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("seachange.toml:3:16:"), "{e}");
        assert!(check_section(&doc(text), "slam", DOCS, &resolved(3.0)).is_ok());
    }

    #[test]
    fn array_elements_and_strings() {
        let text = "[x]\nscales_m = [0.25, 30.0]\nkernel = \"cauchy\"\n";
        let mut v = resolved(1.0);
        v["scales_m"] = json!([0.25, 30.0]);
        let e = check_section(&doc(text), "x", DOCS, &v)
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("seachange.toml:2:19:"), "{e}");
        assert!(e.contains("scales_m[1] = 30.0:"), "{e}");
        let mut v = resolved(1.0);
        v["kernel"] = json!("tukey");
        let text = text.replace("cauchy", "tukey");
        let e = check_section(&doc(&text), "x", DOCS, &v)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains(
                "seachange.toml:3:1: [x] kernel = \"tukey\": must be one of \"cauchy\", \"huber\""
            ),
            "{e}"
        );
    }

    #[test]
    fn non_finite_is_rejected_where_written() {
        let text = "[x]\np = nan\n";
        let mut v = resolved(1.0);
        v["p"] = Value::Null;
        let e = check_section(&doc(text), "x", DOCS, &v)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains(":2:1: [x] p = nan: must be a number in (0, 1)"),
            "{e}"
        );
        // Absent and null: an unset optional.
        assert!(check_section(&doc("[x]\n"), "x", DOCS, &v).is_ok());
    }

    #[test]
    fn values_without_a_file() {
        let e = check_values(DOCS, &resolved(60.0)).unwrap_err();
        assert_eq!(e.key, "registration.search_radius_m");
        assert!(
            e.to_string()
                .contains("60.0: must be a number in (0, 50] m")
        );
        assert!(check_values(DOCS, &resolved(2.0)).is_ok());
    }

    #[test]
    fn short_forms() {
        assert_eq!(Allowed::positive(50.0).short(), "(0, 50]");
        assert_eq!(Allowed::PROBABILITY.short(), "(0, 1)");
        assert_eq!(Allowed::count(1, 100).short(), "integer 1–100");
        assert_eq!(Allowed::OneOf(&["a", "b"]).short(), "a, b");
    }
}
