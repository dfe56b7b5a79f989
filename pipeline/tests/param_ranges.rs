//! Every documented parameter of every registered stage is range-checked through the real
//! planning path: a value just outside its declared range fails with an error naming the key
//! at its `line:column`, a value on (or just inside) the range's edge is accepted, and every
//! stage's defaults pass their own ranges.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use seachange_core::config::ConfigDoc;
use seachange_core::params::{Allowed, Bound, check_values};
use seachange_core::stage::{ParamDoc, Stage};
use std::path::Path;

const BASE: &str = r#"[site]
name = "t"
origin_lat_deg = 27.5
origin_lon_deg = -93.4
crs = "EPSG:32615"

[[sessions]]
name = "pre"
simulate = { scenario = "demo", session = "pre-large", seed = 1 }
epoch = "pre"

[output]
dir = "out"
"#;

/// Values an in-range edge value may still break through a stage's cross-field rules
/// (section, key): these must fail with that rule's message, never with a range error.
const CROSS_FIELD: &[(&str, &str)] = &[
    // coherence_low < coherence_high (0.5 and 0.85 by default).
    ("change", "coherence_low"),
    ("change", "coherence_high"),
    // the global search's offset count (radius / coarse cell) is bounded.
    ("merge", "search_radius_m"),
    ("merge", "cell_m"),
    // local_shift_block_m is 0 (off) or ≥ 0.25.
    ("change", "local_shift_block_m"),
    // histogram_range_m / histogram_bin_m ≤ 100 000.
    ("change", "histogram_bin_m"),
    ("change", "histogram_range_m"),
    // the window holds at least 4 coarsest cells (cell_m × 2^(levels − 1)).
    ("matchability", "window_m"),
    ("matchability", "cell_m"),
    ("matchability", "levels"),
    // unconstrained_sigma_m > max_sigma_m (0.25 and 10 by default).
    ("matchability", "max_sigma_m"),
    ("matchability", "unconstrained_sigma_m"),
];

fn toml_number(x: f64) -> String {
    let s = format!("{x:?}");
    if s.contains(['.', 'e', 'E']) {
        s
    } else {
        format!("{s}.0")
    }
}

/// (value just outside, value on or just inside) for each end of the range, as TOML text.
fn probes(allowed: &Allowed) -> Vec<(String, String)> {
    let step = |v: f64| 1e-3 * v.abs().max(1e-3);
    match allowed {
        Allowed::Number { min, max } => {
            let lo = match min {
                Bound::Closed(v) => (v - step(*v), *v),
                Bound::Open(v) => (*v, v + step(*v)),
            };
            let hi = match max {
                Bound::Closed(v) => (v + step(*v), *v),
                Bound::Open(v) => (*v, v - step(*v)),
            };
            vec![
                (toml_number(lo.0), toml_number(lo.1)),
                (toml_number(hi.0), toml_number(hi.1)),
            ]
        }
        Allowed::Integer { min, max } => {
            let mut v = Vec::new();
            if *min > 0 {
                v.push(((min - 1).to_string(), min.to_string()));
            }
            if *max < i64::MAX as u64 {
                v.push(((max + 1).to_string(), max.to_string()));
            }
            v
        }
        Allowed::OneOf(set) => set
            .iter()
            .map(|ok| ("\"no-such-choice\"".to_string(), format!("\"{ok}\"")))
            .collect(),
        Allowed::Bool | Allowed::Text => Vec::new(),
    }
}

/// A config setting `section.key = value` (arrays get a one-element array), and the 1-based
/// line of the key.
fn config_with(section: &str, d: &ParamDoc, is_array: bool, value: &str) -> (String, usize) {
    let (table, leaf) = match d.key.rsplit_once('.') {
        Some((parent, leaf)) => (format!("{section}.{parent}"), leaf),
        None => (section.to_string(), d.key),
    };
    let value = if is_array {
        format!("[{value}]")
    } else {
        value.to_string()
    };
    let text = format!("{BASE}\n[{table}]\n{leaf} = {value}\n");
    let line = text.lines().count();
    (text, line)
}

fn plan(text: &str) -> Result<(), String> {
    let stages = seachange_pipeline::registry::default_stages();
    let doc = ConfigDoc::from_text(Path::new("/cfg/seachange.toml"), text);
    seachange_pipeline::plan::plan(&doc, &stages)
        .map(|_| ())
        .map_err(|e| e.to_string())
}

