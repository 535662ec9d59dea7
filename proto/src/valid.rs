//! The one definition of a valid message. Every service (plant, planner, dynamics, bridge, the
//! CLI) checks what it receives with these functions and nothing else, so that two sides can
//! never disagree about a message: what one refuses, every other refuses too. Each function
//! returns the message's content as model types, or a [`FieldError`] naming the field and the
//! bound. Every limit here is also written in `proto/wmra/v1/wmra.proto` beside its field (a
//! test holds the two together).

use nalgebra::Vector5;

use crate::check::{self, FieldError};
use crate::topics::validate_name;
use crate::v1;

/// The planner that answers a goal whose `planner` field is empty.
pub const DEFAULT_PLANNER: &str = "default";

/// Longest `Rejection.code`, characters.
pub const MAX_REJECTION_CODE: usize = 64;
/// Longest `Rejection.reason`, characters.
pub const MAX_REJECTION_REASON: usize = 4096;

/// The planner a goal's `planner` field designates (empty: [`DEFAULT_PLANNER`]).
pub fn effective_planner(name: &str) -> &str {
    if name.is_empty() {
        DEFAULT_PLANNER
    } else {
        name
    }
}

/// A valid Goal's content.
#[derive(Debug, Clone, PartialEq)]
pub struct GoalView {
    /// Goal id (non-zero).
    pub id: u64,
    /// Tool target, frame 0, m.
    pub target: [f64; 3],
    /// The planner that answers it ([`effective_planner`]).
    pub planner: String,
}

/// Check a goal's own fields (not its reachability, which is the planner's job): see
/// [`check::goal`] for the bounds, and `Goal.planner` empty or a valid name.
pub fn goal(g: &v1::Goal) -> Result<GoalView, FieldError> {
    let target = check::goal(g)?;
    let planner = effective_planner(&g.planner);
    if validate_name(planner).is_err() {
        return Err(FieldError::new(
            "Goal.planner",
            format!("is {planner:?}, must be empty or 1..=64 characters of [A-Za-z0-9_-]"),
        ));
    }
    Ok(GoalView {
        id: g.id,
        target,
        planner: planner.to_string(),
    })
}

/// A valid JointState's content.
#[derive(Debug, Clone, PartialEq)]
pub struct StateView {
    /// Run generation (`header.epoch`).
    pub epoch: u64,
    /// Step.
    pub step: u64,
    /// Sim time, s.
    pub t: f64,
    /// Joint position.
    pub q: Vector5<f64>,
    /// Joint velocity.
    pub qd: Vector5<f64>,
    /// Tool position, when sent.
    pub tool: Option<[f64; 3]>,
    /// Goals admitted at this step: (goal id, planner).
    pub admitted: Vec<(u64, String)>,
    /// Torque held over the previous step, when sent.
    pub applied_tau: Option<Vector5<f64>>,
    /// The latest goal admitted so far: (goal id, planner, admission step).
    pub latest: Option<(u64, std::sync::Arc<str>, u64)>,
}

/// The first `dof` entries of `v` (a message's joint vector).
fn entries(v: &Vector5<f64>, dof: usize) -> Vec<f64> {
    v.as_slice()[..dof.min(5)].to_vec()
}

impl StateView {
    /// The JointState that says this (`dof` entries per joint vector): what
    /// [`joint_state`] reads back to an equal view, bit for bit.
    pub fn to_message(&self, header: v1::Header, dof: usize) -> v1::JointState {
        v1::JointState {
            header: Some(header),
            step: self.step,
            t: self.t,
            q: entries(&self.q, dof),
            qd: entries(&self.qd, dof),
            tool: self.tool.map(check::to_vec3),
            admitted_goals: self
                .admitted
                .iter()
                .map(|(goal_id, planner)| v1::AdmittedGoal {
                    goal_id: *goal_id,
                    planner: planner.clone(),
                    step: self.step,
                })
                .collect(),
            applied_tau: self
                .applied_tau
                .map(|v| entries(&v, dof))
                .unwrap_or_default(),
            latest_goal: self
                .latest
                .as_ref()
                .map(|(goal_id, planner, step)| v1::AdmittedGoal {
                    goal_id: *goal_id,
                    planner: planner.to_string(),
                    step: *step,
                }),
        }
    }
}

