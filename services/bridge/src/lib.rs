//! `wmra-bridge`: the bus's recorder and its window into Rerun.
//!
//! It subscribes to `state`, `torque`, `plan`, `goal`, `event` and `clock` and
//! - writes the JSON-lines recording of the run (`--record FILE.jsonl`): one line per plant
//!   step, `{"step":k,"t":s,"q":[4],"qd":[4],"tau":[4]}`, in step order, with the torque held
//!   from that state to the next; numbers round-trip bit-exactly ([`recorder`]);
//! - streams the run to Rerun (`--save FILE.rrd`, `--connect-viewer [URL]`, `--spawn`) on the
//!   `sim_time` and `step` timelines: the static scene, the moving arm, the tool trail, goals,
//!   planned paths, plots and events, with a default layout ([`telemetry`], [`scene`],
//!   [`blueprint`], [`path`]). The logging runs on its own thread behind a bounded queue, and
//!   only every `every`-th step is logged, so it does not hold up a lockstep run.
//!
//! The run ends at `ClockStatus FINISHED` (every line through its step written and flushed)
//! or on shutdown. Modules: [`params`] (TOML parameters), [`recorder`] (pairing and JSONL, no
//! I/O of its own), [`telemetry`] (Rerun logging, entity paths in [`telemetry::paths`]),
//! [`scene`] (static geometry), [`blueprint`] (the layout), [`path`] (trajectory → Cartesian
//! path); this file wires them to Zenoh.

pub mod blueprint;
pub mod params;
pub mod path;
pub mod recorder;
pub mod scene;
pub mod telemetry;

use std::collections::{HashMap, VecDeque};
use std::fs::File;
use std::future::Future;
use std::io::BufWriter;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use rerun::RecordingStream;
use tokio::time::Instant;
use wmra_bus::{EventSpec, Node, Sub, ZenohArgs};
use wmra_model::Model;
use wmra_proto::topics::{service, Topics};
use wmra_proto::{check, v1, DecodeError};

pub use params::{Params, ParamsError};
pub use recorder::{parse_lines, Line, Notice, Recorder, StateRec, StepRecord, TorqueRec};
pub use telemetry::{paths, Telemetry, TelemetryStats, Worker, SIM_TIME, STEP};

/// Where the Rerun data goes.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum RerunSink {
    /// No Rerun output.
    #[default]
    None,
    /// Write an `.rrd` file.
    Save(PathBuf),
    /// Stream to a running viewer over gRPC, e.g. `rerun+http://127.0.0.1:9876/proxy`.
    Connect(String),
    /// Start a viewer (`rerun` on the PATH, from `pip install rerun-sdk==0.36.3`) and stream
    /// to it.
    Spawn,
}

/// The default viewer URL (`rerun+http://127.0.0.1:9876/proxy`).
pub const DEFAULT_VIEWER_URL: &str = rerun::DEFAULT_CONNECT_URL;

/// The application id of wmra recordings.
pub const APP_ID: &str = "wmra";

/// Open the recording stream for `sink` (`None` for [`RerunSink::None`]). The caller passes it
/// to [`run`]; tests pass `RecordingStream::memory()` instead.
pub fn open_rerun(sink: &RerunSink, app_id: &str) -> anyhow::Result<Option<RecordingStream>> {
    let app = rerun::ApplicationId::try_new(app_id)
        .map_err(|e| anyhow::anyhow!("rerun application id {app_id:?}: {e}"))?;
    let b = rerun::RecordingStreamBuilder::new(app);
    let rec = match sink {
        RerunSink::None => return Ok(None),
        RerunSink::Save(path) => b
            .save(path)
            .with_context(|| format!("--save {}", path.display()))?,
        RerunSink::Connect(url) => {
            viewer_reachable(url).with_context(|| format!("--connect-viewer {url}"))?;
            b.connect_grpc_opts(url.clone())
                .with_context(|| format!("--connect-viewer {url}"))?
        }
        RerunSink::Spawn => b.spawn().context(
            "--spawn: could not start the Rerun viewer; install it with `pip install rerun-sdk==0.36.3`",
        )?,
    };
    Ok(Some(rec))
}

