//! Content hashing with a stat cache, cache keys, and the on-disk cache layout.
//!
//! Layout under `<output.dir>/.cache/`:
//!
//! ```text
//! artifacts/<stage>/<scope>/<key>/     finished artifacts (contain manifest.json)
//! tmp/                                 runs in progress (deleted at the start of every run)
//! stat.json                            path → {size, mtime_ns, inode, blake3}
//! state.json                           what each node looked like at its last run (for explain)
//! lock                                 held (flock) by the running process
//! ```

use crate::PipelineError;
use seachange_core::CoreError;
use seachange_core::atomic::{read_json, write_json_atomic};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// Cache folder of an output folder.
pub fn cache_dir(output_dir: &Path) -> PathBuf {
    output_dir.join(".cache")
}

/// Artifact folder of a node with a key.
pub fn artifact_dir(output_dir: &Path, stage: &str, scope: &str, key: &str) -> PathBuf {
    cache_dir(output_dir)
        .join("artifacts")
        .join(stage)
        .join(scope)
        .join(key)
}

/// One stat-cache entry.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct StatEntry {
    /// File size, bytes.
    pub size: u64,
    /// Modification time, ns since the epoch.
    pub mtime_ns: i128,
    /// Inode number (0 where unknown).
    pub inode: u64,
    /// BLAKE3 of the content, hex.
    pub blake3: String,
}

/// Hashes files, reusing hashes of files whose (size, mtime_ns, inode) did not change.
#[derive(Debug, Default)]
pub struct StatCache {
    entries: Mutex<BTreeMap<String, StatEntry>>,
    path: Option<PathBuf>,
    rehashed: Mutex<u64>,
}

fn stat_of(path: &Path) -> std::io::Result<(u64, i128, u64)> {
    let md = std::fs::metadata(path)?;
    let mtime_ns = md
        .modified()
        .ok()
        .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
        .map(|d| d.as_nanos() as i128)
        .unwrap_or(0);
    #[cfg(unix)]
    let inode = std::os::unix::fs::MetadataExt::ino(&md);
    #[cfg(not(unix))]
    let inode = 0u64;
    Ok((md.len(), mtime_ns, inode))
}

/// BLAKE3 of a file's content, hex.
pub fn hash_file(path: &Path) -> Result<String, CoreError> {
    let mut f = std::fs::File::open(path).map_err(|e| CoreError::io(path, "opening", e))?;
    let mut h = blake3::Hasher::new();
    let mut buf = vec![0u8; 1 << 20];
    loop {
        let n = f
            .read(&mut buf)
            .map_err(|e| CoreError::io(path, "reading", e))?;
        if n == 0 {
            break;
        }
        h.update(&buf[..n]);
    }
    Ok(h.finalize().to_hex().to_string())
}

impl StatCache {
    /// Load the stat cache of an output folder (empty when absent or unreadable).
    pub fn load(output_dir: &Path) -> Self {
        let path = cache_dir(output_dir).join("stat.json");
        let entries: BTreeMap<String, StatEntry> = read_json(&path).unwrap_or_default();
        StatCache {
            entries: Mutex::new(entries),
            path: Some(path),
            rehashed: Mutex::new(0),
        }
    }

    /// Content hash of `path`.
    pub fn hash(&self, path: &Path) -> Result<String, PipelineError> {
        let (size, mtime_ns, inode) = stat_of(path).map_err(|source| PipelineError::InputFile {
            path: path.to_path_buf(),
            source,
        })?;
        let key = path.to_string_lossy().into_owned();
        if let Ok(entries) = self.entries.lock()
            && let Some(e) = entries.get(&key)
            && e.size == size
            && e.mtime_ns == mtime_ns
            && e.inode == inode
        {
            return Ok(e.blake3.clone());
        }
        let blake3 = hash_file(path)?;
        if let Ok(mut r) = self.rehashed.lock() {
            *r += 1;
        }
        if let Ok(mut entries) = self.entries.lock() {
            entries.insert(
                key,
                StatEntry {
                    size,
                    mtime_ns,
                    inode,
                    blake3: blake3.clone(),
                },
            );
        }
        Ok(blake3)
    }

