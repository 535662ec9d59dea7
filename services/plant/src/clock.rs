//! The plant's bookkeeping, with no I/O: the state and step, goal admission, torque acceptance,
//! where the goals stand (as the torque stream says), and the end-of-run test. [`crate::run`]
//! drives it from the bus.

use std::collections::BTreeMap;

use wmra_model::chain::dynamics as chain_dynamics;
use wmra_model::chain::integrator::{plant_step, ChainEndStops, ChainState};
use wmra_model::chain::Chain;
use wmra_model::{dynamics, Vector4, Vector5};
use wmra_proto::{v1, valid};

use crate::checkpoint::{self, Checkpoint, SavedGoal, SavedStatus};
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

/// The end of a run once the path of the latest goal (`id`, tool `target` in frame 0) has ended:
/// `None` while the arm moves (some |qd_i| above `rest_velocity`); at rest, reached when the
/// tool is within `goal_tolerance` of the target, else missed (`success=false`). The plant and
/// the fused run decide by this one function.
pub fn at_rest(
    params: &Params,
    model: &Chain,
    state: &ChainState,
    id: u64,
    target: [f64; 3],
    step: u64,
    t: f64,
) -> Option<(bool, String)> {
    let vmax = state.qd.amax();
    if vmax > params.rest_velocity {
        return None;
    }
    let rest = format!(
        "at rest at step {step} (t = {t:.6} s, max |qd| = {vmax:.3e} <= rest_velocity = {})",
        params.rest_velocity
    );
    let d = (model.tool_position(&state.q) - wmra_model::Vector3::from(target)).norm();
    Some(if d <= params.goal_tolerance {
        (
            true,
            format!("goal {id} reached: {rest}, the tool {d:.3e} m from its target"),
        )
    } else {
        (
            false,
            format!(
                "goal {id} missed: {rest}, but the tool {d:.3e} m from its target > goal_tolerance = {} m",
                params.goal_tolerance
            ),
        )
    })
}

/// What the plant does with a received torque command.
#[derive(Debug, Clone, PartialEq)]
pub enum TorqueVerdict {
    /// Integrate with it (slots `0..dof`; slot 4 is 0 at 4 DOF).
    Accept(Vector5<f64>),
    /// Not for the current step (stale or duplicate): ignore it.
    Ignore,
    /// For the current step but invalid or absurd: refuse it (the reason names the field and the
    /// bound) and integrate with the given safe-hold torque instead.
    Refuse(String, Vector5<f64>),
}

/// Why a run ends after the torque of its current step ([`Clock::end_of_step`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum StepEnd {
    /// A STOP clock command was received: the run ends as asked (a success).
    Stopped,
    /// `stop_at_rest` and the latest goal was rejected, or reached and at rest
    /// ([`Clock::finished`]): `(success, reason)`.
    Finished(bool, String),
    /// The step is the last one `max_steps` allows.
    MaxSteps(String),
}

impl StepEnd {
    /// Whether the run succeeded, and why it ended, in words.
    pub fn verdict(&self) -> (bool, String) {
        match self {
            StepEnd::Stopped => (true, "stopped by a STOP command".to_string()),
            StepEnd::Finished(ok, why) => (*ok, why.clone()),
            StepEnd::MaxSteps(why) => (false, why.clone()),
        }
    }
}

/// Where the goals stand, as the last accepted TorqueCommand says.
#[derive(Debug, Clone, PartialEq, Default)]
struct GoalStatus {
    latest_goal_id: u64,
    rejected: Option<(String, String)>,
    reference_done: bool,
}