/// Refuse a viewer URL nobody listens on: the SDK's gRPC client would queue data and, once its
/// queue is full, block the logging thread until a viewer appears.
fn viewer_reachable(url: &str) -> anyhow::Result<()> {
    use std::net::{TcpStream, ToSocketAddrs};
    let rest = url
        .split_once("://")
        .map(|(_, r)| r)
        .ok_or_else(|| anyhow::anyhow!("not a URL like {DEFAULT_VIEWER_URL}"))?;
    let authority = rest.split('/').next().unwrap_or(rest);
    let addrs: Vec<_> = authority
        .to_socket_addrs()
        .with_context(|| format!("{authority:?} is not a host:port"))?
        .collect();
    for a in &addrs {
        if TcpStream::connect_timeout(a, Duration::from_secs(1)).is_ok() {
            return Ok(());
        }
    }
    anyhow::bail!(
        "no Rerun viewer listens at {authority}: start one with `rerun` (pip install rerun-sdk==0.36.3), or use --spawn or --save FILE.rrd"
    )
}

/// Everything the bridge needs.
#[derive(Debug, Clone)]
pub struct Config {
    /// Keys of the run.
    pub topics: Topics,
    /// Instance name (liveliness token `alive/bridge/<instance>`).
    pub instance: String,
    /// The model (forward kinematics of the drawing, the scene's dimensions).
    pub model: Model,
    /// Parameters.
    pub params: Params,
    /// The JSON-lines recording to write.
    pub record: Option<PathBuf>,
    /// Where Rerun data goes (used by [`main`] to call [`open_rerun`]).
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
    /// Events received on the bus.
    pub events_received: u64,
    /// What went to Rerun.
    pub telemetry: TelemetryStats,
}

struct Subs {
    state: Sub<v1::JointState>,
    torque: Sub<v1::TorqueCommand>,
    plan: Sub<v1::PlanResult>,
    goal: Sub<v1::Goal>,
    event: Sub<v1::Event>,
    clock: Sub<v1::ClockStatus>,
}

enum Incoming {
    State(Result<v1::JointState, DecodeError>),
    Torque(Result<v1::TorqueCommand, DecodeError>),
    Plan(Result<v1::PlanResult, DecodeError>),
    Goal(Result<v1::Goal, DecodeError>),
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
}

/// Sim times of recent states, to time events and plan results that name only a step.
#[derive(Debug, Default)]
struct Times {
    recent: VecDeque<(u64, f64)>,
}

impl Times {
    fn push(&mut self, step: u64, t: f64) {
        if self.recent.back().is_some_and(|(s, _)| *s >= step) {
            return;
        }
        self.recent.push_back((step, t));
        if self.recent.len() > 4096 {
            self.recent.pop_front();
        }
    }
    fn latest(&self) -> (u64, f64) {
        self.recent.back().copied().unwrap_or((0, 0.0))
    }
    /// The time of `step`, or the latest known before it.
    fn of(&self, step: u64) -> (u64, f64) {
        match self.recent.binary_search_by_key(&step, |(s, _)| *s) {
            Ok(i) => self.recent[i],
            Err(0) => (step, self.recent.front().map(|(_, t)| *t).unwrap_or(0.0)),
            Err(i) => (step, self.recent[i - 1].1),
        }
    }
}

/// The receive loop's state.
struct Bridge {
    node: Node,
    recorder: Recorder<BufWriter<File>>,
    worker: Option<Worker>,
    every: u64,
    times: Times,
    completed: Vec<StepRecord>,
    last_logged: Option<u64>,
    refused: u64,
    events_received: u64,
    steps_missing: u64,
    notice_counts: HashMap<&'static str, u64>,
}

fn opt_joints(field: &str, v: &[f64]) -> Result<Option<[f64; 4]>, wmra_proto::check::FieldError> {
    if v.is_empty() {
        Ok(None)
    } else {
        check::joints(field, v).map(Some)
    }
}

