//! The dynamics service on the bus: [`Controller`] is the message-driven state (plan results by
//! goal, goals still awaited, the state waiting for them, the last command), free of Zenoh so
//! that it is unit-tested; [`run`] wires it to `state`, `plan`, `torque` and loads
//! `plan/history/*` at the first state of each run epoch.
//!
//! Lockstep rules (ARCHITECTURE.md, steps 3 to 5):
//! - A JointState that admits goals is answered only once each has a result: its PlanResult,
//!   or a rejection made here — `plan_refused` (its PlanResult broke the contract of
//!   `wmra_proto::valid`, or named a goal not admitted at its step) or `plan_timeout` (none
//!   within `plan_timeout`). So is any later state. Meanwhile the plant is held.
//! - The command for state `k` is a pure function of (state `k`, the plan results, the
//!   parameters, the model): bit-identical across runs and across a restart of this service.
//!   It also says where the goals stand (latest goal, its rejection, `reference_done`), which
//!   is all the plant needs to end a run.
//! - A repeated state (same step as the last answered) gets the same command again; an older
//!   state is a stale duplicate and is ignored without an Event. A state of a later epoch (a
//!   new run on the run id: epochs grow) resets everything; one of an earlier epoch is stale.

use std::collections::{BTreeMap, HashMap, VecDeque};
use std::future::Future;
use std::time::Duration;

use anyhow::Context as _;
use wmra_bus::{EventSpec, Node};
use wmra_model::{Vector4, JOINT_NAMES, NDOF, Y_B};
use wmra_proto::topics::{service, Topics};
use wmra_proto::v1;
use wmra_proto::valid::{self, StateView};

use crate::active::{active_plan, latest_goal, KnownPlan};
use crate::control::{computed_torque, Reference};
use crate::Config;

/// Rejection codes this service gives a goal.
pub mod codes {
    /// Its PlanResult broke the contract, or named a goal not admitted at its step.
    pub const PLAN_REFUSED: &str = "plan_refused";
    /// No PlanResult within `plan_timeout`.
    pub const PLAN_TIMEOUT: &str = "plan_timeout";
}

/// Plans kept for epochs or steps not seen yet (oldest dropped beyond).
const MAX_EARLY: usize = 1024;

/// What the controller wants done after a message.
#[derive(Debug, Clone)]
pub enum Output {
    /// Publish on `torque`.
    Publish(v1::TorqueCommand),
    /// Publish an Event.
    Event(EventSpec<'static>),
}

/// A goal admitted by a state, whose result is not known yet.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Awaited {
    /// Admission step.
    pub step: u64,
    /// The planner that must answer it.
    pub planner: String,
}

/// The controller's state.
#[derive(Debug)]
pub struct Controller {
    cfg: Config,
    source: String,
    plan_key: String,
    /// The run generation being served.
    epoch: Option<u64>,
    /// Known results by goal id, with the message they came from (None: made here).
    plans: BTreeMap<u64, (KnownPlan, Option<v1::PlanResult>)>,
    /// Decoded view of `plans` for [`active_plan`].
    known: BTreeMap<u64, KnownPlan>,
    /// Goals admitted whose result is not known yet.
    awaited: BTreeMap<u64, Awaited>,
    /// First and last step seen in this epoch, and the goals admitted at each seen step.
    first_seen: Option<u64>,
    seen_through: Option<u64>,
    admitted_at: BTreeMap<u64, Vec<u64>>,
    /// Valid results for goals at steps not seen yet (a plan may overtake its state).
    early: BTreeMap<u64, v1::PlanResult>,
    /// Refused results for goals at steps not seen yet: (step, reason).
    early_refused: BTreeMap<u64, (u64, String)>,
    /// Results of other epochs (a new run's plan may overtake its first state).
    other_epochs: VecDeque<v1::PlanResult>,
    /// The newest state that cannot be answered yet.
    pending: Option<StateView>,
    /// The last command published.
    last: Option<v1::TorqueCommand>,
    /// Coordinates whose last command exceeded the effort limit (warned once per excursion).
    over_effort: [bool; NDOF],
}

