//! Registration of two sessions' maps with an iterative change mask.
//!
//! Round 1 finds the offset globally ([`global_offset`] over `±search_radius_m` at pyramid
//! level `search_level`: the sessions' USBL georeferencing may leave them metres apart) and refines
//! it with the slam crate's terrain registration ([`register`]: a local search, then
//! coarse-to-fine robust Gauss–Newton on `[x, y, z, yaw]`, information and validation). Then
//! the height residual `r = z_b + t_z − h_a(Rz(ψ) p_b + t)` of every finest cell of `b` is
//! computed and averaged over a `change_window_m` box (change is spatially coherent, sonar
//! noise and single-cell artifacts on steep edges are not); cells whose averaged residual
//! exceeds `max(k·σ̂, min_change_m)` (σ̂ = 1.4826·MAD of the averaged residuals of the
//! unmasked cells) are changed ground — excavated or deposited between the sessions. The same
//! test over a second, `small_change_window_m` box (its own σ̂, and the floor raised by
//! √(n_main/n_small) for its fewer cells) catches small objects moved or removed (stones,
//! artefacts) that the main box averages below its threshold. The changed
//! cells, dilated by `mask_dilation_m`, join the mask. Round n + 1 registers again without the masked
//! cells, from round n's estimate with a small search window. The mask only grows, so the loop
//! ends when it is stable or after `max_rounds`.

use crate::global_search::global_offset;
use crate::params::MergeParams;
use crate::session_map::SessionMap;
use seachange_slam::heightfield::HeightField;
use seachange_slam::pose4::Pose4;
use seachange_slam::registration::Surface;
use seachange_slam::registration::{LinkReason, Prior, Registration, RegistrationParams, register};

/// The outcome of one session pair.
#[derive(Debug, Clone)]
pub struct PairLink {
    /// Index of session `a` (the map registered against).
    pub a: usize,
    /// Index of session `b`.
    pub b: usize,
    /// Rounds run.
    pub rounds: usize,
    /// True when the last round left the mask unchanged.
    pub mask_stable: bool,
    /// The last round's registration (its `reason` decides whether the link is used).
    pub registration: Registration,
    /// Mask of changed ground on `b`'s finest lattice (the user's exclusion included).
    pub mask: Vec<bool>,
    /// The part of `mask` the user's exclusion zones put there before the first round.
    pub user_mask: Vec<bool>,
    /// Finest cells of `b` compared with `a` in the last round (overlap, unmasked).
    pub compared_cells: usize,
    /// Robust σ of the height residual over the unmasked overlap, m.
    pub residual_sigma_m: f64,
}

impl PairLink {
    /// Masked cells.
    pub fn masked_cells(&self) -> usize {
        self.mask.iter().filter(|&&m| m).count()
    }

    /// Cells masked by the user's exclusion zones.
    pub fn user_masked_cells(&self) -> usize {
        self.user_mask.iter().filter(|&&m| m).count()
    }
}

/// Registration parameters for whole-session maps (the slam defaults, with the merge's
/// search radius, yaw choice, overlap and σ floor).
pub fn registration_params(p: &MergeParams, search_radius_m: f64) -> RegistrationParams {
    RegistrationParams {
        search_radius_m,
        estimate_yaw: p.estimate_yaw,
        min_sigma_m: p.min_sigma_m,
        min_overlap_cells: p.min_overlap_cells,
        min_overlap_fraction: 0.0,
        ..RegistrationParams::default()
    }
}

/// Height residual of every finest cell of `b` under `a_from_b` (`NaN` where `b` is empty or
/// `a` cannot be sampled).
pub fn cell_residuals(a: &HeightField, b: &HeightField, a_from_b: &Pose4) -> Vec<f64> {
    (0..b.count.len())
        .map(|i| {
            if b.count[i] == 0 {
                return f64::NAN;
            }
            let q = a_from_b.apply(&[b.mx_m[i], b.my_m[i], b.zmean_m[i]]);
            a.sample(q[0], q[1]).map_or(f64::NAN, |s| q[2] - s.z_m)
        })
        .collect()
}

fn robust_sigma(values: impl Iterator<Item = f64>) -> f64 {
    let mut a: Vec<f64> = values.filter(|v| v.is_finite()).map(f64::abs).collect();
    if a.is_empty() {
        return f64::NAN;
    }
    let mid = a.len() / 2;
    let (_, m, _) = a.select_nth_unstable_by(mid, f64::total_cmp);
    1.4826 * *m
}