fn time(field: &str, t: f64) -> Result<f64, FieldError> {
    let t = check::finite(field, t)?;
    if t < 0.0 {
        return Err(FieldError::new(field, format!("is {t} s, must be >= 0")));
    }
    Ok(t)
}

fn opt_joints(field: &str, v: &[f64], dof: usize) -> Result<Option<Vector5<f64>>, FieldError> {
    if v.is_empty() {
        Ok(None)
    } else {
        check::joints(field, v, dof).map(Some)
    }
}

/// Check a JointState: `t` finite and >= 0, `q` and `qd` `dof` finite entries, `tool` absent or
/// finite, `applied_tau` empty or `dof` finite entries, admitted goals with non-zero ids and valid
/// planner names.
pub fn joint_state(s: &v1::JointState, dof: usize) -> Result<StateView, FieldError> {
    let t = time("JointState.t", s.t)?;
    let q = check::joints("JointState.q", &s.q, dof)?;
    let qd = check::joints("JointState.qd", &s.qd, dof)?;
    let tool = match &s.tool {
        Some(v) => Some(check::vec3("JointState.tool", Some(v))?),
        None => None,
    };
    let applied_tau = opt_joints("JointState.applied_tau", &s.applied_tau, dof)?;
    let mut admitted = Vec::with_capacity(s.admitted_goals.len());
    for (i, a) in s.admitted_goals.iter().enumerate() {
        if a.goal_id == 0 {
            return Err(FieldError::new(
                format!("JointState.admitted_goals[{i}].goal_id"),
                "is 0, must be non-zero",
            ));
        }
        if validate_name(&a.planner).is_err() {
            return Err(FieldError::new(
                format!("JointState.admitted_goals[{i}].planner"),
                format!(
                    "is {:?}, must be 1..=64 characters of [A-Za-z0-9_-]",
                    a.planner
                ),
            ));
        }
        admitted.push((a.goal_id, a.planner.clone()));
    }
    let latest = match &s.latest_goal {
        None => None,
        Some(a) => {
            if a.goal_id == 0 {
                return Err(FieldError::new(
                    "JointState.latest_goal.goal_id",
                    "is 0, must be non-zero",
                ));
            }
            if validate_name(&a.planner).is_err() {
                return Err(FieldError::new(
                    "JointState.latest_goal.planner",
                    format!(
                        "is {:?}, must be 1..=64 characters of [A-Za-z0-9_-]",
                        a.planner
                    ),
                ));
            }
            if a.step > s.step {
                return Err(FieldError::new(
                    "JointState.latest_goal.step",
                    format!("is {}, must be <= JointState.step = {}", a.step, s.step),
                ));
            }
            Some((a.goal_id, a.planner.as_str().into(), a.step))
        }
    };
    Ok(StateView {
        epoch: crate::epoch_of(s),
        step: s.step,
        t,
        q,
        qd,
        tool,
        admitted,
        applied_tau,
        latest,
    })
}

/// A valid Admission's content.
#[derive(Debug, Clone, PartialEq)]
pub struct AdmissionView {
    /// Run generation (`header.epoch`).
    pub epoch: u64,
    /// Admitting step.
    pub step: u64,
    /// Its sim time, s.
    pub t: f64,
    /// Joint position at `step`.
    pub q: Vector5<f64>,
    /// Joint velocity at `step`.
    pub qd: Vector5<f64>,
    /// The goal (valid).
    pub goal: v1::Goal,
    /// Its checked content.
    pub view: GoalView,
}

/// Check an Admission: `t` finite and >= 0, `q`, `qd` `dof` finite entries, `goal` present and
/// valid ([`goal`]).
pub fn admission(a: &v1::Admission, dof: usize) -> Result<AdmissionView, FieldError> {
    let t = time("Admission.t", a.t)?;
    let q = check::joints("Admission.q", &a.q, dof)?;
    let qd = check::joints("Admission.qd", &a.qd, dof)?;
    let g = a
        .goal
        .as_ref()
        .ok_or_else(|| FieldError::new("Admission.goal", "is missing"))?;
    let view = goal(g).map_err(|e| {
        let rest = e.field.strip_prefix("Goal").unwrap_or(&e.field);
        FieldError::new(format!("Admission.goal{rest}"), e.problem)
    })?;
    Ok(AdmissionView {
        epoch: crate::epoch_of(a),
        step: a.step,
        t,
        q,
        qd,
        goal: g.clone(),
        view,
    })
}

