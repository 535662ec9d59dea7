//! The plant's bounded history of its steps: each `JointState` as published and the torque
//! held over that step once known. It answers the `state/history` queryable, so a recorder
//! that restarted or was cut off fetches the steps it missed (ARCHITECTURE.md). No I/O here.

use std::collections::VecDeque;
use std::sync::Arc;

use wmra_model::Vector5;
use wmra_proto::v1;
use wmra_proto::valid::MAX_HISTORY_STEPS;

/// The last `capacity` steps.
#[derive(Debug, Clone)]
pub struct History {
    capacity: usize,
    dof: usize,
    /// Shared with the slices being answered ([`History::slice`]): taking one costs a count
    /// per step, never a copy in the step loop.
    steps: VecDeque<Arc<v1::PlantStep>>,
    finished: Option<v1::ClockStatus>,
}

/// The steps a query asked for, taken from a [`History`] without copying them
/// ([`HistorySlice::into_replies`] builds the messages, off the step loop).
#[derive(Debug, Clone)]
pub struct HistorySlice {
    header: v1::Header,
    oldest: u64,
    steps: Vec<Arc<v1::PlantStep>>,
    finished: Option<v1::ClockStatus>,
}

impl HistorySlice {
    /// The replies: chunks of at most [`MAX_HISTORY_STEPS`] steps, the last one carrying the
    /// FINISHED status when the run is over (always at least one reply, so the requester
    /// learns `oldest`).
    pub fn into_replies(self) -> Vec<v1::StateHistory> {
        let reply = |steps: &[Arc<v1::PlantStep>]| v1::StateHistory {
            header: Some(self.header.clone()),
            oldest: self.oldest,
            steps: steps.iter().map(|s| (**s).clone()).collect(),
            finished: None,
        };
        let mut out: Vec<v1::StateHistory> =
            self.steps.chunks(MAX_HISTORY_STEPS).map(reply).collect();
        if out.is_empty() {
            out.push(reply(&[]));
        }
        if let Some(last) = out.last_mut() {
            last.finished = self.finished;
        }
        out
    }
}

impl History {
    /// Keep at most `capacity` steps (at least 1) of a model with `dof` coordinates (the
    /// entries of each torque kept).
    pub fn new(capacity: usize, dof: usize) -> Self {
        Self {
            capacity: capacity.max(1),
            dof,
            steps: VecDeque::new(),
            finished: None,
        }
    }

    /// A state was published: keep it (a re-sent state replaces its first copy, which is
    /// identical in lockstep).
    pub fn on_state(&mut self, s: &v1::JointState) {
        if let Some(pos) = self.position(s.step) {
            Arc::make_mut(&mut self.steps[pos]).state = Some(s.clone());
            return;
        }
        // A resumed plant re-sends steps it holds already; anything later is new.
        if self.steps.back().is_some_and(|b| step_of(b) > s.step) {
            self.steps.clear();
        }
        self.steps.push_back(Arc::new(v1::PlantStep {
            state: Some(s.clone()),
            tau: Vec::new(),
        }));
        while self.steps.len() > self.capacity {
            self.steps.pop_front();
        }
    }

    /// The torque held over step `k` (the accepted command, or the safe hold): its first
    /// `dof` entries.
    pub fn on_torque(&mut self, k: u64, tau: &Vector5<f64>) {
        if let Some(pos) = self.position(k) {
            Arc::make_mut(&mut self.steps[pos]).tau = tau.as_slice()[..self.dof].to_vec();
        }
    }

    /// The torque accepted for step `k`, if it is held (empty entries mean none yet).
    pub fn torque_of(&self, k: u64) -> Option<Vec<f64>> {
        let tau = &self.steps[self.position(k)?].tau;
        (!tau.is_empty()).then(|| tau.clone())
    }

    /// The run is over.
    pub fn on_finished(&mut self, status: v1::ClockStatus) {
        self.finished = Some(status);
    }

    /// The oldest step held.
    pub fn oldest(&self) -> Option<u64> {
        self.steps.front().map(|s| step_of(s))
    }

