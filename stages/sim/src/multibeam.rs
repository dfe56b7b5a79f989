//! Multibeam pings ray-cast against the true terrain raster.
//!
//! Beam b of B has the nominal angle a_b = −FOV/2 + b·FOV/(B − 1) in the sonar frame (from +z
//! toward +y), direction u_s = (0, sin a, cos a). At ping time t with world_from_body R, the
//! acoustic centre is o = p + R r_sonar and the world direction u = R M u_s. The true slant
//! range is the first intersection of o + r u with the seafloor ([`crate::terrain::Terrain::raycast`]);
//! no hit within `max_range_m` ⇒ no sounding. Then:
//!
//! * swath-edge dropout: within `edge_dropout_deg` of either edge a beam is dropped with
//!   probability `edge_dropout_probability` · (1 − distance to the edge / band);
//! * random dropout with `beam_dropout_probability`;
//! * range noise N(0, σ_range²) (σ from `[noise] range_m`);
//! * spikes: with `range_spike_fraction` the range is replaced by U(0.5, 1.5) · r.
//!
//! The sound speed is taken as uniform (straight rays). Pings run in parallel (rayon); each
//! ping has its own RNG stream, so the output is identical for any thread count.

use crate::scenario::{ErrorSpec, SonarSpec};
use crate::terrain::Terrain;
use crate::trajectory::TruthTrajectory;
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use rayon::prelude::*;
use seachange_core::frames::{rotation_from_rpy, rotation_from_rpy_deg};
use seachange_survey::{Pings, SensorMount};

/// One ping's soundings (beam, angle_deg, range_m) and its spike count.
type PingOut = (Vec<(u32, f32, f32)>, u64);

/// Beam angles in degrees.
pub fn beam_angles_deg(sonar: &SonarSpec) -> Vec<f64> {
    let b = sonar.beams.max(1);
    if b == 1 {
        return vec![0.0];
    }
    (0..b)
        .map(|k| -0.5 * sonar.fov_deg + k as f64 * sonar.fov_deg / (b - 1) as f64)
        .collect()
}

/// Simulate pings at `ping_times`; returns the pings and the spike count.
#[allow(clippy::too_many_arguments)]
pub fn pings(
    tr: &TruthTrajectory,
    terrain: &Terrain,
    ping_times: &[f64],
    sonar: &SonarSpec,
    mount: &SensorMount,
    range_sigma_m: f64,
    errors: &ErrorSpec,
    seed: u64,
) -> (Pings, u64) {
    let angles = beam_angles_deg(sonar);
    let fan = Fan {
        dirs: beam_directions(&angles),
        angles,
        mount_r: rotation_from_rpy_deg(mount.mount_rpy_deg),
        lever: Vector3::from(mount.lever_arm_m),
        max_range_m: sonar.max_range_m,
        errors: BeamErrors {
            half_fov_deg: 0.5 * sonar.fov_deg,
            band_deg: errors.edge_dropout_deg.max(0.0),
            range_sigma_m,
            errors,
        },
    };
    let per_ping: Vec<PingOut> = ping_times
        .par_iter()
        .enumerate()
        .map(|(k, &t)| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream(k as u64);
            fan.ping(tr, terrain, t, &mut rng)
        })
        .collect();
    assemble(ping_times, per_ping)
}

/// Unit beam directions `(0, sin a, cos a)` in the sonar frame.
fn beam_directions(angles_deg: &[f64]) -> Vec<Vector3<f64>> {
    angles_deg
        .iter()
        .map(|a| {
            let r = a.to_radians();
            Vector3::new(0.0, r.sin(), r.cos())
        })
        .collect()
}

/// The beam fan of a mounted sonar.
struct Fan<'a> {
    /// Nominal beam angles, degrees.
    angles: Vec<f64>,
    /// Their directions in the sonar frame.
    dirs: Vec<Vector3<f64>>,
    /// `body_from_sonar`.
    mount_r: nalgebra::Matrix3<f64>,
    /// Lever arm of the sonar, body frame, m.
    lever: Vector3<f64>,
    /// No hit within this range ⇒ no sounding, m.
    max_range_m: f64,
    /// What happens to a beam that hit.
    errors: BeamErrors<'a>,
}

