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
    let params = changed_keys(&b.params, &now.params, "");
    if !params.is_empty() {
        return Why::ParamChanged(params);
    }
    let mut files: Vec<String> = now
        .files
        .iter()
        .filter(|(k, v)| b.files.get(*k) != Some(v))
        .map(|(k, _)| k.clone())
        .collect();
    files.extend(
        b.files
            .keys()
            .filter(|k| !now.files.contains_key(*k))
            .cloned(),
    );
    if !files.is_empty() {
        files.sort();
        return Why::InputChanged(files);
    }
    let mut ups: Vec<String> = now
        .inputs
        .iter()
        .filter(|(k, v)| b.inputs.get(*k) != Some(v))
        .map(|(k, _)| k.clone())
        .collect();
    ups.extend(
        b.inputs
            .keys()
            .filter(|k| !now.inputs.contains_key(*k))
            .cloned(),
    );
    if !ups.is_empty() {
        ups.sort();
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
        let mut d = ki();
        d.version = 2;
        assert_eq!(explain(Some(&a), &d).to_string(), "version bumped (1 → 2)");
        assert_eq!(explain(None, &a), Why::New);
        assert_eq!(explain(Some(&a), &a), Why::ArtifactMissing);
    }
}
