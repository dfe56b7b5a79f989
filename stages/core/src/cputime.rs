//! Process CPU time for benchmarks, from `/proc/self/stat` (Linux): user + system time of this
//! process, and of its waited-for children (for external tools such as GMT), in seconds at the
//! kernel's 100 Hz tick (10 ms resolution). NaN where `/proc` is unavailable.

/// `(own, children)` CPU seconds: utime + stime (fields 14, 15) and cutime + cstime (16, 17).
pub fn cpu_times_s() -> (f64, f64) {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else {
        return (f64::NAN, f64::NAN);
    };
    parse_stat(&stat)
}

/// Own CPU seconds (user + system) of this process.
pub fn process_cpu_s() -> f64 {
    cpu_times_s().0
}

fn parse_stat(stat: &str) -> (f64, f64) {
    // The command name is parenthesised and may contain spaces: fields restart after the
    // last ')', where field 3 (state) is index 0.
    let Some((_, rest)) = stat.rsplit_once(')') else {
        return (f64::NAN, f64::NAN);
    };
    let f: Vec<&str> = rest.split_whitespace().collect();
    let field = |n: usize| {
        f.get(n - 3)
            .and_then(|v| v.parse::<f64>().ok())
            .map_or(f64::NAN, |t| t / 100.0)
    };
    (field(14) + field(15), field(16) + field(17))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_time_fields_after_a_command_with_spaces() {
        let s = "42 (a b) c) S 1 2 3 4 5 6 7 8 9 10 250 50 7 3 20 0";
        let (own, children) = parse_stat(s);
        assert!((own - 3.0).abs() < 1e-12 && (children - 0.1).abs() < 1e-12);
        assert!(parse_stat("no parenthesis").0.is_nan());
        let (o, _) = cpu_times_s();
        assert!(o.is_nan() || o >= 0.0);
    }
}