/// Check a Rejection at `field`: its code and reason as `(code, reason)`.
pub fn rejection(field: &str, r: &v1::Rejection) -> Result<(String, String), FieldError> {
    if r.code.is_empty() || r.code.chars().count() > MAX_REJECTION_CODE {
        return Err(FieldError::new(
            format!("{field}.code"),
            format!(
                "has {} characters, must have 1..={MAX_REJECTION_CODE}",
                r.code.chars().count()
            ),
        ));
    }
    if r.reason.chars().count() > MAX_REJECTION_REASON {
        return Err(FieldError::new(
            format!("{field}.reason"),
            format!(
                "has {} characters, at most {MAX_REJECTION_REASON}",
                r.reason.chars().count()
            ),
        ));
    }
    Ok((r.code.clone(), r.reason.clone()))
}

/// The planner name of a `planner/<name>` source.
pub fn planner_of_source(source: &str) -> Option<String> {
    crate::instance_of(source, crate::topics::service::PLANNER).map(str::to_string)
}

/// A valid TorqueCommand's content.
#[derive(Debug, Clone, PartialEq)]
pub struct TorqueView {
    /// Run generation (`header.epoch`).
    pub epoch: u64,
    /// The step it answers.
    pub step: u64,
    /// The command.
    pub tau: Vector5<f64>,
    /// Feed-forward part, when sent.
    pub feedforward: Option<Vector5<f64>>,
    /// Feedback part, when sent.
    pub feedback: Option<Vector5<f64>>,
    /// Reference position, when sent.
    pub q_ref: Option<Vector5<f64>>,
    /// Reference velocity, when sent.
    pub qd_ref: Option<Vector5<f64>>,
    /// Goal tracked (0: holding).
    pub goal_id: u64,
    /// End of the tracked trajectory.
    pub reference_end_t: Option<f64>,
    /// Latest goal admitted at or before `step` (0: none).
    pub latest_goal_id: u64,
    /// Its rejection (code, reason), when it was rejected.
    pub latest_goal_rejected: Option<(String, String)>,
    /// The latest goal's trajectory has ended at `step`.
    pub reference_done: bool,
}

impl TorqueView {
    /// The TorqueCommand that says this (`dof` entries per joint vector): what
    /// [`torque_command`] reads back to an equal view, bit for bit.
    pub fn to_message(&self, header: v1::Header, dof: usize) -> v1::TorqueCommand {
        let opt = |v: &Option<Vector5<f64>>| v.map(|v| entries(&v, dof)).unwrap_or_default();
        v1::TorqueCommand {
            header: Some(header),
            step: self.step,
            tau: entries(&self.tau, dof),
            feedforward: opt(&self.feedforward),
            feedback: opt(&self.feedback),
            q_ref: opt(&self.q_ref),
            qd_ref: opt(&self.qd_ref),
            goal_id: self.goal_id,
            reference_end_t: self.reference_end_t,
            latest_goal_id: self.latest_goal_id,
            latest_goal_rejected: self.latest_goal_rejected.as_ref().map(|(code, reason)| {
                v1::Rejection {
                    code: code.clone(),
                    reason: reason.clone(),
                }
            }),
            reference_done: self.reference_done,
        }
    }
}

/// Check a TorqueCommand: `tau` `dof` finite entries; `feedforward`, `feedback`, `q_ref`,
/// `qd_ref` empty or `dof` finite entries; `reference_end_t` absent or finite; a rejection as in
/// a PlanResult's (`wmra_wire::plan_result`), only with a non-zero `latest_goal_id`.
pub fn torque_command(c: &v1::TorqueCommand, dof: usize) -> Result<TorqueView, FieldError> {
    let tau = check::joints("TorqueCommand.tau", &c.tau, dof)?;
    let reference_end_t = match c.reference_end_t {
        Some(t) => Some(check::finite("TorqueCommand.reference_end_t", t)?),
        None => None,
    };
    let latest_goal_rejected = match &c.latest_goal_rejected {
        Some(r) => {
            if c.latest_goal_id == 0 {
                return Err(FieldError::new(
                    "TorqueCommand.latest_goal_rejected",
                    "is set while latest_goal_id is 0",
                ));
            }
            Some(rejection("TorqueCommand.latest_goal_rejected", r)?)
        }
        None => None,
    };
    Ok(TorqueView {
        epoch: crate::epoch_of(c),
        step: c.step,
        tau,
        feedforward: opt_joints("TorqueCommand.feedforward", &c.feedforward, dof)?,
        feedback: opt_joints("TorqueCommand.feedback", &c.feedback, dof)?,
        q_ref: opt_joints("TorqueCommand.q_ref", &c.q_ref, dof)?,
        qd_ref: opt_joints("TorqueCommand.qd_ref", &c.qd_ref, dof)?,
        goal_id: c.goal_id,
        reference_end_t,
        latest_goal_id: c.latest_goal_id,
        latest_goal_rejected,
        reference_done: c.reference_done,
    })
}

