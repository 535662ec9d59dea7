//! The bridge's decisions as one I/O-free state machine: [`Core::on`] takes one input (a
//! payload from one of its six subscriptions, the answers of a history query it asked for, the
//! passing of time) with the instant it happened and returns what to publish, hand to the
//! Rerun thread, ask the plant's history for, or end with. No Zenoh, no clock read; the record's
//! writer is handed in ([`Recorder`] pairs states and torques into its lines). [`crate::run`]
//! carries the outputs out on the bus.
//!
//! Its rules: one run epoch per record (the first state or clock status fixes it); every
//! message checked with `wmra_proto::valid`; steps missing (a state two ahead of the next line,
//! or a second without any) fetched from the plant's `state/history`; after `ClockStatus
//! FINISHED`, every line through its step written (the last step's torque from the status
//! itself), then `linger` seconds for what follows; lines still missing `finish_timeout` after
//! the last state or torque: one more history fetch, then the end with what is there.

use std::io::Write;
use std::time::Duration;

use tokio::time::Instant;
use wmra_bus::{Answers, EventSpec};
use wmra_proto::topics::Topics;
use wmra_proto::{v1, valid, DecodeError};

use crate::joints::Joints;
use crate::lookup::Times;
use crate::recorder::{Notice, Recorder, StateRec, StepRecord, TorqueRec};
use crate::telemetry::Msg;

/// One input of the bridge.
#[derive(Debug)]
pub enum Input {
    /// A payload on `state`.
    State(Result<v1::JointState, DecodeError>),
    /// A payload on `torque`.
    Torque(Result<v1::TorqueCommand, DecodeError>),
    /// A state already read as the contract's view (an in-process plant's).
    StateView(valid::StateView),
    /// A torque command already read as the contract's view (an in-process controller's).
    TorqueView(valid::TorqueView),
    /// A payload on `plan/*`.
    Plan(Result<v1::PlanResult, DecodeError>),
    /// A payload on `admission/*`.
    Admission(Result<v1::Admission, DecodeError>),
    /// A payload on `event`.
    Event(Result<v1::Event, DecodeError>),
    /// A payload on `clock`.
    Clock(Result<v1::ClockStatus, DecodeError>),
    /// The answers to the [`Output::Fetch`] asked last (or why the query failed).
    History(Result<Answers<v1::StateHistory>, String>),
    /// Time passed (a deadline of [`Core::next_deadline`] may be due).
    Tick,
    /// The shutdown signal.
    Shutdown,
    /// A subscription closed (its key).
    Closed(String),
}

/// What the bridge does, in order.
// A completed step per plant step: kept inline (a box would cost an allocation per step).
#[allow(clippy::large_enum_variant)]
#[derive(Debug)]
pub enum Output {
    /// Publish an Event.
    Event(EventSpec<'static>),
    /// Hand to the Rerun thread.
    Telemetry(Msg),
    /// A completed step to draw (every `every`-th; the Rerun thread's `Msg::Step`).
    Step(StepRecord),
    /// Every completed step's line, in step order, when asked for ([`Core::with_lines`]):
    /// the MCAP output's.
    Line(crate::recorder::Line),
    /// Query the plant's `state/history` from this step on and hand the answers back as
    /// [`Input::History`] before anything else.
    Fetch {
        /// First step wanted.
        from: u64,
    },
    /// The receive loop is over (always the last output): close with [`Core::close`].
    End(Ending),
}

/// How the receive loop ended.
#[derive(Debug, Clone, PartialEq)]
pub struct Ending {
    /// The FINISHED step (None: no FINISHED).
    pub through: Option<u64>,
    /// True when the run ended with `ClockStatus FINISHED`.
    pub finished: bool,
    /// Its `success`.
    pub success: bool,
    /// Its `reason`, or why the bridge stopped.
    pub reason: String,
    /// The record cannot be completed (the plant no longer holds what it misses): why.
    pub fatal: Option<String>,
}

/// The bridge's timing parameters.
#[derive(Debug, Clone, Copy)]
pub struct Timing {
    /// After FINISHED: give up on missing lines this long after the last state or torque.
    pub finish_timeout: Duration,
    /// After every line is written: keep listening this long.
    pub linger: Duration,
    /// Nothing heard for this long while a run is on: ask the plant's history.
    pub idle: Duration,
    /// At most one fetch for missing steps per this long.
    pub refetch: Duration,
}

/// The run has ended at `step` (ClockStatus FINISHED); the bridge is completing its lines.
#[derive(Debug)]
struct Finishing {
    step: u64,
    success: bool,
    reason: String,
    /// Give up on missing lines at this instant (moved on by every state or torque).
    deadline: Instant,
    /// Every line is written: stop at this instant.
    linger_until: Option<Instant>,
    /// The plant's history was asked once for what is still missing at `deadline`.
    fetched: bool,
}

/// Counters of a bridge run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counts {
    /// Payloads refused.
    pub refused: u64,
    /// Messages of another epoch, left out.
    pub other_epoch: u64,
    /// Events received.
    pub events_received: u64,
    /// Steps that could not be recorded.
    pub steps_missing: u64,
}

