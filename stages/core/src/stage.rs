//! The uniform stage interface.
//!
//! A stage has a name, a version (bumping it invalidates its cache entries), typed parameters
//! read from one config section (with defaults), and — for a given site configuration — a list
//! of [`Instance`]s: one node of the pipeline DAG each, with the upstream artifacts and input
//! files it reads. The engine knows nothing else about a stage: it hashes what the instance
//! declares, gives the stage an empty artifact folder to write into, and publishes the files
//! the stage asks it to publish into the output tree.

use crate::CoreError;
use crate::config::{ConfigDoc, ConfigError, Session, SiteConfig};
use crate::params::{Allowed, check_section};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

/// The scope of site-wide (cross-session) instances.
pub const SITE_SCOPE: &str = "site";
/// The file the engine writes into every artifact folder.
pub const MANIFEST_FILE: &str = "manifest.json";

/// A node of the pipeline: a stage applied to a scope (a session name, `site`, or a pair).
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct NodeId {
    /// Stage name.
    pub stage: String,
    /// Scope.
    pub scope: String,
}

impl NodeId {
    /// A node id.
    pub fn new(stage: &str, scope: &str) -> Self {
        NodeId {
            stage: stage.to_string(),
            scope: scope.to_string(),
        }
    }
}

impl fmt::Display for NodeId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}[{}]", self.stage, self.scope)
    }
}

/// One planned run of a stage.
#[derive(Debug, Clone, PartialEq)]
pub struct Instance {
    /// Scope (session name, [`SITE_SCOPE`], or e.g. `pre~post` for a pair).
    pub scope: String,
    /// The session it belongs to, for per-session instances.
    pub session: Option<String>,
    /// Upstream artifacts it reads.
    pub inputs: Vec<NodeId>,
    /// Upstream artifacts it reads when some stage provides them for this config (e.g. the
    /// report reads `merge[site]` where the site has several sessions); the planner moves
    /// those that exist into `inputs` and drops the others.
    pub optional_inputs: Vec<NodeId>,
    /// Input files it reads (hashed into the cache key).
    pub input_files: Vec<PathBuf>,
}

impl Instance {
    /// A per-session instance.
    pub fn session(name: &str, inputs: Vec<NodeId>, input_files: Vec<PathBuf>) -> Self {
        Instance {
            scope: name.to_string(),
            session: Some(name.to_string()),
            inputs,
            optional_inputs: Vec::new(),
            input_files,
        }
    }

    /// A site-wide instance.
    pub fn site(inputs: Vec<NodeId>) -> Self {
        Instance {
            scope: SITE_SCOPE.to_string(),
            session: None,
            inputs,
            optional_inputs: Vec::new(),
            input_files: Vec::new(),
        }
    }

    /// Add inputs read only where they exist.
    pub fn with_optional(mut self, optional: Vec<NodeId>) -> Self {
        self.optional_inputs = optional;
        self
    }
}

/// Documentation of one parameter key (for `init` and docs/config.md).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamDoc {
    /// Key (dotted for nested tables).
    pub key: &'static str,
    /// Unit, or "" for none.
    pub unit: &'static str,
    /// What it does.
    pub help: &'static str,
    /// The values it may take (checked after defaults are filled; docs/config.md lists them).
    pub allowed: Allowed,
}

/// A recorded, non-fatal problem (repaired input, fallback used, outlier rejected, ...).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Warning {
    /// Short machine-readable code, e.g. `rows_out_of_order`.
    pub code: String,
    /// Human-readable message.
    pub message: String,
    /// File it concerns, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub file: Option<String>,
    /// How many occurrences.
    #[serde(default)]
    pub count: u64,
    /// The first few line numbers concerned (CSV), if any.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub first_lines: Vec<u64>,
}

impl Warning {
    /// A warning with a code and message.
    pub fn new(code: &str, message: impl Into<String>) -> Self {
        Warning {
            code: code.to_string(),
            message: message.into(),
            file: None,
            count: 1,
            first_lines: Vec::new(),
        }
    }

    /// Attach the file.
    pub fn in_file(mut self, file: impl Into<String>) -> Self {
        self.file = Some(file.into());
        self
    }

    /// Set the count and first lines.
    pub fn with_lines(mut self, count: u64, first_lines: Vec<u64>) -> Self {
        self.count = count;
        self.first_lines = first_lines;
        self
    }
}

/// A file to copy from the artifact folder into the output tree.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Publish {
    /// Path relative to the artifact folder.
    pub from: String,
    /// Path relative to the output folder.
    pub to: String,
}