    /// Remember the hash of a file just written (an artifact file), with its current stat, so
    /// the next verification does not reread it.
    pub fn record(&self, path: &Path, blake3: &str) {
        if let (Ok((size, mtime_ns, inode)), Ok(mut entries)) = (stat_of(path), self.entries.lock())
        {
            entries.insert(
                path.to_string_lossy().into_owned(),
                StatEntry {
                    size,
                    mtime_ns,
                    inode,
                    blake3: blake3.to_string(),
                },
            );
        }
    }

    /// How many files were actually read and hashed (not served from the stat cache).
    pub fn rehashed(&self) -> u64 {
        self.rehashed.lock().map(|r| *r).unwrap_or(0)
    }

    /// Persist (atomically).
    pub fn save(&self) -> Result<(), CoreError> {
        if let (Some(path), Ok(entries)) = (&self.path, self.entries.lock()) {
            write_json_atomic(path, &*entries)?;
        }
        Ok(())
    }
}

/// Everything a node's key is computed from (kept to explain reruns).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KeyInputs {
    /// Stage name.
    pub stage: String,
    /// Stage version.
    pub version: u32,
    /// Code fingerprint: workspace crate (and `<crate> (dependencies)`) → hash
    /// ([`crate::code_fingerprint::CodeTable::fingerprint_of`]).
    #[serde(default)]
    pub code: BTreeMap<String, String>,
    /// Resolved params.
    pub params: serde_json::Value,
    /// Canonical context JSON.
    pub context: String,
    /// Upstream node → its key.
    pub inputs: BTreeMap<String, String>,
    /// Input file (relative to the config folder where possible) → content hash.
    pub files: BTreeMap<String, String>,
}

impl KeyInputs {
    /// The cache key: BLAKE3 over a length-prefixed serialisation of every field.
    pub fn key(&self) -> String {
        let mut h = blake3::Hasher::new();
        let mut put = |s: &str| {
            h.update(&(s.len() as u64).to_le_bytes());
            h.update(s.as_bytes());
        };
        put("seachange-cache-v2");
        put(&self.stage);
        put(&self.version.to_string());
        for (k, v) in &self.code {
            put(k);
            put(v);
        }
        put(&seachange_core::stage::canonical_json(&self.params));
        put(&self.context);
        for (k, v) in &self.inputs {
            put(k);
            put(v);
        }
        for (k, v) in &self.files {
            put(k);
            put(v);
        }
        h.finalize().to_hex().to_string()
    }
}

/// The record of the last run of every node (for explaining what changed).
pub type RunState = BTreeMap<String, KeyInputs>;

/// Load `state.json` (empty when absent).
pub fn load_state(output_dir: &Path) -> RunState {
    read_json(&cache_dir(output_dir).join("state.json")).unwrap_or_default()
}

/// Save `state.json`.
pub fn save_state(output_dir: &Path, state: &RunState) -> Result<(), CoreError> {
    write_json_atomic(&cache_dir(output_dir).join("state.json"), state)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stat_cache_reuses_and_detects_change() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("a.csv");
        std::fs::write(&f, "x").unwrap();
        let c = StatCache::load(dir.path());
        let h1 = c.hash(&f).unwrap();
        let h2 = c.hash(&f).unwrap();
        assert_eq!(h1, h2);
        assert_eq!(c.rehashed(), 1);
        std::fs::write(&f, "y").unwrap();
        let h3 = c.hash(&f).unwrap();
        assert_ne!(h1, h3);
    }

    #[test]
    fn key_depends_on_every_field() {
        let base = KeyInputs {
            stage: "s".into(),
            version: 1,
            code: BTreeMap::from([("c".to_string(), "h".to_string())]),
            params: serde_json::json!({"a": 1}),
            context: "{}".into(),
            inputs: BTreeMap::new(),
            files: BTreeMap::new(),
        };
        let k = base.key();
        let mut v = base.clone();
        v.version = 2;
        assert_ne!(v.key(), k);
        let mut p = base.clone();
        p.params = serde_json::json!({"a": 2});
        assert_ne!(p.key(), k);
        let mut c = base.clone();
        c.code.insert("c".into(), "h2".into());
        assert_ne!(c.key(), k);
        let mut f = base.clone();
        f.files.insert("x".into(), "h".into());
        assert_ne!(f.key(), k);
        assert_eq!(base.clone().key(), k);
    }
}
