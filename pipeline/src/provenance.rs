//! `summary.json` and `provenance.json`.

use crate::engine::{Outcome, RunReport};
use crate::plan::Plan;
use serde_json::{Map, Value, json};

/// The JSON value with every object's keys sorted (deterministic files).
pub fn sorted(v: &Value) -> Value {
    match v {
        Value::Object(m) => {
            let mut keys: Vec<&String> = m.keys().collect();
            keys.sort();
            let mut out = Map::new();
            for k in keys {
                out.insert(k.clone(), sorted(&m[k]));
            }
            Value::Object(out)
        }
        Value::Array(a) => Value::Array(a.iter().map(sorted).collect()),
        other => other.clone(),
    }
}

/// Insert `key = value` into `target`; where both the old and the new value are objects they
/// are merged key by key (recursively), so several nodes of one session (e.g. `grid[pre]` and
/// `grid[pre@merged]`) can each add their methods to one `consistency_m` table.
fn merge_entry(target: &mut Map<String, Value>, key: &str, value: &Value) {
    match (target.get_mut(key), value) {
        (Some(Value::Object(old)), Value::Object(new)) => {
            for (k, v) in new {
                merge_entry(old, k, v);
            }
        }
        _ => {
            target.insert(key.to_string(), value.clone());
        }
    }
}

/// Merge every node's summary entries: per-session under `sessions.<name>`, site-wide at the
/// top level together with pair scopes (whose stages namespace their keys); object values are merged key by key.
pub fn summary(plan: &Plan, nodes: &[crate::engine::NodeResult]) -> Value {
    use std::collections::BTreeMap;
    let mut top: Map<String, Value> = Map::new();
    let mut sessions: BTreeMap<String, Map<String, Value>> = BTreeMap::new();
    top.insert("site".into(), json!(plan.site.site.name));
    for s in &plan.site.sessions {
        sessions
            .entry(s.name().to_string())
            .or_default()
            .insert("epoch".into(), json!(s.epoch));
    }
    for (nr, node) in nodes.iter().zip(&plan.nodes) {
        let Some(rec) = &nr.record else { continue };
        let target = match &node.instance.session {
            Some(s) => sessions.entry(s.clone()).or_default(),
            // Site and pair nodes (`site`, `<from>__<to>`) share the top level; stages
            // namespace their entries (e.g. `changes.<from>__<to>`), merged key by key.
            None => &mut top,
        };
        for (k, v) in &rec.summary {
            merge_entry(target, k, v);
        }
    }
    top.insert(
        "sessions".into(),
        Value::Object(
            sessions
                .into_iter()
                .map(|(k, v)| (k, Value::Object(v)))
                .collect(),
        ),
    );
    sorted(&Value::Object(top))
}

/// The workspace crates in a node's code fingerprint (without the `(dependencies)` entries).
fn code_crates(code: &std::collections::BTreeMap<String, String>) -> Vec<&str> {
    code.keys()
        .map(String::as_str)
        .filter(|k| !k.ends_with(" (dependencies)"))
        .collect()
}

/// The code fingerprint table of the binary: crate → sources and locked-dependency hashes.
fn code_table(plan: &Plan) -> Value {
    let mut m = Map::new();
    for (name, c) in &plan.code.crates {
        m.insert(
            name.clone(),
            json!({"sources": c.sources, "dependencies": c.dependencies}),
        );
    }
    Value::Object(m)
}

/// The provenance record of a run.
pub fn provenance(plan: &Plan, report: &RunReport, jobs: usize) -> Value {
    let mut stages = Vec::new();
    let mut files = Map::new();
    for nr in &report.nodes {
        for (f, h) in &nr.status.key_inputs.files {
            files.insert(f.clone(), json!(h));
        }
        let warnings = nr
            .record
            .as_ref()
            .map(|r| serde_json::to_value(&r.warnings).unwrap_or(Value::Null))
            .unwrap_or(Value::Array(Vec::new()));
        stages.push(json!({
            "node": nr.status.id.to_string(),
            "stage": nr.status.id.stage,
            "scope": nr.status.id.scope,
            "version": nr.status.key_inputs.version,
            "key": nr.status.key,
            "outcome": nr.outcome,
            "why": nr.status.why.to_string(),
            "code_crates": code_crates(&nr.status.key_inputs.code),
            "wall_s": nr.wall_s,
            "cpu_s": nr.cpu_s,
            "peak_rss_bytes": nr.peak_rss_bytes,
            "warnings": warnings,
            "error": nr.error,
        }));
    }
    let mut params = Map::new();
    for (s, p) in plan.stages.iter().zip(&plan.params) {
        if let Some(sec) = s.section() {
            params.insert(sec.to_string(), p.clone());
        }
    }
    let sessions: Vec<Value> = plan
        .site
        .sessions
        .iter()
        .map(|s| {
            json!({
                "name": s.name(),
                "epoch": s.epoch,
                "path": s.path.as_ref().map(|p| p.get_ref().display().to_string()),
                "simulate": s.simulate,
            })
        })
        .collect();
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0);
    let counts = json!({
        "ran": report.with_outcome(Outcome::Ran).len(),
        "cached": report.with_outcome(Outcome::Cached).len(),
        "failed": report.with_outcome(Outcome::Failed).len(),
        "skipped": report.with_outcome(Outcome::Skipped).len(),
    });
    sorted(&json!({
        "seachange_version": env!("CARGO_PKG_VERSION"),
        "git_commit": option_env!("SEACHANGE_GIT_COMMIT"),
        "config_file": plan.site.doc.path.display().to_string(),
        "resolved_config": {
            "site": plan.site.site,
            "sessions": sessions,
            "output": { "dir": plan.site.output_dir.display().to_string() },
            "params": params,
        },
        "input_files": files,
        "stages": stages,
        "code": code_table(plan),
        "counts": counts,
        "jobs": jobs,
        "finished_unix_s": now,
        "wall_s": report.wall_s,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summary_objects_merge_key_by_key() {
        let mut m = Map::new();
        merge_entry(&mut m, "c", &json!({"dr": 1, "x": {"a": 1}}));
        merge_entry(&mut m, "c", &json!({"merged": 2, "x": {"b": 2}}));
        merge_entry(&mut m, "n", &json!(3));
        merge_entry(&mut m, "n", &json!(4));
        assert_eq!(
            Value::Object(m),
            json!({"c": {"dr": 1, "merged": 2, "x": {"a": 1, "b": 2}}, "n": 4})
        );
    }
}
