//! The online form: matchability from pings as they arrive, with bounded memory, so it can
//! run on the ship during a dive.
//!
//! Soundings (site NED) are binned into *tiles* of `step_m` (a square of registration cells,
//! two halves as in a map window: soundings alternate between them). The windows of the map
//! lattice (centres `((i + ½)·step, (j + ½)·step)`, side `window_m`) that a ping's tiles touch
//! become *pending*; a pending window that no ping has touched for `idle_pings` pings is
//! complete (the swath has left it): it is scored exactly as a map window and emitted, and
//! the tiles no pending window covers any more are dropped. Memory is therefore the tiles
//! under the pending windows — the swath's recent footprint widened by a window — whatever
//! the length of the dive. A window revisited later (the next line) is pending again and
//! emitted again from the soundings of that pass: what a submap of that pass would see.

use crate::metrics::{Model, WindowMetrics, evaluate_window};
use crate::window::{WindowLattice, WindowSums};
use std::collections::{BTreeMap, HashMap};

/// One completed window.
#[derive(Debug, Clone, PartialEq)]
pub struct OnlineWindow {
    /// Lattice index (north, east).
    pub key: (i64, i64),
    /// Centre north, site NED, m.
    pub centre_north_m: f64,
    /// Centre east, m.
    pub centre_east_m: f64,
    /// Index of the ping after which it completed (0-based).
    pub completed_after_ping: u64,
    /// Its metrics (`None` below `min_coverage`).
    pub metrics: Option<WindowMetrics>,
}

/// Per-cell sums of one half of a tile.
#[derive(Debug, Clone)]
struct HalfSums {
    sum_m: Vec<[f64; 3]>,
    count: Vec<u32>,
}

/// A `step_m` square of `k × k` cells.
#[derive(Debug, Clone)]
struct Tile {
    halves: [HalfSums; 2],
}

/// The streaming scorer.
#[derive(Debug, Clone)]
pub struct OnlineMatchability {
    model: Model,
    cell_m: f64,
    cells_per_tile: usize,
    idle_pings: u64,
    tiles: HashMap<(i64, i64), Tile>,
    pending: BTreeMap<(i64, i64), u64>,
    ping: u64,
    parity: usize,
}

impl OnlineMatchability {
    /// A scorer with `model` (window, step and cell from its parameters); windows complete
    /// after `idle_pings` pings without a sounding in them.
    pub fn new(model: Model, idle_pings: u64) -> OnlineMatchability {
        let p = &model.params;
        let cells_per_tile = (p.step_m / p.cell_m).round().max(1.0) as usize;
        OnlineMatchability {
            cell_m: p.step_m / cells_per_tile as f64,
            cells_per_tile,
            idle_pings,
            tiles: HashMap::new(),
            pending: BTreeMap::new(),
            ping: 0,
            parity: 0,
            model,
        }
    }

    /// Tiles held.
    pub fn tiles(&self) -> usize {
        self.tiles.len()
    }

    /// Windows pending.
    pub fn pending(&self) -> usize {
        self.pending.len()
    }

    fn step(&self) -> f64 {
        self.model.params.step_m
    }

    /// Add one sounding (north, east, down); the tile it falls in.
    fn add(&mut self, p: &[f64; 3]) -> Option<(i64, i64)> {
        if !p.iter().all(|v| v.is_finite()) {
            return None;
        }
        let (step, k) = (self.step(), self.cells_per_tile);
        let (tn, te) = ((p[0] / step).floor(), (p[1] / step).floor());
        let key = (tn as i64, te as i64);
        let r = (((p[0] - tn * step) / self.cell_m) as usize).min(k - 1);
        let c = (((p[1] - te * step) / self.cell_m) as usize).min(k - 1);
        let half = self.parity;
        self.parity ^= 1;
        let tile = self.tiles.entry(key).or_insert_with(|| Tile {
            halves: std::array::from_fn(|_| HalfSums {
                sum_m: vec![[0.0; 3]; k * k],
                count: vec![0; k * k],
            }),
        });
        let h = &mut tile.halves[half];
        let s = &mut h.sum_m[r * k + c];
        *s = [s[0] + p[0], s[1] + p[1], s[2] + p[2]];
        h.count[r * k + c] += 1;
        Some(key)
    }

    /// Window indices whose footprint meets tile index `a` along one axis.
    fn windows_of_tile(&self, a: i64) -> std::ops::RangeInclusive<i64> {
        let r = 0.5 * self.model.params.window_m / self.step();
        let lo = (a as f64 - r - 0.5).floor() as i64 + 1;
        let hi = (a as f64 + 0.5 + r).ceil() as i64 - 1;
        lo..=hi
    }

    /// Tile indices a window's footprint meets along one axis.
    fn tiles_of_window(&self, i: i64) -> std::ops::RangeInclusive<i64> {
        let r = 0.5 * self.model.params.window_m / self.step();
        let lo = (i as f64 + 0.5 - r).floor() as i64;
        let hi = (i as f64 + 0.5 + r).ceil() as i64 - 1;
        lo..=hi
    }

    /// Take one ping's soundings (site NED: north, east, down, m); the windows it completed.
    pub fn push_ping(&mut self, soundings: &[[f64; 3]]) -> Vec<OnlineWindow> {
        let mut touched: Vec<(i64, i64)> = Vec::new();
        for p in soundings {
            if let Some(key) = self.add(p)
                && touched.last() != Some(&key)
                && !touched.contains(&key)
            {
                touched.push(key);
            }
        }
        for (a, b) in touched {
            for i in self.windows_of_tile(a) {
                for j in self.windows_of_tile(b) {
                    self.pending.insert((i, j), self.ping);
                }
            }
        }
        let done: Vec<(i64, i64)> = self
            .pending
            .iter()
            .filter(|&(_, &last)| last + self.idle_pings < self.ping)
            .map(|(&k, _)| k)
            .collect();
        let out = done.into_iter().map(|k| self.complete(k)).collect();
        self.ping += 1;
        out
    }

