//! The dynamics service's message-driven state, free of Zenoh so that it is tested alone:
//! [`Controller`] keeps the plan results by goal, the goals still awaited, the state waiting
//! for them and the last command; [`crate::service::run`] feeds it from the bus.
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
//! - A repeated state (same step as the last answered) gets the same command again, and so
//!   does an earlier state of the same epoch (a plant resumed from its checkpoint re-sends the
//!   steps after it): the command is a pure function, so it is the one sent the first time. A
//!   state of a later epoch (a new run on the run id: epochs grow) resets everything; one of an
//!   earlier epoch is stale.

use std::collections::{BTreeMap, VecDeque};

use wmra_bus::EventSpec;
use wmra_model::chain::S;
use wmra_model::Vector5;
use wmra_proto::topics::service;
use wmra_proto::v1;
use wmra_proto::valid::{self, StateView, TorqueView};

use crate::active::{active_plan, latest_goal, KnownPlan};
use crate::control::{computed_torque, Gains, Reference};
use crate::Config;

/// Rejection codes this service gives a goal.
pub mod codes {
    /// Its PlanResult (addressed to it: its planner, its admission step) broke a field rule.
    pub const PLAN_REFUSED: &str = "plan_refused";
    /// A PlanResult not addressed to a goal of this run (another epoch, a step or a planner
    /// other than the goal's, a goal not admitted at its step): refused and dropped; it
    /// changes nothing.
    pub const UNADDRESSED_PLAN: &str = "unaddressed_plan";
    /// A second, different PlanResult for a goal whose result is known: the first is kept.
    pub const CONFLICTING_PLAN: &str = "conflicting_plan";
    /// No PlanResult within `plan_timeout`.
    pub const PLAN_TIMEOUT: &str = "plan_timeout";
}

/// Plans kept for epochs or steps not seen yet (oldest dropped beyond).
const MAX_EARLY: usize = 1024;

/// What the controller wants done after a message.
// A command per step: kept inline (a box would cost an allocation per step).
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum Output {
    /// Publish this command on `torque` (the message: [`Controller::message`]).
    Publish(TorqueView),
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
#[derive(Debug, Clone)]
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
    early: BTreeMap<EarlyKey, v1::PlanResult>,
    /// Refused results for goals at steps not seen yet: (step, planner, reason).
    early_refused: BTreeMap<EarlyKey, String>,
    /// Results of other epochs (a new run's plan may overtake its first state).
    other_epochs: VecDeque<v1::PlanResult>,
    /// The newest state that cannot be answered yet.
    pending: Option<StateView>,
    /// The last command published.
    last: Option<TorqueView>,
    /// Coordinates whose last command exceeded the effort limit (warned once per excursion);
    /// the first `dof` are used.
    over_effort: [bool; 5],
    /// The gains of `cfg.params`.
    gains: Gains,
}

/// A PlanResult's source that names no planner.
const NO_PLANNER: &str = "its header.source names no planner (\"planner/<name>\" expected)";

/// Why a PlanResult for goal `id` at `step` from `planner` is not that goal's, admitted at
/// `admitted` for `goal_planner` (when known); None when it is.
fn misaddressed(
    id: u64,
    step: u64,
    planner: Option<&str>,
    admitted: u64,
    goal_planner: Option<&str>,
) -> Option<String> {
    let Some(planner) = planner else {
        return Some(NO_PLANNER.to_string());
    };
    if step != admitted {
        return Some(format!(
            "PlanResult.step = {step}, but goal {id} was admitted at step {admitted}"
        ));
    }
    match goal_planner {
        Some(p) if p != planner => Some(format!(
            "it comes from planner {planner:?}, but goal {id} is planned by {p:?}"
        )),
        _ => None,
    }
}

/// An early PlanResult's goal id, step and planner (it is addressed to its goal when the
/// goal's admission names that step and planner).
type EarlyKey = (u64, u64, String);

