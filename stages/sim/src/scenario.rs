//! Scenario files: the site, its epochs, the survey sessions, and the sensors with their errors.
//!
//! Every table is `deny_unknown_fields` with defaults, so a scenario can be as short as a site
//! origin, one epoch and one session. The shipped scenarios are `configs/scenarios/demo.toml`
//! and `configs/scenarios/monterrey.toml`, compiled in so `Scenario::builtin("demo")` works
//! without the files. See `docs/simulator.md` for every key.

mod check;
mod epoch;
mod sensors;
mod session;
mod site;

pub use epoch::{EpochSpec, PitSpec, SheetSpec, SpoilSpec};
pub use sensors::{
    BeaconSpecTruth, EnvironmentSpec, ErrorSpec, RateSpec, SensorSpec, SonarSpec, TideConstituent,
};
pub use session::{PatternSpec, SessionSpec};
pub use site::{
    AnchorSpec, BallastSpec, CannonSpec, PatchSpec, RippleSpec, SiteSpec, TextureSpec, WreckSpec,
};

use crate::error::SimError;
use serde::{Deserialize, Serialize};
use std::path::Path;

const DEMO_TOML: &str = include_str!("../../../configs/scenarios/demo.toml");
const MONTERREY_TOML: &str = include_str!("../../../configs/scenarios/monterrey.toml");

/// Names of the compiled-in scenarios.
pub const BUILTIN_SCENARIOS: [&str; 2] = ["demo", "monterrey"];

/// A complete simulation scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Scenario name.
    pub name: String,
    /// Free text.
    #[serde(default)]
    pub description: String,
    /// The seafloor away from the wreck.
    pub site: SiteSpec,
    /// The hull mound with frames.
    #[serde(default)]
    pub wreck: Option<WreckSpec>,
    /// Cannons lying on the seafloor.
    #[serde(default)]
    pub cannons: Vec<CannonSpec>,
    /// Anchors.
    #[serde(default)]
    pub anchors: Vec<AnchorSpec>,
    /// Ballast stones scattered over the hull.
    #[serde(default)]
    pub ballast: Option<BallastSpec>,
    /// Epochs in time order; changes are cumulative (epoch k has the pits, spoil and removals
    /// of epochs 0..=k).
    pub epochs: Vec<EpochSpec>,
    /// Survey sessions.
    pub sessions: Vec<SessionSpec>,
    /// Sensor placement, noise, rates and unmodelled errors.
    #[serde(default)]
    pub sensors: SensorSpec,
    /// Tide, barometer and current.
    #[serde(default)]
    pub environment: EnvironmentSpec,
    /// LBL beacons (true positions).
    #[serde(default)]
    pub beacons: Vec<BeaconSpecTruth>,
}

/// The TOML text of a compiled-in scenario.
pub fn builtin_text(name: &str) -> Option<&'static str> {
    match name {
        "demo" => Some(DEMO_TOML),
        "monterrey" => Some(MONTERREY_TOML),
        _ => None,
    }
}

impl Scenario {
    /// A compiled-in scenario by name (`demo`, `monterrey`).
    pub fn builtin(name: &str) -> Result<Scenario, SimError> {
        let text = builtin_text(name).ok_or_else(|| SimError::UnknownScenario {
            name: name.to_string(),
            available: BUILTIN_SCENARIOS.join(", "),
        })?;
        Scenario::from_str_named(text, &format!("builtin:{name}"))
    }

    /// Load a scenario TOML file.
    pub fn from_file(path: &Path) -> Result<Scenario, SimError> {
        let text = std::fs::read_to_string(path).map_err(|source| SimError::Io {
            path: path.to_path_buf(),
            action: "reading the scenario",
            source,
        })?;
        Scenario::from_str_named(&text, &path.display().to_string())
    }

    /// A built-in name or, when `name_or_path` names an existing file (or ends in `.toml`), that file.
    pub fn load(name_or_path: &str) -> Result<Scenario, SimError> {
        let p = Path::new(name_or_path);
        if p.is_file() || name_or_path.ends_with(".toml") {
            Scenario::from_file(p)
        } else {
            Scenario::builtin(name_or_path)
        }
    }

    /// Parse scenario text; `origin` names it in errors.
    pub fn from_str_named(text: &str, origin: &str) -> Result<Scenario, SimError> {
        let s: Scenario = toml::from_str(text).map_err(|e| {
            let message = match e.span() {
                Some(span) => {
                    let before = &text.as_bytes()[..span.start.min(text.len())];
                    let line = before.iter().filter(|&&b| b == b'\n').count() + 1;
                    let col = span.start
                        - before
                            .iter()
                            .rposition(|&b| b == b'\n')
                            .map_or(0, |p| p + 1)
                        + 1;
                    format!("line {line}, column {col}: {}", e.message().trim_end())
                }
                None => e.message().trim_end().to_string(),
            };
            SimError::Scenario {
                file: origin.to_string(),
                message,
            }
        })?;
        s.check(origin)?;
        Ok(s)
    }

    /// The session spec by name.
    pub fn session(&self, name: &str) -> Result<&SessionSpec, SimError> {
        self.sessions
            .iter()
            .find(|s| s.name == name)
            .ok_or_else(|| SimError::UnknownSession {
                scenario: self.name.clone(),
                session: name.to_string(),
                available: self
                    .sessions
                    .iter()
                    .map(|s| s.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
            })
    }

    /// Index of an epoch by name.
    pub fn epoch_index(&self, name: &str) -> Option<usize> {
        self.epochs.iter().position(|e| e.name == name)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtins_parse() {
        for name in BUILTIN_SCENARIOS {
            let s = Scenario::builtin(name).unwrap();
            assert_eq!(s.name, name);
            assert!(!s.sessions.is_empty());
        }
        let d = Scenario::builtin("demo").unwrap();
        let names: Vec<&str> = d.sessions.iter().map(|s| s.name.as_str()).collect();
        assert_eq!(names, ["pre-large", "pre-small", "post"]);
    }

    #[test]
    fn unknown_key_and_bad_reference_are_reported() {
        let text = DEMO_TOML.replace("[site]", "[site]\nbogus_key = 1");
        let e = Scenario::from_str_named(&text, "x.toml")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("x.toml") && e.contains("bogus_key") && e.contains("line"),
            "{e}"
        );
        let text = DEMO_TOML.replacen("epoch = \"post\"", "epoch = \"later\"", 1);
        let e = Scenario::from_str_named(&text, "x.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("later"), "{e}");
        let e = Scenario::builtin("nope").unwrap_err().to_string();
        assert!(e.contains("demo"), "{e}");
        let d = Scenario::builtin("demo").unwrap();
        assert!(
            d.session("zzz")
                .unwrap_err()
                .to_string()
                .contains("pre-large")
        );
    }
}
