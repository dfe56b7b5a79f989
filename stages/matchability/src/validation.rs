//! The validation experiment: do the predicted σ match what registration achieves?
//!
//! For each pair: a synthetic terrain ([`crate::synthetic`]) of one type; two independent
//! submap-like surveys of the window (jittered `submap_spacing_m` lattice, Gaussian height
//! noise), the second in a frame shifted by a random truth offset; `seachange-slam`'s
//! `register` from the truth plus a random initial error of up to `max_initial_error_m` per
//! axis; and the map's view of the window: a third, denser survey gridded at `map_cell_m` (as
//! a bathymetry grid) scored by [`evaluate_window`]. The residual σ of the prediction is the
//! median residual RMS of the accepted registrations, as the stage takes it from links.csv.
//! Per terrain type the table gives the predicted σ and, along each observed predicted axis
//! `u` of σ `σ_u`, the ratio `1/RMS(e·u/σ_u)` of predicted to empirical spread over the
//! accepted registrations (1 = calibrated, > 1 = the prediction is pessimistic).

use crate::metrics::{Model, WindowMetrics, evaluate_window};
use crate::params::MatchabilityParams;
use crate::synthetic::{TERRAIN_KINDS, Terrain, TerrainKind};
use crate::window::{DepthRaster, WindowLattice, WindowSums, window_from_raster};
use nalgebra::Matrix2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use seachange_core::grid::GridSpec;
use seachange_core::robust::median;
use seachange_slam::heightfield::HeightField;
use seachange_slam::pose4::Pose4;
use seachange_slam::registration::{
    LinkReason, Prior, RegistrationParams, Surface, horizontal_information, register,
};

/// How the pairs are simulated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExperimentConfig {
    /// Pairs per terrain type.
    pub pairs_per_kind: usize,
    /// Seed of everything.
    pub seed: u64,
    /// Sounding spacing of a submap survey, m.
    pub submap_spacing_m: f64,
    /// Height noise of a sounding, m.
    pub sounding_sigma_m: f64,
    /// Sounding spacing of the map's survey, m.
    pub map_spacing_m: f64,
    /// Cell of the map's grid, m.
    pub map_cell_m: f64,
    /// Largest truth offset between the submap frames per axis, m.
    pub max_truth_offset_m: f64,
    /// Largest initial error of the registration per axis, m.
    pub max_initial_error_m: f64,
}

impl Default for ExperimentConfig {
    fn default() -> Self {
        ExperimentConfig {
            pairs_per_kind: 60,
            seed: 1,
            submap_spacing_m: 0.05,
            sounding_sigma_m: 0.02,
            map_spacing_m: 0.025,
            map_cell_m: 0.05,
            max_truth_offset_m: 0.5,
            max_initial_error_m: 0.5,
        }
    }
}

/// One simulated pair before the prediction.
#[derive(Debug, Clone)]
pub struct PairRun {
    /// Terrain type.
    pub kind: TerrainKind,
    /// The map's window (cell sums) to score.
    pub window: WindowSums,
    /// Registration decision.
    pub reason: LinkReason,
    /// Registration error `[north, east]`, m.
    pub error_m: [f64; 2],
    /// Registration residual RMS, m.
    pub residual_rms_m: f64,
    /// The registration's own horizontal covariance (pseudo-inverse), m².
    pub covariance_m2: Matrix2<f64>,
    /// Horizontal directions the registration observed.
    pub observed_directions: usize,
}

