//! The plant's decisions as one I/O-free state machine: [`Plant::on`] takes one input (a
//! message, a liveliness change, the passing of time) with the instant it happened and returns
//! what to publish, write, wait or end with. No Zenoh, no clock read: the instant is handed in.
//! [`crate::run`] drives it from the bus, `wmra run --fused` from an in-memory queue; both get
//! every decision (admission, the torque verdict and safe hold, re-sends, pauses, the end of the
//! run and its words) from here.

use std::collections::BTreeSet;
use std::time::Duration;

use tokio::time::Instant;
use wmra_bus::EventSpec;
use wmra_model::Vector5;
use wmra_proto::topics::{service, Topics};
use wmra_proto::{v1, valid};

use crate::checkpoint::Checkpoint;
use crate::clock::{Clock, StepEnd, TorqueVerdict};
use crate::faults::{Fault, Kind, PlantFaults};
use crate::goals::WaitingGoals;
use crate::history::History;
use crate::params::{ClockModeParam, OverrunParam};
use crate::Outcome;

/// A step that takes longer than this in wall time counts as held up (the plant's summary
/// gives how many and their wall time in all): about ten lockstep steps across machines.
pub const SLOW_STEP: Duration = Duration::from_millis(20);

/// A torque command as it came.
#[derive(Debug, Clone, Copy)]
enum Torque<'a> {
    Wire(&'a v1::TorqueCommand),
    View(&'a valid::TorqueView),
}

/// One input of the plant.
#[derive(Debug)]
pub enum Input<'a> {
    /// A payload on `goal` (decoded, or why not).
    Goal(Result<v1::Goal, wmra_proto::DecodeError>),
    /// A TorqueCommand on `torque`.
    Torque(&'a v1::TorqueCommand),
    /// A torque command already read as the contract's view (an in-process controller's).
    Command(&'a valid::TorqueView),
    /// A ClockControl on `control`.
    Control(v1::ClockControl),
    /// The planners' liveliness tokens alive now.
    Planners(&'a BTreeSet<String>),
    /// The dynamics services' liveliness tokens alive now.
    Dynamics(&'a BTreeSet<String>),
    /// Time passed (a deadline of [`Plant::next_deadline`] may be due).
    Tick,
}

/// What the plant does, in order.
#[derive(Debug, Clone)]
pub enum Output {
    /// Publish on `admission/<planner>`.
    Admission {
        /// The planner addressed.
        planner: String,
        /// The message.
        msg: v1::Admission,
    },
    /// Publish on `state` (the message: [`wmra_proto::valid::StateView::to_message`] with
    /// [`Plant::header`]).
    State(valid::StateView),
    /// Publish on `clock`.
    Clock(v1::ClockStatus),
    /// Publish an Event.
    Event(EventSpec<'static>),
    /// Write the checkpoint (a failure is the adapter's `checkpoint_failed` Event).
    Checkpoint {
        /// The checkpoint.
        checkpoint: Box<Checkpoint>,
        /// The sim time of its step.
        t: f64,
    },
    /// Wait this long before the next output (an injected delay).
    Sleep(Duration),
    /// The run is over (always the last output).
    End(Box<Outcome>),
}

/// Where the run stands.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    /// Goals are taken; sim time has not started.
    Before,
    /// Waiting for the torque of the current step.
    Stepping(Step),
    /// Over.
    Ended,
}

/// The wait for one step's torque.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Step {
    /// The command's torque once accepted (or the safe hold of a refused one).
    tau: Option<Vector5<f64>>,
    /// Lockstep: give up at this instant without a torque (`step_timeout`).
    give_up: Instant,
    /// Lockstep: re-send the state at this instant without a torque (`peer_timeout`).
    resend: Instant,
    /// Lockstep: re-sends so far.
    resent: u32,
    /// Lockstep: paused because no dynamics is alive.
    peer_paused: bool,
    /// Realtime: the step's wall-clock deadline.
    deadline: Instant,
}

/// The plant's I/O-free core: its [`Clock`], the goals waiting for their planner, its fault
/// schedule and its step history.
#[derive(Debug, Clone)]
pub struct Plant {
    clock: Clock,
    topics: Topics,
    header: v1::Header,
    waiting: WaitingGoals,
    faults: PlantFaults,
    history: Option<History>,
    checkpointing: bool,
    planners: BTreeSet<String>,
    dynamics: BTreeSet<String>,
    phase: Phase,
    /// Realtime: the instant sim time started, and its step.
    wall_start: Option<Instant>,
    start_step: u64,
    /// Realtime: the latest step completion, the largest lag behind the schedule so far, and
    /// the step the run fell back to lockstep at (`on_overrun = "lockstep"`).
    last_wall: Option<Instant>,
    max_lag_seen: Duration,
    fell_back: Option<u64>,
    /// When the current step's state was published, and the longest wall time a step took
    /// from its state to the next one so far (its step; pauses count).
    step_began: Option<Instant>,
    longest_step: Option<(u64, Duration)>,
    /// Steps that took longer than [`SLOW_STEP`] of wall time, and their wall time in all.
    slow_steps: (u64, Duration),
    /// `max_lag` as a duration.
    max_lag: Duration,
    /// Realtime: the torque held over a step whose command missed its deadline.
    held: Vector5<f64>,
    /// Delays asked for within the current input (deadlines count from after them).
    slept: Duration,
    /// `peer_timeout` and `step_timeout` as durations.
    peer_timeout: Duration,
    step_timeout: Duration,
}

impl Plant {
    /// A plant on `clock` (new or resumed) publishing as `plant/<instance>` on `topics`;
    /// `checkpointing`: ask for checkpoints.
    pub fn new(clock: Clock, topics: Topics, instance: &str, checkpointing: bool) -> Self {
        let params = clock.params();
        let history = Some(History::new(
            usize::try_from(params.history_steps).unwrap_or(usize::MAX),
            clock.dof(),
        ));
        let faults = PlantFaults::new(&params.faults);
        let header =
            wmra_proto::header_in(&format!("{}/{instance}", service::PLANT), clock.epoch());
        let held = clock.hold_torque();
        let peer_timeout = Duration::from_secs_f64(params.peer_timeout);
        let step_timeout = Duration::from_secs_f64(params.step_timeout);
        let max_lag = Duration::from_secs_f64(params.max_lag);
        Self {
            max_lag,
            start_step: 0,
            last_wall: None,
            max_lag_seen: Duration::ZERO,
            fell_back: None,
            step_began: None,
            longest_step: None,
            slow_steps: (0, Duration::ZERO),
            peer_timeout,
            step_timeout,
            clock,
            topics,
            header,
            waiting: WaitingGoals::default(),
            faults,
            history,
            checkpointing,
            planners: BTreeSet::new(),
            dynamics: BTreeSet::new(),
            phase: Phase::Before,
            wall_start: None,
            held,
            slept: Duration::ZERO,
        }
    }

    /// Keep no step history (a run that nobody can query: the fused run).
    pub fn without_history(mut self) -> Self {
        self.history = None;
        self
    }

    /// The clock.
    pub fn clock(&self) -> &Clock {
        &self.clock
    }

    /// The header of the plant's messages.
    pub fn header(&self) -> &v1::Header {
        &self.header
    }

    /// The step history (None: kept by nobody).
    pub fn history(&self) -> Option<&History> {
        self.history.as_ref()
    }

    /// True once sim time runs (after [`Plant::start`]).
    pub fn running(&self) -> bool {
        matches!(self.phase, Phase::Stepping(_))
    }

    /// True while the current step waits for its torque (a torque input is wanted).
    pub fn wants_torque(&self) -> bool {
        matches!(self.phase, Phase::Stepping(s) if s.tau.is_none())
    }

    /// True while liveliness changes of the dynamics services matter (a lockstep run).
    pub fn watches_dynamics(&self) -> bool {
        self.running() && !self.realtime()
    }

    /// True while goals wait for their planner's token.
    pub fn has_waiting_goals(&self) -> bool {
        !self.waiting.is_empty()
    }

    /// The earliest instant at which [`Input::Tick`] has something to do.
    pub fn next_deadline(&self) -> Option<Instant> {
        let goals = self.waiting.next_deadline();
        let step = match self.phase {
            Phase::Stepping(s) if self.realtime() => Some(s.deadline),
            Phase::Stepping(s) if s.tau.is_none() => Some(s.give_up.min(s.resend)),
            _ => None,
        };
        match (goals, step) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        }
    }

    /// Paced to the wall clock now (a realtime run that has not fallen back to lockstep).
    fn realtime(&self) -> bool {
        self.paced() && self.fell_back.is_none()
    }

    /// Started as a realtime run.
    fn paced(&self) -> bool {
        self.clock.params().mode == ClockModeParam::Realtime
    }

    /// A realtime run's pacing, for its final reason: the real-time factor (sim seconds per
    /// wall second), the largest lag behind the schedule, the fallback to lockstep if any.
    fn pacing(&self) -> Option<String> {
        if !self.paced() {
            return None;
        }
        let mut text = format!(
            "real-time factor {}, max lag {:.4} s (max_lag = {} s)",
            self.realtime_factor()
                .map_or_else(|| "n/a".to_string(), |f| format!("{f:.4}")),
            self.max_lag_seen.as_secs_f64(),
            self.clock.params().max_lag
        );
        if let Some(k) = self.fell_back {
            text.push_str(&format!("; in lockstep from step {k} (max_lag exceeded)"));
        }
        Some(text)
    }

    /// Sim seconds per wall second from the start to the latest step completed.
    fn realtime_factor(&self) -> Option<f64> {
        let (start, last) = (self.wall_start?, self.last_wall?);
        let wall = last.saturating_duration_since(start).as_secs_f64();
        let sim = (self.clock.step() - self.start_step.min(self.clock.step())) as f64
            * self.clock.params().dt;
        (wall > 0.0).then(|| sim / wall)
    }

    /// `reason`, with the pacing of a realtime run.
    fn with_pacing(&self, reason: &str) -> String {
        match self.pacing() {
            Some(p) => format!("{reason}; {p}"),
            None => reason.to_string(),
        }
    }

    /// The plant's ClockStatus in `phase` (a FINISHED one carries the torque of its last step
    /// and is kept in the history).
    pub fn clock_status(
        &mut self,
        phase: v1::ClockPhase,
        reason: &str,
        success: bool,
    ) -> v1::ClockStatus {
        let finished = phase == v1::ClockPhase::Finished;
        let clock = &self.clock;
        let msg = v1::ClockStatus {
            header: Some(self.header.clone()),
            mode: if self.realtime() {
                v1::ClockMode::Realtime
            } else {
                v1::ClockMode::Lockstep
            } as i32,
            phase: phase as i32,
            step: clock.step(),
            t: clock.t(),
            reason: reason.to_string(),
            missed_deadlines: clock.missed_deadlines(),
            success,
            final_tau: if finished {
                self.history
                    .as_ref()
                    .and_then(|h| h.torque_of(clock.step()))
                    .unwrap_or_default()
            } else {
                Vec::new()
            },
        };
        if finished {
            if let Some(h) = self.history.as_mut() {
                h.on_finished(msg.clone());
            }
        }
        msg
    }

    /// How the run ended, now, with `success` and `reason`.
    pub fn outcome(&self, success: bool, reason: &str) -> Outcome {
        let clock = &self.clock;
        Outcome {
            last_step: clock.step(),
            t: clock.t(),
            success,
            reason: reason.to_string(),
            missed_deadlines: clock.missed_deadlines(),
            realtime_factor: self.paced().then(|| self.realtime_factor()).flatten(),
            max_lag: self.paced().then_some(self.max_lag_seen.as_secs_f64()),
            fell_back_at: self.fell_back,
            longest_step: self.longest_step.map(|(k, d)| (k, d.as_secs_f64())),
            slow_steps: (self.slow_steps.0, self.slow_steps.1.as_secs_f64()),
            final_state: *clock.state(),
            rejection: if success {
                None
            } else {
                clock.rejection_of_latest()
            },
        }
    }

    /// The end by the `shutdown` signal.
    pub fn shutdown(&mut self) -> Outcome {
        let reason = match self.phase {
            Phase::Before => "shutdown before the first goal",
            _ => "shutdown",
        };
        self.phase = Phase::Ended;
        self.outcome(false, reason)
    }

    /// Start sim time at `now` (the first goal is in, or the run starts at once): RUNNING, then
    /// the first step's checkpoint and state.
    pub fn start(&mut self, now: Instant, resumed: bool) -> Vec<Output> {
        self.slept = Duration::ZERO;
        let mut out = Vec::new();
        let started = if resumed {
            format!("resumed from its checkpoint at step {}", self.clock.step())
        } else {
            "started".to_string()
        };
        let status = self.clock_status(v1::ClockPhase::Running, &started, false);
        out.push(Output::Clock(status));
        self.faults.skip_before(self.clock.step());
        self.wall_start = Some(now);
        self.start_step = self.clock.step();
        self.held = self.clock.hold_torque();
        self.begin_step(now, &mut out);
        out
    }

    /// Take one input at `now`.
    pub fn on(&mut self, now: Instant, input: Input<'_>) -> Vec<Output> {
        let mut out = Vec::new();
        self.on_into(now, input, &mut out);
        out
    }

    /// [`Plant::on`], appending the outputs to `out` (a loop that reuses one buffer).
    pub fn on_into(&mut self, now: Instant, input: Input<'_>, out: &mut Vec<Output>) {
        self.slept = Duration::ZERO;
        if self.phase == Phase::Ended {
            return;
        }
        match input {
            Input::Goal(Ok(goal)) => self.on_goal(now, goal, out),
            Input::Goal(Err(e)) => out.push(Output::Event(wmra_bus::refused(
                &self.topics.goal(),
                &e,
                e.code(),
            ))),
            Input::Planners(alive) => {
                if self.planners != *alive {
                    self.planners = alive.clone();
                }
                self.settle_waiting(now, out);
            }
            Input::Dynamics(alive) => {
                if self.dynamics != *alive {
                    self.dynamics = alive.clone();
                }
                self.on_dynamics(now, out);
            }
            Input::Torque(cmd) => self.on_torque(Torque::Wire(cmd), out),
            Input::Command(v) => self.on_torque(Torque::View(v), out),
            Input::Control(c) => self.on_control(c, out),
            Input::Tick => self.on_tick(now, out),
        }
        self.maybe_step(now, out);
    }

    /// A goal from a client: refused at once when its fields are invalid, admitted when its
    /// planner is alive, else it waits (at most `planner_timeout`) for that planner's token.
    fn on_goal(&mut self, now: Instant, goal: v1::Goal, out: &mut Vec<Output>) {
        match self.clock.check_goal(&goal) {
            Err(reason) => refuse_goal(goal.id, reason, out),
            Ok(planner) => {
                if self.waiting.contains(goal.id) {
                    let reason = format!(
                        "goal refused: Goal.id = {} is already waiting for planner {planner:?}",
                        goal.id
                    );
                    refuse_goal(goal.id, reason, out);
                    return;
                }
                let key = self.topics.alive(service::PLANNER, &planner);
                if self.planners.contains(&key) {
                    self.admit(&goal, out);
                } else if self.waiting.is_full() {
                    let reason = format!(
                        "goal refused: Goal.planner = {planner:?} has no live token yet, and \
                         {} goals already wait for their planners (at most {} wait at once)",
                        crate::goals::MAX_WAITING,
                        crate::goals::MAX_WAITING
                    );
                    refuse_goal(goal.id, reason, out);
                } else {
                    let wait = Duration::from_secs_f64(self.clock.params().planner_timeout);
                    self.waiting.push(goal, planner, key, now + wait);
                }
            }
        }
    }

    fn admit(&mut self, goal: &v1::Goal, out: &mut Vec<Output>) {
        match self.clock.admit(goal) {
            Ok(adm) => {
                // On disk before anyone hears of it: a plant resumed later still has the goal.
                self.push_checkpoint(out);
                let ev = match adm.late_by {
                    None => EventSpec::info(
                        "goal_admitted",
                        format!(
                            "goal {} admitted at step {} (t = {:.6} s)",
                            goal.id, adm.step, adm.t
                        ),
                    ),
                    Some(late) => EventSpec::warn(
                        "goal_late",
                        format!(
                            "goal {} asked for start_time {:.6} s but arrived late: admitted at step {} (t = {:.6} s), {:.6} s later",
                            goal.id,
                            adm.t - late,
                            adm.step,
                            adm.t,
                            late
                        ),
                    ),
                };
                out.push(Output::Event(ev.goal(goal.id).at(adm.step, adm.t)));
            }
            Err(reason) => refuse_goal(goal.id, reason, out),
        }
    }

    /// Admit the waiting goals whose planner is alive; refuse those past their deadline.
    fn settle_waiting(&mut self, now: Instant, out: &mut Vec<Output>) {
        if self.waiting.is_empty() {
            return;
        }
        let (ready, expired) = self.waiting.settle(&self.planners, now);
        for goal in ready {
            self.admit(&goal, out);
        }
        for (goal, planner) in expired {
            let names: Vec<&str> = self
                .planners
                .iter()
                .filter_map(|k| k.rsplit('/').next())
                .collect();
            let reason = format!(
                "goal {} refused: Goal.planner = {planner:?} names no live planner: no liveliness token {} within planner_timeout = {} s (planners alive: {names:?})",
                goal.id,
                self.topics.alive(service::PLANNER, &planner),
                self.clock.params().planner_timeout
            );
            refuse_goal(goal.id, reason, out);
        }
    }

    /// Lockstep: no dynamics alive pauses sim time while the step waits; one back resumes it
    /// (and re-sends the state).
    fn on_dynamics(&mut self, now: Instant, out: &mut Vec<Output>) {
        if !self.watches_dynamics() {
            return;
        }
        let Phase::Stepping(mut s) = self.phase else {
            return;
        };
        let (k, t) = (self.clock.step(), self.clock.t());
        let any = !self.dynamics.is_empty();
        if !any && !s.peer_paused && s.tau.is_none() {
            s.peer_paused = true;
            let msg = format!("dynamics went silent (its liveliness token disappeared) while step {k} waited for its torque: sim time paused at t = {t:.6} s");
            out.push(Output::Event(
                EventSpec::warn("peer_lost", msg.clone()).at(k, t),
            ));
            let status = self.clock_status(v1::ClockPhase::Paused, &msg, false);
            out.push(Output::Clock(status));
            self.phase = Phase::Stepping(s);
        } else if any && s.peer_paused {
            s.peer_paused = false;
            let msg = format!("dynamics is back: resuming at step {k}");
            out.push(Output::Event(
                EventSpec::info("peer_back", msg.clone()).at(k, t),
            ));
            let status = self.clock_status(v1::ClockPhase::Running, &msg, false);
            out.push(Output::Clock(status));
            self.push_state(out);
            s.resend = now + self.slept + self.peer_timeout();
            self.phase = Phase::Stepping(s);
        }
    }

    fn peer_timeout(&self) -> Duration {
        self.peer_timeout
    }

    /// A torque command while the current step waits for one: an injected drop, ignored
    /// (another step's or run's), accepted, or refused (the safe hold is applied instead).
    fn on_torque(&mut self, cmd: Torque<'_>, out: &mut Vec<Output>) {
        let Phase::Stepping(mut s) = self.phase else {
            return;
        };
        if s.tau.is_some() {
            return;
        }
        let k = self.clock.step();
        let (step, epoch) = match cmd {
            Torque::Wire(c) => (c.step, wmra_proto::epoch_of(c)),
            Torque::View(v) => (v.step, v.epoch),
        };
        let ours = step == k && epoch == self.clock.epoch();
        if ours && !self.realtime() {
            if let Some(f) = self.faults.take(k, |f| matches!(f, Kind::DropTorque)) {
                out.push(self.fault_event(&f));
                return;
            }
        }
        let verdict = match cmd {
            Torque::Wire(c) => self.clock.check_torque(c),
            Torque::View(v) => self.clock.check_torque_view(v),
        };
        match verdict {
            TorqueVerdict::Accept(tau) => s.tau = Some(tau),
            TorqueVerdict::Ignore => {
                // Another step's or another run's: counted (rate-limited), never applied.
                out.push(Output::Event(
                    EventSpec::info(
                        "torque_ignored",
                        format!(
                            "TorqueCommand for step {step} of epoch {epoch} ignored: the plant waits for step {k} of epoch {}",
                            self.clock.epoch()
                        ),
                    )
                    .folded(),
                ));
            }
            TorqueVerdict::Refuse(reason, hold) => {
                out.push(Output::Event(
                    EventSpec::error(
                        "torque_refused",
                        format!("{reason}; applying the safe hold (gravity compensation + brake) for this step"),
                    )
                    .at(k, self.clock.t()),
                ));
                s.tau = Some(hold);
            }
        }
        self.phase = Phase::Stepping(s);
    }

    fn on_control(&mut self, c: v1::ClockControl, out: &mut Vec<Output>) {
        if !self.running() {
            return;
        }
        match v1::ControlCommand::try_from(c.command) {
            Ok(v1::ControlCommand::Pause) => {
                self.clock.set_user_pause(true);
                let status =
                    self.clock_status(v1::ClockPhase::Paused, "paused by a PAUSE command", false);
                out.push(Output::Clock(status));
            }
            Ok(v1::ControlCommand::Resume) => {
                self.clock.set_user_pause(false);
                let status = self.clock_status(
                    v1::ClockPhase::Running,
                    "resumed by a RESUME command",
                    false,
                );
                out.push(Output::Clock(status));
            }
            Ok(v1::ControlCommand::Stop) => self.clock.request_stop(),
            _ => out.push(Output::Event(EventSpec::refusal(
                "control_refused",
                format!(
                    "ClockControl.command = {} is not one of 1 (pause), 2 (resume), 3 (stop)",
                    c.command
                ),
            ))),
        }
    }

    /// The deadlines due at `now`: giving up on a step, goals that waited too long, re-sending
    /// the state, a realtime step's deadline.
    fn on_tick(&mut self, now: Instant, out: &mut Vec<Output>) {
        if let Phase::Stepping(s) = self.phase {
            if !self.realtime() && s.tau.is_none() && now >= s.give_up {
                let k = self.clock.step();
                let alive: Vec<&String> = self.dynamics.iter().collect();
                let reason = format!(
                    "no torque for step {k} on {} within step_timeout = {} s (dynamics alive: {alive:?}): the run is abandoned",
                    self.topics.torque(),
                    self.clock.params().step_timeout
                );
                out.push(Output::Event(
                    EventSpec::error("run_abandoned", reason.clone()).at(k, self.clock.t()),
                ));
                self.end(false, &reason, out);
                return;
            }
        }
        if self.waiting.next_deadline().is_some_and(|d| now >= d) {
            self.settle_waiting(now, out);
        }
        let Phase::Stepping(mut s) = self.phase else {
            return;
        };
        if self.realtime() {
            if now >= s.deadline {
                let lag = now.saturating_duration_since(s.deadline);
                self.max_lag_seen = self.max_lag_seen.max(lag);
                if lag > self.max_lag {
                    self.overrun(now, s, lag, out);
                    return;
                }
                let tau = match s.tau {
                    Some(t) => t,
                    None => {
                        self.missed_deadline(out);
                        self.held
                    }
                };
                self.held = tau;
                self.complete_step(now, tau, out);
            }
        } else if s.tau.is_none() && now >= s.resend {
            s.resend = now + self.peer_timeout();
            if !s.peer_paused {
                s.resent += 1;
                let k = self.clock.step();
                // Folded by the bus (one a second per code), as every repeated Event.
                out.push(Output::Event(
                    EventSpec::warn(
                        "torque_timeout",
                        format!(
                            "no torque for step {k} after {:.3} s (peer_timeout): re-sending the state ({} time(s))",
                            self.peer_timeout().as_secs_f64() * f64::from(s.resent),
                            s.resent
                        ),
                    )
                    .at(k, self.clock.t())
                    .folded(),
                ));
                self.phase = Phase::Stepping(s);
                self.push_state(out);
                return;
            }
            self.phase = Phase::Stepping(s);
        }
    }

    /// Realtime: the current step is `lag` behind its schedule, beyond `max_lag`: the run ends
    /// (`on_overrun = "fail"`) or goes on in lockstep from this step.
    fn overrun(&mut self, now: Instant, mut s: Step, lag: Duration, out: &mut Vec<Output>) {
        let (k, t) = (self.clock.step(), self.clock.t());
        let behind = format!(
            "step {k} (t = {t:.6} s) is {:.4} s behind the wall clock, beyond max_lag = {} s",
            lag.as_secs_f64(),
            self.clock.params().max_lag
        );
        match self.clock.params().on_overrun {
            OverrunParam::Fail => {
                out.push(Output::Event(
                    EventSpec::error("realtime_overrun", format!("{behind}: the run ends"))
                        .at(k, t),
                ));
                self.end(false, &format!("realtime overrun: {behind}"), out);
            }
            OverrunParam::Lockstep => {
                self.fell_back = Some(k);
                out.push(Output::Event(
                    EventSpec::warn(
                        "realtime_overrun",
                        format!("{behind}: the run goes on in lockstep from step {k}"),
                    )
                    .at(k, t),
                ));
                let status = self.clock_status(
                    v1::ClockPhase::Running,
                    &format!("in lockstep from step {k} (realtime overrun)"),
                    false,
                );
                out.push(Output::Clock(status));
                match s.tau {
                    Some(tau) => self.complete_step(now, tau, out),
                    None => {
                        // Wait for this step's torque as a lockstep run does.
                        s.give_up = now + self.step_timeout;
                        s.resend = now + self.peer_timeout();
                        self.phase = Phase::Stepping(s);
                    }
                }
            }
        }
    }

    /// Realtime: no torque for the current step by its deadline: the last one is held.
    fn missed_deadline(&mut self, out: &mut Vec<Output>) {
        self.clock.count_missed_deadline();
        let (k, t) = (self.clock.step(), self.clock.t());
        // The Event is folded by the bus (one a second per code). The ClockStatus (which
        // carries the count) goes out at the 1st, 2nd, 4th, ... miss: the clock topic has no
        // folding, and one status per miss would flood it.
        out.push(Output::Event(
            EventSpec::warn(
                "deadline_missed",
                format!(
                    "no torque for step {k} by its deadline: holding the last one ({} missed so far)",
                    self.clock.missed_deadlines()
                ),
            )
            .at(k, t)
            .folded(),
        ));
        if self.clock.missed_deadlines().is_power_of_two() {
            let status = self.clock_status(v1::ClockPhase::Running, "deadline missed", false);
            out.push(Output::Clock(status));
        }
    }

    /// Lockstep: step once the torque is in and no PAUSE holds it.
    fn maybe_step(&mut self, now: Instant, out: &mut Vec<Output>) {
        if self.realtime() {
            return;
        }
        if let Phase::Stepping(Step { tau: Some(tau), .. }) = self.phase {
            if !self.clock.user_paused() {
                self.complete_step(now, tau, out);
            }
        }
    }

    /// The torque of the current step is `tau`: the end-of-step test, else integrate and
    /// begin the next step.
    fn complete_step(&mut self, now: Instant, tau: Vector5<f64>, out: &mut Vec<Output>) {
        let (k, t) = (self.clock.step(), self.clock.t());
        if self.paced() {
            self.last_wall = Some(now);
        }
        if let Some(h) = self.history.as_mut() {
            h.on_torque(k, &tau);
        }
        if let Some(f) = self.faults.take(k, |f| matches!(f, Kind::DelayTorque(_))) {
            if let Kind::DelayTorque(ms) = f.kind {
                out.push(self.fault_event(&f));
                self.sleep(Duration::from_millis(ms), out);
            }
        }
        if let Some((id, reason)) = self.clock.new_rejection() {
            out.push(Output::Event(
                EventSpec::error("goal_rejected", format!("goal {id} was rejected: {reason}"))
                    .goal(id)
                    .at(k, t),
            ));
        }
        if let Some(end) = self.clock.end_of_step() {
            let (success, reason) = end.verdict();
            let reason = self.with_pacing(&reason);
            if matches!(end, StepEnd::Finished(..)) {
                let status = self.clock_status(v1::ClockPhase::Finished, &reason, success);
                out.push(Output::Clock(status));
                out.push(Output::Event(if success {
                    EventSpec::info("run_finished", reason.clone()).at(k, t)
                } else {
                    EventSpec::error("run_failed", reason.clone()).at(k, t)
                }));
                self.phase = Phase::Ended;
                out.push(Output::End(Box::new(self.outcome(success, &reason))));
            } else {
                self.end(success, &reason, out);
            }
            return;
        }
        if let Err(e) = self.clock.advance(&tau) {
            let reason = format!("integration failed at step {k}: {e}");
            out.push(Output::Event(
                EventSpec::error("integration_failed", reason.clone()).at(k, t),
            ));
            self.end(false, &reason, out);
            return;
        }
        self.begin_step(now, out);
    }

    /// FINISHED with `reason`, and the end.
    fn end(&mut self, success: bool, reason: &str, out: &mut Vec<Output>) {
        let reason = &self.with_pacing(reason);
        let status = self.clock_status(v1::ClockPhase::Finished, reason, success);
        out.push(Output::Clock(status));
        self.phase = Phase::Ended;
        out.push(Output::End(Box::new(self.outcome(success, reason))));
    }

    /// The current step begins: its checkpoint (every `checkpoint_every` steps), its
    /// admissions and state, and the wait for its torque.
    fn begin_step(&mut self, now: Instant, out: &mut Vec<Output>) {
        let k = self.clock.step();
        if let Some(began) = self.step_began {
            let took = now.saturating_duration_since(began);
            if self.longest_step.is_none_or(|(_, d)| took > d) {
                self.longest_step = Some((k.saturating_sub(1), took));
            }
            if took > SLOW_STEP {
                self.slow_steps.0 += 1;
                self.slow_steps.1 += took;
            }
        }
        self.step_began = Some(now);
        if k.is_multiple_of(self.clock.params().checkpoint_every) {
            self.push_checkpoint(out);
        }
        self.push_state(out);
        let from = now + self.slept;
        let dt = self.clock.params().dt;
        // Counted from the step sim time started at (a resumed run starts its schedule anew).
        let done = (k - self.start_step.min(k) + 1) as f64;
        let deadline = self.wall_start.unwrap_or(now) + Duration::from_secs_f64(dt * done);
        self.phase = Phase::Stepping(Step {
            tau: None,
            give_up: from + self.step_timeout,
            resend: from + self.peer_timeout(),
            resent: 0,
            peer_paused: false,
            deadline,
        });
    }

    /// The admissions of the current step (a planner plans from them while the dynamics
    /// service waits), then its state — unless an injected fault delays or drops it.
    fn push_state(&mut self, out: &mut Vec<Output>) {
        for (planner, msg) in self.clock.admission_messages(&self.header) {
            out.push(Output::Admission { planner, msg });
        }
        let msg = self.clock.state_view();
        if let Some(h) = self.history.as_mut() {
            h.on_state(&msg.to_message(self.header.clone(), self.clock.dof()));
        }
        let k = msg.step;
        if let Some(f) = self.faults.take(k, |f| matches!(f, Kind::DelayState(_))) {
            if let Kind::DelayState(ms) = f.kind {
                out.push(self.fault_event(&f));
                self.sleep(Duration::from_millis(ms), out);
            }
        }
        if let Some(f) = self.faults.take(k, |f| matches!(f, Kind::DropState)) {
            out.push(self.fault_event(&f));
            return;
        }
        out.push(Output::State(msg));
    }

    fn sleep(&mut self, d: Duration, out: &mut Vec<Output>) {
        self.slept += d;
        out.push(Output::Sleep(d));
    }

    fn push_checkpoint(&self, out: &mut Vec<Output>) {
        if self.checkpointing {
            out.push(Output::Checkpoint {
                checkpoint: Box::new(self.clock.checkpoint(self.topics.run())),
                t: self.clock.t(),
            });
        }
    }

    /// Say that a fault was injected (an Event in the record).
    fn fault_event(&self, f: &Fault) -> Output {
        Output::Event(EventSpec::warn("fault_injected", f.describe()).at(f.step, self.clock.t()))
    }
}

/// A goal refused: an Event, rate-limited per code (a storm of bad goals costs a counter each,
/// not a log line and a message each).
fn refuse_goal(id: u64, reason: String, out: &mut Vec<Output>) {
    out.push(Output::Event(
        EventSpec::error("goal_refused", reason).goal(id).folded(),
    ));
}