/// The bridge's I/O-free core, writing its record to `W`.
#[derive(Debug)]
pub struct Core<W: Write> {
    topics: Topics,
    dof: usize,
    timing: Timing,
    recorder: Recorder<W>,
    /// Hand steps, plans, goals, events and clock changes to the Rerun thread.
    telemetry: bool,
    every: u64,
    /// Hand every completed step's line out ([`Output::Line`]).
    lines: bool,
    /// The run epoch this record belongs to (from the first state or clock status).
    epoch: Option<u64>,
    /// Plan history drawn once the epoch is known.
    plans: Vec<v1::PlanResult>,
    times: Times,
    max_state: Option<u64>,
    last_logged: Option<u64>,
    last_fetch: Option<Instant>,
    /// A fetch is out: no other until its answers are in.
    fetching: bool,
    idle_at: Instant,
    finishing: Option<Finishing>,
    fatal: Option<String>,
    ended: bool,
    counts: Counts,
    /// Steps the recorder completed within one call (a buffer kept between calls).
    completed: Vec<StepRecord>,
}

impl<W: Write> Core<W> {
    /// A bridge for `topics` at `dof` coordinates, writing through `recorder`; `telemetry`:
    /// a Rerun thread takes every `every`-th step and everything else drawn.
    pub fn new(
        topics: Topics,
        dof: usize,
        timing: Timing,
        recorder: Recorder<W>,
        telemetry: bool,
        every: u64,
        now: Instant,
    ) -> Self {
        Self {
            topics,
            dof,
            timing,
            recorder,
            telemetry,
            every: every.max(1),
            lines: false,
            epoch: None,
            plans: Vec::new(),
            times: Times::default(),
            max_state: None,
            last_logged: None,
            last_fetch: None,
            fetching: false,
            idle_at: now + timing.idle,
            finishing: None,
            fatal: None,
            ended: false,
            counts: Counts::default(),
            completed: Vec::new(),
        }
    }

    /// Also hand out every completed step's line ([`Output::Line`], before its
    /// [`Output::Step`]).
    pub fn with_lines(mut self) -> Self {
        self.lines = true;
        self
    }

    /// The planners' plans of this run, drawn once the first state fixes the epoch.
    pub fn with_plan_history(mut self, plans: Vec<v1::PlanResult>) -> Self {
        self.plans = plans;
        self
    }

    /// The recorder.
    pub fn recorder(&self) -> &Recorder<W> {
        &self.recorder
    }

    /// The counters so far.
    pub fn counts(&self) -> Counts {
        self.counts
    }

    /// The earliest instant at which [`Input::Tick`] has something to do.
    pub fn next_deadline(&self) -> Option<Instant> {
        match &self.finishing {
            Some(f) => Some(f.linger_until.unwrap_or(f.deadline)),
            None => self.epoch.map(|_| self.idle_at),
        }
    }

    /// A restarted bridge asks for what it missed while it was down.
    pub fn resume(&mut self, now: Instant) -> Vec<Output> {
        let mut out = Vec::new();
        self.fetch(now, &mut out);
        out
    }

    /// Take one input at `now`. An error: the record could not be written.
    pub fn on(&mut self, now: Instant, input: Input) -> std::io::Result<Vec<Output>> {
        let mut out = Vec::new();
        self.on_into(now, input, &mut out)?;
        Ok(out)
    }

