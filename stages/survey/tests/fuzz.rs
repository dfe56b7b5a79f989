#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
//! Random and mutated bytes fed to every reader (each CSV kind, session.toml, Parquet pings):
//! each read must return Ok or Err, never panic. Seeded, so failures reproduce.

use seachange_survey::sample::small_bundle;
use seachange_survey::*;

/// SplitMix64: a tiny seeded generator (keeps the test free of extra dependencies).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

const TOKENS: &[&[u8]] = &[
    b",",
    b"\n",
    b"\r\n",
    b"#",
    b"\"",
    b"nan",
    b"-inf",
    b"1e999",
    b"-",
    b"",
    b"\xff\xfe",
    b"[",
    b"]",
    b"=",
    b"time",
    b"beam",
    b"[[lbl.beacons]]",
    b"4294967296",
    b"-0",
    b"\0",
];

fn mutate(good: &[u8], r: &mut Rng) -> Vec<u8> {
    let mut b = good.to_vec();
    match r.below(6) {
        0 => (0..r.below(4096)).map(|_| r.next() as u8).collect(),
        1 => {
            for _ in 0..1 + r.below(8) {
                if !b.is_empty() {
                    let i = r.below(b.len());
                    b[i] = r.next() as u8;
                }
            }
            b
        }
        2 => {
            b.truncate(r.below(b.len() + 1));
            b
        }
        3 => {
            for _ in 0..1 + r.below(4) {
                let i = r.below(b.len() + 1);
                let t = TOKENS[r.below(TOKENS.len())];
                b.splice(i..i, t.iter().copied());
            }
            b
        }
        4 => {
            // Delete a random span.
            if !b.is_empty() {
                let i = r.below(b.len());
                let j = (i + r.below(64)).min(b.len());
                b.drain(i..j);
            }
            b
        }
        _ => {
            // Duplicate a random span elsewhere.
            if !b.is_empty() {
                let i = r.below(b.len());
                let j = (i + r.below(256)).min(b.len());
                let span = b[i..j].to_vec();
                let k = r.below(b.len() + 1);
                b.splice(k..k, span);
            }
            b
        }
    }
}

#[test]
fn every_reader_survives_random_and_mutated_bytes() {
    let files = [
        "session.toml",
        "nav/attitude.csv",
        "nav/dvl.csv",
        "nav/depth.csv",
        "nav/usbl.csv",
        "nav/lbl.csv",
        "sonar/pings.csv",
        "env/tide.csv",
        "env/barometer.csv",
        "env/ctd.csv",
        "sonar/pings.parquet",
    ];
    let b = small_bundle();
    let mut r = Rng(20_261_212);
    let (mut ok, mut errs) = (0, 0);
    for rel in files {
        let fmt = if rel.ends_with(".parquet") {
            PingFormat::Parquet
        } else {
            PingFormat::Csv
        };
        let d = tempfile::tempdir().unwrap();
        write_bundle(&b, d.path(), fmt).unwrap();
        let path = d.path().join(rel);
        let good = std::fs::read(&path).unwrap();
        for _ in 0..60 {
            let bytes = mutate(&good, &mut r);
            std::fs::write(&path, &bytes).unwrap();
            match read_bundle(d.path()) {
                Ok(_) => ok += 1,
                Err(e) => {
                    assert!(!e.to_string().is_empty());
                    errs += 1;
                }
            }
        }
    }
    // Both outcomes occur, so the mutations reach past the first check.
    assert!(ok > 20 && errs > 20, "ok {ok}, errors {errs}");
}
