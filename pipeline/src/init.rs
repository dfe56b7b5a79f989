//! `seachange init`: a commented config template listing every key with its default and unit.

use seachange_core::stage::{ParamDoc, Stage};
use serde_json::Value;

/// Documentation of the common sections' keys: (section, key, unit, help, example value).
pub const COMMON_KEYS: &[(&str, &str, &str, &str, &str)] = &[
    (
        "site",
        "name",
        "",
        "site name, used in report titles",
        "\"my-site\"",
    ),
    (
        "site",
        "origin_lat_deg",
        "deg",
        "local NED frame origin latitude (WGS84)",
        "27.52",
    ),
    (
        "site",
        "origin_lon_deg",
        "deg",
        "local NED frame origin longitude (WGS84)",
        "-93.47",
    ),
    (
        "site",
        "crs",
        "",
        "projected CRS of exported grids (EPSG code)",
        "\"EPSG:32615\"",
    ),
    (
        "sessions",
        "name",
        "",
        "session name: letters, digits, - _ . (unique)",
        "\"pre\"",
    ),
    (
        "sessions",
        "path",
        "",
        "survey bundle folder, relative to this file (or use simulate)",
        "\"bundles/pre\"",
    ),
    (
        "sessions",
        "simulate",
        "",
        "generate the bundle: { scenario = \"demo\", session = \"pre-large\", seed = 1 } (instead of path)",
        "",
    ),
    (
        "sessions",
        "epoch",
        "",
        "free label grouping and ordering sessions (e.g. pre, post)",
        "\"pre\"",
    ),
    (
        "output",
        "dir",
        "",
        "output folder, relative to this file",
        "\"reports/my-site\"",
    ),
];

/// `[[changes]]`, commented out (its values name sessions or epochs of the config).
const CHANGES_TEMPLATE: &str = "\
# [[changes]]              # one entry per pair to difference (to − from), exactly one form:
# from = \"pre\"            #   two session names,
# to = \"post\"
# from_epoch = \"pre\"      #   or two epoch labels (all sessions of each epoch gridded together)
# to_epoch = \"post\"
# ([change] series = true adds every consecutive epoch pair and the first-to-last pair.)

";

fn toml_scalar(v: &Value) -> Option<String> {
    match v {
        Value::Bool(b) => Some(b.to_string()),
        Value::Number(n) => {
            let s = n.to_string();
            // TOML floats need a fractional part or exponent to stay floats.
            if n.is_f64() && !s.contains(['.', 'e', 'E']) {
                Some(format!("{s}.0"))
            } else {
                Some(s)
            }
        }
        Value::String(s) => Some(format!("{s:?}")),
        Value::Array(a) => {
            let items: Option<Vec<String>> = a.iter().map(toml_scalar).collect();
            items.map(|i| format!("[{}]", i.join(", ")))
        }
        Value::Null | Value::Object(_) => None,
    }
}

fn doc_for<'a>(docs: &'a [ParamDoc], key: &str) -> Option<&'a ParamDoc> {
    docs.iter().find(|d| d.key == key)
}

fn comment(doc: Option<&ParamDoc>) -> String {
    match doc {
        Some(d) if !d.unit.is_empty() => {
            format!("  # {}, {} — {}", d.unit, d.allowed.short(), d.help)
        }
        Some(d) => format!("  # {} — {}", d.allowed.short(), d.help),
        None => String::new(),
    }
}

fn emit_table(
    out: &mut String,
    header: &str,
    prefix: &str,
    map: &serde_json::Map<String, Value>,
    docs: &[ParamDoc],
) {
    out.push_str(&format!("[{header}]\n"));
    let mut nested = Vec::new();
    for (k, v) in map {
        let dotted = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        match v {
            Value::Object(m) => nested.push((k.clone(), dotted, m)),
            Value::Null => out.push_str(&format!(
                "# {k} = (unset){}\n",
                comment(doc_for(docs, &dotted))
            )),
            other => match toml_scalar(other) {
                Some(s) => out.push_str(&format!("{k} = {s}{}\n", comment(doc_for(docs, &dotted)))),
                None => out.push_str(&format!("# {k}: see docs/config.md\n")),
            },
        }
    }
    out.push('\n');
    for (k, dotted, m) in nested {
        emit_table(out, &format!("{header}.{k}"), &dotted, m, docs);
    }
}

