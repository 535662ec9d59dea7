//! Which trajectory is active at step `k`: a pure function of the known plan results and `k`,
//! so that a restarted dynamics service that reloads `plan/history/*` answers as the one it
//! replaces.
//!
//! Rule: among the *accepted* results with admission `step <= k`, the one with the greatest
//! `(step, goal_id)`. A rejected goal never becomes active (the previous trajectory goes on).
//! Two goals admitted at the same step are ordered by goal id rather than by their order in
//! that JointState's `admitted_goals`: a restarted service never sees that state, only the plan
//! results, and a goal id is unique within a run.

use std::collections::BTreeMap;

use wmra_model::trajectory::Trajectory;
use wmra_wire::{PlanOutcome, PlanView};

/// A plan result as the controller keeps it.
#[derive(Debug, Clone, PartialEq)]
pub struct KnownPlan {
    /// Admission step.
    pub step: u64,
    /// The trajectory; `None` for a rejected goal.
    pub trajectory: Option<Trajectory>,
    /// Why the goal was rejected (code, reason): by its planner, or by this service
    /// (`plan_refused`, `plan_timeout`).
    pub rejection: Option<(String, String)>,
}

impl KnownPlan {
    /// The plan of a valid PlanResult.
    pub fn from_view(v: &PlanView) -> Self {
        match &v.outcome {
            PlanOutcome::Accepted { trajectory, .. } => Self {
                step: v.step,
                trajectory: Some(trajectory.clone()),
                rejection: None,
            },
            PlanOutcome::Rejected { code, reason } => Self::rejected(v.step, code, reason),
        }
    }

    /// A rejected goal admitted at `step`.
    pub fn rejected(step: u64, code: &str, reason: &str) -> Self {
        Self {
            step,
            trajectory: None,
            rejection: Some((code.to_string(), reason.to_string())),
        }
    }
}

/// The active trajectory at step `k` and its goal id (see the module docs).
pub fn active_plan(plans: &BTreeMap<u64, KnownPlan>, k: u64) -> Option<(u64, &Trajectory)> {
    plans
        .iter()
        .filter(|(_, p)| p.step <= k)
        .filter_map(|(id, p)| p.trajectory.as_ref().map(|t| ((p.step, *id), t)))
        .max_by_key(|(key, _)| *key)
        .map(|((_, id), t)| (id, t))
}

/// The latest goal admitted at or before step `k` (greatest admission step, then goal id),
/// accepted or not.
pub fn latest_goal(plans: &BTreeMap<u64, KnownPlan>, k: u64) -> Option<(u64, &KnownPlan)> {
    plans
        .iter()
        .filter(|(_, p)| p.step <= k)
        .max_by_key(|(id, p)| (p.step, **id))
        .map(|(id, p)| (*id, p))
}

#[cfg(test)]
mod tests {
    use super::*;
    use wmra_model::Vector5;

    fn accepted(step: u64, to: f64) -> KnownPlan {
        let tr = Trajectory::cubic(
            step as f64 * 1e-3,
            Vector5::zeros(),
            Vector5::new(to, to, to, to, 0.0),
            1.0,
        )
        .expect("valid");
        KnownPlan {
            step,
            trajectory: Some(tr),
            rejection: None,
        }
    }

    fn rejected(step: u64) -> KnownPlan {
        KnownPlan::rejected(step, "out_of_reach", "far")
    }

    #[test]
    fn latest_accepted_admission_at_or_before_k_is_active() {
        let mut plans = BTreeMap::new();
        assert!(active_plan(&plans, 100).is_none());
        plans.insert(1, accepted(10, 1.0));
        plans.insert(2, accepted(50, 2.0));
        plans.insert(3, rejected(80));
        plans.insert(4, accepted(200, 4.0));
        let id = |k| active_plan(&plans, k).map(|(id, _)| id);
        assert_eq!(id(0), None);
        assert_eq!(id(9), None);
        assert_eq!(id(10), Some(1));
        assert_eq!(id(49), Some(1));
        assert_eq!(id(50), Some(2));
        // The rejection at 80 does not stop goal 2.
        assert_eq!(id(80), Some(2));
        assert_eq!(id(199), Some(2));
        assert_eq!(id(200), Some(4));
        assert_eq!(id(u64::MAX), Some(4));
    }

    #[test]
    fn ties_go_to_the_greater_goal_id_whatever_the_insertion_order() {
        let mut a = BTreeMap::new();
        a.insert(7, accepted(30, 1.0));
        a.insert(5, accepted(30, 2.0));
        let mut b = BTreeMap::new();
        b.insert(5, accepted(30, 2.0));
        b.insert(7, accepted(30, 1.0));
        assert_eq!(active_plan(&a, 30).map(|(id, _)| id), Some(7));
        assert_eq!(active_plan(&a, 30), active_plan(&b, 30));
    }

    #[test]
    fn the_latest_goal_counts_rejections_too() {
        let mut plans = BTreeMap::new();
        assert!(latest_goal(&plans, 10).is_none());
        plans.insert(1, accepted(10, 1.0));
        plans.insert(3, rejected(80));
        plans.insert(2, accepted(80, 2.0));
        let id = |k| latest_goal(&plans, k).map(|(id, _)| id);
        assert_eq!(id(9), None);
        assert_eq!(id(10), Some(1));
        assert_eq!(id(80), Some(3), "same step: the greater id");
        assert_eq!(active_plan(&plans, 80).map(|(id, _)| id), Some(2));
    }
}
