//! Deciding what runs, running it, publishing, and recording.

use crate::PipelineError;
use crate::cache::{self, KeyInputs, StatCache};
use crate::error::NodeError;
use crate::explain::{Why, explain};
use crate::plan::Plan;
use crate::progress::{Progress, ProgressMode};
use crate::provenance;
use seachange_core::atomic::write_json_atomic;
use seachange_core::stage::{MANIFEST_FILE, Manifest, NodeId, StageContext, StageRecord};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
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

fn peak_rss_bytes() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// Reset the process's peak-RSS mark to its current RSS (Linux ≥ 4.0); false where unsupported.
fn reset_peak_rss() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}

/// Which nodes run at once, so CPU time and peak memory are attributed to a node only when it
/// ran alone (they are process-wide figures).
#[derive(Debug, Default)]
struct Concurrency {
    running: AtomicUsize,
    starts: AtomicU64,
}

/// Resource figures of one node run.
#[derive(Debug, Clone, Copy, Default)]
struct Measured {
    wall_s: f64,
    cpu_s: Option<f64>,
    peak_rss_bytes: Option<u64>,
}

/// Measures a node from [`Meter::start`] to [`Meter::stop`].
struct Meter<'a> {
    conc: &'a Concurrency,
    t0: Instant,
    cpu0: f64,
    alone_at_start: bool,
    peak_reset: bool,
    start_no: u64,
}

impl<'a> Meter<'a> {
    fn start(conc: &'a Concurrency) -> Self {
        let alone_at_start = conc.running.fetch_add(1, Ordering::SeqCst) == 0;
        let start_no = conc.starts.fetch_add(1, Ordering::SeqCst) + 1;
        let peak_reset = alone_at_start && reset_peak_rss();
        Meter {
            conc,
            t0: Instant::now(),
            cpu0: seachange_core::cputime::process_cpu_s(),
            alone_at_start,
            peak_reset,
            start_no,
        }
    }

    fn stop(self) -> Measured {
        let wall_s = self.t0.elapsed().as_secs_f64();
        let alone = self.alone_at_start && self.conc.starts.load(Ordering::SeqCst) == self.start_no;
        let cpu = seachange_core::cputime::process_cpu_s() - self.cpu0;
        let m = Measured {
            wall_s,
            cpu_s: (alone && cpu.is_finite()).then_some(cpu),
            peak_rss_bytes: if alone && self.peak_reset {
                peak_rss_bytes()
            } else {
                None
            },
        };
        self.conc.running.fetch_sub(1, Ordering::SeqCst);
        m
    }
}

fn lock_output(out_dir: &Path) -> Result<std::fs::File, PipelineError> {
    let dir = cache::cache_dir(out_dir);
    std::fs::create_dir_all(&dir).map_err(|e| not_writable(out_dir, &dir, &e))?;
    let probe = dir.join(format!("write-test-{}", std::process::id()));
    std::fs::write(&probe, b"seachange")
        .and_then(|()| std::fs::remove_file(&probe))
        .map_err(|e| not_writable(out_dir, &probe, &e))?;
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

fn not_writable(out_dir: &Path, what: &Path, e: &std::io::Error) -> PipelineError {
    PipelineError::NotWritable {
        dir: out_dir.display().to_string(),
        detail: format!("{}: {e}", what.display()),
    }
}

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
fn execute_node(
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
struct NodeEnv<'a> {
    progress: &'a Progress,
    stat: &'a StatCache,
    conc: &'a Concurrency,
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

/// What a node left: its record, resource figures, error.
type Finished = (Option<StageRecord>, Measured, Option<String>);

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
                cpu_s: None,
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
    let conc = Concurrency::default();
    let env = NodeEnv {
        progress: &progress,
        stat: &stat,
        conc: &conc,
    };

    pool.in_place_scope(|scope| {
        let (tx, rx) = mpsc::channel::<(usize, Result<(StageRecord, Measured), NodeError>)>();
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
                    results[i] = Some((rec, Measured::default(), None));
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
                let env = &env;
                running += 1;
                scope.spawn(move |_| {
                    let r = execute_node(plan, i, &status, &inputs, env);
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
                Ok((rec, measured)) => {
                    outcome[i] = Some(Outcome::Ran);
                    results[i] = Some((Some(rec), measured, None));
                }
                Err(e) => {
                    outcome[i] = Some(Outcome::Failed);
                    results[i] = Some((None, Measured::default(), Some(e.to_string())));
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

    // Publish in topological order, then summary, state and provenance.
    for nr in &nodes {
        if let Some(rec) = &nr.record {
            for p in &rec.publish {
                let _commit = crate::interrupt::commit_guard();
                publish_file(&nr.status.artifact.join(&p.from), &out_dir.join(&p.to))?;
            }
        }
    }
    let _commit = crate::interrupt::commit_guard();
    stat.save()?;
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resources_are_attributed_only_to_nodes_that_ran_alone() {
        let conc = Concurrency::default();
        let alone = Meter::start(&conc).stop();
        assert!(alone.cpu_s.is_some_and(|c| c >= 0.0));
        if std::path::Path::new("/proc/self/clear_refs").exists() {
            assert!(alone.peak_rss_bytes.is_some_and(|b| b > 0));
        }
        // Overlapping: a starts, b starts, a stops, b stops.
        let a = Meter::start(&conc);
        let b = Meter::start(&conc);
        let (ma, mb) = (a.stop(), b.stop());
        assert!(ma.cpu_s.is_none() && ma.peak_rss_bytes.is_none());
        assert!(mb.cpu_s.is_none() && mb.peak_rss_bytes.is_none());
        let a = Meter::start(&conc);
        let ma = a.stop();
        assert!(ma.cpu_s.is_some(), "alone again once the others stopped");
    }
}