/// What a stage run leaves besides its files: warnings, published files, summary entries.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct StageRecord {
    /// Warnings, in the order recorded.
    pub warnings: Vec<Warning>,
    /// Files to publish.
    pub publish: Vec<Publish>,
    /// Entries for `summary.json` (merged under `sessions.<session>` or at the top level).
    pub summary: serde_json::Map<String, serde_json::Value>,
}

/// The manifest the engine writes into each finished artifact folder.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Manifest {
    /// Stage name.
    pub stage: String,
    /// Stage version.
    pub version: u32,
    /// Scope.
    pub scope: String,
    /// Cache key (hex BLAKE3).
    pub key: String,
    /// Wall time of the run, s.
    pub wall_s: f64,
    /// CPU time (user + system, all threads) of the process while the node ran, s — only when
    /// no other node ran at the same time (otherwise it cannot be attributed: `null`).
    #[serde(default)]
    pub cpu_s: Option<f64>,
    /// Peak resident set size of the process while the node ran (the high-water mark is reset
    /// when it starts), bytes — only when no other node ran at the same time, else `null`.
    #[serde(default)]
    pub peak_rss_bytes: Option<u64>,
    /// What the stage recorded.
    pub record: StageRecord,
    /// Every file of the artifact (relative path → size and BLAKE3), checked before the
    /// artifact is served from the cache. Empty in manifests of older versions.
    #[serde(default)]
    pub files: BTreeMap<String, ArtifactFile>,
}

/// One file of an artifact as recorded in its manifest.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ArtifactFile {
    /// Size, bytes.
    pub size_bytes: u64,
    /// BLAKE3 of the content, hex.
    pub blake3: String,
}

impl Manifest {
    /// Read the manifest of an artifact folder.
    ///
    /// # Errors
    ///
    /// [`CoreError`] when `manifest.json` cannot be read or parsed.
    pub fn read(artifact_dir: &Path) -> Result<Manifest, CoreError> {
        crate::atomic::read_json(&artifact_dir.join(MANIFEST_FILE))
    }
}

/// Errors a stage returns.
#[derive(Debug, thiserror::Error)]
pub enum StageError {
    /// The stage was wired wrongly (an input it needs was not declared).
    #[error("stage wiring: {0}")]
    Wiring(String),
    /// Parameters do not fit the stage.
    #[error("invalid parameters: {0}")]
    Params(String),
    /// The resolved parameters do not deserialise into the stage's parameter type.
    #[error("invalid parameters: {0}")]
    ParamsJson(#[source] serde_json::Error),
    /// A core helper failed.
    #[error(transparent)]
    Core(#[from] CoreError),
    /// A stage-specific error: the stage crate's own typed error, boxed because core cannot
    /// name the stage crates' types. Display and `source()` are the inner error's; recover the
    /// type with [`StageError::stage_error`].
    #[error(transparent)]
    Failed(Box<dyn std::error::Error + Send + Sync>),
    /// A plain message from a stage, with no underlying error.
    #[error("{0}")]
    Message(String),
}

impl StageError {
    /// Wrap a stage-specific error.
    pub fn failed(e: impl std::error::Error + Send + Sync + 'static) -> Self {
        StageError::Failed(Box::new(e))
    }

    /// A plain message.
    pub fn msg(m: impl Into<String>) -> Self {
        StageError::Message(m.into())
    }

    /// The stage-specific error of a [`StageError::Failed`], when it is an `E`.
    pub fn stage_error<E: std::error::Error + 'static>(&self) -> Option<&E> {
        match self {
            StageError::Failed(e) => e.downcast_ref::<E>(),
            _ => None,
        }
    }
}

/// Progress callback: (done, total, unit of work).
pub type ProgressFn<'a> = &'a (dyn Fn(u64, u64) + Send + Sync);

/// What a running stage sees.
pub struct StageContext<'a> {
    /// The site configuration.
    pub site: &'a SiteConfig,
    /// Scope of this instance.
    pub scope: &'a str,
    /// The session, for per-session instances.
    pub session: Option<&'a Session>,
    /// Resolved parameters (canonical JSON).
    pub params: &'a serde_json::Value,
    /// Upstream artifacts: node id and its folder.
    pub inputs: &'a [(NodeId, PathBuf)],
    /// Input files of this instance.
    pub input_files: &'a [PathBuf],
    /// The (empty, temporary) folder to write outputs into.
    pub artifact_dir: &'a Path,
    progress: ProgressFn<'a>,
    record: StageRecord,
}

impl fmt::Debug for StageContext<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("StageContext")
            .field("scope", &self.scope)
            .field("artifact_dir", &self.artifact_dir)
            .finish()
    }
}

