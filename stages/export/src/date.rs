//! UTC calendar dates from UNIX seconds (for product metadata): the proleptic Gregorian
//! days-from-civil inverse (H. Hinnant's algorithm), exact for every day since 1970.

/// `YYYY-MM-DD` and `YYYY-MM-DDThh:mm:ssZ` of a UNIX time (seconds, UTC). Times before 1970 or
/// non-finite give the epoch itself.
pub fn utc_date_time(unix_s: f64) -> (String, String) {
    let s = if unix_s.is_finite() && unix_s > 0.0 {
        unix_s.floor() as i64
    } else {
        0
    };
    let (days, secs) = (s.div_euclid(86_400), s.rem_euclid(86_400));
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    let date = format!("{year:04}-{month:02}-{day:02}");
    let time = format!(
        "{date}T{:02}:{:02}:{:02}Z",
        secs / 3600,
        (secs / 60) % 60,
        secs % 60
    );
    (date, time)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_dates() {
        assert_eq!(utc_date_time(0.0).1, "1970-01-01T00:00:00Z");
        assert_eq!(utc_date_time(951_782_400.0).0, "2000-02-29");
        assert_eq!(utc_date_time(1_700_000_000.5).1, "2023-11-14T22:13:20Z");
        assert_eq!(utc_date_time(4_107_542_399.0).1, "2100-02-28T23:59:59Z");
        assert_eq!(utc_date_time(f64::NAN).0, "1970-01-01");
    }
}
