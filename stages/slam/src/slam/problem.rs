//! The session's factor graph: DR chain, USBL fixes, the initial prior, LBL beacons and
//! ranges and the registration links, each added by its own step of [`Problem::solve`], and
//! the solved states, marginals, beacons and link weights read back.

use super::{Beacon, Link, LinkKernel, SlamError, SlamParams, dr_at, info6_from_info4};
use crate::factors::{LinkTranslation, dr_conditional, dr_information};
use crate::submaps::Submap;
use nalgebra::{DMatrix, Matrix3, SMatrix, Vector3};
use seachange_core::geodesy::LocalFrame;
use seachange_graph::{
    AbsolutePosition, FactorId, Graph, GraphError, Kernel, Pose3, PriorPoint3, PriorState12, Range,
    RelativePose, SolverOptions, VarId,
};
use seachange_nav::NavSolution;
use seachange_survey::Bundle;
use seachange_survey::georef::BodyPose;
use std::collections::BTreeMap;

pub(super) struct Problem<'a> {
    pub(super) bundle: &'a Bundle,
    pub(super) frame: &'a LocalFrame,
    pub(super) dr: &'a NavSolution,
    pub(super) maps: &'a [Submap],
    pub(super) chain: &'a seachange_nav::ConditionalChain,
    pub(super) params: &'a SlamParams,
}

pub(super) struct Solved {
    pub(super) states: Vec<[f64; 12]>,
    pub(super) marg: Vec<SMatrix<f64, 12, 12>>,
    pub(super) beacons: Vec<Beacon>,
    pub(super) link_weights: BTreeMap<(usize, usize), f64>,
    pub(super) usbl_used: usize,
    pub(super) usbl_rejected: usize,
    pub(super) lbl_used: usize,
    pub(super) report: seachange_graph::SolveReport,
}

/// A solved graph whose marginals are not computed yet.
pub(super) struct Unfinished {
    session: String,
    g: Graph,
    vars: Vec<VarId>,
    lbl: LblTerms,
    link_ids: Vec<LinkFactor>,
    report: seachange_graph::SolveReport,
    /// Solved origin states, one per submap.
    pub(super) states: Vec<[f64; 12]>,
    usbl_used: usize,
    usbl_rejected: usize,
}

impl Unfinished {
    /// Each link's squared whitened residual `rᵀΩr` at the solution and its rank (the rows
    /// of its square-root information), by submap pair.
    pub(super) fn link_chi2(&self) -> Result<LinkChi2, SlamError> {
        let mut out = BTreeMap::new();
        for (ab, id) in &self.link_ids {
            let Some(f) = self.g.factor(*id) else {
                continue;
            };
            let mut e = vec![0.0; f.error_dim()];
            f.evaluate(self.g.values(), &mut e, None)
                .map_err(|source| SlamError::Graph {
                    session: self.session.clone(),
                    source,
                })?;
            let w = f.sqrt_information();
            let we = w * nalgebra::DVector::from_vec(e);
            out.insert(*ab, (we.norm_squared(), w.nrows()));
        }
        Ok(out)
    }

    /// The marginals of the states and beacons, and everything read back from the graph.
    pub(super) fn finish(self) -> Result<Solved, SlamError> {
        let mut all: Vec<VarId> = self.vars.clone();
        all.extend(self.lbl.beacon_vars.iter().map(|b| b.1));
        let marg =
            seachange_graph::marginals(&self.g, &all).map_err(|source| SlamError::Graph {
                session: self.session.clone(),
                source,
            })?;
        let marg12 = state_marginals(&marg, self.vars.len());
        let beacons = beacons_of(&self.g, &self.lbl, &marg, self.vars.len(), &self.states);
        let link_weights = link_weights(&self.link_ids, &self.report.downweighted);
        Ok(Solved {
            states: self.states,
            marg: marg12,
            beacons,
            link_weights,
            usbl_used: self.usbl_used,
            usbl_rejected: self.usbl_rejected,
            lbl_used: self.lbl.used,
            report: self.report,
        })
    }
}

