//! The dynamics service on the bus: [`Controller`] is the message-driven state (plan results by
//! goal, goals still awaited, the state waiting for them, the last command), free of Zenoh so
//! that it is unit-tested; [`run`] wires it to `state`, `plan`, `torque` and reloads
//! `plan/history/*` at start.
//!
//! Lockstep rules (ARCHITECTURE.md, steps 3 and 5):
//! - A JointState that admits goals is answered only once a PlanResult is known for each; so is
//!   any later state (a goal admitted at step `s` may be active at every `k >= s`). Meanwhile
//!   `plan` messages keep being processed and the plant is held (it waits for the torque).
//! - The command for state `k` is a pure function of (state `k`, the plan results, the
//!   parameters, the model): bit-identical across runs and across a restart of this service.
//! - A repeated state (same step as the last answered) gets the same command again; an older
//!   state is a stale duplicate and is ignored without an Event.

use std::collections::{BTreeMap, BTreeSet};
use std::future::Future;
use std::time::Duration;

use anyhow::Context as _;
use wmra_bus::{EventSpec, Node};
use wmra_model::{Vector4, JOINT_NAMES, NDOF, Y_B};
use wmra_proto::topics::service;
use wmra_proto::{check, v1};

use crate::active::{active_plan, KnownPlan};
use crate::control::{computed_torque, Reference};
use crate::Config;

/// What the controller wants done after a message.
#[derive(Debug, Clone)]
pub enum Output {
    /// Publish on `torque`.
    Publish(v1::TorqueCommand),
    /// Publish an Event.
    Event(EventSpec<'static>),
}

/// A checked JointState.
#[derive(Debug, Clone, Copy, PartialEq)]
struct State {
    step: u64,
    t: f64,
    q: Vector4<f64>,
    qd: Vector4<f64>,
}

impl State {
    fn from_proto(s: &v1::JointState) -> Result<Self, check::FieldError> {
        let t = check::finite("JointState.t", s.t)?;
        let q = check::joints("JointState.q", &s.q)?;
        let qd = check::joints("JointState.qd", &s.qd)?;
        Ok(Self {
            step: s.step,
            t,
            q: Vector4::from(q),
            qd: Vector4::from(qd),
        })
    }
}

/// The controller's state.
#[derive(Debug)]
pub struct Controller {
    cfg: Config,
    source: String,
    /// Known plan results by goal id, with the message they came from.
    plans: BTreeMap<u64, (KnownPlan, v1::PlanResult)>,
    /// Decoded view of `plans` for [`active_plan`].
    known: BTreeMap<u64, KnownPlan>,
    /// Goals admitted (goal id → admission step) whose result is not known yet.
    awaited: BTreeMap<u64, u64>,
    /// The newest state that cannot be answered yet.
    pending: Option<State>,
    /// The last command published.
    last: Option<v1::TorqueCommand>,
    /// Coordinates whose last command exceeded the effort limit (warned once per excursion).
    over_effort: [bool; NDOF],
}

impl Controller {
    /// A controller with nothing received yet.
    pub fn new(cfg: Config) -> Self {
        let source = format!("{}/{}", service::DYNAMICS, cfg.instance);
        Self {
            cfg,
            source,
            plans: BTreeMap::new(),
            known: BTreeMap::new(),
            awaited: BTreeMap::new(),
            pending: None,
            last: None,
            over_effort: [false; NDOF],
        }
    }

    /// The step of the state waiting for plans, if any.
    pub fn pending_step(&self) -> Option<u64> {
        self.pending.map(|s| s.step)
    }

    /// The goals (id, admission step) the pending state waits for.
    pub fn waiting_for(&self) -> Vec<(u64, u64)> {
        match self.pending {
            Some(p) => self
                .awaited
                .iter()
                .filter(|(_, s)| **s <= p.step)
                .map(|(g, s)| (*g, *s))
                .collect(),
            None => Vec::new(),
        }
    }