    /// [`Core::on`], appending the outputs to `out` (a loop that reuses one buffer).
    pub fn on_into(
        &mut self,
        now: Instant,
        input: Input,
        out: &mut Vec<Output>,
    ) -> std::io::Result<()> {
        if self.ended {
            return Ok(());
        }
        match input {
            Input::Shutdown => {
                out.extend(self.end_now(None, false, false, "shutdown".into()));
                return Ok(());
            }
            Input::Closed(key) => {
                let why = format!("subscription to {key} closed");
                out.extend(self.end_now(None, false, false, why));
                return Ok(());
            }
            Input::State(Ok(s)) => {
                self.idle_at = now + self.timing.idle;
                let key = self.topics.record_state();
                self.on_state(&key, s, out)?;
                self.extend(now);
            }
            Input::Torque(Ok(c)) => {
                self.idle_at = now + self.timing.idle;
                self.on_torque(c, out)?;
                self.extend(now);
            }
            Input::StateView(v) => {
                self.idle_at = now + self.timing.idle;
                self.on_state_view(v, out)?;
                self.extend(now);
            }
            Input::TorqueView(v) => {
                self.idle_at = now + self.timing.idle;
                if self.epoch.is_none() || self.ours(v.epoch) {
                    self.on_torque_view(v, out)?;
                }
                self.extend(now);
            }
            Input::Plan(Ok(p)) => {
                if self.epoch.is_none_or(|e| e == wmra_proto::epoch_of(&p)) {
                    self.on_plan(p, out);
                }
            }
            Input::Admission(Ok(a)) => match valid::admission(&a, self.dof) {
                Ok(v) if self.epoch.is_none_or(|e| e == v.epoch) => {
                    if self.telemetry {
                        out.push(Output::Telemetry(Msg::Goal(Box::new(v.goal))));
                    }
                }
                Ok(_) => self.counts.other_epoch += 1,
                Err(e) => self.refuse(&self.topics.admission_all(), e, "invalid_field", out),
            },
            Input::Event(Ok(ev)) => self.on_event(ev, out),
            Input::Clock(Ok(c)) => self.on_clock(now, c, out)?,
            Input::State(Err(e)) => self.refuse_decode(&self.topics.record_state(), &e, out),
            Input::Torque(Err(e)) => self.refuse_decode(&self.topics.record_torque(), &e, out),
            Input::Plan(Err(e)) => self.refuse_decode(&self.topics.plan_all(), &e, out),
            Input::Admission(Err(e)) => self.refuse_decode(&self.topics.admission_all(), &e, out),
            Input::Event(Err(e)) => self.refuse_decode(&self.topics.event(), &e, out),
            Input::Clock(Err(e)) => self.refuse_decode(&self.topics.clock(), &e, out),
            Input::History(answers) => {
                self.fetching = false;
                match answers {
                    Ok(a) => self.on_history(now, a, out)?,
                    Err(e) => self.fatal = Some(e),
                }
            }
            Input::Tick => self.on_tick(now, out),
        }
        self.after(now, out);
        Ok(())
    }

    /// Write what can be written through `through` (all of it when `None`) and log the last
    /// step; then the record's writer, to finish.
    pub fn close(&mut self, through: Option<u64>) -> std::io::Result<(Vec<Output>, Option<W>)> {
        let mut out = Vec::new();
        match through {
            Some(k) => self.feed(&mut out, |r, done| r.finish(k, &mut |x| done(x)))?,
            None => self.feed(&mut out, |r, done| r.finish_all(&mut |x| done(x)))?,
        }
        if let Some(last) = self.recorder.last().copied() {
            if self.last_logged != Some(last.state.step) {
                self.log_step(last, &mut out);
            }
        }
        Ok((out, self.recorder.take_output()))
    }

    fn end_now(
        &mut self,
        through: Option<u64>,
        finished: bool,
        ok: bool,
        why: String,
    ) -> Vec<Output> {
        self.ended = true;
        vec![Output::End(Ending {
            through,
            finished,
            success: ok,
            reason: why,
            fatal: self.fatal.clone(),
        })]
    }

