//! Conditional dead-reckoning factors between SLAM times.

use crate::engine::{CondAcc, Engine, symmetrize};
use crate::filter::{
    Event, Obs, Prepared, UsblInput, apply, build_events, forward, georef_offset, initial_engine,
    prepare, shift_horizontal, sort_events,
};
use crate::model::{Mat12, Vec12};
use crate::{Mode, NavError, NavParams, NavStats};
use seachange_core::frames::wrap_pi;
use seachange_core::geodesy::LocalFrame;
use seachange_core::state::{ANGLES, DIM};
use seachange_survey::Bundle;

/// A Gaussian prior `x ~ N(mean, covariance)`.
#[derive(Debug, Clone, PartialEq)]
pub struct GaussianPrior {
    /// Time, s.
    pub time_s: f64,
    /// Mean.
    pub mean: Vec12,
    /// Covariance.
    pub covariance: Mat12,
}

/// `x_{k+1} = Φ x_k + u + w`, `w ~ N(0, Σ)`, from the dead-reckoning measurements in
/// `(from_time_s, to_time_s]`, plus the information those measurements carry about `x_k`
/// (`½ x_kᵀ Λ x_k − ηᵀ x_k`), which makes the chain of factors exactly equivalent to the
/// filter (see the crate docs).
///
/// Angles: `u` and `lin_to` are on the heading branch continuous from `lin_from`; use
/// [`ConditionalFactor::residual`], which works in wrapped deltas from the linearisation
/// points and is therefore valid across ±π.
#[derive(Debug, Clone, PartialEq)]
pub struct ConditionalFactor {
    /// Interval start (the SLAM time of `x_k`), s.
    pub from_time_s: f64,
    /// Interval end (the SLAM time of `x_{k+1}`), s.
    pub to_time_s: f64,
    /// Φ.
    pub phi: Mat12,
    /// u.
    pub u: Vec12,
    /// Σ (symmetric positive definite).
    pub sigma: Mat12,
    /// Λ: information about `x_k` from the interval's measurements (positive semidefinite).
    pub info_from: Mat12,
    /// η: information vector about `x_k` (absolute coordinates on `lin_from`'s branch).
    pub info_vec_from: Vec12,
    /// The linearisation (nominal filter) state at `from_time_s`.
    pub lin_from: Vec12,
    /// The nominal state at `to_time_s` (heading continuous from `lin_from`).
    pub lin_to: Vec12,
}

fn delta(x: &[f64; DIM], lin: &Vec12) -> Vec12 {
    let mut d = Vec12::from_fn(|i, _| x[i] - lin[i]);
    for &i in &ANGLES {
        d[i] = wrap_pi(d[i]);
    }
    d
}

impl ConditionalFactor {
    /// Residual `x_{k+1} − Φ x_k − u` evaluated in wrapped deltas from the linearisation
    /// points: `δ_{k+1} − Φ δ_k − (Φ x̄_k + u − x̄_{k+1})`. Its cost is `½ rᵀ Σ⁻¹ r`.
    pub fn residual(&self, x_from: &[f64; DIM], x_to: &[f64; DIM]) -> Vec12 {
        let d0 = delta(x_from, &self.lin_from);
        let d1 = delta(x_to, &self.lin_to);
        let ubar = self.phi * self.lin_from + self.u - self.lin_to;
        d1 - self.phi * d0 - ubar
    }

    /// The information factor on `x_k` in deltas from `lin_from`: cost
    /// `½ δᵀ Λ δ − (η − Λ x̄_k)ᵀ δ` (+ const). Returns `(Λ, η − Λ x̄_k)`.
    pub fn info_in_delta(&self) -> (Mat12, Vec12) {
        (
            self.info_from,
            self.info_vec_from - self.info_from * self.lin_from,
        )
    }
}

/// The factor chain: a prior on the first SLAM state and one factor per interval.
#[derive(Debug, Clone)]
pub struct ConditionalChain {
    /// Prior at the first SLAM time (the DR filter's estimate there, georeferenced by the
    /// median of the USBL fixes).
    pub initial_prior: GaussianPrior,
    /// The same prior without the georeferencing information: same mean, but the horizontal
    /// block keeps the uninformative `initial_position_sigma_m`. A graph that adds the USBL
    /// fixes as factors must use this one, or every fix counts twice.
    pub initial_prior_unreferenced: GaussianPrior,
    /// Factors between consecutive SLAM times.
    pub factors: Vec<ConditionalFactor>,
    /// The DR filter's estimates at the SLAM times (the nominal).
    pub filter_at_slam: Vec<GaussianPrior>,
    /// Counts.
    pub stats: NavStats,
}

