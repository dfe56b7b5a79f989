//! The memory budget: a stage refuses an allocation sized by parameters or data that would
//! not fit, with an error naming the quantity and the parameter to change, instead of
//! allocating until the process is killed.
//!
//! The budget is `SEACHANGE_MEMORY_BUDGET_GIB` (GiB, a number > 0) when set, else 80 % of
//! `MemTotal` in /proc/meminfo; where that file is unreadable (not Linux) there is no limit.
//! It bounds one allocation (or one stage's array set) at a time, not the process total.

use std::fmt;

/// The environment variable overriding the budget, in GiB.
pub const BUDGET_ENV: &str = "SEACHANGE_MEMORY_BUDGET_GIB";
/// Fraction of physical memory used as the default budget.
pub const DEFAULT_FRACTION: f64 = 0.8;

const GIB: f64 = 1024.0 * 1024.0 * 1024.0;

/// Where the budget came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BudgetSource {
    /// `SEACHANGE_MEMORY_BUDGET_GIB`.
    Env,
    /// 80 % of MemTotal.
    MemTotal,
    /// A value passed by the caller (tests).
    Explicit,
}

impl fmt::Display for BudgetSource {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            BudgetSource::Env => write!(f, "{BUDGET_ENV}"),
            BudgetSource::MemTotal => {
                write!(
                    f,
                    "{:.0} % of MemTotal; set {BUDGET_ENV} to change",
                    DEFAULT_FRACTION * 100.0
                )
            }
            BudgetSource::Explicit => write!(f, "given"),
        }
    }
}

/// A memory budget in bytes; `limit_bytes = None` is no limit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MemoryBudget {
    /// The limit, bytes.
    pub limit_bytes: Option<u64>,
    /// Where it came from.
    pub source: BudgetSource,
}

/// Errors of the budget check.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MemoryError {
    /// The allocation would exceed the budget.
    #[error(
        "{what} need {needed}, above the memory budget of {budget} ({budget_source}); {fix}",
        needed = gib(*needed_bytes),
        budget = gib(*budget_bytes)
    )]
    OverBudget {
        /// The quantity, e.g. `grid: 210000 × 190000 cells × 7 bands at cell_m = 0.001 m`.
        what: String,
        /// Bytes it needs.
        needed_bytes: u64,
        /// The budget, bytes.
        budget_bytes: u64,
        /// Where the budget came from.
        budget_source: BudgetSource,
        /// What to change, e.g. `use a larger cell_m`.
        fix: String,
    },
    /// `SEACHANGE_MEMORY_BUDGET_GIB` is not a number > 0.
    #[error("{BUDGET_ENV} = {value:?}: must be a number of GiB > 0 (e.g. 8 or 0.5)")]
    BadBudget {
        /// The value found.
        value: String,
    },
}

fn gib(bytes: u64) -> String {
    let g = bytes as f64 / GIB;
    if g >= 10.0 {
        format!("{g:.0} GiB")
    } else if g >= 1.0 {
        format!("{g:.2} GiB")
    } else {
        format!("{:.1} MiB", bytes as f64 / (1024.0 * 1024.0))
    }
}

/// Parse a budget in GiB (the environment variable's value).
///
/// # Errors
///
/// [`MemoryError::BadBudget`] when `value` is not a finite positive number of GiB that fits
/// in a `u64` of bytes.
pub fn parse_budget_gib(value: &str) -> Result<u64, MemoryError> {
    match value.trim().parse::<f64>() {
        Ok(g) if g.is_finite() && g > 0.0 && g * GIB < u64::MAX as f64 => Ok((g * GIB) as u64),
        _ => Err(MemoryError::BadBudget {
            value: value.to_string(),
        }),
    }
}

/// `MemTotal` of a /proc/meminfo text, bytes.
pub fn mem_total_bytes(meminfo: &str) -> Option<u64> {
    let line = meminfo.lines().find(|l| l.starts_with("MemTotal:"))?;
    let mut parts = line.split_whitespace().skip(1);
    let value: u64 = parts.next()?.parse().ok()?;
    match parts.next() {
        Some("kB") | None => value.checked_mul(1024),
        Some(_) => None,
    }
}

impl MemoryBudget {
    /// A fixed budget of `bytes`.
    pub fn bytes(bytes: u64) -> MemoryBudget {
        MemoryBudget {
            limit_bytes: Some(bytes),
            source: BudgetSource::Explicit,
        }
    }