impl Fan<'_> {
    /// One ping at time `t`: ray-cast every beam from the acoustic centre, then apply the
    /// beam errors (RNG draws in beam order).
    fn ping(
        &self,
        tr: &TruthTrajectory,
        terrain: &Terrain,
        t: f64,
        rng: &mut ChaCha8Rng,
    ) -> PingOut {
        let s = tr.state(t);
        let r = rotation_from_rpy(s.rpy_rad[0], s.rpy_rad[1], s.rpy_rad[2]);
        let o = Vector3::from(s.pos_m) + r * self.lever;
        let rm = r * self.mount_r;
        let mut out = Vec::with_capacity(self.dirs.len());
        let mut spikes = 0u64;
        for (b, (d, &a)) in self.dirs.iter().zip(&self.angles).enumerate() {
            let u = rm * d;
            let Some(range) = terrain.raycast([o.x, o.y, o.z], [u.x, u.y, u.z], self.max_range_m)
            else {
                continue;
            };
            let Some((m, spiked)) = self.errors.measure(range, a, rng) else {
                continue;
            };
            spikes += u64::from(spiked);
            if m > 0.0 {
                out.push((b as u32, a as f32, m as f32));
            }
        }
        (out, spikes)
    }
}

/// Dropouts, range noise and spikes of the beams.
struct BeamErrors<'a> {
    /// Half the fan's opening, degrees.
    half_fov_deg: f64,
    /// Width of the swath-edge dropout band, degrees (≥ 0).
    band_deg: f64,
    /// 1-σ range noise, m.
    range_sigma_m: f64,
    /// Dropout and spike probabilities.
    errors: &'a ErrorSpec,
}

impl BeamErrors<'_> {
    /// The measured range of a beam at angle `a` (degrees) whose true range is `range`, and
    /// whether it is a spike; `None` when the beam drops out. Draws, in order: the edge
    /// dropout (only inside the band), the random dropout, the noise, the spike and (for a
    /// spike) its factor.
    fn measure(&self, range: f64, a: f64, rng: &mut ChaCha8Rng) -> Option<(f64, bool)> {
        let (errors, band) = (self.errors, self.band_deg);
        let to_edge = self.half_fov_deg - a.abs();
        if band > 0.0 && to_edge < band {
            let p = errors.edge_dropout_probability * (1.0 - to_edge / band);
            if rng.gen_bool(p.clamp(0.0, 1.0)) {
                return None;
            }
        }
        if rng.gen_bool(errors.beam_dropout_probability.clamp(0.0, 1.0)) {
            return None;
        }
        let noise: f64 = rng.sample(StandardNormal);
        let m = range + self.range_sigma_m * noise;
        if rng.gen_bool(errors.range_spike_fraction.clamp(0.0, 1.0)) {
            return Some((range * rng.gen_range(0.5..1.5), true));
        }
        Some((m, false))
    }
}

