//! `wmra-bridge`: the bus's recorder and its window into Rerun.
//!
//! It subscribes to `state`, `torque`, `plan`, `admission/*`, `event` and `clock` (checking
//! each message with `wmra_proto::valid`, and keeping to the run epoch of the first state or
//! clock status it sees) and
//! - writes the JSON-lines recording of the run (`--record FILE.jsonl`): one line per plant
//!   step, `{"step":k,"t":s,"q":[dof],"qd":[dof],"tau":[dof]}` (each joint vector with the
//!   model's DOF count of entries: 4, or 5 with the rail), in step order, with the torque held
//!   from that state to the next; numbers round-trip bit-exactly ([`recorder`]);
//! - streams the run to Rerun (`--save FILE.rrd`, `--connect-viewer [URL]`, `--spawn`) on the
//!   `sim_time` and `step` timelines: the static scene, the moving arm, the tool trail, goals,
//!   planned paths, plots and events, with a default layout ([`telemetry`], [`scene`],
//!   [`blueprint`], [`path`]); the arm rides the model's track (lines and arcs) and rail.
//!   The logging runs on its own thread behind a bounded queue, and only every `every`-th
//!   step is logged, so it does not hold up a lockstep run.
//!
//! A bridge that restarts (`--append`: it continues its file after the last complete line),
//! or that notices it missed steps (a state two steps ahead of the next line, or a second
//! without any), fetches them from the plant's `state/history`; when the plant no longer holds
//! them the bridge says so (`record_unrecoverable`) and exits non-zero. A step received again
//! with other contents than the line written is an error Event (`state_conflict`,
//! `torque_conflict`) and is never written.
//!
//! The run ends at `ClockStatus FINISHED` (every line through its step written and flushed)
//! or on shutdown. A record that does not hold every step from 0 through the FINISHED step is
//! a failure: an Event `record_incomplete` and an error from [`main`] (and `wmra run`).
//!
//! The model is a [`Chain`] (the arm, its track, the optional rail): messages are checked with
//! its DOF count, and the drawing follows its frames.
//!
//! Modules: [`params`] (TOML parameters), [`recorder`] (pairing and JSONL, no I/O of its own),
//! [`joints`] (a record's joint vector), [`jsonl`] (the file, written on its own thread),
//! [`telemetry`] (Rerun logging), [`names`] (entity paths and timelines), [`scene`] (static
//! geometry), [`blueprint`] (the layout), [`path`] (trajectory → Cartesian path),
//! [`rerun_sink`] (where Rerun data goes), [`args`] (the command line); this file wires them
//! to Zenoh.

pub mod args;
pub mod blueprint;
pub mod joints;
pub mod jsonl;
mod lookup;
pub mod names;
pub mod params;
pub mod path;
pub mod recorder;
pub mod rerun_sink;
pub mod scene;
pub mod telemetry;

use std::future::Future;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use rerun::RecordingStream;
use tokio::time::Instant;
use wmra_bus::{EventSpec, Node, ServiceParams, Sub};
use wmra_model::chain::Chain;
use wmra_proto::topics::{service, Topics};
use wmra_proto::{v1, valid, DecodeError};

pub use args::{main, Args};
pub use joints::Joints;
pub use jsonl::JsonlFile;
use lookup::{plan_history, Times};
pub use names::{paths, SIM_TIME, STEP};
pub use params::Params;
pub use recorder::{
    completeness, parse_lines, Line, Notice, Recorder, StateRec, StepRecord, TorqueRec,
};
pub use rerun_sink::{open_rerun, open_rerun_async, RerunSink, APP_ID, DEFAULT_VIEWER_URL};
pub use telemetry::{Telemetry, TelemetryStats, Worker};
pub use wmra_bus::ParamsError;

/// Everything the bridge needs.
#[derive(Debug, Clone)]
pub struct Config {
    /// Keys of the run.
    pub topics: Topics,
    /// Instance name (liveliness token `alive/bridge/<instance>`).
    pub instance: String,
    /// The model: the arm on its track and rail (the DOF count of the messages, the forward
    /// kinematics of the drawing, the scene's dimensions).
    pub model: Chain,
    /// Parameters.
    pub params: Params,
    /// The JSON-lines recording to write.
    pub record: Option<PathBuf>,
    /// Where Rerun data goes (used by [`main`] to call [`open_rerun_async`]).
    pub rerun: RerunSink,
}

