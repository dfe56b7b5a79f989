//! Atomic file writes: write a sibling temporary file, fsync, then rename into place.
//!
//! A reader never sees a partially written file under the final name, and a crash leaves at
//! most a `*.tmp-*` file behind, which is never mistaken for a valid output.

use crate::CoreError;
use std::io::Write;
use std::path::{Path, PathBuf};

/// A hidden temporary sibling of `path` that ends with `path`'s file name, so writers that pick
/// a format by extension (GDAL drivers) still do.
pub fn temp_sibling(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".to_string());
    path.with_file_name(format!(".tmp-{}-{name}", std::process::id()))
}

/// Run `write` on a [`temp_sibling`] of `path`, then rename it into place; when `write` fails
/// the temporary is removed and nothing appears under `path`. `rename_err` maps a failed
/// rename into the caller's error type. For writers that need a path (GDAL, LAS).
///
/// # Errors
///
/// `write`'s error when it fails (the temporary is removed), or `rename_err` of the I/O
/// error when the temporary cannot be renamed onto `path`.
pub fn write_via_temp<T, E>(
    path: &Path,
    write: impl FnOnce(&Path) -> Result<T, E>,
    rename_err: impl FnOnce(std::io::Error) -> E,
) -> Result<T, E> {
    let tmp = temp_sibling(path);
    let _ = std::fs::remove_file(&tmp);
    let value = match write(&tmp) {
        Ok(v) => v,
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            return Err(e);
        }
    };
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        rename_err(e)
    })?;
    Ok(value)
}

/// Write `bytes` to `path` atomically, creating parent folders.
///
/// # Errors
///
/// [`CoreError::Io`] when a parent folder cannot be created or the file cannot be written,
/// synced or renamed into place.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), CoreError> {
    write_atomic_with(path, |w| w.write_all(bytes))
}

/// Write to `path` atomically through a buffered writer produced by `fill`.
///
/// # Errors
///
/// [`CoreError::Io`] naming `path` (or the parent folder) when the folder cannot be
/// created, when creating, filling (`fill`'s error), flushing or syncing the temporary fails, or
/// when it cannot be renamed into place.
pub fn write_atomic_with(
    path: &Path,
    fill: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> std::io::Result<()>,
) -> Result<(), CoreError> {
    if let Some(parent) = path.parent()
        && !parent.as_os_str().is_empty()
    {
        std::fs::create_dir_all(parent).map_err(|e| CoreError::io(parent, "creating folder", e))?;
    }
    let tmp = temp_sibling(path);
    let result = (|| {
        let file = std::fs::File::create(&tmp)?;
        let mut w = std::io::BufWriter::new(file);
        fill(&mut w)?;
        let file = w.into_inner().map_err(|e| e.into_error())?;
        file.sync_all()?;
        Ok::<(), std::io::Error>(())
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(CoreError::io(path, "writing", e));
    }
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        CoreError::io(path, "renaming into place", e)
    })
}

/// Serialise `value` as pretty JSON (stable key order as produced by serde) and write atomically.
///
/// # Errors
///
/// [`CoreError::Json`] when `value` cannot be serialised; [`CoreError::Io`] as
/// [`write_atomic`].
///
/// # Examples
///
/// ```
/// use seachange_core::atomic::{read_json, write_json_atomic};
/// let dir = tempfile::tempdir()?;
/// let path = dir.path().join("deep/summary.json"); // parent folders are created
/// write_json_atomic(&path, &serde_json::json!({ "cells": 42 }))?;
/// let back: serde_json::Value = read_json(&path)?;
/// assert_eq!(back["cells"], 42);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn write_json_atomic<T: serde::Serialize>(path: &Path, value: &T) -> Result<(), CoreError> {
    let mut bytes = serde_json::to_vec_pretty(value).map_err(|source| CoreError::Json {
        path: path.to_path_buf(),
        source,
    })?;
    bytes.push(b'\n');
    write_atomic(path, &bytes)
}

/// Read and parse a JSON file.
///
/// # Errors
///
/// [`CoreError::Io`] when `path` cannot be read; [`CoreError::Json`] when its content is not
/// JSON of type `T`.
pub fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, CoreError> {
    let bytes = std::fs::read(path).map_err(|e| CoreError::io(path, "reading", e))?;
    serde_json::from_slice(&bytes).map_err(|source| CoreError::Json {
        path: path.to_path_buf(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_and_replaces() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a/b.txt");
        write_atomic(&p, b"one").unwrap();
        write_atomic(&p, b"two").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        let leftovers: Vec<_> = std::fs::read_dir(p.parent().unwrap())
            .unwrap()
            .filter_map(|e| e.ok())
            .filter(|e| e.file_name().to_string_lossy().contains(".tmp-"))
            .collect();
        assert!(leftovers.is_empty());
    }

    #[test]
    fn failed_fill_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.txt");
        let r = write_atomic_with(&p, |_| Err(std::io::Error::other("boom")));
        assert!(r.is_err());
        assert!(!p.exists());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }

    #[test]
    fn write_via_temp_renames_on_success_and_leaves_nothing_on_failure() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("d.laz");
        let n = write_via_temp(
            &p,
            |tmp| {
                assert!(
                    tmp.to_string_lossy().ends_with("d.laz"),
                    "{}",
                    tmp.display()
                );
                std::fs::write(tmp, b"x").map(|()| 7)
            },
            |e| e,
        )
        .unwrap();
        assert_eq!(n, 7);
        assert_eq!(std::fs::read(&p).unwrap(), b"x");
        let q = dir.path().join("e.tif");
        let r: Result<(), std::io::Error> = write_via_temp(
            &q,
            |tmp| {
                std::fs::write(tmp, b"partial")?;
                Err(std::io::Error::other("boom"))
            },
            |e| e,
        );
        assert!(r.is_err());
        assert!(!q.exists());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }
}