fn ev_at(mut e: EventSpec<'static>, step: u64, t: Option<f64>) -> EventSpec<'static> {
    e.step = Some(step);
    e.t = t;
    e
}

impl Controller {
    /// A controller with nothing received yet.
    pub fn new(cfg: Config) -> Self {
        let source = format!("{}/{}", service::DYNAMICS, cfg.instance);
        let plan_key = cfg.topics.plan();
        Self {
            cfg,
            source,
            plan_key,
            epoch: None,
            plans: BTreeMap::new(),
            known: BTreeMap::new(),
            awaited: BTreeMap::new(),
            first_seen: None,
            seen_through: None,
            admitted_at: BTreeMap::new(),
            early: BTreeMap::new(),
            early_refused: BTreeMap::new(),
            other_epochs: VecDeque::new(),
            pending: None,
            last: None,
            over_effort: [false; NDOF],
        }
    }

    /// The epoch being served.
    pub fn epoch(&self) -> Option<u64> {
        self.epoch
    }

    /// Start serving run generation `epoch`: forget everything of the previous one (results
    /// already received for `epoch` are kept).
    pub fn begin_epoch(&mut self, epoch: u64) -> Vec<Output> {
        let kept = std::mem::take(&mut self.other_epochs);
        let fresh = Controller::new(self.cfg.clone());
        *self = Self {
            epoch: Some(epoch),
            ..fresh
        };
        let mut out = Vec::new();
        for r in kept {
            if wmra_proto::epoch_of(&r) == epoch {
                out.extend(self.on_plan(&r));
            }
        }
        out
    }

    /// The step of the state waiting for plans, if any.
    pub fn pending_step(&self) -> Option<u64> {
        self.pending.as_ref().map(|s| s.step)
    }

    /// The goals awaited, with their admission step and planner.
    pub fn awaited(&self) -> &BTreeMap<u64, Awaited> {
        &self.awaited
    }

    /// The goals (id, admission step) the pending state waits for.
    pub fn waiting_for(&self) -> Vec<(u64, u64)> {
        match &self.pending {
            Some(p) => self
                .awaited
                .iter()
                .filter(|(_, a)| a.step <= p.step)
                .map(|(g, a)| (*g, a.step))
                .collect(),
            None => Vec::new(),
        }
    }

    /// The last command published.
    pub fn last(&self) -> Option<&v1::TorqueCommand> {
        self.last.as_ref()
    }

    fn seen(&self, step: u64) -> bool {
        matches!((self.first_seen, self.seen_through), (Some(a), Some(b)) if a <= step && step <= b)
    }

    /// Record a result (received or made here) and answer the pending state if it is free.
    fn record(&mut self, id: u64, plan: KnownPlan, msg: Option<v1::PlanResult>) -> Vec<Output> {
        self.known.insert(id, plan.clone());
        self.plans.insert(id, (plan, msg));
        self.awaited.remove(&id);
        self.release()
    }

    fn release(&mut self) -> Vec<Output> {
        match self.pending.clone() {
            Some(p) if !self.blocked(p.step) => {
                self.pending = None;
                self.answer(&p)
            }
            _ => Vec::new(),
        }
    }

    /// End goal `id` (admitted at `step`) as rejected by this service.
    fn reject(&mut self, id: u64, step: u64, code: &'static str, reason: String) -> Vec<Output> {
        let mut out = vec![Output::Event(ev_at(
            EventSpec::error(code, format!("goal {id} ends rejected: {reason}")).goal(id),
            step,
            None,
        ))];
        out.extend(self.record(id, KnownPlan::rejected(step, code, &reason), None));
        out
    }

    /// A PlanResult refused by the contract (`reason` names the field), for goal `goal_id`
    /// admitted at `step` according to it, from `planner` when known.
    pub fn on_plan_refused(
        &mut self,
        goal_id: u64,
        step: u64,
        planner: Option<&str>,
        reason: String,
    ) -> Vec<Output> {
        let from = planner.map_or_else(|| "a planner".to_string(), |p| format!("planner {p:?}"));
        let reason = format!(
            "the PlanResult from {from} for goal {goal_id} (step {step}) was refused: {reason}"
        );
        if let Some(a) = self.awaited.get(&goal_id).cloned() {
            return self.reject(goal_id, a.step, codes::PLAN_REFUSED, reason);
        }
        if goal_id != 0 && !self.known.contains_key(&goal_id) && !self.seen(step) {
            // Its state has not come yet: the goal ends rejected when it does.
            if self.early_refused.len() < MAX_EARLY {
                self.early_refused.insert(goal_id, (step, reason.clone()));
            }
            return vec![Output::Event(ev_at(
                EventSpec::warn(codes::PLAN_REFUSED, reason).goal(goal_id),
                step,
                None,
            ))];
        }
        // Not a goal this service waits for: end the goals its planner owes at that step.
        let owed: Vec<(u64, u64)> = self
            .awaited
            .iter()
            .filter(|(_, a)| a.step == step && Some(a.planner.as_str()) == planner)
            .map(|(g, a)| (*g, a.step))
            .collect();
        if owed.is_empty() {
            return vec![Output::Event(ev_at(
                EventSpec::warn(
                    codes::PLAN_REFUSED,
                    format!("{reason} (no goal awaited from it: nothing ended)"),
                )
                .goal(goal_id),
                step,
                None,
            ))];
        }
        let mut out = Vec::new();
        for (g, s) in owed {
            out.extend(self.reject(
                g,
                s,
                codes::PLAN_REFUSED,
                format!("{reason}; goal {g} admitted at step {s} got no valid PlanResult from that planner"),
            ));
        }
        out
    }

    /// A received (or reloaded) PlanResult.
    pub fn on_plan(&mut self, r: &v1::PlanResult) -> Vec<Output> {
        let epoch = wmra_proto::epoch_of(r);
        if self.epoch != Some(epoch) {
            // Another run's: keep it in case that run is the next one (its plan may overtake
            // its first state).
            if self.other_epochs.len() >= MAX_EARLY {
                self.other_epochs.pop_front();
            }
            self.other_epochs.push_back(r.clone());
            return Vec::new();
        }
        let view = match valid::plan_result(r) {
            Ok(v) => v,
            Err(e) => {
                let planner = r
                    .header
                    .as_ref()
                    .and_then(|h| valid::planner_of_source(&h.source));
                return self.on_plan_refused(r.goal_id, r.step, planner.as_deref(), e.to_string());
            }
        };
        let id = view.goal_id;
        if let Some((_, first)) = self.plans.get(&id) {
            let same = first
                .as_ref()
                .is_some_and(|f| f.step == r.step && f.outcome == r.outcome);
            if same {
                return Vec::new();
            }
            let why = match first {
                Some(f) => format!("the first (step {}) is kept", f.step),
                None => "the goal had already ended rejected here".to_string(),
            };
            return vec![Output::Event(
                EventSpec::warn(
                    "conflicting_plan",
                    format!(
                        "a second, different PlanResult for goal {id} (step {}): {why}",
                        r.step
                    ),
                )
                .goal(id),
            )];
        }
        if let Some(a) = self.awaited.get(&id).cloned() {
            if a.step != view.step {
                return self.on_plan_refused(
                    id,
                    view.step,
                    view.planner.as_deref(),
                    format!(
                        "PlanResult.step = {}, but goal {id} was admitted at step {}",
                        view.step, a.step
                    ),
                );
            }
            return self.record(id, KnownPlan::from_view(&view), Some(r.clone()));
        }
        if self.seen(view.step) {
            let there = self
                .admitted_at
                .get(&view.step)
                .cloned()
                .unwrap_or_default();
            return self.on_plan_refused(
                id,
                view.step,
                view.planner.as_deref(),
                format!(
                    "PlanResult.goal_id = {id} is not a goal admitted at PlanResult.step = {} (admitted there: {there:?})",
                    view.step
                ),
            );
        }
        if self.first_seen.is_some_and(|f| view.step < f) {
            // Admitted before this service joined (a restart): trust it.
            return self.record(id, KnownPlan::from_view(&view), Some(r.clone()));
        }
        if self.early.len() < MAX_EARLY {
            self.early.insert(id, r.clone());
        }
        Vec::new()
    }

    /// Goal `id` has waited `waited` seconds (at least `plan_timeout`) for its PlanResult:
    /// it ends rejected.
    pub fn expire(&mut self, id: u64, waited: f64) -> Vec<Output> {
        let Some(a) = self.awaited.get(&id).cloned() else {
            return Vec::new();
        };
        let reason = format!(
            "no valid PlanResult for goal {id} (admitted at step {}) from planner {:?} on {} within plan_timeout = {} s (waited {waited:.3} s)",
            a.step, a.planner, self.plan_key, self.cfg.params.plan_timeout
        );
        self.reject(id, a.step, codes::PLAN_TIMEOUT, reason)
    }

    /// A received JointState.
    pub fn on_state(&mut self, msg: &v1::JointState) -> Vec<Output> {
        let s = match valid::joint_state(msg) {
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
        let mut out = Vec::new();
        match self.epoch {
            Some(e) if s.epoch < e => return out, // a state of an earlier run: stale
            Some(e) if s.epoch == e => {}
            _ => out.extend(self.begin_epoch(s.epoch)),
        }
        if let Some(last) = &self.last {
            if s.step < last.step {
                return out;
            }
            if s.step == last.step {
                out.push(Output::Publish(last.clone()));
                return out;
            }
        }
        self.first_seen.get_or_insert(s.step);
        self.seen_through = Some(self.seen_through.map_or(s.step, |k| k.max(s.step)));
        if !s.admitted.is_empty() {
            self.admitted_at
                .insert(s.step, s.admitted.iter().map(|(g, _)| *g).collect());
        }
        for (g, planner) in &s.admitted {
            if self.known.contains_key(g) {
                continue;
            }
            self.awaited.insert(
                *g,
                Awaited {
                    step: s.step,
                    planner: planner.clone(),
                },
            );
            if let Some((step, reason)) = self.early_refused.remove(g) {
                out.extend(self.on_plan_refused(*g, step, Some(planner), reason));
            } else if let Some(r) = self.early.remove(g) {
                out.extend(self.on_plan(&r));
            }
        }
        // Early results whose step has now been seen without admitting them name no goal.
        let stale: Vec<u64> = self
            .early
            .iter()
            .filter(|(_, r)| r.step <= s.step)
            .map(|(g, _)| *g)
            .collect();
        for g in stale {
            // Seen now: `on_plan` refuses it (an unknown goal), or trusts it when its step came
            // before this service's first state.
            if let Some(r) = self.early.remove(&g) {
                out.extend(self.on_plan(&r));
            }
        }
        self.early_refused.retain(|_, (step, _)| *step > s.step);
        if self.blocked(s.step) {
            if self.pending.as_ref().is_none_or(|p| p.step <= s.step) {
                self.pending = Some(s);
            }
            return out;
        }
        if self.pending.as_ref().is_some_and(|p| p.step <= s.step) {
            self.pending = None;
        }
        // The Events first (a plan_refused goes out before the command that ends its goal).
        out.extend(self.answer(&s));
        out
    }

    /// True when a goal admitted at or before `step` has no known result.
    fn blocked(&self, step: u64) -> bool {
        self.awaited.values().any(|a| a.step <= step)
    }

    /// Compute and record the command for `s`.
    fn answer(&mut self, s: &StateView) -> Vec<Output> {
        let (goal_id, reference, end) = match active_plan(&self.known, s.step) {
            Some((id, tr)) => (id, Reference::from(tr.sample(s.t)), Some(tr.end_time())),
            None => (0, Reference::hold(s.q), None),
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
        let (latest_goal_id, latest_goal_rejected, reference_done) =
            match latest_goal(&self.known, s.step) {
                None => (0, None, false),
                Some((id, p)) => {
                    let rejected = p.rejection.as_ref().map(|(code, reason)| v1::Rejection {
                        code: code.clone(),
                        reason: reason.clone(),
                    });
                    let done = rejected.is_none()
                        && id == goal_id
                        && end.is_some_and(|e| s.t + 1e-12 >= e);
                    (id, rejected, done)
                }
            };
        let list = |v: &Vector4<f64>| v.iter().copied().collect::<Vec<f64>>();
        let cmd = v1::TorqueCommand {
            header: Some(wmra_proto::header_in(&self.source, s.epoch)),
            step: s.step,
            tau: list(&torque.tau),
            feedforward: list(&torque.feedforward),
            feedback: list(&torque.feedback),
            q_ref: list(&reference.q),
            qd_ref: list(&reference.qd),
            goal_id,
            reference_end_t: end,
            latest_goal_id,
            latest_goal_rejected,
            reference_done,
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
    use wmra_bus::ServiceParams as _;
    // A config built in code (the embedded run, tests) is checked like one read from a file.
    cfg.params.validate(&cfg.model)?;
    let topics = cfg.topics.clone();
    let instance = cfg.instance.clone();
    let plan_timeout = Duration::from_secs_f64(cfg.params.plan_timeout);
    let history_timeout = Duration::from_secs_f64(cfg.params.history_timeout);
    let builder = Node::join(session, topics.clone(), service::DYNAMICS, &instance).await?;
    let states = builder.subscriber::<v1::JointState>(topics.state()).await?;
    let plans = builder.subscriber::<v1::PlanResult>(topics.plan()).await?;
    let node = builder.announce().await?;
    let torque = node.publisher(topics.torque()).await?;
    let mut ctl = Controller::new(cfg);
    tracing::info!(dynamics = %instance, run = topics.run(), "dynamics ready");

    tokio::pin!(shutdown);
    // When each awaited goal started waiting (wall clock: plan_timeout bounds a peer).
    let mut since: HashMap<u64, tokio::time::Instant> = HashMap::new();
    loop {
        let overdue_at = since.values().min().map(|t| *t + plan_timeout);
        let outputs = tokio::select! {
            biased;
            () = &mut shutdown => break,
            r = plans.recv_raw_bytes() => {
                let (bytes, r) = r.context("plan subscription")?;
                match r {
                    Ok(r) => ctl.on_plan(&r),
                    Err(e) => refused_plan(&mut ctl, plans.key(), &bytes, &e),
                }
            }
            r = states.recv_raw() => match r.context("state subscription")? {
                Ok(s) => {
                    let mut out = Vec::new();
                    let epoch = wmra_proto::epoch_of(&s);
                    if ctl.epoch().is_none_or(|e| epoch > e) && valid::joint_state(&s).is_ok() {
                        // A new run (or this service's first state): start afresh from the
                        // planners' history of that run.
                        out.extend(ctl.begin_epoch(epoch));
                        since.clear();
                        out.extend(load_history(session, &topics, epoch, history_timeout, &mut ctl).await?);
                    }
                    out.extend(ctl.on_state(&s));
                    out
                }
                Err(e) => vec![Output::Event(wmra_bus::refused(states.key(), &e, e.code()))],
            },
            () = sleep_until(overdue_at), if overdue_at.is_some() => {
                let now = tokio::time::Instant::now();
                let due: Vec<(u64, f64)> = since
                    .iter()
                    .filter(|(_, t)| now >= **t + plan_timeout)
                    .map(|(g, t)| (*g, (now - *t).as_secs_f64()))
                    .collect();
                let mut out = Vec::new();
                for (g, waited) in due {
                    since.remove(&g);
                    out.extend(ctl.expire(g, waited));
                }
                out
            }
        };
        for o in outputs {
            emit(&node, &torque, o).await?;
        }
        since.retain(|g, _| ctl.awaited().contains_key(g));
        for g in ctl.awaited().keys() {
            since.entry(*g).or_insert_with(tokio::time::Instant::now);
        }
    }
    tracing::info!(dynamics = %instance, "dynamics stopped");
    Ok(())
}

/// A plan payload that failed to decode: an Event, and when the bytes still name a goal (a
/// missing header, another schema), that goal ends rejected.
fn refused_plan(
    ctl: &mut Controller,
    key: &str,
    bytes: &[u8],
    e: &wmra_proto::DecodeError,
) -> Vec<Output> {
    let mut out = vec![Output::Event(wmra_bus::refused(key, e, e.code()))];
    if let Ok(raw) = <v1::PlanResult as prost::Message>::decode(bytes) {
        let epoch = wmra_proto::epoch_of(&raw);
        if raw.goal_id != 0 && (epoch == 0 || ctl.epoch() == Some(epoch)) {
            let planner = raw
                .header
                .as_ref()
                .and_then(|h| valid::planner_of_source(&h.source));
            out.extend(ctl.on_plan_refused(
                raw.goal_id,
                raw.step,
                planner.as_deref(),
                e.to_string(),
            ));
        }
    }
    out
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

/// Feed the controller every PlanResult of `epoch` that the planners' history queryables hold.
async fn load_history(
    session: &zenoh::Session,
    topics: &Topics,
    epoch: u64,
    timeout: Duration,
    ctl: &mut Controller,
) -> anyhow::Result<Vec<Output>> {
    let mut out = Vec::new();
    let mut count = 0usize;
    for item in reload_history(session, &topics.plan_history_all(), timeout).await? {
        match item {
            Ok(r) if wmra_proto::epoch_of(&r) == epoch => {
                count += 1;
                out.extend(ctl.on_plan(&r));
            }
            Ok(_) => {}
            Err(o) => out.push(o),
        }
    }
    tracing::info!(epoch, reloaded = count, "plan history of the run loaded");
    Ok(out)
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
                tracing::warn!("plan history: no final answer from {selector} within {timeout:?}");
                break;
            }
        };
        match reply.into_result() {
            Ok(sample) => {
                let key = sample.key_expr().as_str().to_string();
                match wmra_proto::decode::<v1::PlanResult>(&sample.payload().to_bytes()) {
                    Ok(r) => out.push(Ok(r)),
                    Err(e) => out.push(Err(Output::Event(wmra_bus::refused(&key, &e, e.code())))),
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Params;
    use wmra_model::trajectory::Trajectory;
    use wmra_model::Model;
    use wmra_proto::codec::trajectory_to_proto;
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
            admitted_goals: admitted
                .into_iter()
                .map(|goal_id| v1::AdmittedGoal {
                    goal_id,
                    planner: "default".into(),
                })
                .collect(),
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
        assert!(commands(&c.on_plan(&plan_result(9, 50))).is_empty());
        let out = c.on_plan(&plan_result(3, 10));
        let cmd = commands(&out)[0];
        assert_eq!((cmd.step, cmd.goal_id), (10, 3));
        assert_eq!(c.pending_step(), None);
        // On the reference at its start: pure feed-forward.
        assert_eq!(cmd.feedback, vec![0.0; 4]);
        assert_eq!(cmd.tau, cmd.feedforward);
        // The same plan again (history + live) changes nothing.
        assert!(c.on_plan(&plan_result(3, 10)).is_empty());
    }

    #[test]
    fn repeated_state_gets_the_same_command_and_stale_ones_are_ignored() {
        let mut c = controller();
        c.on_plan(&plan_result(1, 0));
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
        // `a` lives through the run; `b` starts at step 400 with the history, in another order.
        let q = q0() + Vector4::new(0.01, -0.02, 0.0, 0.001);
        let mut a = controller();
        a.on_state(&state(0, q, vec![1]));
        a.on_plan(&plan_result(1, 0));
        for k in [100, 200] {
            a.on_state(&state(k, q, vec![]));
        }
        a.on_state(&state(300, q, vec![2]));
        a.on_plan(&plan_result(2, 300));
        let mut b = controller();
        b.on_plan(&plan_result(2, 300));
        b.on_plan(&plan_result(1, 0));
        let x = commands(&a.on_state(&state(400, q, vec![])))[0].clone();
        let y = commands(&b.on_state(&state(400, q, vec![])))[0].clone();
        assert_eq!(x, y);
        assert_eq!(x.goal_id, 2);
    }

    #[test]
    fn rejected_plans_release_the_wait_but_never_become_active() {
        let mut c = controller();
        c.on_plan(&plan_result(1, 0));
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
        let out = c.on_plan(&rej);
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
        assert_eq!(commands(&c.on_state(&state(1, q0(), vec![])))[0].step, 1);

        // A plan that breaks the contract, before its state: the goal ends rejected as soon
        // as its state admits it, and the state is answered (holding).
        let mut r = plan_result(4, 2);
        if let Some(v1::plan_result::Outcome::Trajectory(t)) = &mut r.outcome {
            t.segments[0].duration = -1.0;
        }
        let ev = c.on_plan(&r);
        let ev = events(&ev);
        assert_eq!(ev[0].code, "plan_refused");
        assert!(ev[0]
            .message
            .contains("PlanResult.trajectory.segments[0].duration"));
        let out = c.on_state(&state(2, q0(), vec![4]));
        let cmd = commands(&out)[0];
        assert_eq!((cmd.step, cmd.goal_id, cmd.latest_goal_id), (2, 0, 4));
        let rej = cmd.latest_goal_rejected.as_ref().expect("rejected");
        assert_eq!(rej.code, "plan_refused");
        assert!(
            rej.reason.contains("segments[0].duration"),
            "{}",
            rej.reason
        );
        assert!(!cmd.reference_done);
    }

    #[test]
    fn a_plan_that_breaks_the_contract_ends_its_goal() {
        let mut c = controller();
        assert!(c.on_state(&state(0, q0(), vec![1])).is_empty());
        let mut r = plan_result(1, 0);
        if let Some(v1::plan_result::Outcome::Trajectory(t)) = &mut r.outcome {
            t.segments[0].joints[1].coeffs.push(0.0);
        }
        let out = c.on_plan(&r);
        let cmd = commands(&out)[0];
        let rej = cmd.latest_goal_rejected.as_ref().expect("rejected");
        assert!(rej.reason.contains("at most 6"), "{}", rej.reason);
        assert_eq!(events(&out)[0].code, "plan_refused");
        assert_eq!(events(&out)[0].goal_id, 1);
    }

    #[test]
    fn a_plan_for_a_goal_not_admitted_ends_the_goals_its_planner_owes() {
        let mut c = controller();
        assert!(c.on_state(&state(0, q0(), vec![1])).is_empty());
        let out = c.on_plan(&plan_result(99, 0));
        let cmd = commands(&out)[0];
        let rej = cmd.latest_goal_rejected.as_ref().expect("rejected");
        assert!(
            rej.reason
                .contains("PlanResult.goal_id = 99 is not a goal admitted"),
            "{}",
            rej.reason
        );
        assert_eq!(cmd.latest_goal_id, 1);
    }

    #[test]
    fn an_overdue_plan_ends_its_goal_and_a_new_epoch_starts_afresh() {
        let mut c = controller();
        assert!(c.on_state(&state(0, q0(), vec![1])).is_empty());
        assert_eq!(c.awaited().len(), 1);
        let out = c.expire(1, 5.0);
        let cmd = commands(&out)[0];
        let rej = cmd.latest_goal_rejected.as_ref().expect("rejected");
        assert_eq!(rej.code, "plan_timeout");
        assert!(rej.reason.contains("plan_timeout = 5 s"), "{}", rej.reason);
        // A new run on the same run id: step 0 again, with goal 1 again.
        let mut s = state(0, q0(), vec![1]);
        s.header = Some(wmra_proto::header_in("plant/main", 2));
        assert!(c.on_state(&s).is_empty(), "waits for the new run's plan");
        let mut r = plan_result(1, 0);
        r.header = Some(wmra_proto::header_in("planner/default", 2));
        let out = c.on_plan(&r);
        let cmd = commands(&out)[0];
        assert_eq!((cmd.step, cmd.goal_id, cmd.latest_goal_id), (0, 1, 1));
        assert_eq!(cmd.header.as_ref().map(|h| h.epoch), Some(2));
        assert!(cmd.latest_goal_rejected.is_none());
    }

    #[test]
    fn reference_done_once_the_path_has_ended() {
        let mut c = controller();
        c.on_plan(&plan_result(1, 0));
        let out = c.on_state(&state(999, q0(), vec![]));
        assert!(!commands(&out)[0].reference_done);
        assert_eq!(commands(&out)[0].reference_end_t, Some(1.0));
        let out = c.on_state(&state(1000, q0(), vec![]));
        assert!(commands(&out)[0].reference_done);
    }

    #[test]
    fn conflicting_plan_is_an_event_and_the_first_is_kept() {
        let mut c = controller();
        c.on_state(&state(0, q0(), vec![1]));
        c.on_plan(&plan_result(1, 0));
        let out = c.on_plan(&plan_result(1, 7));
        assert_eq!(events(&out)[0].code, "conflicting_plan");
        assert_eq!(commands(&c.on_state(&state(3, q0(), vec![])))[0].goal_id, 1);
    }

    #[test]
    fn huge_torque_is_published_with_one_warning() {
        let mut c = controller();
        let far = q0() + Vector4::new(1.0, 1.0, 1.0, 0.3);
        c.on_plan(&plan_result(1, 0));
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