    /// After each input: a fatal error ends the loop; a FINISHED run whose lines are all
    /// written lingers, then ends; missing steps are fetched (at most one fetch per `refetch`).
    fn after(&mut self, now: Instant, out: &mut Vec<Output>) {
        if self.ended {
            return;
        }
        if let Some(why) = self.fatal.clone() {
            out.extend(self.end_now(None, false, false, why));
            return;
        }
        let linger = self.timing.linger;
        let done = self.finishing.as_ref().is_some_and(|f| {
            self.recorder.done_through(f.step) || self.recorder.next_step().is_none()
        });
        if let Some(f) = self.finishing.as_mut().filter(|_| done) {
            // Every line is there: listen a little longer for what follows FINISHED (the
            // plant's run_finished Event), then stop.
            let until = *f.linger_until.get_or_insert(now + linger);
            if now >= until {
                let (step, ok, why) = (f.step, f.success, f.reason.clone());
                out.extend(self.end_now(Some(step), true, ok, why));
                return;
            }
        }
        let fetch_due = self
            .last_fetch
            .is_none_or(|t| now.saturating_duration_since(t) >= self.timing.refetch);
        if fetch_due && self.missing_steps() {
            self.fetch(now, out);
        }
    }

    fn fetch(&mut self, now: Instant, out: &mut Vec<Output>) {
        if self.fetching {
            return;
        }
        self.fetching = true;
        self.last_fetch = Some(now);
        out.push(Output::Fetch {
            from: self.recorder.next_step().unwrap_or(0),
        });
    }

    fn on_tick(&mut self, now: Instant, out: &mut Vec<Output>) {
        match &mut self.finishing {
            Some(f) if f.linger_until.is_none() && now >= f.deadline => {
                if !f.fetched {
                    // Before giving up on a step, ask the plant's history once: it holds every
                    // state and the torque it held (e.g. the last step's command, when its
                    // TorqueCommand to us was lost).
                    f.fetched = true;
                    f.deadline = now + self.timing.finish_timeout;
                    self.fetch(now, out);
                } else {
                    tracing::warn!(
                        "run finished at step {} but steps are still incomplete {} s (finish_timeout) after the last one received",
                        f.step,
                        self.timing.finish_timeout.as_secs_f64()
                    );
                    let (step, ok, why) = (f.step, f.success, f.reason.clone());
                    self.finishing = None;
                    out.extend(self.end_now(Some(step), true, ok, why));
                }
            }
            Some(_) => {}
            None => {
                if self.epoch.is_some() && now >= self.idle_at {
                    self.idle_at = now + self.timing.idle;
                    self.fetch(now, out);
                }
            }
        }
    }

    /// The wait after FINISHED ends `finish_timeout` after the last state or torque received
    /// (messages may still be queued behind a slow sink: they are not given up).
    fn extend(&mut self, now: Instant) {
        if let Some(f) = &mut self.finishing {
            f.deadline = now + self.timing.finish_timeout;
        }
    }

    fn refuse(
        &mut self,
        key: &str,
        e: impl std::fmt::Display,
        code: &'static str,
        out: &mut Vec<Output>,
    ) {
        self.counts.refused += 1;
        out.push(Output::Event(
            EventSpec::warn(code, format!("refused a message on {key}: {e}")).folded_on(key),
        ));
    }

    fn refuse_decode(&mut self, key: &str, e: &DecodeError, out: &mut Vec<Output>) {
        self.refuse(key, e, e.code(), out);
    }

    /// Run `f` on the recorder, then hand completed steps to the telemetry and notices to
    /// the bus.
    fn feed(
        &mut self,
        out: &mut Vec<Output>,
        f: impl FnOnce(&mut Recorder<W>, &mut dyn FnMut(&StepRecord)) -> std::io::Result<()>,
    ) -> std::io::Result<()> {
        let mut completed = std::mem::take(&mut self.completed);
        let mut push = |r: &StepRecord| completed.push(*r);
        let fed = f(&mut self.recorder, &mut push);
        for r in completed.drain(..) {
            if self.lines {
                out.push(Output::Line(r.line()));
            }
            let k = r.state.step;
            if self.last_logged.is_none() || k % self.every == 0 {
                self.log_step(r, out);
            }
        }
        self.completed = completed;
        fed?;
        for n in self.recorder.take_notices() {
            if let Notice::Gap { from, to, .. } = &n {
                self.counts.steps_missing += to - from + 1;
            }
            let conflict = matches!(
                n,
                Notice::StateConflict { .. } | Notice::TorqueConflict { .. }
            );
            let mut ev = if conflict {
                EventSpec::error(n.code(), n.to_string())
            } else {
                EventSpec::warn(n.code(), n.to_string())
            };
            ev.step = Some(n.step());
            // Folded by the bus (one a second per code, the count of the others with it).
            out.push(Output::Event(ev.folded()));
        }
        Ok(())
    }

