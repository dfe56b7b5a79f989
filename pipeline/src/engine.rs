//! Deciding what runs, running it, publishing, and recording.

use crate::PipelineError;
use crate::cache::{self, KeyInputs, StatCache};
use crate::execute::NodeEnv;
use crate::explain::{Why, explain};
use crate::plan::Plan;
use crate::progress::{Progress, ProgressMode};
use crate::provenance;
use crate::resources::{Concurrency, Measured};
use seachange_core::atomic::write_json_atomic;
use seachange_core::stage::{MANIFEST_FILE, Manifest, NodeId, StageRecord};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Options of a run.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Worker threads (nodes run concurrently and share this pool with the stages' own
    /// parallelism). 0 = number of cores.
    pub jobs: usize,
    /// Stage names to rerun regardless of the cache.
    pub force: Vec<String>,
    /// Only decide and explain.
    pub dry_run: bool,
    /// How to show progress.
    pub progress: ProgressMode,
}

impl Default for RunOptions {
    fn default() -> Self {
        RunOptions {
            jobs: 0,
            force: Vec::new(),
            dry_run: false,
            progress: ProgressMode::Quiet,
        }
    }
}

/// The decision for one node.
#[derive(Debug, Clone)]
pub struct NodeStatus {
    /// Node.
    pub id: NodeId,
    /// Cache key.
    pub key: String,
    /// What went into the key.
    pub key_inputs: KeyInputs,
    /// Why it runs (or `Cached`).
    pub why: Why,
    /// Its artifact folder.
    pub artifact: PathBuf,
}

/// What happened to a node in a run.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// Served from the cache.
    Cached,
    /// Ran and succeeded.
    Ran,
    /// Ran and failed.
    Failed,
    /// Not run because an upstream node failed.
    Skipped,
    /// Dry run: would run.
    WouldRun,
}

/// Result of one node.
#[derive(Debug, Clone)]
pub struct NodeResult {
    /// Decision.
    pub status: NodeStatus,
    /// Outcome.
    pub outcome: Outcome,
    /// Wall time, s (0 for cached).
    pub wall_s: f64,
    /// CPU time of the process while the node ran, s; `None` when other nodes ran at the same
    /// time (not attributable) and for cached nodes.
    pub cpu_s: Option<f64>,
    /// Peak RSS of the process while the node ran, bytes; `None` as for `cpu_s`.
    pub peak_rss_bytes: Option<u64>,
    /// Error message for failures.
    pub error: Option<String>,
    /// The manifest's record (warnings, publish, summary) when an artifact exists.
    pub record: Option<StageRecord>,
}

/// Result of a run.
#[derive(Debug, Clone)]
pub struct RunReport {
    /// Per node, in topological order.
    pub nodes: Vec<NodeResult>,
    /// Wall time of the whole run, s.
    pub wall_s: f64,
}

impl RunReport {
    /// Nodes with a given outcome.
    pub fn with_outcome(&self, o: Outcome) -> Vec<&NodeId> {
        self.nodes
            .iter()
            .filter(|n| n.outcome == o)
            .map(|n| &n.status.id)
            .collect()
    }
}

/// Path of an input file as recorded: relative to the config folder when inside it.
fn file_label(plan: &Plan, p: &Path) -> String {
    let base = plan.site.doc.base_dir();
    p.strip_prefix(&base)
        .unwrap_or(p)
        .to_string_lossy()
        .into_owned()
}

/// Compute keys and decide, for every node, whether it runs and why.
pub fn decide(
    plan: &Plan,
    stat: &StatCache,
    force: &[String],
) -> Result<Vec<NodeStatus>, PipelineError> {
    for f in force {
        if !plan.stages.iter().any(|s| s.name() == f) {
            let names: Vec<&str> = plan.stages.iter().map(|s| s.name()).collect();
            return Err(PipelineError::Config(
                seachange_core::config::ConfigError::File {
                    file: plan.site.doc.path.clone(),
                    message: format!("--force {f}: no such stage (stages: {})", names.join(", ")),
                },
            ));
        }
    }
    let previous = cache::load_state(&plan.site.output_dir);
    let keyed = key_nodes(plan, stat)?;
    let mut statuses: Vec<NodeStatus> = Vec::with_capacity(keyed.len());
    for (node, (ki, key, artifact)) in plan.nodes.iter().zip(keyed) {
        let why = if force.iter().any(|f| f == &ki.stage) {
            Why::Forced
        } else if artifact.join(MANIFEST_FILE).is_file() {
            cached_or_corrupt(&artifact, stat)
        } else {
            explain(previous.get(&node.id.to_string()), &ki)
        };
        statuses.push(NodeStatus {
            id: node.id.clone(),
            key,
            key_inputs: ki,
            why,
            artifact,
        });
    }
    Ok(statuses)
}

