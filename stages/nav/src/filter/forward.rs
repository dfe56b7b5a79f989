//! The forward pass of the filter over a sorted event stream: predict to each event's time,
//! apply measurements through the caller's update function, hand ping/SLAM/fix marks to the
//! caller, and keep the filtered nodes for the smoother when asked.

use super::{CondAcc, Engine, Event, Obs};
use crate::model::{Mat12, Vec12};

/// A node of the forward pass kept for the smoother.
#[derive(Debug, Clone)]
pub struct Node {
    /// Time, s.
    pub t: f64,
    /// Filtered mean.
    pub x: Vec12,
    /// Filtered covariance.
    pub p: Mat12,
}

/// Forward pass over sorted events. Calls `on_mark(engine, obs, node_index)` at ping and
/// SLAM marks (after all measurements at that time). Returns the node history when asked.
pub fn forward(
    eng: &mut Engine,
    events: &[Event],
    keep_history: bool,
    mut cond: Option<&mut CondAcc>,
    mut update: impl FnMut(&mut Engine, Option<&mut CondAcc>, &Obs),
    mut on_mark: impl FnMut(&Engine, &Obs, usize, &mut Option<&mut CondAcc>),
) -> Vec<Node> {
    let mut nodes = Vec::new();
    let mut have_current = false;
    for ev in events {
        if ev.t > eng.t {
            if keep_history && have_current {
                nodes.push(Node {
                    t: eng.t,
                    x: eng.x,
                    p: eng.p,
                });
            }
            let dt = eng.predict_to(ev.t);
            if let Some(c) = cond.as_deref_mut() {
                c.predict(&eng.noise, dt);
                c.follow(&eng.x);
            }
        }
        have_current = true;
        match ev.obs {
            Obs::Ping(_) | Obs::Slam(_) | Obs::Fix(_) => {
                on_mark(eng, &ev.obs, nodes.len(), &mut cond)
            }
            _ => update(eng, cond.as_deref_mut(), &ev.obs),
        }
    }
    if keep_history && have_current {
        nodes.push(Node {
            t: eng.t,
            x: eng.x,
            p: eng.p,
        });
    }
    nodes
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::ProcessNoise;

    /// One node per distinct event time; marks see the state after every measurement at
    /// their time and the index of the node that time becomes.
    #[test]
    fn nodes_per_time_and_marks_after_measurements() {
        let mut eng = Engine {
            x: Vec12::zeros(),
            p: Mat12::identity(),
            t: 0.0,
            noise: ProcessNoise::from_sigmas([0.1; 6]),
        };
        let ev = [
            (1.0, Obs::Custom(1)),
            (1.0, Obs::Custom(2)),
            (1.0, Obs::Ping(0)),
            (2.5, Obs::Slam(0)),
        ]
        .map(|(t, obs)| Event { t, obs });
        let mut updates = Vec::new();
        let mut marks = Vec::new();
        let nodes = forward(
            &mut eng,
            &ev,
            true,
            None,
            |e, _, o| {
                if let Obs::Custom(k) = o {
                    e.x[0] += f64::from(*k);
                    updates.push((e.t, *k));
                }
            },
            |e, o, node, _| marks.push((e.t, e.x[0], *o, node)),
        );
        assert_eq!(updates, [(1.0, 1), (1.0, 2)]);
        assert_eq!(
            marks,
            [(1.0, 3.0, Obs::Ping(0), 0), (2.5, 3.0, Obs::Slam(0), 1)]
        );
        let t: Vec<f64> = nodes.iter().map(|n| n.t).collect();
        assert_eq!(t, [1.0, 2.5]);
        assert_eq!(eng.t, 2.5);
        // prediction over 1.5 s grows the covariance
        assert!(nodes[1].p[(0, 0)] > nodes[0].p[(0, 0)]);
        let none = forward(&mut eng, &[], true, None, |_, _, _| {}, |_, _, _, _| {});
        assert!(none.is_empty());
    }
}