impl<'a> StageContext<'a> {
    /// Build a context (the engine, and stage tests, call this).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        site: &'a SiteConfig,
        scope: &'a str,
        session: Option<&'a Session>,
        params: &'a serde_json::Value,
        inputs: &'a [(NodeId, PathBuf)],
        input_files: &'a [PathBuf],
        artifact_dir: &'a Path,
        progress: ProgressFn<'a>,
    ) -> Self {
        StageContext {
            site,
            scope,
            session,
            params,
            inputs,
            input_files,
            artifact_dir,
            progress,
            record: StageRecord::default(),
        }
    }

    /// Deserialize the resolved parameters into the stage's typed params.
    ///
    /// # Errors
    ///
    /// [`StageError::ParamsJson`] when the resolved parameters do not deserialise into `P`.
    pub fn params<P: DeserializeOwned>(&self) -> Result<P, StageError> {
        serde_json::from_value(self.params.clone()).map_err(StageError::ParamsJson)
    }

    /// The session of a per-session instance, or a wiring error.
    ///
    /// # Errors
    ///
    /// [`StageError::Wiring`] when the instance is not per-session.
    pub fn session(&self) -> Result<&'a Session, StageError> {
        self.session
            .ok_or_else(|| StageError::Wiring(format!("`{}` is not a session scope", self.scope)))
    }

    /// The artifact folder of the one input from `stage` (same scope preferred).
    ///
    /// # Errors
    ///
    /// [`StageError::Wiring`] when there is no input from `stage`, or several and none of this
    /// scope.
    pub fn input(&self, stage: &str) -> Result<&'a Path, StageError> {
        let all: Vec<&(NodeId, PathBuf)> = self
            .inputs
            .iter()
            .filter(|(n, _)| n.stage == stage)
            .collect();
        if let Some((_, p)) = all.iter().find(|(n, _)| n.scope == self.scope) {
            return Ok(p.as_path());
        }
        match all.as_slice() {
            [(_, p)] => Ok(p.as_path()),
            [] => Err(StageError::Wiring(format!(
                "no input from stage `{stage}` for scope `{}`",
                self.scope
            ))),
            _ => Err(StageError::Wiring(format!(
                "several inputs from stage `{stage}`; use inputs_of"
            ))),
        }
    }

    /// The artifact folder of the input from `stage` for `scope` (for nodes that read several
    /// sessions and must keep the config's order, not the scopes' sort order).
    ///
    /// # Errors
    ///
    /// [`StageError::Wiring`] when there is no input from `stage` for `scope`.
    pub fn input_of(&self, stage: &str, scope: &str) -> Result<&'a Path, StageError> {
        self.inputs
            .iter()
            .find(|(n, _)| n.stage == stage && n.scope == scope)
            .map(|(_, p)| p.as_path())
            .ok_or_else(|| {
                StageError::Wiring(format!(
                    "no input from stage `{stage}` for scope `{scope}` (node `{}`)",
                    self.scope
                ))
            })
    }

    /// All inputs from `stage`, sorted by scope.
    pub fn inputs_of(&self, stage: &str) -> Vec<(&'a str, &'a Path)> {
        let mut v: Vec<(&'a str, &'a Path)> = self
            .inputs
            .iter()
            .filter(|(n, _)| n.stage == stage)
            .map(|(n, p)| (n.scope.as_str(), p.as_path()))
            .collect();
        v.sort();
        v
    }

    /// Record a warning.
    pub fn warn(&mut self, w: Warning) {
        self.record.warnings.push(w);
    }

    /// Ask the engine to copy `artifact_rel` (inside the artifact folder) to `output_rel`
    /// (inside the output folder) when the run succeeds (and again on cache hits).
    pub fn publish(&mut self, artifact_rel: &str, output_rel: &str) {
        self.record.publish.push(Publish {
            from: artifact_rel.to_string(),
            to: output_rel.to_string(),
        });
    }

    /// Add an entry to summary.json for this scope.
    pub fn summary(&mut self, key: &str, value: serde_json::Value) {
        self.record.summary.insert(key.to_string(), value);
    }

    /// Report progress.
    pub fn progress(&self, done: u64, total: u64) {
        (self.progress)(done, total);
    }

    /// What was recorded so far.
    pub fn record(&self) -> &StageRecord {
        &self.record
    }

    /// Take the record (the engine calls this after `run`).
    pub fn into_record(self) -> StageRecord {
        self.record
    }
}