/// The pings with at least one sounding, in time order, and the total spike count of those.
fn assemble(ping_times: &[f64], per_ping: Vec<PingOut>) -> (Pings, u64) {
    let total: usize = per_ping.iter().map(|(v, _)| v.len()).sum();
    let mut p = Pings {
        ping_time_s: Vec::with_capacity(ping_times.len()),
        ping_start: Vec::with_capacity(ping_times.len() + 1),
        beam: Vec::with_capacity(total),
        angle_deg: Vec::with_capacity(total),
        range_m: Vec::with_capacity(total),
    };
    p.ping_start.push(0);
    let mut spikes = 0;
    for (&t, (v, sp)) in ping_times.iter().zip(per_ping) {
        if v.is_empty() {
            continue;
        }
        spikes += sp;
        p.ping_time_s.push(t);
        for (b, a, r) in v {
            p.beam.push(b);
            p.angle_deg.push(a);
            p.range_m.push(r);
        }
        p.ping_start.push(p.beam.len() as u32);
    }
    (p, spikes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn angles_span_the_fan() {
        let a = beam_angles_deg(&SonarSpec::default());
        assert_eq!(a.len(), 256);
        assert!((a[0] + 45.0).abs() < 1e-12 && (a[255] - 45.0).abs() < 1e-12);
        let d = beam_directions(&[0.0, 90.0, -30.0]);
        assert_eq!(d[0], Vector3::new(0.0, 0.0, 1.0));
        assert!((d[1] - Vector3::new(0.0, 1.0, 0.0)).norm() < 1e-15);
        assert!((d[2] - Vector3::new(0.0, -0.5, 0.75f64.sqrt())).norm() < 1e-15);
    }

    fn errors(edge: f64, dropout: f64, spike: f64) -> ErrorSpec {
        ErrorSpec {
            edge_dropout_probability: edge,
            beam_dropout_probability: dropout,
            range_spike_fraction: spike,
            ..ErrorSpec::default()
        }
    }

    #[test]
    fn measure_draws_noise_then_spike_in_order() {
        let e = errors(0.0, 0.0, 0.0);
        let be = BeamErrors {
            half_fov_deg: 60.0,
            band_deg: 0.0,
            range_sigma_m: 0.1,
            errors: &e,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let got = be.measure(20.0, 10.0, &mut rng);
        // The same draws by hand: dropout (p = 0), noise, spike (p = 0).
        let mut by_hand = ChaCha8Rng::seed_from_u64(9);
        assert!(!by_hand.gen_bool(0.0));
        let z: f64 = by_hand.sample(StandardNormal);
        assert!(!by_hand.gen_bool(0.0));
        assert_eq!(got, Some((20.0 + 0.1 * z, false)));
        assert_eq!(
            rand::RngCore::next_u64(&mut rng),
            rand::RngCore::next_u64(&mut by_hand)
        );
        // Certain spike: the range scaled by U(0.5, 1.5).
        let e = errors(0.0, 0.0, 1.0);
        let be = BeamErrors { errors: &e, ..be };
        let (m, spiked) = be.measure(20.0, 10.0, &mut rng).unwrap();
        assert!(spiked && (10.0..30.0).contains(&m), "{m}");
    }

    #[test]
    fn measure_drops_beams_in_the_edge_band_and_at_random() {
        let e = errors(1.0, 0.0, 0.0);
        let be = BeamErrors {
            half_fov_deg: 60.0,
            band_deg: 5.0,
            range_sigma_m: 0.0,
            errors: &e,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        // At the very edge the dropout probability is 1; outside the band it is not drawn.
        assert_eq!(be.measure(20.0, 60.0, &mut rng), None);
        assert_eq!(be.measure(20.0, -60.0, &mut rng), None);
        assert_eq!(be.measure(20.0, 50.0, &mut rng), Some((20.0, false)));
        let e = errors(0.0, 1.0, 0.0);
        let be = BeamErrors { errors: &e, ..be };
        assert_eq!(be.measure(20.0, 0.0, &mut rng), None);
    }

    #[test]
    fn assemble_skips_empty_pings_and_sums_their_spikes() {
        let per_ping = vec![
            (vec![(0, -1.0, 10.0), (2, 1.0, 11.0)], 1),
            (Vec::new(), 5),
            (vec![(1, 0.0, 9.5)], 2),
        ];
        let (p, spikes) = assemble(&[1.0, 2.0, 3.0], per_ping);
        assert_eq!(spikes, 3);
        assert_eq!(p.ping_time_s, vec![1.0, 3.0]);
        assert_eq!(p.ping_start, vec![0, 2, 3]);
        assert_eq!(p.beam, vec![0, 2, 1]);
        assert_eq!(p.angle_deg, vec![-1.0, 1.0, 0.0]);
        assert_eq!(p.range_m, vec![10.0, 11.0, 9.5]);
        p.check_layout().unwrap();
    }
}
