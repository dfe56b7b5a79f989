//! Why a node would run: compare its key inputs with those of its last run.

use crate::cache::KeyInputs;

/// The decision for one node.
#[derive(Debug, Clone, PartialEq)]
pub enum Why {
    /// A finished artifact with this key exists.
    Cached,
    /// Never run with this stage and scope.
    New,
    /// Forced with `--force`.
    Forced,
    /// The stage version changed.
    VersionBumped {
        /// Previous version.
        from: u32,
        /// Current version.
        to: u32,
    },
    /// Workspace crates whose code (or locked dependencies) changed.
    CodeChanged(Vec<String>),
    /// The cached artifact's files do not match its manifest (edited, truncated or deleted).
    Corrupt(String),
    /// Parameter keys whose values changed.
    ParamChanged(Vec<String>),
    /// Input files whose content changed (or that appeared / disappeared).
    InputChanged(Vec<String>),
    /// Upstream nodes whose results changed.
    UpstreamChanged(Vec<String>),
    /// Site or session settings changed.
    ContextChanged,
    /// Same inputs as last time but the artifact is missing (deleted or interrupted run).
    ArtifactMissing,
}

impl Why {
    /// True when the node must run.
    pub fn runs(&self) -> bool {
        !matches!(self, Why::Cached)
    }
}

impl std::fmt::Display for Why {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Why::Cached => write!(f, "cached"),
            Why::New => write!(f, "new"),
            Why::Forced => write!(f, "forced"),
            Why::VersionBumped { from, to } => write!(f, "version bumped ({from} → {to})"),
            Why::CodeChanged(k) => write!(f, "code changed: {}", k.join(", ")),
            Why::Corrupt(m) => write!(f, "cached artifact corrupt ({m}); recomputing"),
            Why::ParamChanged(k) => write!(f, "param changed: {}", k.join(", ")),
            Why::InputChanged(k) => write!(f, "input changed: {}", k.join(", ")),
            Why::UpstreamChanged(k) => write!(f, "upstream changed: {}", k.join(", ")),
            Why::ContextChanged => write!(f, "site or session settings changed"),
            Why::ArtifactMissing => write!(f, "artifact missing (deleted or interrupted)"),
        }
    }
}

/// Dotted keys whose values differ between two JSON values.
pub fn changed_keys(a: &serde_json::Value, b: &serde_json::Value, prefix: &str) -> Vec<String> {
    use serde_json::Value;
    match (a, b) {
        (Value::Object(ma), Value::Object(mb)) => {
            let mut keys: Vec<&String> = ma.keys().chain(mb.keys()).collect();
            keys.sort();
            keys.dedup();
            let mut out = Vec::new();
            for k in keys {
                let p = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                match (ma.get(k), mb.get(k)) {
                    (Some(x), Some(y)) => out.extend(changed_keys(x, y, &p)),
                    _ => out.push(p),
                }
            }
            out
        }
        _ if a == b => Vec::new(),
        _ => vec![if prefix.is_empty() {
            "(all)".to_string()
        } else {
            prefix.to_string()
        }],
    }
}

/// Keys whose values differ between two maps, or that are in only one, sorted.
fn changed_map_keys(
    a: &std::collections::BTreeMap<String, String>,
    b: &std::collections::BTreeMap<String, String>,
) -> Vec<String> {
    let mut out: Vec<String> = b
        .iter()
        .filter(|(k, v)| a.get(*k) != Some(v))
        .map(|(k, _)| k.clone())
        .chain(a.keys().filter(|k| !b.contains_key(*k)).cloned())
        .collect();
    out.sort();
    out.dedup();
    out
}

/// Explain why `now` differs from `before` (the last run), most specific reason first.
pub fn explain(before: Option<&KeyInputs>, now: &KeyInputs) -> Why {
    let Some(b) = before else {
        return Why::New;
    };
    if b.version != now.version {
        return Why::VersionBumped {
            from: b.version,
            to: now.version,
        };
    }
    let code = changed_map_keys(&b.code, &now.code);
    if !code.is_empty() {
        return Why::CodeChanged(code);
    }
    let params = changed_keys(&b.params, &now.params, "");
    if !params.is_empty() {
        return Why::ParamChanged(params);
    }
    let files = changed_map_keys(&b.files, &now.files);
    if !files.is_empty() {
        return Why::InputChanged(files);
    }
    let ups = changed_map_keys(&b.inputs, &now.inputs);
    if !ups.is_empty() {
        return Why::UpstreamChanged(ups);
    }
    if b.context != now.context {
        return Why::ContextChanged;
    }
    Why::ArtifactMissing
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;

    fn ki() -> KeyInputs {
        KeyInputs {
            stage: "s".into(),
            version: 1,
            code: BTreeMap::from([("seachange-grid".to_string(), "c1".to_string())]),
            params: serde_json::json!({"cell_m": 0.05, "sub": {"a": 1}}),
            context: "{}".into(),
            inputs: BTreeMap::new(),
            files: BTreeMap::from([("b/nav.csv".to_string(), "h1".to_string())]),
        }
    }

    #[test]
    fn names_changed_param_and_file() {
        let a = ki();
        let mut b = ki();
        b.params["sub"]["a"] = serde_json::json!(2);
        assert_eq!(
            explain(Some(&a), &b),
            Why::ParamChanged(vec!["sub.a".into()])
        );
        let mut c = ki();
        c.files.insert("b/nav.csv".into(), "h2".into());
        assert_eq!(
            explain(Some(&a), &c),
            Why::InputChanged(vec!["b/nav.csv".into()])
        );
        let mut e = ki();
        e.code.insert("seachange-grid".into(), "c2".into());
        assert_eq!(
            explain(Some(&a), &e).to_string(),
            "code changed: seachange-grid"
        );
        let mut d = ki();
        d.version = 2;
        assert_eq!(explain(Some(&a), &d).to_string(), "version bumped (1 → 2)");
        assert_eq!(explain(None, &a), Why::New);
        assert_eq!(explain(Some(&a), &a), Why::ArtifactMissing);
    }
}
