//! Open a report in a real headless Chromium: every image loads, there are no console errors,
//! and a screenshot is produced.
//!
//! Without Chromium (`chromium`, `chromium-browser` or `google-chrome` on `PATH`) the check is
//! skipped with a message — unless `SEACHANGE_BROWSER_TESTS=1` (`scripts/test.sh`, the
//! README's test command, sets it by default and CI keeps it; `scripts/setup.sh` then installs
//! `chromium`), when a missing browser is a failure. `SEACHANGE_BROWSER_TESTS=0` (or any value
//! other than 1) opts out explicitly: the check is skipped with a message saying so.
//! `SEACHANGE_SCREENSHOT=/path/shot.png` keeps the screenshot.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// What the browser saw.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BrowserCheck {
    /// Images on the page (all of them loaded).
    pub images: usize,
    /// Size of the screenshot, bytes.
    pub screenshot_bytes: usize,
}

/// True when the browser check must run (CI).
pub fn required() -> bool {
    std::env::var("SEACHANGE_BROWSER_TESTS").is_ok_and(|v| v == "1")
}

/// The value of `SEACHANGE_BROWSER_TESTS` when the caller set it to something other than 1
/// (an explicit opt-out).
fn opted_out() -> Option<String> {
    std::env::var("SEACHANGE_BROWSER_TESTS")
        .ok()
        .filter(|v| v != "1")
}

/// The Chromium executable on `PATH` (what `scripts/setup.sh` checks and installs), if any.
pub fn chromium() -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    ["chromium", "chromium-browser", "google-chrome"]
        .iter()
        .flat_map(|name| std::env::split_paths(&path).map(move |dir| dir.join(name)))
        .find(|p| p.is_file())
}

/// Run Chromium headless with a deadline; returns (stdout, stderr). Both go to files in
/// `profile` (a pipe would fill up with a large DOM and stall the browser).
fn headless(
    exe: &Path,
    profile: &Path,
    extra: &[String],
    url: &str,
) -> Result<(String, String), String> {
    std::fs::create_dir_all(profile).map_err(|e| format!("{}: {e}", profile.display()))?;
    let (out_path, err_path) = (profile.join("stdout.txt"), profile.join("stderr.txt"));
    let file = |p: &Path| std::fs::File::create(p).map_err(|e| format!("{}: {e}", p.display()));
    let mut child = Command::new(exe)
        .args([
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
        .arg(format!(
            "--user-data-dir={}",
            profile.join("data").display()
        ))
        .args(extra)
        .arg(url)
        .stdin(Stdio::null())
        .stdout(file(&out_path)?)
        .stderr(file(&err_path)?)
        .spawn()
        .map_err(|e| format!("chromium does not start: {e}"))?;
    let start = Instant::now();
    while child.try_wait().map_err(|e| e.to_string())?.is_none() {
        if start.elapsed() > Duration::from_secs(240) {
            let _ = child.kill();
            return Err("chromium did not finish within 240 s".into());
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    let read =
        |p: &Path| String::from_utf8_lossy(&std::fs::read(p).unwrap_or_default()).to_string();
    Ok((read(&out_path), read(&err_path)))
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

fn check_console(stderr: &str) -> Result<(), String> {
    let errs = console_errors(stderr);
    if errs.is_empty() {
        Ok(())
    } else {
        Err(format!("console errors: {errs:#?}"))
    }
}

/// Number of `<img src=...>` in a page.
pub fn image_count(html: &str) -> usize {
    html.matches("<img src=\"").count()
}

/// Check `report` (an HTML file whose figures sit beside it) in headless Chromium, using
/// `work` for scratch files. `Ok(None)` when Chromium is missing and not [`required`].
pub fn check_report(report: &Path, work: &Path) -> Result<Option<BrowserCheck>, String> {
    if let Some(v) = opted_out() {
        eprintln!(
            "SKIPPED: SEACHANGE_BROWSER_TESTS={v} set by the caller — browser check not run \
             (bash scripts/test.sh requires it unless told otherwise)"
        );
        return Ok(None);
    }
    let Some(exe) = chromium() else {
        if required() {
            return Err(
                "SEACHANGE_BROWSER_TESTS=1 but chromium is not on PATH (scripts/setup.sh installs it; \
                 set SEACHANGE_BROWSER_TESTS=0 to skip the browser check)"
                    .into(),
            );
        }
        eprintln!(
            "SKIPPED: chromium not found (apt-get install -y chromium) — browser check not run"
        );
        return Ok(None);
    };
    let html = std::fs::read_to_string(report).map_err(|e| format!("{}: {e}", report.display()))?;
    let images = image_count(&html);
    if images == 0 {
        return Err("the report has no images".into());
    }
    // 1. A copy beside the report with a probe script that writes the counts into the title.
    let probe = "<script>window.addEventListener('load',function(){var n=0,b=0;\
for(var i=0;i<document.images.length;i++){n++;var im=document.images[i];\
if(!im.complete||im.naturalWidth===0){b++;}}document.title='IMAGES '+n+' BROKEN '+b;});</script></body>";
    let check = report.with_file_name("browser-check.html");
    std::fs::write(&check, html.replace("</body>", probe)).map_err(|e| e.to_string())?;
    let url = format!("file://{}", check.display());
    let result = headless(&exe, &work.join("p1"), &["--dump-dom".into()], &url);
    let _ = std::fs::remove_file(&check);
    let (dom, stderr) = result?;
    let want = format!("<title>IMAGES {images} BROKEN 0</title>");
    if !dom.contains(&want) {
        let title = dom
            .split("<title>")
            .nth(1)
            .and_then(|s| s.split("</title>").next());
        return Err(format!("want {want}; title: {title:?}\nstderr:\n{stderr}"));
    }
    check_console(&stderr)?;
    // 2. A screenshot of the unmodified page.
    let shot = work.join("shot.png");
    let url = format!("file://{}", report.display());
    let (_, stderr) = headless(
        &exe,
        &work.join("p2"),
        &[format!("--screenshot={}", shot.display())],
        &url,
    )?;
    let bytes =
        std::fs::read(&shot).map_err(|e| format!("no screenshot ({e}); stderr:\n{stderr}"))?;
    if bytes.len() <= 10_000 || !bytes.starts_with(b"\x89PNG") {
        return Err(format!("screenshot of {} bytes", bytes.len()));
    }
    check_console(&stderr)?;
    if let Ok(keep) = std::env::var("SEACHANGE_SCREENSHOT") {
        std::fs::copy(&shot, &keep).map_err(|e| e.to_string())?;
    }
    Ok(Some(BrowserCheck {
        images,
        screenshot_bytes: bytes.len(),
    }))
}