/// A pipeline stage. Implementations are registered with the engine by the binary.
pub trait Stage: Send + Sync {
    /// Unique stage name (also its cache folder).
    fn name(&self) -> &'static str;
    /// Version: bump whenever outputs for the same inputs and params would change. The cache
    /// key also holds the code fingerprint of [`Stage::package`], so a code change reruns the
    /// stage even when this is not bumped; bump it to say *why* in `status`.
    fn version(&self) -> u32;
    /// The Cargo package the stage is implemented in (`env!("CARGO_PKG_NAME")`): its sources,
    /// those of the workspace crates it depends on, and their locked dependencies go into the
    /// cache key.
    fn package(&self) -> &'static str;
    /// One line saying what it does.
    fn about(&self) -> &'static str;
    /// The config section holding its parameters, if it has any.
    fn section(&self) -> Option<&'static str> {
        None
    }
    /// Default parameters as JSON (for `init` and docs); `null` when it has none.
    fn default_params(&self) -> serde_json::Value {
        serde_json::Value::Null
    }
    /// Documentation of each parameter key.
    fn param_docs(&self) -> &'static [ParamDoc] {
        &[]
    }
    /// Parse and validate the parameters from the config, filling defaults.
    ///
    /// # Errors
    ///
    /// [`ConfigError`] at the offending key when the stage's section has an unknown key, a
    /// value of the wrong type or a value outside its documented range.
    fn resolve_params(&self, _doc: &ConfigDoc) -> Result<serde_json::Value, ConfigError> {
        Ok(serde_json::Value::Null)
    }
    /// The instances (DAG nodes) this stage contributes for a site config.
    ///
    /// # Errors
    ///
    /// [`ConfigError`] when the parameters or the sessions the stage needs are invalid (e.g. an
    /// unknown reference session or input file).
    fn instances(&self, site: &SiteConfig) -> Result<Vec<Instance>, ConfigError>;
    /// Extra checks for `seachange validate` (e.g. that input files parse); returns warnings.
    ///
    /// # Errors
    ///
    /// [`StageError`] when a check fails outright (an input that cannot be read or parsed).
    fn validate(
        &self,
        _site: &SiteConfig,
        _instance: &Instance,
        _params: &serde_json::Value,
    ) -> Result<Vec<Warning>, StageError> {
        Ok(Vec::new())
    }
    /// Do the work, writing into `ctx.artifact_dir`.
    ///
    /// # Errors
    ///
    /// [`StageError::Params`] / [`StageError::ParamsJson`] for unusable parameters,
    /// [`StageError::Wiring`] for a missing input, and the stage's own failures (unreadable
    /// inputs, unwritable outputs, a computation that cannot proceed).
    fn run(&self, ctx: &mut StageContext<'_>) -> Result<(), StageError>;
}

/// Resolve typed parameters from `section` (defaults when absent) into JSON, checking every
/// documented key against its declared range ([`check_section`]).
///
/// # Errors
///
/// [`ConfigError`] when the section does not parse into `P` or a key is outside its documented
/// range.
pub fn resolve_typed<P>(
    doc: &ConfigDoc,
    section: &str,
    docs: &[ParamDoc],
) -> Result<serde_json::Value, ConfigError>
where
    P: DeserializeOwned + Serialize + Default,
{
    resolve_checked::<P, String>(doc, section, docs, |_| Ok(()))
}

/// The typed parameters of `section` (defaults filled) after the range check of every key in
/// `docs` and then the stage's own (cross-field) checks; a failed check becomes a config error
/// naming the section. For stages that need their parameters when declaring instances.
///
/// # Errors
///
/// [`ConfigError::File`] (naming the section) when the section does not parse into `P`, a key
/// is outside its documented range, or `check` fails.
pub fn typed_checked<P, E>(
    doc: &ConfigDoc,
    section: &str,
    docs: &[ParamDoc],
    check: impl FnOnce(&P) -> Result<(), E>,
) -> Result<P, ConfigError>
where
    P: DeserializeOwned + Serialize + Default,
    E: fmt::Display,
{
    let p: P = doc.section(section)?.unwrap_or_default();
    let json = serde_json::to_value(&p).map_err(|e| ConfigError::File {
        file: doc.path.clone(),
        message: format!("[{section}]: {e}"),
    })?;
    check_section(doc, section, docs, &json)?;
    check(&p).map_err(|e| ConfigError::File {
        file: doc.path.clone(),
        message: format!("[{section}] {e}"),
    })?;
    Ok(p)
}