/// The plant's state and bookkeeping.
#[derive(Debug, Clone)]
pub struct Clock {
    model: Chain,
    params: Params,
    stops: ChainEndStops,
    epoch: u64,
    step: u64,
    state: ChainState,
    published: Option<u64>,
    /// Admission step of every admitted goal, and the goals of each step in admission order.
    goal_step: BTreeMap<u64, u64>,
    by_step: BTreeMap<u64, Vec<u64>>,
    /// The admitted goals as received (forwarded to planners with their admitting state) and
    /// the planner of each.
    goal_msgs: BTreeMap<u64, (v1::Goal, std::sync::Arc<str>)>,
    /// What the torque stream says of the goals.
    status: GoalStatus,
    /// Goals whose rejection was already reported.
    reported: std::collections::BTreeSet<u64>,
    missed: u64,
    /// The torque held over the last integrated step.
    applied: Option<Vector5<f64>>,
    user_paused: bool,
    stop: bool,
}

impl Clock {
    /// A clock on `model` at step 0 in the initial state of `params`
    /// ([`Params::initial_state`]), for run generation `epoch`. `params` are expected to
    /// validate against `model` ([`wmra_bus::ServiceParams::validate`]).
    pub fn new(model: Chain, params: Params, epoch: u64) -> Self {
        let state = params.initial_state(&model);
        Self {
            stops: params.end_stops(),
            model,
            params,
            epoch,
            step: 0,
            state,
            published: None,
            goal_step: BTreeMap::new(),
            by_step: BTreeMap::new(),
            goal_msgs: BTreeMap::new(),
            status: GoalStatus::default(),
            reported: std::collections::BTreeSet::new(),
            missed: 0,
            applied: None,
            user_paused: false,
            stop: false,
        }
    }

    /// The run generation.
    pub fn epoch(&self) -> u64 {
        self.epoch
    }

