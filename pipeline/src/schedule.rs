//! The scheduler: nodes start as soon as their inputs are done, lowest plan index first, on the
//! run's rayon pool; cached nodes resolve at once; a node whose input failed or was skipped is
//! skipped.

use crate::engine::{NodeStatus, Outcome};
use crate::error::NodeError;
use crate::execute::{NodeEnv, execute_node};
use crate::plan::Plan;
use crate::resources::Measured;
use seachange_core::stage::{Manifest, NodeId, StageRecord};
use std::path::PathBuf;
use std::sync::mpsc;

/// What a node left: its record, resource figures, error.
pub(crate) type Finished = (Option<StageRecord>, Measured, Option<String>);

/// Bookkeeping of one run.
struct State {
    outcome: Vec<Option<Outcome>>,
    results: Vec<Option<Finished>>,
    remaining: Vec<usize>,
    users: Vec<Vec<usize>>,
    ready: Vec<usize>,
    done: usize,
}

impl State {
    fn new(plan: &Plan) -> Self {
        let n = plan.nodes.len();
        let mut users: Vec<Vec<usize>> = vec![Vec::new(); n];
        for (i, nd) in plan.nodes.iter().enumerate() {
            for &d in &nd.deps {
                users[d].push(i);
            }
        }
        let remaining: Vec<usize> = plan.nodes.iter().map(|nd| nd.deps.len()).collect();
        State {
            outcome: vec![None; n],
            results: vec![None; n],
            ready: (0..n).filter(|&i| remaining[i] == 0).collect(),
            remaining,
            users,
            done: 0,
        }
    }

    /// Record a node's end and make ready the users whose inputs are now all done.
    fn settle(&mut self, i: usize, outcome: Outcome, result: Option<Finished>) {
        self.outcome[i] = Some(outcome);
        self.results[i] = result;
        self.done += 1;
        for &u in &self.users[i] {
            self.remaining[u] -= 1;
            if self.remaining[u] == 0 {
                self.ready.push(u);
            }
        }
    }

    /// The next ready node, lowest index first.
    fn next_ready(&mut self) -> Option<usize> {
        self.ready.sort_unstable_by(|a, b| b.cmp(a));
        self.ready.pop()
    }

    fn upstream_failed(&self, plan: &Plan, i: usize) -> bool {
        plan.nodes[i].deps.iter().any(|&d| {
            matches!(
                self.outcome[d],
                Some(Outcome::Failed) | Some(Outcome::Skipped)
            )
        })
    }
}

/// Run every node that must run; returns each node's outcome and what it left.
pub(crate) fn schedule(
    plan: &Plan,
    statuses: &[NodeStatus],
    env: &NodeEnv<'_>,
    pool: &rayon::ThreadPool,
) -> (Vec<Option<Outcome>>, Vec<Option<Finished>>) {
    let mut st = State::new(plan);
    let n = plan.nodes.len();
    pool.in_place_scope(|scope| {
        let (tx, rx) = mpsc::channel::<(usize, Result<(StageRecord, Measured), NodeError>)>();
        let mut running = 0usize;
        loop {
            while let Some(i) = st.next_ready() {
                let status = &statuses[i];
                if st.upstream_failed(plan, i) {
                    st.settle(i, Outcome::Skipped, None);
                } else if !status.why.runs() {
                    let rec = Manifest::read(&status.artifact).ok().map(|m| m.record);
                    st.settle(i, Outcome::Cached, Some((rec, Measured::default(), None)));
                } else {
                    let inputs: Vec<(NodeId, PathBuf)> = plan.nodes[i]
                        .deps
                        .iter()
                        .map(|&d| (statuses[d].id.clone(), statuses[d].artifact.clone()))
                        .collect();
                    let tx = tx.clone();
                    let status = status.clone();
                    running += 1;
                    scope.spawn(move |_| {
                        let r = execute_node(plan, i, &status, &inputs, env);
                        let _ = tx.send((i, r));
                    });
                }
            }
            if st.done == n || running == 0 {
                break;
            }
            let Ok((i, r)) = rx.recv() else { break };
            running -= 1;
            match r {
                Ok((rec, measured)) => {
                    st.settle(i, Outcome::Ran, Some((Some(rec), measured, None)))
                }
                Err(e) => st.settle(
                    i,
                    Outcome::Failed,
                    Some((None, Measured::default(), Some(e.to_string()))),
                ),
            }
        }
    });
    (st.outcome, st.results)
}