/// Box mean of `v` (NaN = no value) over `(2·half + 1)²` cells; NaN where fewer than half of
/// the box's cells have a value or the centre has none.
pub fn box_mean(v: &[f64], rows: usize, cols: usize, half: usize) -> Vec<f64> {
    // Summed-area tables of values and counts.
    let (w, h) = (cols + 1, rows + 1);
    let mut s = vec![0.0; w * h];
    let mut n = vec![0u32; w * h];
    for r in 0..rows {
        for c in 0..cols {
            let x = v[r * cols + c];
            let (dx, dn) = if x.is_finite() { (x, 1) } else { (0.0, 0) };
            let k = (r + 1) * w + c + 1;
            s[k] = dx + s[k - 1] + s[k - w] - s[k - w - 1];
            n[k] = dn + n[k - 1] + n[k - w] - n[k - w - 1];
        }
    }
    let box_cells = ((2 * half + 1) * (2 * half + 1)) as u32;
    let mut out = vec![f64::NAN; rows * cols];
    for r in 0..rows {
        for c in 0..cols {
            if !v[r * cols + c].is_finite() {
                continue;
            }
            let (r0, r1) = (r.saturating_sub(half), (r + half + 1).min(rows));
            let (c0, c1) = (c.saturating_sub(half), (c + half + 1).min(cols));
            let at = |rr: usize, cc: usize| rr * w + cc;
            let cnt = n[at(r1, c1)] + n[at(r0, c0)] - n[at(r0, c1)] - n[at(r1, c0)];
            if 2 * cnt >= box_cells {
                let sum = s[at(r1, c1)] + s[at(r0, c0)] - s[at(r0, c1)] - s[at(r1, c0)];
                out[r * cols + c] = sum / f64::from(cnt);
            }
        }
    }
    out
}

/// Cells within `radius` cells (a disc) of a flagged cell.
pub fn dilate(flag: &[bool], rows: usize, cols: usize, radius: usize) -> Vec<bool> {
    let mut out = flag.to_vec();
    if radius == 0 {
        return out;
    }
    let r = radius as i64;
    for row in 0..rows {
        for col in 0..cols {
            if !flag[row * cols + col] {
                continue;
            }
            for dr in -r..=r {
                for dc in -r..=r {
                    if dr * dr + dc * dc > r * r {
                        continue;
                    }
                    let (rr, cc) = (row as i64 + dr, col as i64 + dc);
                    if rr >= 0 && cc >= 0 && (rr as usize) < rows && (cc as usize) < cols {
                        out[rr as usize * cols + cc as usize] = true;
                    }
                }
            }
        }
    }
    out
}

/// The first `levels` levels of a pyramid.
fn truncated(s: &Surface, levels: usize) -> Surface {
    Surface {
        levels: s.levels[..levels.min(s.levels.len())].to_vec(),
    }
}

/// One round's look at the residuals: the grown mask, and the residual statistics.
struct MaskUpdate {
    next: Vec<bool>,
    sigma_m: f64,
    compared: usize,
}

/// Residuals of `b`'s finest cells under `a_from_b`, box-averaged over `change_window_m`
/// (and, when set, over `small_change_window_m`); cells beyond a box's change threshold,
/// dilated, are added to `mask`. The reported σ is the main box's.
fn grow_mask(
    a: &HeightField,
    b: &HeightField,
    a_from_b: &Pose4,
    mask: &[bool],
    p: &MergeParams,
) -> MaskUpdate {
    let dilation_cells = (p.mask_dilation_m / b.cell_m).round() as usize;
    let raw = cell_residuals(a, b, a_from_b);
    let main = changed_at(&raw, b, mask, p.change_window_m, p);
    let mut flagged = main.flagged;
    if p.small_change_window_m > 0.0 {
        let small = changed_at(&raw, b, mask, p.small_change_window_m, p);
        for (f, s) in flagged.iter_mut().zip(small.flagged) {
            *f |= s;
        }
    }
    let grown = dilate(&flagged, b.rows, b.cols, dilation_cells);
    let next = grown.iter().zip(mask).map(|(g, m)| *g || *m).collect();
    MaskUpdate {
        next,
        sigma_m: main.sigma_m,
        compared: main.compared,
    }
}

/// One box's change test on the residuals `raw` of `b`'s cells.
struct BoxTest {
    flagged: Vec<bool>,
    /// Robust σ of the box means over the unmasked cells, m.
    sigma_m: f64,
    /// Unmasked cells with a residual.
    compared: usize,
}

/// Cells whose residual averaged over a box `window_m` wide (n cells) exceeds
/// `max(change_threshold_sigma · σ̂, min_change_m · √(n_main / n))`, σ̂ the robust σ of the box
/// means of the cells outside `mask` and n_main the cells of the `change_window_m` box.
fn changed_at(
    raw: &[f64],
    b: &HeightField,
    mask: &[bool],
    window_m: f64,
    p: &MergeParams,
) -> BoxTest {
    let half = |w: f64| (0.5 * w / b.cell_m).floor() as usize;
    let window_half = half(window_m);
    let res = box_mean(raw, b.rows, b.cols, window_half);
    let unmasked = || res.iter().zip(mask).filter(|(_, m)| !**m).map(|(r, _)| *r);
    let sigma_m = robust_sigma(unmasked());
    let compared = unmasked().filter(|r| r.is_finite()).count();
    // The floor is for the main box; a box of fewer cells averages less of the cells' own
    // artefacts (steep edges, single bad cells), so its floor is higher by √(n_main / n).
    let cells = |h: usize| ((2 * h + 1) * (2 * h + 1)) as f64;
    let floor = p.min_change_m * (cells(half(p.change_window_m)) / cells(window_half)).sqrt();
    let thr = (p.change_threshold_sigma * sigma_m).max(floor);
    BoxTest {
        flagged: res.iter().map(|r| r.abs() > thr).collect(),
        sigma_m,
        compared,
    }
}