fn uniform(rng: &mut ChaCha8Rng, half: f64) -> f64 {
    (2.0 * rng.r#gen::<f64>() - 1.0) * half
}

/// The map's grid of a dense survey: cell means on `[−half, half]²`.
fn map_window(
    t: &Terrain,
    cfg: &ExperimentConfig,
    half_m: f64,
    cell_m: f64,
    seed: u64,
) -> WindowSums {
    let pts = t.survey(
        half_m,
        cfg.map_spacing_m,
        cfg.sounding_sigma_m,
        [0.0, 0.0],
        seed,
    );
    let spec = GridSpec::covering(
        -half_m,
        -half_m,
        half_m - 1e-9,
        half_m - 1e-9,
        cfg.map_cell_m,
    );
    let (mut sum, mut n) = (vec![0.0f64; spec.len()], vec![0u32; spec.len()]);
    for p in &pts {
        if let Some(i) = spec.index(f64::from(p[0]), f64::from(p[1])) {
            sum[i] += f64::from(p[2]);
            n[i] += 1;
        }
    }
    let depth: Vec<f32> = sum
        .iter()
        .zip(&n)
        .map(|(s, &k)| {
            if k > 0 {
                (s / f64::from(k)) as f32
            } else {
                f32::NAN
            }
        })
        .collect();
    let raster = DepthRaster {
        spec,
        depth_m: &depth,
    };
    window_from_raster(&raster, &WindowLattice::new(0.0, 0.0, 2.0 * half_m, cell_m))
}

fn surface(pts: &[[f32; 3]], p: &MatchabilityParams) -> Option<Surface> {
    HeightField::from_points(pts.iter(), p.cell_m).map(|h| Surface::from_finest(h, p.levels))
}

/// Simulate and register pair `index` of `kind`.
pub fn run_pair(
    kind: TerrainKind,
    index: usize,
    cfg: &ExperimentConfig,
    p: &MatchabilityParams,
    reg: &RegistrationParams,
) -> Option<PairRun> {
    let seed = cfg.seed.wrapping_mul(1_000_003) ^ ((kind as u64) << 40) ^ index as u64;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let terrain = Terrain::new(kind, rng.r#gen());
    let half = 0.5 * p.window_m;
    let truth = [
        uniform(&mut rng, cfg.max_truth_offset_m),
        uniform(&mut rng, cfg.max_truth_offset_m),
    ];
    let a = terrain.survey(
        half,
        cfg.submap_spacing_m,
        cfg.sounding_sigma_m,
        [0.0, 0.0],
        rng.r#gen(),
    );
    let b = terrain.survey(
        half,
        cfg.submap_spacing_m,
        cfg.sounding_sigma_m,
        truth,
        rng.r#gen(),
    );
    let start = Pose4::translation(
        truth[0] + uniform(&mut rng, cfg.max_initial_error_m),
        truth[1] + uniform(&mut rng, cfg.max_initial_error_m),
        0.0,
    );
    let window = map_window(
        &terrain,
        cfg,
        half,
        p.cell_m.max(cfg.map_cell_m),
        rng.r#gen(),
    );
    let r = register(
        &surface(&a, p)?,
        &surface(&b, p)?,
        &Prior {
            a_from_b: start,
            gate: None,
        },
        reg,
    );
    Some(PairRun {
        kind,
        window,
        reason: r.reason,
        error_m: [r.a_from_b.x_m - truth[0], r.a_from_b.y_m - truth[1]],
        residual_rms_m: r.residual_rms_m,
        covariance_m2: r.covariance.fixed_view::<2, 2>(0, 0).into_owned(),
        observed_directions: {
            let floor = 1.0 / (reg.max_sigma_m * reg.max_sigma_m);
            let h = horizontal_information(&r.information);
            let pr = crate::principal::principal(&h);
            [pr.weak, pr.strong].iter().filter(|&&l| l > floor).count()
        },
    })
}

/// A pair with its prediction.
#[derive(Debug, Clone)]
pub struct PairOutcome {
    /// The simulated pair.
    pub run: PairRun,
    /// The predicted metrics of its window (`None` below coverage).
    pub predicted: Option<WindowMetrics>,
}

/// Every pair of the experiment and the residual σ the predictions used.
#[derive(Debug, Clone)]
pub struct Experiment {
    /// Residual σ of the prediction (median residual RMS of accepted links), m.
    pub residual_sigma_m: f64,
    /// The pairs, kind by kind.
    pub pairs: Vec<PairOutcome>,
}

/// Run the experiment: every pair registered (in parallel, deterministic), then predicted.
pub fn run_experiment(cfg: &ExperimentConfig, p: &MatchabilityParams) -> Experiment {
    // The registration's own covariance without its floor for unmodelled errors (the
    // estimate does not depend on it), to compare like with like.
    let reg = RegistrationParams {
        min_sigma_m: 1e-6,
        ..p.registration()
    };
    let jobs: Vec<(TerrainKind, usize)> = TERRAIN_KINDS
        .iter()
        .flat_map(|&k| (0..cfg.pairs_per_kind).map(move |i| (k, i)))
        .collect();
    let runs: Vec<PairRun> = jobs
        .par_iter()
        .filter_map(|&(k, i)| run_pair(k, i, cfg, p, &reg))
        .collect();
    let accepted: Vec<f64> = runs
        .iter()
        .filter(|r| r.reason == LinkReason::Accepted && r.residual_rms_m.is_finite())
        .map(|r| r.residual_rms_m)
        .collect();
    let residual_sigma_m = if accepted.is_empty() {
        p.residual_sigma_m
    } else {
        median(accepted)
    };
    let model = Model::new(p, residual_sigma_m);
    let pairs = runs
        .into_par_iter()
        .map(|run| PairOutcome {
            predicted: evaluate_window(run.window.clone(), &model),
            run,
        })
        .collect();
    Experiment {
        residual_sigma_m,
        pairs,
    }
}