/// How a run of the bridge ended.
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    /// Plant steps completed (lines written when recording).
    pub steps_written: u64,
    /// The first step completed.
    pub first_step: Option<u64>,
    /// The last step completed.
    pub last_step: Option<u64>,
    /// True when the run ended with `ClockStatus FINISHED` (false: shutdown).
    pub finished: bool,
    /// `ClockStatus.success` of the FINISHED status.
    pub success: bool,
    /// `ClockStatus.reason` of the FINISHED status, or why the bridge stopped.
    pub reason: String,
    /// Steps that could not be recorded (their state or torque never came, or was refused).
    pub steps_missing: u64,
    /// Payloads refused (decode errors, schema mismatches, invalid fields).
    pub refused: u64,
    /// Messages of another run epoch than this record's, left out.
    pub other_epoch: u64,
    /// Why the record is not complete (every step from 0, or from the first with
    /// `allow_late_start`, through the FINISHED step), when it is not; `None` without a record.
    pub incomplete: Option<String>,
    /// Events received on the bus.
    pub events_received: u64,
    /// What went to Rerun.
    pub telemetry: TelemetryStats,
}

struct Subs {
    state: Sub<v1::JointState>,
    torque: Sub<v1::TorqueCommand>,
    plan: Sub<v1::PlanResult>,
    admission: Sub<v1::Admission>,
    event: Sub<v1::Event>,
    clock: Sub<v1::ClockStatus>,
}

enum Incoming {
    State(Result<v1::JointState, DecodeError>),
    Torque(Result<v1::TorqueCommand, DecodeError>),
    Plan(Result<v1::PlanResult, DecodeError>),
    Admission(Result<v1::Admission, DecodeError>),
    Event(Result<v1::Event, DecodeError>),
    Clock(Result<v1::ClockStatus, DecodeError>),
    Closed(String),
    Shutdown,
    FinishTimeout,
}

/// The run has ended at `step` (ClockStatus FINISHED); the bridge is completing its lines.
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

/// The receive loop's state.
struct Bridge {
    node: Node,
    session: zenoh::Session,
    topics: Topics,
    /// The model's DOF count (4, or 5 with the rail): every joint vector has this many entries.
    dof: usize,
    /// Bound on a `state/history` query.
    history_wait: Duration,
    last_fetch: Option<Instant>,
    /// The greatest state step received.
    max_state: Option<u64>,
    recorder: Recorder<JsonlFile>,
    /// The run epoch this record belongs to (from the first state or clock status).
    epoch: Option<u64>,
    other_epoch: u64,
    /// Plan history drawn once the epoch is known.
    history: Vec<v1::PlanResult>,
    worker: Option<Worker>,
    every: u64,
    times: Times,
    completed: Vec<StepRecord>,
    last_logged: Option<u64>,
    refused: u64,
    events_received: u64,
    steps_missing: u64,
}

impl Bridge {
    async fn refuse(&mut self, key: &str, e: impl std::fmt::Display, code: &str) {
        self.refused += 1;
        self.node
            .event(EventSpec::warn(code, format!("refused a message on {key}: {e}")).folded_on(key))
            .await;
    }

