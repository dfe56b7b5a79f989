//! The Rauch–Tung–Striebel smoother over the forward pass's nodes:
//!
//! ```text
//! x̄ = f(x_k, Δt),  P̄ = F P_k Fᵀ + Q(Δt),  C = P_k Fᵀ P̄⁻¹
//! x_k ← x_k + C (x_{k+1} ⊟ x̄),  P_k ← P_k + C (P_{k+1} − P̄) Cᵀ
//! ```
//!
//! with wrapped angle differences; `P̄⁻¹` by Cholesky, falling back to LU.

use super::Node;
use crate::engine::{symmetrize, wrap_angles};
use crate::model::{ProcessNoise, process_cov, propagate_cov, propagate_state, transition};

/// Rauch–Tung–Striebel smoother over the forward nodes, in place.
pub fn rts_smooth(nodes: &mut [Node], noise: &ProcessNoise) -> Result<(), String> {
    let n = nodes.len();
    if n < 2 {
        return Ok(());
    }
    for k in (0..n - 1).rev() {
        let dt = nodes[k + 1].t - nodes[k].t;
        let f = transition(dt);
        let mut xp = nodes[k].x;
        propagate_state(&mut xp, dt);
        let mut pp = propagate_cov(&nodes[k].p, dt) + process_cov(noise, dt);
        symmetrize(&mut pp);
        let pft = nodes[k].p * f.transpose();
        // C = P_f Fᵀ P_pred⁻¹  ⇒  Cᵀ = P_pred⁻¹ F P_f
        let ct = match pp.cholesky() {
            Some(ch) => ch.solve(&pft.transpose()),
            None => pp
                .lu()
                .solve(&pft.transpose())
                .ok_or_else(|| format!("singular predicted covariance at t = {}", nodes[k].t))?,
        };
        let c = ct.transpose();
        let mut dx = nodes[k + 1].x - xp;
        wrap_angles(&mut dx);
        let mut xs = nodes[k].x + c * dx;
        wrap_angles(&mut xs);
        let mut ps = nodes[k].p + c * (nodes[k + 1].p - pp) * c.transpose();
        symmetrize(&mut ps);
        nodes[k].x = xs;
        nodes[k].p = ps;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Mat12, Vec12};

    fn node(t: f64, x: Vec12, p: Mat12) -> Node {
        Node { t, x, p }
    }

    /// When the last node holds exactly the prediction of the first, the smoother has nothing
    /// to add; when it holds more information, the first node's variance shrinks and its mean
    /// moves towards the later one.
    #[test]
    fn smoothing_adds_only_later_information() {
        let noise = ProcessNoise::from_sigmas([0.1; 6]);
        let mut x0 = Vec12::zeros();
        x0[6] = 1.0;
        let p0 = Mat12::identity();
        let dt = 2.0;
        let mut xp = x0;
        propagate_state(&mut xp, dt);
        let pp = propagate_cov(&p0, dt) + process_cov(&noise, dt);
        let mut same = [node(0.0, x0, p0), node(dt, xp, pp)];
        rts_smooth(&mut same, &noise).unwrap();
        assert!((same[0].x - x0).norm() < 1e-12);
        assert!((same[0].p - p0).norm() < 1e-9);

        let mut x1 = xp;
        x1[0] += 1.0;
        let mut sharper = [node(0.0, x0, p0), node(dt, x1, Mat12::identity() * 0.01)];
        rts_smooth(&mut sharper, &noise).unwrap();
        assert!(sharper[0].p[(0, 0)] < p0[(0, 0)]);
        assert!(sharper[0].x[0] > 0.0);
        // the last node is the filtered one and stays
        assert_eq!(sharper[1].x, x1);
        let mut one = [node(0.0, x0, p0)];
        rts_smooth(&mut one, &noise).unwrap();
        assert_eq!(one[0].x, x0);
    }
}
