//! Deciding what runs, running it, publishing, and recording.

use crate::PipelineError;
use crate::cache::{self, KeyInputs, StatCache};
use crate::explain::{Why, explain};
use crate::plan::Plan;
use crate::progress::{Progress, ProgressMode};
use crate::provenance;
use seachange_core::atomic::write_json_atomic;
use seachange_core::stage::{MANIFEST_FILE, Manifest, NodeId, StageContext, StageRecord};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::mpsc;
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
    /// Peak RSS after the node, bytes.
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
    let out_dir = &plan.site.output_dir;
    let previous = cache::load_state(out_dir);
    let mut statuses: Vec<NodeStatus> = Vec::with_capacity(plan.nodes.len());
    for node in &plan.nodes {
        let stage = plan.stage(node);
        let mut files = BTreeMap::new();
        for f in &node.instance.input_files {
            files.insert(file_label(plan, f), stat.hash(f)?);
        }
        let inputs: BTreeMap<String, String> = node
            .deps
            .iter()
            .map(|&d| (statuses[d].id.to_string(), statuses[d].key.clone()))
            .collect();
        let ki = KeyInputs {
            stage: stage.name().to_string(),
            version: stage.version(),
            params: plan.params[node.stage_index].clone(),
            context: plan.context_json(node),
            inputs,
            files,
        };
        let key = ki.key();
        let artifact = cache::artifact_dir(out_dir, &node.id.stage, &node.id.scope, &key);
        let why = if force.iter().any(|f| f == stage.name()) {
            Why::Forced
        } else if artifact.join(MANIFEST_FILE).is_file() {
            Why::Cached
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

fn peak_rss_bytes() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

fn lock_output(out_dir: &Path) -> Result<std::fs::File, PipelineError> {
    let dir = cache::cache_dir(out_dir);
    std::fs::create_dir_all(&dir)
        .map_err(|e| seachange_core::CoreError::io(&dir, "creating the cache folder", e))?;
    let path = dir.join("lock");
    let f = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&path)
        .map_err(|e| seachange_core::CoreError::io(&path, "opening the lock file", e))?;
    match f.try_lock() {
        Ok(()) => Ok(f),
        Err(_) => Err(PipelineError::Locked(out_dir.display().to_string())),
    }
}

/// Run one node into a temporary folder and move it into place. Returns the record.
fn execute_node(
    plan: &Plan,
    index: usize,
    status: &NodeStatus,
    inputs: &[(NodeId, PathBuf)],
    progress: &Progress,
) -> Result<(StageRecord, f64, Option<u64>), String> {
    let node = &plan.nodes[index];
    let stage = plan.stage(node);
    let out_dir = &plan.site.output_dir;
    let tmp_root = cache::cache_dir(out_dir).join("tmp");
    let short = status.key.get(..16).unwrap_or(&status.key);
    let tmp = tmp_root.join(format!(
        "{}-{}-{}-{}",
        node.id.stage,
        node.id.scope,
        short,
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).map_err(|e| format!("{}: {e}", tmp.display()))?;
    let session = node
        .instance
        .session
        .as_deref()
        .and_then(|s| plan.site.session(s));
    let bar = progress.start(&node.id.to_string());
    let progress_fn = |done: u64, total: u64| bar.set(done, total);
    let t0 = Instant::now();
    let result = {
        let mut ctx = StageContext::new(
            &plan.site,
            &node.id.scope,
            session,
            &plan.params[node.stage_index],
            inputs,
            &node.instance.input_files,
            &tmp,
            &progress_fn,
        );
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| stage.run(&mut ctx)));
        match r {
            Ok(Ok(())) => Ok(ctx.into_record()),
            Ok(Err(e)) => Err(e.to_string()),
            Err(p) => Err(format!(
                "panicked: {}",
                p.downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| p.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "unknown panic".into())
            )),
        }
    };
    let wall_s = t0.elapsed().as_secs_f64();
    let record = match result {
        Ok(r) => r,
        Err(e) => {
            bar.finish(false, wall_s);
            let _ = std::fs::remove_dir_all(&tmp);
            return Err(e);
        }
    };
    for p in &record.publish {
        if !tmp.join(&p.from).is_file() {
            bar.finish(false, wall_s);
            let _ = std::fs::remove_dir_all(&tmp);
            return Err(format!(
                "asked to publish `{}`, which it did not write",
                p.from
            ));
        }
    }
    let rss = peak_rss_bytes();
    let manifest = Manifest {
        stage: node.id.stage.clone(),
        version: stage.version(),
        scope: node.id.scope.clone(),
        key: status.key.clone(),
        wall_s,
        peak_rss_bytes: rss,
        record: record.clone(),
    };
    let finish = || -> Result<(), String> {
        write_json_atomic(&tmp.join(MANIFEST_FILE), &manifest).map_err(|e| e.to_string())?;
        if let Some(parent) = status.artifact.parent() {
            std::fs::create_dir_all(parent).map_err(|e| format!("{}: {e}", parent.display()))?;
        }
        if status.artifact.exists() {
            // A forced rerun replaces the old artifact: move it aside first so the final
            // name only ever holds a complete artifact.
            let trash = tmp_root.join(format!("trash-{short}-{}", std::process::id()));
            let _ = std::fs::remove_dir_all(&trash);
            std::fs::rename(&status.artifact, &trash)
                .map_err(|e| format!("{}: {e}", status.artifact.display()))?;
            let _ = std::fs::remove_dir_all(&trash);
        }
        std::fs::rename(&tmp, &status.artifact)
            .map_err(|e| format!("{}: {e}", status.artifact.display()))
    };
    if let Err(e) = finish() {
        bar.finish(false, wall_s);
        let _ = std::fs::remove_dir_all(&tmp);
        return Err(e);
    }
    bar.finish(true, wall_s);
    Ok((record, wall_s, rss))
}