/// Register `maps[b]` to `maps[a]` with the change-mask loop.
pub fn register_pair(maps: &[SessionMap], a: usize, b: usize, p: &MergeParams) -> PairLink {
    let cells = maps[b].finest().count.len();
    register_pair_masked(maps, a, b, p, vec![false; cells])
}

/// [`register_pair`] with `user_mask` (on `b`'s finest lattice) kept out from the start.
pub fn register_pair_masked(
    maps: &[SessionMap],
    a: usize,
    b: usize,
    p: &MergeParams,
    user_mask: Vec<bool>,
) -> PairLink {
    let (ma, mb) = (&maps[a], &maps[b]);
    // Refinement starts at the global search's level: the levels above it are too coarse to
    // hold a small site's shape and only let Gauss–Newton drift from the found offset.
    let refine_levels = (p.search_level + 1).min(ma.surface.levels.len());
    let surface_a = truncated(&ma.surface, refine_levels);
    let user_mask = fitted_mask(user_mask, mb.finest().count.len());
    let surface_b = initial_surface_b(mb, &user_mask, refine_levels);
    let search_level = surface_a.levels.len().min(surface_b.levels.len()) - 1;
    let start = global_start(
        &surface_a.levels[search_level],
        &surface_b.levels[search_level],
        p.search_radius_m,
    );
    let pair = PairSurfaces {
        a: ma,
        b: mb,
        surface_a,
        refine_levels,
        search_level,
    };
    let out = mask_loop(&pair, surface_b, start, user_mask.clone(), p);
    PairLink {
        a,
        b,
        rounds: out.rounds,
        mask_stable: out.stable,
        registration: out.registration,
        mask: out.mask,
        user_mask,
        compared_cells: out.compared_cells,
        residual_sigma_m: out.residual_sigma_m,
    }
}

/// `user_mask` when it has one flag per finest cell of `b` (`cells`), else nothing masked.
fn fitted_mask(user_mask: Vec<bool>, cells: usize) -> Vec<bool> {
    if user_mask.len() == cells {
        user_mask
    } else {
        vec![false; cells]
    }
}

/// `b`'s pyramid (first `levels` levels) for the first round: without the cells of
/// `user_mask` when it masks any (and something is left), else the whole map's.
fn initial_surface_b(mb: &SessionMap, user_mask: &[bool], levels: usize) -> Surface {
    let masked_b = user_mask
        .iter()
        .any(|&m| m)
        .then(|| mb.masked_surface(user_mask, levels))
        .flatten();
    masked_b.unwrap_or_else(|| truncated(&mb.surface, levels))
}

/// Where a round's registration starts from.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Start {
    /// The prior `a_from_b`.
    prior: Pose4,
    /// Radius of `register`'s local lattice search, m (0: off).
    radius_m: f64,
    /// The global search's distinctiveness (1 when not judged).
    distinctiveness: f64,
    /// The global search's second minimum (`None` when there is none or it was not run).
    rival: Option<Pose4>,
}

/// The first round's start: the global search's offset of `b` onto `a` (pyramid levels of the
/// search) over `±search_radius_m` with the local lattice search off (Gauss–Newton refines from
/// there; the local search would only re-sample the coarse lattice — its finest-level
/// ambiguity search still runs); without a global offset, identity with the local search over
/// the whole radius.
fn global_start(a: &HeightField, b: &HeightField, search_radius_m: f64) -> Start {
    match global_offset(a, b, search_radius_m, 20) {
        Some(g) => Start {
            prior: Pose4::translation(g.north_m, g.east_m, g.down_m),
            radius_m: 0.0,
            distinctiveness: distinctiveness_of(&g),
            rival: rival_of(&g),
        },
        None => Start {
            prior: Pose4::default(),
            radius_m: search_radius_m,
            distinctiveness: 1.0,
            rival: None,
        },
    }
}

/// One round's registration of `b` onto `a` from `start`. A registration judged ambiguous —
/// by the global search's coarse lattice (`min_distinctiveness`) or by the registration's own
/// tests — is decided between its candidates instead ([`decide_between`]): the global
/// search's second minimum and the registration's are refined, the best fit wins, and the
/// pair stays ambiguous unless the others fit clearly worse. The link's distinctiveness is the
/// smaller of the registration's own and the search's (the refined one when it was decided).
fn register_round(a: &Surface, b: &Surface, start: &Start, p: &MergeParams) -> Registration {
    let mut reg = register(
        a,
        b,
        &Prior {
            a_from_b: start.prior,
            gate: None,
        },
        &registration_params(p, start.radius_m),
    );
    let coarse_ambiguous = start.distinctiveness < p.min_distinctiveness;
    if reg.reason == LinkReason::Ambiguous || (reg.accepted() && coarse_ambiguous) {
        let rivals: Vec<Pose4> = [start.rival, reg.rival_a_from_b]
            .into_iter()
            .flatten()
            .collect();
        if let Some(won) = decide_between(a, b, reg.clone(), &rivals, p) {
            return won;
        }
        reg.reason = LinkReason::Ambiguous;
    }
    reg.distinctiveness = reg.distinctiveness.min(start.distinctiveness);
    reg
}

