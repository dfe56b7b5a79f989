//! Assembles `report.html`: reads the sessions, then writes the sections in page order —
//! overview, merge, changes, epochs, truth, matchability, one section per session, data-quality
//! warnings, provenance — and returns the figure files and the report's own warnings.

use crate::ReportError;
use crate::figures::Builder;
use crate::html::Page;
use crate::notes::Notes;
use crate::params::ReportParams;
use crate::session_data::{SessionData, load_sessions};
use seachange_core::stage::{StageContext, StageError, Warning};
use std::path::Path;

/// What the stage publishes besides `report.html`, and what it warns about.
pub(crate) struct Output {
    pub(crate) warnings: Vec<Warning>,
    /// Figure files relative to the artifact folder, sorted, without duplicates.
    pub(crate) files: Vec<String>,
}

/// Draw every figure and write `report.html` into the stage's artifact folder.
pub(crate) fn build_report(ctx: &StageContext<'_>, p: &ReportParams) -> Result<Output, StageError> {
    let dir = ctx.artifact_dir.to_path_buf();
    create_dir(&dir.join("figures"))?;
    let mut notes = Notes::new();
    let sessions = load_sessions(ctx, &mut notes);
    let mut page = Page::new(&format!("seachange report — {}", ctx.site.site.name));
    let mut b = Builder {
        dir: dir.clone(),
        p,
        files: Vec::new(),
        notes,
    };
    site_sections(ctx, &mut page, &mut b, &sessions);
    session_sections(ctx, &mut page, &mut b, &sessions)?;
    crate::warnings_section::warnings_section(
        ctx,
        &mut page,
        &sessions,
        &b.notes.warnings,
        &dir,
        p.max_table_rows,
    );
    crate::provenance_section::provenance_section(&mut page, &sessions, p);
    write_page(&dir.join("report.html"), &page)?;
    Ok(Output {
        warnings: b.notes.warnings,
        files: sorted_unique(b.files),
    })
}

fn create_dir(dir: &Path) -> Result<(), StageError> {
    std::fs::create_dir_all(dir).map_err(|source| {
        StageError::failed(ReportError::Io {
            path: dir.to_path_buf(),
            source,
        })
    })
}

/// The sections about the whole site, before the sessions'.
fn site_sections(
    ctx: &StageContext<'_>,
    page: &mut Page,
    b: &mut Builder<'_>,
    sessions: &[SessionData],
) {
    crate::overview_section::overview_section(ctx, page, sessions);
    crate::merge_section::merge_section(ctx, page, b);
    crate::changes::changes_section(ctx, page, b);
    crate::epochs::epochs_section(ctx, page, b);
    crate::truth_section::truth_section(ctx, page, sessions, &mut b.notes);
    crate::matchability::matchability_section(ctx, page, b);
}

/// One section per session, with progress.
fn session_sections(
    ctx: &StageContext<'_>,
    page: &mut Page,
    b: &mut Builder<'_>,
    sessions: &[SessionData],
) -> Result<(), StageError> {
    let n_sessions = sessions.len() as u64;
    for (i, s) in sessions.iter().enumerate() {
        ctx.progress(i as u64, n_sessions);
        b.session(page, s).map_err(StageError::failed)?;
    }
    ctx.progress(n_sessions, n_sessions);
    Ok(())
}

fn write_page(path: &Path, page: &Page) -> Result<(), StageError> {
    std::fs::write(path, page.finish()).map_err(|source| {
        StageError::failed(ReportError::Io {
            path: path.to_path_buf(),
            source,
        })
    })
}

fn sorted_unique(mut files: Vec<String>) -> Vec<String> {
    files.sort();
    files.dedup();
    files
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn files_are_sorted_once_each() {
        let files = vec![
            "figures/b.png".into(),
            "figures/a.svg".into(),
            "figures/b.png".into(),
        ];
        assert_eq!(sorted_unique(files), ["figures/a.svg", "figures/b.png"]);
    }

    #[test]
    fn an_unwritable_page_is_an_io_error_naming_the_file() {
        let d = tempfile::tempdir().unwrap();
        let path = d.path().join("no-such-folder").join("report.html");
        let e = write_page(&path, &Page::new("t")).unwrap_err().to_string();
        assert!(e.contains("no-such-folder"), "{e}");
    }
}
