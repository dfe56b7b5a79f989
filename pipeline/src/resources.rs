//! Per-node resource figures. CPU time and peak RSS are process-wide, so they are attributed to
//! a node only when no other node ran at any time during it: [`Meter::start`] notes whether it
//! started alone (and then resets the peak-RSS mark through `/proc/self/clear_refs`), and
//! [`Meter::stop`] checks that no other node started meanwhile.

use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::time::Instant;

fn peak_rss_bytes() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// Reset the process's peak-RSS mark to its current RSS (Linux ≥ 4.0); false where unsupported.
fn reset_peak_rss() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}

/// Which nodes run at once, so CPU time and peak memory are attributed to a node only when it
/// ran alone (they are process-wide figures).
#[derive(Debug, Default)]
pub(crate) struct Concurrency {
    running: AtomicUsize,
    starts: AtomicU64,
}

/// Resource figures of one node run.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Measured {
    /// Wall time, s.
    pub wall_s: f64,
    /// CPU time of the process, s, where attributable.
    pub cpu_s: Option<f64>,
    /// Peak RSS of the process, bytes, where attributable.
    pub peak_rss_bytes: Option<u64>,
}

/// Measures a node from [`Meter::start`] to [`Meter::stop`].
pub(crate) struct Meter<'a> {
    conc: &'a Concurrency,
    t0: Instant,
    cpu0: f64,
    alone_at_start: bool,
    peak_reset: bool,
    start_no: u64,
}

impl<'a> Meter<'a> {
    pub(crate) fn start(conc: &'a Concurrency) -> Self {
        let alone_at_start = conc.running.fetch_add(1, Ordering::SeqCst) == 0;
        let start_no = conc.starts.fetch_add(1, Ordering::SeqCst) + 1;
        let peak_reset = alone_at_start && reset_peak_rss();
        Meter {
            conc,
            t0: Instant::now(),
            cpu0: seachange_core::cputime::process_cpu_s(),
            alone_at_start,
            peak_reset,
            start_no,
        }
    }

    pub(crate) fn stop(self) -> Measured {
        let wall_s = self.t0.elapsed().as_secs_f64();
        let alone = self.alone_at_start && self.conc.starts.load(Ordering::SeqCst) == self.start_no;
        let cpu = seachange_core::cputime::process_cpu_s() - self.cpu0;
        let m = Measured {
            wall_s,
            cpu_s: (alone && cpu.is_finite()).then_some(cpu),
            peak_rss_bytes: if alone && self.peak_reset {
                peak_rss_bytes()
            } else {
                None
            },
        };
        self.conc.running.fetch_sub(1, Ordering::SeqCst);
        m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resources_are_attributed_only_to_nodes_that_ran_alone() {
        let conc = Concurrency::default();
        let alone = Meter::start(&conc).stop();
        assert!(alone.cpu_s.is_some_and(|c| c >= 0.0));
        if std::path::Path::new("/proc/self/clear_refs").exists() {
            assert!(alone.peak_rss_bytes.is_some_and(|b| b > 0));
        }
        // Overlapping: a starts, b starts, a stops, b stops.
        let a = Meter::start(&conc);
        let b = Meter::start(&conc);
        let (ma, mb) = (a.stop(), b.stop());
        assert!(ma.cpu_s.is_none() && ma.peak_rss_bytes.is_none());
        assert!(mb.cpu_s.is_none() && mb.peak_rss_bytes.is_none());
        let a = Meter::start(&conc);
        let ma = a.stop();
        assert!(ma.cpu_s.is_some(), "alone again once the others stopped");
    }
}