/// The candidates of an ambiguous registration judged on their refined fits: `b` is
/// registered again from each `rival` (Gauss–Newton only); a rival that refines onto another
/// candidate (within two cells of the search level) or fails to register is no second
/// solution (without any, the best is accepted with distinctiveness 1). Otherwise the
/// candidate with the least residual RMS wins when every other candidate's
/// `(r² − r_win²)/r²` — the search's `(s₂ − s₁)/s₂` at the finest level, after refinement — is
/// at least the registration's own `min_distinctiveness`; it is returned accepted with that
/// distinctiveness. `None`: still ambiguous (or the winner fails for another reason).
fn decide_between(
    a: &Surface,
    b: &Surface,
    best: Registration,
    rivals: &[Pose4],
    p: &MergeParams,
) -> Option<Registration> {
    if rivals.is_empty() {
        // Nothing to compare with: the ambiguity cannot be decided.
        return None;
    }
    let bound = RegistrationParams::default().min_distinctiveness;
    let cell = a
        .levels
        .get(p.search_level)
        .or(a.levels.last())
        .map_or(0.0, |l| l.cell_m);
    let fits = |r: &Registration| {
        r.residual_rms_m.is_finite()
            && r.residual_rms_m > 0.0
            && matches!(r.reason, LinkReason::Accepted | LinkReason::Ambiguous)
    };
    let mut cands: Vec<Registration> = vec![best];
    for rival in rivals {
        let r = register(
            a,
            b,
            &Prior {
                a_from_b: *rival,
                gate: None,
            },
            &registration_params(p, 0.0),
        );
        let apart = |c: &Registration| {
            (r.a_from_b.x_m - c.a_from_b.x_m).hypot(r.a_from_b.y_m - c.a_from_b.y_m) > 2.0 * cell
        };
        if fits(&r) && cands.iter().all(apart) {
            cands.push(r);
        }
    }
    if !fits(&cands[0]) {
        return None;
    }
    let win = (0..cands.len())
        .min_by(|&i, &j| cands[i].residual_rms_m.total_cmp(&cands[j].residual_rms_m))?;
    let r1 = cands[win].residual_rms_m;
    // Without another candidate (every rival refined onto the best or failed): 1.
    let d = cands
        .iter()
        .enumerate()
        .filter(|(k, _)| *k != win)
        .map(|(_, c)| (c.residual_rms_m.powi(2) - r1 * r1) / c.residual_rms_m.powi(2))
        .fold(1.0, f64::min);
    if d < bound {
        return None;
    }
    let mut won = cands.swap_remove(win);
    won.reason = LinkReason::Accepted;
    won.distinctiveness = d;
    Some(won)
}

/// What a pair's mask loop works on and does not change.
struct PairSurfaces<'a> {
    /// Session `a`'s map (registered against).
    a: &'a SessionMap,
    /// Session `b`'s map.
    b: &'a SessionMap,
    /// `a`'s pyramid down to the refinement level.
    surface_a: Surface,
    /// Pyramid levels registered.
    refine_levels: usize,
    /// The global search's level in both pyramids.
    search_level: usize,
}

/// The mask loop's outcome.
struct MaskLoop {
    registration: Registration,
    rounds: usize,
    stable: bool,
    mask: Vec<bool>,
    compared_cells: usize,
    residual_sigma_m: f64,
}