    /// The last command published.
    pub fn last(&self) -> Option<&v1::TorqueCommand> {
        self.last.as_ref()
    }

    /// A received (or reloaded) PlanResult.
    pub fn on_plan(&mut self, r: v1::PlanResult) -> Vec<Output> {
        let known = match KnownPlan::from_proto(&r) {
            Ok(k) => k,
            Err(e) => {
                return vec![Output::Event(
                    EventSpec::warn(
                        "invalid_plan",
                        format!("refused a PlanResult for goal {}: {e}", r.goal_id),
                    )
                    .goal(r.goal_id),
                )]
            }
        };
        let id = r.goal_id;
        if let Some((_, first)) = self.plans.get(&id) {
            if first.step != r.step || first.outcome != r.outcome {
                return vec![Output::Event(
                    EventSpec::warn(
                        "conflicting_plan",
                        format!(
                            "a second, different PlanResult for goal {id} (step {}): the first \
                             (step {}) is kept",
                            r.step, first.step
                        ),
                    )
                    .goal(id),
                )];
            }
            return Vec::new();
        }
        self.known.insert(id, known.clone());
        self.plans.insert(id, (known, r));
        self.awaited.remove(&id);
        match self.pending {
            Some(p) if !self.blocked(p.step) => {
                self.pending = None;
                self.answer(&p)
            }
            _ => Vec::new(),
        }
    }

    /// A received JointState.
    pub fn on_state(&mut self, msg: &v1::JointState) -> Vec<Output> {
        let s = match State::from_proto(msg) {
            Ok(s) => s,
            Err(e) => {
                return vec![Output::Event(
                    EventSpec::warn(
                        "invalid_state",
                        format!("refused JointState {}: {e}", msg.step),
                    )
                    .at(msg.step, msg.t),
                )]
            }
        };
        if let Some(last) = &self.last {
            if s.step < last.step {
                return Vec::new();
            }
            if s.step == last.step {
                return vec![Output::Publish(last.clone())];
            }
        }
        for g in &msg.admitted_goals {
            if !self.known.contains_key(g) {
                self.awaited.entry(*g).or_insert(s.step);
            }
        }
        if self.blocked(s.step) {
            if self.pending.is_none_or(|p| p.step <= s.step) {
                self.pending = Some(s);
            }
            return Vec::new();
        }
        if self.pending.is_some_and(|p| p.step <= s.step) {
            self.pending = None;
        }
        self.answer(&s)
    }

    /// True when a goal admitted at or before `step` has no known result.
    fn blocked(&self, step: u64) -> bool {
        self.awaited.values().any(|s| *s <= step)
    }