/// Every node's key inputs, key and artifact folder, in plan order.
fn key_nodes(
    plan: &Plan,
    stat: &StatCache,
) -> Result<Vec<(KeyInputs, String, PathBuf)>, PipelineError> {
    let out_dir = &plan.site.output_dir;
    let mut keyed: Vec<(KeyInputs, String, PathBuf)> = Vec::with_capacity(plan.nodes.len());
    for node in &plan.nodes {
        let stage = plan.stage(node);
        let mut files = BTreeMap::new();
        for f in &node.instance.input_files {
            files.insert(file_label(plan, f), stat.hash(f)?);
        }
        let inputs: BTreeMap<String, String> = node
            .deps
            .iter()
            .map(|&d| (plan.nodes[d].id.to_string(), keyed[d].1.clone()))
            .collect();
        let ki = KeyInputs {
            stage: stage.name().to_string(),
            version: stage.version(),
            code: plan.code.fingerprint_of(
                stage.package(),
                &format!("{} {}", stage.package(), env!("CARGO_PKG_VERSION")),
            ),
            params: plan.params[node.stage_index].clone(),
            context: plan.context_json(node),
            inputs,
            files,
        };
        let key = ki.key();
        let artifact = cache::artifact_dir(out_dir, &node.id.stage, &node.id.scope, &key);
        keyed.push((ki, key, artifact));
    }
    Ok(keyed)
}

/// Every node's id and the artifact folder of its current key (no verification).
pub fn decide_keys(plan: &Plan, stat: &StatCache) -> Result<Vec<(NodeId, PathBuf)>, PipelineError> {
    Ok(plan
        .nodes
        .iter()
        .zip(key_nodes(plan, stat)?)
        .map(|(n, (_, _, a))| (n.id.clone(), a))
        .collect())
}

/// `Cached` when the artifact's files match its manifest, else `Corrupt` with the problems
/// (the node reruns and its new artifact replaces the damaged one).
fn cached_or_corrupt(artifact: &Path, stat: &StatCache) -> Why {
    let problems = match Manifest::read(artifact) {
        Ok(m) => crate::artifact::verify(artifact, &m, Some(stat)),
        Err(e) => vec![format!("unreadable manifest: {e}")],
    };
    if problems.is_empty() {
        return Why::Cached;
    }
    tracing::warn!(
        "{}: cached artifact damaged ({}); it will be recomputed",
        artifact.display(),
        problems.join("; ")
    );
    Why::Corrupt(problems.join("; "))
}

fn lock_output(out_dir: &Path) -> Result<std::fs::File, PipelineError> {
    let dir = cache::cache_dir(out_dir);
    std::fs::create_dir_all(&dir).map_err(|e| not_writable(out_dir, &dir, e))?;
    let probe = dir.join(format!("write-test-{}", std::process::id()));
    std::fs::write(&probe, b"seachange")
        .and_then(|()| std::fs::remove_file(&probe))
        .map_err(|e| not_writable(out_dir, &probe, e))?;
    let path = dir.join("lock");
    let f = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&path)
        .map_err(|e| seachange_core::CoreError::io(&path, "opening the lock file", e))?;
    match f.try_lock() {
        Ok(()) => Ok(f),
        Err(_) => Err(PipelineError::Locked(out_dir.to_path_buf())),
    }
}

fn not_writable(out_dir: &Path, what: &Path, source: std::io::Error) -> PipelineError {
    PipelineError::NotWritable {
        dir: out_dir.to_path_buf(),
        path: what.to_path_buf(),
        source,
    }
}

/// Copy a published file into the output tree atomically (skipped when identical). Both
/// hashes come from the stat cache: the artifact's files were recorded when it was committed,
/// and a published copy is recorded when it is written, so an unchanged file is not reread.
fn publish_file(src: &Path, dst: &Path, stat: &StatCache) -> Result<(), PipelineError> {
    let src_hash = stat.hash(src)?;
    if let (Ok(a), Ok(b)) = (std::fs::metadata(src), std::fs::metadata(dst))
        && a.len() == b.len()
        && stat.hash(dst)? == src_hash
    {
        return Ok(());
    }
    let mut from =
        std::fs::File::open(src).map_err(|e| seachange_core::CoreError::io(src, "opening", e))?;
    // Streamed (the kernel copies file to file where it can), not read whole into memory.
    seachange_core::atomic::write_atomic_with(dst, |w| std::io::copy(&mut from, w).map(|_| ()))?;
    stat.record(dst, &src_hash);
    Ok(())
}

