//! Config → resolved parameters → DAG of nodes in a stable topological order.

use crate::PipelineError;
use crate::code_fingerprint::CodeTable;
use seachange_core::config::{COMMON_SECTIONS, ConfigDoc, ConfigError, SiteConfig};
use seachange_core::stage::{Instance, NodeId, Stage, canonical_json};
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// One node of the DAG.
#[derive(Debug, Clone)]
pub struct Node {
    /// Its id.
    pub id: NodeId,
    /// Index of its stage in the registry.
    pub stage_index: usize,
    /// The instance the stage declared.
    pub instance: Instance,
    /// Indices (into `Plan::nodes`) of the nodes it reads.
    pub deps: Vec<usize>,
}

/// A planned pipeline.
pub struct Plan<'s> {
    /// The stages, in registry order.
    pub stages: &'s [Box<dyn Stage>],
    /// The parsed site config.
    pub site: SiteConfig,
    /// Resolved params per stage (same order as `stages`).
    pub params: Vec<serde_json::Value>,
    /// Nodes in topological order.
    pub nodes: Vec<Node>,
    /// Code fingerprints of the workspace crates (built in; tests may replace them).
    pub code: CodeTable,
}

impl std::fmt::Debug for Plan<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Plan").field("nodes", &self.nodes).finish()
    }
}

/// The section names the config may use with these stages.
pub fn allowed_sections(stages: &[Box<dyn Stage>]) -> Vec<&'static str> {
    let mut v: Vec<&'static str> = COMMON_SECTIONS.to_vec();
    for s in stages {
        if let Some(sec) = s.section()
            && !v.contains(&sec)
        {
            v.push(sec);
        }
    }
    v
}

/// Load and plan a config file.
pub fn load<'s>(config: &Path, stages: &'s [Box<dyn Stage>]) -> Result<Plan<'s>, PipelineError> {
    let doc = ConfigDoc::load(config)?;
    plan(&doc, stages)
}

/// Plan a parsed document.
pub fn plan<'s>(doc: &ConfigDoc, stages: &'s [Box<dyn Stage>]) -> Result<Plan<'s>, PipelineError> {
    let allowed = allowed_sections(stages);
    doc.check_top_level(&allowed)?;
    let site = SiteConfig::from_doc(doc)?;
    let mut params = Vec::with_capacity(stages.len());
    for s in stages {
        params.push(s.resolve_params(doc)?);
    }
    let mut raw: Vec<Node> = Vec::new();
    let mut seen = BTreeSet::new();
    for (si, s) in stages.iter().enumerate() {
        for inst in s.instances(&site)? {
            let id = NodeId::new(s.name(), &inst.scope);
            if !seen.insert(id.clone()) {
                return Err(ConfigError::File {
                    file: doc.path.clone(),
                    message: format!("stage `{}` declared scope `{}` twice", s.name(), inst.scope),
                }
                .into());
            }
            raw.push(Node {
                id,
                stage_index: si,
                instance: inst,
                deps: Vec::new(),
            });
        }
    }
    let index: BTreeMap<NodeId, usize> = raw
        .iter()
        .enumerate()
        .map(|(i, n)| (n.id.clone(), i))
        .collect();
    for n in &mut raw {
        let optional = std::mem::take(&mut n.instance.optional_inputs);
        n.instance
            .inputs
            .extend(optional.into_iter().filter(|i| index.contains_key(i)));
        let mut deps = Vec::new();
        for inp in &n.instance.inputs {
            match index.get(inp) {
                Some(&j) => deps.push(j),
                None => {
                    return Err(ConfigError::File {
                        file: doc.path.clone(),
                        message: format!(
                            "{} needs {inp}, which no registered stage provides for this config",
                            n.id
                        ),
                    }
                    .into());
                }
            }
        }
        n.deps = deps;
    }
    let order = topo_order(&raw).ok_or_else(|| ConfigError::File {
        file: doc.path.clone(),
        message: "the stages' inputs form a cycle".into(),
    })?;
    // Re-index nodes in topological order.
    let mut new_pos = vec![0usize; raw.len()];
    for (pos, &old) in order.iter().enumerate() {
        new_pos[old] = pos;
    }
    let mut nodes: Vec<Node> = order.iter().map(|&i| raw[i].clone()).collect();
    for n in &mut nodes {
        n.deps = n.deps.iter().map(|&d| new_pos[d]).collect();
    }
    Ok(Plan {
        stages,
        site,
        params,
        nodes,
        code: built_in_code(),
    })
}

/// The code fingerprints this binary was built from (pipeline/build.rs).
pub fn built_in_code() -> CodeTable {
    CodeTable::from_text(include_str!(concat!(
        env!("OUT_DIR"),
        "/code_fingerprints.txt"
    )))
}

/// Kahn's algorithm, always taking the lowest-index ready node (stable and deterministic).
fn topo_order(nodes: &[Node]) -> Option<Vec<usize>> {
    let n = nodes.len();
    let mut indeg = vec![0usize; n];
    let mut users: Vec<Vec<usize>> = vec![Vec::new(); n];
    for (i, node) in nodes.iter().enumerate() {
        for &d in &node.deps {
            indeg[i] += 1;
            users[d].push(i);
        }
    }
    let mut ready: BTreeSet<usize> = (0..n).filter(|&i| indeg[i] == 0).collect();
    let mut out = Vec::with_capacity(n);
    while let Some(i) = ready.pop_first() {
        out.push(i);
        for &u in &users[i] {
            indeg[u] -= 1;
            if indeg[u] == 0 {
                ready.insert(u);
            }
        }
    }
    (out.len() == n).then_some(out)
}

impl Plan<'_> {
    /// The stage of a node.
    pub fn stage(&self, node: &Node) -> &dyn Stage {
        self.stages[node.stage_index].as_ref()
    }

    /// Canonical JSON of the context a node's result depends on besides params and inputs:
    /// the `[site]` section and, for per-session nodes, the session entry (paths relative to
    /// the config folder so moving the project does not invalidate the cache).
    pub fn context_json(&self, node: &Node) -> String {
        let mut ctx = serde_json::Map::new();
        ctx.insert(
            "site".into(),
            serde_json::to_value(&self.site.site).unwrap_or(serde_json::Value::Null),
        );
        if let Some(name) = &node.instance.session
            && let Some(s) = self.site.session(name)
        {
            let base = self.site.doc.base_dir();
            let path = s.path.as_ref().map(|p| {
                p.get_ref()
                    .strip_prefix(&base)
                    .unwrap_or(p.get_ref())
                    .to_string_lossy()
                    .into_owned()
            });
            ctx.insert(
                "session".into(),
                serde_json::json!({
                    "name": s.name(),
                    "epoch": s.epoch,
                    "path": path,
                    "simulate": s.simulate,
                }),
            );
        }
        if node.instance.session.is_none() {
            ctx.insert(
                "sessions".into(),
                serde_json::Value::Array(
                    self.site
                        .sessions
                        .iter()
                        .map(|s| serde_json::json!([s.name(), s.epoch]))
                        .collect(),
                ),
            );
        }
        canonical_json(&serde_json::Value::Object(ctx))
    }
}
