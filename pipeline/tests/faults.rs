//! Faults through the `seachange` binary: a disk that fills up during a stage, an output folder
//! that cannot be written, SIGINT/SIGTERM mid-run, and a second run on the same output. In each
//! case the error names what failed, finished artifacts stay valid, and the next run completes
//! with the same bytes as an undisturbed run.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;
use common::{differing, one_session_config, outputs, run_cli, seachange};
use seachange_core::stage::{MANIFEST_FILE, Manifest};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Every artifact folder under the cache: it must hold a manifest and match it.
fn assert_artifacts_intact(out: &Path) -> usize {
    let root = out.join(".cache/artifacts");
    let mut n = 0;
    for stage in std::fs::read_dir(&root).into_iter().flatten().flatten() {
        for scope in std::fs::read_dir(stage.path()).unwrap().flatten() {
            for key in std::fs::read_dir(scope.path()).unwrap().flatten() {
                let dir = key.path();
                assert!(
                    dir.join(MANIFEST_FILE).is_file(),
                    "{} has no manifest: a partial artifact",
                    dir.display()
                );
                let m = Manifest::read(&dir).unwrap();
                let problems = seachange_pipeline::artifact::verify(&dir, &m, None);
                assert!(problems.is_empty(), "{}: {problems:?}", dir.display());
                n += 1;
            }
        }
    }
    n
}

/// Nothing left in the cache's temporary folder.
fn assert_no_temporaries(out: &Path) {
    let left: Vec<PathBuf> = std::fs::read_dir(out.join(".cache/tmp"))
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.path())
        .collect();
    assert!(left.is_empty(), "temporary folders left: {left:?}");
}

/// Outputs of an undisturbed run of the one-session config.
fn reference() -> std::collections::BTreeMap<String, Vec<u8>> {
    let d = tempfile::tempdir().unwrap();
    let cfg = one_session_config(d.path(), "out");
    let (code, err) = run_cli(&cfg, &[]);
    assert_eq!(code, Some(0), "{err}");
    outputs(&d.path().join("out"))
}

fn assert_completes_like_reference(cfg: &Path, out: &Path) {
    let (code, err) = run_cli(cfg, &[]);
    assert_eq!(code, Some(0), "the run after the fault failed: {err}");
    let d = differing(&outputs(out), &reference());
    assert!(d.is_empty(), "differ from an undisturbed run: {d:?}");
    assert_artifacts_intact(out);
}

/// `bash -c 'trap "" XFSZ; ulimit -f KIB; exec seachange …'`: writes past KIB KiB fail with
/// EFBIG, as on a full disk, without touching the machine's disks.
#[test]
fn a_write_that_fails_mid_stage_names_the_stage_and_path_and_keeps_earlier_artifacts() {
    let d = tempfile::tempdir().unwrap();
    let cfg = one_session_config(d.path(), "out");
    let out = d.path().join("out");
    // The simulated bundle's files are < 1.6 MB; ingest writes a 2.2 MB sounding table.
    let o = std::process::Command::new("bash")
        .arg("-c")
        .arg(format!(
            "trap '' XFSZ; ulimit -f 2000; exec '{}' -q run '{}'",
            env!("CARGO_BIN_EXE_seachange"),
            cfg.display()
        ))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("ingest[pre]") && err.contains("pings.col") && err.contains("File too large"),
        "the error must name the node, the file and the cause: {err}"
    );
    assert!(out.join(".cache/artifacts/simulate").is_dir());
    assert!(!out.join(".cache/artifacts/ingest").exists());
    assert_no_temporaries(&out);
    assert_eq!(assert_artifacts_intact(&out), 1);
    assert_completes_like_reference(&cfg, &out);
}

/// A real full disk (ENOSPC) on a 4 MiB tmpfs, where this process may mount one (root in CI).
#[test]
fn a_full_disk_fails_the_node_cleanly_and_the_run_completes_after_space_is_freed() {
    let d = tempfile::tempdir().unwrap();
    let mnt = d.path().join("disk");
    std::fs::create_dir_all(&mnt).unwrap();
    let mounted = std::process::Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=4m", "tmpfs"])
        .arg(&mnt)
        .output()
        .is_ok_and(|o| o.status.success());
    if !mounted {
        eprintln!("skipped: cannot mount a tmpfs here (not root); the EFBIG test covers the path");
        return;
    }
    let out = mnt.join("out");
    let cfg = one_session_config(d.path(), &out.display().to_string());
    let (code, err) = run_cli(&cfg, &[]);
    let freed = std::process::Command::new("mount")
        .args(["-o", "remount,size=256m"])
        .arg(&mnt)
        .status()
        .is_ok_and(|s| s.success());
    let check = || {
        assert_eq!(code, Some(1), "{err}");
        assert!(
            err.contains("No space left on device") && err.contains(&out.display().to_string()),
            "the error must name the path and the cause: {err}"
        );
        assert_no_temporaries(&out);
        assert_artifacts_intact(&out);
        assert!(freed, "cannot grow the tmpfs");
        assert_completes_like_reference(&cfg, &out);
    };
    let r = std::panic::catch_unwind(check);
    let _ = std::process::Command::new("umount").arg(&mnt).status();
    if let Err(p) = r {
        std::panic::resume_unwind(p);
    }
}

