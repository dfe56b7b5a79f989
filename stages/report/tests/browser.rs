#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
//! Opens the report in a real headless Chromium: every image loads, no console errors, and a
//! screenshot is produced. Skips (with a message) when Chromium is not installed; set
//! `SEACHANGE_SCREENSHOT=/path/shot.png` to keep the screenshot.
mod common;

use seachange_core::stage::{Stage, StageContext};
use seachange_report::ReportStage;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn chromium() -> Option<PathBuf> {
    [
        "/usr/bin/chromium",
        "/usr/bin/chromium-browser",
        "/usr/bin/google-chrome",
    ]
    .iter()
    .map(PathBuf::from)
    .find(|p| p.is_file())
}

/// Run chromium headless with a deadline; returns (stdout, stderr).
fn headless(exe: &Path, profile: &Path, extra: &[String], url: &str) -> (String, String) {
    let mut cmd = Command::new(exe);
    cmd.args([
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--disable-dev-shm-usage",
        "--enable-logging=stderr",
        "--v=0",
        "--virtual-time-budget=10000",
        "--window-size=1280,2000",
    ])
    .arg(format!("--user-data-dir={}", profile.display()))
    .args(extra)
    .arg(url)
    .stdout(Stdio::piped())
    .stderr(Stdio::piped());
    let mut child = cmd.spawn().expect("chromium starts");
    let start = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            break;
        }
        if start.elapsed() > Duration::from_secs(240) {
            let _ = child.kill();
            panic!("chromium did not finish within 240 s");
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    let out = child.wait_with_output().unwrap();
    (
        String::from_utf8_lossy(&out.stdout).to_string(),
        String::from_utf8_lossy(&out.stderr).to_string(),
    )
}

fn console_errors(stderr: &str) -> Vec<&str> {
    stderr
        .lines()
        .filter(|l| {
            l.contains("CONSOLE") || l.contains("Uncaught") || l.contains("Failed to load resource")
        })
        .filter(|l| !l.contains("IMAGES "))
        .collect()
}

#[test]
fn report_renders_in_headless_chromium() {
    let Some(exe) = chromium() else {
        eprintln!(
            "SKIPPED: chromium not found (apt-get install -y chromium) — browser test not run"
        );
        return;
    };
    let d = tempfile::tempdir().unwrap();
    let site = common::site(d.path());
    let inputs = common::fixture(&d.path().join("up"));
    let art = d.path().join("art");
    std::fs::create_dir_all(&art).unwrap();
    let params = ReportStage.default_params();
    let progress = |_: u64, _: u64| {};
    let mut ctx = StageContext::new(&site, "site", None, &params, &inputs, &[], &art, &progress);
    ReportStage.run(&mut ctx).unwrap();
    let html = std::fs::read_to_string(art.join("report.html")).unwrap();
    let n_img = common::img_srcs(&html).len();
    assert!(n_img > 0);

    // 1. Image check: a copy with a probe script that writes the counts into the title.
    let probe = "<script>window.addEventListener('load',function(){var n=0,b=0;\
for(var i=0;i<document.images.length;i++){n++;var im=document.images[i];\
if(!im.complete||im.naturalWidth===0){b++;}}document.title='IMAGES '+n+' BROKEN '+b;});</script></body>";
    let checked = html.replace("</body>", probe);
    let check = art.join("check.html");
    std::fs::write(&check, checked).unwrap();
    let url = format!("file://{}", check.display());
    let (dom, stderr) = headless(&exe, &d.path().join("p1"), &["--dump-dom".into()], &url);
    let want = format!("<title>IMAGES {n_img} BROKEN 0</title>");
    assert!(
        dom.contains(&want),
        "want {want}; title: {:?}\nstderr:\n{stderr}",
        dom.split("<title>")
            .nth(1)
            .map(|s| s.split("</title>").next())
    );
    let errs = console_errors(&stderr);
    assert!(errs.is_empty(), "console errors: {errs:#?}");

    // 2. Screenshot of the unmodified page.
    let shot = d.path().join("shot.png");
    let url = format!("file://{}", art.join("report.html").display());
    let (_, stderr) = headless(
        &exe,
        &d.path().join("p2"),
        &[format!("--screenshot={}", shot.display())],
        &url,
    );
    let bytes =
        std::fs::read(&shot).unwrap_or_else(|e| panic!("no screenshot ({e}); stderr:\n{stderr}"));
    assert!(
        bytes.len() > 10_000 && bytes.starts_with(b"\x89PNG"),
        "screenshot {} bytes",
        bytes.len()
    );
    let errs = console_errors(&stderr);
    assert!(errs.is_empty(), "console errors: {errs:#?}");
    if let Ok(keep) = std::env::var("SEACHANGE_SCREENSHOT") {
        std::fs::copy(&shot, &keep).unwrap();
        // Also keep the report for inspection next to it.
        let to = PathBuf::from(format!("{keep}.report"));
        std::fs::create_dir_all(to.join("figures")).unwrap();
        std::fs::copy(art.join("report.html"), to.join("report.html")).unwrap();
        for e in std::fs::read_dir(art.join("figures")).unwrap() {
            let e = e.unwrap();
            std::fs::copy(e.path(), to.join("figures").join(e.file_name())).unwrap();
        }
    }
}
