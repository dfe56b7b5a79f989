//! Running one node: the stage into a temporary folder (panics caught), then its manifest with
//! the file list and the rename into place under the commit lock ([`crate::interrupt`]).

use crate::cache::{self, StatCache};
use crate::engine::NodeStatus;
use crate::error::NodeError;
use crate::plan::Plan;
use crate::progress::Progress;
use crate::resources::{Concurrency, Measured, Meter};
use seachange_core::atomic::write_json_atomic;
use seachange_core::stage::{MANIFEST_FILE, Manifest, NodeId, StageContext, StageRecord};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Run a stage with its context into `tmp`, catching panics. Returns its record.
fn run_stage(
    plan: &Plan,
    index: usize,
    inputs: &[(NodeId, PathBuf)],
    tmp: &Path,
    progress_fn: &(dyn Fn(u64, u64) + Send + Sync),
) -> Result<StageRecord, NodeError> {
    let node = &plan.nodes[index];
    let stage = plan.stage(node);
    let session = node
        .instance
        .session
        .as_deref()
        .and_then(|s| plan.site.session(s));
    let mut ctx = StageContext::new(
        &plan.site,
        &node.id.scope,
        session,
        &plan.params[node.stage_index],
        inputs,
        &node.instance.input_files,
        tmp,
        progress_fn,
    );
    let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| stage.run(&mut ctx)));
    let record = match r {
        Ok(Ok(())) => ctx.into_record(),
        Ok(Err(e)) => return Err(e.into()),
        Err(p) => {
            return Err(NodeError::Panicked(
                p.downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| p.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "unknown panic".into()),
            ));
        }
    };
    for p in &record.publish {
        if !tmp.join(&p.from).is_file() {
            return Err(NodeError::NotWritten(p.from.clone()));
        }
    }
    Ok(record)
}

/// Write the manifest (with the file list) into `tmp` and rename it into place as the
/// artifact, under the commit lock; remembers the files' hashes in the stat cache.
fn commit_artifact(
    tmp: &Path,
    artifact: &Path,
    mut manifest: Manifest,
    stat: &StatCache,
) -> Result<(), NodeError> {
    let io = |path: &Path, what: &'static str| {
        let path = path.to_path_buf();
        move |source| NodeError::Io { path, what, source }
    };
    manifest.files = crate::artifact::file_list(tmp)?;
    let _commit = crate::interrupt::commit_guard();
    write_json_atomic(&tmp.join(MANIFEST_FILE), &manifest)?;
    if let Some(parent) = artifact.parent() {
        std::fs::create_dir_all(parent).map_err(io(parent, "creating the artifact folder"))?;
    }
    if artifact.exists() {
        // A forced or corrupt artifact is replaced: move it aside first so the final name only
        // ever holds a complete artifact.
        let trash = tmp.with_extension("trash");
        let _ = std::fs::remove_dir_all(&trash);
        std::fs::rename(artifact, &trash).map_err(io(artifact, "moving the old artifact aside"))?;
        let _ = std::fs::remove_dir_all(&trash);
    }
    std::fs::rename(tmp, artifact).map_err(io(artifact, "renaming the artifact into place"))?;
    for (rel, f) in &manifest.files {
        stat.record(&artifact.join(rel), &f.blake3);
    }
    Ok(())
}

/// Run one node into a temporary folder and move it into place. Returns the record.
pub(crate) fn execute_node(
    plan: &Plan,
    index: usize,
    status: &NodeStatus,
    inputs: &[(NodeId, PathBuf)],
    env: &NodeEnv<'_>,
) -> Result<(StageRecord, Measured), NodeError> {
    let node = &plan.nodes[index];
    let stage = plan.stage(node);
    let tmp_root = cache::cache_dir(&plan.site.output_dir).join("tmp");
    let short = status.key.get(..16).unwrap_or(&status.key);
    let tmp = tmp_root.join(format!(
        "{}-{}-{}-{}",
        node.id.stage,
        node.id.scope,
        short,
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).map_err(|source| NodeError::Io {
        path: tmp.clone(),
        what: "creating the temporary folder",
        source,
    })?;
    crate::interrupt::started(&tmp);
    let bar = env.progress.start(&node.id.to_string());
    let progress_fn = |done: u64, total: u64| bar.set(done, total);
    let meter = Meter::start(env.conc);
    let result = run_stage(plan, index, inputs, &tmp, &progress_fn);
    let measured = meter.stop();
    let outcome = result.and_then(|record| {
        let manifest = Manifest {
            stage: node.id.stage.clone(),
            version: stage.version(),
            scope: node.id.scope.clone(),
            key: status.key.clone(),
            wall_s: measured.wall_s,
            cpu_s: measured.cpu_s,
            peak_rss_bytes: measured.peak_rss_bytes,
            record: record.clone(),
            files: BTreeMap::new(),
        };
        commit_artifact(&tmp, &status.artifact, manifest, env.stat).map(|()| record)
    });
    if outcome.is_err() {
        let _ = std::fs::remove_dir_all(&tmp);
    }
    crate::interrupt::finished(&tmp);
    bar.finish(outcome.is_ok(), measured.wall_s);
    outcome.map(|r| (r, measured))
}

/// What every running node shares.
pub(crate) struct NodeEnv<'a> {
    /// Progress display.
    pub progress: &'a Progress,
    /// Hashes of the files written.
    pub stat: &'a StatCache,
    /// Which nodes run at once.
    pub conc: &'a Concurrency,
}