/// Where a PlanResult belongs ([`Controller::address`]).
enum Address {
    /// To goal it names, awaited since this step.
    Awaited(u64),
    /// To a goal admitted at a step not seen yet.
    Early,
    /// To a goal admitted before this service's first state.
    Before,
    /// Not to this run: why.
    Unaddressed(String),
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
        let plan_key = cfg.topics.plan_all();
        let gains = cfg.params.gains();
        Self {
            gains,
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
            over_effort: [false; 5],
        }
    }

    /// The model's DOF count (4, or 5 with the rail): the entries of every joint vector on
    /// the wire.
    pub fn dof(&self) -> usize {
        self.cfg.model.dof()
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
    pub fn last(&self) -> Option<&TorqueView> {
        self.last.as_ref()
    }

    /// The TorqueCommand that carries `cmd` on the bus (this controller's source, the
    /// command's epoch, the model's DOF count of entries).
    pub fn message(&self, cmd: &TorqueView) -> v1::TorqueCommand {
        cmd.to_message(
            wmra_proto::header_in(&self.source, cmd.epoch),
            self.cfg.model.dof(),
        )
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
                let mut out = Vec::new();
                self.answer(&p, &mut out);
                out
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

    /// Where a PlanResult naming goal `id`, admitted at `step` according to it, from
    /// `planner` (its `header.source`) belongs. Only the goal's own planner, answering for the
    /// step the goal was admitted at, speaks for an awaited goal.
    fn address(&self, id: u64, step: u64, planner: Option<&str>) -> Address {
        if let Some(a) = self.awaited.get(&id) {
            return match misaddressed(id, step, planner, a.step, Some(&a.planner)) {
                Some(why) => Address::Unaddressed(why),
                None => Address::Awaited(a.step),
            };
        }
        if planner.is_none() {
            return Address::Unaddressed(NO_PLANNER.to_string());
        }
        if self.seen(step) {
            let there = self.admitted_at.get(&step).cloned().unwrap_or_default();
            return Address::Unaddressed(format!(
                "PlanResult.goal_id = {id} is not a goal admitted at PlanResult.step = {step} \
                 (admitted there: {there:?})"
            ));
        }
        if self.first_seen.is_some_and(|f| step < f) {
            // Admitted before this service joined (a restart): the history it reloads.
            return Address::Before;
        }
        Address::Early
    }

    /// A PlanResult that is not addressed to this run: refused (rate-limited) and dropped.
    fn unaddressed(id: u64, step: u64, planner: Option<&str>, why: &str) -> Vec<Output> {
        let from = planner.map_or_else(|| "a sender".to_string(), |p| format!("planner {p:?}"));
        vec![Output::Event(ev_at(
            EventSpec::refusal(
                codes::UNADDRESSED_PLAN,
                format!(
                    "a PlanResult from {from} for goal {id} (step {step}) ignored: {why}; \
                     nothing changed"
                ),
            )
            .goal(id),
            step,
            None,
        ))]
    }

    /// A received (or reloaded) PlanResult. It decides something only when it is addressed
    /// (this run's epoch, the goal's admission step, the goal's planner as its source): then
    /// a valid one is the goal's plan and one that breaks a field rule ends the goal
    /// (`plan_refused`). Anything else is refused (`unaddressed_plan`) and changes nothing.
    pub fn on_plan(&mut self, r: &v1::PlanResult) -> Vec<Output> {
        let epoch = wmra_proto::epoch_of(r);
        let planner = r
            .header
            .as_ref()
            .and_then(|h| valid::planner_of_source(&h.source));
        let planner = planner.as_deref();
        match self.epoch {
            Some(e) if epoch < e => {
                return Self::unaddressed(
                    r.goal_id,
                    r.step,
                    planner,
                    &format!("header.epoch = {epoch} is an earlier run's (this run: {e})"),
                );
            }
            Some(e) if epoch == e => {}
            _ => {
                // A later run's: keep it in case that run is the next one (its plan may
                // overtake its first state).
                if self.other_epochs.len() >= MAX_EARLY {
                    self.other_epochs.pop_front();
                }
                self.other_epochs.push_back(r.clone());
                return Vec::new();
            }
        }
        let id = r.goal_id;
        if let Some((known, first)) = self.plans.get(&id) {
            let same = first
                .as_ref()
                .is_some_and(|f| f.step == r.step && f.outcome == r.outcome);
            if same {
                // A repeat (planners re-send their results).
                return Vec::new();
            }
            // Only the goal's planner at its admission step could have a conflicting result.
            let first_planner = first.as_ref().and_then(|f| {
                f.header
                    .as_ref()
                    .and_then(|h| valid::planner_of_source(&h.source))
            });
            let other = misaddressed(id, r.step, planner, known.step, first_planner.as_deref());
            if let Some(why) = other {
                return Self::unaddressed(id, r.step, planner, &why);
            }
            let why = match first {
                Some(f) => format!("the first (step {}) is kept", f.step),
                None => "the goal had already ended rejected here".to_string(),
            };
            return vec![Output::Event(
                EventSpec::refusal(
                    codes::CONFLICTING_PLAN,
                    format!(
                        "a second, different PlanResult for goal {id} (step {}): {why}",
                        r.step
                    ),
                )
                .goal(id),
            )];
        }
        let address = self.address(id, r.step, planner);
        if let Address::Unaddressed(why) = &address {
            return Self::unaddressed(id, r.step, planner, why);
        }
        let view = wmra_wire::plan_result(r, self.cfg.model.dof());
        match (address, view) {
            (Address::Awaited(step), Ok(view)) => {
                debug_assert_eq!(step, view.step);
                self.record(id, KnownPlan::from_view(&view), Some(r.clone()))
            }
            (Address::Awaited(step), Err(e)) => {
                let reason = format!(
                    "the PlanResult from planner {:?} for goal {id} (step {step}) was refused: {e}",
                    planner.unwrap_or_default()
                );
                self.reject(id, step, codes::PLAN_REFUSED, reason)
            }
            (Address::Before, Ok(view)) => {
                self.record(id, KnownPlan::from_view(&view), Some(r.clone()))
            }
            (Address::Early, Ok(_)) => {
                if self.early.len() < MAX_EARLY {
                    self.early.insert(
                        (id, r.step, planner.unwrap_or_default().to_string()),
                        r.clone(),
                    );
                }
                Vec::new()
            }
            (Address::Early, Err(e)) => {
                // Its state has not come yet: the goal ends rejected when it does, if this
                // PlanResult turns out to be addressed to it.
                let raw = e.to_string();
                let out = Self::unaddressed(
                    id,
                    r.step,
                    planner,
                    &format!("refused ({raw}); held until step {} is seen", r.step),
                );
                if self.early_refused.len() < MAX_EARLY {
                    self.early_refused
                        .insert((id, r.step, planner.unwrap_or_default().to_string()), raw);
                }
                out
            }
            (Address::Before, Err(e)) => Self::unaddressed(
                id,
                r.step,
                planner,
                &format!("refused ({e}) for a goal admitted before this service's first state"),
            ),
            (Address::Unaddressed(_), _) => Vec::new(),
        }
    }

    /// Goal `g`, admitted at `step` for `planner`, is awaited now: the PlanResults that came
    /// before its state and are addressed to it decide it; the others for it are dropped.
    fn settle_early(&mut self, g: u64, step: u64, planner: &str, out: &mut Vec<Output>) {
        let key = (g, step, planner.to_string());
        if let Some(raw) = self.early_refused.remove(&key) {
            let reason = format!(
                "the PlanResult from planner {planner:?} for goal {g} (step {step}) was refused: {raw}"
            );
            out.extend(self.reject(g, step, codes::PLAN_REFUSED, reason));
        } else if let Some(r) = self.early.remove(&key) {
            out.extend(self.on_plan(&r));
        }
        let others = |k: &EarlyKey| k.0 == g;
        let refused: Vec<EarlyKey> = self
            .early_refused
            .keys()
            .filter(|k| others(k))
            .cloned()
            .collect();
        for k in refused {
            self.early_refused.remove(&k);
            let (_, step, from) = &k;
            let from = (!from.is_empty()).then_some(from.as_str());
            if let Address::Unaddressed(why) = self.address(g, *step, from) {
                out.extend(Self::unaddressed(g, *step, from, &why));
            }
        }
        let stray: Vec<EarlyKey> = self.early.keys().filter(|k| others(k)).cloned().collect();
        for k in stray {
            if let Some(r) = self.early.remove(&k) {
                out.extend(self.on_plan(&r));
            }
        }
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
        match valid::joint_state(msg, self.cfg.model.dof()) {
            Ok(s) => self.on_state_view(&s),
            Err(e) => vec![Output::Event(
                EventSpec::refusal(
                    "invalid_state",
                    format!("refused JointState {}: {e}", msg.step),
                )
                .at(msg.step, msg.t),
            )],
        }
    }

    /// A state already read as the contract's view (an in-process plant's).
    pub fn on_state_view(&mut self, s: &StateView) -> Vec<Output> {
        let mut out = Vec::new();
        self.on_state_view_into(s, &mut out);
        out
    }

    /// [`Controller::on_state_view`], appending the outputs to `out` (a loop that reuses one
    /// buffer).
    pub fn on_state_view_into(&mut self, s: &StateView, out: &mut Vec<Output>) {
        match self.epoch {
            Some(e) if s.epoch < e => return, // a state of an earlier run: stale
            Some(e) if s.epoch == e => {}
            _ => out.extend(self.begin_epoch(s.epoch)),
        }
        if let Some(last) = &self.last {
            if s.step == last.step {
                out.push(Output::Publish(last.clone()));
                return;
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
            self.settle_early(*g, s.step, planner, out);
        }
        // The latest goal, admitted before this service's first state (a restart) or in a
        // state it missed: its plan is needed too (the run loop re-reads the history).
        if let Some((g, planner, step)) = &s.latest {
            if !self.known.contains_key(g) && !self.awaited.contains_key(g) {
                self.awaited.insert(
                    *g,
                    Awaited {
                        step: *step,
                        planner: planner.to_string(),
                    },
                );
                self.settle_early(*g, *step, &planner.clone(), out);
            }
        }
        // Early results whose step has now been seen without admitting them name no goal.
        let stale: Vec<EarlyKey> = self
            .early
            .keys()
            .filter(|(_, step, _)| *step <= s.step)
            .cloned()
            .collect();
        for k in stale {
            // Seen now: `on_plan` refuses it (an unknown goal), or trusts it when its step came
            // before this service's first state.
            if let Some(r) = self.early.remove(&k) {
                out.extend(self.on_plan(&r));
            }
        }
        self.early_refused.retain(|(_, step, _), _| *step > s.step);
        if self.blocked(s.step) {
            if self.pending.as_ref().is_none_or(|p| p.step <= s.step) {
                self.pending = Some(s.clone());
            }
            return;
        }
        if self.pending.as_ref().is_some_and(|p| p.step <= s.step) {
            self.pending = None;
        }
        // The Events first (a plan_refused goes out before the command that ends its goal).
        self.answer(s, out);
    }

    /// True when a goal admitted at or before `step` has no known result.
    fn blocked(&self, step: u64) -> bool {
        self.awaited.values().any(|a| a.step <= step)
    }

    /// Compute and record the command for `s`, appending it (then its Events) to `out`.
    fn answer(&mut self, s: &StateView, out: &mut Vec<Output>) {
        let at = out.len();
        let (goal_id, reference, end) = match active_plan(&self.known, s.step) {
            Some((id, tr)) => (id, Reference::from(tr.sample(s.t)), Some(tr.end_time())),
            None => (0, Reference::hold(s.q), None),
        };
        let torque = computed_torque(&self.cfg.model, &self.gains, &s.q, &s.qd, &reference);
        let dof = self.cfg.model.dof();
        let names = self.cfg.model.joint_names();
        let bad_ref = [("q_ref", &reference.q), ("qd_ref", &reference.qd)]
            .into_iter()
            .find_map(|(n, v)| {
                v.iter()
                    .take(dof)
                    .position(|x| !x.is_finite())
                    .map(|i| (n, i, v[i]))
            });
        if let Some((field, i, value)) = torque.first_non_finite().or(bad_ref) {
            out.push(Output::Event(
                EventSpec::error(
                    "nonfinite_torque",
                    format!(
                        "TorqueCommand {}: {field}[{i}] ({}) = {value}, not finite: no command \
                         published (goal {goal_id})",
                        s.step,
                        names.get(i).copied().unwrap_or("?")
                    ),
                )
                .goal(goal_id)
                .at(s.step, s.t),
            ));
            return;
        }
        let effort = self.cfg.model.effort_limits();
        for j in 0..dof {
            let over = torque.tau[j].abs() > effort[j];
            if over && !self.over_effort[j] {
                // The revolute joints take a torque; the track (`y_b` or `s`) and the rail
                // (`z_b`) are prismatic and take a force.
                let unit = if j >= S { "N" } else { "N·m" };
                out.push(Output::Event(
                    EventSpec::warn(
                        "effort_limit",
                        format!(
                            "TorqueCommand {}: tau[{j}] ({}) = {:.6} {unit} exceeds the effort \
                             limit {} {unit}; published unclamped (further excesses of this \
                             coordinate are not reported until it is back within the limit)",
                            s.step, names[j], torque.tau[j], effort[j]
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
                    let rejected = p.rejection.clone();
                    let done = rejected.is_none()
                        && id == goal_id
                        && end.is_some_and(|e| s.t + 1e-12 >= e);
                    (id, rejected, done)
                }
            };
        // The first `dof` entries, zero beyond: the command as the wire carries it.
        let pad = |v: &Vector5<f64>| {
            let mut o = Vector5::zeros();
            o.rows_mut(0, dof).copy_from(&v.rows(0, dof));
            o
        };
        let cmd = TorqueView {
            epoch: s.epoch,
            step: s.step,
            tau: pad(&torque.tau),
            feedforward: Some(pad(&torque.feedforward)),
            feedback: Some(pad(&torque.feedback)),
            q_ref: Some(pad(&reference.q)),
            qd_ref: Some(pad(&reference.qd)),
            goal_id,
            reference_end_t: end,
            latest_goal_id,
            latest_goal_rejected,
            reference_done,
        };
        self.last = Some(cmd.clone());
        // The command goes out before its Events.
        if at == out.len() {
            out.push(Output::Publish(cmd));
        } else {
            out.insert(at, Output::Publish(cmd));
        }
    }
}
