//! Verified artifacts: every artifact's manifest lists its files with size and BLAKE3
//! ([`file_list`], written by the engine when the node finishes), and an artifact is served from
//! the cache only when its files still match that list ([`verify`]). `seachange verify` also
//! checks the published copies in the output tree ([`verify_published`]).

use crate::cache::{StatCache, hash_file};
use seachange_core::CoreError;
use seachange_core::stage::{ArtifactFile, MANIFEST_FILE, Manifest};
use std::collections::BTreeMap;
use std::path::Path;

/// Relative paths (with `/`) of every file under `dir`, recursively, sorted.
fn walk(root: &Path, dir: &Path, out: &mut Vec<String>) -> Result<(), CoreError> {
    let rd = std::fs::read_dir(dir).map_err(|e| CoreError::io(dir, "listing", e))?;
    let mut entries: Vec<std::path::PathBuf> =
        rd.filter_map(|e| e.ok().map(|e| e.path())).collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            walk(root, &p, out)?;
        } else if let Ok(rel) = p.strip_prefix(root) {
            out.push(rel.to_string_lossy().replace('\\', "/"));
        }
    }
    Ok(())
}

/// Every file of an artifact folder except its manifest, with size and BLAKE3.
pub fn file_list(dir: &Path) -> Result<BTreeMap<String, ArtifactFile>, CoreError> {
    use rayon::prelude::*;
    let mut rels = Vec::new();
    walk(dir, dir, &mut rels)?;
    rels.retain(|r| r != MANIFEST_FILE);
    // Files are hashed in parallel (an artifact holds a few large GeoTIFFs); the map is
    // ordered by name whatever the order they finish in.
    rels.into_par_iter()
        .map(|rel| {
            let path = dir.join(&rel);
            let size_bytes = std::fs::metadata(&path)
                .map_err(|e| CoreError::io(&path, "reading the size of", e))?
                .len();
            let blake3 = hash_file(&path)?;
            Ok((rel, ArtifactFile { size_bytes, blake3 }))
        })
        .collect()
}

/// Problems of an artifact folder against its manifest's file list, empty when it is intact.
/// With a stat cache, files whose size, mtime and inode are unchanged are not reread.
pub fn verify(dir: &Path, manifest: &Manifest, stat: Option<&StatCache>) -> Vec<String> {
    let mut problems = Vec::new();
    let mut present = Vec::new();
    if let Err(e) = walk(dir, dir, &mut present) {
        return vec![e.to_string()];
    }
    present.retain(|r| r != MANIFEST_FILE);
    if manifest.files.is_empty() && !present.is_empty() {
        return vec!["the manifest lists no files (written by an older seachange)".into()];
    }
    for (rel, want) in &manifest.files {
        let path = dir.join(rel);
        let size = std::fs::metadata(&path).map(|m| m.len());
        match size {
            Err(_) => problems.push(format!("{rel} is missing")),
            Ok(n) if n != want.size_bytes => {
                problems.push(format!("{rel} has {n} bytes, {} recorded", want.size_bytes));
            }
            Ok(_) => {
                let got = match stat {
                    Some(s) => s.hash(&path).map_err(|e| e.to_string()),
                    None => hash_file(&path).map_err(|e| e.to_string()),
                };
                match got {
                    Ok(h) if h == want.blake3 => {}
                    Ok(_) => {
                        problems.push(format!("{rel} content differs from its recorded BLAKE3"))
                    }
                    Err(e) => problems.push(e),
                }
            }
        }
    }
    for rel in present.iter().filter(|r| !manifest.files.contains_key(*r)) {
        problems.push(format!("{rel} is not in the manifest"));
    }
    problems
}

/// Problems of the published copies of an artifact's files in the output tree (missing or
/// different from the artifact's recorded content), empty when they match.
pub fn verify_published(out_dir: &Path, manifest: &Manifest) -> Vec<String> {
    let mut problems = Vec::new();
    for p in &manifest.record.publish {
        let Some(want) = manifest.files.get(&p.from) else {
            problems.push(format!("{} is published but not in the manifest", p.from));
            continue;
        };
        let dst = out_dir.join(&p.to);
        match hash_file(&dst) {
            Ok(h) if h == want.blake3 => {}
            Ok(_) => problems.push(format!("{} differs from its artifact", p.to)),
            Err(_) => problems.push(format!("{} is missing", p.to)),
        }
    }
    problems
}

#[cfg(test)]
mod tests {
    use super::*;
    use seachange_core::stage::{Publish, StageRecord};

    fn manifest_of(dir: &Path) -> Manifest {
        Manifest {
            stage: "s".into(),
            version: 1,
            scope: "site".into(),
            key: "k".into(),
            wall_s: 0.0,
            cpu_s: None,
            peak_rss_bytes: None,
            record: StageRecord::default(),
            files: file_list(dir).unwrap(),
        }
    }

    #[test]
    fn detects_edit_truncation_deletion_and_extra_files() {
        let d = tempfile::tempdir().unwrap();
        std::fs::create_dir_all(d.path().join("sub")).unwrap();
        std::fs::write(d.path().join("a.csv"), "1,2,3\n").unwrap();
        std::fs::write(d.path().join("sub/b.bin"), [0u8; 100]).unwrap();
        std::fs::write(d.path().join(MANIFEST_FILE), "{}").unwrap();
        let m = manifest_of(d.path());
        assert_eq!(m.files.len(), 2, "the manifest itself is not listed");
        assert!(verify(d.path(), &m, None).is_empty());
        // Same size, other content.
        std::fs::write(d.path().join("a.csv"), "1,2,4\n").unwrap();
        assert!(verify(d.path(), &m, None)[0].contains("a.csv content differs"));
        std::fs::write(d.path().join("a.csv"), "1,2,3\n").unwrap();
        std::fs::write(d.path().join("sub/b.bin"), [0u8; 10]).unwrap();
        assert!(verify(d.path(), &m, None)[0].contains("10 bytes, 100 recorded"));
        std::fs::remove_file(d.path().join("sub/b.bin")).unwrap();
        assert!(verify(d.path(), &m, None)[0].contains("sub/b.bin is missing"));
        std::fs::write(d.path().join("sub/b.bin"), [0u8; 100]).unwrap();
        std::fs::write(d.path().join("extra"), "x").unwrap();
        assert_eq!(
            verify(d.path(), &m, None),
            vec!["extra is not in the manifest"]
        );
    }

    #[test]
    fn published_copies_are_compared_with_the_artifact() {
        let art = tempfile::tempdir().unwrap();
        let out = tempfile::tempdir().unwrap();
        std::fs::write(art.path().join("x.csv"), "abc").unwrap();
        let mut m = manifest_of(art.path());
        m.record.publish.push(Publish {
            from: "x.csv".into(),
            to: "sessions/a/x.csv".into(),
        });
        assert_eq!(
            verify_published(out.path(), &m),
            vec!["sessions/a/x.csv is missing"]
        );
        std::fs::create_dir_all(out.path().join("sessions/a")).unwrap();
        std::fs::write(out.path().join("sessions/a/x.csv"), "abd").unwrap();
        assert!(verify_published(out.path(), &m)[0].contains("differs"));
        std::fs::write(out.path().join("sessions/a/x.csv"), "abc").unwrap();
        assert!(verify_published(out.path(), &m).is_empty());
    }
}
