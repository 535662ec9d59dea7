//! What the bridge looks up rather than receives: the sim time of a step ([`Times`], for
//! Events and plans that name only a step) and the planners' plan history (a bridge joining
//! late draws the paths already planned).

use std::collections::VecDeque;
use std::time::Duration;

use tokio::time::Instant;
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
    // Every reply of every planner: a planner keeps all its results under one key, which the
    // default consolidation (latest per key) would cut down to one.
    let replies = match session
        .get(topics.plan_history_all())
        .target(zenoh::query::QueryTarget::All)
        .consolidation(zenoh::query::ConsolidationMode::None)
        .timeout(timeout)
        .await
    {
        Ok(r) => r,
        Err(e) => {
            tracing::warn!("plan history query failed: {e}");
            return out;
        }
    };
    let deadline = Instant::now() + timeout + Duration::from_millis(100);
    while let Ok(Ok(reply)) = tokio::time::timeout_at(deadline, replies.recv_async()).await {
        if let Ok(sample) = reply.result() {
            match wmra_proto::decode::<v1::PlanResult>(&sample.payload().to_bytes()) {
                Ok(p) => out.push(p),
                Err(e) => tracing::warn!(
                    "plan history reply on {} not understood: {e}",
                    sample.key_expr()
                ),
            }
        }
    }
    out.sort_by_key(|p| p.step);
    out
}