    /// Complete every pending window (end of the dive).
    pub fn finish(&mut self) -> Vec<OnlineWindow> {
        let keys: Vec<(i64, i64)> = self.pending.keys().copied().collect();
        keys.into_iter().map(|k| self.complete(k)).collect()
    }

    /// The sums of window `key` from the tiles.
    fn window_sums(&self, key: (i64, i64), lattice: &WindowLattice) -> WindowSums {
        let mut sums = lattice.empty_window();
        for a in self.tiles_of_window(key.0) {
            for b in self.tiles_of_window(key.1) {
                let Some(tile) = self.tiles.get(&(a, b)) else {
                    continue;
                };
                for (half, h) in tile.halves.iter().enumerate() {
                    for (s, &n) in h.sum_m.iter().zip(&h.count).filter(|(_, n)| **n > 0) {
                        let nf = f64::from(n);
                        let Some((i, _, _)) = lattice.locate(s[0] / nf, s[1] / nf) else {
                            continue;
                        };
                        let rel = [
                            s[0] - nf * lattice.centre_north_m,
                            s[1] - nf * lattice.centre_east_m,
                            s[2],
                        ];
                        sums.add_cell(i, half, rel, n);
                    }
                }
            }
        }
        sums
    }

    /// Score, emit and forget window `key`, dropping the tiles no pending window needs.
    fn complete(&mut self, key: (i64, i64)) -> OnlineWindow {
        self.pending.remove(&key);
        let step = self.step();
        let (n, e) = ((key.0 as f64 + 0.5) * step, (key.1 as f64 + 0.5) * step);
        let lattice = WindowLattice::new(n, e, self.model.params.window_m, self.cell_m);
        let metrics = evaluate_window(self.window_sums(key, &lattice), &self.model);
        for a in self.tiles_of_window(key.0) {
            for b in self.tiles_of_window(key.1) {
                let needed = self.windows_of_tile(a).any(|i| {
                    self.windows_of_tile(b)
                        .any(|j| self.pending.contains_key(&(i, j)))
                });
                if !needed {
                    self.tiles.remove(&(a, b));
                }
            }
        }
        OnlineWindow {
            key,
            centre_north_m: n,
            centre_east_m: e,
            completed_after_ping: self.ping,
            metrics,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::MatchabilityParams;
    use crate::synthetic::{Terrain, TerrainKind};

    /// Ping `k` of a northward line at 0.5 m/s and 10 Hz: 256 soundings across 7 m.
    fn ping(t: &Terrain, k: usize, east0_m: f64) -> Vec<[f64; 3]> {
        let north = 0.05 * k as f64;
        (0..256)
            .map(|b| {
                let e = east0_m - 3.5 + 7.0 * b as f64 / 255.0;
                [north, e, t.height_m(north, e)]
            })
            .collect()
    }

    fn scorer() -> OnlineMatchability {
        OnlineMatchability::new(Model::new(&MatchabilityParams::default(), 0.006), 2)
    }

    #[test]
    fn emitted_windows_are_scored_like_map_windows() {
        let t = Terrain::new(TerrainKind::Wreck, 3);
        let mut online = scorer();
        let pings: Vec<Vec<[f64; 3]>> = (0..200).map(|k| ping(&t, k, 0.3)).collect();
        let mut out = Vec::new();
        for p in &pings {
            out.extend(online.push_ping(p));
        }
        out.extend(online.finish());
        let target = out
            .iter()
            .find(|w| w.key == (4, 0))
            .expect("window (4, 0) emitted");
        // The same soundings, halves alternating in the same order, straight into the window.
        let model = Model::new(&MatchabilityParams::default(), 0.006);
        let lattice = WindowLattice::new(target.centre_north_m, target.centre_east_m, 4.0, 0.1);
        let mut sums = lattice.empty_window();
        for (k, s) in pings.iter().flatten().enumerate() {
            sums.add(&lattice, s[0], s[1], s[2], k);
        }
        let direct = evaluate_window(sums, &model).unwrap();
        let got = target.metrics.unwrap();
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-6 * a.abs().max(b.abs()).max(1e-9);
        assert!(close(
            got.information.sigma_weak_m,
            direct.information.sigma_weak_m
        ));
        assert!(close(
            got.information.sigma_strong_m,
            direct.information.sigma_strong_m
        ));
        assert!(close(got.z_variance_m2, direct.z_variance_m2));
        assert_eq!(got.ambiguity.ambiguous, direct.ambiguity.ambiguous);
        // Windows complete in order along the track, each once per pass.
        let keys: std::collections::BTreeSet<_> = out.iter().map(|w| w.key).collect();
        assert_eq!(keys.len(), out.len());
    }

    #[test]
    fn memory_stays_bounded_along_a_long_line() {
        let t = Terrain::new(TerrainKind::Textured, 1);
        let mut online = scorer();
        let (mut most, mut emitted) = (0, 0);
        for k in 0..4000 {
            emitted += online.push_ping(&ping(&t, k, 0.0)).len();
            most = most.max(online.tiles());
        }
        // 200 m of track: ~200 × 8 windows emitted, but never more than the tiles under the
        // window-wide band around the current swath (≈ 9 × 6).
        assert!(emitted > 1000, "{emitted}");
        assert!(most < 80, "{most} tiles");
        assert!(online.pending() < 80);
        let rest = online.finish();
        assert!(!rest.is_empty() && online.pending() == 0);
    }
}