/// Resolve typed parameters (defaults filled), check their ranges and run the stage's own
/// checks ([`typed_checked`]), as JSON.
///
/// # Errors
///
/// As [`typed_checked`].
pub fn resolve_checked<P, E>(
    doc: &ConfigDoc,
    section: &str,
    docs: &[ParamDoc],
    check: impl FnOnce(&P) -> Result<(), E>,
) -> Result<serde_json::Value, ConfigError>
where
    P: DeserializeOwned + Serialize + Default,
    E: fmt::Display,
{
    let p: P = typed_checked(doc, section, docs, check)?;
    serde_json::to_value(&p).map_err(|e| ConfigError::File {
        file: doc.path.clone(),
        message: format!("[{section}]: {e}"),
    })
}

/// Default typed parameters as JSON.
pub fn default_typed<P: Serialize + Default>() -> serde_json::Value {
    serde_json::to_value(P::default()).unwrap_or(serde_json::Value::Null)
}

/// Canonical JSON text: object keys sorted recursively, no whitespace. Used for hashing.
pub fn canonical_json(v: &serde_json::Value) -> String {
    fn canon(v: &serde_json::Value) -> serde_json::Value {
        match v {
            serde_json::Value::Object(m) => {
                let mut keys: Vec<&String> = m.keys().collect();
                keys.sort();
                let mut out = serde_json::Map::new();
                for k in keys {
                    out.insert(k.clone(), canon(&m[k]));
                }
                serde_json::Value::Object(out)
            }
            serde_json::Value::Array(a) => serde_json::Value::Array(a.iter().map(canon).collect()),
            other => other.clone(),
        }
    }
    canon(v).to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn canonical_sorts_keys() {
        let a = serde_json::json!({"b": 1, "a": {"d": 2, "c": [3, {"z": 1, "y": 2}]}});
        assert_eq!(
            canonical_json(&a),
            r#"{"a":{"c":[3,{"y":2,"z":1}],"d":2},"b":1}"#
        );
    }

    #[derive(Debug, Default, Serialize, Deserialize, PartialEq)]
    #[serde(deny_unknown_fields, default)]
    struct P {
        cell_m: f64,
        method: String,
    }

    #[test]
    fn typed_params_defaults_and_errors() {
        let doc = ConfigDoc::from_text(Path::new("c.toml"), "[grid]\ncell_m = 0.1\n");
        let v = resolve_typed::<P>(&doc, "grid", &[]).unwrap();
        assert_eq!(v["cell_m"], 0.1);
        let v = resolve_typed::<P>(&doc, "other", &[]).unwrap();
        assert_eq!(v["cell_m"], 0.0);
        let doc = ConfigDoc::from_text(Path::new("c.toml"), "[grid]\n\ncel_m = 0.1\n");
        let e = resolve_typed::<P>(&doc, "grid", &[])
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("c.toml:3:1"), "{e}");
        assert!(e.contains("did you mean `cell_m`"), "{e}");
    }

    #[test]
    fn typed_params_are_range_checked_before_the_stage_check() {
        const DOCS: &[ParamDoc] = &[ParamDoc {
            key: "cell_m",
            unit: "m",
            help: "cell",
            allowed: Allowed::positive(10.0),
        }];
        let doc = ConfigDoc::from_text(Path::new("c.toml"), "[grid]\n\ncell_m = 20\n");
        let e = resolve_checked::<P, String>(&doc, "grid", DOCS, |_| Err("cross".into()))
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "c.toml:3:1: [grid] cell_m = 20: must be a number in (0, 10] m"
        );
        let doc = ConfigDoc::from_text(Path::new("c.toml"), "[grid]\ncell_m = 2\n");
        let e = resolve_checked::<P, String>(&doc, "grid", DOCS, |_| Err("cross".into()))
            .unwrap_err()
            .to_string();
        assert_eq!(e, "c.toml: [grid] cross");
    }

    #[derive(Debug, thiserror::Error)]
    #[error("stage-specific: {0}")]
    struct Specific(&'static str, #[source] std::io::Error);

    #[test]
    fn stage_errors_keep_their_messages_and_types() {
        use std::error::Error as _;
        assert_eq!(StageError::msg("no pings").to_string(), "no pings");
        let e = StageError::failed(Specific("x", std::io::Error::other("disk")));
        assert_eq!(e.to_string(), "stage-specific: x");
        // transparent: the inner error's source chain is kept
        assert_eq!(e.source().map(|s| s.to_string()).as_deref(), Some("disk"));
        assert_eq!(e.stage_error::<Specific>().map(|s| s.0), Some("x"));
        assert!(StageError::msg("m").stage_error::<Specific>().is_none());
        let json = serde_json::from_str::<u32>("\"a\"").map_err(StageError::ParamsJson);
        let text = json.map_err(|e| e.to_string()).unwrap_err();
        assert!(
            text.starts_with("invalid parameters: invalid type"),
            "{text}"
        );
    }
}