    fn log_step(&mut self, r: StepRecord, out: &mut Vec<Output>) {
        self.last_logged = Some(r.state.step);
        if self.telemetry {
            out.push(Output::Step(r));
        }
    }

    /// True when `epoch` is this record's run (the first one seen fixes it); a message of
    /// another run is counted and left out.
    fn ours(&mut self, epoch: u64) -> bool {
        match self.epoch {
            None => {
                self.epoch = Some(epoch);
                true
            }
            Some(e) if e == epoch => true,
            Some(_) => {
                self.counts.other_epoch += 1;
                false
            }
        }
    }

    /// The epoch of this record, once known (the adapter stamps it on its Events).
    pub fn epoch(&self) -> Option<u64> {
        self.epoch
    }

    fn on_state(
        &mut self,
        key: &str,
        s: v1::JointState,
        out: &mut Vec<Output>,
    ) -> std::io::Result<()> {
        let dof = self.dof;
        let v = match valid::joint_state(&s, dof) {
            Ok(v) => v,
            Err(e) => {
                self.refuse(
                    key,
                    format!("JointState {}: {e}", s.step),
                    "invalid_field",
                    out,
                );
                return Ok(());
            }
        };
        self.on_state_view(v, out)
    }

    fn on_state_view(&mut self, v: valid::StateView, out: &mut Vec<Output>) -> std::io::Result<()> {
        let dof = self.dof;
        if !self.ours(v.epoch) {
            return Ok(());
        }
        if !self.plans.is_empty() {
            for plan in std::mem::take(&mut self.plans) {
                if wmra_proto::epoch_of(&plan) == v.epoch {
                    self.on_plan(plan, out);
                }
            }
        }
        let rec = StateRec {
            step: v.step,
            t: v.t,
            q: Joints::new(&v.q, dof),
            qd: Joints::new(&v.qd, dof),
            tool: v.tool,
        };
        self.times.push(rec.step, rec.t);
        self.max_state = Some(self.max_state.map_or(rec.step, |m| m.max(rec.step)));
        // What the plant held over the previous step fills a command that never came.
        if let (Some(k), Some(tau)) = (v.step.checked_sub(1), v.applied_tau) {
            let tau = Joints::new(&tau, dof);
            self.feed(out, |r, done| r.on_applied(k, tau, &mut |x| done(x)))?;
        }
        self.feed(out, |r, done| r.on_state(rec, &mut |x| done(x)))
    }

    fn on_torque(&mut self, c: v1::TorqueCommand, out: &mut Vec<Output>) -> std::io::Result<()> {
        if self.epoch.is_some() && !self.ours(wmra_proto::epoch_of(&c)) {
            return Ok(());
        }
        let dof = self.dof;
        let v = match valid::torque_command(&c, dof) {
            Ok(v) => v,
            Err(e) => {
                // The plant refuses it too, and its next state's applied_tau fills the step.
                let key = self.topics.record_torque();
                self.refuse(
                    &key,
                    format!("TorqueCommand {}: {e}", c.step),
                    "invalid_field",
                    out,
                );
                let k = c.step;
                return self.feed(out, |r, done| r.on_refused(k, &mut |x| done(x)));
            }
        };
        self.on_torque_view(v, out)
    }

    fn on_torque_view(
        &mut self,
        v: valid::TorqueView,
        out: &mut Vec<Output>,
    ) -> std::io::Result<()> {
        let dof = self.dof;
        let a = |x: Option<wmra_model::Vector5<f64>>| x.map(|v| Joints::new(&v, dof));
        let rec = TorqueRec {
            step: v.step,
            tau: Joints::new(&v.tau, dof),
            feedforward: a(v.feedforward),
            feedback: a(v.feedback),
            q_ref: a(v.q_ref),
            qd_ref: a(v.qd_ref),
            goal_id: v.goal_id,
        };
        self.feed(out, |r, done| r.on_torque(rec, &mut |x| done(x)))
    }

    /// Steps are missing: a state two steps past the next line has arrived (a state always
    /// completes the line before it through its `applied_tau`).
    fn missing_steps(&self) -> bool {
        matches!((self.recorder.next_step(), self.max_state), (Some(n), Some(m)) if m > n + 1)
    }

