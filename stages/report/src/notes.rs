//! The report's own warnings (missing or unreadable inputs, failed figures), collected while
//! the page is built and listed in its "Report warnings" table.

use seachange_core::stage::Warning;

/// Collects the report's own warnings (also shown in the page).
pub(crate) struct Notes {
    pub(crate) warnings: Vec<Warning>,
}

impl Notes {
    /// No warnings yet.
    pub(crate) fn new() -> Self {
        Notes {
            warnings: Vec::new(),
        }
    }

    /// A `report_input_missing` warning: `what` of `session` is not available because `why`.
    pub(crate) fn missing(&mut self, session: &str, what: &str, why: String) {
        self.warnings.push(
            Warning::new(
                "report_input_missing",
                format!("session `{session}`: {what} not available: {why}"),
            )
            .in_file(what.to_string()),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn missing_names_the_session_the_input_and_the_reason() {
        let mut n = Notes::new();
        n.missing("pre", "links.csv", "no such file".into());
        assert_eq!(n.warnings.len(), 1);
        let w = &n.warnings[0];
        assert_eq!(w.code, "report_input_missing");
        assert_eq!(
            w.message,
            "session `pre`: links.csv not available: no such file"
        );
        assert_eq!(w.file.as_deref(), Some("links.csv"));
    }
}
