//! Goals that wait for the liveliness token of the planner they name, each until its own
//! deadline (`planner_timeout`), without holding up the clock: the plant's loop asks
//! [`WaitingGoals::settle`] which are ready or overdue whenever the planners' tokens change or a
//! deadline passes. No I/O here; the instants are handed in.

use std::collections::BTreeSet;

use tokio::time::Instant;
use wmra_proto::v1;

#[derive(Debug, Clone)]
struct Waiting {
    goal: v1::Goal,
    planner: String,
    alive_key: String,
    deadline: Instant,
}

/// At most this many goals wait for their planners' tokens at once; a goal beyond is refused
/// at once (a flood of goals naming a planner nobody runs costs a refusal each, not a wait).
pub const MAX_WAITING: usize = 64;

/// Goals waiting for their planner, in arrival order.
#[derive(Debug, Clone, Default)]
pub struct WaitingGoals {
    goals: Vec<Waiting>,
}

impl WaitingGoals {
    /// Wait for `alive_key` (the token of `planner`) until `deadline`.
    pub fn push(&mut self, goal: v1::Goal, planner: String, alive_key: String, deadline: Instant) {
        self.goals.push(Waiting {
            goal,
            planner,
            alive_key,
            deadline,
        });
    }

    /// True when [`MAX_WAITING`] goals wait.
    pub fn is_full(&self) -> bool {
        self.goals.len() >= MAX_WAITING
    }

    /// True when nothing waits.
    pub fn is_empty(&self) -> bool {
        self.goals.is_empty()
    }

    /// True when goal `id` waits.
    pub fn contains(&self, id: u64) -> bool {
        self.goals.iter().any(|w| w.goal.id == id)
    }

    /// The earliest deadline.
    pub fn next_deadline(&self) -> Option<Instant> {
        self.goals.iter().map(|w| w.deadline).min()
    }

    /// Take the goals whose planner is in `alive` (ready to admit, in arrival order) and those
    /// past their deadline at `now` (to refuse, with their planner).
    pub fn settle(
        &mut self,
        alive: &BTreeSet<String>,
        now: Instant,
    ) -> (Vec<v1::Goal>, Vec<(v1::Goal, String)>) {
        let mut ready = Vec::new();
        let mut expired = Vec::new();
        self.goals.retain(|w| {
            if alive.contains(&w.alive_key) {
                ready.push(w.goal.clone());
                false
            } else if now >= w.deadline {
                expired.push((w.goal.clone(), w.planner.clone()));
                false
            } else {
                true
            }
        });
        (ready, expired)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    fn goal(id: u64) -> v1::Goal {
        v1::Goal {
            id,
            ..Default::default()
        }
    }

    #[tokio::test]
    async fn goals_are_admitted_when_their_planner_shows_up_or_refused_past_the_deadline() {
        let now = Instant::now();
        let mut w = WaitingGoals::default();
        w.push(
            goal(1),
            "a".into(),
            "k/a".into(),
            now + Duration::from_secs(1),
        );
        w.push(
            goal(2),
            "b".into(),
            "k/b".into(),
            now + Duration::from_secs(2),
        );
        assert_eq!(w.next_deadline(), Some(now + Duration::from_secs(1)));
        let alive: BTreeSet<String> = ["k/b".to_string()].into();
        let (ready, expired) = w.settle(&alive, now);
        assert_eq!(ready.iter().map(|g| g.id).collect::<Vec<_>>(), vec![2]);
        assert!(expired.is_empty());
        assert!(w.contains(1) && !w.contains(2));
        let (ready, expired) = w.settle(&BTreeSet::new(), now + Duration::from_secs(1));
        assert!(ready.is_empty());
        assert_eq!(expired[0].1, "a");
        assert!(w.is_empty());
    }
}