    /// The process's budget: the environment variable, else 80 % of MemTotal, else none.
    ///
    /// # Errors
    ///
    /// [`MemoryError::BadBudget`] when the environment variable is set but not a valid budget
    /// ([`parse_budget_gib`]).
    pub fn from_env() -> Result<MemoryBudget, MemoryError> {
        if let Some(v) = std::env::var_os(BUDGET_ENV) {
            let v = v.to_string_lossy();
            return Ok(MemoryBudget {
                limit_bytes: Some(parse_budget_gib(&v)?),
                source: BudgetSource::Env,
            });
        }
        let total = std::fs::read_to_string("/proc/meminfo")
            .ok()
            .and_then(|t| mem_total_bytes(&t));
        Ok(MemoryBudget {
            limit_bytes: total.map(|t| (t as f64 * DEFAULT_FRACTION) as u64),
            source: BudgetSource::MemTotal,
        })
    }

    /// Refuse `bytes` for `what` when above the budget; `fix` says which parameter to change.
    ///
    /// # Errors
    ///
    /// [`MemoryError::OverBudget`] when `bytes` exceeds the budget's limit.
    pub fn check(&self, what: &str, bytes: u64, fix: &str) -> Result<(), MemoryError> {
        match self.limit_bytes {
            Some(limit) if bytes > limit => Err(MemoryError::OverBudget {
                what: what.to_string(),
                needed_bytes: bytes,
                budget_bytes: limit,
                budget_source: self.source,
                fix: fix.to_string(),
            }),
            _ => Ok(()),
        }
    }
}

/// Bytes of `count` items of `item_bytes` each, saturating (a huge product is over any budget).
pub fn array_bytes(count: f64, item_bytes: usize) -> u64 {
    let b = count * item_bytes as f64;
    if b.is_finite() && b >= 0.0 && b < u64::MAX as f64 {
        b as u64
    } else {
        u64::MAX
    }
}

/// Check an allocation of `bytes` for `what` against the process's budget
/// ([`MemoryBudget::from_env`]).
///
/// # Errors
///
/// [`MemoryError::BadBudget`] as [`MemoryBudget::from_env`]; [`MemoryError::OverBudget`]
/// when `bytes` exceeds the budget.
pub fn check_allocation(what: &str, bytes: u64, fix: &str) -> Result<(), MemoryError> {
    MemoryBudget::from_env()?.check(what, bytes, fix)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn over_budget_message() {
        let b = MemoryBudget::bytes(18 * 1024 * 1024 * 1024);
        let need = array_bytes(2.1e5 * 1.9e5, 8);
        let e = b
            .check(
                "grid: 210000 × 190000 cells at cell_m = 0.001",
                need,
                "use a larger cell_m",
            )
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "grid: 210000 × 190000 cells at cell_m = 0.001 need 297 GiB, above the memory budget of 18 GiB (given); use a larger cell_m"
        );
        assert!(b.check("small", 1 << 20, "").is_ok());
        assert!(b.check("edge", 18 * 1024 * 1024 * 1024, "").is_ok());
        let none = MemoryBudget {
            limit_bytes: None,
            source: BudgetSource::MemTotal,
        };
        assert!(none.check("anything", u64::MAX, "").is_ok());
    }

    #[test]
    fn budget_parsing() {
        assert_eq!(parse_budget_gib("2").unwrap(), 2 * 1024 * 1024 * 1024);
        assert_eq!(parse_budget_gib(" 0.5 ").unwrap(), 512 * 1024 * 1024);
        for bad in ["0", "-1", "lots", "nan", "inf", ""] {
            let e = parse_budget_gib(bad).unwrap_err().to_string();
            assert!(e.contains(BUDGET_ENV), "{e}");
        }
    }

    #[test]
    fn meminfo_parsing() {
        let t = "MemTotal:       16318412 kB\nMemFree:         1228340 kB\n";
        assert_eq!(mem_total_bytes(t), Some(16_318_412 * 1024));
        assert_eq!(mem_total_bytes("MemFree: 1 kB\n"), None);
        assert_eq!(mem_total_bytes("MemTotal: x kB\n"), None);
    }

    #[test]
    fn saturating_sizes() {
        assert_eq!(array_bytes(1e30, 8), u64::MAX);
        assert_eq!(array_bytes(f64::NAN, 8), u64::MAX);
        assert_eq!(array_bytes(10.0, 4), 40);
    }
}