impl Problem<'_> {
    fn submap_of(&self, t: f64) -> Option<usize> {
        let first = self.maps.first()?;
        let last = self.maps.last()?;
        if !(t >= first.first_time_s && t <= last.last_time_s) {
            return None;
        }
        let k = self.maps.partition_point(|m| m.first_time_s <= t);
        Some(k.saturating_sub(1))
    }

    /// A sensor's position at time t in the frame of its submap's DR origin.
    fn lever_in_origin(&self, t: f64, lever: &[f64; 3]) -> Option<(usize, [f64; 3], [f64; 3])> {
        let k = self.submap_of(t)?;
        let (pose, var) = dr_at(self.dr, t)?;
        let o = BodyPose::from_state(&self.maps[k].origin);
        let ov = self.dr.covariance.get(self.maps[k].first_ping)?;
        let w = pose.apply(&Vector3::from(*lever));
        let l = o.rotation.transpose() * (w - o.position);
        let growth = [
            (var[0] - ov[(0, 0)]).max(0.0),
            (var[1] - ov[(1, 1)]).max(0.0),
            (var[2] - ov[(2, 2)]).max(0.0),
        ];
        Some((k, [l.x, l.y, l.z], growth))
    }

    /// Solve the session's graph from `init` (one origin state per submap) with the
    /// registration `links`: DR chain, USBL fixes, initial prior, LBL beacons and ranges,
    /// links — added in that order. The marginals of the states and beacons are left to
    /// [`Unfinished::finish`]: the rounds need them only from their last solve.
    pub(super) fn solve(
        &self,
        init: &[[f64; 12]],
        links: &[&Link],
    ) -> Result<Unfinished, SlamError> {
        let session = self.bundle.meta.name.clone();
        let gerr = |source| SlamError::Graph {
            session: session.clone(),
            source,
        };
        let mut g = Graph::new();
        let vars: Vec<VarId> = init.iter().map(|x| g.add_state12(*x)).collect();
        self.add_dr_chain(&mut g, &vars).map_err(gerr)?;
        let (usbl_used, usbl_rejected) = self.add_usbl(&mut g, &vars).map_err(gerr)?;
        self.add_initial_prior(&mut g, &vars, usbl_used > 0)
            .map_err(gerr)?;
        let lbl = self.add_lbl(&mut g, &vars).map_err(gerr)?;
        let link_ids = self.add_links(&mut g, &vars, links).map_err(gerr)?;
        let report = seachange_graph::solve(&mut g, &SolverOptions::default()).map_err(gerr)?;
        let states: Vec<[f64; 12]> = vars
            .iter()
            .zip(init)
            .map(|(v, x)| g.state12(*v).unwrap_or(*x))
            .collect();
        Ok(Unfinished {
            session,
            g,
            vars,
            lbl,
            link_ids,
            report,
            states,
            usbl_used,
            usbl_rejected,
        })
    }

    /// The DR chain: each step's information (when it has any) and its conditional.
    fn add_dr_chain(&self, g: &mut Graph, vars: &[VarId]) -> Result<(), GraphError> {
        for (k, f) in self.chain.factors.iter().enumerate() {
            let (Some(&a), Some(&b)) = (vars.get(k), vars.get(k + 1)) else {
                continue;
            };
            let info = dr_information(a, f);
            if info.rank()? > 0 {
                g.add_factor(info)?;
            }
            g.add_factor(dr_conditional(a, b, f))?;
        }
        Ok(())
    }

    /// The USBL fixes (when enabled and present) with the session's bias variable, each gated
    /// against the dead-reckoned track. Returns the fixes used and rejected by the gate.
    fn add_usbl(&self, g: &mut Graph, vars: &[VarId]) -> Result<(usize, usize), GraphError> {
        let noise = &self.bundle.meta.noise;
        let sensors = &self.bundle.meta.sensors;
        let huber = Kernel::Huber(self.params.absolute_kernel_scale);
        let mut usbl_used = 0;
        let mut usbl_rejected = 0;
        let Some(u) = self.bundle.usbl.as_ref().filter(|_| self.params.use_usbl) else {
            return Ok((usbl_used, usbl_rejected));
        };
        // The constant per-session USBL bias: one point variable shared by every fix,
        // prior N(0, σ_b² I); the submap marginals then carry it.
        let bias = match self.bundle.usbl_bias_sigma_m() {
            Some(s_b) if s_b > 0.0 => {
                let v = g.add_point3([0.0; 3]);
                g.add_factor(PriorPoint3 {
                    var: v,
                    mean: [0.0; 3],
                    covariance: Matrix3::identity() * (s_b * s_b),
                })?;
                Some(v)
            }
            _ => None,
        };
        for i in 0..u.time_s.len() {
            let Some((k, lever, growth)) =
                self.lever_in_origin(u.time_s[i], &sensors.usbl.lever_arm_m)
            else {
                continue;
            };
            let z = self.frame.to_ned(u.lat_deg[i], u.lon_deg[i], u.depth_m[i]);
            if !z.iter().all(|v| v.is_finite()) {
                continue;
            }
            let s2 = noise.usbl_m * noise.usbl_m;
            // Gate against the dead-reckoned track: a Huber kernel bounds an outlier's
            // pull but does not remove it, and 10-m-class fixes have 40-m outliers.
            if let Some((pose, var)) = dr_at(self.dr, u.time_s[i]) {
                let w = pose.apply(&Vector3::from(sensors.usbl.lever_arm_m));
                let m2 = usbl_gate_m2(&z, &w, s2, &var);
                if m2 > self.params.usbl_gate_chi2 || m2.is_nan() {
                    usbl_rejected += 1;
                    continue;
                }
            }
            let cov = Matrix3::from_diagonal(&Vector3::new(
                s2 + growth[0],
                s2 + growth[1],
                s2 + growth[2],
            ));
            g.add_factor(AbsolutePosition {
                var: vars[k],
                lever_arm_body: lever,
                position_ned: z,
                covariance: cov,
                kernel: huber,
                bias,
            })?;
            usbl_used += 1;
        }
        Ok((usbl_used, usbl_rejected))
    }

    /// The prior on the first state. The georeferenced prior already holds the USBL fixes'
    /// information (their median); with the fixes in the graph (`with_usbl`), the prior keeps
    /// only the uninformative horizontal σ.
    fn add_initial_prior(
        &self,
        g: &mut Graph,
        vars: &[VarId],
        with_usbl: bool,
    ) -> Result<(), GraphError> {
        let prior = if with_usbl {
            &self.chain.initial_prior_unreferenced
        } else {
            &self.chain.initial_prior
        };
        let mut prior_mean = [0.0; 12];
        prior_mean.copy_from_slice(prior.mean.as_slice());
        if let Some(&v0) = vars.first() {
            g.add_factor(PriorState12 {
                var: v0,
                mean: prior_mean,
                covariance: prior.covariance,
            })?;
        }
        Ok(())
    }

    /// The LBL beacons (point variables with their surveyed priors) and ranges (when enabled
    /// and present).
    fn add_lbl(&self, g: &mut Graph, vars: &[VarId]) -> Result<LblTerms, GraphError> {
        let mut out = LblTerms::default();
        let Some(l) = self.bundle.lbl.as_ref().filter(|_| self.params.use_lbl) else {
            return Ok(out);
        };
        let noise = &self.bundle.meta.noise;
        let sensors = &self.bundle.meta.sensors;
        let huber = Kernel::Huber(self.params.absolute_kernel_scale);
        let mut by_index: BTreeMap<u32, usize> = BTreeMap::new();
        for (bi, id) in l.beacon_ids.iter().enumerate() {
            if let Some(spec) = self.bundle.meta.lbl.beacons.iter().find(|b| &b.id == id) {
                let p = self.frame.to_ned(spec.lat_deg, spec.lon_deg, spec.depth_m);
                let v = g.add_point3(p);
                let s2 = spec.sigma_m * spec.sigma_m;
                let sz2 = spec.depth_sigma() * spec.depth_sigma();
                g.add_factor(PriorPoint3 {
                    var: v,
                    mean: p,
                    covariance: Matrix3::from_diagonal(&Vector3::new(s2, s2, sz2)),
                })?;
                by_index.insert(bi as u32, out.beacon_vars.len());
                out.beacon_vars.push((id.clone(), v, p, 0));
            }
        }
        for i in 0..l.time_s.len() {
            let Some(&bv) = l.beacon.get(i).and_then(|b| by_index.get(b)) else {
                continue;
            };
            let Some((k, lever, growth)) =
                self.lever_in_origin(l.time_s[i], &sensors.lbl.lever_arm_m)
            else {
                continue;
            };
            if !l.range_m[i].is_finite() {
                continue;
            }
            let sigma = (noise.lbl_m * noise.lbl_m + growth[0].max(growth[1])).sqrt();
            g.add_factor(Range {
                state: vars[k],
                point: out.beacon_vars[bv].1,
                lever_arm_body: lever,
                range_m: l.range_m[i],
                sigma_m: sigma,
                kernel: huber,
            })?;
            out.range_uses.push(crate::beacon_relative::RangeUse {
                beacon: bv,
                submap: k,
                lever_origin_m: lever,
                range_m: l.range_m[i],
                sigma_m: sigma,
            });
            out.beacon_vars[bv].3 += 1;
            out.used += 1;
        }
        Ok(out)
    }

    /// The registration links: 4-DoF relative poses when yaw is estimated, else 3-DoF
    /// translations. Returns each link's submap pair and factor id.
    fn add_links(
        &self,
        g: &mut Graph,
        vars: &[VarId],
        links: &[&Link],
    ) -> Result<Vec<LinkFactor>, GraphError> {
        let kernel = link_kernel(self.params);
        let mut link_ids = Vec::new();
        for l in links {
            let reg = &l.registration;
            let id = if self.params.registration.estimate_yaw {
                let (ma, mb) = (&self.maps[l.a], &self.maps[l.b]);
                let xa = BodyPose::from_state(&ma.origin);
                let xb = BodyPose::from_state(&mb.origin);
                // Level frames: X = (R_DR, 0); measured body a_from_b = X_a⁻¹ M4 X_b.
                let m4 = &reg.a_from_b;
                let m4p = Pose3::from_parts(m4.rotation(), m4.t());
                let x_a = Pose3::from_parts(xa.rotation, Vector3::zeros());
                let x_b = Pose3::from_parts(xb.rotation, Vector3::zeros());
                let measured = x_a.inverse().compose(&m4p).compose(&x_b);
                let info = info6_from_info4(&reg.information, m4, &xb.rotation);
                g.add_factor(RelativePose {
                    a: vars[l.a],
                    b: vars[l.b],
                    measured_a_from_b: measured,
                    information: info,
                    kernel,
                })?
            } else {
                let info3 = reg.information.fixed_view::<3, 3>(0, 0).into_owned();
                let f: Box<dyn seachange_graph::Factor> = Box::new(LinkTranslation::new(
                    vars[l.a],
                    vars[l.b],
                    reg.a_from_b.t(),
                    &info3,
                    kernel,
                )?);
                g.add_factor(f)?
            };
            link_ids.push(((l.a, l.b), id));
        }
        Ok(link_ids)
    }
}