/// The template text for these stages.
pub fn template(stages: &[Box<dyn Stage>]) -> String {
    let mut out = String::new();
    out.push_str("# seachange configuration. Every key is listed with its default and unit;\n");
    out.push_str(
        "# relative paths resolve against this file's folder. Reference: docs/config.md\n\n",
    );
    for section in ["site", "sessions", "output"] {
        if section == "output" {
            out.push_str(CHANGES_TEMPLATE);
        }
        if section == "sessions" {
            out.push_str("[[sessions]]\n");
        } else {
            out.push_str(&format!("[{section}]\n"));
        }
        for (s, k, unit, help, example) in COMMON_KEYS {
            if *s != section {
                continue;
            }
            let unit = if unit.is_empty() {
                String::new()
            } else {
                format!("{unit} — ")
            };
            if example.is_empty() {
                out.push_str(&format!("# {k} = ...  # {unit}{help}\n"));
            } else {
                out.push_str(&format!("{k} = {example}  # {unit}{help}\n"));
            }
        }
        out.push('\n');
    }
    for st in stages {
        let (Some(section), Value::Object(map)) = (st.section(), st.default_params()) else {
            continue;
        };
        out.push_str(&format!("# {} (stage `{}`)\n", st.about(), st.name()));
        emit_table(&mut out, section, "", &map, st.param_docs());
    }
    out
}

/// Every documented key as (section, dotted key), for the docs test.
pub fn all_keys(stages: &[Box<dyn Stage>]) -> Vec<(String, String)> {
    fn walk(prefix: &str, v: &Value, out: &mut Vec<String>) {
        if let Value::Object(m) = v {
            for (k, v) in m {
                let dotted = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                if v.is_object() {
                    walk(&dotted, v, out);
                } else {
                    out.push(dotted);
                }
            }
        }
    }
    let mut keys: Vec<(String, String)> = COMMON_KEYS
        .iter()
        .map(|(s, k, ..)| (s.to_string(), k.to_string()))
        .collect();
    for st in stages {
        if let Some(sec) = st.section() {
            let mut ks = Vec::new();
            walk("", &st.default_params(), &mut ks);
            keys.extend(ks.into_iter().map(|k| (sec.to_string(), k)));
        }
    }
    keys
}

/// Markdown reference tables of every stage section (key, unit, default, allowed values,
/// meaning), as kept in
/// docs/config.md between the `<!-- stage-sections -->` markers.
pub fn markdown_reference(stages: &[Box<dyn Stage>]) -> String {
    fn walk(prefix: &str, v: &Value, out: &mut Vec<(String, Value)>) {
        if let Value::Object(m) = v {
            for (k, v) in m {
                let dotted = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                if v.is_object() {
                    walk(&dotted, v, out);
                } else {
                    out.push((dotted, v.clone()));
                }
            }
        }
    }
    let mut md = String::new();
    for st in stages {
        let Some(section) = st.section() else {
            continue;
        };
        md.push_str(&format!(
            "## `[{section}]` (optional)\n\n{} — stage `{}`.\n\n| key | unit | default | allowed | meaning |\n|---|---|---|---|---|\n",
            st.about(),
            st.name()
        ));
        let mut keys = Vec::new();
        walk("", &st.default_params(), &mut keys);
        for (k, v) in keys {
            let d = doc_for(st.param_docs(), &k);
            let default = match &v {
                Value::Null => "unset".to_string(),
                other => toml_scalar(other).unwrap_or_else(|| other.to_string()),
            };
            let allowed = match d {
                Some(d) if v.is_array() => format!("each {}", d.allowed.short()),
                Some(d) => d.allowed.short(),
                None => String::new(),
            };
            md.push_str(&format!(
                "| `{k}` | {} | `{}` | {} | {} |\n",
                d.map(|d| d.unit).unwrap_or(""),
                default.replace('|', "\\|"),
                allowed.replace('|', "\\|"),
                d.map(|d| d.help).unwrap_or("").replace('|', "\\|")
            ));
        }
        md.push('\n');
    }
    md
}
