//! The plant's bookkeeping, with no I/O: the state and step, goal admission, torque acceptance,
//! plan end times, and the end-of-run test. [`crate::run`] drives it from the bus.

use std::collections::BTreeMap;

use wmra_model::dynamics;
use wmra_model::integrator::{plant_step, EndStops, State};
use wmra_model::{Model, Vector4, JOINT_NAMES, NDOF};
use wmra_proto::topics::{service, Topics};
use wmra_proto::{check, v1};

use crate::params::{ClockModeParam, Params};

/// Where an admitted goal takes effect.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Admission {
    /// Step whose state lists the goal.
    pub step: u64,
    /// That step's sim time.
    pub t: f64,
    /// Set when the goal asked for an earlier start than could be honoured, by this much (s).
    pub late_by: Option<f64>,
}

/// What the plant does with a received torque command.
#[derive(Debug, Clone, PartialEq)]
pub enum TorqueVerdict {
    /// Integrate with it.
    Accept(Vector4<f64>),
    /// Not for the current step (stale or duplicate): ignore it.
    Ignore,
    /// For the current step but invalid or absurd: refuse it (the reason names the field and the
    /// bound) and integrate with the given safe-hold torque instead.
    Refuse(String, Vector4<f64>),
}

#[derive(Debug, Clone, PartialEq)]
enum PlanInfo {
    Accepted { end_time: f64 },
    Rejected { reason: String },
}

/// The plant's state and bookkeeping.
#[derive(Debug, Clone)]
pub struct Clock {
    model: Model,
    params: Params,
    stops: EndStops,
    step: u64,
    state: State,
    published: Option<u64>,
    /// Admission step of every admitted goal, and the goals of each step in admission order.
    goal_step: BTreeMap<u64, u64>,
    by_step: BTreeMap<u64, Vec<u64>>,
    /// The admitted goals as received (forwarded to planners with their admitting state).
    goal_msgs: BTreeMap<u64, v1::Goal>,
    plans: BTreeMap<u64, PlanInfo>,
    missed: u64,
    /// The torque held over the last integrated step.
    applied: Option<Vector4<f64>>,
    user_paused: bool,
    stop: bool,
    planner_alive_prefix: String,
}

impl Clock {
    /// A clock at step 0 in the initial state of `params`.
    pub fn new(model: Model, params: Params, topics: &Topics) -> Self {
        let state = State {
            q: Vector4::from(params.initial_q),
            qd: Vector4::from(params.initial_qd),
        };
        Self {
            stops: params.end_stops(),
            model,
            params,
            step: 0,
            state,
            published: None,
            goal_step: BTreeMap::new(),
            by_step: BTreeMap::new(),
            goal_msgs: BTreeMap::new(),
            plans: BTreeMap::new(),
            missed: 0,
            applied: None,
            user_paused: false,
            stop: false,
            planner_alive_prefix: topics.alive(service::PLANNER, ""),
        }
    }

    /// Parameters.
    pub fn params(&self) -> &Params {
        &self.params
    }
    /// Current step.
    pub fn step(&self) -> u64 {
        self.step
    }
    /// Sim time of the current step, `step · dt`.
    pub fn t(&self) -> f64 {
        self.step as f64 * self.params.dt
    }
    /// Current state.
    pub fn state(&self) -> &State {
        &self.state
    }
    /// The clock mode as a message enum.
    pub fn mode(&self) -> v1::ClockMode {
        match self.params.mode {
            ClockModeParam::Lockstep => v1::ClockMode::Lockstep,
            ClockModeParam::Realtime => v1::ClockMode::Realtime,
        }
    }
    /// Realtime mode: missed deadlines so far.
    pub fn missed_deadlines(&self) -> u64 {
        self.missed
    }
    /// Count a missed deadline.
    pub fn count_missed_deadline(&mut self) {
        self.missed += 1;
    }
    /// True once a goal has been admitted.
    pub fn has_goals(&self) -> bool {
        !self.goal_step.is_empty()
    }
    /// Paused by a PAUSE command.
    pub fn user_paused(&self) -> bool {
        self.user_paused
    }
    /// Set by PAUSE / RESUME.
    pub fn set_user_pause(&mut self, paused: bool) {
        self.user_paused = paused;
    }
    /// A STOP command arrived.
    pub fn request_stop(&mut self) {
        self.stop = true;
    }
    /// True after a STOP command.
    pub fn stop_requested(&self) -> bool {
        self.stop
    }