/// A link's submap pair `(a, b)` and its factor in the graph.
type LinkFactor = ((usize, usize), FactorId);

/// Each link's `rᵀΩr` at a solution and its rank, by submap pair.
pub(super) type LinkChi2 = BTreeMap<(usize, usize), (f64, usize)>;

/// What [`Problem::add_lbl`] added: beacons (id, variable, given NED position, ranges),
/// the ranges as used, and their count.
#[derive(Default)]
struct LblTerms {
    beacon_vars: Vec<(String, VarId, [f64; 3], usize)>,
    range_uses: Vec<crate::beacon_relative::RangeUse>,
    used: usize,
}

/// Squared horizontal Mahalanobis distance of a USBL fix `z` (NED) from the dead-reckoned
/// sensor position `w`, with the fix variance `s2` and the DR variances `var` (north, east).
fn usbl_gate_m2(z: &[f64; 3], w: &Vector3<f64>, s2: f64, var: &[f64; 3]) -> f64 {
    (z[0] - w.x).powi(2) / (s2 + var[0]) + (z[1] - w.y).powi(2) / (s2 + var[1])
}

/// The robust kernel of the registration links.
fn link_kernel(params: &SlamParams) -> Kernel {
    match params.link_kernel {
        LinkKernel::Cauchy => Kernel::Cauchy(params.link_kernel_scale),
        LinkKernel::Huber => Kernel::Huber(params.link_kernel_scale),
        LinkKernel::Gnc => Kernel::Gnc(params.link_kernel_scale),
        LinkKernel::None => Kernel::None,
    }
}