/// Register, grow the change mask from the residuals, register again without it, until the
/// mask is stable, `max_rounds` is reached, nothing is left of `b` or the registration fails
/// for a reason changed ground cannot explain.
fn mask_loop(
    pair: &PairSurfaces<'_>,
    mut surface_b: Surface,
    mut start: Start,
    mut mask: Vec<bool>,
    p: &MergeParams,
) -> MaskLoop {
    let (mut rounds, mut stable, mut compared, mut sigma) = (0, false, 0, f64::NAN);
    let registration = loop {
        rounds += 1;
        let reg = register_round(&pair.surface_a, &surface_b, &start, p);
        // Changed ground can make an otherwise good alignment look ambiguous or noisy (a pit
        // adds the same variance at every offset): mask it and try again before deciding.
        let change_may_explain =
            matches!(reg.reason, LinkReason::Ambiguous | LinkReason::HighResidual);
        if !(reg.accepted() || change_may_explain) {
            break reg;
        }
        let up = grow_mask(pair.a.finest(), pair.b.finest(), &reg.a_from_b, &mask, p);
        (sigma, compared) = (up.sigma_m, up.compared);
        start.prior = reg.a_from_b;
        if up.next == mask {
            stable = true;
            break reg;
        }
        mask = up.next;
        if rounds >= p.max_rounds {
            break reg;
        }
        // Later rounds refine from the estimate: the global search was done.
        start.radius_m = 0.0;
        match pair.b.masked_surface(&mask, pair.refine_levels) {
            Some(s) => surface_b = s,
            None => break reg,
        }
        // Changed ground adds disagreement at the right offset only, so it can make the
        // global search look ambiguous: judge its distinctiveness again without that ground,
        // and only if it still finds the current estimate.
        if start.distinctiveness < p.min_distinctiveness {
            (start.distinctiveness, start.rival) = masked_distinctiveness(
                &pair.surface_a,
                &surface_b,
                pair.search_level,
                &start.prior,
                p,
            );
        }
    };
    MaskLoop {
        registration,
        rounds,
        stable,
        mask,
        compared_cells: compared,
        residual_sigma_m: sigma,
    }
}

/// `(s₂ − s₁)/s₂` of a global search (1 without a second minimum).
fn distinctiveness_of(g: &crate::global_search::GlobalOffset) -> f64 {
    if g.second_score.is_finite() && g.second_score > 0.0 {
        (g.second_score - g.score) / g.second_score
    } else {
        1.0
    }
}

/// The second minimum of a global search as a registration start (`None` without one).
fn rival_of(g: &crate::global_search::GlobalOffset) -> Option<Pose4> {
    let [n, e] = g.second_ne_m;
    (n.is_finite() && e.is_finite()).then(|| Pose4::translation(n, e, g.down_m))
}

/// The global search's distinctiveness and second minimum on the masked maps, when its best
/// offset is within two search cells of `estimate`; 0 (ambiguous, no rival) when it lands
/// elsewhere or finds nothing.
fn masked_distinctiveness(
    a: &Surface,
    b: &Surface,
    lvl: usize,
    estimate: &Pose4,
    p: &MergeParams,
) -> (f64, Option<Pose4>) {
    let (Some(la), Some(lb)) = (a.levels.get(lvl), b.levels.get(lvl)) else {
        return (0.0, None);
    };
    let Some(g) = global_offset(la, lb, p.search_radius_m, 20) else {
        return (0.0, None);
    };
    let near = (g.north_m - estimate.x_m).hypot(g.east_m - estimate.y_m) <= 2.0 * la.cell_m;
    if near {
        (distinctiveness_of(&g), rival_of(&g))
    } else {
        (0.0, None)
    }
}