/// Run the filter over sorted `events` (which contain `Obs::Slam(k)` marks) and cut the
/// conditional factors at the marks. Generic over the event source so tests can drive it
/// with any model.
#[allow(clippy::type_complexity)]
pub fn chain_from_events(
    eng: &mut Engine,
    events: &[Event],
    t_last: f64,
    update: impl FnMut(&mut Engine, Option<&mut CondAcc>, &Obs),
) -> (
    Option<GaussianPrior>,
    Vec<ConditionalFactor>,
    Vec<GaussianPrior>,
    Vec<[f64; 2]>,
) {
    let n_fix = events
        .iter()
        .filter(|e| matches!(e.obs, Obs::Fix(_)))
        .count();
    let mut rel = vec![[0.0; 2]; n_fix];
    let mut prior: Option<GaussianPrior> = None;
    let mut factors = Vec::new();
    let mut at_slam = Vec::new();
    // One accumulator, reset at each SLAM mark.
    let mut local = CondAcc::new(&eng.x);
    let mut started = false;
    forward(
        eng,
        events,
        false,
        Some(&mut local),
        update,
        |e, o, _, cond| {
            if let Obs::Fix(k) = o
                && let Some(r) = rel.get_mut(*k as usize)
            {
                *r = [e.x[0], e.x[1]];
            }
            if let (Obs::Slam(_), true) = (o, e.t <= t_last) {
                let g = GaussianPrior {
                    time_s: e.t,
                    mean: e.x,
                    covariance: e.p,
                };
                if let Some(c) = cond.as_deref_mut() {
                    if started {
                        let mut sigma = c.sigma;
                        symmetrize(&mut sigma);
                        let mut lam = c.lam;
                        symmetrize(&mut lam);
                        factors.push(ConditionalFactor {
                            from_time_s: at_slam
                                .last()
                                .map(|p: &GaussianPrior| p.time_s)
                                .unwrap_or(e.t),
                            to_time_s: e.t,
                            phi: c.phi,
                            u: c.u,
                            sigma,
                            info_from: lam,
                            info_vec_from: c.eta,
                            lin_from: c.lin_from,
                            lin_to: c.unwrap(&e.x),
                        });
                    } else {
                        prior = Some(g.clone());
                        started = true;
                    }
                    *c = CondAcc::new(&e.x);
                }
                at_slam.push(g);
            }
        },
    );
    (prior, factors, at_slam, rel)
}