    fn position(&self, k: u64) -> Option<usize> {
        let first = self.oldest()?;
        let pos = usize::try_from(k.checked_sub(first)?).ok()?;
        (pos < self.steps.len() && step_of(&self.steps[pos]) == k).then_some(pos)
    }

    /// The steps from `from` on, for a query ([`HistorySlice::into_replies`]).
    pub fn slice(&self, header: &v1::Header, from: u64) -> HistorySlice {
        let oldest = self.oldest().unwrap_or(0);
        let start = usize::try_from(from.saturating_sub(oldest))
            .unwrap_or(usize::MAX)
            .min(self.steps.len());
        HistorySlice {
            header: header.clone(),
            oldest,
            steps: self.steps.range(start..).cloned().collect(),
            finished: self.finished.clone(),
        }
    }

    /// The replies to a query for the steps from `from` on: chunks of at most
    /// [`MAX_HISTORY_STEPS`] steps, the last one carrying the FINISHED status when the run is
    /// over (always at least one reply, so the requester learns `oldest`).
    pub fn replies(&self, header: &v1::Header, from: u64) -> Vec<v1::StateHistory> {
        self.slice(header, from).into_replies()
    }
}

fn step_of(s: &v1::PlantStep) -> u64 {
    s.state.as_ref().map_or(0, |s| s.step)
}

/// The `from=<step>` parameter of a history query (0 when absent); the error names the
/// parameter and its bound.
pub fn from_parameter(parameters: &str) -> Result<u64, String> {
    for kv in parameters.split([';', '&']) {
        if let Some(v) = kv.strip_prefix("from=") {
            return v.parse().map_err(|_| {
                format!("state/history?from={v:?}: must be a step number, 0..=2^64-1")
            });
        }
    }
    Ok(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(k: u64) -> v1::JointState {
        v1::JointState {
            header: Some(wmra_proto::header_in("plant/main", 3)),
            step: k,
            t: k as f64 * 0.001,
            q: vec![0.0; 4],
            qd: vec![0.0; 4],
            ..Default::default()
        }
    }

    #[test]
    fn the_history_keeps_the_last_steps_and_answers_from_a_step() {
        let mut h = History::new(5000, 4);
        for k in 0..6000 {
            h.on_state(&state(k));
            h.on_torque(
                k,
                &Vector5::new(k as f64, k as f64, k as f64, k as f64, 0.0),
            );
        }
        assert_eq!(h.oldest(), Some(1000));
        let header = wmra_proto::header_in("plant/main", 3);
        let r = h.replies(&header, 1500);
        assert_eq!(r.len(), 2, "4500 steps in chunks of 4096");
        assert_eq!(r[0].steps.len() + r[1].steps.len(), 4500);
        let first = wmra_proto::valid::state_history(&r[0], 4).expect("valid");
        assert_eq!(first.steps[0].1.step, 1500);
        assert_eq!(
            first.steps[0].2,
            Some(Vector5::new(1500.0, 1500.0, 1500.0, 1500.0, 0.0))
        );
        assert!(r[1].finished.is_none());
        h.on_finished(v1::ClockStatus {
            phase: v1::ClockPhase::Finished as i32,
            step: 5999,
            ..Default::default()
        });
        let r = h.replies(&header, 7000);
        assert_eq!(r.len(), 1);
        assert!(r[0].steps.is_empty() && r[0].finished.is_some());
        assert_eq!(r[0].oldest, 1000);
        // A re-sent state replaces its copy; a resumed plant starting earlier restarts the list.
        h.on_state(&state(5999));
        assert_eq!(h.oldest(), Some(1000));
        h.on_state(&state(10));
        assert_eq!(h.oldest(), Some(10));
    }

    #[test]
    fn the_from_parameter_is_parsed_or_refused_by_name() {
        assert_eq!(from_parameter(""), Ok(0));
        assert_eq!(from_parameter("from=42"), Ok(42));
        assert_eq!(from_parameter("x=1;from=7"), Ok(7));
        let e = from_parameter("from=-1").expect_err("negative");
        assert!(e.contains("from=\"-1\""), "{e}");
    }
}
