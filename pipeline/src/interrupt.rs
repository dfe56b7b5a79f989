//! Clean stops. Finishing a node (writing its manifest and renaming its temporary folder into
//! place) and publishing a file happen under one commit lock ([`commit_guard`]). On SIGINT or
//! SIGTERM the CLI calls [`abandon`], which waits for a commit in flight, keeps the lock so no
//! other commit starts, and deletes the temporary folders of the nodes still running; the process
//! then exits. Every artifact folder is therefore complete or absent, every published file is
//! the old or the new one (atomic renames), and the output lock (`flock`) goes with the process.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, MutexGuard};

static COMMIT: Mutex<()> = Mutex::new(());
static IN_PROGRESS: Mutex<BTreeSet<PathBuf>> = Mutex::new(BTreeSet::new());

/// Hold this while making a node's results visible (manifest + rename, publishing).
pub fn commit_guard() -> MutexGuard<'static, ()> {
    COMMIT.lock().unwrap_or_else(|p| p.into_inner())
}

fn in_progress() -> MutexGuard<'static, BTreeSet<PathBuf>> {
    IN_PROGRESS.lock().unwrap_or_else(|p| p.into_inner())
}

/// A node started writing into `tmp`.
pub fn started(tmp: &Path) {
    in_progress().insert(tmp.to_path_buf());
}

/// The node writing into `tmp` finished (committed or cleaned up).
pub fn finished(tmp: &Path) {
    in_progress().remove(tmp);
}

/// Stop committing for good and delete the temporary folders of the nodes in progress.
/// Returns how many were deleted. Meant to be followed by process exit.
pub fn abandon() -> usize {
    std::mem::forget(commit_guard());
    let dirs: Vec<PathBuf> = in_progress().iter().cloned().collect();
    for d in &dirs {
        let _ = std::fs::remove_dir_all(d);
    }
    dirs.len()
}