/// The prior at the first SLAM time and the conditional factors between consecutive SLAM
/// times, from the dead-reckoning measurements (attitude, DVL, depth). The nominal is the DR
/// filter itself: each measurement is linearised at the filter's predicted state, so the
/// chain reproduces the DR filter exactly (and its RTS smoother when solved jointly).
pub fn conditional_chain(
    bundle: &Bundle,
    frame: &LocalFrame,
    params: &NavParams,
    slam_times_s: &[f64],
) -> Result<ConditionalChain, NavError> {
    let session = bundle.meta.name.clone();
    check_slam_times(&session, slam_times_s)?;
    let prep = prepare(bundle, frame, params, false, [0.0; 2])?;
    if slam_times_s[0] < prep.t0 {
        return Err(NavError::SlamTimes {
            session,
            message: format!(
                "the first SLAM time {} is before the start of the navigation data {}",
                slam_times_s[0], prep.t0
            ),
        });
    }
    let mut stats = NavStats {
        init_usbl_fixes: prep.init_fixes,
        ..NavStats::default()
    };
    let ev = chain_events(bundle, frame, params, &prep, slam_times_s, &mut stats);
    let t_last = slam_times_s[slam_times_s.len() - 1];
    let mut eng = initial_engine(
        bundle,
        &prep.depth,
        params,
        prep.t0,
        prep.ne0,
        prep.sigma_ne0,
    );
    let setup = &prep.setup;
    let upd = |e: &mut Engine, c: Option<&mut CondAcc>, o: &Obs| apply(e, c, o, setup, &mut stats);
    let (prior, mut factors, mut filter_at_slam, rel) =
        chain_from_events(&mut eng, &ev, t_last, upd);
    let mut prior = prior;
    let mut unreferenced = prior.clone();
    if !prep.fixes.is_empty() {
        // Georeference: exact shift of the DR run from (0, 0) (see `shift_horizontal`).
        let (c, s0) = georef_offset(&prep.fixes, &rel, bundle.meta.noise.usbl_m);
        // The georeferenced start carries the session's constant USBL bias as well.
        let s0 = s0.hypot(bundle.usbl_bias_sigma_m().unwrap_or(0.0));
        let shift = Georef {
            offset: c,
            s_run: prep.sigma_ne0,
            s0,
        };
        if let Some(p) = prior.as_mut() {
            shift.prior(p);
        }
        if let Some(p) = unreferenced.as_mut() {
            shift.mean_only(p);
        }
        for g in filter_at_slam.iter_mut() {
            shift.prior(g);
        }
        for f in factors.iter_mut() {
            shift.factor(f);
        }
    }
    let initial_prior = prior.ok_or_else(|| NavError::SlamTimes {
        session: bundle.meta.name.clone(),
        message: "no SLAM time falls inside the navigation data".into(),
    })?;
    let initial_prior_unreferenced = unreferenced.unwrap_or_else(|| initial_prior.clone());
    Ok(ConditionalChain {
        initial_prior,
        initial_prior_unreferenced,
        factors,
        filter_at_slam,
        stats,
    })
}

/// SLAM times must be non-empty, finite and strictly increasing.
fn check_slam_times(session: &str, slam_times_s: &[f64]) -> Result<(), NavError> {
    if slam_times_s.is_empty() {
        return Err(NavError::SlamTimes {
            session: session.into(),
            message: "no SLAM times given (need at least one)".into(),
        });
    }
    if let Some(i) = slam_times_s
        .windows(2)
        .position(|w| w[1].partial_cmp(&w[0]) != Some(std::cmp::Ordering::Greater))
        .or_else(|| slam_times_s.iter().position(|t| !t.is_finite()))
    {
        return Err(NavError::SlamTimes {
            session: session.into(),
            message: format!(
                "times must be finite and strictly increasing (problem at index {i}: {:?})",
                &slam_times_s[i..(i + 2).min(slam_times_s.len())]
            ),
        });
    }
    Ok(())
}

/// The sorted DR event stream with a mark per SLAM time and per georeferencing fix;
/// measurements after the last SLAM time (and the last fix) are dropped: they belong to no
/// factor.
fn chain_events(
    bundle: &Bundle,
    frame: &LocalFrame,
    params: &NavParams,
    prep: &Prepared,
    slam_times_s: &[f64],
    stats: &mut NavStats,
) -> Vec<Event> {
    let mut ev = build_events(
        bundle,
        frame,
        &prep.depth,
        params,
        Mode::Dr,
        UsblInput::default(),
        stats,
    );
    for (k, t) in slam_times_s.iter().enumerate() {
        ev.push(Event {
            t: *t,
            obs: Obs::Slam(k as u32),
        });
    }
    let t_last = slam_times_s.last().copied().unwrap_or(f64::NEG_INFINITY);
    let t_fix_end = prep.fixes.last().map_or(t_last, |f| f.0);
    ev.retain(|e| e.t <= t_last.max(t_fix_end));
    for (k, f) in prep.fixes.iter().enumerate() {
        ev.push(Event {
            t: f.0,
            obs: Obs::Fix(k as u32),
        });
    }
    sort_events(&mut ev);
    ev
}

/// The exact georeferencing shift of a DR run from `(0, 0)` ([`shift_horizontal`]) applied to
/// the chain's parts.
#[derive(Debug, Clone, Copy)]
struct Georef {
    offset: [f64; 2],
    s_run: f64,
    s0: f64,
}

impl Georef {
    /// Shift a filter estimate: mean and horizontal variance.
    fn prior(&self, p: &mut GaussianPrior) {
        shift_horizontal(
            &mut p.mean,
            Some(&mut p.covariance),
            self.offset,
            self.s_run,
            self.s0,
        );
    }