    /// The steps the plant's history returned, fed in; its FINISHED status, when the run is
    /// over. The record cannot be completed when the plant no longer holds the next step.
    fn on_history(
        &mut self,
        now: Instant,
        answers: Answers<v1::StateHistory>,
        out: &mut Vec<Output>,
    ) -> std::io::Result<()> {
        let key = self.topics.state_history();
        for ev in answers.refused {
            self.counts.refused += 1;
            out.push(Output::Event(ev));
        }
        let mut finished = None;
        let mut fed = 0u64;
        for h in answers.ok {
            let v = match valid::state_history(&h, self.dof) {
                Ok(v) => v,
                Err(e) => {
                    self.refuse(&key, e, "invalid_field", out);
                    continue;
                }
            };
            if !self.ours(v.epoch) {
                continue;
            }
            let needed = self.recorder.next_step().unwrap_or(0);
            if v.oldest > needed {
                self.fatal = Some(format!(
                    "the record cannot be completed: it needs step {needed}, but the plant's history ({key}) starts at step {} (history_steps exceeded, or a plant resumed from a later checkpoint)",
                    v.oldest
                ));
                return Ok(());
            }
            for (msg, _, tau) in v.steps {
                let k = msg.step;
                fed += 1;
                self.on_state(&key, msg, out)?;
                if let Some(tau) = tau {
                    let tau = Joints::new(&tau, self.dof);
                    self.feed(out, |r, done| r.on_applied(k, tau, &mut |x| done(x)))?;
                }
            }
            if v.finished.is_some() {
                finished = v.finished;
            }
        }
        if fed > 0 {
            tracing::info!(fed, "steps fetched from the plant's history");
        }
        if let Some(c) = finished {
            self.on_clock(now, c, out)?;
        }
        Ok(())
    }

    fn on_plan(&mut self, p: v1::PlanResult, out: &mut Vec<Output>) {
        if !self.telemetry {
            return;
        }
        let (step, t) = match &p.outcome {
            Some(v1::plan_result::Outcome::Trajectory(tr))
                if tr.segments.first().is_some_and(|s| s.t0.is_finite()) =>
            {
                (p.step, tr.segments[0].t0)
            }
            _ => self.times.of(p.step),
        };
        out.push(Output::Telemetry(Msg::Plan {
            step,
            t,
            plan: Box::new(p),
        }));
    }

    fn on_event(&mut self, ev: v1::Event, out: &mut Vec<Output>) {
        self.counts.events_received += 1;
        if !self.telemetry {
            return;
        }
        let (step, t) = match (ev.step, ev.t) {
            (Some(s), Some(t)) if t.is_finite() && t >= 0.0 => (s, t),
            (Some(s), _) => self.times.of(s),
            _ => self.times.latest(),
        };
        out.push(Output::Telemetry(Msg::Event {
            step,
            t,
            event: Box::new(ev),
        }));
    }

    fn on_clock(
        &mut self,
        now: Instant,
        c: v1::ClockStatus,
        out: &mut Vec<Output>,
    ) -> std::io::Result<()> {
        if !self.ours(wmra_proto::epoch_of(&c)) {
            return Ok(());
        }
        self.recorder
            .set_realtime(c.mode == v1::ClockMode::Realtime as i32);
        if c.phase == v1::ClockPhase::Finished as i32 && self.finishing.is_none() {
            let through = c.step;
            // The last step's torque as the plant accepted it: the record is complete even
            // when that TorqueCommand never reached this bridge.
            match valid::final_tau(&c, self.dof) {
                Ok(Some(v)) => {
                    let tau = Joints::new(&v, self.dof);
                    self.feed(out, |r, done| r.on_applied(through, tau, &mut |x| done(x)))?;
                }
                Ok(None) => {}
                Err(e) => self.refuse(&self.topics.clock(), e, "invalid_field", out),
            }
            self.feed(out, |r, done| r.on_finished(through, &mut |x| done(x)))?;
            self.finishing = Some(Finishing {
                step: c.step,
                success: c.success,
                reason: c.reason.clone(),
                deadline: now + self.timing.finish_timeout,
                linger_until: None,
                fetched: false,
            });
        }
        if self.telemetry {
            out.push(Output::Telemetry(Msg::Clock(Box::new(c))));
        }
        self.recorder.flush()
    }
}
