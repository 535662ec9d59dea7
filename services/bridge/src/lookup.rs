//! What the bridge looks up rather than receives: the sim time of a step ([`Times`], for
//! Events and plans that name only a step) and the planners' plan history (a bridge joining
//! late draws the paths already planned).

use std::collections::VecDeque;
use std::time::Duration;

use wmra_proto::topics::Topics;
use wmra_proto::v1;

/// Sim times of recent states, to time events and plan results that name only a step.
#[derive(Debug, Default)]
pub(crate) struct Times {
    recent: VecDeque<(u64, f64)>,
}

impl Times {
    pub(crate) fn push(&mut self, step: u64, t: f64) {
        if self.recent.back().is_some_and(|(s, _)| *s >= step) {
            return;
        }
        self.recent.push_back((step, t));
        if self.recent.len() > 4096 {
            self.recent.pop_front();
        }
    }
    pub(crate) fn latest(&self) -> (u64, f64) {
        self.recent.back().copied().unwrap_or((0, 0.0))
    }
    /// The time of `step`, or the latest known before it.
    pub(crate) fn of(&self, step: u64) -> (u64, f64) {
        match self.recent.binary_search_by_key(&step, |(s, _)| *s) {
            Ok(i) => self.recent[i],
            Err(0) => (step, self.recent.front().map(|(_, t)| *t).unwrap_or(0.0)),
            Err(i) => (step, self.recent[i - 1].1),
        }
    }
}

/// Ask the planners' queryables for the plans of this run (a bridge joining late draws them).
pub(crate) async fn plan_history(
    session: &zenoh::Session,
    topics: &Topics,
    timeout: Duration,
) -> Vec<v1::PlanResult> {
    let mut out = Vec::new();
    if timeout.is_zero() {
        return out;
    }
    // A bridge that never drew the plans before still records every step: a failed query
    // only costs the drawing.
    match wmra_bus::query_all::<v1::PlanResult>(session, &topics.plan_history_all(), timeout).await
    {
        Ok(a) => {
            for ev in a.refused {
                tracing::warn!("plan history: {}", ev.message);
            }
            out = a.ok;
        }
        Err(e) => tracing::warn!("plan history query failed: {e}"),
    }
    out.sort_by_key(|p| p.step);
    out
}