/// The first `n` marginals as 12 × 12 state covariances (NaN where not 12 × 12).
fn state_marginals(marg: &[DMatrix<f64>], n: usize) -> Vec<SMatrix<f64, 12, 12>> {
    marg.iter()
        .take(n)
        .map(|m| {
            if m.nrows() == 12 && m.ncols() == 12 {
                SMatrix::<f64, 12, 12>::from_column_slice(m.as_slice())
            } else {
                SMatrix::<f64, 12, 12>::from_element(f64::NAN)
            }
        })
        .collect()
}

/// The solved beacons: estimate (the given position when unsolved), 1-σ from their
/// marginals (after the `n_states` state marginals), range counts and the covariance
/// relative to the solved `states`.
fn beacons_of(
    g: &Graph,
    lbl: &LblTerms,
    marg: &[DMatrix<f64>],
    n_states: usize,
    states: &[[f64; 12]],
) -> Vec<Beacon> {
    lbl.beacon_vars
        .iter()
        .enumerate()
        .map(|(i, (id, v, given, n))| {
            let est = g.point3(*v).unwrap_or(*given);
            let m = marg.get(n_states + i);
            let sig = |k: usize| {
                m.filter(|m| m.nrows() == 3)
                    .map_or(f64::NAN, |m| m[(k, k)].max(0.0).sqrt())
            };
            Beacon {
                id: id.clone(),
                given_ned_m: *given,
                estimated_ned_m: est,
                sigma_ned_m: [sig(0), sig(1), sig(2)],
                ranges: *n,
                relative_covariance_m2: crate::beacon_relative::relative_covariance(
                    i,
                    est,
                    &lbl.range_uses,
                    states,
                ),
            }
        })
        .collect()
}