/// Most steps in one [`v1::StateHistory`] reply.
pub const MAX_HISTORY_STEPS: usize = 4096;

/// A valid StateHistory's content: each step's state and the torque held over it (when known).
#[derive(Debug, Clone, PartialEq)]
pub struct HistoryView {
    /// Run generation (`header.epoch`).
    pub epoch: u64,
    /// The oldest step the plant still holds.
    pub oldest: u64,
    /// The steps, in order, each checked as a JointState, with its torque.
    pub steps: Vec<(v1::JointState, StateView, Option<Vector5<f64>>)>,
    /// The run's FINISHED status, when it is over.
    pub finished: Option<v1::ClockStatus>,
}

/// Check a StateHistory: at most [`MAX_HISTORY_STEPS`] steps, each state valid (as
/// [`joint_state`]) and of the history's epoch, steps strictly increasing and not before
/// `oldest`, each `tau` empty or `dof` finite entries; `finished` of phase FINISHED.
pub fn state_history(h: &v1::StateHistory, dof: usize) -> Result<HistoryView, FieldError> {
    if h.steps.len() > MAX_HISTORY_STEPS {
        return Err(FieldError::new(
            "StateHistory.steps",
            format!("has {} entries, at most {MAX_HISTORY_STEPS}", h.steps.len()),
        ));
    }
    let epoch = crate::epoch_of(h);
    let mut steps = Vec::with_capacity(h.steps.len());
    let mut prev: Option<u64> = None;
    for (i, p) in h.steps.iter().enumerate() {
        let Some(s) = &p.state else {
            return Err(FieldError::new(
                format!("StateHistory.steps[{i}].state"),
                "is missing",
            ));
        };
        let v = joint_state(s, dof).map_err(|e| {
            FieldError::new(format!("StateHistory.steps[{i}].state"), e.to_string())
        })?;
        if v.epoch != epoch {
            return Err(FieldError::new(
                format!("StateHistory.steps[{i}].state.header.epoch"),
                format!("is {}, must be the history's {epoch}", v.epoch),
            ));
        }
        if v.step < h.oldest || prev.is_some_and(|k| v.step <= k) {
            return Err(FieldError::new(
                format!("StateHistory.steps[{i}].state.step"),
                format!(
                    "is {}, must be >= oldest = {} and above the previous step",
                    v.step, h.oldest
                ),
            ));
        }
        prev = Some(v.step);
        let tau = opt_joints(&format!("StateHistory.steps[{i}].tau"), &p.tau, dof)?;
        steps.push((s.clone(), v, tau));
    }
    if let Some(f) = &h.finished {
        if f.phase != v1::ClockPhase::Finished as i32 {
            return Err(FieldError::new(
                "StateHistory.finished.phase",
                format!("is {}, must be FINISHED (3)", f.phase),
            ));
        }
        final_tau(f, dof).map_err(|e| FieldError::new("StateHistory.finished", e.to_string()))?;
    }
    Ok(HistoryView {
        epoch,
        oldest: h.oldest,
        steps,
        finished: h.finished.clone(),
    })
}