/// Publish every node's files in topological order, then write summary.json, state.json and
/// provenance.json (under the commit lock, so an interrupt never splits them).
fn publish_and_record(
    plan: &Plan,
    mut report: RunReport,
    stat: &StatCache,
    jobs: usize,
    t0: Instant,
) -> Result<RunReport, PipelineError> {
    let out_dir = &plan.site.output_dir;
    for nr in &report.nodes {
        if let Some(rec) = &nr.record {
            for p in &rec.publish {
                let _commit = crate::interrupt::commit_guard();
                publish_file(
                    &nr.status.artifact.join(&p.from),
                    &out_dir.join(&p.to),
                    stat,
                )?;
            }
        }
    }
    let _commit = crate::interrupt::commit_guard();
    stat.save()?;
    let summary = provenance::summary(plan, &report.nodes);
    write_json_atomic(&out_dir.join("summary.json"), &summary)?;
    let mut state = cache::load_state(out_dir);
    for nr in &report.nodes {
        if matches!(nr.outcome, Outcome::Ran | Outcome::Cached) {
            state.insert(nr.status.id.to_string(), nr.status.key_inputs.clone());
        }
    }
    cache::save_state(out_dir, &state)?;
    report.wall_s = t0.elapsed().as_secs_f64();
    let prov = provenance::provenance(plan, &report, jobs);
    write_json_atomic(&out_dir.join("provenance.json"), &prov)?;
    Ok(report)
}

/// What a dry run reports: each node would run or is cached.
fn dry_run_report(statuses: Vec<NodeStatus>, t0: Instant) -> RunReport {
    let nodes = statuses
        .into_iter()
        .map(|s| NodeResult {
            outcome: if s.why.runs() {
                Outcome::WouldRun
            } else {
                Outcome::Cached
            },
            status: s,
            wall_s: 0.0,
            cpu_s: None,
            peak_rss_bytes: None,
            error: None,
            record: None,
        })
        .collect();
    RunReport {
        nodes,
        wall_s: t0.elapsed().as_secs_f64(),
    }
}

/// Plan, decide and (unless dry-run) execute.
pub fn run(plan: &Plan, opts: &RunOptions) -> Result<RunReport, PipelineError> {
    let t0 = Instant::now();
    let out_dir = plan.site.output_dir.clone();
    let _lock = if opts.dry_run {
        None
    } else {
        Some(lock_output(&out_dir)?)
    };
    let stat = StatCache::load(&out_dir);
    let statuses = decide(plan, &stat, &opts.force)?;
    if opts.dry_run {
        return Ok(dry_run_report(statuses, t0));
    }
    stat.save()?;
    let tmp_root = cache::cache_dir(&out_dir).join("tmp");
    let _ = std::fs::remove_dir_all(&tmp_root);

    let jobs = if opts.jobs == 0 {
        std::thread::available_parallelism().map_or(2, |n| n.get())
    } else {
        opts.jobs
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .thread_name(|i| format!("seachange-{i}"))
        .build()
        .map_err(PipelineError::WorkerThreads)?;
    let progress = Progress::new(
        opts.progress,
        statuses.iter().filter(|s| s.why.runs()).count(),
    );
    let conc = Concurrency::default();
    let env = NodeEnv {
        progress: &progress,
        stat: &stat,
        conc: &conc,
    };

    let (outcome, mut results) = crate::schedule::schedule(plan, &statuses, &env, &pool);
    progress.finish();

    let mut nodes = Vec::with_capacity(statuses.len());
    for (i, st) in statuses.into_iter().enumerate() {
        let (record, measured, error) =
            results[i]
                .take()
                .unwrap_or((None, Measured::default(), None));
        nodes.push(NodeResult {
            status: st,
            outcome: outcome[i].clone().unwrap_or(Outcome::Skipped),
            wall_s: measured.wall_s,
            cpu_s: measured.cpu_s,
            peak_rss_bytes: measured.peak_rss_bytes,
            error,
            record,
        });
    }

    let report = RunReport { nodes, wall_s: 0.0 };
    let report = publish_and_record(plan, report, &stat, jobs, t0)?;
    let failures: Vec<(NodeId, String)> = report
        .nodes
        .iter()
        .filter(|n| n.outcome == Outcome::Failed)
        .map(|n| {
            (
                n.status.id.clone(),
                n.error.as_deref().unwrap_or("failed").to_string(),
            )
        })
        .collect();
    if !failures.is_empty() {
        return Err(PipelineError::StagesFailed { failures });
    }
    Ok(report)
}