    /// Run `f` on the recorder, then hand completed steps to the telemetry and notices to
    /// the bus.
    async fn feed(
        &mut self,
        f: impl FnOnce(&mut Recorder<JsonlFile>, &mut dyn FnMut(&StepRecord)) -> std::io::Result<()>,
    ) -> anyhow::Result<()> {
        let mut completed = std::mem::take(&mut self.completed);
        let mut push = |r: &StepRecord| completed.push(*r);
        f(&mut self.recorder, &mut push).context("writing the JSONL recording")?;
        for r in completed.drain(..) {
            let k = r.state.step;
            if self.last_logged.is_none() || k % self.every == 0 {
                self.log_step(r).await;
            }
        }
        self.completed = completed;
        for n in self.recorder.take_notices() {
            if let Notice::Gap { from, to, .. } = &n {
                self.steps_missing += to - from + 1;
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
            self.node.event(ev.folded()).await;
        }
        Ok(())
    }

    async fn log_step(&mut self, r: StepRecord) {
        self.last_logged = Some(r.state.step);
        if let Some(w) = &self.worker {
            w.send(telemetry::Msg::Step(Box::new(r))).await;
        }
    }

    /// True when `epoch` is this record's run (the first one seen fixes it); a message of
    /// another run is counted and left out.
    fn ours(&mut self, epoch: u64) -> bool {
        match self.epoch {
            None => {
                self.epoch = Some(epoch);
                self.node.set_epoch(epoch);
                true
            }
            Some(e) if e == epoch => true,
            Some(_) => {
                self.other_epoch += 1;
                false
            }
        }
    }

    async fn on_state(&mut self, key: &str, s: v1::JointState) -> anyhow::Result<()> {
        let dof = self.dof;
        let v = match valid::joint_state(&s, dof) {
            Ok(v) => v,
            Err(e) => {
                self.refuse(key, format!("JointState {}: {e}", s.step), "invalid_field")
                    .await;
                return Ok(());
            }
        };
        if !self.ours(v.epoch) {
            return Ok(());
        }
        if !self.history.is_empty() {
            for plan in std::mem::take(&mut self.history) {
                if wmra_proto::epoch_of(&plan) == v.epoch {
                    self.on_plan(plan).await;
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
        if let (Some(k), Some(tau)) = (s.step.checked_sub(1), v.applied_tau) {
            let tau = Joints::new(&tau, dof);
            self.feed(|r, done| r.on_applied(k, tau, &mut |x| done(x)))
                .await?;
        }
        self.feed(|r, done| r.on_state(rec, &mut |x| done(x))).await
    }

    async fn on_torque(&mut self, key: &str, c: v1::TorqueCommand) -> anyhow::Result<()> {
        if self.epoch.is_some() && !self.ours(wmra_proto::epoch_of(&c)) {
            return Ok(());
        }
        let dof = self.dof;
        let v = match valid::torque_command(&c, dof) {
            Ok(v) => v,
            Err(e) => {
                // The plant refuses it too, and its next state's applied_tau fills the step.
                self.refuse(
                    key,
                    format!("TorqueCommand {}: {e}", c.step),
                    "invalid_field",
                )
                .await;
                let k = c.step;
                return self.feed(|r, done| r.on_refused(k, &mut |x| done(x))).await;
            }
        };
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
        self.feed(|r, done| r.on_torque(rec, &mut |x| done(x)))
            .await
    }

    /// Take the states and torques already queued without going back through `select!`
    /// (which re-arms six subscriptions per message): a cheap receive path at high rates.
    async fn drain_ready(&mut self, subs: &Subs) -> anyhow::Result<()> {
        for _ in 0..1024 {
            let mut any = false;
            if let Some(r) = subs.torque.try_recv_raw() {
                any = true;
                match r {
                    Ok(c) => self.on_torque(subs.torque.key(), c).await?,
                    Err(e) => self.refuse(subs.torque.key(), &e, e.code()).await,
                }
            }
            if let Some(r) = subs.state.try_recv_raw() {
                any = true;
                match r {
                    Ok(s) => self.on_state(subs.state.key(), s).await?,
                    Err(e) => self.refuse(subs.state.key(), &e, e.code()).await,
                }
            }
            if !any {
                break;
            }
        }
        Ok(())
    }

    /// Steps are missing: a state two steps past the next line has arrived (a state always
    /// completes the line before it through its `applied_tau`).
    fn missing_steps(&self) -> bool {
        matches!((self.recorder.next_step(), self.max_state), (Some(n), Some(m)) if m > n + 1)
    }

    /// Fetch the steps from `from` on from the plant's `state/history` and feed them in.
    /// `Ok(Some(status))`: the run is over (its FINISHED status). An error when the plant no
    /// longer holds `from`: the record cannot be completed.
    async fn fetch_history(&mut self, from: u64) -> anyhow::Result<Option<v1::ClockStatus>> {
        self.last_fetch = Some(Instant::now());
        let key = self.topics.state_history();
        let answers = wmra_bus::query_all::<v1::StateHistory>(
            &self.session,
            &format!("{key}?from={from}"),
            self.history_wait,
        )
        .await?;
        for ev in answers.refused {
            self.refused += 1;
            self.node.event(ev).await;
        }
        let mut finished = None;
        let mut fed = 0u64;
        for h in answers.ok {
            let v = match valid::state_history(&h, self.dof) {
                Ok(v) => v,
                Err(e) => {
                    self.refuse(&key, e, "invalid_field").await;
                    continue;
                }
            };
            if !self.ours(v.epoch) {
                continue;
            }
            let needed = self.recorder.next_step().unwrap_or(from);
            if v.oldest > needed {
                anyhow::bail!(
                    "the record cannot be completed: it needs step {needed}, but the plant's history ({key}) starts at step {} (history_steps exceeded, or a plant resumed from a later checkpoint)",
                    v.oldest
                );
            }
            for (msg, _, tau) in v.steps {
                let k = msg.step;
                fed += 1;
                self.on_state(&key, msg).await?;
                if let Some(tau) = tau {
                    let tau = Joints::new(&tau, self.dof);
                    self.feed(|r, done| r.on_applied(k, tau, &mut |x| done(x)))
                        .await?;
                }
            }
            if v.finished.is_some() {
                finished = v.finished;
            }
        }
        if fed > 0 {
            tracing::info!(from, fed, "steps fetched from the plant's history");
        }
        Ok(finished)
    }

    async fn on_plan(&mut self, p: v1::PlanResult) {
        let (step, t) = match &p.outcome {
            Some(v1::plan_result::Outcome::Trajectory(tr))
                if tr.segments.first().is_some_and(|s| s.t0.is_finite()) =>
            {
                (p.step, tr.segments[0].t0)
            }
            _ => self.times.of(p.step),
        };
        if let Some(w) = &self.worker {
            w.send(telemetry::Msg::Plan {
                step,
                t,
                plan: Box::new(p),
            })
            .await;
        }
    }

    async fn on_event(&mut self, ev: v1::Event) -> anyhow::Result<()> {
        self.events_received += 1;
        let (step, t) = match (ev.step, ev.t) {
            (Some(s), Some(t)) if t.is_finite() && t >= 0.0 => (s, t),
            (Some(s), _) => self.times.of(s),
            _ => self.times.latest(),
        };
        if let Some(w) = &self.worker {
            w.send(telemetry::Msg::Event {
                step,
                t,
                event: Box::new(ev),
            })
            .await;
        }
        Ok(())
    }

    /// Write what can be written through `through` (all of it when `None`), log the last step,
    /// and stop the telemetry.
    async fn close(&mut self, through: Option<u64>) -> anyhow::Result<TelemetryStats> {
        match through {
            Some(k) => self.feed(|r, done| r.finish(k, &mut |x| done(x))).await?,
            None => self.feed(|r, done| r.finish_all(&mut |x| done(x))).await?,
        }
        if let Some(last) = self.recorder.last().copied() {
            if self.last_logged != Some(last.state.step) {
                self.log_step(last).await;
            }
        }
        if let Some(file) = self.recorder.take_output() {
            tokio::task::spawn_blocking(move || file.finish())
                .await
                .context("the JSONL writer")?
                .context("writing the JSONL recording")?;
        }
        Ok(match self.worker.take() {
            Some(w) => w.finish().await,
            None => TelemetryStats::default(),
        })
    }
}

/// Record (and stream to Rerun, when `rec` is given) until `ClockStatus FINISHED` or
/// `shutdown`. Subscribers are declared before the liveliness token
/// `alive/bridge/<instance>`: a launcher that waits for the token loses no step.
pub async fn run(
    session: &zenoh::Session,
    cfg: Config,
    rec: Option<RecordingStream>,
    shutdown: impl Future<Output = ()> + Send,
) -> anyhow::Result<Summary> {
    cfg.params.validate(&cfg.model)?;
    let dof = cfg.model.dof();
    let p = cfg.params.clone();
    let topics = cfg.topics.clone();
    let (out, existing) = match &cfg.record {
        Some(path) if p.append => {
            let (f, e) = JsonlFile::append(path, dof)
                .with_context(|| format!("--record {}", path.display()))?;
            if let Some(e) = &e {
                tracing::info!(
                    record = %path.display(),
                    lines = e.lines,
                    last_step = e.last.step,
                    cut_bytes = e.cut,
                    "appending to the record after its last complete line"
                );
            }
            (Some(f), e)
        }
        Some(path) => (
            Some(JsonlFile::create(path).with_context(|| format!("--record {}", path.display()))?),
            None,
        ),
        None => (None, None),
    };
    // The blueprint and the static scene go out first (the workspace maps take a moment), before
    // the bridge shows up on the bus.
    let worker = match rec {
        Some(rec) => {
            let mut w = Worker::spawn(
                Telemetry::new(rec, cfg.model.clone(), p.telemetry()),
                p.queue,
                Duration::from_secs_f64(p.stall_timeout),
            )
            .context("starting the Rerun logging thread")?;
            w.ready().await;
            Some(w)
        }
        None => None,
    };
    let builder = Node::join(session, topics.clone(), service::BRIDGE, &cfg.instance).await?;
    let subs = Subs {
        state: builder.subscriber(topics.state()).await?,
        torque: builder.subscriber(topics.torque()).await?,
        plan: builder.subscriber(topics.plan()).await?,
        admission: builder.subscriber(topics.admission_all()).await?,
        event: builder.subscriber(topics.event()).await?,
        clock: builder.subscriber(topics.clock()).await?,
    };
    let node = builder.announce().await?;
    let mut recorder = Recorder::new(out, p.max_pending_steps);
    if let Some(e) = existing {
        recorder.resume_after(e.first, e.last, e.lines);
    }
    let mut b = Bridge {
        node,
        session: session.clone(),
        topics: topics.clone(),
        dof,
        history_wait: Duration::from_secs_f64(p.history_timeout.max(1.0)),
        last_fetch: None,
        max_state: None,
        recorder,
        epoch: None,
        other_epoch: 0,
        history: Vec::new(),
        worker,
        every: p.every,
        times: Times::default(),
        completed: Vec::new(),
        last_logged: None,
        refused: 0,
        events_received: 0,
        steps_missing: 0,
    };
    if b.worker.is_some() {
        // Drawn once the first state says which run this is.
        b.history = plan_history(session, &topics, Duration::from_secs_f64(p.history_timeout))
            .await
            .into_iter()
            .filter(|plan| plan.outcome.is_some())
            .collect();
    }

    // A restarted bridge: what it missed while it was down (and whether the run is over).
    let mut injected: Option<v1::ClockStatus> = None;
    let mut fatal: Option<String> = None;
    if p.append && cfg.record.is_some() {
        let from = b.recorder.next_step().unwrap_or(0);
        match b.fetch_history(from).await {
            Ok(f) => injected = f,
            Err(e) => fatal = Some(format!("{e:#}")),
        }
    }
    // Nothing heard for this long while a run is on: ask the plant's history.
    let idle = Duration::from_secs(1);
    let mut idle_at = Instant::now() + idle;

    tokio::pin!(shutdown);
    let finish_timeout = Duration::from_secs_f64(p.finish_timeout);
    let linger = Duration::from_secs_f64(p.linger);
    let mut finishing: Option<Finishing> = None;
    let far = Instant::now() + Duration::from_secs(86400 * 365);
    // The wait after FINISHED ends `finish_timeout` after the last state or torque received
    // (messages may still be queued behind a slow sink: they are not given up).
    let extend = |f: &mut Option<Finishing>| {
        if let Some(f) = f {
            f.deadline = Instant::now() + finish_timeout;
        }
    };
    let (through, finished, success, reason) = loop {
        if let Some(why) = &fatal {
            break (None, false, false, why.clone());
        }
        if let Some(f) = &mut finishing {
            if b.recorder.done_through(f.step) || b.recorder.next_step().is_none() {
                // Every line is there: listen a little longer for what follows FINISHED
                // (the plant's run_finished Event), then stop.
                let until = *f
                    .linger_until
                    .get_or_insert_with(|| Instant::now() + linger);
                if Instant::now() >= until {
                    break (Some(f.step), true, f.success, f.reason.clone());
                }
            }
        }
        let deadline = finishing
            .as_ref()
            .map_or(far, |f| f.linger_until.unwrap_or(f.deadline));
        let closed = |key: &str| Incoming::Closed(key.to_string());
        let fetch_due = b
            .last_fetch
            .is_none_or(|t| t.elapsed() >= Duration::from_millis(250));
        if fetch_due && b.missing_steps() {
            let from = b.recorder.next_step().unwrap_or(0);
            match b.fetch_history(from).await {
                Ok(f) => injected = injected.or(f),
                Err(e) => {
                    fatal = Some(format!("{e:#}"));
                    continue;
                }
            }
        }
        let inc = if let Some(c) = injected.take() {
            Incoming::Clock(Ok(c))
        } else {
            tokio::select! {
            _ = &mut shutdown => Incoming::Shutdown,
            _ = tokio::time::sleep_until(idle_at), if finishing.is_none() && b.epoch.is_some() => {
                idle_at = Instant::now() + idle;
                let from = b.recorder.next_step().unwrap_or(0);
                match b.fetch_history(from).await {
                    Ok(Some(c)) => Incoming::Clock(Ok(c)),
                    Ok(None) => continue,
                    Err(e) => {
                        fatal = Some(format!("{e:#}"));
                        continue;
                    }
                }
            }
            _ = tokio::time::sleep_until(deadline), if finishing.is_some() => Incoming::FinishTimeout,
            r = subs.torque.recv_raw() => r.map_or_else(|_| closed(subs.torque.key()), Incoming::Torque),
            r = subs.state.recv_raw() => r.map_or_else(|_| closed(subs.state.key()), Incoming::State),
            r = subs.clock.recv_raw() => r.map_or_else(|_| closed(subs.clock.key()), Incoming::Clock),
            r = subs.plan.recv_raw() => r.map_or_else(|_| closed(subs.plan.key()), Incoming::Plan),
            r = subs.admission.recv_raw() => r.map_or_else(|_| closed(subs.admission.key()), Incoming::Admission),
            r = subs.event.recv_raw() => r.map_or_else(|_| closed(subs.event.key()), Incoming::Event),
            }
        };
        match inc {
            Incoming::Shutdown => break (None, false, false, "shutdown".to_string()),
            Incoming::Closed(key) => {
                break (None, false, false, format!("subscription to {key} closed"))
            }
            Incoming::FinishTimeout => {
                // Before giving up on a step, ask the plant's history once: it holds every
                // state and the torque it held (e.g. the last step's command, when its
                // TorqueCommand to us was lost).
                if let Some(f) = finishing
                    .as_mut()
                    .filter(|f| f.linger_until.is_none() && !f.fetched)
                {
                    f.fetched = true;
                    f.deadline = Instant::now() + finish_timeout;
                    let from = b.recorder.next_step().unwrap_or(0);
                    if let Err(e) = b.fetch_history(from).await {
                        fatal = Some(format!("{e:#}"));
                    }
                    continue;
                }
                if let Some(f) = finishing.take_if(|f| f.linger_until.is_none()) {
                    tracing::warn!(
                        "run finished at step {} but steps are still incomplete {} s (finish_timeout) after the last one received",
                        f.step,
                        p.finish_timeout
                    );
                    break (Some(f.step), true, f.success, f.reason);
                }
            }
            Incoming::State(Ok(s)) => {
                idle_at = Instant::now() + idle;
                b.on_state(subs.state.key(), s).await?;
                b.drain_ready(&subs).await?;
                extend(&mut finishing);
            }
            Incoming::Torque(Ok(c)) => {
                idle_at = Instant::now() + idle;
                b.on_torque(subs.torque.key(), c).await?;
                b.drain_ready(&subs).await?;
                extend(&mut finishing);
            }
            Incoming::Plan(Ok(pl)) => {
                if b.epoch.is_none_or(|e| e == wmra_proto::epoch_of(&pl)) {
                    b.on_plan(pl).await;
                }
            }
            Incoming::Admission(Ok(a)) => match valid::admission(&a, b.dof) {
                Ok(v) if b.epoch.is_none_or(|e| e == v.epoch) => {
                    if let Some(w) = &b.worker {
                        w.send(telemetry::Msg::Goal(Box::new(v.goal))).await;
                    }
                }
                Ok(_) => b.other_epoch += 1,
                Err(e) => b.refuse(subs.admission.key(), e, "invalid_field").await,
            },
            Incoming::Event(Ok(ev)) => b.on_event(ev).await?,
            Incoming::Clock(Ok(c)) if !b.ours(wmra_proto::epoch_of(&c)) => {}
            Incoming::Clock(Ok(c)) => {
                b.recorder
                    .set_realtime(c.mode == v1::ClockMode::Realtime as i32);
                if c.phase == v1::ClockPhase::Finished as i32 && finishing.is_none() {
                    let through = c.step;
                    // The last step's torque as the plant accepted it: the record is complete
                    // even when that TorqueCommand never reached this bridge.
                    match valid::final_tau(&c, b.dof) {
                        Ok(Some(v)) => {
                            let tau = Joints::new(&v, b.dof);
                            b.feed(|r, done| r.on_applied(through, tau, &mut |x| done(x)))
                                .await?;
                        }
                        Ok(None) => {}
                        Err(e) => b.refuse(subs.clock.key(), e, "invalid_field").await,
                    }
                    b.feed(|r, done| r.on_finished(through, &mut |x| done(x)))
                        .await?;
                    finishing = Some(Finishing {
                        step: c.step,
                        success: c.success,
                        reason: c.reason.clone(),
                        deadline: Instant::now() + finish_timeout,
                        linger_until: None,
                        fetched: false,
                    });
                }
                if let Some(w) = &b.worker {
                    w.send(telemetry::Msg::Clock(Box::new(c))).await;
                }
                b.recorder.flush().context("flushing the JSONL recording")?;
            }
            Incoming::State(Err(e)) => b.refuse(subs.state.key(), &e, e.code()).await,
            Incoming::Torque(Err(e)) => b.refuse(subs.torque.key(), &e, e.code()).await,
            Incoming::Plan(Err(e)) => b.refuse(subs.plan.key(), &e, e.code()).await,
            Incoming::Admission(Err(e)) => b.refuse(subs.admission.key(), &e, e.code()).await,
            Incoming::Event(Err(e)) => b.refuse(subs.event.key(), &e, e.code()).await,
            Incoming::Clock(Err(e)) => b.refuse(subs.clock.key(), &e, e.code()).await,
        }
    };
    let telemetry = b.close(through).await?;
    let first_step = b.recorder.first();
    let last_step = b.recorder.last().map(|r| r.state.step);
    let incomplete = cfg.record.as_ref().and_then(|path| {
        completeness(
            first_step,
            last_step,
            through,
            b.steps_missing,
            p.allow_late_start,
        )
        .map(|why| format!("the record {} is incomplete: {why}", path.display()))
    });
    if let Some(why) = &fatal {
        b.node
            .event(EventSpec::error("record_unrecoverable", why.clone()))
            .await;
        anyhow::bail!("{why}");
    }
    if let Some(why) = &incomplete {
        b.node
            .event(EventSpec::error("record_incomplete", why.clone()))
            .await;
    }
    let summary = Summary {
        steps_written: b.recorder.steps_written(),
        first_step,
        last_step,
        finished,
        success,
        reason,
        steps_missing: b.steps_missing,
        refused: b.refused,
        other_epoch: b.other_epoch,
        incomplete,
        events_received: b.events_received,
        telemetry,
    };
    tracing::info!(?summary, "bridge done");
    Ok(summary)
}