    /// The JointState of the current step (marks it published: goals arriving from now on are
    /// admitted at a later step).
    pub fn state_message(&mut self, header: v1::Header) -> v1::JointState {
        self.published = Some(self.step);
        let admitted = self.by_step.get(&self.step).cloned().unwrap_or_default();
        let mut msg = crate::state_message(
            &self.model,
            header,
            self.step,
            self.t(),
            &self.state,
            admitted,
        );
        msg.applied_tau = self
            .applied
            .map(|t| t.iter().copied().collect())
            .unwrap_or_default();
        msg
    }

    /// Admit a goal: checks its fields and that a planner of its name is alive (`alive` holds
    /// the live liveliness keys of planners), and picks its step.
    pub fn admit(&mut self, goal: &v1::Goal, alive: &[String]) -> Result<Admission, String> {
        check::goal(goal).map_err(|e| format!("goal refused: {e}"))?;
        if self.goal_step.contains_key(&goal.id) {
            return Err(format!(
                "goal refused: Goal.id = {} was already used in this run",
                goal.id
            ));
        }
        let planner = if goal.planner.is_empty() {
            "default"
        } else {
            goal.planner.as_str()
        };
        let key = format!("{}{}", self.planner_alive_prefix, planner);
        if !alive.contains(&key) {
            return Err(format!(
                "goal {} refused: Goal.planner = {planner:?} names no live planner (no liveliness token {key})",
                goal.id
            ));
        }
        let next = self.published.map_or(0, |p| p + 1);
        let dt = self.params.dt;
        let (step, late_by) = match goal.start_time {
            None => (next, None),
            Some(start) => {
                let max_t = self.params.max_steps as f64 * dt;
                if start > max_t {
                    return Err(format!(
                        "goal {} refused: Goal.start_time = {start} s is beyond the run's end (max_steps · dt = {max_t} s)",
                        goal.id
                    ));
                }
                // The first step at or after start_time (a hair of slack for start = k·dt).
                let wanted = ((start / dt) - 1e-9).ceil().max(0.0) as u64;
                if wanted >= next {
                    (wanted, None)
                } else {
                    (next, Some((next - wanted) as f64 * dt))
                }
            }
        };
        self.goal_step.insert(goal.id, step);
        self.by_step.entry(step).or_default().push(goal.id);
        self.goal_msgs.insert(goal.id, goal.clone());
        Ok(Admission {
            step,
            t: step as f64 * dt,
            late_by,
        })
    }

    /// The Goal messages of `ids` (admitted goals), in that order.
    pub fn admitted_goal_messages(&self, ids: &[u64]) -> Vec<v1::Goal> {
        ids.iter()
            .filter_map(|id| self.goal_msgs.get(id).cloned())
            .collect()
    }

    /// Record a planner's answer (its end time, or its rejection).
    pub fn record_plan(&mut self, plan: &v1::PlanResult) -> Result<(), String> {
        if !self.goal_step.contains_key(&plan.goal_id) {
            return Err(format!(
                "PlanResult.goal_id = {} is not a goal admitted by this plant",
                plan.goal_id
            ));
        }
        let info = match &plan.outcome {
            Some(v1::plan_result::Outcome::Trajectory(tr)) => {
                let mut end = f64::NEG_INFINITY;
                for (i, s) in tr.segments.iter().enumerate() {
                    let e = s.t0 + s.duration;
                    if !e.is_finite() || s.duration < 0.0 {
                        return Err(format!(
                            "PlanResult.trajectory.segments[{i}]: t0 = {}, duration = {} must be finite with duration >= 0",
                            s.t0, s.duration
                        ));
                    }
                    end = end.max(e);
                }
                if tr.segments.is_empty() {
                    return Err("PlanResult.trajectory.segments is empty".into());
                }
                PlanInfo::Accepted { end_time: end }
            }
            Some(v1::plan_result::Outcome::Rejected(r)) => PlanInfo::Rejected {
                reason: format!("{} ({})", r.reason, r.code),
            },
            None => return Err("PlanResult.outcome is missing".into()),
        };
        self.plans.insert(plan.goal_id, info);
        Ok(())
    }

    /// An admitted goal (at or before the current step) whose plan is not known yet.
    pub fn missing_plan(&self) -> Option<u64> {
        self.goal_step
            .iter()
            .find(|(id, s)| **s <= self.step && !self.plans.contains_key(id))
            .map(|(id, _)| *id)
    }