    /// Shift the mean only (the horizontal variance stays uninformative).
    fn mean_only(&self, p: &mut GaussianPrior) {
        shift_horizontal(&mut p.mean, None, self.offset, self.s_run, self.s0);
    }

    /// Φ has unit north/east columns and Λ, η have no north/east part, so u, Σ, Λ, η are
    /// unchanged; only the linearisation points move.
    fn factor(&self, f: &mut ConditionalFactor) {
        shift_horizontal(&mut f.lin_from, None, self.offset, self.s_run, self.s0);
        shift_horizontal(&mut f.lin_to, None, self.offset, self.s_run, self.s0);
    }
}

/// The conditional factors between consecutive SLAM times (see [`conditional_chain`] for
/// the prior at the first one).
pub fn conditional_factors(
    bundle: &Bundle,
    frame: &LocalFrame,
    params: &NavParams,
    slam_times_s: &[f64],
) -> Result<Vec<ConditionalFactor>, NavError> {
    Ok(conditional_chain(bundle, frame, params, slam_times_s)?.factors)
}

/// The prior at the first SLAM time.
pub fn initial_prior(
    bundle: &Bundle,
    frame: &LocalFrame,
    params: &NavParams,
    slam_times_s: &[f64],
) -> Result<GaussianPrior, NavError> {
    Ok(conditional_chain(bundle, frame, params, slam_times_s)?.initial_prior)
}

#[cfg(test)]
mod tests {
    use super::*;
    use seachange_core::state::{D, E, N};

    #[test]
    fn slam_times_must_be_finite_and_increasing() {
        assert!(check_slam_times("s", &[1.0, 2.0, 3.0]).is_ok());
        assert!(check_slam_times("s", &[5.0]).is_ok());
        for bad in [
            &[][..],
            &[1.0, 1.0],
            &[2.0, 1.0],
            &[1.0, f64::NAN],
            &[f64::NAN],
        ] {
            assert!(check_slam_times("s", bad).is_err(), "{bad:?}");
        }
        let e = check_slam_times("s", &[0.0, 1.0, 0.5])
            .unwrap_err()
            .to_string();
        assert!(e.contains("index 1"), "{e}");
    }

    #[test]
    fn georef_moves_priors_and_linearisation_points_only() {
        let g = Georef {
            offset: [3.0, -4.0],
            s_run: 10.0,
            s0: 2.0,
        };
        let mut p = GaussianPrior {
            time_s: 1.0,
            mean: Vec12::zeros(),
            covariance: Mat12::identity() * 100.0,
        };
        let mut q = p.clone();
        g.prior(&mut p);
        assert_eq!((p.mean[N], p.mean[E], p.mean[D]), (3.0, -4.0, 0.0));
        assert_eq!((p.covariance[(N, N)], p.covariance[(D, D)]), (4.0, 100.0));
        g.mean_only(&mut q);
        assert_eq!((q.mean[N], q.covariance[(N, N)]), (3.0, 100.0));
        let mut f = ConditionalFactor {
            from_time_s: 0.0,
            to_time_s: 1.0,
            phi: Mat12::identity(),
            u: Vec12::from_element(0.5),
            sigma: Mat12::identity(),
            info_from: Mat12::zeros(),
            info_vec_from: Vec12::zeros(),
            lin_from: Vec12::zeros(),
            lin_to: Vec12::from_element(1.0),
        };
        let before = f.clone();
        g.factor(&mut f);
        assert_eq!((f.lin_from[N], f.lin_to[E]), (3.0, -3.0));
        assert_eq!((f.u, f.sigma, f.phi), (before.u, before.sigma, before.phi));
        // Φ's unit north/east columns keep the residual of shifted states unchanged
        let (a, b) = ([0.2; DIM], [1.7; DIM]);
        let mut a2 = a;
        let mut b2 = b;
        a2[N] += 3.0;
        a2[E] -= 4.0;
        b2[N] += 3.0;
        b2[E] -= 4.0;
        assert!((f.residual(&a2, &b2) - before.residual(&a, &b)).norm() < 1e-12);
    }
}