fn default_at<'v>(defaults: &'v serde_json::Value, key: &str) -> Option<&'v serde_json::Value> {
    key.split('.').try_fold(defaults, |v, k| v.get(k))
}

#[test]
fn the_base_config_plans() {
    plan(BASE).unwrap();
}

#[test]
fn defaults_pass_their_own_ranges_and_every_doc_names_a_key() {
    for st in seachange_pipeline::registry::default_stages() {
        let defaults = st.default_params();
        check_values(st.param_docs(), &defaults)
            .unwrap_or_else(|e| panic!("stage {}: default {e}", st.name()));
        for d in st.param_docs() {
            assert!(
                default_at(&defaults, d.key).is_some(),
                "stage {}: ParamDoc `{}` names no parameter",
                st.name(),
                d.key
            );
        }
    }
}

#[test]
fn out_of_range_values_fail_at_their_key_and_edges_pass() {
    let stages = seachange_pipeline::registry::default_stages();
    let mut checked = 0;
    let mut failures = Vec::new();
    for st in &stages {
        let Some(section) = st.section() else {
            continue;
        };
        let defaults = st.default_params();
        for d in st.param_docs() {
            let is_array = default_at(&defaults, d.key).is_some_and(|v| v.is_array());
            let leaf = d.key.rsplit('.').next().unwrap_or(d.key);
            for (bad, good) in probes(&d.allowed) {
                let (text, line) = config_with(section, d, is_array, &bad);
                let e = plan(&text).expect_err(&format!("[{section}] {} = {bad} accepted", d.key));
                // Enum-typed keys are refused by serde at the value, listing the variants.
                let names_it = e.contains(leaf) || e.contains("unknown variant");
                assert!(
                    e.contains(&format!("seachange.toml:{line}:")) && names_it,
                    "[{section}] {} = {bad}: {e}",
                    d.key
                );
                assert!(
                    e.contains(bad.trim_matches('"')),
                    "the error quotes the value: {e}"
                );
                let (text, _) = config_with(section, d, is_array, &good);
                match plan(&text) {
                    Ok(()) => {}
                    Err(e) if CROSS_FIELD.contains(&(section, d.key)) => {
                        assert!(
                            !e.contains("must be a number in") && !e.contains("must be a whole"),
                            "[{section}] {} = {good} is in range: {e}",
                            d.key
                        );
                    }
                    Err(e) => failures.push(format!("[{section}] {} = {good}: {e}", d.key)),
                }
                checked += 1;
            }
        }
    }
    assert!(
        failures.is_empty(),
        "in-range values refused: {failures:#?}"
    );
    // Every stage with a section contributes (guards against a silently empty loop).
    assert!(checked > 150, "only {checked} probes");
}

#[test]
fn non_finite_numbers_are_rejected() {
    let text = format!("{BASE}\n[slam.registration]\nsearch_radius_m = nan\n");
    let e = plan(&text).unwrap_err();
    assert!(
        e.contains("seachange.toml:16:1: [slam.registration] search_radius_m = nan"),
        "{e}"
    );
}

#[test]
fn the_issue_example_reads_as_documented() {
    let text = format!("{BASE}\n[slam.registration]\nsearch_radius_m = 5000\n");
    let e = plan(&text).unwrap_err();
    assert!(
        e.ends_with(
            "seachange.toml:16:1: [slam.registration] search_radius_m = 5000: must be a number in (0, 50] m"
        ),
        "{e}"
    );
}

#[test]
fn documented_chi_square_defaults_are_the_quantiles_they_claim() {
    use seachange_core::chi2::chi2_quantile;
    let stages = seachange_pipeline::registry::default_stages();
    let default = |stage: &str, key: &str| {
        let st: &dyn Stage = stages
            .iter()
            .find(|s| s.name() == stage)
            .map(|s| s.as_ref())
            .unwrap();
        default_at(&st.default_params(), key)
            .and_then(|v| v.as_f64())
            .unwrap()
    };
    // (stage, key, dof, probability) as each key's help text states.
    for (stage, key, dof, p) in [
        ("navigation", "gate_chi2_usbl", 3, 0.999),
        ("navigation", "gate_chi2_lbl", 1, 0.999),
        ("slam", "usbl_gate_chi2", 2, 0.999),
        ("merge", "link_gate_chi2", 4, 0.999),
    ] {
        let q = chi2_quantile(dof, p);
        assert!((default(stage, key) - q).abs() < 5e-3, "{stage}.{key}: {q}");
    }
}
