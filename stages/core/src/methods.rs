//! The navigation methods of the output contract, defined once.
//!
//! Every per-method product (`navigation_<m>.csv`, `bathymetry_<m>.tif`,
//! `consistency_<m>.tif`, evaluation rows, report columns) iterates [`NAV_METHODS`]. A method
//! names the stage whose artifact holds its navigation table and whether that stage runs per
//! session (`dr`, `aided` from `navigation`, `slam` from `slam`) or once over the whole site
//! (`merged` from `merge`, which keeps each session's table under `sessions/<session>/`).

use std::path::PathBuf;

/// One navigation method.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NavMethod {
    /// Method name as it appears in file names (`navigation_<name>.csv`).
    pub name: &'static str,
    /// The stage whose artifact holds the navigation table.
    pub stage: &'static str,
    /// True when that stage runs once over all sessions (scope `site`).
    pub site_wide: bool,
    /// The navigation table's file name, `navigation_<name>.csv` (one definition for the
    /// writer and every reader).
    pub nav_file: &'static str,
}

/// Dead reckoning (navigation stage).
pub const DR: NavMethod = NavMethod {
    name: "dr",
    stage: "navigation",
    site_wide: false,
    nav_file: "navigation_dr.csv",
};
/// USBL/LBL-aided filter and smoother (navigation stage).
pub const AIDED: NavMethod = NavMethod {
    name: "aided",
    stage: "navigation",
    site_wide: false,
    nav_file: "navigation_aided.csv",
};
/// Single-session submap SLAM (slam stage).
pub const SLAM: NavMethod = NavMethod {
    name: "slam",
    stage: "slam",
    site_wide: false,
    nav_file: "navigation_slam.csv",
};
/// All sessions in one frame (merge stage).
pub const MERGED: NavMethod = NavMethod {
    name: "merged",
    stage: "merge",
    site_wide: true,
    nav_file: "navigation_merged.csv",
};

/// Every method, in report order.
pub const NAV_METHODS: [NavMethod; 4] = [DR, AIDED, SLAM, MERGED];

/// Their names, in the same order (the allowed values of `methods = [...]` lists).
pub const METHOD_NAMES: [&str; 4] = [DR.name, AIDED.name, SLAM.name, MERGED.name];

/// The scope suffix of per-session nodes that serve a site-wide method (`<session>@merged`).
/// `@` is not allowed in session names, so such a scope never collides with a session.
pub const SITE_METHOD_SEPARATOR: char = '@';

/// The grid stage's node of an epoch surface (every method of the epoch in one node),
/// `<epoch>@epoch`: no method is named `epoch`, so it never collides with a `<session>@<method>`
/// node.
pub fn epoch_grid_scope(epoch: &str) -> String {
    format!("{epoch}{SITE_METHOD_SEPARATOR}epoch")
}

/// The epoch of an epoch-grid scope (`pre@epoch` → `pre`), `None` for any other scope.
pub fn epoch_of_grid_scope(scope: &str) -> Option<&str> {
    scope.strip_suffix("@epoch")
}

impl NavMethod {
    /// Look a method up by name.
    pub fn by_name(name: &str) -> Option<NavMethod> {
        NAV_METHODS.iter().copied().find(|m| m.name == name)
    }

    /// The names of all methods, comma-separated (for error messages).
    pub fn names() -> String {
        NAV_METHODS
            .iter()
            .map(|m| m.name)
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// Check a `methods = [...]` list: non-empty, known names, none twice (a message naming
    /// the key on failure).
    ///
    /// # Errors
    ///
    /// A message when the list is empty, names an unknown method, or names one twice.
    pub fn check_list(methods: &[String]) -> Result<(), String> {
        if methods.is_empty() {
            return Err(format!(
                "methods is empty: list at least one of {}",
                NavMethod::names()
            ));
        }
        for (i, m) in methods.iter().enumerate() {
            if NavMethod::by_name(m).is_none() {
                return Err(format!(
                    "methods: unknown method `{m}` (known: {})",
                    NavMethod::names()
                ));
            }
            if methods[..i].contains(m) {
                return Err(format!("methods: `{m}` listed twice"));
            }
        }
        Ok(())
    }

    /// Path of a session's navigation table inside the producing stage's artifact folder.
    pub fn nav_file_in_artifact(&self, session: &str) -> PathBuf {
        if self.site_wide {
            PathBuf::from("sessions").join(session).join(self.nav_file)
        } else {
            PathBuf::from(self.nav_file)
        }
    }

    /// Scope of the producing stage's node for `session`.
    pub fn nav_scope(&self, session: &str) -> String {
        if self.site_wide {
            crate::stage::SITE_SCOPE.to_string()
        } else {
            session.to_string()
        }
    }

    /// Scope of the per-session node that grids this method for `session`: the session
    /// itself for per-session methods, `<session>@<method>` for site-wide ones (their grids
    /// depend on every session, so they live in a node of their own and the single-session
    /// grids are not recomputed when another session changes).
    pub fn grid_scope(&self, session: &str) -> String {
        if self.site_wide {
            format!("{session}{SITE_METHOD_SEPARATOR}{}", self.name)
        } else {
            session.to_string()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lookup_files_and_scopes() {
        assert_eq!(NavMethod::by_name("slam"), Some(SLAM));
        assert_eq!(NavMethod::by_name("gps"), None);
        assert_eq!(NavMethod::names(), "dr, aided, slam, merged");
        assert_eq!(
            DR.nav_file_in_artifact("pre"),
            PathBuf::from("navigation_dr.csv")
        );
        assert_eq!(
            MERGED.nav_file_in_artifact("pre"),
            PathBuf::from("sessions/pre/navigation_merged.csv")
        );
        assert_eq!(MERGED.nav_scope("pre"), "site");
        for m in NAV_METHODS {
            assert_eq!(m.nav_file, format!("navigation_{}.csv", m.name));
        }
        assert_eq!(SLAM.grid_scope("pre"), "pre");
        assert_eq!(MERGED.grid_scope("pre"), "pre@merged");
        assert_eq!(epoch_grid_scope("pre"), "pre@epoch");
        assert_eq!(epoch_of_grid_scope("pre@epoch"), Some("pre"));
        assert_eq!(epoch_of_grid_scope("pre@merged"), None);
    }
}