/// Copy a published file into the output tree atomically (skipped when identical).
fn publish_file(src: &Path, dst: &Path) -> Result<(), seachange_core::CoreError> {
    if let (Ok(a), Ok(b)) = (std::fs::metadata(src), std::fs::metadata(dst))
        && a.len() == b.len()
        && cache::hash_file(src)? == cache::hash_file(dst)?
    {
        return Ok(());
    }
    let bytes = std::fs::read(src).map_err(|e| seachange_core::CoreError::io(src, "reading", e))?;
    seachange_core::atomic::write_atomic(dst, &bytes)
}

/// What a node left: its record, wall time, peak RSS, error.
type Finished = (Option<StageRecord>, f64, Option<u64>, Option<String>);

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
                peak_rss_bytes: None,
                error: None,
                record: None,
            })
            .collect();
        return Ok(RunReport {
            nodes,
            wall_s: t0.elapsed().as_secs_f64(),
        });
    }
    stat.save()?;
    let tmp_root = cache::cache_dir(&out_dir).join("tmp");
    let _ = std::fs::remove_dir_all(&tmp_root);

    let n = plan.nodes.len();
    let mut outcome: Vec<Option<Outcome>> = vec![None; n];
    let mut results: Vec<Option<Finished>> = vec![None; n];
    let mut remaining: Vec<usize> = plan.nodes.iter().map(|nd| nd.deps.len()).collect();
    let mut users: Vec<Vec<usize>> = vec![Vec::new(); n];
    for (i, nd) in plan.nodes.iter().enumerate() {
        for &d in &nd.deps {
            users[d].push(i);
        }
    }
    let jobs = if opts.jobs == 0 {
        std::thread::available_parallelism().map_or(2, |n| n.get())
    } else {
        opts.jobs
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .thread_name(|i| format!("seachange-{i}"))
        .build()
        .map_err(|e| PipelineError::Other(format!("cannot start worker threads: {e}")))?;
    let progress = Progress::new(
        opts.progress,
        statuses.iter().filter(|s| s.why.runs()).count(),
    );

    pool.in_place_scope(|scope| {
        let (tx, rx) = mpsc::channel::<(usize, Result<(StageRecord, f64, Option<u64>), String>)>();
        let mut ready: Vec<usize> = (0..n).filter(|&i| remaining[i] == 0).collect();
        let mut running = 0usize;
        let mut done = 0usize;
        loop {
            // Start (or resolve from the cache) everything that is ready, lowest index first.
            ready.sort_unstable_by(|a, b| b.cmp(a));
            while let Some(i) = ready.pop() {
                let st = &statuses[i];
                let upstream_failed = plan.nodes[i]
                    .deps
                    .iter()
                    .any(|&d| matches!(outcome[d], Some(Outcome::Failed) | Some(Outcome::Skipped)));
                if upstream_failed {
                    outcome[i] = Some(Outcome::Skipped);
                    done += 1;
                    for &u in &users[i] {
                        remaining[u] -= 1;
                        if remaining[u] == 0 {
                            ready.push(u);
                        }
                    }
                    continue;
                }
                if !st.why.runs() {
                    let rec = Manifest::read(&st.artifact).ok().map(|m| m.record);
                    outcome[i] = Some(Outcome::Cached);
                    results[i] = Some((rec, 0.0, None, None));
                    done += 1;
                    for &u in &users[i] {
                        remaining[u] -= 1;
                        if remaining[u] == 0 {
                            ready.push(u);
                        }
                    }
                    continue;
                }
                let inputs: Vec<(NodeId, PathBuf)> = plan.nodes[i]
                    .deps
                    .iter()
                    .map(|&d| (statuses[d].id.clone(), statuses[d].artifact.clone()))
                    .collect();
                let tx = tx.clone();
                let status = st.clone();
                let progress = &progress;
                running += 1;
                scope.spawn(move |_| {
                    let r = execute_node(plan, i, &status, &inputs, progress);
                    let _ = tx.send((i, r));
                });
            }
            if done == n {
                break;
            }
            if running == 0 {
                break;
            }
            let Ok((i, r)) = rx.recv() else { break };
            running -= 1;
            done += 1;
            match r {
                Ok((rec, wall, rss)) => {
                    outcome[i] = Some(Outcome::Ran);
                    results[i] = Some((Some(rec), wall, rss, None));
                }
                Err(e) => {
                    outcome[i] = Some(Outcome::Failed);
                    results[i] = Some((None, 0.0, None, Some(e)));
                }
            }
            for &u in &users[i] {
                remaining[u] -= 1;
                if remaining[u] == 0 {
                    ready.push(u);
                }
            }
        }
    });
    progress.finish();

    let mut nodes = Vec::with_capacity(n);
    for (i, st) in statuses.into_iter().enumerate() {
        let (record, wall_s, peak, error) = results[i].take().unwrap_or((None, 0.0, None, None));
        nodes.push(NodeResult {
            status: st,
            outcome: outcome[i].clone().unwrap_or(Outcome::Skipped),
            wall_s,
            peak_rss_bytes: peak,
            error,
            record,
        });
    }

    // Publish in topological order, then summary, state and provenance.
    for nr in &nodes {
        if let Some(rec) = &nr.record {
            for p in &rec.publish {
                publish_file(&nr.status.artifact.join(&p.from), &out_dir.join(&p.to))?;
            }
        }
    }
    let summary = provenance::summary(plan, &nodes);
    write_json_atomic(&out_dir.join("summary.json"), &summary)?;
    let mut state = cache::load_state(&out_dir);
    for nr in &nodes {
        if matches!(nr.outcome, Outcome::Ran | Outcome::Cached) {
            state.insert(nr.status.id.to_string(), nr.status.key_inputs.clone());
        }
    }
    cache::save_state(&out_dir, &state)?;
    let report = RunReport {
        nodes,
        wall_s: t0.elapsed().as_secs_f64(),
    };
    let prov = provenance::provenance(plan, &report, jobs);
    write_json_atomic(&out_dir.join("provenance.json"), &prov)?;

    let failures: Vec<String> = report
        .nodes
        .iter()
        .filter(|n| n.outcome == Outcome::Failed)
        .map(|n| {
            format!(
                "  {}: {}",
                n.status.id,
                n.error.as_deref().unwrap_or("failed")
            )
        })
        .collect();
    if !failures.is_empty() {
        return Err(PipelineError::StagesFailed {
            failed: failures.len(),
            details: failures.join("\n"),
        });
    }
    Ok(report)
}