/// The last step's torque of a ClockStatus (`final_tau`): empty, or `dof` finite entries in
/// a FINISHED status.
pub fn final_tau(c: &v1::ClockStatus, dof: usize) -> Result<Option<Vector5<f64>>, FieldError> {
    if !c.final_tau.is_empty() && c.phase != v1::ClockPhase::Finished as i32 {
        return Err(FieldError::new(
            "ClockStatus.final_tau",
            format!(
                "has {} entries, must be empty outside FINISHED",
                c.final_tau.len()
            ),
        ));
    }
    opt_joints("ClockStatus.final_tau", &c.final_tau, dof)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::check::to_vec3;

    #[test]
    fn final_tau_is_empty_or_the_dof_count_of_finite_entries_in_finished() {
        let mut c = v1::ClockStatus {
            phase: v1::ClockPhase::Finished as i32,
            final_tau: vec![1.0, 2.0, 3.0, 4.0],
            ..Default::default()
        };
        assert!(final_tau(&c, 4).expect("valid").is_some());
        assert_eq!(
            final_tau(&v1::ClockStatus::default(), 4).expect("empty"),
            None
        );
        for (bad, dof) in [(vec![1.0; 3], 4), (vec![f64::NAN; 4], 4), (vec![1.0; 4], 5)] {
            c.final_tau = bad;
            let e = final_tau(&c, dof).expect_err("refused");
            assert!(e.to_string().contains("ClockStatus.final_tau"), "{e}");
        }
        c.final_tau = vec![1.0; 4];
        c.phase = v1::ClockPhase::Running as i32;
        assert!(final_tau(&c, 4).is_err(), "only FINISHED carries it");
    }

    fn state() -> v1::JointState {
        v1::JointState {
            header: Some(crate::header_in("plant/main", 7)),
            step: 3,
            t: 0.003,
            q: vec![0.1, 0.2, 0.3, 0.4],
            qd: vec![0.0; 4],
            tool: Some(to_vec3([0.1, 0.2, 0.3])),
            admitted_goals: vec![v1::AdmittedGoal {
                goal_id: 1,
                planner: "default".into(),
                step: 3,
            }],
            applied_tau: vec![],
            latest_goal: None,
        }
    }

    #[test]
    fn states_are_checked_field_by_field() {
        let v = joint_state(&state(), 4).expect("valid");
        assert_eq!((v.epoch, v.step), (7, 3));
        assert_eq!(v.admitted, vec![(1, "default".to_string())]);
        assert_eq!(v.applied_tau, None);
        type Mutation = fn(&mut v1::JointState);
        let cases: [(Mutation, &str); 6] = [
            (|s| s.t = -1.0, "JointState.t"),
            (|s| s.q.pop().map(drop).unwrap_or(()), "JointState.q"),
            (|s| s.qd[2] = f64::NAN, "JointState.qd[2]"),
            (|s| s.applied_tau = vec![0.0; 3], "JointState.applied_tau"),
            (
                |s| s.admitted_goals[0].goal_id = 0,
                "JointState.admitted_goals[0].goal_id",
            ),
            (
                |s| s.admitted_goals[0].planner = "a/b".into(),
                "JointState.admitted_goals[0].planner",
            ),
        ];
        for (mutate, field) in cases {
            let mut s = state();
            mutate(&mut s);
            assert_eq!(joint_state(&s, 4).expect_err(field).field, field);
        }
    }

    #[test]
    fn goals_name_their_planner() {
        let mut g = v1::Goal {
            id: 4,
            target: Some(to_vec3([0.2, 0.2, 0.2])),
            ..Default::default()
        };
        assert_eq!(goal(&g).expect("valid").planner, "default");
        g.planner = "line".into();
        assert_eq!(goal(&g).expect("valid").planner, "line");
        g.planner = "no such/planner".into();
        assert_eq!(goal(&g).expect_err("bad name").field, "Goal.planner");
        let a = v1::Admission {
            header: None,
            step: 1,
            t: 0.001,
            q: vec![0.0; 4],
            qd: vec![0.0; 4],
            goal: Some(g),
        };
        assert_eq!(
            admission(&a, 4).expect_err("bad").field,
            "Admission.goal.planner"
        );
    }

    #[test]
    fn views_say_what_their_messages_say() {
        let h = crate::header_in("plant/main", 4);
        let state = v1::JointState {
            header: Some(h.clone()),
            step: 7,
            t: 0.007,
            q: vec![0.1, -0.2, 0.3, 0.04],
            qd: vec![1e-3, 2e-3, -3e-3, 4e-3],
            tool: Some(check::to_vec3([0.2, 0.3, 0.25])),
            admitted_goals: vec![v1::AdmittedGoal {
                goal_id: 3,
                planner: "default".into(),
                step: 7,
            }],
            applied_tau: vec![0.5, 0.6, 0.7, 0.8],
            latest_goal: Some(v1::AdmittedGoal {
                goal_id: 3,
                planner: "default".into(),
                step: 7,
            }),
        };
        let v = joint_state(&state, 4).expect("valid");
        assert_eq!(v.to_message(h.clone(), 4), state);
        let cmd = v1::TorqueCommand {
            header: Some(h.clone()),
            step: 7,
            tau: vec![1.0, 2.0, 3.0, 4.0, 5.0],
            feedforward: vec![0.1; 5],
            feedback: Vec::new(),
            q_ref: vec![0.2; 5],
            qd_ref: vec![0.3; 5],
            goal_id: 3,
            reference_end_t: Some(2.0),
            latest_goal_id: 3,
            latest_goal_rejected: Some(v1::Rejection {
                code: "x".into(),
                reason: "y".into(),
            }),
            reference_done: true,
        };
        let v = torque_command(&cmd, 5).expect("valid");
        assert_eq!(v.to_message(h, 5), cmd);
    }

    #[test]
    fn torque_commands() {
        let c = v1::TorqueCommand {
            tau: vec![0.0; 4],
            feedforward: vec![0.0; 2],
            ..Default::default()
        };
        assert_eq!(
            torque_command(&c, 4).expect_err("short part").field,
            "TorqueCommand.feedforward"
        );
        let c = v1::TorqueCommand {
            tau: vec![0.0; 4],
            latest_goal_rejected: Some(v1::Rejection {
                code: "x".into(),
                reason: String::new(),
            }),
            ..Default::default()
        };
        assert_eq!(
            torque_command(&c, 4).expect_err("no goal").field,
            "TorqueCommand.latest_goal_rejected"
        );
    }

    #[test]
    fn state_histories_are_checked_step_by_step() {
        let step = |k: u64| v1::PlantStep {
            state: Some(v1::JointState { step: k, ..state() }),
            tau: vec![0.5; 4],
        };
        let h = v1::StateHistory {
            header: Some(crate::header_in("plant/main", 7)),
            oldest: 3,
            steps: vec![step(3), step(4)],
            finished: None,
        };
        let v = state_history(&h, 4).expect("valid");
        assert_eq!((v.epoch, v.steps.len()), (7, 2));
        assert_eq!(v.steps[1].2, Some(Vector5::new(0.5, 0.5, 0.5, 0.5, 0.0)));
        for (mutate, field) in [
            (
                (|h: &mut v1::StateHistory| h.steps.swap(0, 1)) as fn(&mut v1::StateHistory),
                "StateHistory.steps[1].state.step",
            ),
            (|h| h.oldest = 4, "StateHistory.steps[0].state.step"),
            (
                |h| h.steps[1].tau = vec![f64::NAN; 4],
                "StateHistory.steps[1].tau[0]",
            ),
            (|h| h.steps[0].state = None, "StateHistory.steps[0].state"),
            (
                |h| h.header = Some(crate::header_in("plant/main", 8)),
                "StateHistory.steps[0].state.header.epoch",
            ),
            (
                |h| h.finished = Some(v1::ClockStatus::default()),
                "StateHistory.finished.phase",
            ),
        ] {
            let mut bad = h.clone();
            mutate(&mut bad);
            assert_eq!(state_history(&bad, 4).expect_err(field).field, field);
        }
    }

    /// Every limit the validators enforce is written in the .proto beside its field.
    #[test]
    fn the_proto_states_every_limit() {
        let text = include_str!("../wmra/v1/wmra.proto");
        let needles = [
            "> 0 (t0 + duration finite)".to_string(),
            "in (0, 3600]".to_string(),
            "at most 64".to_string(),
            "1..=64 characters of [A-Za-z0-9_-]".to_string(),
            format!("1..={MAX_REJECTION_CODE} characters"),
            format!("at most {MAX_REJECTION_REASON} characters"),
            "Joint target at the end: required, DOF finite entries".to_string(),
            "empty or DOF finite entries".to_string(),
            "exactly DOF entries, the model's DOF count".to_string(),
            "Exactly DOF polynomials".to_string(),
            format!("At most {MAX_HISTORY_STEPS} steps per reply"),
        ];
        for n in needles {
            assert!(text.contains(&n), "wmra.proto does not state {n:?}");
        }
    }
}