/// Each link's robust weight from the solver's down-weighted factors (1 when not listed).
fn link_weights(
    link_ids: &[LinkFactor],
    downweighted: &[(FactorId, f64)],
) -> BTreeMap<(usize, usize), f64> {
    let down: BTreeMap<usize, f64> = downweighted.iter().map(|(f, w)| (f.0, *w)).collect();
    link_ids
        .iter()
        .map(|(ab, id)| (*ab, down.get(&id.0).copied().unwrap_or(1.0)))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn usbl_gate_is_the_horizontal_mahalanobis_distance() {
        let z = [3.0, -4.0, 100.0];
        let w = Vector3::new(0.0, 0.0, 0.0);
        // 3² / (1 + 8) + 4² / (1 + 15); depth plays no part.
        assert_eq!(usbl_gate_m2(&z, &w, 1.0, &[8.0, 15.0, 0.0]), 1.0 + 1.0);
        assert_eq!(
            usbl_gate_m2(&z, &Vector3::new(3.0, -4.0, 0.0), 1.0, &[0.0; 3]),
            0.0
        );
        assert!(usbl_gate_m2(&z, &w, 0.0, &[0.0, 0.0, 0.0]).is_infinite());
    }

    #[test]
    fn link_kernel_follows_the_parameters() {
        let mut p = SlamParams {
            link_kernel_scale: 2.5,
            ..SlamParams::default()
        };
        for (k, want) in [
            (LinkKernel::Cauchy, Kernel::Cauchy(2.5)),
            (LinkKernel::Huber, Kernel::Huber(2.5)),
            (LinkKernel::Gnc, Kernel::Gnc(2.5)),
            (LinkKernel::None, Kernel::None),
        ] {
            p.link_kernel = k;
            assert_eq!(link_kernel(&p), want);
        }
    }

    #[test]
    fn state_marginals_take_the_first_n_and_mark_bad_shapes() {
        let good = DMatrix::<f64>::from_fn(12, 12, |r, c| (r * 12 + c) as f64);
        let marg = vec![good.clone(), DMatrix::zeros(3, 3), good];
        let m = state_marginals(&marg, 2);
        assert_eq!(m.len(), 2);
        assert_eq!(m[0][(1, 0)], 12.0);
        assert_eq!(m[0][(0, 1)], 1.0);
        assert!(m[1].iter().all(|v| v.is_nan()));
    }

    #[test]
    fn link_weights_default_to_one() {
        let ids = [((0, 1), FactorId(4)), ((1, 2), FactorId(7))];
        let w = link_weights(&ids, &[(FactorId(7), 0.25), (FactorId(9), 0.5)]);
        assert_eq!(w.len(), 2);
        assert_eq!(w[&(0, 1)], 1.0);
        assert_eq!(w[&(1, 2)], 0.25);
    }

    #[test]
    fn unsolved_beacons_keep_their_given_position() {
        let mut g = Graph::new();
        let v = g.add_point3([1.0, 2.0, 3.0]);
        let lbl = LblTerms {
            beacon_vars: vec![("B1".to_string(), v, [1.0, 2.0, 3.0], 5)],
            range_uses: Vec::new(),
            used: 0,
        };
        let cov = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![4.0, 9.0, -1.0]));
        let b = beacons_of(&g, &lbl, &[DMatrix::zeros(12, 12), cov], 1, &[]);
        assert_eq!(b.len(), 1);
        assert_eq!(b[0].id, "B1");
        assert_eq!(b[0].estimated_ned_m, [1.0, 2.0, 3.0]);
        assert_eq!(b[0].sigma_ned_m, [2.0, 3.0, 0.0]);
        assert_eq!(b[0].ranges, 5);
        // Without its marginal, σ is unknown.
        let b = beacons_of(&g, &lbl, &[], 1, &[]);
        assert!(b[0].sigma_ned_m.iter().all(|s| s.is_nan()));
    }
}