impl Bridge {
    async fn refuse(&mut self, key: &str, e: impl std::fmt::Display, code: &str) {
        self.refused += 1;
        self.node
            .event(EventSpec::warn(
                code,
                format!("refused a message on {key}: {e}"),
            ))
            .await;
    }

    /// Run `f` on the recorder, then hand completed steps to the telemetry and notices to
    /// the bus.
    async fn feed(
        &mut self,
        f: impl FnOnce(
            &mut Recorder<BufWriter<File>>,
            &mut dyn FnMut(&StepRecord),
        ) -> std::io::Result<()>,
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
            let count = self.notice_counts.entry(n.code()).or_insert(0);
            *count += 1;
            if count.is_power_of_two() {
                let mut ev = EventSpec::warn(n.code(), n.to_string());
                if *count > 1 {
                    ev.message.push_str(&format!(" ({count} such so far)"));
                }
                ev.step = Some(n.step());
                self.node.event(ev).await;
            }
        }
        Ok(())
    }

    async fn log_step(&mut self, r: StepRecord) {
        self.last_logged = Some(r.state.step);
        if let Some(w) = &self.worker {
            w.send(telemetry::Msg::Step(Box::new(r))).await;
        }
    }

    async fn on_state(&mut self, key: &str, s: v1::JointState) -> anyhow::Result<()> {
        let checked = (|| {
            let q = check::joints("JointState.q", &s.q)?;
            let qd = check::joints("JointState.qd", &s.qd)?;
            check::finite("JointState.t", s.t)?;
            let tool = match &s.tool {
                Some(v) => Some(check::vec3("JointState.tool", Some(v))?),
                None => None,
            };
            Ok::<_, wmra_proto::check::FieldError>(StateRec {
                step: s.step,
                t: s.t,
                q,
                qd,
                tool,
            })
        })();
        match checked {
            Ok(rec) => {
                self.times.push(rec.step, rec.t);
                // What the plant held over the previous step fills a command that never came.
                if let (Some(k), Ok(tau)) = (
                    s.step.checked_sub(1),
                    check::joints("JointState.applied_tau", &s.applied_tau),
                ) {
                    self.feed(|r, done| r.on_applied(k, tau, &mut |x| done(x)))
                        .await?;
                }
                self.feed(|r, done| r.on_state(rec, &mut |x| done(x))).await
            }
            Err(e) => {
                self.refuse(key, format!("JointState {}: {e}", s.step), "invalid_field")
                    .await;
                Ok(())
            }
        }
    }

    async fn on_torque(&mut self, key: &str, c: v1::TorqueCommand) -> anyhow::Result<()> {
        let tau = match check::joints("TorqueCommand.tau", &c.tau) {
            Ok(t) => t,
            Err(e) => {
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
        let mut parts = [None; 4];
        for (i, (field, v)) in [
            ("TorqueCommand.feedforward", &c.feedforward),
            ("TorqueCommand.feedback", &c.feedback),
            ("TorqueCommand.q_ref", &c.q_ref),
            ("TorqueCommand.qd_ref", &c.qd_ref),
        ]
        .into_iter()
        .enumerate()
        {
            match opt_joints(field, v) {
                Ok(p) => parts[i] = p,
                Err(e) => {
                    self.refuse(
                        key,
                        format!("TorqueCommand {}: {e} (telemetry part left out)", c.step),
                        "invalid_field",
                    )
                    .await;
                }
            }
        }
        let rec = TorqueRec {
            step: c.step,
            tau,
            feedforward: parts[0],
            feedback: parts[1],
            q_ref: parts[2],
            qd_ref: parts[3],
            goal_id: c.goal_id,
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
        Ok(match self.worker.take() {
            Some(w) => w.finish().await,
            None => TelemetryStats::default(),
        })
    }
}

/// Ask the planners' queryables for the plans of this run (a bridge joining late draws them).
async fn plan_history(
    session: &zenoh::Session,
    topics: &Topics,
    timeout: Duration,
) -> Vec<v1::PlanResult> {
    let mut out = Vec::new();
    if timeout.is_zero() {
        return out;
    }
    let replies = match session
        .get(topics.plan_history_all())
        .timeout(timeout)
        .await
    {
        Ok(r) => r,
        Err(e) => {
            tracing::warn!("plan history query failed: {e}");
            return out;
        }
    };
    let deadline = Instant::now() + timeout + Duration::from_millis(100);
    while let Ok(Ok(reply)) = tokio::time::timeout_at(deadline, replies.recv_async()).await {
        if let Ok(sample) = reply.result() {
            match wmra_proto::decode::<v1::PlanResult>(&sample.payload().to_bytes()) {
                Ok(p) => out.push(p),
                Err(e) => tracing::warn!(
                    "plan history reply on {} not understood: {e}",
                    sample.key_expr()
                ),
            }
        }
    }
    out.sort_by_key(|p| p.step);
    out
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
    cfg.params.validate()?;
    let p = cfg.params.clone();
    let topics = cfg.topics.clone();
    let out = match &cfg.record {
        Some(path) => Some(BufWriter::with_capacity(
            1 << 16,
            File::create(path).with_context(|| format!("--record {}", path.display()))?,
        )),
        None => None,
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
        goal: builder.subscriber(topics.goal()).await?,
        event: builder.subscriber(topics.event()).await?,
        clock: builder.subscriber(topics.clock()).await?,
    };
    let node = builder.announce().await?;
    let mut b = Bridge {
        node,
        recorder: Recorder::new(out, p.max_pending_steps),
        worker,
        every: p.every,
        times: Times::default(),
        completed: Vec::new(),
        last_logged: None,
        refused: 0,
        events_received: 0,
        steps_missing: 0,
        notice_counts: HashMap::new(),
    };
    if b.worker.is_some() {
        for plan in plan_history(session, &topics, Duration::from_secs_f64(p.history_timeout)).await
        {
            if plan.outcome.is_some() {
                b.on_plan(plan).await;
            }
        }
    }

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
        let inc = tokio::select! {
            _ = &mut shutdown => Incoming::Shutdown,
            _ = tokio::time::sleep_until(deadline), if finishing.is_some() => Incoming::FinishTimeout,
            r = subs.torque.recv_raw() => r.map_or_else(|_| closed(subs.torque.key()), Incoming::Torque),
            r = subs.state.recv_raw() => r.map_or_else(|_| closed(subs.state.key()), Incoming::State),
            r = subs.clock.recv_raw() => r.map_or_else(|_| closed(subs.clock.key()), Incoming::Clock),
            r = subs.plan.recv_raw() => r.map_or_else(|_| closed(subs.plan.key()), Incoming::Plan),
            r = subs.goal.recv_raw() => r.map_or_else(|_| closed(subs.goal.key()), Incoming::Goal),
            r = subs.event.recv_raw() => r.map_or_else(|_| closed(subs.event.key()), Incoming::Event),
        };
        match inc {
            Incoming::Shutdown => break (None, false, false, "shutdown".to_string()),
            Incoming::Closed(key) => {
                break (None, false, false, format!("subscription to {key} closed"))
            }
            Incoming::FinishTimeout => {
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
                b.on_state(subs.state.key(), s).await?;
                b.drain_ready(&subs).await?;
                extend(&mut finishing);
            }
            Incoming::Torque(Ok(c)) => {
                b.on_torque(subs.torque.key(), c).await?;
                b.drain_ready(&subs).await?;
                extend(&mut finishing);
            }
            Incoming::Plan(Ok(pl)) => b.on_plan(pl).await,
            Incoming::Goal(Ok(g)) => {
                if let Some(w) = &b.worker {
                    w.send(telemetry::Msg::Goal(Box::new(g))).await;
                }
            }
            Incoming::Event(Ok(ev)) => b.on_event(ev).await?,
            Incoming::Clock(Ok(c)) => {
                b.recorder
                    .set_realtime(c.mode == v1::ClockMode::Realtime as i32);
                if c.phase == v1::ClockPhase::Finished as i32 && finishing.is_none() {
                    finishing = Some(Finishing {
                        step: c.step,
                        success: c.success,
                        reason: c.reason.clone(),
                        deadline: Instant::now() + finish_timeout,
                        linger_until: None,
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
            Incoming::Goal(Err(e)) => b.refuse(subs.goal.key(), &e, e.code()).await,
            Incoming::Event(Err(e)) => b.refuse(subs.event.key(), &e, e.code()).await,
            Incoming::Clock(Err(e)) => b.refuse(subs.clock.key(), &e, e.code()).await,
        }
    };
    let telemetry = b.close(through).await?;
    let summary = Summary {
        steps_written: b.recorder.steps_written(),
        first_step: b.recorder.first(),
        last_step: b.recorder.last().map(|r| r.state.step),
        finished,
        success,
        reason,
        steps_missing: b.steps_missing,
        refused: b.refused,
        events_received: b.events_received,
        telemetry,
    };
    tracing::info!(?summary, "bridge done");
    Ok(summary)
}

/// CLI arguments of the bridge (also `wmra bridge`).
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Zenoh flags.
    #[command(flatten)]
    pub zenoh: ZenohArgs,
    /// Model file (TOML); default: the uArm-like model of docs/model.md.
    #[arg(long, value_name = "FILE.toml")]
    pub model: Option<PathBuf>,
    /// Bridge parameters (TOML, see `Params`); flags below override it.
    #[arg(long, value_name = "FILE.toml")]
    pub params: Option<PathBuf>,
    /// Instance name.
    #[arg(long, default_value = "main")]
    pub instance: String,
    /// Write the JSON-lines recording, one line per plant step.
    #[arg(long, value_name = "FILE.jsonl")]
    pub record: Option<PathBuf>,
    /// Save the Rerun recording to a file.
    #[arg(long, value_name = "FILE.rrd", conflicts_with_all = ["connect_viewer", "spawn"])]
    pub save: Option<PathBuf>,
    /// Stream to a running Rerun viewer (default URL rerun+http://127.0.0.1:9876/proxy).
    #[arg(
        long,
        value_name = "URL",
        num_args = 0..=1,
        default_missing_value = DEFAULT_VIEWER_URL,
        conflicts_with = "spawn"
    )]
    pub connect_viewer: Option<String>,
    /// Start a Rerun viewer and stream to it (`pip install rerun-sdk==0.36.3`).
    #[arg(long)]
    pub spawn: bool,
    /// Log every Nth plant step to Rerun (overrides `every` of --params).
    #[arg(long, value_name = "N")]
    pub every: Option<u64>,
}

impl Args {
    /// The Rerun sink these flags ask for.
    pub fn rerun_sink(&self) -> RerunSink {
        if let Some(p) = &self.save {
            RerunSink::Save(p.clone())
        } else if let Some(url) = &self.connect_viewer {
            RerunSink::Connect(url.clone())
        } else if self.spawn {
            RerunSink::Spawn
        } else {
            RerunSink::None
        }
    }

    /// Build the configuration (reads the files).
    pub fn into_config(self) -> anyhow::Result<Config> {
        let model = Model::from_optional_file(self.model.as_deref()).context("--model")?;
        let mut params = match &self.params {
            Some(p) => Params::from_file(p).with_context(|| format!("--params {}", p.display()))?,
            None => Params::default(),
        };
        if let Some(n) = self.every {
            params.every = n;
        }
        params.validate()?;
        let rerun = self.rerun_sink();
        Ok(Config {
            topics: self.zenoh.topics()?,
            instance: self.instance,
            model,
            params,
            record: self.record,
            rerun,
        })
    }
}

/// The bridge as a program: open the session and the Rerun sink from the flags, and run until
/// the run finishes or Ctrl-C / SIGTERM.
pub async fn main(args: Args) -> anyhow::Result<Summary> {
    let session = args.zenoh.open().await?;
    let cfg = args.into_config()?;
    let rec = open_rerun(&cfg.rerun, APP_ID)?;
    if let Some(rec) = &rec {
        if let Err(e) = rec.send_recording_name(cfg.topics.run()) {
            tracing::warn!("rerun recording name: {e}");
        }
    }
    let out = run(&session, cfg, rec, wmra_bus::shutdown_signal()).await;
    let _ = session.close().await;
    out
}