    /// Compute and record the command for `s`.
    fn answer(&mut self, s: &State) -> Vec<Output> {
        let (goal_id, reference) = match active_plan(&self.known, s.step) {
            Some((id, tr)) => (id, Reference::from(tr.sample(s.t))),
            None => (0, Reference::hold(s.q)),
        };
        let torque = computed_torque(
            &self.cfg.model,
            &self.cfg.params.gains(),
            &s.q,
            &s.qd,
            &reference,
        );
        let bad_ref = [("q_ref", &reference.q), ("qd_ref", &reference.qd)]
            .into_iter()
            .find_map(|(n, v)| v.iter().position(|x| !x.is_finite()).map(|i| (n, i, v[i])));
        if let Some((field, i, value)) = torque.first_non_finite().or(bad_ref) {
            return vec![Output::Event(
                EventSpec::error(
                    "nonfinite_torque",
                    format!(
                        "TorqueCommand {}: {field}[{i}] ({}) = {value}, not finite: no command \
                         published (goal {goal_id})",
                        s.step, JOINT_NAMES[i]
                    ),
                )
                .goal(goal_id)
                .at(s.step, s.t),
            )];
        }
        let mut out = Vec::new();
        let effort = self.cfg.model.limits().effort;
        for j in 0..NDOF {
            let over = torque.tau[j].abs() > effort[j];
            if over && !self.over_effort[j] {
                let unit = if j == Y_B { "N" } else { "N·m" };
                out.push(Output::Event(
                    EventSpec::warn(
                        "effort_limit",
                        format!(
                            "TorqueCommand {}: tau[{j}] ({}) = {:.6} {unit} exceeds the effort \
                             limit {} {unit}; published unclamped (further excesses of this \
                             coordinate are not reported until it is back within the limit)",
                            s.step, JOINT_NAMES[j], torque.tau[j], effort[j]
                        ),
                    )
                    .goal(goal_id)
                    .at(s.step, s.t),
                ));
            }
            self.over_effort[j] = over;
        }
        let list = |v: &Vector4<f64>| v.iter().copied().collect::<Vec<f64>>();
        let cmd = v1::TorqueCommand {
            header: Some(wmra_proto::header(&self.source)),
            step: s.step,
            tau: list(&torque.tau),
            feedforward: list(&torque.feedforward),
            feedback: list(&torque.feedback),
            q_ref: list(&reference.q),
            qd_ref: list(&reference.qd),
            goal_id,
        };
        self.last = Some(cmd.clone());
        out.insert(0, Output::Publish(cmd));
        out
    }
}

/// Run the dynamics service until `shutdown` resolves (then returns Ok).
pub async fn run(
    session: &zenoh::Session,
    cfg: Config,
    shutdown: impl Future<Output = ()> + Send,
) -> anyhow::Result<()> {
    // A config built in code (the embedded run, tests) is checked like one read from a file.
    cfg.params.validate()?;
    let topics = cfg.topics.clone();
    let instance = cfg.instance.clone();
    let wait_warn = Duration::from_secs_f64(cfg.params.plan_wait_warn);
    let history_timeout = Duration::from_secs_f64(cfg.params.history_timeout);
    let builder = Node::join(session, topics.clone(), service::DYNAMICS, &instance).await?;
    let states = builder.subscriber::<v1::JointState>(topics.state()).await?;
    let plans = builder.subscriber::<v1::PlanResult>(topics.plan()).await?;
    let node = builder.announce().await?;
    let torque = node.publisher(topics.torque()).await?;
    let mut ctl = Controller::new(cfg);

    // Reload every planner's history before answering anything (states and live results
    // queue up in the subscribers meanwhile; results are merged by goal id).
    let reloaded = reload_history(session, &topics.plan_history_all(), history_timeout).await;
    let mut count = 0usize;
    for item in reloaded? {
        match item {
            Ok(r) => {
                count += 1;
                for o in ctl.on_plan(r) {
                    emit(&node, &torque, o).await?;
                }
            }
            Err(o) => emit(&node, &torque, o).await?,
        }
    }
    tracing::info!(dynamics = %instance, run = topics.run(), reloaded = count, "dynamics ready");

    tokio::pin!(shutdown);
    let mut pending_since: Option<tokio::time::Instant> = None;
    let mut warned: BTreeSet<u64> = BTreeSet::new();
    loop {
        let warn_at = pending_since
            .filter(|_| ctl.waiting_for().iter().any(|(g, _)| !warned.contains(g)))
            .map(|t| t + wait_warn);
        let outputs = tokio::select! {
            biased;
            () = &mut shutdown => break,
            r = plans.recv_raw() => match r.context("plan subscription")? {
                Ok(r) => ctl.on_plan(r),
                Err(e) => vec![refused(plans.key(), &e)],
            },
            r = states.recv_raw() => match r.context("state subscription")? {
                Ok(s) => ctl.on_state(&s),
                Err(e) => vec![refused(states.key(), &e)],
            },
            () = sleep_until(warn_at), if warn_at.is_some() => {
                let step = ctl.pending_step().unwrap_or_default();
                let mut out = Vec::new();
                for (g, s) in ctl.waiting_for() {
                    if warned.insert(g) {
                        out.push(Output::Event(EventSpec::warn(
                            "plan_wait",
                            format!(
                                "waiting for plan of goal {g} (admitted at step {s}) to answer \
                                 JointState {step}; the plant is held meanwhile"
                            ),
                        ).goal(g)));
                    }
                }
                out
            }
        };
        for o in outputs {
            emit(&node, &torque, o).await?;
        }
        pending_since = match (ctl.pending_step(), pending_since) {
            (None, _) => None,
            (Some(_), Some(t)) => Some(t),
            (Some(_), None) => Some(tokio::time::Instant::now()),
        };
    }
    tracing::info!(dynamics = %instance, "dynamics stopped");
    Ok(())
}

async fn sleep_until(at: Option<tokio::time::Instant>) {
    match at {
        Some(t) => tokio::time::sleep_until(t).await,
        None => std::future::pending().await,
    }
}

async fn emit(node: &Node, torque: &wmra_bus::Pub, o: Output) -> anyhow::Result<()> {
    match o {
        Output::Publish(cmd) => torque.put(&cmd).await?,
        Output::Event(ev) => node.event(ev).await,
    }
    Ok(())
}

/// Every PlanResult the planners' history queryables hold (`Ok`), and an Event for each reply
/// refused (`Err`). Collects until every queryable has answered or `timeout` passes.
async fn reload_history(
    session: &zenoh::Session,
    selector: &str,
    timeout: Duration,
) -> anyhow::Result<Vec<Result<v1::PlanResult, Output>>> {
    use zenoh::query::{ConsolidationMode, QueryTarget};
    let replies = session
        .get(selector)
        .target(QueryTarget::All)
        .consolidation(ConsolidationMode::None)
        .timeout(timeout)
        .await
        .map_err(|e| anyhow::anyhow!("query {selector}: {e}"))?;
    let deadline = tokio::time::Instant::now() + timeout;
    let mut out = Vec::new();
    loop {
        let reply = match tokio::time::timeout_at(deadline, replies.recv_async()).await {
            Ok(Ok(reply)) => reply,
            Ok(Err(_)) => break,
            Err(_) => {
                tracing::warn!("plan history: no final answer within {timeout:?}");
                break;
            }
        };
        match reply.into_result() {
            Ok(sample) => {
                let key = sample.key_expr().as_str().to_string();
                match wmra_proto::decode::<v1::PlanResult>(&sample.payload().to_bytes()) {
                    Ok(r) => out.push(Ok(r)),
                    Err(e) => out.push(Err(refused(&key, &e))),
                }
            }
            Err(e) => out.push(Err(Output::Event(EventSpec::warn(
                "history_error",
                format!("{selector} answered with an error: {e:?}"),
            )))),
        }
    }
    Ok(out)
}

/// The Event for a payload refused on `key` (as [`Node::recv`] would publish it).
fn refused(key: &str, e: &wmra_proto::DecodeError) -> Output {
    Output::Event(EventSpec::warn(
        e.code(),
        format!("refused a message on {key}: {e}"),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Params;
    use wmra_model::trajectory::Trajectory;
    use wmra_model::Model;
    use wmra_planner::convert::trajectory_to_proto;
    use wmra_proto::topics::Topics;

    fn controller() -> Controller {
        Controller::new(Config {
            topics: Topics::new("t").expect("run"),
            instance: "main".into(),
            model: Model::default(),
            params: Params::default(),
        })
    }

    fn q0() -> Vector4<f64> {
        Vector4::new(1.0, 0.6, 1.2, 0.2)
    }

    fn state(step: u64, q: Vector4<f64>, admitted: Vec<u64>) -> v1::JointState {
        v1::JointState {
            header: Some(wmra_proto::header("plant/main")),
            step,
            t: step as f64 * 1e-3,
            q: q.iter().copied().collect(),
            qd: vec![0.0; 4],
            tool: None,
            admitted_goals: admitted,
            applied_tau: Vec::new(),
        }
    }

    fn plan_result(goal: u64, step: u64) -> v1::PlanResult {
        let qf = Vector4::new(1.3, 0.4, 1.0, 0.2);
        let tr = Trajectory::cubic(step as f64 * 1e-3, q0(), qf, 1.0).expect("valid");
        v1::PlanResult {
            header: Some(wmra_proto::header("planner/default")),
            goal_id: goal,
            step,
            outcome: Some(v1::plan_result::Outcome::Trajectory(trajectory_to_proto(
                &tr, &qf,
            ))),
        }
    }

    fn commands(out: &[Output]) -> Vec<&v1::TorqueCommand> {
        out.iter()
            .filter_map(|o| match o {
                Output::Publish(c) => Some(c),
                Output::Event(_) => None,
            })
            .collect()
    }

    fn events(out: &[Output]) -> Vec<&EventSpec<'static>> {
        out.iter()
            .filter_map(|o| match o {
                Output::Event(e) => Some(e),
                Output::Publish(_) => None,
            })
            .collect()
    }

    #[test]
    fn without_a_plan_it_holds_against_gravity() {
        let mut c = controller();
        let out = c.on_state(&state(0, q0(), vec![]));
        let cmd = commands(&out)[0];
        assert_eq!(cmd.step, 0);
        assert_eq!(cmd.goal_id, 0);
        assert_eq!(cmd.q_ref, q0().iter().copied().collect::<Vec<_>>());
        assert_eq!(cmd.qd_ref, vec![0.0; 4]);
        assert_eq!(cmd.feedback, vec![0.0; 4]);
        let g = wmra_model::dynamics::gravity_terms(&Model::default(), &q0());
        for j in 0..4 {
            approx::assert_relative_eq!(cmd.tau[j], g[j], epsilon = 1e-12);
        }
        assert_eq!(
            cmd.header.as_ref().map(|h| h.source.as_str()),
            Some("dynamics/main")
        );
    }

    #[test]
    fn a_state_admitting_a_goal_waits_for_its_plan() {
        let mut c = controller();
        assert!(c.on_state(&state(10, q0(), vec![3])).is_empty());
        assert_eq!(c.pending_step(), Some(10));
        assert_eq!(c.waiting_for(), vec![(3, 10)]);
        // An unrelated plan does not release it.
        assert!(commands(&c.on_plan(plan_result(9, 50))).is_empty());
        let out = c.on_plan(plan_result(3, 10));
        let cmd = commands(&out)[0];
        assert_eq!((cmd.step, cmd.goal_id), (10, 3));
        assert_eq!(c.pending_step(), None);
        // On the reference at its start: pure feed-forward.
        assert_eq!(cmd.feedback, vec![0.0; 4]);
        assert_eq!(cmd.tau, cmd.feedforward);
        // The same plan again (history + live) changes nothing.
        assert!(c.on_plan(plan_result(3, 10)).is_empty());
    }

    #[test]
    fn repeated_state_gets_the_same_command_and_stale_ones_are_ignored() {
        let mut c = controller();
        c.on_plan(plan_result(1, 0));
        let a = commands(&c.on_state(&state(5, q0(), vec![])))
            .into_iter()
            .cloned()
            .collect::<Vec<_>>();
        let b = commands(&c.on_state(&state(5, q0(), vec![])))
            .into_iter()
            .cloned()
            .collect::<Vec<_>>();
        assert_eq!(a, b);
        assert_eq!(a.len(), 1);
        assert!(c.on_state(&state(4, q0(), vec![])).is_empty());
        let next = c.on_state(&state(6, q0(), vec![]));
        assert_eq!(commands(&next)[0].step, 6);
    }

    #[test]
    fn the_command_is_a_pure_function_of_state_and_plans() {
        let mut a = controller();
        a.on_plan(plan_result(1, 0));
        a.on_plan(plan_result(2, 300));
        let mut b = controller();
        b.on_plan(plan_result(2, 300));
        b.on_plan(plan_result(1, 0));
        let q = q0() + Vector4::new(0.01, -0.02, 0.0, 0.001);
        for k in [0, 100, 200] {
            a.on_state(&state(k, q, vec![]));
        }
        let x = commands(&a.on_state(&state(400, q, vec![])))[0].clone();
        let y = commands(&b.on_state(&state(400, q, vec![])))[0].clone();
        assert_eq!(x, y);
        assert_eq!(x.goal_id, 2);
    }

    #[test]
    fn rejected_plans_release_the_wait_but_never_become_active() {
        let mut c = controller();
        c.on_plan(plan_result(1, 0));
        assert!(c.on_state(&state(20, q0(), vec![2])).is_empty());
        let rej = v1::PlanResult {
            header: Some(wmra_proto::header("planner/default")),
            goal_id: 2,
            step: 20,
            outcome: Some(v1::plan_result::Outcome::Rejected(v1::Rejection {
                code: "out_of_reach".into(),
                reason: "far".into(),
            })),
        };
        let out = c.on_plan(rej);
        assert_eq!(commands(&out)[0].goal_id, 1);
    }

    #[test]
    fn refused_messages_are_events_and_change_nothing() {
        let mut c = controller();
        let mut s = state(1, q0(), vec![]);
        s.q.pop();
        let out = c.on_state(&s);
        assert!(commands(&out).is_empty());
        let ev = events(&out);
        assert_eq!(ev[0].code, "invalid_state");
        assert!(ev[0].message.contains("JointState.q"), "{}", ev[0].message);
        let mut s = state(1, q0(), vec![]);
        s.t = f64::NAN;
        assert_eq!(events(&c.on_state(&s))[0].code, "invalid_state");
        assert!(c.last().is_none());

        let mut r = plan_result(4, 1);
        if let Some(v1::plan_result::Outcome::Trajectory(t)) = &mut r.outcome {
            t.segments[0].duration = -1.0;
        }
        let ev = c.on_plan(r);
        let ev = events(&ev);
        assert_eq!(ev[0].code, "invalid_plan");
        assert!(ev[0]
            .message
            .contains("PlanResult.trajectory.segments[0].duration"));
        // Goal 4 is still unknown: a state admitting it waits.
        assert!(c.on_state(&state(2, q0(), vec![4])).is_empty());
    }

    #[test]
    fn conflicting_plan_is_an_event_and_the_first_is_kept() {
        let mut c = controller();
        c.on_plan(plan_result(1, 0));
        let out = c.on_plan(plan_result(1, 7));
        assert_eq!(events(&out)[0].code, "conflicting_plan");
        assert_eq!(commands(&c.on_state(&state(3, q0(), vec![])))[0].goal_id, 1);
    }

    #[test]
    fn huge_torque_is_published_with_one_warning() {
        let mut c = controller();
        let far = q0() + Vector4::new(1.0, 1.0, 1.0, 0.3);
        c.on_plan(plan_result(1, 0));
        let out = c.on_state(&state(1, far, vec![]));
        assert_eq!(commands(&out).len(), 1);
        let ev = events(&out);
        assert!(!ev.is_empty());
        assert!(ev.iter().all(|e| e.code == "effort_limit"));
        assert!(
            ev[0].message.contains("exceeds the effort limit"),
            "{}",
            ev[0].message
        );
        // Still over: no new warning.
        let out = c.on_state(&state(2, far, vec![]));
        assert!(events(&out).is_empty());
    }

    #[test]
    fn extreme_but_finite_input_gives_an_error_event_not_a_panic() {
        let mut c = controller();
        let mut s = state(1, q0(), vec![]);
        s.qd = vec![1e300, -1e300, 1e300, 1e300];
        let out = c.on_state(&s);
        let ev = events(&out);
        assert!(commands(&out).is_empty());
        assert_eq!(ev[0].code, "nonfinite_torque");
        assert_eq!(ev[0].severity, v1::Severity::Error);
        assert!(c.last().is_none());
    }
}