    /// Parameters.
    pub fn params(&self) -> &Params {
        &self.params
    }
    /// The chain it integrates.
    pub fn model(&self) -> &Chain {
        &self.model
    }
    /// The chain's DOF count: the entries of every joint vector on the wire.
    pub fn dof(&self) -> usize {
        self.model.dof()
    }
    /// Current step.
    pub fn step(&self) -> u64 {
        self.step
    }
    /// Sim time of the current step, `step · dt`.
    pub fn t(&self) -> f64 {
        self.step as f64 * self.params.dt
    }
    /// Current state (slot 4 is 0 at 4 DOF).
    pub fn state(&self) -> &ChainState {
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

    /// The state of the current step as the contract's view (marks it published: goals
    /// arriving from now on are admitted at a later step). Joint vectors hold `dof` entries,
    /// zero beyond, as [`wmra_proto::valid::joint_state`] reads them.
    pub fn state_view(&mut self) -> valid::StateView {
        self.published = Some(self.step);
        let dof = self.dof();
        let planner_of = |id: &u64| {
            self.goal_msgs
                .get(id)
                .map(|(_, p)| p.clone())
                .unwrap_or_else(|| "".into())
        };
        let admitted = self
            .by_step
            .get(&self.step)
            .map(|ids| {
                ids.iter()
                    .map(|id| (*id, planner_of(id).to_string()))
                    .collect()
            })
            .unwrap_or_default();
        let latest = self.latest_goal().map(|id| {
            let step = self.goal_step.get(&id).copied().unwrap_or(self.step);
            (id, planner_of(&id), step)
        });
        let tool = self.model.tool_position(&self.state.q);
        valid::StateView {
            epoch: self.epoch,
            step: self.step,
            t: self.t(),
            q: padded(&self.state.q, dof),
            qd: padded(&self.state.qd, dof),
            tool: Some([tool.x, tool.y, tool.z]),
            admitted,
            applied_tau: self.applied.map(|t| padded(&t, dof)),
            latest,
        }
    }

    /// The JointState of the current step ([`Clock::state_view`] as a message).
    pub fn state_message(&mut self, header: v1::Header) -> v1::JointState {
        let dof = self.dof();
        self.state_view().to_message(header, dof)
    }

    /// Check a goal's fields and that it is new: `Ok` gives the planner it needs alive.
    pub fn check_goal(&self, goal: &v1::Goal) -> Result<String, String> {
        let view = valid::goal(goal).map_err(|e| format!("goal refused: {e}"))?;
        if self.goal_step.contains_key(&goal.id) {
            return Err(format!(
                "goal refused: Goal.id = {} was already used in this run",
                goal.id
            ));
        }
        if let Some(start) = goal.start_time {
            let max_t = self.params.max_steps as f64 * self.params.dt;
            if start > max_t {
                return Err(format!(
                    "goal {} refused: Goal.start_time = {start} s is beyond the run's end (max_steps · dt = {max_t} s)",
                    goal.id
                ));
            }
        }
        Ok(view.planner)
    }

    /// Admit a goal whose planner is alive (after [`Clock::check_goal`]) and pick its step.
    pub fn admit(&mut self, goal: &v1::Goal) -> Result<Admission, String> {
        let planner = self.check_goal(goal)?;
        let next = self.published.map_or(0, |p| p + 1);
        let dt = self.params.dt;
        let (step, late_by) = match goal.start_time {
            None => (next, None),
            Some(start) => {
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
        self.goal_msgs
            .insert(goal.id, (goal.clone(), planner.into()));
        Ok(Admission {
            step,
            t: step as f64 * dt,
            late_by,
        })
    }

    /// The Admissions of the goals admitted at the current step, with their planners (sent
    /// before its JointState, and again whenever it is re-sent).
    pub fn admission_messages(&self, header: &v1::Header) -> Vec<(String, v1::Admission)> {
        let Some(ids) = self.by_step.get(&self.step) else {
            return Vec::new();
        };
        let dof = self.dof();
        ids.iter()
            .filter_map(|id| self.goal_msgs.get(id))
            .map(|(goal, planner)| {
                (
                    planner.to_string(),
                    v1::Admission {
                        header: Some(header.clone()),
                        step: self.step,
                        t: self.t(),
                        q: self.state.q.as_slice()[..dof].to_vec(),
                        qd: self.state.qd.as_slice()[..dof].to_vec(),
                        goal: Some(goal.clone()),
                    },
                )
            })
            .collect()
    }

    /// The latest goal admitted at or before the current step (greatest step, then id: the
    /// dynamics service's order).
    fn latest_goal(&self) -> Option<u64> {
        self.by_step
            .range(..=self.step)
            .next_back()
            .and_then(|(_, ids)| ids.iter().max().copied())
    }

    /// A rejection of the latest goal that the torque stream reported and that was not
    /// reported before: `(goal id, "reason (code)")`, once per goal.
    pub fn new_rejection(&mut self) -> Option<(u64, String)> {
        let id = self.status.latest_goal_id;
        let (code, reason) = self.status.rejected.as_ref()?;
        if id == 0 || !self.reported.insert(id) {
            return None;
        }
        Some((id, format!("{reason} ({code})")))
    }

    /// The rejection `(code, reason)` of the latest admitted goal, as the torque stream says.
    pub fn rejection_of_latest(&self) -> Option<(String, String)> {
        let id = self.latest_goal()?;
        (self.status.latest_goal_id == id)
            .then(|| self.status.rejected.clone())
            .flatten()
    }

    /// The end-of-run test (for `stop_at_rest`), from the last torque's goal status:
    /// `Some((success, reason))` when the latest admitted goal was rejected, or when its path
    /// has ended and the arm is at rest.
    pub fn finished(&self) -> Option<(bool, String)> {
        let id = self.latest_goal()?;
        if self.status.latest_goal_id != id {
            // The dynamics service has not heard of it yet.
            return None;
        }
        if let Some((code, reason)) = &self.status.rejected {
            return Some((false, format!("goal {id} was rejected: {reason} ({code})")));
        }
        if !self.status.reference_done {
            return None;
        }
        // Every admitted goal is kept with its (checked) target, restored ones too.
        let Some(v) = self.goal_msgs.get(&id).and_then(|(g, _)| g.target.as_ref()) else {
            return Some((
                false,
                format!("goal {id}: its target is not known to the plant"),
            ));
        };
        let target = [v.x, v.y, v.z];
        at_rest(
            &self.params,
            &self.model,
            &self.state,
            id,
            target,
            self.step,
            self.t(),
        )
    }

    /// The safe hold at the current state: gravity compensation plus a brake that decelerates
    /// every coordinate at `hold_deceleration` (tau = G + V − M · rate · qd).
    pub fn hold_torque(&self) -> Vector5<f64> {
        hold_torque(&self.model, self.params.hold_deceleration, &self.state)
    }

    /// Judge a torque command received while waiting for the current step (commands of other
    /// epochs or steps are ignored). An accepted command's goal status is kept for
    /// [`Clock::finished`].
    pub fn check_torque(&mut self, cmd: &v1::TorqueCommand) -> TorqueVerdict {
        if cmd.step != self.step || wmra_proto::epoch_of(cmd) != self.epoch {
            return TorqueVerdict::Ignore;
        }
        match valid::torque_command(cmd, self.dof()) {
            Ok(v) => self.check_torque_view(&v),
            Err(e) => TorqueVerdict::Refuse(format!("step {}: {e}", self.step), self.hold_torque()),
        }
    }

    /// [`Clock::check_torque`] of a command already read as the contract's view.
    pub fn check_torque_view(&mut self, view: &valid::TorqueView) -> TorqueVerdict {
        if view.step != self.step || view.epoch != self.epoch {
            return TorqueVerdict::Ignore;
        }
        let dof = self.dof();
        let tau = view.tau;
        let effort = self.model.effort_limits();
        let names = self.model.joint_names();
        for i in 0..dof {
            let bound = self.params.torque_bound_factor * effort[i];
            if tau[i].abs() > bound {
                return TorqueVerdict::Refuse(
                    format!(
                        "step {}: TorqueCommand.tau[{i}] ({}) = {} is absurd: beyond ±{bound} (torque_bound_factor {} × effort limit {})",
                        self.step, names[i], tau[i], self.params.torque_bound_factor, effort[i]
                    ),
                    self.hold_torque(),
                );
            }
        }
        self.status = GoalStatus {
            latest_goal_id: view.latest_goal_id,
            rejected: view.latest_goal_rejected.clone(),
            reference_done: view.reference_done,
        };
        TorqueVerdict::Accept(tau)
    }

    /// The checkpoint of this clock (run `run`): everything [`Clock::resume`] needs.
    pub fn checkpoint(&self, run: &str) -> Checkpoint {
        let goals = self
            .by_step
            .iter()
            .flat_map(|(step, ids)| ids.iter().map(move |id| (*step, *id)))
            .filter_map(|(step, id)| {
                self.goal_msgs.get(&id).map(|(g, planner)| SavedGoal {
                    id,
                    step,
                    planner: planner.to_string(),
                    goal: prost::Message::encode_to_vec(g),
                })
            })
            .collect();
        let dof = self.dof();
        let list = |v: &Vector5<f64>| v.iter().take(dof).copied().collect::<Vec<f64>>();
        Checkpoint {
            format: checkpoint::FORMAT,
            run: run.to_string(),
            epoch: self.epoch,
            step: self.step,
            published: self.published,
            q: list(&self.state.q),
            qd: list(&self.state.qd),
            applied: self.applied.as_ref().map(list),
            goals,
            status: SavedStatus {
                latest_goal_id: self.status.latest_goal_id,
                rejected: self.status.rejected.clone(),
                reference_done: self.status.reference_done,
            },
            reported: self.reported.iter().copied().collect(),
            missed_deadlines: self.missed,
            user_paused: self.user_paused,
            stop: self.stop,
            physics: checkpoint::physics(&self.model, &self.params),
        }
    }

    /// The clock a checkpoint describes (checked against the run and physics by the caller,
    /// [`Checkpoint::check`]). The error names the goal whose bytes do not decode, or the
    /// joint list without the model's `dof` entries.
    pub fn resume(model: Chain, params: Params, cp: &Checkpoint) -> Result<Self, String> {
        let dof = model.dof();
        let joints = |field: &str, v: &[f64]| {
            wmra_proto::check::joints(&format!("checkpoint {field}"), v, dof)
                .map_err(|e| e.to_string())
        };
        let mut c = Clock::new(model, params, cp.epoch);
        c.step = cp.step;
        c.published = cp.published;
        c.state = ChainState {
            q: joints("q", &cp.q)?,
            qd: joints("qd", &cp.qd)?,
        };
        c.applied = cp
            .applied
            .as_deref()
            .map(|a| joints("applied", a))
            .transpose()?;
        for g in &cp.goals {
            let goal: v1::Goal = prost::Message::decode(g.goal.as_slice())
                .map_err(|e| format!("checkpoint goals[id = {}].goal: {e}", g.id))?;
            c.goal_step.insert(g.id, g.step);
            c.by_step.entry(g.step).or_default().push(g.id);
            c.goal_msgs.insert(g.id, (goal, g.planner.as_str().into()));
        }
        c.status = GoalStatus {
            latest_goal_id: cp.status.latest_goal_id,
            rejected: cp.status.rejected.clone(),
            reference_done: cp.status.reference_done,
        };
        c.reported = cp.reported.iter().copied().collect();
        c.missed = cp.missed_deadlines;
        c.user_paused = cp.user_paused;
        c.stop = cp.stop;
        Ok(c)
    }

    /// The end-of-step test, after the current step's torque is known and before it is
    /// integrated: a STOP command, then (with `stop_at_rest`) [`Clock::finished`], then
    /// `max_steps`. `None`: integrate and go on.
    pub fn end_of_step(&self) -> Option<StepEnd> {
        if self.stop {
            return Some(StepEnd::Stopped);
        }
        if self.params.stop_at_rest {
            // The torque of this step says where the goals stand: nothing else to wait for.
            if let Some((success, reason)) = self.finished() {
                return Some(StepEnd::Finished(success, reason));
            }
        }
        if self.step >= self.params.max_steps {
            return Some(StepEnd::MaxSteps(format!(
                "max_steps = {} reached",
                self.params.max_steps
            )));
        }
        None
    }

    /// Integrate the current step under `tau` (held over the step) and move to the next.
    pub fn advance(&mut self, tau: &Vector5<f64>) -> Result<(), dynamics::DynamicsError> {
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

/// The first `dof` entries of `v`, zero beyond.
fn padded(v: &Vector5<f64>, dof: usize) -> Vector5<f64> {
    let mut out = Vector5::zeros();
    for i in 0..dof.min(5) {
        out[i] = v[i];
    }
    out
}

/// The safe hold at state `s` on `chain`: gravity compensation plus a brake that decelerates
/// every coordinate at `rate` (1/s): tau = G + V − M · rate · qd, slots `0..dof` (slot 4 is 0
/// at 4 DOF). On the straight track this is the 4-DOF closed forms' arithmetic, bit for bit.
pub fn hold_torque(chain: &Chain, rate: f64, s: &ChainState) -> Vector5<f64> {
    if chain.is_straight() {
        let v4 = |v: &Vector5<f64>| Vector4::new(v[0], v[1], v[2], v[3]);
        let (q, qd) = (v4(&s.q), v4(&s.qd));
        let t = dynamics::terms(chain.model(), &q, &qd);
        let h = t.gravity + t.velocity - t.mass_matrix * (qd * rate);
        return Vector5::new(h[0], h[1], h[2], h[3], 0.0);
    }
    let t = chain_dynamics::terms(chain, &s.q, &s.qd);
    let mut h = t.gravity + t.velocity - t.mass_matrix * (s.qd * rate);
    for x in h.iter_mut().skip(chain.dof()) {
        *x = 0.0;
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;
    use wmra_proto::check;

    fn clock() -> Clock {
        Clock::new(Chain::default(), Params::default(), 5)
    }
    fn goal(id: u64, start: Option<f64>) -> v1::Goal {
        v1::Goal {
            start_time: start,
            ..wmra_testkit::goal("test", id, [0.2, 0.2, 0.2])
        }
    }
    fn torque(c: &Clock, latest: u64, done: bool, rejected: Option<&str>) -> v1::TorqueCommand {
        v1::TorqueCommand {
            header: Some(wmra_proto::header_in("dynamics/main", 5)),
            step: c.step(),
            tau: c.hold_torque().iter().take(c.dof()).copied().collect(),
            latest_goal_id: latest,
            reference_done: done,
            latest_goal_rejected: rejected.map(|r| v1::Rejection {
                code: "out_of_reach".into(),
                reason: r.into(),
            }),
            ..Default::default()
        }
    }

    #[test]
    fn goals_are_admitted_at_the_right_step() {
        let mut c = clock();
        let a = c.admit(&goal(1, Some(0.0))).expect("admitted");
        assert_eq!((a.step, a.late_by), (0, None));
        let msg = c.state_message(wmra_proto::header_in("p", 5));
        assert_eq!(
            msg.admitted_goals,
            vec![v1::AdmittedGoal {
                goal_id: 1,
                planner: "default".into(),
                step: 0,
            }]
        );
        let adm = c.admission_messages(&wmra_proto::header_in("p", 5));
        assert_eq!(adm.len(), 1);
        assert_eq!(adm[0].0, "default");
        assert_eq!(adm[0].1.step, 0);
        assert_eq!(adm[0].1.goal.as_ref().map(|g| g.id), Some(1));
        // Step 0 is published: a goal for t = 0 is now late, admitted at step 1.
        let a = c.admit(&goal(2, Some(0.0))).expect("admitted");
        assert_eq!(a.step, 1);
        assert!(a.late_by.is_some());
        let a = c.admit(&goal(3, Some(0.5))).expect("admitted");
        assert_eq!(a.step, 500);
        let a = c.admit(&goal(4, None)).expect("admitted");
        assert_eq!(a.step, 1);
        assert!(c.admit(&goal(4, None)).is_err(), "duplicate id");
        let mut bad = goal(6, None);
        bad.target = None;
        assert!(c
            .check_goal(&bad)
            .expect_err("no target")
            .contains("Goal.target"));
        let mut named = goal(7, None);
        named.planner = "line".into();
        assert_eq!(c.check_goal(&named).expect("valid"), "line");
    }

    #[test]
    fn torque_checks() {
        let mut c = clock();
        let ok = v1::TorqueCommand {
            header: Some(wmra_proto::header_in("d", 5)),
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
        let other_run = v1::TorqueCommand {
            header: Some(wmra_proto::header_in("d", 4)),
            ..ok.clone()
        };
        assert_eq!(c.check_torque(&other_run), TorqueVerdict::Ignore);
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
        assert_eq!(
            msg.applied_tau,
            tau.iter().take(4).copied().collect::<Vec<_>>()
        );
    }

    #[test]
    fn a_clock_resumed_from_its_checkpoint_continues_bit_identically() {
        let mut a = clock();
        a.admit(&goal(1, Some(0.0))).expect("admitted");
        a.state_message(wmra_proto::header_in("p", 5));
        a.admit(&goal(2, Some(0.3))).expect("admitted");
        let mut cp = None;
        for k in 0..400u64 {
            if k == 150 {
                // Through JSON and back, as on disk.
                let text = serde_json::to_string(&a.checkpoint("r")).expect("json");
                cp = Some(
                    crate::checkpoint::Checkpoint::parse(&text, std::path::Path::new("x"))
                        .expect("parses"),
                );
            }
            a.state_message(wmra_proto::header_in("p", 5));
            let tau = a.hold_torque() + Vector5::new(0.01, -0.02, 0.03, 0.5, 0.0);
            a.advance(&tau).expect("step");
        }
        let cp = cp.expect("taken");
        let mut b = Clock::resume(Chain::default(), Params::default(), &cp).expect("resumes");
        assert_eq!((b.step(), b.epoch()), (150, 5));
        assert_eq!(
            b.checkpoint("r"),
            cp,
            "the checkpoint of the resumed clock is the same"
        );
        for _ in 150..400u64 {
            b.state_message(wmra_proto::header_in("p", 5));
            let tau = b.hold_torque() + Vector5::new(0.01, -0.02, 0.03, 0.5, 0.0);
            b.advance(&tau).expect("step");
        }
        let bits = |c: &Clock| {
            c.state()
                .q
                .iter()
                .chain(c.state().qd.iter())
                .map(|x| x.to_bits())
                .collect::<Vec<_>>()
        };
        assert_eq!(bits(&a), bits(&b));
        let h = wmra_proto::header_in("p", 5);
        assert_eq!(a.state_message(h.clone()), b.state_message(h.clone()));
        // Goal 2 (admitted at step 300) survived the checkpoint with its step and message.
        assert_eq!(a.checkpoint("r"), b.checkpoint("r"));
        assert!(b.check_goal(&goal(2, None)).is_err(), "goal 2 is known");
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
    fn the_end_of_run_comes_from_the_torque_stream() {
        let mut c = clock();
        // A goal at the tool's home position: reached once its path is over and at rest.
        let home = c.model.tool_position(&c.state.q);
        let mut g = goal(1, Some(0.0));
        g.target = Some(check::to_vec3([home.x, home.y, home.z + 0.9e-3]));
        c.admit(&g).expect("admitted");
        assert_eq!(c.finished(), None);
        // The dynamics service has not heard of goal 1 yet.
        let t = torque(&c, 0, false, None);
        assert!(matches!(c.check_torque(&t), TorqueVerdict::Accept(_)));
        assert_eq!(c.finished(), None);
        let t = torque(&c, 1, false, None);
        c.check_torque(&t);
        assert_eq!(c.finished(), None, "path not over");
        let t = torque(&c, 1, true, None);
        c.check_torque(&t);
        let (ok, why) = c.finished().expect("over and at rest");
        assert!(
            ok && why.contains("reached") && why.contains("9.000e-4 m"),
            "{why}"
        );

        // At rest 0.31 m from its target: missed, never reached.
        let mut c = clock();
        c.admit(&goal(1, Some(0.0))).expect("admitted");
        let t = torque(&c, 1, true, None);
        c.check_torque(&t);
        let (ok, why) = c.finished().expect("over and at rest");
        assert!(
            !ok && why.contains("goal 1 missed") && why.contains("goal_tolerance = 0.001 m"),
            "{why}"
        );
        // Within a wider tolerance it is reached.
        let wide = Params {
            goal_tolerance: 0.5,
            ..Params::default()
        };
        let mut c = Clock::new(Chain::default(), wide, 5);
        c.admit(&goal(1, Some(0.0))).expect("admitted");
        let t = torque(&c, 1, true, None);
        c.check_torque(&t);
        assert!(matches!(c.finished(), Some((true, _))));

        let mut c = clock();
        c.admit(&goal(1, Some(0.0))).expect("admitted");
        let t = torque(&c, 1, false, Some("too far by 0.2 m"));
        c.check_torque(&t);
        let (ok, why) = c.finished().expect("rejected ends the run");
        assert!(!ok && why.contains("too far by 0.2 m"), "{why}");
        let (id, reason) = c.new_rejection().expect("reported once");
        assert_eq!(id, 1);
        assert!(reason.contains("(out_of_reach)"), "{reason}");
        assert!(c.new_rejection().is_none());
    }
}
