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
    let dirs: Vec<Vector3<f64>> = angles
        .iter()
        .map(|a| {
            let r = a.to_radians();
            Vector3::new(0.0, r.sin(), r.cos())
        })
        .collect();
    let mount_r = rotation_from_rpy_deg(mount.mount_rpy_deg);
    let lever = Vector3::from(mount.lever_arm_m);
    let half = 0.5 * sonar.fov_deg;
    let band = errors.edge_dropout_deg.max(0.0);
    let per_ping: Vec<PingOut> = ping_times
        .par_iter()
        .enumerate()
        .map(|(k, &t)| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream(k as u64);
            let s = tr.state(t);
            let r = rotation_from_rpy(s.rpy_rad[0], s.rpy_rad[1], s.rpy_rad[2]);
            let o = Vector3::from(s.pos_m) + r * lever;
            let rm = r * mount_r;
            let mut out = Vec::with_capacity(dirs.len());
            let mut spikes = 0u64;
            for (b, (d, &a)) in dirs.iter().zip(&angles).enumerate() {
                let u = rm * d;
                let Some(range) =
                    terrain.raycast([o.x, o.y, o.z], [u.x, u.y, u.z], sonar.max_range_m)
                else {
                    continue;
                };
                let to_edge = half - a.abs();
                if band > 0.0 && to_edge < band {
                    let p = errors.edge_dropout_probability * (1.0 - to_edge / band);
                    if rng.gen_bool(p.clamp(0.0, 1.0)) {
                        continue;
                    }
                }
                if rng.gen_bool(errors.beam_dropout_probability.clamp(0.0, 1.0)) {
                    continue;
                }
                let noise: f64 = rng.sample(StandardNormal);
                let mut m = range + range_sigma_m * noise;
                if rng.gen_bool(errors.range_spike_fraction.clamp(0.0, 1.0)) {
                    m = range * rng.gen_range(0.5..1.5);
                    spikes += 1;
                }
                if m > 0.0 {
                    out.push((b as u32, a as f32, m as f32));
                }
            }
            (out, spikes)
        })
        .collect();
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
    }
}
