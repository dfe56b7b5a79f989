//! `seachange verify`: a finished output tree checked against its artifacts. For every node of
//! the config the artifact of its current cache key must exist, its files must match the BLAKE3
//! recorded in its manifest (read in full, no stat cache), and every file it published must be
//! byte-identical in the output tree.

use crate::PipelineError;
use crate::artifact;
use crate::cache::StatCache;
use crate::engine;
use crate::plan::Plan;
use seachange_core::stage::Manifest;

/// The check of one node.
#[derive(Debug, Clone)]
pub struct NodeCheck {
    /// The node (`stage[scope]`).
    pub node: String,
    /// Files in its artifact.
    pub files: usize,
    /// What is wrong; empty when it verifies.
    pub problems: Vec<String>,
}

/// Check every node of the plan's output tree.
pub fn verify_outputs(plan: &Plan) -> Result<Vec<NodeCheck>, PipelineError> {
    let stat = StatCache::default();
    let statuses = engine::decide_keys(plan, &stat)?;
    let mut out = Vec::with_capacity(statuses.len());
    for (id, artifact_dir) in statuses {
        let mut check = NodeCheck {
            node: id.to_string(),
            files: 0,
            problems: Vec::new(),
        };
        match Manifest::read(&artifact_dir) {
            Err(_) => check.problems.push(format!(
                "no finished artifact for the current config and code ({}); run `seachange run` first",
                artifact_dir.display()
            )),
            Ok(m) => {
                check.files = m.files.len();
                check.problems = artifact::verify(&artifact_dir, &m, None);
                check
                    .problems
                    .extend(artifact::verify_published(&plan.site.output_dir, &m));
            }
        }
        out.push(check);
    }
    Ok(out)
}