/// Session pairs whose finest extents, dilated by the search radius, overlap.
pub fn candidate_pairs(maps: &[SessionMap], search_radius_m: f64) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    for i in 0..maps.len() {
        for j in i + 1..maps.len() {
            let (a0, a1, a2, a3) = maps[i].finest().extent();
            let (b0, b1, b2, b3) = maps[j].finest().extent();
            let r = search_radius_m;
            if a0 - r < b2 && b0 < a2 + r && a1 - r < b3 && b1 < a3 + r {
                out.push((i, j));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::session_map::session_map;

    /// Value noise: a hash of the lattice corner, bilinear between corners 0.3 m apart.
    fn texture(n: f64, e: f64) -> f64 {
        let h = |i: i64, j: i64| {
            let mut x = (i.wrapping_mul(73_856_093) ^ j.wrapping_mul(19_349_663)) as u64;
            x ^= x >> 33;
            x = x.wrapping_mul(0xff51_afd7_ed55_8ccd);
            x ^= x >> 33;
            (x % 10_000) as f64 / 10_000.0 - 0.5
        };
        let (u, v) = (n / 0.3, e / 0.3);
        let (i, j) = (u.floor() as i64, v.floor() as i64);
        let (fu, fv) = (u - u.floor(), v - v.floor());
        let a = h(i, j) * (1.0 - fv) + h(i, j + 1) * fv;
        let b = h(i + 1, j) * (1.0 - fv) + h(i + 1, j + 1) * fv;
        0.04 * (a * (1.0 - fu) + b * fu)
    }

    /// A synthetic seafloor: mounds and a random texture with no symmetry.
    fn depth(n: f64, e: f64) -> f64 {
        texture(n, e)
            + 0.3 * (-((n - 2.0).powi(2) + (e + 1.0).powi(2)) / 8.0).exp()
            + 0.15 * (-((n + 4.0).powi(2) + (e - 3.0).powi(2)) / 3.0).exp()
            + 0.08 * (-((n - 5.0).powi(2) + (e - 5.5).powi(2)) / 1.5).exp()
            + 0.06 * (-((n + 6.0).powi(2) + (e + 5.0).powi(2)) / 0.8).exp()
            + 0.05 * (-((n - 0.5).powi(2) + (e - 6.0).powi(2)) / 0.5).exp()
            + 0.04 * (-((n + 1.5).powi(2) + (e + 6.5).powi(2)) / 0.3).exp()
            + 0.01 * n
    }

    fn map(name: &str, shift: [f64; 3], half: f64, pit: bool) -> SessionMap {
        let mut pts = Vec::new();
        let step = 0.04;
        let k = (2.0 * half / step) as i64;
        for i in 0..k {
            for j in 0..k {
                let (n, e) = (-half + i as f64 * step, -half + j as f64 * step);
                let mut d = depth(n, e);
                if pit && (n - 1.0).abs() < 1.0 && (e - 1.5).abs() < 0.8 {
                    d += 0.25;
                }
                // The session sees the true point at (n, e) but believes it is shifted.
                pts.push([
                    (n + shift[0]) as f32,
                    (e + shift[1]) as f32,
                    (d + shift[2]) as f32,
                ]);
            }
        }
        session_map(name, pts, 0.1, 4).unwrap()
    }

    #[test]
    fn recovers_a_large_offset_and_masks_the_changed_ground() {
        let maps = vec![
            map("a", [0.0, 0.0, 0.0], 8.0, false),
            map("b", [4.3, -6.1, 0.04], 8.0, true),
        ];
        let p = MergeParams::default();
        let link = register_pair(&maps, 0, 1, &p);
        assert!(link.registration.accepted(), "{:?}", link.registration);
        let t = link.registration.a_from_b;
        // p_a = p_b + t: t undoes the shift.
        assert!((t.x_m + 4.3).abs() < 0.01, "{t:?}");
        assert!((t.y_m - 6.1).abs() < 0.01, "{t:?}");
        assert!((t.z_m + 0.04).abs() < 0.003, "{t:?}");
        // The pit (2 m × 1.6 m = 320 cells at 0.1 m) is masked, dilated.
        let masked = link.masked_cells();
        assert!((300..1200).contains(&masked), "masked {masked}");
        assert!(link.rounds >= 2);
    }

    #[test]
    fn changed_ground_does_not_leave_a_pair_ambiguous() {
        // The same pair as above; the global search's distinctiveness with the pit in `b`
        // and without it (masked) bracket the threshold set here, so the pair is judged on
        // the masked maps.
        let maps = vec![
            map("a", [0.0, 0.0, 0.0], 8.0, false),
            map("b", [4.3, -6.1, 0.04], 8.0, true),
        ];
        let p = MergeParams::default();
        let lvl = p.search_level;
        let (sa, sb) = (&maps[0].surface, &maps[1].surface);
        let g = global_offset(&sa.levels[lvl], &sb.levels[lvl], p.search_radius_m, 20).unwrap();
        let raw = distinctiveness_of(&g);
        let link = register_pair(&maps, 0, 1, &p);
        let masked = maps[1].masked_surface(&link.mask, lvl + 1).unwrap();
        let (clean, rival) =
            masked_distinctiveness(sa, &masked, lvl, &link.registration.a_from_b, &p);
        assert!(rival.is_some());
        assert!(
            clean > raw,
            "masking the pit must make the search more distinctive"
        );
        let p = MergeParams {
            min_distinctiveness: 0.5 * (raw + clean),
            ..p
        };
        let link = register_pair(&maps, 0, 1, &p);
        assert!(
            link.registration.accepted(),
            "{:?}",
            link.registration.reason
        );
        // Far from the estimate, the masked search does not vouch for it.
        let far = Pose4::translation(0.0, 0.0, 0.0);
        assert_eq!(
            masked_distinctiveness(sa, &masked, lvl, &far, &p),
            (0.0, None)
        );
    }

    #[test]
    fn box_mean_matches_brute_force() {
        let (rows, cols) = (7, 9);
        let v: Vec<f64> = (0..rows * cols)
            .map(|i| {
                if i % 5 == 0 {
                    f64::NAN
                } else {
                    (i as f64 * 0.37).sin()
                }
            })
            .collect();
        let m = box_mean(&v, rows, cols, 1);
        for r in 0..rows {
            for c in 0..cols {
                let mut vals = Vec::new();
                for rr in r.saturating_sub(1)..(r + 2).min(rows) {
                    for cc in c.saturating_sub(1)..(c + 2).min(cols) {
                        let x = v[rr * cols + cc];
                        if x.is_finite() {
                            vals.push(x);
                        }
                    }
                }
                let k = r * cols + c;
                if !v[k].is_finite() || 2 * vals.len() < 9 {
                    assert!(m[k].is_nan());
                } else {
                    let e = vals.iter().sum::<f64>() / vals.len() as f64;
                    assert!((m[k] - e).abs() < 1e-12);
                }
            }
        }
    }

    #[test]
    fn dilation_is_a_disc() {
        let mut f = vec![false; 25];
        f[12] = true;
        let d = dilate(&f, 5, 5, 1);
        assert_eq!(d.iter().filter(|&&x| x).count(), 5);
        let d = dilate(&f, 5, 5, 2);
        assert_eq!(d.iter().filter(|&&x| x).count(), 13);
    }

    #[test]
    fn fitted_mask_keeps_a_matching_mask_only() {
        assert_eq!(fitted_mask(vec![true, false], 2), vec![true, false]);
        assert_eq!(fitted_mask(vec![true], 3), vec![false; 3]);
        assert_eq!(fitted_mask(Vec::new(), 2), vec![false; 2]);
    }

    #[test]
    fn initial_surface_b_leaves_the_user_mask_out() {
        let m = map("b", [0.0; 3], 3.0, false);
        let cells = m.finest().count.len();
        let whole = initial_surface_b(&m, &vec![false; cells], 2);
        assert_eq!(whole.levels.len(), 2);
        assert_eq!(whole.levels[0].count, m.surface.levels[0].count);
        let mut mask = vec![false; cells];
        mask[..cells / 2].fill(true);
        let masked = initial_surface_b(&m, &mask, 2);
        let want = m.masked_surface(&mask, 2).unwrap();
        assert_eq!(masked.levels.len(), 2);
        assert_eq!(masked.levels[0].count, want.levels[0].count);
        assert!(masked.levels[0].valid_cells() < whole.levels[0].valid_cells());
    }

    /// Two pit-free maps 1.2 m north and 0.7 m west of each other, and `b`'s global start.
    fn shifted_pair() -> (SessionMap, SessionMap, Start) {
        let (a, b) = (
            map("a", [0.0, 0.0, 0.0], 5.0, false),
            map("b", [1.2, -0.7, 0.03], 5.0, false),
        );
        let lvl = MergeParams::default().search_level;
        let start = global_start(&a.surface.levels[lvl], &b.surface.levels[lvl], 2.0);
        (a, b, start)
    }

    #[test]
    fn global_start_is_the_global_search_offset() {
        let (a, b, start) = shifted_pair();
        let lvl = MergeParams::default().search_level;
        let (la, lb) = (&a.surface.levels[lvl], &b.surface.levels[lvl]);
        let g = global_offset(la, lb, 2.0, 20).unwrap();
        let want = Start {
            prior: Pose4::translation(g.north_m, g.east_m, g.down_m),
            radius_m: 0.0,
            distinctiveness: distinctiveness_of(&g),
            rival: rival_of(&g),
        };
        assert_eq!(start, want);
        // p_a = p_b + t: t undoes the shift, to the search lattice's cell.
        assert!((start.prior.x_m + 1.2).abs() <= la.cell_m, "{start:?}");
        assert!((start.prior.y_m - 0.7).abs() <= la.cell_m, "{start:?}");
        // Levels of different cell size: no global offset, the local search does it.
        let none = global_start(la, &b.surface.levels[lvl + 1], 2.0);
        let identity = Start {
            prior: Pose4::default(),
            radius_m: 2.0,
            distinctiveness: 1.0,
            rival: None,
        };
        assert_eq!(none, identity);
    }

    #[test]
    fn register_round_marks_an_indistinct_search_ambiguous() {
        let (a, b, start) = shifted_pair();
        let p = MergeParams::default();
        let levels = p.search_level + 1;
        let (sa, sb) = (truncated(&a.surface, levels), truncated(&b.surface, levels));
        let good = register_round(&sa, &sb, &start, &p);
        assert!(good.accepted(), "{:?}", good.reason);
        assert!(
            (good.a_from_b.x_m + 1.2).abs() < 0.01,
            "{:?}",
            good.a_from_b
        );
        // Without a rival to refine, a coarse search below the bound stays ambiguous.
        let weak = Start {
            distinctiveness: 0.5 * p.min_distinctiveness,
            rival: None,
            ..start
        };
        let r = register_round(&sa, &sb, &weak, &p);
        assert_eq!(r.reason, LinkReason::Ambiguous);
        // An accepted registration's start was distinctive enough, so the weak start's is the
        // smallest.
        assert_eq!(
            r.distinctiveness,
            good.distinctiveness.min(weak.distinctiveness)
        );
        assert_eq!(r.a_from_b, good.a_from_b);
    }

    #[test]
    fn an_ambiguous_pair_is_decided_between_its_refined_candidates() {
        let (a, b, start) = shifted_pair();
        let p = MergeParams::default();
        let levels = p.search_level + 1;
        let (sa, sb) = (truncated(&a.surface, levels), truncated(&b.surface, levels));
        let good = register_round(&sa, &sb, &start, &p);
        // The coarse search called it close, but the rival 0.6 m off refines to a far worse
        // fit on this texture: accepted, at the right offset, with the refined distinctiveness.
        let rival = Pose4::translation(start.prior.x_m + 0.6, start.prior.y_m, start.prior.z_m);
        let weak = Start {
            distinctiveness: 0.5 * p.min_distinctiveness,
            rival: Some(rival),
            ..start
        };
        let r = register_round(&sa, &sb, &weak, &p);
        assert!(r.accepted(), "{:?}", r.reason);
        assert!(
            (r.a_from_b.x_m - good.a_from_b.x_m).abs() < 1e-9,
            "{:?}",
            r.a_from_b
        );
        let bound = RegistrationParams::default().min_distinctiveness;
        assert!(
            r.distinctiveness >= bound && r.distinctiveness <= 1.0,
            "{r:?}"
        );
        // Started from the rival instead, the right offset still wins the comparison.
        let wrong = register(
            &sa,
            &sb,
            &Prior {
                a_from_b: rival,
                gate: None,
            },
            &registration_params(&p, 0.0),
        );
        let won = decide_between(&sa, &sb, wrong, &[good.a_from_b], &p).unwrap();
        assert!(
            (won.a_from_b.x_m - good.a_from_b.x_m).abs() < 0.01,
            "{:?}",
            won.a_from_b
        );
        // A rival at the best itself is no second solution.
        let same = decide_between(&sa, &sb, good.clone(), &[good.a_from_b], &p).unwrap();
        assert_eq!((same.a_from_b, same.distinctiveness), (good.a_from_b, 1.0));
    }

    /// An unshifted map of [`depth`] with a stone of `height_m` on the 0.3 m × 0.3 m square
    /// n ∈ [2.0, 2.3), e ∈ [−3.0, −2.7) (exactly 3 × 3 cells of 0.1 m).
    fn stone_map(name: &str, height_m: f64) -> SessionMap {
        let (step, half) = (0.04, 5.0);
        let k = (2.0 * half / step) as i64;
        let mut pts = Vec::new();
        for i in 0..k {
            for j in 0..k {
                let (n, e) = (-half + i as f64 * step, -half + j as f64 * step);
                let on = (1.99..2.29).contains(&n) && (-3.01..-2.71).contains(&e);
                let d = depth(n, e) - if on { height_m } else { 0.0 };
                pts.push([n as f32, e as f32, d as f32]);
            }
        }
        session_map(name, pts, 0.1, 4).unwrap()
    }

    #[test]
    fn the_small_window_masks_a_removed_stone_the_main_window_averages_away() {
        // 8 cm over 9 cells: 2.9 cm in the main 5 × 5 box (below its 3 cm floor), 8 cm in
        // the small 3 × 3 box (above its 3·√(25/9) = 5 cm floor).
        let (a, b) = (stone_map("a", 0.08), stone_map("b", 0.0));
        let (fa, fb) = (a.finest(), b.finest());
        let none = vec![false; fb.count.len()];
        let centre = fb.cell_index(2.15, -2.85).unwrap();
        let at = Pose4::translation(0.0, 0.0, 0.0);
        let main_only = MergeParams {
            small_change_window_m: 0.0,
            ..MergeParams::default()
        };
        let without = grow_mask(fa, fb, &at, &none, &main_only);
        assert!(
            without.next.iter().all(|m| !m),
            "the main box alone flags nothing"
        );
        let with = grow_mask(fa, fb, &at, &none, &MergeParams::default());
        assert!(with.next[centre], "the stone is masked");
        // Only the stone, dilated by 0.3 m: 3 × 3 cells grown by 3 cells (a disk).
        let masked = with.next.iter().filter(|m| **m).count();
        assert!((9..=100).contains(&masked), "masked {masked}");
        assert_eq!(with.sigma_m, without.sigma_m, "σ is the main box's");
    }

    #[test]
    fn mask_loop_grows_the_mask_until_it_is_stable() {
        let maps = [
            map("a", [0.0, 0.0, 0.0], 8.0, false),
            map("b", [4.3, -6.1, 0.04], 8.0, true),
        ];
        let p = MergeParams::default();
        let levels = p.search_level + 1;
        let pair = PairSurfaces {
            a: &maps[0],
            b: &maps[1],
            surface_a: truncated(&maps[0].surface, levels),
            refine_levels: levels,
            search_level: p.search_level,
        };
        let sb = truncated(&maps[1].surface, levels);
        let lvl = p.search_level;
        let start = global_start(
            &pair.surface_a.levels[lvl],
            &sb.levels[lvl],
            p.search_radius_m,
        );
        let cells = maps[1].finest().count.len();
        let one = MergeParams {
            max_rounds: 1,
            ..p.clone()
        };
        let first = mask_loop(&pair, sb.clone(), start, vec![false; cells], &one);
        assert_eq!(first.rounds, 1);
        assert!(!first.stable);
        let masked_first = first.mask.iter().filter(|&&m| m).count();
        assert!(masked_first >= 100, "masked {masked_first}");
        assert!(first.compared_cells > 0 && first.residual_sigma_m > 0.0);
        let done = mask_loop(&pair, sb, start, vec![false; cells], &p);
        assert!(done.rounds >= 2 && done.rounds <= p.max_rounds);
        assert!(
            done.registration.accepted(),
            "{:?}",
            done.registration.reason
        );
        // The mask only grows.
        assert!(first.mask.iter().zip(&done.mask).all(|(f, d)| !f || *d));
    }
}