#[test]
fn an_output_folder_that_cannot_be_written_is_refused_before_any_work() {
    let d = tempfile::tempdir().unwrap();
    // Under a regular file: not creatable, whoever runs the test (root ignores permissions).
    std::fs::write(d.path().join("a-file"), "x").unwrap();
    let cfg = one_session_config(d.path(), "a-file/out");
    let (code, err) = run_cli(&cfg, &[]);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("is not writable") && err.contains("a-file/out"),
        "{err}"
    );
    // A read-only folder: permissions where they apply, a read-only tmpfs for root.
    let ro = d.path().join("ro");
    std::fs::create_dir_all(&ro).unwrap();
    let mounted = std::process::Command::new("mount")
        .args(["-t", "tmpfs", "-o", "ro,size=1m", "tmpfs"])
        .arg(&ro)
        .output()
        .is_ok_and(|o| o.status.success());
    if !mounted {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o555)).unwrap();
    }
    if std::fs::write(ro.join("probe"), "x").is_ok() {
        eprintln!("skipped the read-only case: this process can write a 0555 folder");
        return;
    }
    let cfg = one_session_config(d.path(), &ro.join("out").display().to_string());
    let t0 = Instant::now();
    let (code, err) = run_cli(&cfg, &[]);
    if mounted {
        let _ = std::process::Command::new("umount").arg(&ro).status();
    }
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("is not writable"), "{err}");
    assert!(
        !err.contains("simulate[pre]"),
        "no stage may start before the check: {err}"
    );
    assert!(t0.elapsed() < Duration::from_secs(30));
}

/// Start a run, wait until `marker` (a folder under the output) exists, send `signal`.
fn interrupt_when(cfg: &Path, out: &Path, marker: &str, signal: &str) -> Option<i32> {
    let mut child = seachange()
        .args(["-q", "run"])
        .arg(cfg)
        .args(["--jobs", "1"])
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while !out.join(marker).exists() && t0.elapsed() < Duration::from_secs(120) {
        if child.try_wait().unwrap().is_some() {
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    // Let the stage get into its work.
    std::thread::sleep(Duration::from_millis(50));
    let pid = child.id().to_string();
    std::process::Command::new("kill")
        .args([signal, &pid])
        .status()
        .unwrap();
    child.wait().unwrap().code()
}

#[test]
fn sigterm_and_sigint_stop_cleanly_without_partial_artifacts_and_release_the_lock() {
    let d = tempfile::tempdir().unwrap();
    let cfg = one_session_config(d.path(), "out");
    let out = d.path().join("out");
    // SIGTERM while the simulator writes the bundle (the first node).
    let code = interrupt_when(&cfg, &out, ".cache/tmp", "-TERM");
    assert_eq!(code, Some(130), "SIGTERM must stop with exit code 130");
    assert_no_temporaries(&out);
    assert_artifacts_intact(&out);
    // The lock went with the process.
    let lock = std::fs::OpenOptions::new()
        .write(true)
        .open(out.join(".cache/lock"))
        .unwrap();
    assert!(lock.try_lock().is_ok(), "the output lock was not released");
    drop(lock);
    // SIGINT later in the run, once navigation has finished.
    let code = interrupt_when(&cfg, &out, ".cache/artifacts/navigation", "-INT");
    assert_eq!(code, Some(130), "SIGINT must stop with exit code 130");
    assert_no_temporaries(&out);
    assert!(assert_artifacts_intact(&out) >= 3);
    assert_completes_like_reference(&cfg, &out);
}

#[test]
fn a_second_run_on_the_same_output_is_refused_with_a_message() {
    let d = tempfile::tempdir().unwrap();
    let cfg = one_session_config(d.path(), "out");
    let cache = d.path().join("out/.cache");
    std::fs::create_dir_all(&cache).unwrap();
    let lock = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(cache.join("lock"))
        .unwrap();
    lock.try_lock().unwrap();
    let (code, err) = run_cli(&cfg, &[]);
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("another seachange run"), "{err}");
    assert!(!cache.join("artifacts").exists(), "nothing may run");
    drop(lock);
    let (code, err) = run_cli(&cfg, &[]);
    assert_eq!(code, Some(0), "{err}");
}