    /// The latest goal admitted at or before the current step.
    fn latest_goal(&self) -> Option<u64> {
        self.by_step
            .range(..=self.step)
            .next_back()
            .and_then(|(_, ids)| ids.last().copied())
    }

    /// The end-of-run test (for `stop_at_rest`): `Some((success, reason))` when the latest
    /// admitted goal was rejected, or when its path has ended and the arm is at rest.
    pub fn finished(&self) -> Option<(bool, String)> {
        let id = self.latest_goal()?;
        match self.plans.get(&id)? {
            PlanInfo::Rejected { reason } => Some((
                false,
                format!("goal {id} was rejected by the planner: {reason}"),
            )),
            PlanInfo::Accepted { end_time } => {
                let t = self.t();
                let vmax = self.state.qd.amax();
                if t + 1e-12 >= *end_time && vmax <= self.params.rest_velocity {
                    Some((
                        true,
                        format!(
                            "goal {id} reached: at rest at step {} (t = {t:.6} s, max |qd| = {vmax:.3e} <= rest_velocity = {})",
                            self.step, self.params.rest_velocity
                        ),
                    ))
                } else {
                    None
                }
            }
        }
    }

    /// The safe hold at the current state: gravity compensation plus a brake that decelerates
    /// every coordinate at `hold_deceleration` (tau = G + V − M · rate · qd).
    pub fn hold_torque(&self) -> Vector4<f64> {
        let s = &self.state;
        let t = dynamics::terms(&self.model, &s.q, &s.qd);
        t.gravity + t.velocity - t.mass_matrix * (s.qd * self.params.hold_deceleration)
    }

    /// Judge a torque command received while waiting for the current step.
    pub fn check_torque(&self, cmd: &v1::TorqueCommand) -> TorqueVerdict {
        if cmd.step != self.step {
            return TorqueVerdict::Ignore;
        }
        let tau = match check::joints("TorqueCommand.tau", &cmd.tau) {
            Ok(t) => t,
            Err(e) => {
                return TorqueVerdict::Refuse(
                    format!("step {}: {e}", self.step),
                    self.hold_torque(),
                )
            }
        };
        let effort = &self.model.limits().effort;
        for i in 0..NDOF {
            let bound = self.params.torque_bound_factor * effort[i];
            if tau[i].abs() > bound {
                return TorqueVerdict::Refuse(
                    format!(
                        "step {}: TorqueCommand.tau[{i}] ({}) = {} is absurd: beyond ±{bound} (torque_bound_factor {} × effort limit {})",
                        self.step, JOINT_NAMES[i], tau[i], self.params.torque_bound_factor, effort[i]
                    ),
                    self.hold_torque(),
                );
            }
        }
        TorqueVerdict::Accept(Vector4::from(tau))
    }

    /// Integrate the current step under `tau` (held over the step) and move to the next.
    pub fn advance(&mut self, tau: &Vector4<f64>) -> Result<(), dynamics::DynamicsError> {
        self.state = plant_step(
            &self.model,
            &self.stops,
            &self.state,
            tau,
            self.params.dt,
            self.params.substeps,
        )?;
        self.applied = Some(*tau);
        self.step += 1;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn clock() -> Clock {
        Clock::new(
            Model::default(),
            Params::default(),
            &Topics::new("t").expect("topics"),
        )
    }
    fn goal(id: u64, start: Option<f64>) -> v1::Goal {
        v1::Goal {
            header: Some(wmra_proto::header("test")),
            id,
            target: Some(check::to_vec3([0.2, 0.2, 0.2])),
            start_time: start,
            ..Default::default()
        }
    }
    const ALIVE: &str = "wmra/t/alive/planner/default";

    #[test]
    fn goals_are_admitted_at_the_right_step() {
        let mut c = clock();
        let alive = vec![ALIVE.to_string()];
        let a = c.admit(&goal(1, Some(0.0)), &alive).expect("admitted");
        assert_eq!((a.step, a.late_by), (0, None));
        let _ = c.state_message(wmra_proto::header("p"));
        // Step 0 is published: a goal for t = 0 is now late, admitted at step 1.
        let a = c.admit(&goal(2, Some(0.0)), &alive).expect("admitted");
        assert_eq!(a.step, 1);
        assert!(a.late_by.is_some());
        let a = c.admit(&goal(3, Some(0.5)), &alive).expect("admitted");
        assert_eq!(a.step, 500);
        let a = c.admit(&goal(4, None), &alive).expect("admitted");
        assert_eq!(a.step, 1);
        assert!(c.admit(&goal(4, None), &alive).is_err(), "duplicate id");
        let e = c.admit(&goal(5, None), &[]).expect_err("no planner");
        assert!(e.contains("Goal.planner"), "{e}");
        let mut bad = goal(6, None);
        bad.target = None;
        assert!(c
            .admit(&bad, &alive)
            .expect_err("no target")
            .contains("Goal.target"));
    }

    #[test]
    fn torque_checks() {
        let c = clock();
        let ok = v1::TorqueCommand {
            step: 0,
            tau: vec![0.0, 0.1, 0.2, 0.0],
            ..Default::default()
        };
        assert!(matches!(c.check_torque(&ok), TorqueVerdict::Accept(_)));
        let stale = v1::TorqueCommand {
            step: 3,
            ..ok.clone()
        };
        assert_eq!(c.check_torque(&stale), TorqueVerdict::Ignore);
        let nan = v1::TorqueCommand {
            tau: vec![f64::NAN, 0.0, 0.0, 0.0],
            ..ok.clone()
        };
        match c.check_torque(&nan) {
            TorqueVerdict::Refuse(r, hold) => {
                assert!(r.contains("TorqueCommand.tau[0]"), "{r}");
                assert!(hold.iter().all(|x| x.is_finite()));
            }
            v => panic!("{v:?}"),
        }
        let absurd = v1::TorqueCommand {
            tau: vec![0.0, 1e6, 0.0, 0.0],
            ..ok
        };
        match c.check_torque(&absurd) {
            TorqueVerdict::Refuse(r, _) => {
                assert!(r.contains("tau[1] (theta2)") && r.contains("±100"), "{r}")
            }
            v => panic!("{v:?}"),
        }
    }

    #[test]
    fn states_carry_the_torque_applied_over_the_previous_step() {
        let mut c = clock();
        assert!(c
            .state_message(wmra_proto::header("p"))
            .applied_tau
            .is_empty());
        let tau = c.hold_torque();
        c.advance(&tau).expect("step");
        let msg = c.state_message(wmra_proto::header("p"));
        assert_eq!(msg.step, 1);
        assert_eq!(msg.applied_tau, tau.iter().copied().collect::<Vec<_>>());
    }

    #[test]
    fn the_safe_hold_holds_a_resting_arm() {
        let mut c = clock();
        let q0 = c.state().q;
        for _ in 0..1000 {
            let tau = c.hold_torque();
            c.advance(&tau).expect("step");
        }
        approx::assert_abs_diff_eq!(c.state().q, q0, epsilon = 1e-9);
    }

    #[test]
    fn end_of_run_needs_the_plan_and_rest() {
        let mut c = clock();
        let alive = vec![ALIVE.to_string()];
        c.admit(&goal(1, Some(0.0)), &alive).expect("admitted");
        assert_eq!(c.missing_plan(), Some(1));
        assert_eq!(c.finished(), None);
        let plan = v1::PlanResult {
            goal_id: 1,
            step: 0,
            outcome: Some(v1::plan_result::Outcome::Trajectory(v1::Trajectory {
                segments: vec![v1::Segment {
                    t0: 0.0,
                    duration: 0.002,
                    joints: vec![],
                }],
                target_q: vec![],
            })),
            ..Default::default()
        };
        c.record_plan(&plan).expect("recorded");
        assert_eq!(c.missing_plan(), None);
        assert_eq!(c.finished(), None, "path not over at t = 0");
        let hold = c.hold_torque();
        c.advance(&hold).expect("step");
        c.advance(&hold).expect("step");
        let (ok, why) = c.finished().expect("over and at rest");
        assert!(ok, "{why}");

        let mut c = clock();
        c.admit(&goal(1, Some(0.0)), &alive).expect("admitted");
        let rej = v1::PlanResult {
            goal_id: 1,
            outcome: Some(v1::plan_result::Outcome::Rejected(v1::Rejection {
                code: "out_of_reach".into(),
                reason: "too far by 0.2 m".into(),
            })),
            ..Default::default()
        };
        c.record_plan(&rej).expect("recorded");
        let (ok, why) = c.finished().expect("rejected ends the run");
        assert!(!ok && why.contains("too far by 0.2 m"), "{why}");
        assert!(c
            .record_plan(&v1::PlanResult {
                goal_id: 77,
                ..Default::default()
            })
            .is_err());
    }
}
